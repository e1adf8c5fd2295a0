//! Property tests (proptest) over the core's public entry points with arbitrary f32 (NaN,
//! ±∞, subnormals, ±0, the extremes and ordinary values mixed) and arbitrary lengths:
//! bids, the scenario border, the AMF density and histograms, quantiles and CDFs, the greedy
//! knapsack, `decide` with every competition model (greedy, AMF, the marginal-value rule, the
//! quantised model at 8 and 16 bits), the quantised model's densities, the blob parser and the
//! marginal rule.
//!
//! Each property: no panic; a typed error or a valid result; the invariants (a choice fits
//! the capacity, ĥ ≥ 0, densities sum to 1, the same input gives the same bytes). The case
//! count and the seed are fixed (`config`), so a run is deterministic and takes seconds in
//! release; a failure prints its shrunk input.

use formica_core::bids::{bid, robot_bid};
use formica_core::blob::Blob;
use formica_core::density::{amf_density, histogram, Amf};
use formica_core::grid::{Density, BINS};
use formica_core::knapsack::greedy_fill;
use formica_core::marginal::{competing_accepted, marginal_value, MarginalValue};
use formica_core::quant::RobotQuantModel;
use formica_core::quantile::{cdf, quantile};
use formica_core::{
    decide, Choice, CompetitionModel, DensityCompetition, Greedy, Robot, Scenario, Scratch, Task,
    World,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};

const ROBOT8: &[u8] = include_bytes!("../../tests/golden/robot-w8a8.fmw");
const ROBOT16: &[u8] = include_bytes!("../../tests/golden/robot-w8a16.fmw");
const TINY: &[u8] = include_bytes!("../../tests/golden/tiny-w8a8.fmw");

/// The choice buffers' capacity: up to 70 tasks are drawn, so `TooManyTasks` is reached.
const T: usize = 64;

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(0x0046_4f52_4d49_4341), // "FORMICA"
        ..Config::default()
    }
}

/// Every class of f32: the whole bit space, the named extremes, and subnormals.
fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => proptest::num::f32::ANY,
        2 => prop::sample::select(vec![
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            f32::EPSILON,
            1e-45,
            -1e-45,
            1e30,
            -1.0,
        ]),
        1 => proptest::num::f32::SUBNORMAL,
        1 => (0u32..0x007f_ffff).prop_map(f32::from_bits),
    ]
}

/// Mostly ordinary values in `lo..hi`, sometimes anything.
fn mostly(lo: f32, hi: f32) -> impl Strategy<Value = f32> {
    prop_oneof![5 => lo..hi, 1 => any_f32()]
}

fn task() -> impl Strategy<Value = Task> {
    (mostly(0.0, 300.0), mostly(0.0, 200.0), mostly(0.1, 30.0)).prop_map(|(x, y, reward)| Task {
        x,
        y,
        reward,
    })
}

fn clean_task() -> impl Strategy<Value = Task> {
    (0.0f32..300.0, 0.0f32..200.0, 0.1f32..30.0).prop_map(|(x, y, reward)| Task { x, y, reward })
}

/// Task lists: mostly all-ordinary (so that most scenarios pass the border and the deeper
/// properties run), otherwise with arbitrary fields anywhere; 0 to 69 tasks.
fn tasks(min: usize) -> impl Strategy<Value = Vec<Task>> {
    prop_oneof![
        3 => prop::collection::vec(clean_task(), min.max(1)..70),
        1 => prop::collection::vec(task(), min..70),
    ]
}

fn world() -> impl Strategy<Value = World> {
    (
        prop_oneof![4 => Just(300.0f32), 1 => any_f32(), 1 => 1e-3f32..1e6],
        prop_oneof![4 => Just(200.0f32), 1 => any_f32(), 1 => 1e-3f32..1e6],
        prop_oneof![4 => 1u32..300, 1 => Just(0u32), 1 => any::<u32>()],
        prop_oneof![4 => Just(0.5f32), 1 => any_f32(), 1 => 1e-6f32..100.0],
    )
        .prop_map(|(width, height, robots, eps)| World {
            width,
            height,
            robots,
            eps,
        })
}

fn robot() -> impl Strategy<Value = Robot> {
    (mostly(0.0, 300.0), mostly(0.0, 200.0), mostly(0.01, 2.0)).prop_map(|(x, y, capacity)| Robot {
        x,
        y,
        capacity,
    })
}

fn density() -> impl Strategy<Value = Density> {
    prop_oneof![
        // arbitrary values, NaN and negative masses included
        prop::array::uniform32(any_f32())
            .prop_flat_map(|a| { prop::array::uniform32(any_f32()).prop_map(move |b| join(a, b)) }),
        // ordinary non-negative masses
        prop::array::uniform32(0.0f32..1.0).prop_flat_map(|a| {
            prop::array::uniform32(0.0f32..1.0).prop_map(move |b| join(a, b))
        }),
    ]
}

fn join(a: [f32; 32], b: [f32; 32]) -> Density {
    let mut d = [0.0f32; BINS];
    d[..32].copy_from_slice(&a);
    d[32..].copy_from_slice(&b);
    d
}

fn is_valid_density(d: &Density) -> bool {
    let s: f32 = d.iter().sum();
    d.iter().all(|m| m.is_finite() && *m >= 0.0) && s > 0.0 && s.is_finite()
}

/// Whether a choice is a set of distinct in-range tasks whose true bids fit the capacity
/// (summed in f64; the knapsack's guarantee is exact arithmetic, f64 sums of ≤ 64 f32 are
/// within a relative 2⁻⁴⁶ of it).
fn fits(scn: &Scenario<'_>, me: &Robot, chosen: &[u16]) -> Result<(), String> {
    let mut seen = [false; T];
    let mut load = 0.0f64;
    for &j in chosen {
        let j = usize::from(j);
        if j >= scn.len() || seen[j] {
            return Err(format!("task {j} out of range or repeated in {chosen:?}"));
        }
        seen[j] = true;
        load += f64::from(robot_bid(scn, me, &scn.tasks()[j]));
    }
    let cap = f64::from(me.capacity);
    if load <= cap * (1.0 + 1e-12) {
        Ok(())
    } else {
        Err(format!("load {load} exceeds capacity {cap}"))
    }
}

/// Runs `decide` twice on fresh models from `make`; checks the two agree bit for bit, the
/// choice fits, and every ĥ is ≥ 0 (or NaN, which `decide` reads as "drop the task").
fn decide_checks<M: CompetitionModel>(
    tasks: &[Task],
    world: World,
    me: &Robot,
    make: impl Fn() -> M,
) -> Result<(), TestCaseError> {
    let Ok(scn) = Scenario::new(tasks, world) else {
        return Ok(());
    };
    let run = || {
        let mut model = make();
        let mut scratch = Box::new(Scratch::<T>::new());
        let mut out = Choice::<T>::new();
        decide(&scn, me, &mut model, &mut scratch, &mut out).map(|()| {
            let h: Vec<u32> = (0..scn.len())
                .map(|j| {
                    let b = robot_bid(&scn, me, &scn.tasks()[j]);
                    model.competing_bid(&scn, j, me, b).to_bits()
                })
                .collect();
            (out.to_vec(), h)
        })
    };
    match (run(), run()) {
        (Ok((c1, h1)), Ok((c2, h2))) => {
            prop_assert_eq!(&c1, &c2, "same input, other choice");
            prop_assert_eq!(&h1, &h2, "same input, other ĥ bits");
            fits(&scn, me, &c1).map_err(TestCaseError::fail)?;
            for (j, h) in h1.iter().enumerate() {
                let h = f32::from_bits(*h);
                prop_assert!(h >= 0.0 || h.is_nan(), "ĥ_{} = {}", j, h);
            }
        }
        (Err(e1), Err(e2)) => {
            prop_assert_eq!(e1, e2);
            prop_assert!(!e1.to_string().is_empty());
        }
        (a, b) => prop_assert!(false, "same input, different outcomes {:?} / {:?}", a, b),
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(1024))]

    #[test]
    fn bids_never_panic_and_are_sane_on_valid_input(
        x in any_f32(), y in any_f32(), t in task(), eps in any_f32()
    ) {
        let b = bid(x, y, &t, eps);
        let valid = x.is_finite() && y.is_finite() && t.x.is_finite() && t.y.is_finite()
            && t.reward.is_finite() && t.reward > 0.0 && eps.is_finite() && eps > 0.0
            && (x - t.x).is_finite() && (y - t.y).is_finite();
        if valid {
            prop_assert!(b >= 0.0 && !b.is_nan(), "bid {} of {:?} from ({}, {}), ε {}", b, t, x, y, eps);
        }
    }

    #[test]
    fn the_scenario_border_refuses_or_accepts_only_valid_tasks(
        tasks in tasks(0), w in world()
    ) {
        match Scenario::new(&tasks, w) {
            Ok(scn) => {
                prop_assert!(!tasks.is_empty());
                for t in scn.tasks() {
                    prop_assert!(t.x >= 0.0 && t.x <= w.width && t.y >= 0.0 && t.y <= w.height);
                    prop_assert!(t.reward.is_finite() && t.reward > 0.0);
                }
                prop_assert!(scn.ell().is_finite() && scn.ell() > 0.0);
                prop_assert!(scn.to_normalised().is_finite() && scn.to_normalised() > 0.0);
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn amf_densities_sum_to_one(tasks in tasks(1), w in world()) {
        if let Ok(scn) = Scenario::new(&tasks, w) {
            for t in scn.tasks() {
                let mut d = [0.0f32; BINS];
                amf_density(&scn, t, &mut d);
                prop_assert!(d.iter().all(|m| m.is_finite() && *m >= 0.0), "{:?}", d);
                let s: f32 = d.iter().sum();
                prop_assert!((s - 1.0).abs() < 1e-4, "AMF density of {:?} sums to {}", t, s);
            }
        }
    }

    #[test]
    fn histograms_sum_to_one_or_are_empty(bids in prop::collection::vec(any_f32(), 0..200)) {
        let mut d = [0.0f32; BINS];
        histogram(bids.iter().copied(), &mut d);
        let s: f32 = d.iter().sum();
        prop_assert!(d.iter().all(|m| m.is_finite() && *m >= 0.0));
        if bids.iter().any(|b| !b.is_nan()) {
            prop_assert!((s - 1.0).abs() < 1e-5, "sums to {}", s);
        } else {
            prop_assert_eq!(s, 0.0);
        }
    }

    #[test]
    fn quantiles_and_cdfs_never_panic_and_stay_in_range(d in density(), q in any_f32(), x in any_f32()) {
        let f = cdf(&d, x);
        prop_assert!((0.0..=1.0).contains(&f), "cdf {}", f);
        let v = quantile(&d, q);
        if is_valid_density(&d) && (0.0..=1.0).contains(&q) {
            prop_assert!(v.is_finite() && v >= 0.0, "quantile({}) = {}", q, v);
            // monotone in q
            let w = quantile(&d, (q + 0.25).min(1.0));
            prop_assert!(w >= v, "Q({}) = {} > Q(+0.25) = {}", q, v, w);
        }
    }

    #[test]
    fn the_knapsack_takes_only_candidates_within_capacity(
        vw in prop::collection::vec((any_f32(), mostly(0.0, 1.0)), 0..80),
        capacity in mostly(0.0, 2.0),
    ) {
        let (values, weights): (Vec<f32>, Vec<f32>) = vw.into_iter().unzip();
        let mut order = vec![0u16; values.len()];
        let mut out = heapless::Vec::<u16, 80>::new();
        let load = greedy_fill(&values, &weights, capacity, &mut order, &mut out);
        let mut seen = [false; 80];
        let mut sum = 0.0f64;
        for &j in &out {
            let j = usize::from(j);
            prop_assert!(j < values.len() && !seen[j]);
            seen[j] = true;
            let (v, w) = (values[j], weights[j]);
            prop_assert!(v.is_finite() && v > 0.0 && w.is_finite() && w > 0.0 && w <= capacity);
            sum += f64::from(w);
        }
        if out.is_empty() {
            prop_assert_eq!(load, 0.0);
        } else {
            prop_assert!(sum <= f64::from(capacity) * (1.0 + 1e-12), "{} > {}", sum, capacity);
            prop_assert!(load <= capacity, "load {} > {}", load, capacity);
        }
        // the same input gives the same choice
        let mut again = heapless::Vec::<u16, 80>::new();
        greedy_fill(&values, &weights, capacity, &mut order, &mut again);
        prop_assert_eq!(out, again);
    }

    #[test]
    fn the_marginal_rule_never_panics_and_stays_in_range(
        d in density(), x in any_f32(), robots in prop_oneof![0u32..40, any::<u32>()]
    ) {
        let h = competing_accepted(&d, x, robots);
        let v = marginal_value(&d, x, robots);
        if x > 0.0 {
            // +∞ is read as f32::MAX
            prop_assert!(h.is_finite() && h >= 0.0, "ĥ' {}", h);
            prop_assert!(v.is_finite() && (0.0..=x).contains(&v), "v {} for x {}", v, x);
        } else {
            prop_assert_eq!(h, 0.0);
        }
    }

    #[test]
    fn the_blob_parser_refuses_with_a_typed_error(
        bytes in prop_oneof![
            prop::collection::vec(any::<u8>(), 0..600),
            // the real blobs, cut and with a byte changed
            (0usize..3, any::<prop::sample::Index>(), any::<prop::sample::Index>(), any::<u8>())
                .prop_map(|(k, cut, at, b)| {
                    let base = [TINY, ROBOT8, ROBOT16][k];
                    let mut v = base[..cut.index(base.len() + 1)].to_vec();
                    if !v.is_empty() {
                        let i = at.index(v.len());
                        v[i] ^= b;
                    }
                    v
                }),
        ]
    ) {
        match Blob::parse(&bytes) {
            Ok(b) => prop_assert!(b.act_bits() == 8 || b.act_bits() == 16),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}

/// The quantised model's densities on a scenario: finite, non-negative masses summing to 1
/// (to the rounding of its Q16 softmax), the same bits on a second, fresh model.
fn quant_densities<A: formica_core::quant::Activation>(
    blob: &[u8],
    scn: &Scenario<'_>,
) -> Result<(), TestCaseError> {
    use formica_core::DensitySource;
    let run = || -> Result<Vec<u32>, TestCaseError> {
        let mut m = RobotQuantModel::<A>::from_bytes(blob)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        m.prepare(scn)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut bits = Vec::new();
        for j in 0..scn.len() {
            let mut d = [0.0f32; BINS];
            m.density(scn, j, &mut d);
            prop_assert!(
                d.iter().all(|v| v.is_finite() && *v >= 0.0),
                "task {}: {:?}",
                j,
                d
            );
            let s: f32 = d.iter().sum();
            prop_assert!((s - 1.0).abs() < 1e-3, "task {}: masses sum to {}", j, s);
            bits.extend(d.iter().map(|v| v.to_bits()));
        }
        Ok(bits)
    };
    prop_assert_eq!(run()?, run()?);
    Ok(())
}

proptest! {
    #![proptest_config(config(128))]

    #[test]
    fn the_quantised_model_gives_densities_that_sum_to_one(tasks in tasks(1), w in world()) {
        if let Ok(scn) = Scenario::new(&tasks, w) {
            quant_densities::<i8>(ROBOT8, &scn)?;
            quant_densities::<i16>(ROBOT16, &scn)?;
        }
    }
}

proptest! {
    // each case runs up to five whole decisions (two with the quantised model per width)
    #![proptest_config(config(256))]

    #[test]
    fn decide_with_every_model_is_typed_fits_and_repeats(
        tasks in tasks(0), w in world(), me in robot()
    ) {
        decide_checks(&tasks, w, &me, || Greedy)?;
        decide_checks(&tasks, w, &me, DensityCompetition::amf_paper)?;
        decide_checks(&tasks, w, &me, || MarginalValue::new(Amf))?;
        decide_checks(&tasks, w, &me, || {
            RobotQuantModel::<i16>::from_bytes(ROBOT16).expect("golden blob").deployed()
        })?;
        decide_checks(&tasks, w, &me, || {
            RobotQuantModel::<i8>::from_bytes(ROBOT8).expect("golden blob").deployed()
        })?;
    }
}
