//! How the default model generalises beyond the two presets (docs/training.md,
//! "Generalisation"): FORMICA (one model per training seed) against greedy and `mfe` on
//! scenario families the model was not trained on — other aspect ratios, cluster counts,
//! swarm sizes N from 8 to 512, task ratios T/N from 2 to 16, and heterogeneous capacities.
//! Prints one markdown table per family: per point the mean objectives, FORMICA's mean ± std
//! over the training seeds and its worst seed, and the ratios to greedy and `mfe`.
//!
//! ```sh
//! formica-host seeds --seeds 1-4 --large-scenarios 0 --out-dir models   # the models
//! cargo run --release -p formica-host --example generalise -- 1003 models/seed-*.ckpt
//! GENERALISE_ONLY=capacities cargo run --release -p formica-host --example generalise -- 1003 models/seed-*.ckpt
//! ```
//!
//! `GENERALISE_ONLY=WORD` runs only the families whose title contains WORD;
//! `GENERALISE_NO_MFE=1` leaves `mfe` out (its columns print NaN), for points where it is too
//! slow.
//!
//! Scenarios come from the evaluation domain with the given seed (never used by training or
//! by any choice). Swarm sizes follow the presets' own scaling (small 16 × 64 on 300 × 200,
//! large 256 × 4096 on 3000 × 2000, the training family 64 × 512 on 950 × 632):
//! W = 300 (N/16)^0.83, H = 2W/3 and T/N = 4 (N/16)^0.5, T at most 8192.

use formica_host::formica::{load_policy, objective};
use formica_host::methods::{policy_by_name, MethodOptions};
use formica_host::policy::Policy;
use formica_host::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use rayon::prelude::*;
use std::path::Path;

/// One point of a family: its label, parameters and scenario count.
struct Point {
    label: String,
    params: ScenarioParams,
    scenarios: u64,
}

/// The presets' scaling law at swarm size `n` with `tasks_per_robot` tasks per robot
/// (`None`: the presets' own, 4 (N/16)^0.5).
fn scaled(n: u32, tasks_per_robot: Option<f64>) -> ScenarioParams {
    let r = f64::from(n) / 16.0;
    let w = 300.0 * r.powf(0.8305);
    let tpr = tasks_per_robot.unwrap_or(4.0 * r.sqrt());
    let tasks = ((f64::from(n) * tpr).round() as usize).min(8192);
    ScenarioParams {
        robots: n,
        tasks,
        width: w as f32,
        height: (w * 2.0 / 3.0) as f32,
        ..ScenarioParams::preset(Preset::Small)
    }
}

/// Scenarios per point: enough for a stable mean at small sizes, few where `mfe` is slow.
fn scenarios_for(p: &ScenarioParams) -> u64 {
    match p.robots as usize * p.tasks {
        0..=4_096 => 60,
        4_097..=40_000 => 12,
        40_001..=300_000 => 4,
        _ => 2,
    }
}

fn families() -> Vec<(&'static str, Vec<Point>)> {
    let small = ScenarioParams::preset(Preset::Small);
    let point = |label: String, params: ScenarioParams| Point {
        scenarios: scenarios_for(&params),
        label,
        params,
    };
    let aspect = [
        (245.0, 245.0),
        (300.0, 200.0),
        (424.0, 141.0),
        (600.0, 100.0),
    ]
    .into_iter()
    .map(|(w, h)| {
        point(
            format!("{w} × {h} (W/H = {:.1})", w / h),
            ScenarioParams {
                width: w,
                height: h,
                ..small
            },
        )
    })
    .collect();
    let clusters = [1usize, 3, 6, 12, 24]
        .into_iter()
        .map(|k| {
            point(
                format!("K = {k}"),
                ScenarioParams {
                    clusters: k,
                    ..small
                },
            )
        })
        .collect();
    let sizes = [8u32, 16, 32, 64, 128, 256, 512]
        .into_iter()
        .map(|n| {
            let p = scaled(n, None);
            point(format!("N = {n}, T = {}", p.tasks), p)
        })
        .collect();
    let ratios = [2.0, 4.0, 8.0, 16.0]
        .into_iter()
        .map(|r| point(format!("N = 64, T/N = {r}"), scaled(64, Some(r))))
        .collect();
    let capacities = [Preset::Small, Preset::Large]
        .into_iter()
        .flat_map(|preset| {
            let base = ScenarioParams::preset(preset);
            // `mfe` takes about 30 s per small scenario once capacities differ
            let n = if preset == Preset::Small { 12 } else { 2 };
            [
                Point {
                    label: format!("{preset:?}, C = 0.5 (the preset)"),
                    params: base,
                    scenarios: n,
                },
                Point {
                    label: format!("{preset:?}, C_i ∈ [0.25, 1.0]"),
                    params: ScenarioParams {
                        capacity: 0.25,
                        capacity_max: Some(1.0),
                        ..base
                    },
                    scenarios: n,
                },
            ]
        })
        .collect();
    vec![
        ("aspect ratio (small preset, same area)", aspect),
        ("cluster count (small preset)", clusters),
        ("swarm size (the presets' scaling)", sizes),
        ("tasks per robot (64 robots, 950 × 632)", ratios),
        ("heterogeneous capacities", capacities),
    ]
}

/// Mean objective of `policy` on `scns`, and the per-scenario objectives.
fn run(policy: &dyn Policy, scns: &[ScenarioData]) -> anyhow::Result<Vec<f64>> {
    scns.par_iter()
        .map(|s| Ok(objective(s, &policy.allocate(s)?.0).0))
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, seed, ckpts @ ..] = &args[..] else {
        anyhow::bail!("usage: generalise EVAL_SEED CKPT...");
    };
    anyhow::ensure!(!ckpts.is_empty(), "give at least one checkpoint");
    let seed: u64 = seed.parse()?;
    let models: Vec<Box<dyn Policy>> = ckpts
        .iter()
        .map(|p| load_policy(Path::new(p)))
        .collect::<Result<_, _>>()?;
    let opts = MethodOptions::default();
    let greedy = policy_by_name("greedy", &opts)?;
    let mfe = policy_by_name("mfe", &opts)?;
    println!(
        "evaluation seed {seed}, {} training seeds: {}",
        ckpts.len(),
        ckpts.join(" ")
    );
    let only = std::env::var("GENERALISE_ONLY").unwrap_or_default();
    let skip_mfe = std::env::var_os("GENERALISE_NO_MFE").is_some();
    for (name, points) in families()
        .into_iter()
        .filter(|(n, _)| n.contains(only.as_str()))
    {
        println!("\n#### {name}\n");
        println!("| point | scenarios | greedy | mfe | formica, mean ± std over seeds (worst) | / greedy | / mfe | wins vs greedy (worst seed) |");
        println!("|---|---|---|---|---|---|---|---|");
        for p in points {
            p.params.validate()?;
            let scns: Vec<ScenarioData> = (0..p.scenarios)
                .map(|i| generate(&p.params, Domain::Eval, seed, i))
                .collect();
            let g = run(&*greedy, &scns)?;
            let m = if skip_mfe {
                f64::NAN
            } else {
                mean(&run(&*mfe, &scns)?)
            };
            let mut per_seed = Vec::new();
            let mut worst_wins = usize::MAX;
            for model in &models {
                let f = run(&**model, &scns)?;
                worst_wins = worst_wins.min(f.iter().zip(&g).filter(|(a, b)| a > b).count());
                per_seed.push(mean(&f));
            }
            let fm = mean(&per_seed);
            let sd = (per_seed.iter().map(|x| (x - fm).powi(2)).sum::<f64>()
                / (per_seed.len().max(2) - 1) as f64)
                .sqrt();
            let worst = per_seed.iter().copied().fold(f64::INFINITY, f64::min);
            let gm = mean(&g);
            println!(
                "| {} | {} | {gm:.3} | {m:.3} | {fm:.3} ± {sd:.3} ({worst:.3}) | {:.3} | {:.3} | {worst_wins}/{} |",
                p.label,
                p.scenarios,
                fm / gm,
                fm / m,
                p.scenarios
            );
        }
    }
    Ok(())
}
