//! The robot side of the mean-field equilibrium (docs/mean-field-equilibrium.md §4–5):
//! the communication-free method `mfe`, the deterministic marginal-value rule over the
//! binned `F_j` (what a learned model that predicts `F_j` deploys), and the teacher API.
//!
//! - [`MfePolicy`] (`mfe`): every robot computes the equilibrium from the task list, N, the
//!   workspace and its capacity ([`super::Equilibrium::compute`], deterministic, so all
//!   robots get the same one), draws an iterate k from the mixture weights with its OWN
//!   randomness (a seed from the method seed and the bits of its own position,
//!   [`formica_core::marginal::robot_seed`]: local, and independent across robots because
//!   their positions are), and plays its best response of iterate k at its own bids. For
//!   speed the host computes the identical equilibrium once per scenario (and each needed
//!   iterate's value functions once) and shares them across robots; every robot would
//!   compute the same thing, so the allocation is the same.
//! - [`MfeDetPolicy`]: core `decide` with [`MarginalValue`] over [`ServedDensities`] (the
//!   equilibrium's binned F_j), optionally with the robot's own [`Noise`].
//! - [`equilibrium_targets`]: the binned F_j per task, as Phase 1 targets.
//!
//! Robots with different capacities: each robot assumes the whole swarm has its own
//! capacity (it knows nothing else), so the host computes one equilibrium per distinct
//! capacity.

use super::{draw_iterate, Equilibrium, MfeConfig, MfeError, ValueFn};
use crate::policy::{Allocation, Policy, PolicyError, RunInfo, HOST_MAX_TASKS};
use crate::scenario::ScenarioData;
use formica_core::decide::DensitySource;
use formica_core::grid::Density;
use formica_core::marginal::{Jitter, MarginalValue, Noise};
use formica_core::{decide_prepared, Choice, Scenario, Scratch};
use std::time::Instant;

/// Per-task densities served as a [`DensitySource`] (the host-computed equilibrium F_j).
/// A task index beyond the list gets an empty density (read as "no competitor").
#[derive(Debug, Clone, Default)]
pub struct ServedDensities(pub Vec<Density>);

impl DensitySource for ServedDensities {
    fn prepare(&mut self, _scn: &Scenario<'_>) -> formica_core::Result<()> {
        Ok(())
    }
    fn density(&self, _scn: &Scenario<'_>, j: usize, out: &mut Density) {
        *out = self
            .0
            .get(j)
            .copied()
            .unwrap_or([0.0; formica_core::grid::BINS]);
    }
}

/// The distinct capacities of the robots, in first-seen order.
fn capacities(scn: &ScenarioData) -> Vec<f32> {
    let mut caps: Vec<f32> = Vec::new();
    for r in &scn.robots {
        if !caps.iter().any(|c| c.to_bits() == r.capacity.to_bits()) {
            caps.push(r.capacity);
        }
    }
    caps
}

fn to_policy_error(e: MfeError) -> PolicyError {
    match e {
        MfeError::Core(c) => PolicyError::Core(c),
        other => PolicyError::Other(other.to_string()),
    }
}

fn status(eq: &Equilibrium) -> String {
    format!(
        "mfe: M={} iterates={} J={:.4} bound={:.4} rel_gap={:.4}",
        eq.virtual_robots(),
        eq.iterates(),
        eq.objective(),
        eq.bound(),
        eq.relative_gap()
    )
}

/// The robots of capacity `cap` play the mixed equilibrium `eq`: each draws its iterate with
/// its own randomness (`seed` and its position) and best-responds at its own bids; their
/// task lists are written into `per_robot`. The value functions of each drawn iterate are
/// built once and shared (every robot would build the same).
///
/// # Errors
/// The core's validation errors.
pub fn play(
    scn: &ScenarioData,
    eq: &Equilibrium,
    cap: f32,
    seed: u64,
    per_robot: &mut [Vec<u16>],
) -> Result<(), PolicyError> {
    let core = scn.core()?;
    let weights = eq.weights().to_vec();
    let mut dp = eq.solver();
    let mut bids = vec![0.0f32; scn.tasks.len()];
    let (mut values, mut out) = (Vec::new(), Vec::new());
    let mut drawn: Vec<(usize, usize)> = scn
        .robots
        .iter()
        .enumerate()
        .filter(|(_, r)| r.capacity.to_bits() == cap.to_bits())
        .map(|(i, r)| (draw_iterate(&weights, seed, r), i))
        .collect();
    drawn.sort_unstable();
    let mut cached: Option<(usize, ValueFn)> = None;
    for (k, i) in drawn {
        let robot = &scn.robots[i];
        for (b, task) in bids.iter_mut().zip(&scn.tasks) {
            *b = formica_core::bids::robot_bid(&core, robot, task);
        }
        let vf = if k == 0 {
            None
        } else {
            if cached.as_ref().is_none_or(|(ck, _)| *ck != k) {
                cached = Some((k, eq.value_fn(k).map_err(to_policy_error)?));
            }
            cached.as_ref().map(|(_, v)| v)
        };
        eq.respond(&bids, cap, vf, &mut dp, &mut values, &mut out);
        if let Some(slot) = per_robot.get_mut(i) {
            *slot = out.iter().map(|&j| j as u16).collect();
        }
    }
    Ok(())
}

/// The communication-free method `mfe` (module header).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MfePolicy {
    /// Frank–Wolfe settings.
    pub config: MfeConfig,
    /// Method seed, mixed with each robot's position for its own randomness.
    pub seed: u64,
}

impl MfePolicy {
    /// The allocation and the equilibria (one per distinct capacity) of one scenario.
    ///
    /// # Errors
    /// The core's validation errors and [`MfeError`]s.
    pub fn run(&self, scn: &ScenarioData) -> Result<(Allocation, Vec<Equilibrium>), PolicyError> {
        let core = scn.core()?;
        for r in &scn.robots {
            r.check(&scn.world)?;
        }
        let mut per_robot = vec![Vec::new(); scn.robots.len()];
        let mut eqs = Vec::new();
        for cap in capacities(scn) {
            let eq = Equilibrium::compute(&core, cap, &self.config).map_err(to_policy_error)?;
            play(scn, &eq, cap, self.seed, &mut per_robot)?;
            eqs.push(eq);
        }
        Ok((Allocation { per_robot }, eqs))
    }
}

impl Policy for MfePolicy {
    fn name(&self) -> &str {
        "mfe"
    }
    fn communication_free(&self) -> bool {
        true
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = Instant::now();
        let (alloc, eqs) = self.run(scn)?;
        let info = RunInfo {
            seconds: start.elapsed().as_secs_f64(),
            gap: eqs.iter().map(Equilibrium::relative_gap).reduce(f64::max),
            status: eqs.first().map(status),
            ..RunInfo::default()
        };
        Ok((alloc, info))
    }
}

/// Core `decide` with [`MarginalValue`] over the equilibrium's binned F_j (module header).
#[derive(Debug, Clone, PartialEq)]
pub struct MfeDetPolicy {
    /// Method name.
    pub name: String,
    /// Frank–Wolfe settings.
    pub config: MfeConfig,
    /// The robot's own perturbation.
    pub noise: Noise,
}

impl MfeDetPolicy {
    /// Runs the rule with densities already computed (one set for all robots).
    ///
    /// # Errors
    /// The core's validation errors.
    pub fn with_densities(
        scn: &ScenarioData,
        densities: Vec<Density>,
        noise: Noise,
    ) -> Result<Allocation, PolicyError> {
        let model = MarginalValue {
            source: ServedDensities(densities),
            noise,
        };
        Self::with_model(scn, model)
    }

    /// The rule with densities already computed and the robot's own [`Jitter`] of σ `sigma`
    /// on ĥ (instead of [`Noise`] on the value).
    ///
    /// # Errors
    /// The core's validation errors.
    pub fn with_jitter(
        scn: &ScenarioData,
        densities: Vec<Density>,
        sigma: f32,
        seed: u64,
    ) -> Result<Allocation, PolicyError> {
        let model = Jitter {
            inner: MarginalValue::new(ServedDensities(densities)),
            sigma,
            seed,
        };
        Self::with_model(scn, model)
    }

    fn with_model<M: formica_core::CompetitionModel>(
        scn: &ScenarioData,
        mut model: M,
    ) -> Result<Allocation, PolicyError> {
        let core = scn.core()?;
        model.prepare(&core)?;
        let mut scratch = Box::new(Scratch::<HOST_MAX_TASKS>::new());
        let mut out = Box::new(Choice::<HOST_MAX_TASKS>::new());
        let mut per_robot = Vec::with_capacity(scn.robots.len());
        for robot in &scn.robots {
            decide_prepared(&core, robot, &model, &mut scratch, &mut out)?;
            per_robot.push(out.to_vec());
        }
        Ok(Allocation { per_robot })
    }
}

impl Policy for MfeDetPolicy {
    fn name(&self) -> &str {
        &self.name
    }
    fn communication_free(&self) -> bool {
        true
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = Instant::now();
        let core = scn.core()?;
        let mut per_robot = vec![Vec::new(); scn.robots.len()];
        let mut gap: Option<f64> = None;
        let mut stat = None;
        for cap in capacities(scn) {
            let eq = Equilibrium::compute(&core, cap, &self.config).map_err(to_policy_error)?;
            gap = Some(gap.unwrap_or(0.0).max(eq.relative_gap()));
            stat.get_or_insert_with(|| status(&eq));
            let alloc = Self::with_densities(scn, eq.densities(), self.noise)?;
            for (i, r) in scn.robots.iter().enumerate() {
                if r.capacity.to_bits() == cap.to_bits() {
                    per_robot[i] = alloc.per_robot[i].clone();
                }
            }
        }
        let info = RunInfo {
            seconds: start.elapsed().as_secs_f64(),
            gap,
            status: stat,
            ..RunInfo::default()
        };
        Ok((Allocation { per_robot }, info))
    }
}

/// Phase 1 teacher targets: per task, the equilibrium's accepted-bid distribution F_j on
/// the 64-bin grid in normalised units, "not taken" in bin 0 (each sums to 1), computed from
/// the scenario's tasks, world and the first robot's capacity (not the robot positions).
///
/// # Errors
/// [`MfeError::NoRobots`] without robots; the core's validation errors; [`MfeError`]s of the
/// run.
pub fn equilibrium_targets(
    scn: &ScenarioData,
    config: &MfeConfig,
) -> Result<Vec<Density>, MfeError> {
    let cap = scn.robots.first().ok_or(MfeError::NoRobots)?.capacity;
    let core = scn.core()?;
    Ok(Equilibrium::compute(&core, cap, config)?.densities())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::evaluate;
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};
    use formica_core::grid::BINS;
    use formica_core::Greedy;

    fn config() -> MfeConfig {
        MfeConfig {
            virtual_robots: 128,
            iterations: 16,
            ..MfeConfig::default()
        }
    }

    fn small(i: u64) -> ScenarioData {
        generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 1, i)
    }

    fn greedy(scn: &ScenarioData) -> Allocation {
        crate::policy::CorePolicy::new("greedy", Greedy)
            .allocate(scn)
            .unwrap()
            .0
    }

    #[test]
    fn mfe_is_feasible_reproducible_and_beats_greedy_on_average() {
        let policy = MfePolicy {
            config: config(),
            seed: 5,
        };
        assert_eq!(policy.name(), "mfe");
        assert!(policy.communication_free());
        let (mut ours, mut theirs) = (0.0, 0.0);
        for i in 0..6 {
            let scn = small(i);
            let bids = scn.bid_matrix();
            let (a, info) = policy.allocate(&scn).unwrap();
            assert_eq!(a, policy.allocate(&scn).unwrap().0);
            for list in &a.per_robot {
                assert!(list.windows(2).all(|w| w[0] < w[1]));
            }
            let gap = info.gap.unwrap();
            assert!((0.0..0.2).contains(&gap), "{gap}");
            assert!(info.status.unwrap().starts_with("mfe: M=128"));
            ours += evaluate(&scn, &bids, &a).unwrap().objective;
            theirs += evaluate(&scn, &bids, &greedy(&scn)).unwrap().objective;
        }
        assert!(ours > theirs, "mfe {ours} vs greedy {theirs}");
    }

    #[test]
    fn no_competition_is_greedy() {
        // every density all in bin 0: nobody else takes anything, v = b, ĥ = 0
        let scn = small(4);
        let mut empty = [0.0f32; BINS];
        empty[0] = 1.0;
        let a = MfeDetPolicy::with_densities(&scn, vec![empty; 64], Noise::NONE).unwrap();
        assert_eq!(a, greedy(&scn));
    }

    #[test]
    fn det_rule_feasible_with_and_without_noise() {
        let scn = small(5);
        let bids = scn.bid_matrix();
        for noise in [
            Noise::NONE,
            Noise {
                sigma: 0.03,
                seed: 1,
            },
        ] {
            let p = MfeDetPolicy {
                name: "mfe-det".into(),
                config: config(),
                noise,
            };
            let (a, info) = p.allocate(&scn).unwrap();
            evaluate(&scn, &bids, &a).unwrap();
            assert!(info.gap.is_some());
        }
        let bad = MfeDetPolicy {
            name: "mfe-det".into(),
            config: config(),
            noise: Noise {
                sigma: -1.0,
                seed: 0,
            },
        };
        assert!(matches!(bad.allocate(&scn), Err(PolicyError::Core(_))));
    }

    #[test]
    fn mixed_capacities_each_get_their_equilibrium() {
        let mut scn = small(6);
        for (i, r) in scn.robots.iter_mut().enumerate() {
            r.capacity = if i % 2 == 0 { 0.5 } else { 0.25 };
        }
        let bids = scn.bid_matrix();
        let (a, eqs) = MfePolicy {
            config: config(),
            seed: 0,
        }
        .run(&scn)
        .unwrap();
        assert_eq!(eqs.len(), 2);
        evaluate(&scn, &bids, &a).unwrap();
    }

    #[test]
    fn teacher_targets() {
        let scn = small(7);
        let d = equilibrium_targets(&scn, &config()).unwrap();
        assert_eq!(d.len(), 64);
        for t in &d {
            assert!((t.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        let core = scn.core().unwrap();
        assert_eq!(
            d,
            Equilibrium::compute(&core, 0.5, &config())
                .unwrap()
                .densities()
        );
        let none = ScenarioData {
            robots: Vec::new(),
            ..scn.clone()
        };
        assert!(matches!(
            equilibrium_targets(&none, &config()),
            Err(MfeError::NoRobots)
        ));
        let bad_world = ScenarioData {
            world: formica_core::World {
                width: f32::NAN,
                ..scn.world
            },
            ..scn
        };
        assert!(matches!(
            equilibrium_targets(&bad_world, &config()),
            Err(MfeError::Core(_))
        ));
    }
}
