//! The method registry: a name on the command line becomes a [`Policy`].
//!
//! | name      | what                                                              | talks? |
//! |-----------|-------------------------------------------------------------------|--------|
//! | `amf`     | core `decide` with the analytic mean field, paper rule (SPEC.md §3) | no   |
//! | `greedy`  | core `decide` with ĥ = 0 (SPEC.md §4)                              | no     |
//! | `formica` | core `decide` with a learned model loaded from `--model PATH`      | no     |
//! | `formica-paper` | the same with a second model, `--paper-model PATH` (the demo's paper preset beside the best one) | no |
//! | `milp`    | exact multiple-knapsack MILP with HiGHS ([`crate::milp`])          | central|
//! | `milp-cbc`| the same MILP with CBC, the paper's solver (`crate::milp::cbc`)    | central|
//! | `milp-cbc-cpu` | `milp-cbc` with its time limit on CBC's CPU clock             | central|
//! | `auction` | centralised sequential greedy auction ([`crate::auction`])         | central|
//! | `mfe`     | mean-field equilibrium: each robot computes it from the task list and plays its own mixed best response ([`crate::mfe`]) | no |
//! | `id-deal` | robots know their IDs: the tasks dealt round-robin by angle, own tasks first ([`crate::ids`]) | no |
//! | `formica-id` | robots know their IDs: the learned anonymous rule corrected by the deal's ownership, `--model PATH` from `train --ids` ([`crate::ids::learn`]) | no |
//! | `id-br`   | robots know their IDs: per-ID best-response equilibrium on a shared virtual swarm ([`crate::ids::br`]) | no |
//! | `cbba`    | CBBA (Choi, Brunet, How 2009) over the `--net-*` radio ([`crate::cbba`]) | radio |
//! | `formica-claims` | rounds of one claims packet per robot (its claims and position); a robot that located most of the swarm executes its share of the auction among them, one that did not runs `formica-claims-unlocated` ([`crate::claims`]) | radio |
//! | `formica-claims-unlocated` | rounds of one claims packet per robot from the robot's own bids; in the last round `formica`'s rule (`--model PATH`) refills, and is the decision of a robot that heard too little | radio |
//! | `formica-claims-repack` | `formica`'s decision, then the rounds, with repacking and releases | radio |
//! | `formica-claims-bid` | `formica-claims-repack` without repacking or releases (refill by bid only) | radio |
//! | `formica-claims-rule` | `formica-claims-bid` refilled in the rule's own order instead of by bid | radio |
//! | `formica-claims-heard` | `formica-claims-bid` refilled by the value given what was heard (b − c, or b − ĥ) | radio |
//! | `greedy-claims` | `formica-claims-bid`'s protocol started from greedy | radio |
//!
//! `formica` loads its checkpoint through `crate::formica::load_policy`; without `--model` it
//! is [`MethodError::ModelRequired`], a file that does not load is [`MethodError::Model`].

use crate::auction::AuctionPolicy;
use crate::policy::{CorePolicy, Policy};
use formica_core::{DensityCompetition, Greedy};
use std::path::PathBuf;

/// [`MethodError::Model`] naming the file (once).
/// An ID method as a policy: with the options' roster when one is given, else numbering
/// robots by index (its own `Policy`).
fn with_roster<P: crate::ids::IdPolicy + 'static>(
    inner: P,
    opts: &MethodOptions,
) -> Box<dyn Policy> {
    match &opts.roster {
        Some(r) => Box::new(crate::ids::WithRoster::new(inner, r.clone())),
        None => Box::new(inner),
    }
}

fn model_error(path: &std::path::Path, e: impl std::fmt::Display) -> MethodError {
    let (p, e) = (path.display().to_string(), e.to_string());
    MethodError::Model(if e.contains(&p) {
        e
    } else {
        format!("{p}: {e}")
    })
}

/// Every method name [`policy_by_name`] knows, in the order tables list them.
pub const METHODS: &[&str] = &[
    "formica",
    "formica-paper",
    "amf",
    "greedy",
    "milp",
    "milp-cbc",
    "milp-cbc-cpu",
    "auction",
    "mfe",
    "id-deal",
    "id-br",
    "formica-id",
    "cbba",
    "formica-claims",
    "formica-claims-repack",
    "formica-claims-bid",
    "formica-claims-rule",
    "formica-claims-heard",
    "formica-claims-unlocated",
    "greedy-claims",
];

/// Settings of the MILP baselines `milp` (HiGHS) and `milp-cbc(-cpu)` (CBC uses `time_limit` and
/// `rel_gap` only, one thread, never a warm start; see `crate::milp::cbc`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MilpOptions {
    /// Wall-clock limit per scenario, seconds (HiGHS `time_limit`).
    pub time_limit: f64,
    /// Relative gap at which HiGHS stops (`mip_rel_gap`); `None` keeps HiGHS's 1e-4.
    pub rel_gap: Option<f64>,
    /// HiGHS threads per solve (1: scenarios run in parallel instead).
    pub threads: u32,
    /// Start HiGHS from the auction allocation.
    pub warm_start: bool,
    /// HiGHS `random_seed`.
    pub random_seed: i32,
}

impl Default for MilpOptions {
    /// 10 s, HiGHS's gap, one thread, warm start on, seed 0.
    fn default() -> Self {
        Self {
            time_limit: 10.0,
            rel_gap: None,
            threads: 1,
            warm_start: true,
            random_seed: 0,
        }
    }
}

impl MilpOptions {
    /// The CBC-like run: a 1 s limit and no warm start (the paper's MILP figure is a
    /// time-limited incumbent, FINDINGS.md).
    pub fn cbc_like() -> Self {
        Self {
            time_limit: 1.0,
            warm_start: false,
            ..Self::default()
        }
    }
}

/// Everything a method may need besides the scenario.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MethodOptions {
    /// MILP settings.
    pub milp: MilpOptions,
    /// The learned model for `formica`.
    pub model: Option<PathBuf>,
    /// A second learned model, for `formica-paper`.
    pub paper_model: Option<PathBuf>,
    /// The radio of the protocols over the network (`cbba`, `*-claims`).
    pub net: crate::network::NetConfig,
    /// The roster the ID methods (`id-deal`, `id-br`, `formica-id`) use instead of numbering
    /// robots by index ([`crate::ids::WithRoster`]; checked against every scenario).
    pub roster: Option<std::sync::Arc<crate::ids::RosterAssignment>>,
}

/// Why a method name does not give a policy.
#[derive(Debug, thiserror::Error)]
pub enum MethodError {
    /// Not a method name.
    #[error("unknown method `{0}` (known: {known})", known = METHODS.join(", "))]
    Unknown(String),
    /// `formica` asked for without `--model PATH`.
    #[error("method `formica` needs `--model PATH`")]
    ModelRequired,
    /// `formica-paper` asked for without `--paper-model PATH`.
    #[error("method `formica-paper` needs `--paper-model PATH`")]
    RobotModelRequired,
    /// `milp` asked for in a build without the `milp` feature.
    #[error("method `milp`: this build has no HiGHS (enable the `milp` feature)")]
    MilpDisabled,
    /// `milp-cbc` or `milp-cbc-cpu` asked for in a build without the `cbc` feature.
    #[error(
        "methods `milp-cbc`, `milp-cbc-cpu`: this build has no CBC (enable the `cbc` feature)"
    )]
    CbcDisabled,
    /// The learned model could not be loaded.
    #[error("method `formica`: cannot load model: {0}")]
    Model(String),
    /// The radio's settings are refused (`--net-*`).
    #[error(transparent)]
    Net(#[from] crate::network::NetError),
}

/// The policy of method `name`.
///
/// # Errors
/// [`MethodError`] for an unknown name, `formica` without `--model` or with a model file
/// that does not load, `milp` without the `milp` feature and `milp-cbc(-cpu)` without `cbc`.
///
/// # Examples
/// ```
/// use formica_host::methods::{policy_by_name, MethodError, MethodOptions};
/// let p = policy_by_name("greedy", &MethodOptions::default())?;
/// assert!(p.communication_free());
/// assert!(matches!(policy_by_name("nope", &MethodOptions::default()), Err(MethodError::Unknown(_))));
/// # Ok::<(), MethodError>(())
/// ```
pub fn policy_by_name(name: &str, opts: &MethodOptions) -> Result<Box<dyn Policy>, MethodError> {
    match name {
        "amf" => Ok(Box::new(CorePolicy::new(
            "amf",
            DensityCompetition::amf_paper(),
        ))),
        "greedy" => Ok(Box::new(CorePolicy::new("greedy", Greedy))),
        "auction" => Ok(Box::new(AuctionPolicy)),
        "mfe" => Ok(Box::new(crate::mfe::MfePolicy::default())),
        "id-deal" => Ok(with_roster(crate::ids::IdDealPolicy::default(), opts)),
        "id-br" => Ok(with_roster(crate::ids::br::IdBrPolicy::default(), opts)),
        "formica-id" => {
            let path = opts.model.as_ref().ok_or(MethodError::ModelRequired)?;
            match crate::ids::learn::FormicaIdPolicy::load(path) {
                Ok(p) => Ok(with_roster(p, opts)),
                Err(e) => Err(model_error(path, e)),
            }
        }
        "milp" => milp(opts),
        "milp-cbc" => milp_cbc(opts, false),
        "milp-cbc-cpu" => milp_cbc(opts, true),
        "formica" => {
            let path = opts.model.as_ref().ok_or(MethodError::ModelRequired)?;
            if crate::ids::learn::is_id_model(path) {
                // a formica-id model carries its anonymous checkpoint: `formica` plays that
                return crate::ids::learn::IdModel::load(path)
                    .map_err(|e| model_error(path, e))
                    .and_then(|m| {
                        crate::formica::policy_from_checkpoint(&m.base)
                            .map_err(|e| model_error(path, e))
                    });
            }
            crate::formica::load_policy(path).map_err(|e| model_error(path, e))
        }
        "formica-paper" => {
            let path = opts
                .paper_model
                .as_ref()
                .ok_or(MethodError::RobotModelRequired)?;
            crate::formica::load_policy(path).map_err(|e| model_error(path, e))
        }
        "cbba" => Ok(Box::new(crate::cbba::CbbaPolicy::new(opts.net)?)),
        "greedy-claims" => Ok(crate::claims::greedy_claims(opts.net)?),
        name if crate::claims::Refill::of_method(name).is_some() => {
            let path = opts.model.as_ref().ok_or(MethodError::ModelRequired)?;
            let refill =
                crate::claims::Refill::of_method(name).unwrap_or(crate::claims::Refill::Budgeted);
            match crate::claims::formica_claims(path, opts.net, refill) {
                Ok(p) => Ok(p),
                Err(crate::claims::FormicaClaimsError::Net(n)) => Err(MethodError::Net(n)),
                Err(other) => Err(MethodError::Model(other.to_string())),
            }
        }
        other => Err(MethodError::Unknown(other.to_string())),
    }
}

#[cfg(feature = "milp")]
fn milp(opts: &MethodOptions) -> Result<Box<dyn Policy>, MethodError> {
    Ok(Box::new(crate::milp::MilpPolicy { options: opts.milp }))
}

#[cfg(not(feature = "milp"))]
fn milp(_opts: &MethodOptions) -> Result<Box<dyn Policy>, MethodError> {
    Err(MethodError::MilpDisabled)
}

#[cfg(feature = "cbc")]
fn milp_cbc(opts: &MethodOptions, cpu_clock: bool) -> Result<Box<dyn Policy>, MethodError> {
    use crate::milp::cbc::{CbcClock, CbcPolicy};
    Ok(Box::new(CbcPolicy {
        options: opts.milp,
        clock: if cpu_clock {
            CbcClock::Cpu
        } else {
            CbcClock::Elapsed
        },
    }))
}

#[cfg(not(feature = "cbc"))]
fn milp_cbc(_opts: &MethodOptions, _cpu_clock: bool) -> Result<Box<dyn Policy>, MethodError> {
    Err(MethodError::CbcDisabled)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_resolves_or_says_why() {
        let opts = MethodOptions::default();
        for name in ["amf", "greedy", "auction", "id-deal", "id-br"] {
            assert_eq!(policy_by_name(name, &opts).expect("known").name(), name);
        }
        assert!(matches!(
            policy_by_name("formica", &opts),
            Err(MethodError::ModelRequired)
        ));
        let missing = MethodOptions {
            model: Some("/nonexistent/model.ckpt".into()),
            ..opts.clone()
        };
        assert!(matches!(
            policy_by_name("formica", &missing),
            Err(MethodError::Model(_))
        ));
        assert!(matches!(
            policy_by_name("formica-paper", &missing),
            Err(MethodError::RobotModelRequired)
        ));
        #[cfg(feature = "milp")]
        assert_eq!(policy_by_name("milp", &opts).expect("built").name(), "milp");
        for name in ["milp-cbc", "milp-cbc-cpu"] {
            #[cfg(feature = "cbc")]
            assert_eq!(policy_by_name(name, &opts).expect("built").name(), name);
            #[cfg(not(feature = "cbc"))]
            assert!(matches!(
                policy_by_name(name, &opts),
                Err(MethodError::CbcDisabled)
            ));
        }
    }
}
