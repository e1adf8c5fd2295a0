//! Build script of the image (docs/firmware.md, "Build inputs"): the memory profile,
//! `memory/small.x` with feature `small`, else `memory/big.x` (or the file named by
//! `FW_MEMORY`, for another part), written to `OUT_DIR/memory.x` (cortex-m-rt's link.x
//! INCLUDEs it) beside `budget.x`. The weights and the tasks are not build inputs: the image
//! reads the weights from their own flash region and the tasks from its UART at run time.
use std::path::{Path, PathBuf};
use std::{env, fs};

fn resolve(dir: &Path, p: &str) -> PathBuf {
    let p = PathBuf::from(p);
    if p.is_absolute() {
        p
    } else {
        dir.join(p)
    }
}

fn main() {
    let dir = PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets it"));

    let profile = if env::var_os("CARGO_FEATURE_SMALL").is_some() {
        "small"
    } else {
        "big"
    };
    println!("cargo:rerun-if-env-changed=FW_MEMORY");
    let memory = match env::var("FW_MEMORY") {
        Ok(p) if !p.is_empty() => resolve(&dir, &p),
        _ => dir.join("memory").join(format!("{profile}.x")),
    };
    fs::copy(&memory, out.join("memory.x")).expect("copy memory.x");
    fs::copy(dir.join("budget.x"), out.join("budget.x")).expect("copy budget.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={}", memory.display());
    println!("cargo:rerun-if-changed=budget.x");

    println!("cargo:rerun-if-changed=build.rs");
}
