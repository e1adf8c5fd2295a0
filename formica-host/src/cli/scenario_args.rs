//! Reusable clap arguments: the scenario preset and its overrides (SPEC.md §1), to be
//! flattened into any subcommand that draws scenarios (`#[command(flatten)]`).

use crate::scenario::{Preset, ScenarioParams};

/// `--scale` picks a preset; every other flag overrides one of its parameters.
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct ScenarioArgs {
    /// Preset: small (16 robots, 64 tasks, 300 x 200) or large (256, 4096, 3000 x 2000).
    #[arg(long, value_enum, default_value_t = Preset::Small)]
    pub scale: Preset,
    /// Swarm size N.
    #[arg(long)]
    pub robots: Option<u32>,
    /// Task count T.
    #[arg(long)]
    pub tasks: Option<usize>,
    /// Workspace width W.
    #[arg(long)]
    pub width: Option<f32>,
    /// Workspace height H.
    #[arg(long)]
    pub height: Option<f32>,
    /// Cluster count K.
    #[arg(long)]
    pub clusters: Option<usize>,
    /// Cluster σ as a fraction of min(W, H).
    #[arg(long)]
    pub sigma_frac: Option<f32>,
    /// Lower end of the reward range.
    #[arg(long)]
    pub reward_min: Option<f32>,
    /// Upper end of the reward range.
    #[arg(long)]
    pub reward_max: Option<f32>,
    /// Bid regulariser ε.
    #[arg(long)]
    pub eps: Option<f32>,
    /// Capacity of every robot.
    #[arg(long)]
    pub capacity: Option<f32>,
}

impl ScenarioArgs {
    /// The preset's parameters with every given override applied (validation happens where
    /// scenarios are used: the core refuses bad values with a typed error).
    pub fn params(&self) -> ScenarioParams {
        let mut p = ScenarioParams::preset(self.scale);
        macro_rules! over {
            ($($f:ident),*) => { $( if let Some(v) = self.$f { p.$f = v; } )* };
        }
        over!(
            robots, tasks, width, height, clusters, sigma_frac, reward_min, reward_max, eps,
            capacity
        );
        p
    }
}
