//! The deployed noise β of the randomised marginal rule, swept per scale on one set of
//! scenarios (docs/training.md, "The deployed β"): for each checkpoint and each β, the mean
//! objective and the wins against greedy.
//!
//! ```sh
//! cargo run --release -p formica-host --example beta_sweep -- small 100 2 100,300,1000 a.ckpt b.ckpt
//! ```

use formica_host::checkpoint::Checkpoint;
use formica_host::formica::{objective, policy_from_checkpoint, DeployRule};
use formica_host::methods::{policy_by_name, MethodOptions};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use rayon::prelude::*;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, scale, n, seed, betas, ckpts @ ..] = &args[..] else {
        anyhow::bail!("usage: beta_sweep small|mid|large SCENARIOS EVAL_SEED B1,B2,.. CKPT...");
    };
    let params = match scale.as_str() {
        "small" => ScenarioParams::preset(Preset::Small),
        "large" => ScenarioParams::preset(Preset::Large),
        // the `best` preset's further training family
        "mid" => formica_host::train::best_scales()[0].params,
        other => anyhow::bail!("unknown scale {other} (small, mid, large)"),
    };
    let (n, seed): (u64, u64) = (n.parse()?, seed.parse()?);
    let betas: Vec<f32> = betas.split(',').map(str::parse).collect::<Result<_, _>>()?;
    let scns: Vec<_> = (0..n)
        .map(|i| generate(&params, Domain::Eval, seed, i))
        .collect();
    let greedy = policy_by_name("greedy", &MethodOptions::default())?;
    let g: Vec<f64> = scns
        .par_iter()
        .map(|s| objective(s, &greedy.allocate(s).unwrap().0).0)
        .collect();
    let gm = g.iter().sum::<f64>() / n as f64;
    println!("{scale}, {n} scenarios, eval seed {seed}: greedy {gm:.3}");
    print!("| model |");
    for b in &betas {
        print!(" β = {b} |");
    }
    println!();
    for path in ckpts {
        let mut ckpt = Checkpoint::load(std::path::Path::new(path))?;
        print!("| {path} |");
        for &beta in &betas {
            let seed0 = match ckpt.config.deploy {
                DeployRule::RandomisedMarginal { seed, .. } => seed,
                _ => 0,
            };
            ckpt.config.deploy = DeployRule::RandomisedMarginal { beta, seed: seed0 };
            let p = policy_from_checkpoint(&ckpt)?;
            let o: Vec<f64> = scns
                .par_iter()
                .map(|s| objective(s, &p.allocate(s).unwrap().0).0)
                .collect();
            let m = o.iter().sum::<f64>() / n as f64;
            let wins = o.iter().zip(&g).filter(|(a, b)| a > b).count();
            print!(" {m:.3} ({wins}) |");
        }
        println!();
    }
    Ok(())
}
