//! Communication-free allocation for robots that know their IDs (docs/ids.md).
//!
//! - [`RosterAssignment`]: which ID each robot of a scenario carries and the swarm size N the
//!   robots believe in. The generator numbers robots by their index (robot k of
//!   `scenario.robots` carries ID k, [`RosterAssignment::by_index`]); a roster read from a
//!   file is checked by [`RosterAssignment::validate`] (length, ID ≥ N, duplicate IDs: typed
//!   [`IdsError`]). The fault experiments ([`faults`]) build wrong rosters on purpose and
//!   hand them to the policies' `allocate_with`, which never check uniqueness (no robot can).
//! - [`IdDealPolicy`] (`id-deal`): every robot runs the core's
//!   [`formica_core::id_deal::id_deal`] with its own roster entry.
//! - [`br::IdBrPolicy`] (`id-br`): the per-ID best-response equilibrium on a shared virtual
//!   swarm, each robot then best-responds at its own bids.
//!
//! A robot whose roster entry is refused (ID ≥ N, N < 2) falls back to greedy (SPEC.md §4)
//! and keeps working; the policies count such robots in `RunInfo::status`.
//!
//! - [`WithRoster`]: an ID method with a roster given from outside (`eval --roster FILE`):
//!   each scenario's roster is checked first ([`RosterAssignment::validate`]), and a roster
//!   that does not fit the scenario is a [`PolicyError`] naming why, never a silent fallback.

pub mod br;
pub mod faults;
pub mod learn;

use crate::policy::{Allocation, Policy, PolicyError, RunInfo, HOST_MAX_TASKS};
use crate::scenario::ScenarioData;
use formica_core::id_deal::{id_deal, DealConfig, DealScratch};
use formica_core::roster::{Roster, RosterError};
use formica_core::{decide_prepared, Choice, Greedy, Robot, Scenario, Scratch};
use std::collections::HashMap;
use std::time::Instant;

/// Why a roster does not fit a scenario.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdsError {
    /// The roster lists another number of robots than the scenario has.
    #[error("the roster lists {roster} robots, the scenario has {scenario}")]
    Length {
        /// Entries in the roster.
        roster: usize,
        /// Robots in the scenario.
        scenario: usize,
    },
    /// A roster entry is refused by the core.
    #[error("robot {robot}: {source}")]
    Roster {
        /// The robot (its index in the scenario).
        robot: usize,
        /// The core's reason.
        source: RosterError,
    },
    /// Two robots carry the same ID.
    #[error("robots {first} and {second} both carry ID {id}")]
    DuplicateId {
        /// The ID.
        id: u32,
        /// The first holder.
        first: usize,
        /// The second holder.
        second: usize,
    },
    /// The roster text does not parse.
    #[error("roster file: {0}")]
    Parse(String),
}

/// The IDs of a scenario's robots and the swarm size they believe in.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RosterAssignment {
    /// The swarm size N every robot believes in.
    pub robots: u32,
    /// `ids[k]`: the ID of robot k of the scenario.
    pub ids: Vec<u32>,
}

impl RosterAssignment {
    /// Robot k carries ID k, N = the scenario's N (the generator's numbering).
    pub fn by_index(scn: &ScenarioData) -> Self {
        Self {
            robots: scn.world.robots,
            ids: (0..scn.robots.len() as u32).collect(),
        }
    }

    /// The roster entry of robot k (`None` beyond the list).
    pub fn entry(&self, k: usize) -> Option<Roster> {
        self.ids.get(k).map(|&id| Roster {
            id,
            robots: self.robots,
        })
    }

    /// Checks a roster for `scn`: one entry per robot, every entry valid for an ID rule
    /// against the scenario's world, no ID twice.
    ///
    /// # Errors
    /// [`IdsError::Length`], [`IdsError::Roster`] (ID ≥ N, N < 2, N ≠ the world's N),
    /// [`IdsError::DuplicateId`].
    pub fn validate(&self, scn: &ScenarioData) -> Result<(), IdsError> {
        if self.ids.len() != scn.robots.len() {
            return Err(IdsError::Length {
                roster: self.ids.len(),
                scenario: scn.robots.len(),
            });
        }
        let mut seen: HashMap<u32, usize> = HashMap::with_capacity(self.ids.len());
        for (k, &id) in self.ids.iter().enumerate() {
            Roster {
                id,
                robots: self.robots,
            }
            .check(&scn.world, Roster::MIN_ROBOTS)
            .map_err(|source| IdsError::Roster { robot: k, source })?;
            if let Some(&first) = seen.get(&id) {
                return Err(IdsError::DuplicateId {
                    id,
                    first,
                    second: k,
                });
            }
            seen.insert(id, k);
        }
        Ok(())
    }

    /// Reads a roster from JSON (`{"robots": N, "ids": [...]}`) and validates it for `scn`.
    ///
    /// # Errors
    /// [`IdsError::Parse`] for text that is not such a JSON object, else those of
    /// [`Self::validate`].
    pub fn from_json(text: &str, scn: &ScenarioData) -> Result<Self, IdsError> {
        let r: Self = serde_json::from_str(text).map_err(|e| IdsError::Parse(e.to_string()))?;
        r.validate(scn)?;
        Ok(r)
    }
}

/// An ID method that takes its roster from outside ([`WithRoster`]).
pub trait IdPolicy: Policy {
    /// The allocation with `roster`, and the robots that fell back to greedy.
    ///
    /// # Errors
    /// The method's own.
    fn allocate_roster(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<(Allocation, usize), PolicyError>;
}

impl IdPolicy for IdDealPolicy {
    fn allocate_roster(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<(Allocation, usize), PolicyError> {
        self.allocate_with(scn, roster)
    }
}

/// An ID method with a fixed roster (robot k of every scenario carries `roster.ids[k]` and
/// believes in `roster.robots`), checked against each scenario before the method runs.
#[derive(Debug, Clone)]
pub struct WithRoster<P> {
    inner: P,
    roster: std::sync::Arc<RosterAssignment>,
}

impl<P> WithRoster<P> {
    /// `inner` with `roster`.
    pub fn new(inner: P, roster: std::sync::Arc<RosterAssignment>) -> Self {
        Self { inner, roster }
    }
}

impl<P: IdPolicy> Policy for WithRoster<P> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn communication_free(&self) -> bool {
        true
    }
    /// # Errors
    /// [`PolicyError::Other`] (`roster: …`) if the roster does not fit the scenario (another
    /// number of robots, an ID ≥ N, N < 2 or another N than the world's, an ID twice), else
    /// the method's own.
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = Instant::now();
        self.roster
            .validate(scn)
            .map_err(|e| PolicyError::Other(format!("roster: {e}")))?;
        let (alloc, fallbacks) = self.inner.allocate_roster(scn, &self.roster)?;
        Ok((
            alloc,
            RunInfo {
                seconds: start.elapsed().as_secs_f64(),
                status: Some(format!(
                    "{}: the given roster; {fallbacks} robots fell back to greedy",
                    self.inner.name()
                )),
                ..RunInfo::default()
            },
        ))
    }
}

/// The world as the robots believe it: the scenario's, with the roster's N.
pub fn believed_world(scn: &ScenarioData, roster: &RosterAssignment) -> formica_core::World {
    formica_core::World {
        robots: roster.robots.max(1),
        ..scn.world
    }
}

/// The greedy decision of one robot (the fallback of a robot whose roster is refused).
///
/// # Errors
/// The core's validation errors.
pub fn greedy_decision(core: &Scenario<'_>, robot: &Robot) -> Result<Vec<u16>, PolicyError> {
    let mut scratch = Box::new(Scratch::<HOST_MAX_TASKS>::new());
    let mut out = Box::new(Choice::<HOST_MAX_TASKS>::new());
    decide_prepared(core, robot, &Greedy, &mut scratch, &mut out)?;
    Ok(out.to_vec())
}

/// `id-deal` (module header).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IdDealPolicy {
    /// The rule's settings.
    pub config: DealConfig,
}

impl IdDealPolicy {
    /// Every robot of `scn` decides with its entry of `roster` (robots beyond the roster, or
    /// whose entry the core refuses, fall back to greedy). Returns the allocation and the
    /// number of robots that fell back.
    ///
    /// # Errors
    /// The core's validation errors for the scenario or a robot.
    pub fn allocate_with(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<(Allocation, usize), PolicyError> {
        let world = believed_world(scn, roster);
        let core = Scenario::new(&scn.tasks, world)?;
        let mut scratch = Box::new(DealScratch::<HOST_MAX_TASKS>::new());
        let mut out = Box::new(heapless::Vec::<u16, HOST_MAX_TASKS>::new());
        let mut per_robot = Vec::with_capacity(scn.robots.len());
        let mut fallbacks = 0usize;
        for (k, robot) in scn.robots.iter().enumerate() {
            let decided = roster
                .entry(k)
                .map(|entry| id_deal(&core, robot, &entry, &self.config, &mut scratch, &mut out));
            match decided {
                Some(Ok(_)) => per_robot.push(out.to_vec()),
                Some(Err(formica_core::id_deal::IdError::Core(e))) => return Err(e.into()),
                Some(Err(formica_core::id_deal::IdError::Roster(_))) | None => {
                    fallbacks += 1;
                    per_robot.push(greedy_decision(&core, robot)?);
                }
            }
        }
        Ok((Allocation { per_robot }, fallbacks))
    }
}

impl Policy for IdDealPolicy {
    fn name(&self) -> &str {
        "id-deal"
    }
    fn communication_free(&self) -> bool {
        true
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = Instant::now();
        let (alloc, fallbacks) = self.allocate_with(scn, &RosterAssignment::by_index(scn))?;
        Ok((
            alloc,
            RunInfo {
                seconds: start.elapsed().as_secs_f64(),
                status: Some(format!("id-deal: {fallbacks} robots fell back to greedy")),
                ..RunInfo::default()
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{generate, on_a_line, Domain, Preset, ScenarioParams};

    #[test]
    fn rosters_are_checked() {
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 1, 0);
        let ok = RosterAssignment::by_index(&scn);
        assert_eq!(ok.validate(&scn), Ok(()));
        let mut dup = ok.clone();
        dup.ids[5] = 2;
        assert_eq!(
            dup.validate(&scn),
            Err(IdsError::DuplicateId {
                id: 2,
                first: 2,
                second: 5
            })
        );
        let mut high = ok.clone();
        high.ids[0] = 16;
        assert!(matches!(
            high.validate(&scn),
            Err(IdsError::Roster {
                robot: 0,
                source: RosterError::IdOutOfRange { id: 16, robots: 16 }
            })
        ));
        let short = RosterAssignment {
            robots: 16,
            ids: vec![0, 1],
        };
        assert!(matches!(short.validate(&scn), Err(IdsError::Length { .. })));
        let text = serde_json::to_string(&dup).unwrap();
        assert!(matches!(
            RosterAssignment::from_json(&text, &scn),
            Err(IdsError::DuplicateId { .. })
        ));
        assert!(matches!(
            RosterAssignment::from_json("{\"robots\": 16}", &scn),
            Err(IdsError::Parse(_))
        ));
        assert_eq!(
            RosterAssignment::from_json(&serde_json::to_string(&ok).unwrap(), &scn),
            Ok(ok)
        );
        // a swarm of one cannot share tasks
        let one = on_a_line(10.0, &[1.0, 2.0], &[(1.0, 1.0)]);
        assert!(matches!(
            RosterAssignment::by_index(&one).validate(&one),
            Err(IdsError::Roster {
                source: RosterError::TooFewRobots { .. },
                ..
            })
        ));
    }

    #[test]
    fn deal_covers_tasks_once_and_bad_entries_fall_back() {
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 1, 0);
        let policy = IdDealPolicy {
            config: DealConfig {
                fill_others: false,
                ..DealConfig::default()
            },
        };
        let (alloc, fallbacks) = policy
            .allocate_with(&scn, &RosterAssignment::by_index(&scn))
            .unwrap();
        assert_eq!(fallbacks, 0);
        let mut taken = vec![0u32; scn.tasks.len()];
        for tasks in &alloc.per_robot {
            for &j in tasks {
                taken[usize::from(j)] += 1;
            }
        }
        assert!(
            taken.iter().all(|&c| c <= 1),
            "no task twice without the fill"
        );
        // N believed 8: robots 8..15 have IDs out of range and play greedy
        let wrong = RosterAssignment {
            robots: 8,
            ..RosterAssignment::by_index(&scn)
        };
        let (alloc, fallbacks) = IdDealPolicy::default().allocate_with(&scn, &wrong).unwrap();
        assert_eq!(fallbacks, 8);
        let core = scn.core().unwrap();
        assert_eq!(
            alloc.per_robot[12],
            greedy_decision(&core, &scn.robots[12]).unwrap()
        );
        // the policy registry's path reports no fallback and a feasible allocation
        let (alloc, info) = IdDealPolicy::default().allocate(&scn).unwrap();
        crate::metrics::evaluate(&scn, &scn.bid_matrix(), &alloc).unwrap();
        assert!(info.status.unwrap().contains(" 0 robots"));
    }
}
