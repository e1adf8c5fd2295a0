//! Why a model collapses at a swarm size it was not trained on (docs/training.md, "Why
//! single-scale models collapse at N = 256"): for each checkpoint, on evaluation scenarios
//! of a preset, the predicted take mass of one robot per task (1 − F̂_j(0), bin 0 = "not
//! taken") against what the deployed swarm really takes, the chance that no other robot
//! takes the task (F̂_j(0)^(N−1)), and the marginal value per unit of capacity v/b' of every
//! robot's chosen tasks and of its ten highest bids.
//!
//! ```sh
//! cargo run --release -p formica-host --example collapse -- large 2 778 a.ckpt b.ckpt
//! ```

use formica_core::grid::BINS;
use formica_core::marginal::marginal_value;
use formica_host::checkpoint::Checkpoint;
use formica_host::formica::policy_from_checkpoint;
use formica_host::metrics::evaluate;
use formica_host::nn::{features_into, Net, Workspace};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, scale, n, seed, ckpts @ ..] = &args[..] else {
        anyhow::bail!("usage: collapse small|large SCENARIOS EVAL_SEED CKPT...");
    };
    let preset = match scale.as_str() {
        "small" => Preset::Small,
        "large" => Preset::Large,
        other => anyhow::bail!("unknown scale {other}"),
    };
    let (n, seed): (u64, u64) = (n.parse()?, seed.parse()?);
    let params = ScenarioParams::preset(preset);
    println!(
        "| model | objective | conflicts | coverage | predicted Σ_j (1 − F̂_j(0)) per robot | taken per robot | mean F̂_j(0)^(N−1) | median v/b' of the 10 highest bids | share of them with v/b' < 0.05 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for path in ckpts {
        let ckpt = Checkpoint::load(std::path::Path::new(path))?;
        let policy = policy_from_checkpoint(&ckpt)?;
        let net = Net::new(ckpt.shape)?;
        let mut ws = Workspace::<f32>::new();
        let mut feats = Vec::new();
        let (mut obj, mut conf, mut cov, mut pred, mut taken, mut alone) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut ratios, mut small) = (Vec::new(), 0usize);
        for i in 0..n {
            let scn = generate(&params, Domain::Eval, seed, i);
            let core = scn.core()?;
            features_into(&core, &mut feats);
            net.forward(&ckpt.weights, &feats, &mut ws);
            let t = scn.tasks.len();
            let robots = scn.robots.len() as u32;
            let dens: Vec<[f32; BINS]> = ws
                .logits()
                .chunks_exact(BINS)
                .map(|z| {
                    let m = z.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let e: Vec<f32> = z.iter().map(|v| (v - m).exp()).collect();
                    let s: f32 = e.iter().sum();
                    let mut d = [0.0f32; BINS];
                    d.iter_mut().zip(&e).for_each(|(d, e)| *d = e / s);
                    d
                })
                .collect();
            pred += dens.iter().map(|d| 1.0 - f64::from(d[0])).sum::<f64>();
            alone += dens
                .iter()
                .map(|d| f64::from(d[0]).powi(robots as i32 - 1))
                .sum::<f64>()
                / t as f64;
            let bids = scn.bid_matrix();
            let (alloc, _) = policy.allocate(&scn)?;
            let m = evaluate(&scn, &bids, &alloc)?;
            obj += m.objective;
            conf += m.conflicts as f64;
            cov += m.coverage;
            taken +=
                alloc.per_robot.iter().map(|x| x.len()).sum::<usize>() as f64 / f64::from(robots);
            let k = core.to_normalised();
            for r in 0..scn.robots.len() {
                let row = &bids[r * t..(r + 1) * t];
                let mut idx: Vec<usize> = (0..t).collect();
                idx.sort_by(|&a, &b| row[b].total_cmp(&row[a]));
                for &j in idx.iter().take(10) {
                    let x = row[j] * k;
                    let v = marginal_value(&dens[j], x, robots) / x;
                    if v < 0.05 {
                        small += 1;
                    }
                    ratios.push(v);
                }
            }
        }
        ratios.sort_by(f32::total_cmp);
        let nf = n as f64;
        println!(
            "| {path} | {:.2} | {:.0} | {:.1} % | {:.2} | {:.2} | {:.3} | {:.3} | {:.1} % |",
            obj / nf,
            conf / nf,
            100.0 * cov / nf,
            pred / nf,
            taken / nf,
            alone / nf,
            ratios.get(ratios.len() / 2).copied().unwrap_or(0.0),
            100.0 * small as f64 / ratios.len().max(1) as f64
        );
    }
    Ok(())
}
