//! The deployment rule a weight blob carries, and the competition model it makes of a density
//! source (docs/weights-format.md, "Rule"): how the robot turns a predicted density into its
//! competing-bid estimate ĥ, the same code for the int8 model and for the float model it is
//! compared with.
//!
//! - [`BlobRule::Quantile`]: `ĥ'_j = max(0, Q_j(q_h) − Δb')` ([`crate::DensityCompetition`],
//!   SPEC.md §3; the paper's rule);
//! - [`BlobRule::Marginal`]: the density is the accepted-bid distribution and the knapsack
//!   value the marginal value `v = ∫ F^(N−1)` with the robot's own log-normal noise
//!   ([`crate::marginal::MarginalValue`], [`crate::marginal::Noise`]);
//! - [`BlobRule::RandomisedMarginal`]: the marginal value with the robot's own logistic
//!   perturbation of the ratio, `r̃ = v/b' + ε_kj/β`, `ĥ = b·(1 − min(1, r̃))` (ĥ = b for
//!   `r̃ ≤ 0`), `ε_kj` a standard logistic draw from a SplitMix64 stream keyed by the seed, the
//!   robot's position bits ([`crate::marginal::robot_seed`]) and the task index, 23-bit
//!   uniform, `ln(u/(1−u))` in f32 through `libm` ([`logistic_draw`]). This is the rule of
//!   formica-host's `best` preset: the host deploys this very type
//!   (`formica_host::formica::RandomisedMarginal` re-exports it), so float and int8 robots
//!   follow one implementation.
//! - [`BlobRule::ScaledRandomisedMarginal`]: the same with a steepness that follows the swarm
//!   size, `β(N) = β · (N / N₀)^κ` ([`BetaScale`]), computed once per decision in `prepare`
//!   (`expf(κ · logf(N / N₀))`, f32 through `libm`): the noise a robot adds shrinks as the
//!   swarm grows, fitted on validation scenarios at two swarm sizes by formica-host's
//!   trainer (docs/training.md, "The deployed β").
//!
//! - the ID rule (wire tag [`ID_TAG`], `formica-id`, docs/ids.md §3b): one of the rules above
//!   corrected by the deal's ownership ([`crate::id_rule::IdOwned`]); the blob carries the
//!   correction beside the anonymous rule ([`crate::blob::Payload::id`]). Such a blob needs
//!   the robot's roster ([`crate::quant::QuantModel::deployed_id`]); deployed without one
//!   ([`crate::quant::QuantModel::deployed`]) its model refuses to prepare with
//!   [`Error::RosterRequired`].
//!
//! Cost per task: one density (the source's) plus O(B) for the rule.

use crate::decide::{CompetitionModel, DensityCompetition, DensitySource};
use crate::error::{Error, Result};
use crate::marginal::{robot_seed, MarginalValue, Noise};
use crate::problem::{Robot, Scenario};
use crate::quantile::QuantileRule;

/// The wire tag of the ID rule (`formica-id`): the correction, then the anonymous rule.
pub const ID_TAG: u32 = 4;

/// The rule a blob deploys.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum BlobRule {
    /// The quantile rule.
    Quantile {
        /// Level q_h ∈ [0, 1].
        level: f32,
        /// Shift Δb' (normalised units).
        shift: f32,
    },
    /// The marginal value with log-normal noise (σ = 0: deterministic).
    Marginal {
        /// σ ≥ 0.
        sigma: f32,
        /// Seed of the robot's own stream.
        seed: u64,
    },
    /// The marginal value with a logistic perturbation of the ratio.
    RandomisedMarginal {
        /// Steepness β > 0.
        beta: f32,
        /// Seed of the robot's own stream.
        seed: u64,
    },
    /// The same with a steepness that follows the swarm size: `β(N) = beta · (N/robots)^exponent`.
    ScaledRandomisedMarginal {
        /// Steepness β > 0 at the reference swarm size.
        beta: f32,
        /// Reference swarm size N₀ ≥ 1.
        robots: u32,
        /// Exponent κ, finite, |κ| ≤ [`BetaScale::MAX_EXPONENT`].
        exponent: f32,
        /// Seed of the robot's own stream.
        seed: u64,
    },
}

/// How the steepness of [`RandomisedMarginal`] follows the swarm size N:
/// `β(N) = β · (N / robots)^exponent`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BetaScale {
    /// Reference swarm size N₀ ≥ 1.
    pub robots: u32,
    /// Exponent κ (0: β does not depend on N).
    pub exponent: f32,
}

impl BetaScale {
    /// β independent of N.
    pub const NONE: Self = Self {
        robots: 1,
        exponent: 0.0,
    };

    /// Largest |κ| accepted.
    pub const MAX_EXPONENT: f32 = 4.0;

    /// Whether N₀ ≥ 1 and κ is finite with |κ| ≤ [`Self::MAX_EXPONENT`].
    pub fn is_valid(&self) -> bool {
        self.robots >= 1 && self.exponent.is_finite() && self.exponent.abs() <= Self::MAX_EXPONENT
    }

    /// `β · (n / N₀)^κ` (exactly β for κ = 0 or n = N₀).
    ///
    /// ```
    /// use formica_core::quant::rule::BetaScale;
    /// let s = BetaScale { robots: 16, exponent: 1.0 };
    /// assert_eq!(s.at(300.0, 16), 300.0);
    /// assert!((s.at(300.0, 64) - 1200.0).abs() < 0.01);
    /// assert_eq!(BetaScale::NONE.at(300.0, 256), 300.0);
    /// ```
    pub fn at(&self, beta: f32, n: u32) -> f32 {
        if self.exponent == 0.0 || n == self.robots {
            return beta;
        }
        let ratio = n as f32 / self.robots.max(1) as f32;
        beta * libm::expf(self.exponent * libm::logf(ratio))
    }
}

impl BlobRule {
    /// The paper's quantile rule.
    pub const PAPER: Self = BlobRule::Quantile {
        level: QuantileRule::PAPER.level,
        shift: QuantileRule::PAPER.shift,
    };

    /// Whether the parameters are in range (level in [0, 1] and a finite shift; σ finite and
    /// ≥ 0; β finite and > 0).
    pub fn is_valid(&self) -> bool {
        match *self {
            BlobRule::Quantile { level, shift } => QuantileRule { level, shift }.check().is_ok(),
            BlobRule::Marginal { sigma, .. } => sigma.is_finite() && sigma >= 0.0,
            BlobRule::RandomisedMarginal { beta, .. } => beta.is_finite() && beta > 0.0,
            BlobRule::ScaledRandomisedMarginal {
                beta,
                robots,
                exponent,
                ..
            } => beta.is_finite() && beta > 0.0 && BetaScale { robots, exponent }.is_valid(),
        }
    }

    /// Postcard variant index (the wire tag).
    pub const fn tag(&self) -> u32 {
        match self {
            BlobRule::Quantile { .. } => 0,
            BlobRule::Marginal { .. } => 1,
            BlobRule::RandomisedMarginal { .. } => 2,
            BlobRule::ScaledRandomisedMarginal { .. } => 3,
        }
    }
}

/// The marginal value with a logistic perturbation of the ratio (module header).
#[derive(Debug, Clone, Copy)]
pub struct RandomisedMarginal<S> {
    /// The accepted-bid densities.
    pub source: S,
    /// Steepness β > 0 (at the reference swarm size of `scale`).
    pub beta: f32,
    /// Seed.
    pub seed: u64,
    /// How β follows the swarm size ([`BetaScale::NONE`]: it does not).
    pub scale: BetaScale,
    /// β at the prepared scenario's swarm size.
    beta_now: f32,
}

impl<S> RandomisedMarginal<S> {
    /// The rule with a constant β.
    pub const fn new(source: S, beta: f32, seed: u64) -> Self {
        Self::scaled(source, beta, BetaScale::NONE, seed)
    }

    /// The rule with `β(N) = scale.at(beta, N)`.
    pub const fn scaled(source: S, beta: f32, scale: BetaScale, seed: u64) -> Self {
        Self {
            source,
            beta,
            seed,
            scale,
            beta_now: beta,
        }
    }

    /// β at the swarm size of the last prepared scenario (`beta` before any).
    pub fn beta_now(&self) -> f32 {
        self.beta_now
    }
}

const fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A standard logistic draw for stream `key`, counter `j`: `ln(u/(1−u))` of a 23-bit uniform
/// `u = (k + ½)/2^23` in (0, 1), f32 (`u` and `1 − u` are exact, the ratio and `logf` round
/// once each; the draw lies in ±16.6). f32 keeps it off a Cortex-M4's software double
/// arithmetic.
///
/// ```
/// use formica_core::quant::rule::logistic_draw;
/// let (a, b) = (logistic_draw(1, 0), logistic_draw(1, 1));
/// assert!(a.is_finite() && b.is_finite() && a != b);
/// assert_eq!(logistic_draw(1, 0), a); // a pure function of (key, j)
/// ```
pub fn logistic_draw(key: u64, j: u64) -> f32 {
    let bits = (mix64(key ^ mix64(j)) >> 41) as u32; // 23 bits
    let u = (bits as f32 + 0.5) * (1.0 / (1u32 << 23) as f32);
    libm::logf(u / (1.0 - u))
}

impl<S: DensitySource> CompetitionModel for RandomisedMarginal<S> {
    /// Checks β and its scale, sets β for the scenario's swarm size
    /// ([`Error::InvalidParameter`] if any is out of range), then prepares the source.
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        if !(self.beta.is_finite() && self.beta > 0.0 && self.scale.is_valid()) {
            return Err(Error::InvalidParameter);
        }
        let beta = self.scale.at(self.beta, scn.world().robots);
        if !(beta.is_finite() && beta > 0.0) {
            return Err(Error::InvalidParameter);
        }
        self.beta_now = beta;
        self.source.prepare(scn)
    }

    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        let x = bid * scn.to_normalised();
        if x.is_nan() || x <= 0.0 {
            return bid;
        }
        let robots = scn.world().robots;
        // marginal_value, through the source's competing_accepted_of
        let x = crate::float::min(x, f32::MAX);
        let v = crate::float::max(
            x - self.source.competing_accepted_of(scn, j, x, robots),
            0.0,
        );
        let key = robot_seed(self.seed, robot);
        let r = v / x + logistic_draw(key, j as u64) / self.beta_now;
        if r.is_nan() || r <= 0.0 {
            return bid;
        }
        bid * (1.0 - crate::float::min(r, 1.0))
    }
}

/// The competition model of a [`BlobRule`] over a density source.
///
/// `repr(u8)`: a tag, then every variant's model at the same offset. Without it the
/// compiler keeps the tag in a niche of the largest variant ([`RandomisedMarginal`]), whose
/// source then sits at another offset than the others', and moving the source into the enum
/// ([`Deployed::new`]) becomes a second, word-by-word copy of the whole model in the
/// Cortex-M4 image (docs/firmware.md, "int8 measurements").
#[derive(Debug, Clone, Copy)]
#[repr(u8)]
pub enum Deployed<S> {
    /// [`BlobRule::Quantile`].
    Quantile(DensityCompetition<S>),
    /// [`BlobRule::Marginal`].
    Marginal(MarginalValue<S>),
    /// [`BlobRule::RandomisedMarginal`].
    RandomisedMarginal(RandomisedMarginal<S>),
}

impl<S> Deployed<S> {
    /// The competition model of `rule` over `source`.
    pub fn new(source: S, rule: BlobRule) -> Self {
        // one construction per variant: both randomised rules make the same one
        let (beta, scale, seed) = match rule {
            BlobRule::Quantile { level, shift } => {
                return Deployed::Quantile(DensityCompetition {
                    source,
                    rule: QuantileRule { level, shift },
                })
            }
            BlobRule::Marginal { sigma, seed } => {
                return Deployed::Marginal(MarginalValue {
                    source,
                    noise: Noise { sigma, seed },
                })
            }
            BlobRule::RandomisedMarginal { beta, seed } => (beta, BetaScale::NONE, seed),
            BlobRule::ScaledRandomisedMarginal {
                beta,
                robots,
                exponent,
                seed,
            } => (beta, BetaScale { robots, exponent }, seed),
        };
        Deployed::RandomisedMarginal(RandomisedMarginal::scaled(source, beta, scale, seed))
    }

    /// The density source.
    pub fn source(&self) -> &S {
        match self {
            Deployed::Quantile(m) => &m.source,
            Deployed::Marginal(m) => &m.source,
            Deployed::RandomisedMarginal(m) => &m.source,
        }
    }
}

impl<S: DensitySource> CompetitionModel for Deployed<S> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        match self {
            Deployed::Quantile(m) => m.prepare(scn),
            Deployed::Marginal(m) => m.prepare(scn),
            Deployed::RandomisedMarginal(m) => m.prepare(scn),
        }
    }
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        match self {
            Deployed::Quantile(m) => m.competing_bid(scn, j, robot, bid),
            Deployed::Marginal(m) => m.competing_bid(scn, j, robot, bid),
            Deployed::RandomisedMarginal(m) => m.competing_bid(scn, j, robot, bid),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::density::Amf;
    use crate::problem::{Task, World};

    #[test]
    fn rules_check_their_ranges() {
        assert!(BlobRule::PAPER.is_valid());
        assert!(!BlobRule::Quantile {
            level: 1.5,
            shift: 0.0
        }
        .is_valid());
        assert!(BlobRule::Marginal {
            sigma: 0.0,
            seed: 1
        }
        .is_valid());
        assert!(!BlobRule::Marginal {
            sigma: -1.0,
            seed: 1
        }
        .is_valid());
        assert!(!BlobRule::RandomisedMarginal { beta: 0.0, seed: 1 }.is_valid());
        assert_eq!(BlobRule::RandomisedMarginal { beta: 1.0, seed: 1 }.tag(), 2);
        let scaled = |beta, robots, exponent| BlobRule::ScaledRandomisedMarginal {
            beta,
            robots,
            exponent,
            seed: 1,
        };
        assert!(scaled(300.0, 16, 0.8).is_valid());
        assert_eq!(scaled(300.0, 16, 0.8).tag(), 3);
        assert!(!scaled(300.0, 0, 0.8).is_valid());
        assert!(!scaled(300.0, 16, f32::NAN).is_valid());
        assert!(!scaled(300.0, 16, 5.0).is_valid());
        assert!(!scaled(-1.0, 16, 0.5).is_valid());
    }

    #[test]
    fn deployed_matches_the_wrapped_models() {
        let tasks = [
            Task {
                x: 30.0,
                y: 0.0,
                reward: 10.0,
            },
            Task {
                x: 200.0,
                y: 150.0,
                reward: 20.0,
            },
        ];
        let world = World {
            width: 300.0,
            height: 200.0,
            robots: 4,
            eps: 0.5,
        };
        let scn = Scenario::new(&tasks, world).unwrap();
        let me = Robot {
            x: 10.0,
            y: 10.0,
            capacity: 0.5,
        };
        let mut q = Deployed::new(Amf, BlobRule::PAPER);
        q.prepare(&scn).unwrap();
        let direct = DensityCompetition::amf_paper();
        assert_eq!(
            q.competing_bid(&scn, 1, &me, 0.3),
            direct.competing_bid(&scn, 1, &me, 0.3)
        );
        let mut m = Deployed::new(
            Amf,
            BlobRule::Marginal {
                sigma: 0.0,
                seed: 0,
            },
        );
        m.prepare(&scn).unwrap();
        let mv = MarginalValue::new(Amf);
        assert_eq!(
            m.competing_bid(&scn, 0, &me, 0.3),
            mv.competing_bid(&scn, 0, &me, 0.3)
        );
        // the randomised rule: ĥ in [0, b], a pure function of its arguments
        let mut r = Deployed::new(
            Amf,
            BlobRule::RandomisedMarginal {
                beta: 100.0,
                seed: 3,
            },
        );
        r.prepare(&scn).unwrap();
        let h = r.competing_bid(&scn, 1, &me, 0.3);
        assert!((0.0..=0.3).contains(&h), "{h}");
        assert_eq!(h, r.competing_bid(&scn, 1, &me, 0.3));
        let mut bad = Deployed::new(
            Amf,
            BlobRule::RandomisedMarginal {
                beta: f32::NAN,
                seed: 3,
            },
        );
        assert_eq!(bad.prepare(&scn), Err(Error::InvalidParameter));
    }
}
