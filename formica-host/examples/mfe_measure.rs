//! Measures the mean-field equilibrium rules against greedy (docs/mean-field-equilibrium.md
//! §6): `mfe` (robot-side Frank–Wolfe, mixed), the deterministic marginal-value rule over the
//! binned equilibrium F_j (core `decide` with `MarginalValue`), that rule with the robot's own
//! perturbations (`v:σ`: `Noise` on the value, `h:σ`: `Jitter` on ĥ), and greedy; objective
//! Σ_j max_i b_ij x_ij by `formica_host::metrics::evaluate`, Domain::Eval, seed 1 (or
//! `MFE_SEED`); `MFE_CELLS` overrides the DP's capacity cells.
//!
//! ```text
//! cargo run --release -p formica-host --no-default-features --example mfe_measure -- \
//!     small 100 [iterations] [M, 0 = auto] [rules, e.g. v:0.03,h:0.25]
//! cargo run --release -p formica-host --no-default-features --example mfe_measure -- \
//!     teacher 300 [M] [K]          # speed of the Phase 1 teacher targets
//! ```

use formica_core::marginal::Noise;
use formica_core::Greedy;
use formica_host::metrics::evaluate;
use formica_host::mfe::{policy::play, Equilibrium, MfeConfig, MfeDetPolicy};
use formica_host::policy::{Allocation, CorePolicy, Policy};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use std::time::Instant;

fn stats(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// `teacher N [M] [K]`: wall time of `equilibrium_targets` on N training scenarios
/// (`MfeConfig::fast()` unless M, K are given).
fn teacher(args: &[String]) -> anyhow::Result<()> {
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(300);
    let mut config = MfeConfig::fast();
    if let Some(m) = args.get(3).and_then(|s| s.parse().ok()) {
        config.virtual_robots = m;
    }
    if let Some(k) = args.get(4).and_then(|s| s.parse().ok()) {
        config.iterations = k;
    }
    let params = ScenarioParams::preset(Preset::Small);
    let scns: Vec<_> = (0..n)
        .map(|i| generate(&params, Domain::Train, 0, i))
        .collect();
    let t0 = Instant::now();
    let targets: Vec<Vec<formica_core::grid::Density>> = {
        use rayon::prelude::*;
        scns.par_iter()
            .map(|s| formica_host::mfe::equilibrium_targets(s, &config))
            .collect::<Result<_, _>>()?
    };
    let wall = t0.elapsed().as_secs_f64();
    let bins = targets.iter().flatten().count();
    println!(
        "teacher: {n} small scenarios ({bins} task targets), M={} K={}: {wall:.2} s wall on {} threads ({:.1} ms/scenario)",
        config.virtual_robots_for(params.robots),
        config.iterations,
        rayon::current_num_threads(),
        1e3 * wall / n as f64
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("teacher") {
        return teacher(&args);
    }
    let preset = match args.get(1).map(String::as_str) {
        Some("large") => Preset::Large,
        _ => Preset::Small,
    };
    let count: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let mut config = MfeConfig::default();
    if let Some(k) = args.get(3).and_then(|s| s.parse().ok()) {
        config.iterations = k;
    }
    if let Some(m) = args.get(4).and_then(|s| s.parse().ok()) {
        config.virtual_robots = m;
    }
    // kind:σ[:seed]
    // MFE_CELLS: capacity cells of the DP (default 500)
    if let Some(c) = std::env::var("MFE_CELLS").ok().and_then(|s| s.parse().ok()) {
        config.cells = c;
    }
    let rules: Vec<(char, f32, u64)> = args
        .get(5)
        .map_or("v:0.03,h:0.25", String::as_str)
        .split(',')
        .filter_map(|r| {
            let mut it = r.split(':');
            let k = it.next()?.chars().next()?;
            let s = it.next()?.parse().ok()?;
            Some((k, s, it.next().and_then(|x| x.parse().ok()).unwrap_or(0)))
        })
        .collect();
    // MFE_SEED: the scenario seed (default 1; a second seed checks rules tuned on seed 1)
    let scenario_seed: u64 = std::env::var("MFE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let params = ScenarioParams::preset(preset);
    let mut names = vec!["greedy".to_string(), "mfe".into(), "det".into()];
    names.extend(rules.iter().map(|(k, s, seed)| match k {
        'h' => format!("det+jitter{s}/{seed}"),
        _ => format!("det+noise{s}/{seed}"),
    }));
    let mut obj: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut secs: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let (mut eq_secs, mut jv, mut gaps) = (Vec::new(), Vec::new(), Vec::new());
    let greedy = CorePolicy::new("greedy", Greedy);
    for i in 0..count {
        let scn = generate(&params, Domain::Eval, scenario_seed, i);
        let bids = scn.bid_matrix();
        let score =
            |a: &Allocation| -> anyhow::Result<f64> { Ok(evaluate(&scn, &bids, a)?.objective) };
        let t0 = Instant::now();
        let (a, _) = greedy.allocate(&scn)?;
        secs[0].push(t0.elapsed().as_secs_f64());
        obj[0].push(score(&a)?);

        let core = scn.core()?;
        let cap = scn.robots[0].capacity;
        let t0 = Instant::now();
        let eq = Equilibrium::compute(&core, cap, &config)?;
        let te = t0.elapsed().as_secs_f64();
        eq_secs.push(te);
        jv.push(eq.objective());
        gaps.push(eq.relative_gap());
        if i == 0 {
            for (k, s) in eq.steps().iter().enumerate() {
                if k % 5 == 0 || k + 1 == eq.steps().len() {
                    eprintln!(
                        "step {k:3}: J {:.4} gap {:.4} gamma {:.4}",
                        s.objective, s.gap, s.gamma
                    );
                }
            }
            eprintln!(
                "final J {:.4} bound {:.4} rel gap {:.4}; eq {:.3} s",
                eq.objective(),
                eq.bound(),
                eq.relative_gap(),
                te
            );
        }

        let t0 = Instant::now();
        let mut per_robot = vec![Vec::new(); scn.robots.len()];
        play(&scn, &eq, cap, 0, &mut per_robot)?;
        secs[1].push(te + t0.elapsed().as_secs_f64());
        obj[1].push(score(&Allocation { per_robot })?);

        let t0 = Instant::now();
        let dens = eq.densities();
        let td = t0.elapsed().as_secs_f64();
        let variants = std::iter::once(('v', 0.0, 0)).chain(rules.iter().copied());
        for (c, (kind, sigma, seed)) in variants.enumerate() {
            let t0 = Instant::now();
            let a = match kind {
                'h' => MfeDetPolicy::with_jitter(&scn, dens.clone(), sigma, seed)?,
                _ => MfeDetPolicy::with_densities(&scn, dens.clone(), Noise { sigma, seed })?,
            };
            secs[2 + c].push(te + td + t0.elapsed().as_secs_f64());
            obj[2 + c].push(score(&a)?);
        }
    }
    let g = obj[0].clone();
    println!(
        "== {preset:?}, {count} scenarios (Eval, seed {scenario_seed}), K={} M={}",
        config.iterations,
        config.virtual_robots_for(params.robots)
    );
    let (je, _) = stats(&eq_secs);
    let (jm, js) = stats(&jv);
    let (gm, gx) = (stats(&gaps).0, gaps.iter().copied().fold(0.0, f64::max));
    println!(
        "equilibrium: {je:.4} s/scn, virtual J {jm:.3} ± {js:.3}, rel gap mean {gm:.4} max {gx:.4}"
    );
    println!(
        "{:16} {:>9} {:>7} {:>8} {:>7} {:>9}",
        "method", "objective", "std", "/greedy", "wins", "s/scn"
    );
    for (k, name) in names.iter().enumerate() {
        let (m, s) = stats(&obj[k]);
        let ratio = obj[k].iter().zip(&g).map(|(a, b)| a / b).sum::<f64>() / g.len() as f64;
        let wins = obj[k].iter().zip(&g).filter(|(a, b)| a > b).count();
        println!(
            "{name:16} {m:9.3} {s:7.3} {ratio:8.3} {:>7} {:9.4}",
            format!("{wins}/{}", g.len()),
            stats(&secs[k]).0
        );
    }
    Ok(())
}
