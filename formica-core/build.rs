//! Generates the bin-edge tables of `src/grid.rs` (SPEC.md §2): e_k = 0.02 · 3200^(k/64),
//! computed in f64 and rounded once to f32; `ln_edges` holds ln of those f32 edges (computed in
//! f64, rounded once), so `LN_EDGES[k]` is the correctly rounded logarithm of `EDGES[k]` and
//! every target reads the same bits.
//!
//! It also sets `cfg(formica_dsp)` for the targets whose cores always have the Armv7E-M DSP
//! instructions (`thumbv7em-*`: Cortex-M4 and M7), which `src/quant/dsp.rs` uses; stable
//! Rust does not expose ARM's `target_feature = "dsp"` to `cfg`.
use std::{env, fs, path::Path};

fn main() {
    let out = env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    let bins = 64;
    let mut edges = String::from("[");
    let mut ln_edges = String::from("[");
    for k in 0..=bins {
        let e = (0.02f64 * 3200f64.powf(k as f64 / bins as f64)) as f32;
        edges.push_str(&format!("{e:?}f32,"));
        ln_edges.push_str(&format!("{:?}f32,", f64::from(e).ln() as f32));
    }
    edges.push(']');
    ln_edges.push(']');
    fs::write(Path::new(&out).join("edges.rs"), edges).expect("write edges");
    fs::write(Path::new(&out).join("ln_edges.rs"), ln_edges).expect("write ln_edges");
    println!("cargo:rustc-check-cfg=cfg(formica_dsp)");
    if env::var("TARGET").is_ok_and(|t| t.starts_with("thumbv7em-")) {
        println!("cargo:rustc-cfg=formica_dsp");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
