//! The `formica-id` fit's whole grid beside `id-deal` on the same validation scenarios
//! (docs/ids.md §3b): `ids_fit ANON.ckpt SEED [SMALL_N] [MID_N] [LARGE_N]`.
use formica_host::checkpoint::Checkpoint;
use formica_host::ids::learn::{fit, validation_seed, FitConfig};
use formica_host::ids::IdDealPolicy;
use formica_host::policy::Policy;
use formica_host::scenario::{generate, Domain};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let base = Checkpoint::load(std::path::Path::new(&args[1]))?;
    let seed: u64 = args[2].parse()?;
    let mut cfg = FitConfig::default();
    for (i, n) in [&mut cfg.small.1, &mut cfg.mid.1, &mut cfg.large.1]
        .into_iter()
        .enumerate()
    {
        if let Some(v) = args.get(3 + i) {
            *n = v.parse()?;
        }
    }
    for (name, (params, n)) in [
        ("small", &cfg.small),
        ("mid", &cfg.mid),
        ("large", &cfg.large),
    ] {
        let mut deal = 0.0;
        for i in 0..*n {
            let scn = generate(params, Domain::Train, validation_seed(seed), i);
            let (a, _) = IdDealPolicy::default().allocate(&scn)?;
            deal += formica_host::formica::objective(&scn, &a).0 / *n as f64;
        }
        println!("{name}: id-deal {deal:.4}");
    }
    let t = std::time::Instant::now();
    let r = fit(&base, seed, &cfg)?;
    for (a, [s, m, l]) in &r.grid {
        println!(
            "own {:5} floor {:5} anon {:5} bid {:5} free {:5}: small {s:.4} mid {m:.4} large {l:.4}",
            a.own, a.floor, a.anon, a.bid, a.free
        );
    }
    println!(
        "picked {:?} {:?} mid {:.4}; fit {:.1} s",
        r.correction,
        r.validation,
        r.mid,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
