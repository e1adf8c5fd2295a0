//! The roster: a robot's own ID and the swarm size it believes in (docs/ids.md §1).
//!
//! Anonymous rules ([`crate::decide()`] and everything behind [`crate::CompetitionModel`]) take a
//! [`crate::World`] and a [`crate::Robot`], and neither carries an ID: an anonymous method
//! cannot read the ID even by mistake, because it never receives it. ID-aware rules
//! ([`crate::id_deal`]) take a [`Roster`] as an extra argument. The type is the proof of
//! anonymity.
//!
//! A roster is checked once at the border ([`Roster::check`]) against the world the robot
//! works in: the ID must lie in `0..N`, the roster's N must equal the world's N, and an ID rule
//! needs at least two robots (a swarm of one has nobody to share the tasks with). Duplicate IDs
//! cannot be seen by one robot alone; [`check_unique`] finds them in a list (a scenario or
//! roster file), with no allocation, in O(n²) comparisons (the host checks long lists with a
//! hash set instead).

use crate::problem::World;
use core::fmt;

/// What a robot knows about the roster: its own ID and the swarm size N.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Roster {
    /// This robot's ID, `0 ≤ id < robots`.
    pub id: u32,
    /// The swarm size N the robot believes in (this robot included).
    pub robots: u32,
}

/// Why a roster cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum RosterError {
    /// The roster says the swarm has no robots.
    ZeroRobots,
    /// The rule needs more robots than the roster has (a swarm of one has no one to share with).
    TooFewRobots {
        /// N of the roster.
        robots: u32,
        /// What the rule needs.
        needed: u32,
    },
    /// The ID does not lie in `0..N`.
    IdOutOfRange {
        /// The ID.
        id: u32,
        /// N of the roster.
        robots: u32,
    },
    /// The roster's N differs from the world's N.
    SwarmSizeMismatch {
        /// N of the roster.
        roster: u32,
        /// N of the world.
        world: u32,
    },
    /// Two robots carry the same ID.
    DuplicateId {
        /// The ID.
        id: u32,
        /// Position of its first holder in the list.
        first: usize,
        /// Position of its second holder.
        second: usize,
    },
}

impl Roster {
    /// The fewest robots an ID rule accepts.
    pub const MIN_ROBOTS: u32 = 2;

    /// Checks the roster against the world, for a rule that needs at least `needed` robots.
    ///
    /// # Errors
    /// [`RosterError::ZeroRobots`], [`RosterError::TooFewRobots`] (N < `needed`),
    /// [`RosterError::IdOutOfRange`] (id ≥ N), [`RosterError::SwarmSizeMismatch`]
    /// (N ≠ `world.robots`), in this order.
    ///
    /// # Examples
    /// ```
    /// use formica_core::roster::{Roster, RosterError};
    /// use formica_core::World;
    /// let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
    /// assert_eq!(Roster { id: 3, robots: 16 }.check(&world, 2), Ok(()));
    /// assert_eq!(
    ///     Roster { id: 16, robots: 16 }.check(&world, 2),
    ///     Err(RosterError::IdOutOfRange { id: 16, robots: 16 })
    /// );
    /// ```
    pub fn check(&self, world: &World, needed: u32) -> Result<(), RosterError> {
        if self.robots == 0 {
            return Err(RosterError::ZeroRobots);
        }
        if self.robots < needed {
            return Err(RosterError::TooFewRobots {
                robots: self.robots,
                needed,
            });
        }
        if self.id >= self.robots {
            return Err(RosterError::IdOutOfRange {
                id: self.id,
                robots: self.robots,
            });
        }
        if self.robots != world.robots {
            return Err(RosterError::SwarmSizeMismatch {
                roster: self.robots,
                world: world.robots,
            });
        }
        Ok(())
    }
}

/// Checks that no ID appears twice in `ids` (O(n²), no allocation).
///
/// # Errors
/// [`RosterError::DuplicateId`] for the first repeated ID (by its second holder's position).
///
/// # Examples
/// ```
/// use formica_core::roster::{check_unique, RosterError};
/// assert_eq!(check_unique(&[0, 2, 1]), Ok(()));
/// assert_eq!(
///     check_unique(&[0, 2, 1, 2]),
///     Err(RosterError::DuplicateId { id: 2, first: 1, second: 3 })
/// );
/// ```
pub fn check_unique(ids: &[u32]) -> Result<(), RosterError> {
    for (second, &id) in ids.iter().enumerate() {
        let earlier = ids.get(..second).unwrap_or_default();
        if let Some(first) = earlier.iter().position(|&e| e == id) {
            return Err(RosterError::DuplicateId { id, first, second });
        }
    }
    Ok(())
}

impl fmt::Display for RosterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            RosterError::ZeroRobots => f.write_str("the roster has zero robots"),
            RosterError::TooFewRobots { robots, needed } => write!(
                f,
                "an ID rule needs at least {needed} robots, the roster has {robots}"
            ),
            RosterError::IdOutOfRange { id, robots } => {
                write!(f, "robot ID {id} is not below the swarm size {robots}")
            }
            RosterError::SwarmSizeMismatch { roster, world } => {
                write!(f, "the roster says {roster} robots, the world says {world}")
            }
            RosterError::DuplicateId { id, first, second } => {
                write!(f, "robots {first} and {second} both carry ID {id}")
            }
        }
    }
}

impl core::error::Error for RosterError {}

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
    fn every_refusal_has_its_error() {
        let ok = Roster { id: 15, robots: 16 };
        assert_eq!(ok.check(&WORLD, 2), Ok(()));
        assert_eq!(
            Roster { id: 0, robots: 0 }.check(&WORLD, 2),
            Err(RosterError::ZeroRobots)
        );
        let one = World { robots: 1, ..WORLD };
        assert_eq!(
            Roster { id: 0, robots: 1 }.check(&one, 2),
            Err(RosterError::TooFewRobots {
                robots: 1,
                needed: 2
            })
        );
        assert_eq!(Roster { id: 0, robots: 1 }.check(&one, 1), Ok(()));
        assert_eq!(
            Roster {
                id: u32::MAX,
                robots: 16
            }
            .check(&WORLD, 2),
            Err(RosterError::IdOutOfRange {
                id: u32::MAX,
                robots: 16
            })
        );
        assert_eq!(
            Roster { id: 3, robots: 12 }.check(&WORLD, 2),
            Err(RosterError::SwarmSizeMismatch {
                roster: 12,
                world: 16
            })
        );
    }

    #[test]
    fn duplicates_are_found_at_their_second_holder() {
        assert_eq!(check_unique(&[]), Ok(()));
        assert_eq!(check_unique(&[7]), Ok(()));
        assert_eq!(
            check_unique(&[5, 5]),
            Err(RosterError::DuplicateId {
                id: 5,
                first: 0,
                second: 1
            })
        );
        assert_eq!(
            check_unique(&[1, 2, 3, 4, 1, 2]),
            Err(RosterError::DuplicateId {
                id: 1,
                first: 0,
                second: 4
            })
        );
    }
}
