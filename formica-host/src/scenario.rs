//! Scenario generation (SPEC.md §1): presets, overrides and seeded, reproducible draws.
//!
//! Scenario `i` of seed `s` in domain `d` is a pure function of `(d, s, i)` and the
//! parameters: a ChaCha8 generator seeded by a SplitMix64 mix of the three. Tasks and robots
//! come from two separate streams of that generator, so overriding `--robots` leaves the
//! tasks of a scenario unchanged. Domains keep training, calibration and evaluation seeds
//! disjoint: the same `(s, i)` gives unrelated scenarios in different domains.
//!
//! Draw order (task stream): K cluster centres `(U[0,W], U[0,H])`; then per task a cluster
//! index `U{0..K}`, an offset `N(0, σ²)` per axis with σ = sigma_frac · min(W, H), clipped to
//! Ω, and a reward `U[reward_min, reward_max]`. Robot stream: `(U[0,W], U[0,H])` per robot.

use formica_core::{Robot, Scenario, Task, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// A named parameter set (SPEC.md §1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Preset {
    /// 16 robots, 64 tasks, 300 × 200.
    Small,
    /// 256 robots, 4096 tasks, 3000 × 2000.
    Large,
}

/// Every parameter of the generator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScenarioParams {
    /// Swarm size N.
    pub robots: u32,
    /// Task count T.
    pub tasks: usize,
    /// Workspace width W.
    pub width: f32,
    /// Workspace height H.
    pub height: f32,
    /// Cluster count K.
    pub clusters: usize,
    /// σ as a fraction of min(W, H).
    pub sigma_frac: f32,
    /// Lower end of the reward range.
    pub reward_min: f32,
    /// Upper end of the reward range.
    pub reward_max: f32,
    /// Bid regulariser ε.
    pub eps: f32,
    /// Capacity of every robot.
    pub capacity: f32,
}

impl ScenarioParams {
    /// The parameters of a preset.
    pub fn preset(p: Preset) -> Self {
        let small = Self {
            robots: 16,
            tasks: 64,
            width: 300.0,
            height: 200.0,
            clusters: 6,
            sigma_frac: 0.15,
            reward_min: 6.0,
            reward_max: 24.0,
            eps: 0.5,
            capacity: 0.5,
        };
        match p {
            Preset::Small => small,
            Preset::Large => Self {
                robots: 256,
                tasks: 4096,
                width: 3000.0,
                height: 2000.0,
                ..small
            },
        }
    }

    /// The world these parameters describe.
    pub fn world(&self) -> World {
        World {
            width: self.width,
            height: self.height,
            robots: self.robots,
            eps: self.eps,
        }
    }
}

/// Which family of seeds a scenario belongs to; families never share scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Domain {
    /// Evaluation (`eval`, `simulate`, `demo` reports).
    Eval,
    /// Training (`train`).
    Train,
    /// Quantisation calibration (`export`).
    Calib,
}

impl Domain {
    fn tag(self) -> u64 {
        match self {
            Domain::Eval => 0x45_56_41_4c,  // "EVAL"
            Domain::Train => 0x54_52_4e_53, // "TRNS"
            Domain::Calib => 0x43_41_4c_42, // "CALB"
        }
    }
}

/// One scenario: the world, the tasks and the true robot positions (which no robot knows
/// but its own).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioData {
    /// The world.
    pub world: World,
    /// The tasks.
    pub tasks: Vec<Task>,
    /// The robots.
    pub robots: Vec<Robot>,
}

/// A hand-made test scenario on the line y = 0 of a `width` × 1 world (ε = 0.5): tasks of
/// reward 1 at `task_xs`, robots at `(x, capacity)`.
#[cfg(test)]
pub(crate) fn on_a_line(width: f32, task_xs: &[f32], robots: &[(f32, f32)]) -> ScenarioData {
    ScenarioData {
        world: World {
            width,
            height: 1.0,
            robots: robots.len() as u32,
            eps: 0.5,
        },
        tasks: task_xs
            .iter()
            .map(|&x| Task {
                x,
                y: 0.0,
                reward: 1.0,
            })
            .collect(),
        robots: robots
            .iter()
            .map(|&(x, capacity)| Robot {
                x,
                y: 0.0,
                capacity,
            })
            .collect(),
    }
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The 64-bit generator seed of scenario `index` of `seed` in `domain`.
pub fn scenario_seed(domain: Domain, seed: u64, index: u64) -> u64 {
    splitmix64(splitmix64(splitmix64(domain.tag()) ^ seed) ^ index)
}

/// Draws scenario `index` of `seed` in `domain`.
pub fn generate(params: &ScenarioParams, domain: Domain, seed: u64, index: u64) -> ScenarioData {
    let s = scenario_seed(domain, seed, index);
    let mut task_rng = ChaCha8Rng::seed_from_u64(s);
    task_rng.set_stream(1);
    let mut robot_rng = ChaCha8Rng::seed_from_u64(s);
    robot_rng.set_stream(2);
    let (w, h) = (f64::from(params.width), f64::from(params.height));
    let k = params.clusters.max(1);
    let centres: Vec<(f64, f64)> = (0..k)
        .map(|_| {
            (
                task_rng.random_range(0.0..=w),
                task_rng.random_range(0.0..=h),
            )
        })
        .collect();
    let sigma = f64::from(params.sigma_frac) * w.min(h);
    let normal = Normal::new(0.0, sigma.max(0.0))
        .unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("σ = 0 is valid"));
    let (rmin, rmax) = (f64::from(params.reward_min), f64::from(params.reward_max));
    let tasks = (0..params.tasks)
        .map(|_| {
            let (cx, cy) = centres[task_rng.random_range(0..k)];
            let x = (cx + normal.sample(&mut task_rng)).clamp(0.0, w);
            let y = (cy + normal.sample(&mut task_rng)).clamp(0.0, h);
            let reward = if rmax > rmin {
                task_rng.random_range(rmin..rmax)
            } else {
                rmin
            };
            Task {
                x: x as f32,
                y: y as f32,
                reward: reward as f32,
            }
        })
        .collect();
    let robots = (0..params.robots)
        .map(|_| Robot {
            x: robot_rng.random_range(0.0..=w) as f32,
            y: robot_rng.random_range(0.0..=h) as f32,
            capacity: params.capacity,
        })
        .collect();
    ScenarioData {
        world: params.world(),
        tasks,
        robots,
    }
}

impl ScenarioData {
    /// The validated core view of this scenario.
    ///
    /// # Errors
    /// The core's validation errors (bad parameters given on the command line end here).
    pub fn core(&self) -> formica_core::Result<Scenario<'_>> {
        Scenario::new(&self.tasks, self.world)
    }

    /// Bids b_ij as f32, row-major (robot i, task j), computed by the core's bid function.
    pub fn bid_matrix(&self) -> Vec<f32> {
        let eps = self.world.eps;
        self.robots
            .iter()
            .flat_map(|r| {
                self.tasks
                    .iter()
                    .map(move |t| formica_core::bids::bid(r.x, r.y, t, eps))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_scenario_and_domains_differ() {
        let p = ScenarioParams::preset(Preset::Small);
        let a = generate(&p, Domain::Eval, 7, 3);
        assert_eq!(a, generate(&p, Domain::Eval, 7, 3));
        assert_ne!(a.tasks, generate(&p, Domain::Train, 7, 3).tasks);
        assert_ne!(a.tasks, generate(&p, Domain::Eval, 7, 4).tasks);
        assert_eq!(a.tasks.len(), 64);
        assert_eq!(a.robots.len(), 16);
        a.core().expect("generated scenarios are valid");
    }

    #[test]
    fn robot_override_keeps_tasks() {
        let p = ScenarioParams::preset(Preset::Small);
        let q = ScenarioParams { robots: 5, ..p };
        assert_eq!(
            generate(&p, Domain::Eval, 1, 0).tasks,
            generate(&q, Domain::Eval, 1, 0).tasks
        );
    }
}
