//! `decide` end to end (SPEC.md §2–4) on seeded uniform scenarios of the small and large
//! preset shapes:
//!
//! - every robot's choice is feasible and equals the SPEC §4 greedy recomputed from f64 bids;
//! - at both presets the AMF ĥ is 0 for every task (Q(0.7) ≈ 0.80 · R_j/R̄ at N = 16 and
//!   0.20 · R_j/R̄ at N = 256, below Δb' = 1.6; FINDINGS.md), so `amf` decides exactly as
//!   `greedy`;
//! - a custom density source goes through `DensityCompetition` with the conversion
//!   `ĥ = max(0, Q(q_h) − Δb') · R̄/ℓ` (hand-computed for a one-bin density).

use formica_core::grid::{Density, BINS, EDGES};
use formica_core::{
    decide, decide_prepared, Choice, CompetitionModel, DensityCompetition, DensitySource, Greedy,
    QuantileRule, Robot, Scenario, Scratch, Task, World,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn uniform_scenario(rng: &mut ChaCha8Rng, world: World, tasks: usize) -> (Vec<Task>, Vec<Robot>) {
    let t = (0..tasks)
        .map(|_| Task {
            x: rng.random_range(0.0..world.width),
            y: rng.random_range(0.0..world.height),
            reward: rng.random_range(6.0..24.0),
        })
        .collect();
    let r = (0..world.robots)
        .map(|_| Robot {
            x: rng.random_range(0.0..world.width),
            y: rng.random_range(0.0..world.height),
            capacity: 0.5,
        })
        .collect();
    (t, r)
}

/// The SPEC §4 greedy with ĥ = 0 from f64 bids: order by bid descending (ratio 1 for all),
/// then lower index; take what fits.
fn greedy_reference(tasks: &[Task], r: &Robot, eps: f64) -> Vec<u16> {
    let mut bids: Vec<(usize, f64)> = tasks
        .iter()
        .enumerate()
        .map(|(j, t)| {
            let d = (f64::from(r.x) - f64::from(t.x)).hypot(f64::from(r.y) - f64::from(t.y));
            (j, f64::from(t.reward) / (d + eps))
        })
        .filter(|&(_, b)| b <= f64::from(r.capacity))
        .collect();
    bids.sort_by(|a, b| b.1.partial_cmp(&a.1).unwrap().then(a.0.cmp(&b.0)));
    let mut load = 0.0;
    let mut out = Vec::new();
    for (j, b) in bids {
        if load + b <= f64::from(r.capacity) {
            load += b;
            out.push(j as u16);
        }
    }
    out
}

/// Runs `scenarios` uniform scenarios and checks the first `robots` robots of each.
fn run_preset<const T: usize>(world: World, tasks: usize, scenarios: u64, robots: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6465_6369 + u64::from(world.robots));
    let mut scratch = Box::new(Scratch::<T>::new());
    let (mut a, mut b) = (Box::new(Choice::<T>::new()), Box::new(Choice::<T>::new()));
    let mut taken = 0usize;
    for _ in 0..scenarios {
        let (ts, rs) = uniform_scenario(&mut rng, world, tasks);
        let scn = Scenario::new(&ts, world).unwrap();
        let mut amf = DensityCompetition::amf_paper();
        amf.prepare(&scn).unwrap();
        for r in rs.iter().take(robots) {
            decide(&scn, r, &mut Greedy, &mut scratch, &mut a).unwrap();
            let load: f64 = a
                .iter()
                .map(|&j| f64::from(scratch.bids()[usize::from(j)]))
                .sum();
            assert!(load <= 0.5);
            // f64 bids differ from f32 ones by ~1e-7 relative: the orders agree unless two bids
            // are within that of each other or of the remaining capacity (never at this seed)
            assert_eq!(a.as_slice(), greedy_reference(&ts, r, 0.5).as_slice());
            decide_prepared(&scn, r, &amf, &mut scratch, &mut b).unwrap();
            assert_eq!(a.as_slice(), b.as_slice(), "amf differs from greedy");
            taken += a.len();
        }
    }
    assert!(taken > 0);
}

#[test]
fn small_preset_amf_equals_greedy() {
    let world = World {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };
    run_preset::<64>(world, 64, 20, 16);
}

#[test]
fn large_preset_amf_equals_greedy() {
    let world = World {
        width: 3000.0,
        height: 2000.0,
        robots: 256,
        eps: 0.5,
    };
    run_preset::<4096>(world, 4096, 1, 32);
}

/// All mass in bin 40, for every task.
struct OneBin;
impl DensitySource for OneBin {
    fn prepare(&mut self, _scn: &Scenario<'_>) -> formica_core::Result<()> {
        Ok(())
    }
    fn density(&self, _scn: &Scenario<'_>, _j: usize, out: &mut Density) {
        *out = [0.0; BINS];
        out[40] = 1.0;
    }
}

#[test]
fn custom_density_source_through_the_rule() {
    // Q(0.7) of a one-bin density is e_40 · (e_41/e_40)^0.7 = 0.02 · 3200^(40.7/64) = 3.38912;
    // ĥ' = 3.38912 − 1.6 = 1.78912; ℓ = sqrt(60000/16) = 61.2372, R̄ = 10 (all rewards 10):
    // ĥ = 1.78912 · 10/61.2372 = 0.292161.
    let q = 0.02f64 * 3200f64.powf(40.7 / 64.0);
    assert!((q - f64::from(EDGES[40]) * (f64::from(EDGES[41] / EDGES[40])).powf(0.7)).abs() < 1e-5);
    let h = (q - 1.6) * 10.0 / 3750f64.sqrt();
    assert!((h - 0.292_161).abs() < 1e-5, "{h}");

    let world = World {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };
    let tasks = [
        Task {
            x: 10.0,
            y: 0.0,
            reward: 10.0,
        }, // b = 10/10.5 = 0.9524 > C: no candidate
        Task {
            x: 20.0,
            y: 0.0,
            reward: 10.0,
        }, // b = 10/20.5 = 0.4878: v = 0.1956
        Task {
            x: 30.0,
            y: 0.0,
            reward: 10.0,
        }, // b = 10/30.5 = 0.3279: v = 0.0357
        Task {
            x: 40.0,
            y: 0.0,
            reward: 10.0,
        }, // b = 10/40.5 = 0.2469 < ĥ: v = 0
    ];
    let scn = Scenario::new(&tasks, world).unwrap();
    let me = Robot {
        x: 0.0,
        y: 0.0,
        capacity: 0.75,
    };
    let mut m = DensityCompetition {
        source: OneBin,
        rule: QuantileRule::PAPER,
    };
    let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
    decide(&scn, &me, &mut m, &mut scratch, &mut out).unwrap();
    let b = [10.0 / 10.5, 10.0 / 20.5, 10.0 / 30.5, 10.0 / 40.5];
    for (j, (&bj, &got)) in b.iter().zip(scratch.values()).enumerate() {
        let want = (bj - h).max(0.0);
        assert!(
            (f64::from(got) - want).abs() < 2e-5,
            "task {j}: {got} vs {want}"
        );
    }
    // C = 0.75. Candidates 1 (ratio 0.405) and 2 (ratio 0.115); 1 + 2 would load
    // 0.8157 > 0.75, and 3 has no value left: only task 1.
    assert_eq!(out.as_slice(), &[1]);
    // Greedy (ĥ = 0): 1 (load 0.4878), 2 (0.8157 > 0.75, skipped), 3 (0.7347): tasks 1 and 3.
    decide(&scn, &me, &mut Greedy, &mut scratch, &mut out).unwrap();
    assert_eq!(out.as_slice(), &[1, 3]);
}
