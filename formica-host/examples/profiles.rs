//! A correlated per-robot randomisation tried against the gap to `mfe` at the small preset
//! (docs/training.md, "What the default does not reach"): each robot draws one of K value
//! profiles from its own seed, the marginal value against an effective swarm of
//! 1 + m_k (N − 1) robots (m_k > 1: a timid robot, < 1: a bold one), plus the deployed rule's
//! logistic noise. Prints the mean objective and the wins against greedy per (β, profile set).
//!
//! ```sh
//! cargo run --release -p formica-host --example profiles -- small 100 4242 m.ckpt 200,1000 1 0.5:1:2
//! ```
use formica_core::decide::{CompetitionModel, DensitySource};
use formica_core::marginal::robot_seed;
use formica_core::quant::rule::logistic_draw;
use formica_core::{Robot, Scenario};
use formica_host::checkpoint::Checkpoint;
use formica_host::formica::{model_from_checkpoint, objective, PerTaskDensity};
use formica_host::methods::{policy_by_name, MethodOptions};
use formica_host::policy::{CorePolicy, Policy};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use rayon::prelude::*;

#[derive(Clone)]
struct Prof<S> {
    source: S,
    beta: f32,
    mults: Vec<f32>,
    seed: u64,
}

impl<S: DensitySource> CompetitionModel for Prof<S> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> formica_core::Result<()> {
        self.source.prepare(scn)
    }
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        let x = bid * scn.to_normalised();
        if x.is_nan() || x <= 0.0 {
            return bid;
        }
        let key = robot_seed(self.seed, robot);
        let k = (key >> 7) as usize % self.mults.len();
        let n = scn.world().robots as f32;
        let eff = (((n - 1.0) * self.mults[k]).round() as u32 + 1).max(1);
        let v = (x - self.source.competing_accepted_of(scn, j, x, eff)).max(0.0);
        let r = v / x + logistic_draw(key, j as u64) / self.beta;
        if r.is_nan() || r <= 0.0 {
            return bid;
        }
        bid * (1.0 - r.min(1.0))
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, scale, n, seed, ckpt, betas, profiles @ ..] = &args[..] else {
        anyhow::bail!("usage: profiles small|large N SEED CKPT B1,B2 M1:M2:M3 ...");
    };
    let params = match scale.as_str() {
        "small" => ScenarioParams::preset(Preset::Small),
        "large" => ScenarioParams::preset(Preset::Large),
        _ => formica_host::train::best_scales()[0].params,
    };
    let (n, seed): (u64, u64) = (n.parse()?, seed.parse()?);
    let scns: Vec<_> = (0..n)
        .map(|i| generate(&params, Domain::Eval, seed, i))
        .collect();
    let greedy = policy_by_name("greedy", &MethodOptions::default())?;
    let g: Vec<f64> = scns
        .par_iter()
        .map(|s| objective(s, &greedy.allocate(s).unwrap().0).0)
        .collect();
    let gm = g.iter().sum::<f64>() / n as f64;
    let ck = Checkpoint::load(std::path::Path::new(ckpt))?;
    println!(
        "{scale} {n} seed {seed}: greedy {gm:.4}; deploy {:?}",
        ck.config.deploy
    );
    for b in betas.split(',') {
        let beta: f32 = b.parse()?;
        for p in profiles {
            let mults: Vec<f32> = p.split(':').map(str::parse).collect::<Result<_, _>>()?;
            let model = model_from_checkpoint(&ck)?;
            let pol = CorePolicy::new(
                "p",
                Prof {
                    source: PerTaskDensity::new(model),
                    beta,
                    mults,
                    seed: 7,
                },
            );
            let o: Vec<f64> = scns
                .par_iter()
                .map(|s| objective(s, &pol.allocate(s).unwrap().0).0)
                .collect();
            let m = o.iter().sum::<f64>() / n as f64;
            let wins = o.iter().zip(&g).filter(|(a, b)| a > b).count();
            println!(
                "beta {beta} mults {p}: {m:.4} ({:.4} of greedy, {wins} wins)",
                m / gm
            );
        }
    }
    Ok(())
}
