//! The `formica-id` fit's whole grid beside `id-deal` and greedy on the same validation
//! scenarios (docs/ids.md §3b): `ids_fit ANON.ckpt SEED [SMALL_N] [MID_N]`.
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
    if let Some(n) = args.get(3) {
        cfg.small.1 = n.parse()?;
    }
    if let Some(n) = args.get(4) {
        cfg.large.1 = n.parse()?;
    }
    for (name, (params, n)) in [("small", &cfg.small), ("mid", &cfg.large)] {
        let mut deal = 0.0;
        for i in 0..*n {
            let scn = generate(params, Domain::Train, validation_seed(seed), i);
            let (a, _) = IdDealPolicy::default().allocate(&scn)?;
            deal += formica_host::formica::objective(&scn, &a).0 / *n as f64;
        }
        println!("{name}: id-deal {deal:.4}");
    }
    let r = fit(&base, seed, &cfg)?;
    for (a, s, l) in &r.grid {
        println!(
            "own {:5} floor {:5} anon {:5} bid {:5} free {:5}: small {s:.4} mid {l:.4}",
            a.own, a.floor, a.anon, a.bid, a.free
        );
    }
    println!("picked {:?} {:?}", r.correction, r.validation);
    Ok(())
}
