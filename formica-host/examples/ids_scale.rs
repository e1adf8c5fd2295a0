//! `formica-id`'s correction grid at one scale, on validation scenarios of the training
//! domain (docs/ids.md §3b): `ids_scale ANON.ckpt SEED SCALE N [OWN,..] [ANON,..] [BID,..]
//! [FREE,..] [FLOOR,..]`, SCALE `small`, `mid` (64 × 256, 600 × 400), `mid512` (the
//! trainer's 64 × 512 family) or `large`. Prints every grid point's mean objective, and
//! `id-deal`'s, on the same scenarios.
use formica_host::checkpoint::Checkpoint;
use formica_host::ids::learn::{fit, validation_seed, FitConfig};
use formica_host::ids::IdDealPolicy;
use formica_host::policy::Policy;
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};

fn list(arg: Option<&String>, default: &[f32]) -> anyhow::Result<Vec<f32>> {
    match arg {
        None => Ok(default.to_vec()),
        Some(s) => Ok(s
            .split(',')
            .map(str::parse)
            .collect::<Result<Vec<f32>, _>>()?),
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let base = Checkpoint::load(std::path::Path::new(&args[1]))?;
    let seed: u64 = args[2].parse()?;
    let small = ScenarioParams::preset(Preset::Small);
    let params = match args[3].as_str() {
        "small" => small,
        "mid" => formica_host::ids::learn::mid_scale(),
        "mid512" => formica_host::train::best_scales()[0].params,
        "large" => ScenarioParams::preset(Preset::Large),
        other => anyhow::bail!("unknown scale {other}"),
    };
    let n: u64 = args[4].parse()?;
    let cfg = FitConfig {
        own: list(args.get(5), &[0.0, 0.05, 0.1, 0.25, 0.5])?,
        anon: list(args.get(6), &[1.0])?,
        bid: list(args.get(7), &[0.0, 0.01, 0.1])?,
        free: list(args.get(8), &[0.0, 0.1])?,
        floor: list(args.get(9), &[0.0])?,
        small: (params, n),
        mid: (params, 0),
        large: (params, 0),
    };
    let mut deal = 0.0;
    for i in 0..n {
        let scn = generate(&params, Domain::Train, validation_seed(seed), i);
        let (a, _) = IdDealPolicy::default().allocate(&scn)?;
        deal += formica_host::formica::objective(&scn, &a).0 / n as f64;
    }
    println!("{}: id-deal {deal:.4}", args[3]);
    let t = std::time::Instant::now();
    let r = fit(&base, seed, &cfg)?;
    for (a, [s, _, _]) in &r.grid {
        println!(
            "own {:5} floor {:5} anon {:5} bid {:5} free {:5}: {s:.4}",
            a.own, a.floor, a.anon, a.bid, a.free
        );
    }
    println!(
        "best {:?} {:.4}; fit {:.1} s",
        r.correction.small,
        r.validation[0],
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
