//! Measurements of the ID rules (docs/ids.md): variants of `id-deal` and `id-br` on
//! evaluation scenarios, and the fault curves (JSON + SVG).
//!
//! ```text
//! ids_measure deal  SCALE SCENARIOS SEED                  # id-deal variants vs greedy
//! ids_measure br    SCALE SCENARIOS SEED M ROUNDS STARTS  # one id-br setting (STARTS: g,d,b letters)
//! ids_measure faults SCALE SCENARIOS SEED METHODS OUT_STEM [MODEL]  # curves → OUT_STEM.json/.svg
//! ```
//! SCALE is `small`, `large` or `mid` (64 robots × 256 tasks, 600 × 400).

use formica_core::id_deal::{DealConfig, OwnOrder};
use formica_host::ids::br::{BrConfig, IdBrPolicy};
use formica_host::ids::faults::{curves, plot, score, Fault};
use formica_host::ids::{IdDealPolicy, RosterAssignment};
use formica_host::methods::MethodOptions;
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use rayon::prelude::*;
use std::time::Instant;

fn params(scale: &str) -> ScenarioParams {
    match scale {
        "large" => ScenarioParams::preset(Preset::Large),
        "mid" => ScenarioParams {
            robots: 64,
            tasks: 256,
            width: 600.0,
            height: 400.0,
            ..ScenarioParams::preset(Preset::Small)
        },
        _ => ScenarioParams::preset(Preset::Small),
    }
}

fn summary(name: &str, objs: &[f64], greedy: &[f64], secs: f64) {
    let n = objs.len() as f64;
    let mean = objs.iter().sum::<f64>() / n;
    let sd = (objs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    let wins = objs.iter().zip(greedy).filter(|(a, g)| *a > *g).count();
    println!(
        "| {name} | {mean:.3} ± {sd:.2} | {:.3} | {wins}/{} | {:.3} s |",
        mean / 7.89,
        objs.len(),
        secs / n
    );
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let get = |i: usize, d: &str| args.get(i).cloned().unwrap_or_else(|| d.to_string());
    let what = get(1, "deal");
    let p = params(&get(2, "small"));
    let scenarios: u64 = get(3, "20").parse()?;
    let seed: u64 = get(4, "2").parse()?;
    let scns: Vec<_> = (0..scenarios)
        .map(|i| generate(&p, Domain::Eval, seed, i))
        .collect();
    let greedy_policy = formica_host::methods::policy_by_name("greedy", &MethodOptions::default())?;
    let greedy: Vec<f64> = scns
        .iter()
        .map(|s| Ok(score(s, &greedy_policy.allocate(s)?.0)))
        .collect::<anyhow::Result<_>>()?;
    println!("| rule | objective | / 7.89 | wins vs greedy | s / scenario |");
    println!("|---|---|---|---|---|");
    summary("greedy", &greedy, &greedy, 0.0);
    match what.as_str() {
        "deal" => {
            for (name, config) in [
                ("nearest + others", DealConfig::default()),
                (
                    "bid + others",
                    DealConfig {
                        own: OwnOrder::Bid,
                        fill_others: true,
                    },
                ),
                (
                    "nearest only",
                    DealConfig {
                        own: OwnOrder::Nearest,
                        fill_others: false,
                    },
                ),
                (
                    "bid only",
                    DealConfig {
                        own: OwnOrder::Bid,
                        fill_others: false,
                    },
                ),
            ] {
                let policy = IdDealPolicy { config };
                let t0 = Instant::now();
                let objs: Vec<f64> = scns
                    .iter()
                    .map(|s| {
                        let a = policy.allocate_with(s, &RosterAssignment::by_index(s))?.0;
                        Ok(score(s, &a))
                    })
                    .collect::<anyhow::Result<_>>()?;
                summary(name, &objs, &greedy, t0.elapsed().as_secs_f64());
            }
        }
        "br" => {
            let starts = get(7, "gdb");
            let config = BrConfig {
                virtual_robots: get(5, "0").parse()?,
                rounds: get(6, "8").parse()?,
                start_greedy: starts.contains('g'),
                start_deal: starts.contains('d'),
                start_deal_bid: starts.contains('b'),
                ..BrConfig::default()
            };
            let policy = IdBrPolicy { config };
            let t0 = Instant::now();
            let runs: Vec<(f64, String, f64, f64, usize, f64)> = scns
                .par_iter()
                .map(|s| {
                    let t = Instant::now();
                    let run = policy.allocate_with(s, &RosterAssignment::by_index(s))?;
                    let secs = t.elapsed().as_secs_f64();
                    let eq = &run.equilibria[0];
                    let sweeps = eq.starts().iter().map(|l| l.objective.len() - 1).sum();
                    Ok((
                        score(s, &run.allocation),
                        eq.chosen_start().to_string(),
                        eq.objective(),
                        eq.certificate(),
                        sweeps,
                        secs,
                    ))
                })
                .collect::<anyhow::Result<_>>()?;
            let wall = t0.elapsed().as_secs_f64();
            let objs: Vec<f64> = runs.iter().map(|r| r.0).collect();
            summary(
                &format!(
                    "id-br M={} rounds={} starts={starts}",
                    policy.config.virtual_robots, policy.config.rounds
                ),
                &objs,
                &greedy,
                wall,
            );
            let n = runs.len() as f64;
            let vj = runs.iter().map(|r| r.2).sum::<f64>() / n;
            let cert_mean = runs.iter().map(|r| r.3).sum::<f64>() / n;
            let cert_max = runs.iter().map(|r| r.3).fold(0.0, f64::max);
            let sweeps = runs.iter().map(|r| r.4 as f64).sum::<f64>() / n;
            let secs: Vec<f64> = runs.iter().map(|r| r.5).collect();
            let mut sorted = secs.clone();
            sorted.sort_by(f64::total_cmp);
            let mut chosen: Vec<&str> = runs.iter().map(|r| r.1.as_str()).collect();
            chosen.sort_unstable();
            chosen.dedup();
            let counts: Vec<String> = chosen
                .iter()
                .map(|c| format!("{c}: {}", runs.iter().filter(|r| r.1 == *c).count()))
                .collect();
            println!(
                "virtual J {vj:.3}; certificate mean {cert_mean:.2e}, max {cert_max:.2e}; sweeps per scenario {sweeps:.1}; \
                 s per scenario median {:.2} (min {:.2}, max {:.2}); chosen start {}",
                sorted[sorted.len() / 2],
                sorted[0],
                sorted[sorted.len() - 1],
                counts.join(", ")
            );
        }
        "faults" => {
            let methods: Vec<String> = get(5, "greedy,mfe,id-deal,id-br")
                .split(',')
                .map(str::to_string)
                .collect();
            let stem = get(6, "/tmp/ids-faults");
            let opts = MethodOptions {
                model: args.get(7).map(Into::into),
                ..MethodOptions::default()
            };
            let which = get(8, "droprd");
            let mut faults = vec![Fault::None];
            if which.contains('d') {
                faults.extend([
                    Fault::Dropout(0.1),
                    Fault::Dropout(0.25),
                    Fault::Dropout(0.5),
                ]);
            }
            if which.contains('r') {
                faults.extend([
                    Fault::WrongN(0.75),
                    Fault::WrongN(0.875),
                    Fault::WrongN(1.0),
                    Fault::WrongN(1.25),
                    Fault::WrongN(1.5),
                ]);
            }
            if which.contains('u') || which.contains('o') {
                faults.extend([
                    Fault::Duplicate(0),
                    Fault::Duplicate(1),
                    Fault::Duplicate(2),
                    Fault::Duplicate(4),
                ]);
            }
            if which.contains('n') {
                faults.extend([
                    Fault::TaskNoise(0.0),
                    Fault::TaskNoise(0.005),
                    Fault::TaskNoise(0.01),
                    Fault::TaskNoise(0.02),
                ]);
            }
            let t0 = Instant::now();
            let c = curves(&p, seed, scenarios as usize, &methods, &opts, &faults)?;
            eprintln!("faults: {:.1} s", t0.elapsed().as_secs_f64());
            std::fs::write(
                format!("{stem}.json"),
                serde_json::to_string_pretty(&c)? + "\n",
            )?;
            plot(
                &c,
                std::path::Path::new(&format!("{stem}.svg")),
                &format!(
                    "{} robots × {} tasks, Eval seed {seed}, {scenarios} scenarios: how much each \
                     rule keeps as the roster goes wrong; where an ID rule falls below an \
                     anonymous one, the robot should fall back",
                    p.robots, p.tasks
                ),
            )
            .map_err(anyhow::Error::msg)?;
            println!("| fault | {} |", methods.join(" | "));
            println!("|---|{}", "---|".repeat(methods.len()));
            for pt in &c.points {
                let cells: Vec<String> = (0..methods.len())
                    .map(|q| {
                        format!(
                            "{:.3} ± {:.3} ({:.0} %)",
                            pt.mean[q],
                            pt.se[q],
                            100.0 * pt.wins_vs_greedy[q]
                        )
                    })
                    .collect();
                println!("| {:?} | {} |", pt.fault, cells.join(" | "));
            }
        }
        other => anyhow::bail!("unknown measurement `{other}`"),
    }
    Ok(())
}
