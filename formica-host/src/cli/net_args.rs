//! Reusable clap arguments: the radio of the protocols over the network (`--net-*`, see
//! `crate::network`), flattened into `eval` and `network`.

use crate::network::{NetConfig, NetError, Range};

/// The `--net-*` flags.
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct NetArgs {
    /// Radio range: `unlimited`, world units (`80`) or a multiple of the swarm's connectivity
    /// radius, the longest edge of the robots' minimum spanning tree (`1.5x`).
    #[arg(
        long,
        value_name = "R",
        default_value = "unlimited",
        allow_hyphen_values = true
    )]
    pub net_range: String,
    /// Per-packet, per-receiver loss probability, in [0, 1).
    #[arg(
        long,
        value_name = "P",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub net_loss: f64,
    /// Gilbert-Elliott bursts of this mean length (packets) instead of i.i.d. losses.
    #[arg(long, value_name = "L", allow_hyphen_values = true)]
    pub net_burst: Option<f64>,
    /// Payload bytes per packet (a message is lost if any of its packets is).
    #[arg(long, value_name = "B", default_value_t = 60)]
    pub net_packet_bytes: usize,
    /// Round budget (default: until settled, capped at 500 rounds).
    #[arg(long, value_name = "K")]
    pub net_rounds: Option<u32>,
    /// Fraction of robots that stop after round 1 (they execute nothing), in [0, 1].
    #[arg(
        long,
        value_name = "F",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub net_fail: f64,
    /// Seed of losses and failures.
    #[arg(long, value_name = "SEED", default_value_t = 0)]
    pub net_seed: u64,
}

impl NetArgs {
    /// The checked configuration.
    ///
    /// # Errors
    /// [`NetError`]: a range that does not parse or is negative, a loss outside [0, 1), an
    /// impossible burst length, a packet smaller than one claim, a failure fraction outside
    /// [0, 1].
    pub fn config(&self) -> Result<NetConfig, NetError> {
        let cfg = NetConfig {
            range: self.net_range.parse::<Range>()?,
            loss: self.net_loss,
            burst: self.net_burst,
            packet_bytes: self.net_packet_bytes,
            rounds: self.net_rounds,
            fail: self.net_fail,
            seed: self.net_seed,
        };
        cfg.check()?;
        Ok(cfg)
    }
}
