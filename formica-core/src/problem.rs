//! The allocation problem as a robot knows it (SPEC.md §1–2): the task list, the workspace,
//! the swarm size, and its own position and capacity.
//!
//! [`Scenario::new`] is the border: it checks every field once and derives the scenario-wide
//! constants (mean reward R̄, characteristic length ℓ = sqrt(|Ω| / N)); after it, nothing in
//! the core fails. Checks, in this order: the world ([`World::check`]), an empty or too long
//! task list, each task in index order (x, y, reward), then the derived constants
//! ([`Error::DegenerateScale`]). R̄ is accumulated in f64 (relative error ≤ T·2⁻⁵³ ≤ 2⁻³⁷
//! before its one rounding to f32); ℓ in f32 (two roundings). Cost O(T).

use crate::error::{Error, Field, Reason, Result};

/// A task: where it is and what it is worth. `#[repr(C)]` (three f32, 12 bytes), so a C
/// caller's task array is read in place (formica-c).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct Task {
    /// x position in workspace units, `0 ≤ x ≤ W`.
    pub x: f32,
    /// y position, `0 ≤ y ≤ H`.
    pub y: f32,
    /// Reward `R_j > 0`.
    pub reward: f32,
}

/// The workspace and the swarm, as every robot knows them.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct World {
    /// Workspace width W.
    pub width: f32,
    /// Workspace height H.
    pub height: f32,
    /// Swarm size N (this robot included).
    pub robots: u32,
    /// Bid regulariser ε (SPEC.md §2: 0.5).
    pub eps: f32,
}

/// One robot: its own position and capacity, the only robot-specific facts it has.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct Robot {
    /// x position, `0 ≤ x ≤ W`.
    pub x: f32,
    /// y position, `0 ≤ y ≤ H`.
    pub y: f32,
    /// Capacity `C_k > 0` on the sum of accepted bids.
    pub capacity: f32,
}

/// A validated task list and world, with the scenario-wide constants derived once.
#[derive(Debug, Clone, Copy)]
pub struct Scenario<'a> {
    tasks: &'a [Task],
    world: World,
    mean_reward: f32,
    ell: f32,
}

fn finite(v: f32, reason_if_not: Reason) -> core::result::Result<f32, Reason> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(reason_if_not)
    }
}

fn positive(v: f32) -> core::result::Result<f32, Reason> {
    let v = finite(v, Reason::NotFinite)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(Reason::NotPositive)
    }
}

fn coordinate(v: f32, max: f32) -> core::result::Result<f32, Reason> {
    let v = finite(v, Reason::NotFinite)?;
    if v < 0.0 {
        Err(Reason::Negative)
    } else if v > max {
        Err(Reason::OutsideWorkspace)
    } else {
        Ok(v)
    }
}

impl World {
    /// Checks the world on its own.
    ///
    /// # Errors
    /// [`Error::InvalidWorld`] for a non-finite or non-positive width, height or ε;
    /// [`Error::ZeroRobots`] for `robots == 0`.
    pub fn check(&self) -> Result<()> {
        let bad = |field| move |reason| Error::InvalidWorld { field, reason };
        positive(self.width).map_err(bad(Field::WorldWidth))?;
        positive(self.height).map_err(bad(Field::WorldHeight))?;
        positive(self.eps).map_err(bad(Field::WorldEps))?;
        if self.robots == 0 {
            return Err(Error::ZeroRobots);
        }
        Ok(())
    }

    /// Workspace area |Ω| = W·H.
    pub fn area(&self) -> f32 {
        self.width * self.height
    }
}

impl Robot {
    /// Checks the robot against a world.
    ///
    /// # Errors
    /// [`Error::InvalidRobot`] for a position that is not finite, negative or outside the
    /// workspace, or a capacity that is not finite and positive.
    pub fn check(&self, world: &World) -> Result<()> {
        let bad = |field| move |reason| Error::InvalidRobot { field, reason };
        coordinate(self.x, world.width).map_err(bad(Field::RobotX))?;
        coordinate(self.y, world.height).map_err(bad(Field::RobotY))?;
        positive(self.capacity).map_err(bad(Field::RobotCapacity))?;
        Ok(())
    }
}

impl<'a> Scenario<'a> {
    /// Largest task count any core accepts: indices are `u16`.
    pub const MAX_TASKS: usize = u16::MAX as usize;

    /// Validates the tasks and the world and derives R̄ and ℓ = sqrt(|Ω| / N).
    ///
    /// # Errors
    /// The errors of [`World::check`], [`Error::NoTasks`], [`Error::TooManyTasks`] beyond
    /// [`Scenario::MAX_TASKS`], [`Error::InvalidTask`] for the first bad task field (a
    /// coordinate that is not finite, negative or beyond W or H; a reward that is not finite
    /// and positive), and [`Error::DegenerateScale`] when |Ω|, ℓ, ℓ/R̄ or R̄/ℓ is 0 or ∞ in f32.
    ///
    /// # Examples
    /// ```
    /// use formica_core::{Scenario, Task, World};
    /// let tasks = [Task { x: 1.0, y: 2.0, reward: 6.0 }, Task { x: 3.0, y: 4.0, reward: 18.0 }];
    /// let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
    /// let s = Scenario::new(&tasks, world)?;
    /// assert_eq!(s.mean_reward(), 12.0);
    /// assert!((s.ell() - 61.237_244).abs() < 1e-4); // sqrt(60000 / 16)
    /// # Ok::<(), formica_core::Error>(())
    /// ```
    pub fn new(tasks: &'a [Task], world: World) -> Result<Self> {
        world.check()?;
        if tasks.is_empty() {
            return Err(Error::NoTasks);
        }
        if tasks.len() > Self::MAX_TASKS {
            return Err(Error::TooManyTasks {
                tasks: tasks.len(),
                capacity: Self::MAX_TASKS,
            });
        }
        let mut sum = 0.0f64;
        for (index, t) in tasks.iter().enumerate() {
            let bad = |field| {
                move |reason| Error::InvalidTask {
                    index,
                    field,
                    reason,
                }
            };
            coordinate(t.x, world.width).map_err(bad(Field::TaskX))?;
            coordinate(t.y, world.height).map_err(bad(Field::TaskY))?;
            positive(t.reward).map_err(bad(Field::TaskReward))?;
            sum += f64::from(t.reward);
        }
        // f64 accumulation keeps R̄ independent of summation order artefacts at T = 4096.
        let mean_reward = (sum / tasks.len() as f64) as f32;
        let area = world.area();
        let ell = libm::sqrtf(area / world.robots as f32);
        let usable = |v: f32| v.is_finite() && v > 0.0;
        if !(usable(area) && usable(ell) && usable(ell / mean_reward) && usable(mean_reward / ell))
        {
            return Err(Error::DegenerateScale);
        }
        Ok(Self {
            tasks,
            world,
            mean_reward,
            ell,
        })
    }

    /// The tasks.
    pub fn tasks(&self) -> &'a [Task] {
        self.tasks
    }

    /// Number of tasks T.
    pub fn len(&self) -> usize {
        self.tasks.len()
    }

    /// Always false: a scenario has at least one task.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Mean reward R̄ over the tasks.
    pub fn mean_reward(&self) -> f32 {
        self.mean_reward
    }

    /// Characteristic length ℓ = sqrt(|Ω| / N).
    pub fn ell(&self) -> f32 {
        self.ell
    }

    /// Factor from bid units to normalised units: `b' = b · ℓ / R̄` (finite and positive).
    pub fn to_normalised(&self) -> f32 {
        self.ell / self.mean_reward
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WORLD: World = World {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };

    #[test]
    fn derived_constants_by_hand() {
        // R̄ = (6 + 24 + 12) / 3 = 14; ℓ = sqrt(300·200 / 16) = sqrt(3750) = 61.237244
        let tasks = [
            Task {
                x: 0.0,
                y: 0.0,
                reward: 6.0,
            },
            Task {
                x: 300.0,
                y: 200.0,
                reward: 24.0,
            },
            Task {
                x: 150.0,
                y: 100.0,
                reward: 12.0,
            },
        ];
        let s = Scenario::new(&tasks, WORLD).unwrap();
        assert_eq!(s.len(), 3);
        assert!(!s.is_empty());
        assert_eq!(s.mean_reward(), 14.0);
        assert!((s.ell() - 61.237_244).abs() < 1e-4);
        // ℓ / R̄ = 61.237244 / 14 = 4.374089
        assert!((s.to_normalised() - 4.374_089).abs() < 1e-5);
        assert_eq!(s.world().area(), 60_000.0);
        assert_eq!(s.tasks(), &tasks);
    }

    #[test]
    fn workspace_corners_are_inside() {
        let tasks = [
            Task {
                x: 300.0,
                y: 200.0,
                reward: 1.0,
            },
            Task {
                x: -0.0,
                y: 0.0,
                reward: 1.0,
            },
        ];
        assert!(Scenario::new(&tasks, WORLD).is_ok());
        let r = Robot {
            x: 300.0,
            y: 0.0,
            capacity: 0.5,
        };
        assert_eq!(r.check(&WORLD), Ok(()));
    }

    #[test]
    fn degenerate_scale() {
        let t = [Task {
            x: 0.0,
            y: 0.0,
            reward: 1.0,
        }];
        // W·H = 1e40 overflows f32
        let huge = World {
            width: 1e20,
            height: 1e20,
            robots: 1,
            eps: 0.5,
        };
        assert_eq!(Scenario::new(&t, huge).unwrap_err(), Error::DegenerateScale);
        // W·H = 1e-60 underflows to 0
        let tiny = World {
            width: 1e-30,
            height: 1e-30,
            robots: 1,
            eps: 0.5,
        };
        assert_eq!(Scenario::new(&t, tiny).unwrap_err(), Error::DegenerateScale);
        // ℓ / R̄ = 1e19 / 1e-30 overflows
        let wide = World {
            width: 1e19,
            height: 1e19,
            robots: 1,
            eps: 0.5,
        };
        let t = [Task {
            x: 0.0,
            y: 0.0,
            reward: 1e-30,
        }];
        assert_eq!(Scenario::new(&t, wide).unwrap_err(), Error::DegenerateScale);
    }
}
