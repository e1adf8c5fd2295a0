//! The allocation problem as a robot knows it (SPEC.md §1–2): the task list, the workspace,
//! the swarm size, and its own position and capacity.
//!
//! [`Scenario::new`] is the border: it checks every field once and derives the scenario-wide
//! constants (mean reward R̄, characteristic length ℓ); after it, nothing in the core fails.

use crate::error::{Error, Field, Reason, Result};

/// A task: where it is and what it is worth.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
    /// [`Error::NoTasks`], [`Error::TooManyTasks`] beyond [`Scenario::MAX_TASKS`],
    /// [`Error::InvalidTask`] for the first bad task field, and the errors of [`World::check`].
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
        let ell = libm::sqrtf(world.area() / world.robots as f32);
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

    /// Factor from bid units to normalised units: `b' = b · ℓ / R̄`.
    pub fn to_normalised(&self) -> f32 {
        self.ell / self.mean_reward
    }
}
