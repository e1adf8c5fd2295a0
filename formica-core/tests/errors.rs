//! Bad input gives the exact typed error (issue 2, SPEC.md §1–4), and no input makes the core
//! panic: every refusal of `Scenario::new`, `Robot::check`, `decide` and `decide_prepared`, one
//! by one, then a seeded fuzz over arbitrary f32 bit patterns whose accepted cases must give
//! sane decisions (distinct in-range indices, positive values, load within capacity).

use formica_core::error::{Field, Reason};
use formica_core::{
    decide, decide_prepared, Choice, CompetitionModel, DensityCompetition, Error, Greedy, Robot,
    Scenario, Scratch, Task, World,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WORLD: World = World {
    width: 300.0,
    height: 200.0,
    robots: 16,
    eps: 0.5,
};
const TASK: Task = Task {
    x: 10.0,
    y: 20.0,
    reward: 12.0,
};
const ME: Robot = Robot {
    x: 100.0,
    y: 100.0,
    capacity: 0.5,
};

fn task_err(t: Task, index_in: usize) -> Error {
    let mut tasks = vec![TASK; 3];
    tasks[index_in] = t;
    Scenario::new(&tasks, WORLD).unwrap_err()
}

#[test]
fn bad_task_fields() {
    use Field::*;
    use Reason::*;
    let cases = [
        (
            Task {
                x: f32::NAN,
                ..TASK
            },
            TaskX,
            NotFinite,
        ),
        (
            Task {
                x: f32::INFINITY,
                ..TASK
            },
            TaskX,
            NotFinite,
        ),
        (Task { x: -1.0, ..TASK }, TaskX, Negative),
        (Task { x: 300.5, ..TASK }, TaskX, OutsideWorkspace),
        (
            Task {
                y: f32::NEG_INFINITY,
                ..TASK
            },
            TaskY,
            NotFinite,
        ),
        (Task { y: -0.001, ..TASK }, TaskY, Negative),
        (Task { y: 200.001, ..TASK }, TaskY, OutsideWorkspace),
        (
            Task {
                reward: f32::NAN,
                ..TASK
            },
            TaskReward,
            NotFinite,
        ),
        (
            Task {
                reward: f32::INFINITY,
                ..TASK
            },
            TaskReward,
            NotFinite,
        ),
        (
            Task {
                reward: -6.0,
                ..TASK
            },
            TaskReward,
            NotPositive,
        ),
        (
            Task {
                reward: 0.0,
                ..TASK
            },
            TaskReward,
            NotPositive,
        ),
    ];
    for (t, field, reason) in cases {
        for index in [0, 2] {
            assert_eq!(
                task_err(t, index),
                Error::InvalidTask {
                    index,
                    field,
                    reason
                },
                "{t:?}"
            );
        }
    }
    // the first bad field of the first bad task is reported
    let tasks = [
        TASK,
        Task {
            x: -1.0,
            y: f32::NAN,
            reward: 0.0,
        },
        Task {
            reward: f32::NAN,
            ..TASK
        },
    ];
    assert_eq!(
        Scenario::new(&tasks, WORLD).unwrap_err(),
        Error::InvalidTask {
            index: 1,
            field: TaskX,
            reason: Negative
        }
    );
}

#[test]
fn bad_world_fields() {
    use Field::*;
    use Reason::*;
    let t = [TASK];
    let cases = [
        (
            World {
                width: f32::NAN,
                ..WORLD
            },
            WorldWidth,
            NotFinite,
        ),
        (
            World {
                width: 0.0,
                ..WORLD
            },
            WorldWidth,
            NotPositive,
        ),
        (
            World {
                width: -300.0,
                ..WORLD
            },
            WorldWidth,
            NotPositive,
        ),
        (
            World {
                height: f32::INFINITY,
                ..WORLD
            },
            WorldHeight,
            NotFinite,
        ),
        (
            World {
                height: 0.0,
                ..WORLD
            },
            WorldHeight,
            NotPositive,
        ),
        (World { eps: 0.0, ..WORLD }, WorldEps, NotPositive),
        (World { eps: -0.5, ..WORLD }, WorldEps, NotPositive),
        (
            World {
                eps: f32::NAN,
                ..WORLD
            },
            WorldEps,
            NotFinite,
        ),
        (
            World {
                eps: f32::INFINITY,
                ..WORLD
            },
            WorldEps,
            NotFinite,
        ),
    ];
    for (w, field, reason) in cases {
        assert_eq!(
            Scenario::new(&t, w).unwrap_err(),
            Error::InvalidWorld { field, reason }
        );
        assert_eq!(w.check(), Err(Error::InvalidWorld { field, reason }));
    }
    let zero = World { robots: 0, ..WORLD };
    assert_eq!(Scenario::new(&t, zero).unwrap_err(), Error::ZeroRobots);
    // the world is checked before the tasks
    assert_eq!(Scenario::new(&[], zero).unwrap_err(), Error::ZeroRobots);
    let huge = World {
        width: 1e30,
        height: 1e30,
        ..WORLD
    };
    assert_eq!(Scenario::new(&t, huge).unwrap_err(), Error::DegenerateScale);
}

#[test]
fn task_count_limits() {
    assert_eq!(Scenario::new(&[], WORLD).unwrap_err(), Error::NoTasks);
    let many = vec![TASK; Scenario::MAX_TASKS + 1];
    assert_eq!(
        Scenario::new(&many, WORLD).unwrap_err(),
        Error::TooManyTasks {
            tasks: 65_536,
            capacity: 65_535
        }
    );
    assert!(Scenario::new(&many[1..], WORLD).is_ok());
    // more tasks than the core's const capacity T
    let tasks = vec![TASK; 9];
    let scn = Scenario::new(&tasks, WORLD).unwrap();
    let (mut scratch, mut out) = (Scratch::<8>::new(), Choice::<8>::new());
    let want = Error::TooManyTasks {
        tasks: 9,
        capacity: 8,
    };
    assert_eq!(
        decide(&scn, &ME, &mut Greedy, &mut scratch, &mut out),
        Err(want)
    );
    assert_eq!(
        decide_prepared(&scn, &ME, &Greedy, &mut scratch, &mut out),
        Err(want)
    );
    let (mut scratch, mut out) = (Scratch::<9>::new(), Choice::<9>::new());
    assert_eq!(
        decide(&scn, &ME, &mut Greedy, &mut scratch, &mut out),
        Ok(())
    );
}

#[test]
fn bad_robot_fields() {
    use Field::*;
    use Reason::*;
    let tasks = [TASK];
    let scn = Scenario::new(&tasks, WORLD).unwrap();
    let cases = [
        (Robot { x: f32::NAN, ..ME }, RobotX, NotFinite),
        (Robot { x: -3.0, ..ME }, RobotX, Negative),
        (Robot { x: 301.0, ..ME }, RobotX, OutsideWorkspace),
        (
            Robot {
                y: f32::INFINITY,
                ..ME
            },
            RobotY,
            NotFinite,
        ),
        (Robot { y: -0.1, ..ME }, RobotY, Negative),
        (Robot { y: 250.0, ..ME }, RobotY, OutsideWorkspace),
        (
            Robot {
                capacity: 0.0,
                ..ME
            },
            RobotCapacity,
            NotPositive,
        ),
        (
            Robot {
                capacity: -0.5,
                ..ME
            },
            RobotCapacity,
            NotPositive,
        ),
        (
            Robot {
                capacity: f32::NAN,
                ..ME
            },
            RobotCapacity,
            NotFinite,
        ),
        (
            Robot {
                capacity: f32::INFINITY,
                ..ME
            },
            RobotCapacity,
            NotFinite,
        ),
    ];
    for (r, field, reason) in cases {
        let want = Err(Error::InvalidRobot { field, reason });
        assert_eq!(r.check(&WORLD), want, "{r:?}");
        let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
        assert_eq!(decide(&scn, &r, &mut Greedy, &mut scratch, &mut out), want);
        let mut amf = DensityCompetition::amf_paper();
        assert_eq!(decide(&scn, &r, &mut amf, &mut scratch, &mut out), want);
        assert_eq!(
            decide_prepared(&scn, &r, &amf, &mut scratch, &mut out),
            want
        );
    }
}

#[test]
fn bad_quantile_rule() {
    let tasks = [TASK];
    let scn = Scenario::new(&tasks, WORLD).unwrap();
    let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
    for (level, shift) in [
        (1.01, 1.6),
        (-0.01, 1.6),
        (f32::NAN, 1.6),
        (0.7, f32::NAN),
        (0.7, f32::INFINITY),
    ] {
        let mut m = DensityCompetition::amf_paper();
        m.rule.level = level;
        m.rule.shift = shift;
        assert_eq!(m.prepare(&scn), Err(Error::InvalidParameter));
        assert_eq!(
            decide(&scn, &ME, &mut m, &mut scratch, &mut out),
            Err(Error::InvalidParameter)
        );
    }
}

#[test]
fn errors_display_and_are_errors() {
    let all = [
        Error::ZeroRobots,
        Error::NoTasks,
        Error::TooManyTasks {
            tasks: 9,
            capacity: 8,
        },
        Error::InvalidWorld {
            field: Field::WorldEps,
            reason: Reason::NotPositive,
        },
        Error::InvalidTask {
            index: 3,
            field: Field::TaskReward,
            reason: Reason::NotFinite,
        },
        Error::InvalidRobot {
            field: Field::RobotX,
            reason: Reason::OutsideWorkspace,
        },
        Error::InvalidParameter,
        Error::DegenerateScale,
    ];
    let texts: Vec<String> = all.iter().map(|e| e.to_string()).collect();
    assert_eq!(texts[2], "9 tasks, but this core holds at most 8");
    assert_eq!(texts[4], "task 3: task reward is NaN or infinite");
    assert_eq!(texts[5], "robot x lies outside the workspace");
    for (i, a) in texts.iter().enumerate() {
        assert!(!a.is_empty());
        assert!(
            texts.iter().skip(i + 1).all(|b| a != b),
            "duplicate text {a}"
        );
    }
    let _: &dyn core::error::Error = &all[0];
}

/// [`any_f32`] around a uniform draw from `range`.
fn any_in(rng: &mut ChaCha8Rng, range: core::ops::Range<f32>) -> f32 {
    let plausible = rng.random_range(range);
    any_f32(rng, plausible)
}

/// Mostly plausible, sometimes any bit pattern at all.
fn any_f32(rng: &mut ChaCha8Rng, plausible: f32) -> f32 {
    match rng.random_range(0..60) {
        0 => f32::from_bits(rng.random()),
        1 => [
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            -1.0,
            f32::MAX,
            f32::MIN_POSITIVE,
        ][rng.random_range(0..7)],
        _ => plausible,
    }
}

#[test]
fn fuzz_never_panics_and_accepted_decisions_are_sane() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6675_7a7a);
    let (mut accepted, mut errors) = (0, 0);
    for _ in 0..4_000 {
        let w = rng.random_range(1.0f32..1000.0);
        let h = rng.random_range(1.0f32..1000.0);
        let world = World {
            width: any_f32(&mut rng, w),
            height: any_f32(&mut rng, h),
            robots: if rng.random_bool(0.05) {
                0
            } else {
                rng.random_range(1..1000)
            },
            eps: any_f32(&mut rng, 0.5),
        };
        let n = rng.random_range(0..12);
        let tasks: Vec<Task> = (0..n)
            .map(|_| Task {
                x: any_in(&mut rng, 0.0..w),
                y: any_in(&mut rng, 0.0..h),
                reward: any_in(&mut rng, 6.0..24.0),
            })
            .collect();
        let robot = Robot {
            x: any_in(&mut rng, 0.0..w),
            y: any_in(&mut rng, 0.0..h),
            capacity: any_f32(&mut rng, 0.5),
        };
        let Ok(scn) = Scenario::new(&tasks, world) else {
            errors += 1;
            continue;
        };
        let (mut scratch, mut out) = (Scratch::<12>::new(), Choice::<12>::new());
        for greedy in [true, false] {
            let r = if greedy {
                decide(&scn, &robot, &mut Greedy, &mut scratch, &mut out)
            } else {
                decide(
                    &scn,
                    &robot,
                    &mut DensityCompetition::amf_paper(),
                    &mut scratch,
                    &mut out,
                )
            };
            if r.is_err() {
                errors += 1;
                continue;
            }
            accepted += 1;
            let mut seen = [false; 12];
            let mut load = 0.0f64;
            for &j in out.iter() {
                let j = usize::from(j);
                assert!(j < n && !seen[j]);
                seen[j] = true;
                assert!(scratch.values()[j] > 0.0);
                load += f64::from(scratch.bids()[j]);
            }
            assert!(
                load <= f64::from(robot.capacity),
                "{load} > {}",
                robot.capacity
            );
            // never NaN (an infinite bid, R/ε beyond f32, gives an infinite value, which the
            // knapsack never takes)
            assert!(scratch.values()[..n].iter().all(|v| *v >= 0.0));
        }
    }
    assert!(
        accepted > 1000 && errors > 1000,
        "{accepted} accepted, {errors} refused"
    );
}
