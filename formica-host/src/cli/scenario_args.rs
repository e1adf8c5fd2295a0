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
    #[arg(long, conflicts_with_all = ["capacity_min", "capacity_max"])]
    pub capacity: Option<f32>,
    /// Low end of the robots' capacity range: each robot's capacity is drawn uniformly from
    /// [MIN, MAX] [the preset's capacity].
    #[arg(long, value_name = "MIN")]
    pub capacity_min: Option<f32>,
    /// High end of the robots' capacity range [the preset's capacity].
    #[arg(long, value_name = "MAX")]
    pub capacity_max: Option<f32>,
}

impl ScenarioArgs {
    /// The preset's parameters with every given override applied (validation happens in the
    /// library, [`ScenarioParams::validate`], where a configuration is run). A capacity range
    /// with one end given keeps the preset's capacity as the other end.
    pub fn params(&self) -> ScenarioParams {
        let mut p = ScenarioParams::preset(self.scale);
        macro_rules! over {
            ($($f:ident),*) => { $( if let Some(v) = self.$f { p.$f = v; } )* };
        }
        over!(
            robots, tasks, width, height, clusters, sigma_frac, reward_min, reward_max, eps,
            capacity
        );
        if self.capacity_min.is_some() || self.capacity_max.is_some() {
            p.capacity_max = Some(self.capacity_max.unwrap_or(p.capacity));
            p.capacity = self.capacity_min.unwrap_or(p.capacity);
        }
        p
    }
}
