//! The competition model this image decides with (docs/firmware.md, "The int8 model").
//!
//! The weights live in their own flash region (`WEIGHTS` in `memory/<profile>.x`, between
//! the linker symbols `_weights_start` and `_weights_end`), written alone: QEMU's `-device
//! loader,file=BLOB,addr=<_weights_start>` (firmware/run.sh), a programmer's `probe-rs
//! download --binary-format bin --base-address <addr>` on a board. At reset [`build`] reads
//! the blob at the start of the region with the core's own blob check (the bytes after it,
//! erased flash, are not part of it) and makes the learned model, the core's int8
//! `formica_core::quant::RobotQuantModel<i8>` under the blob's deployment rule (report name
//! `formica-w8a8`). A region without a valid blob (erased, corrupt, an older format version,
//! another shape) is not fatal: the robot decides with the **fallback**, the analytic mean
//! field `amf` with the paper's quantile rule (`amf-paper`), and says why in its `# ready`
//! line. Test builds change only the fallback: feature `amf-noshift` (the rule
//! `formica_fw_report::NOSHIFT_RULE`, ĥ not 0) or `greedy` (ĥ = 0).

use formica_core::blob::{Blob, BlobError};
use formica_core::quant::rule::Deployed;
use formica_core::quant::{RobotQuantModel, RobotQuantWeights};
use formica_core::{CompetitionModel, Robot, Scenario};

/// Tasks whose block inputs the int8 model caches (`formica_core::quant`, "Activation
/// cache"; 16 bytes a task): every task of the small profile (1 KiB of RAM), none of the big
/// one, which streams every task (its 64 KiB RAM budget has no room for 64 KiB more).
pub const CACHE: usize = if cfg!(feature = "small") {
    formica_fw_report::SMALL_CAPACITY
} else {
    0
};

/// The learned model's activations: int8, or int16 in the test build `act16` (for blobs
/// exported with `--act-bits 16`; docs/firmware.md, "Budget per training seed").
#[cfg(not(feature = "act16"))]
pub type Act = i8;
/// The learned model's activations: int8, or int16 in the test build `act16` (for blobs
/// exported with `--act-bits 16`; docs/firmware.md, "Budget per training seed").
#[cfg(feature = "act16")]
pub type Act = i16;

/// The learned model (borrowing the DSP tables, [`Tables`]).
pub type Learned<'t> = Deployed<RobotQuantModel<'t, Act, CACHE>>;

/// The fallback rule.
#[cfg(not(feature = "greedy"))]
pub type Fallback = formica_core::DensityCompetition<formica_core::density::Amf>;
/// The fallback rule.
#[cfg(feature = "greedy")]
pub type Fallback = formica_core::Greedy;

/// The fallback's name in the report (`model <name>`).
pub const FALLBACK_NAME: &str = if cfg!(feature = "greedy") {
    "greedy"
} else if cfg!(feature = "amf-noshift") {
    "amf-noshift"
} else {
    "amf-paper"
};

/// The learned model's name in the report.
pub const LEARNED_NAME: &str =
    formica_core::quant::model_name(if cfg!(feature = "act16") { 16 } else { 8 });

const fn fallback() -> Fallback {
    #[cfg(not(feature = "greedy"))]
    return formica_core::DensityCompetition {
        source: formica_core::density::Amf,
        rule: if cfg!(feature = "amf-noshift") {
            formica_fw_report::NOSHIFT_RULE
        } else {
            formica_core::QuantileRule::PAPER
        },
    };
    #[cfg(feature = "greedy")]
    formica_core::Greedy
}

/// The int8 model's rows laid out for the core's DSP loops (formica-core
/// `quant::DspTables`, 5 964 bytes on the Cortex-M4), which its weights borrow.
pub type Tables = formica_core::quant::DspTables;

/// The model that decides: the learned one, or the fallback when the weights were refused.
// one model in main's one slot, never moved: the variants' sizes do not matter
#[allow(clippy::large_enum_variant)]
pub enum Model<'t> {
    /// The weights' model.
    Learned(Learned<'t>),
    /// The analytic rule, and why the weights were refused.
    Fallback(Fallback, BlobError),
}

impl Model<'_> {
    /// The name in the report.
    pub fn name(&self) -> &'static str {
        match self {
            Model::Learned(_) => LEARNED_NAME,
            Model::Fallback(..) => FALLBACK_NAME,
        }
    }
}

impl CompetitionModel for Model<'_> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> formica_core::Result<()> {
        match self {
            Model::Learned(m) => m.prepare(scn),
            Model::Fallback(m, _) => m.prepare(scn),
        }
    }
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        match self {
            Model::Learned(m) => m.competing_bid(scn, j, robot, bid),
            Model::Fallback(m, _) => fallback_bid(m, scn, j, robot, bid),
        }
    }
}

/// The fallback's ĥ, out of line: the learned model's per-task path is compiled as if the
/// fallback were not there (inlined, it cost the best rule's T = 64 decision 1.5 k
/// instructions).
#[inline(never)]
fn fallback_bid(m: &Fallback, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
    m.competing_bid(scn, j, robot, bid)
}

/// The weights' flash region.
#[allow(unsafe_code)]
fn region() -> &'static [u8] {
    extern "C" {
        static _weights_start: u8;
        static _weights_end: u8;
    }
    // SAFETY: budget.x defines both symbols as the bounds of the WEIGHTS region of
    // memory/<profile>.x: flash that nothing of the image occupies and nothing writes at run
    // time, readable bytes for the whole run.
    unsafe {
        let start = core::ptr::addr_of!(_weights_start);
        let len = (core::ptr::addr_of!(_weights_end) as usize).saturating_sub(start as usize);
        core::slice::from_raw_parts(start, len)
    }
}

/// The blob at the start of `region`: the core's blob check on the region, and on the
/// blob's own bytes once the check has found where it ends (erased flash follows it).
fn blob(region: &[u8]) -> Result<Blob<'_>, BlobError> {
    match Blob::parse(region) {
        Err(BlobError::TrailingBytes { count }) => {
            let end = region.len().saturating_sub(count as usize);
            Blob::parse(region.get(..end).unwrap_or_default())
        }
        r => r,
    }
}

/// Builds the model into `slot` from the weights' region and returns it there.
///
/// Never inlined, and written into the caller's one slot: the temporaries of the
/// construction (the core returns its model by value) live in this function's frame, which
/// is gone before the decision, instead of as extra copies of the model (2–4 KiB each with
/// the int8 model's state) in `main`'s frame for the whole run.
#[inline(never)]
pub fn build<'t>(
    slot: &'t mut core::mem::MaybeUninit<Model<'t>>,
    tables: &'t mut Tables,
) -> &'t mut Model<'t> {
    let learned = blob(region()).and_then(|b| {
        // the small weights view first; the model (with its state) only once, in the rule
        let weights = RobotQuantWeights::<Act>::new(b)?.with_dsp_tables(tables);
        let rule = weights.rule();
        Ok(Deployed::new(
            RobotQuantModel::<Act, CACHE>::new(weights),
            rule,
        ))
    });
    slot.write(match learned {
        Ok(m) => Model::Learned(m),
        Err(e) => Model::Fallback(fallback(), e),
    })
}
