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
//! Capacity stream (a third one, drawn only when `capacity_max` is above `capacity`): each
//! robot's capacity `U[capacity, capacity_max]`, so equal ends draw nothing and give the same
//! bytes as a fixed capacity.
//!
//! Parameters are checked once, where they enter ([`ScenarioParams::validate`], called by
//! every configuration that carries them and by [`try_generate`]): finite, in range, ordered,
//! counts at least 1, sizes within what the host's cores hold. [`generate`] itself assumes
//! valid parameters and never panics on invalid ones (its draws degrade to the range's low end).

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
    /// Capacity of every robot; with [`ScenarioParams::capacity_max`], the low end of the
    /// range each robot's capacity is drawn from.
    pub capacity: f32,
    /// High end of the capacity range (`None`: every robot has `capacity`). Not serialised:
    /// checkpoints embed these parameters in postcard (not self-describing; blobs record the
    /// checkpoint's CRC), so their bytes stay what they were; a checkpoint refuses to record
    /// a range (`checkpoint::CheckpointError::CapacityRange`), and the evaluation JSON writes
    /// it beside `params`.
    #[serde(skip)]
    pub capacity_max: Option<f32>,
}

/// Largest swarm the generator accepts (an evaluation holds N·T bids).
pub const MAX_ROBOTS: u32 = 65_536;
/// What [`generate`] draws at most of tasks, whatever it is asked (one past what any core
/// holds, so the core refuses it; [`ScenarioParams::validate`] refuses it first).
const MAX_GENERATED: usize = formica_core::Scenario::MAX_TASKS + 1;
/// Largest workspace side W or H the generator accepts: keeps |Ω| = W·H and every squared
/// distance far inside f32.
pub const MAX_EXTENT: f32 = 1e6;
/// Largest reward, ε or capacity the generator accepts (sums over the host's largest task
/// count stay far inside f32).
pub const MAX_MAGNITUDE: f32 = 1e6;

/// A scenario parameter refused by [`ScenarioParams::validate`]; names are the command-line
/// spellings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A value outside its range (or not finite).
    #[error("--{name} must be {expected}, got {value}")]
    OutOfRange {
        /// The parameter.
        name: &'static str,
        /// The value given, as text.
        value: String,
        /// What it must be.
        expected: String,
    },
    /// The two ends of a range in the wrong order.
    #[error("--{low} ({low_value}) must not exceed --{high} ({high_value})")]
    Unordered {
        /// The low end's parameter.
        low: &'static str,
        /// Its value.
        low_value: String,
        /// The high end's parameter.
        high: &'static str,
        /// Its value.
        high_value: String,
    },
}

/// `Ok` when `v` is finite and in `[lo, hi]` (`lo` excluded when `open`).
fn in_range(name: &'static str, v: f32, lo: f32, open: bool, hi: f32) -> Result<(), ParamError> {
    let ok = v.is_finite() && v <= hi && if open { v > lo } else { v >= lo };
    if ok {
        Ok(())
    } else {
        Err(ParamError::OutOfRange {
            name,
            value: format!("{v}"),
            expected: format!("finite and in {}{lo}, {hi}]", if open { "(" } else { "[" }),
        })
    }
}

fn count(name: &'static str, v: usize, hi: usize) -> Result<(), ParamError> {
    if (1..=hi).contains(&v) {
        Ok(())
    } else {
        Err(ParamError::OutOfRange {
            name,
            value: v.to_string(),
            expected: format!("between 1 and {hi}"),
        })
    }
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
            capacity_max: None,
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

    /// Checks every parameter: robots in `1..=MAX_ROBOTS`, tasks and clusters in
    /// `1..=HOST_MAX_TASKS` (the host's cores), W and H in `(0, MAX_EXTENT]`, σ-fraction in
    /// `[0, MAX_MAGNITUDE]`, rewards, ε and capacities in `(0, MAX_MAGNITUDE]`, and
    /// `reward_min ≤ reward_max`, `capacity ≤ capacity_max`.
    ///
    /// # Errors
    /// The first refused parameter, with its name and value.
    pub fn validate(&self) -> Result<(), ParamError> {
        use crate::policy::HOST_MAX_TASKS;
        count("robots", self.robots as usize, MAX_ROBOTS as usize)?;
        count("tasks", self.tasks, HOST_MAX_TASKS)?;
        count("clusters", self.clusters, HOST_MAX_TASKS)?;
        in_range("width", self.width, 0.0, true, MAX_EXTENT)?;
        in_range("height", self.height, 0.0, true, MAX_EXTENT)?;
        in_range("sigma-frac", self.sigma_frac, 0.0, false, MAX_MAGNITUDE)?;
        in_range("reward-min", self.reward_min, 0.0, true, MAX_MAGNITUDE)?;
        in_range("reward-max", self.reward_max, 0.0, true, MAX_MAGNITUDE)?;
        in_range("eps", self.eps, 0.0, true, MAX_MAGNITUDE)?;
        let cap_name = if self.capacity_max.is_some() {
            "capacity-min"
        } else {
            "capacity"
        };
        in_range(cap_name, self.capacity, 0.0, true, MAX_MAGNITUDE)?;
        if self.reward_min > self.reward_max {
            return Err(ParamError::Unordered {
                low: "reward-min",
                low_value: format!("{}", self.reward_min),
                high: "reward-max",
                high_value: format!("{}", self.reward_max),
            });
        }
        if let Some(max) = self.capacity_max {
            in_range("capacity-max", max, 0.0, true, MAX_MAGNITUDE)?;
            if self.capacity > max {
                return Err(ParamError::Unordered {
                    low: "capacity-min",
                    low_value: format!("{}", self.capacity),
                    high: "capacity-max",
                    high_value: format!("{max}"),
                });
            }
        }
        Ok(())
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

/// [`generate`] after [`ScenarioParams::validate`].
///
/// # Errors
/// The first parameter [`ScenarioParams::validate`] refuses.
pub fn try_generate(
    params: &ScenarioParams,
    domain: Domain,
    seed: u64,
    index: u64,
) -> Result<ScenarioData, ParamError> {
    params.validate()?;
    Ok(generate(params, domain, seed, index))
}

/// `U[lo, hi]` (`U[lo, hi)` when `half_open`), or `lo` when the range is empty or not finite
/// (only invalid parameters give such ranges: [`ScenarioParams::validate`]).
fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64, half_open: bool) -> f64 {
    let ok = lo.is_finite() && hi.is_finite();
    if ok && half_open && hi > lo {
        rng.random_range(lo..hi)
    } else if ok && !half_open && hi >= lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

/// Draws scenario `index` of `seed` in `domain`. The parameters are assumed valid
/// ([`ScenarioParams::validate`]; [`try_generate`] checks them): invalid ones never panic but
/// give scenarios the core refuses.
pub fn generate(params: &ScenarioParams, domain: Domain, seed: u64, index: u64) -> ScenarioData {
    let s = scenario_seed(domain, seed, index);
    let mut task_rng = ChaCha8Rng::seed_from_u64(s);
    task_rng.set_stream(1);
    let mut robot_rng = ChaCha8Rng::seed_from_u64(s);
    robot_rng.set_stream(2);
    let mut capacity_rng = ChaCha8Rng::seed_from_u64(s);
    capacity_rng.set_stream(3);
    let (w, h) = (f64::from(params.width), f64::from(params.height));
    // invalid sizes (validate) would make these ranges empty: clamp instead of panicking
    let k = params.clusters.clamp(1, crate::policy::HOST_MAX_TASKS);
    let centres: Vec<(f64, f64)> = (0..k)
        .map(|_| {
            (
                uniform(&mut task_rng, 0.0, w, false),
                uniform(&mut task_rng, 0.0, h, false),
            )
        })
        .collect();
    let sigma = f64::from(params.sigma_frac) * w.min(h);
    let sigma = if sigma.is_finite() {
        sigma.max(0.0)
    } else {
        0.0
    };
    let normal =
        Normal::new(0.0, sigma).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("σ = 0 is valid"));
    let (rmin, rmax) = (f64::from(params.reward_min), f64::from(params.reward_max));
    let clip = |v: f64, hi: f64| if hi >= 0.0 { v.clamp(0.0, hi) } else { v };
    let tasks = (0..params.tasks.min(MAX_GENERATED))
        .map(|_| {
            let (cx, cy) = centres
                .get(task_rng.random_range(0..k))
                .copied()
                .unwrap_or_default();
            let x = clip(cx + normal.sample(&mut task_rng), w);
            let y = clip(cy + normal.sample(&mut task_rng), h);
            let reward = uniform(&mut task_rng, rmin, rmax, true);
            Task {
                x: x as f32,
                y: y as f32,
                reward: reward as f32,
            }
        })
        .collect();
    let cap = f64::from(params.capacity);
    let cap_max = params.capacity_max.map_or(cap, f64::from);
    let robots = (0..params.robots.min(MAX_ROBOTS + 1))
        .map(|_| Robot {
            x: uniform(&mut robot_rng, 0.0, w, false) as f32,
            y: uniform(&mut robot_rng, 0.0, h, false) as f32,
            capacity: if cap_max > cap {
                uniform(&mut capacity_rng, cap, cap_max, false) as f32
            } else {
                params.capacity
            },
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
    fn capacity_ranges_draw_from_their_own_stream() {
        let p = ScenarioParams::preset(Preset::Small);
        let a = generate(&p, Domain::Eval, 3, 1);
        // equal ends draw nothing: the same bytes as a fixed capacity
        let same = ScenarioParams {
            capacity_max: Some(p.capacity),
            ..p
        };
        assert_eq!(generate(&same, Domain::Eval, 3, 1), a);
        let q = ScenarioParams {
            capacity: 0.2,
            capacity_max: Some(0.8),
            ..p
        };
        q.validate().unwrap();
        let b = generate(&q, Domain::Eval, 3, 1);
        assert_eq!(a.tasks, b.tasks);
        for (r, s) in a.robots.iter().zip(&b.robots) {
            assert_eq!((r.x, r.y), (s.x, s.y), "positions unchanged");
            assert!((0.2..=0.8).contains(&s.capacity), "{}", s.capacity);
        }
        let caps: Vec<f32> = b.robots.iter().map(|r| r.capacity).collect();
        assert!(caps.iter().any(|c| *c != caps[0]), "{caps:?}");
        assert_eq!(b, generate(&q, Domain::Eval, 3, 1));
        b.core().unwrap();
        // the serialised form (checkpoints) is the one without a range
        let json = serde_json::to_string(&p).unwrap();
        assert!(!json.contains("capacity_max"));
        assert_eq!(serde_json::from_str::<ScenarioParams>(&json).unwrap(), p);
        assert_eq!(
            postcard::to_stdvec(&q).unwrap(),
            postcard::to_stdvec(&ScenarioParams { capacity: 0.2, ..p }).unwrap()
        );
    }

    #[test]
    fn validation_names_the_parameter_and_value() {
        let p = ScenarioParams::preset(Preset::Small);
        p.validate().unwrap();
        ScenarioParams::preset(Preset::Large).validate().unwrap();
        let cases: Vec<(ScenarioParams, &str)> = vec![
            (
                ScenarioParams { width: -5.0, ..p },
                "--width must be finite and in (0, 1000000], got -5",
            ),
            (
                ScenarioParams {
                    width: f32::NAN,
                    ..p
                },
                "--width",
            ),
            (
                ScenarioParams {
                    height: f32::INFINITY,
                    ..p
                },
                "--height",
            ),
            (ScenarioParams { height: 1e30, ..p }, "--height"),
            (
                ScenarioParams {
                    sigma_frac: -1.0,
                    ..p
                },
                "--sigma-frac",
            ),
            (
                ScenarioParams {
                    sigma_frac: f32::NAN,
                    ..p
                },
                "--sigma-frac",
            ),
            (
                ScenarioParams { clusters: 0, ..p },
                "--clusters must be between 1 and",
            ),
            (ScenarioParams { robots: 0, ..p }, "--robots"),
            (ScenarioParams { tasks: 0, ..p }, "--tasks"),
            (
                ScenarioParams {
                    tasks: 100_000,
                    ..p
                },
                "--tasks",
            ),
            (
                ScenarioParams {
                    reward_min: 10.0,
                    reward_max: 5.0,
                    ..p
                },
                "--reward-min (10) must not exceed --reward-max (5)",
            ),
            (
                ScenarioParams {
                    reward_min: 0.0,
                    ..p
                },
                "--reward-min",
            ),
            (ScenarioParams { eps: 0.0, ..p }, "--eps"),
            (ScenarioParams { capacity: 0.0, ..p }, "--capacity must"),
            (
                ScenarioParams {
                    capacity_max: Some(0.1),
                    ..p
                },
                "--capacity-min (0.5) must not exceed --capacity-max (0.1)",
            ),
            (
                ScenarioParams {
                    capacity_max: Some(f32::NAN),
                    ..p
                },
                "--capacity-max",
            ),
        ];
        for (q, msg) in cases {
            let e = q.validate().unwrap_err().to_string();
            assert!(e.starts_with(msg), "{e} (wanted {msg})");
            assert!(try_generate(&q, Domain::Eval, 1, 0).is_err());
            // and the generator itself does not panic on them
            let _ = generate(
                &ScenarioParams {
                    tasks: q.tasks.min(100),
                    robots: q.robots.min(100),
                    ..q
                },
                Domain::Eval,
                1,
                0,
            );
        }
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
