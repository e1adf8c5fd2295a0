//! Reusable clap arguments for method settings: the MILP's solver options and the learned
//! model's path (see `crate::methods`).

use crate::methods::{MethodOptions, MilpOptions};
use std::path::PathBuf;

/// Method settings shared by `eval` and `bench`.
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct MethodArgs {
    /// MILP wall-clock limit per scenario, seconds (eval default 10; bench default 1).
    /// `--milp-time-limit 1 --no-milp-warm-start` is the CBC-like run.
    #[arg(long, value_name = "SECS")]
    pub milp_time_limit: Option<f64>,
    /// MILP relative gap at which HiGHS stops (default: HiGHS's 1e-4).
    #[arg(long, value_name = "GAP")]
    pub milp_gap: Option<f64>,
    /// Do not start HiGHS from the auction allocation.
    #[arg(long)]
    pub no_milp_warm_start: bool,
    /// HiGHS random seed.
    #[arg(long, default_value_t = 0)]
    pub milp_seed: i32,
    /// Learned model for the `formica` method.
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Second learned model, for the `formica-paper` method.
    #[arg(long, value_name = "PATH")]
    pub paper_model: Option<PathBuf>,
    /// Roster for the ID methods (`id-deal`, `id-br`, `formica-id`), JSON
    /// `{"robots": N, "ids": [id of robot 0, id of robot 1, …]}`, checked against every
    /// scenario (default: robot k carries ID k of the scenario's N).
    #[arg(long, value_name = "PATH")]
    pub roster: Option<PathBuf>,
}

/// Reads a roster file (its form only; [`crate::ids::WithRoster`] checks it against each
/// scenario).
fn read_roster(
    path: &std::path::Path,
) -> anyhow::Result<std::sync::Arc<crate::ids::RosterAssignment>> {
    use anyhow::Context;
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--roster {}: cannot read", path.display()))?;
    let r: crate::ids::RosterAssignment = serde_json::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "--roster {}: not a roster {{\"robots\": N, \"ids\": [...]}}: {e}",
            path.display()
        )
    })?;
    Ok(std::sync::Arc::new(r))
}

impl MethodArgs {
    /// The options, with `default_time_limit` when `--milp-time-limit` is not given.
    ///
    /// # Errors
    /// A time limit or gap that is not a positive finite number (gap may be 0).
    pub fn options(&self, default_time_limit: f64) -> anyhow::Result<MethodOptions> {
        let time_limit = self.milp_time_limit.unwrap_or(default_time_limit);
        anyhow::ensure!(
            time_limit.is_finite() && time_limit > 0.0,
            "--milp-time-limit must be a positive number of seconds, got {time_limit}"
        );
        if let Some(g) = self.milp_gap {
            anyhow::ensure!(
                g.is_finite() && g >= 0.0,
                "--milp-gap must be >= 0, got {g}"
            );
        }
        Ok(MethodOptions {
            milp: MilpOptions {
                time_limit,
                rel_gap: self.milp_gap,
                warm_start: !self.no_milp_warm_start,
                random_seed: self.milp_seed,
                ..MilpOptions::default()
            },
            model: self.model.clone(),
            paper_model: self.paper_model.clone(),
            roster: self.roster.as_deref().map(read_roster).transpose()?,
            ..MethodOptions::default()
        })
    }
}
