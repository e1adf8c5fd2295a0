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
//! line (in the `ids` build the fallback is `id-deal`, which needs only the robot's roster
//! entry). Test builds change only the fallback: feature `amf-noshift` (the rule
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
#[cfg(not(feature = "ids"))]
pub type Learned<'t> = Deployed<RobotQuantModel<'t, Act, CACHE>>;
/// The learned model (borrowing the DSP tables, [`Tables`]): in the `ids` build `formica-id`,
/// the blob's anonymous rule corrected by the deal of tasks among the robots' IDs
/// (docs/ids.md §3b), over the small profile's tasks.
#[cfg(feature = "ids")]
pub type Learned<'t> = formica_core::id_rule::IdOwned<
    Deployed<RobotQuantModel<'t, Act, CACHE>>,
    { formica_fw_report::SMALL_CAPACITY },
>;

#[cfg(all(feature = "ids", not(feature = "small")))]
compile_error!("feature `ids` needs the small profile (the deal's buffers are per task)");

/// The fallback rule.
#[cfg(not(any(feature = "greedy", feature = "ids")))]
pub type Fallback = formica_core::DensityCompetition<formica_core::density::Amf>;
/// The fallback rule.
#[cfg(all(feature = "greedy", not(feature = "ids")))]
pub type Fallback = formica_core::Greedy;
/// The fallback rule of the `ids` build: `id-deal`, which needs the roster only (greedy for a
/// roster entry the core refuses).
#[cfg(feature = "ids")]
pub type Fallback = formica_core::id_deal::IdDealModel<{ formica_fw_report::SMALL_CAPACITY }>;

/// The fallback's name in the report (`model <name>`).
pub const FALLBACK_NAME: &str = if cfg!(feature = "ids") {
    "id-deal"
} else if cfg!(feature = "greedy") {
    "greedy"
} else if cfg!(feature = "amf-noshift") {
    "amf-noshift"
} else {
    "amf-paper"
};

/// Which rule made a decision: in the `ids` build `formica-id` or the blob's anonymous rule
/// (`None`: the fallback); nothing to tell otherwise.
#[cfg(feature = "ids")]
pub type Decision = Option<formica_core::id_rule::Decided>;
/// Which rule made a decision: in the `ids` build `formica-id` or the blob's anonymous rule
/// (`None`: the fallback); nothing to tell otherwise.
#[cfg(not(feature = "ids"))]
pub type Decision = ();

/// The learned model's name in the report (`formica-id-w8a8` in the `ids` build).
pub const LEARNED_NAME: &str = if cfg!(feature = "ids") {
    formica_core::quant::id_model_name(ACT_BITS)
} else {
    formica_core::quant::model_name(ACT_BITS)
};

/// The name of the `ids` build's anonymous rule in the report: the blob's rule, which decides
/// for a robot whose roster entry the core refuses.
#[cfg(feature = "ids")]
pub const ANONYMOUS_NAME: &str = formica_core::quant::model_name(ACT_BITS);

/// The learned model's activation bits.
const ACT_BITS: u8 = if cfg!(feature = "act16") { 16 } else { 8 };

const fn fallback() -> Fallback {
    // the roster entry comes with each task list ([`Model::use_roster`])
    #[cfg(feature = "ids")]
    return formica_core::id_deal::IdDealModel::new(formica_core::roster::Roster {
        id: 0,
        robots: 0,
    });
    #[cfg(not(any(feature = "greedy", feature = "ids")))]
    return formica_core::DensityCompetition {
        source: formica_core::density::Amf,
        rule: if cfg!(feature = "amf-noshift") {
            formica_fw_report::NOSHIFT_RULE
        } else {
            formica_core::QuantileRule::PAPER
        },
    };
    #[cfg(all(feature = "greedy", not(feature = "ids")))]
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

    /// The name in the report of the rule that made a decision.
    pub fn decided_by(&self, rule: Decision) -> &'static str {
        #[cfg(feature = "ids")]
        if let Some(formica_core::id_rule::Decided::Anonymous(_)) = rule {
            return ANONYMOUS_NAME;
        }
        #[cfg(not(feature = "ids"))]
        let () = rule;
        self.name()
    }

    /// Takes the robot's roster entry for the next decision: ID `id` in a swarm of `robots`
    /// (checked by the core when it decides), for the learned model and the fallback.
    #[cfg(feature = "ids")]
    pub fn use_roster(&mut self, id: u32, robots: u32) {
        let roster = formica_core::roster::Roster { id, robots };
        match self {
            Model::Learned(m) => m.use_roster(roster),
            Model::Fallback(f, _) => f.use_roster(roster),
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

/// Builds the model into `slot` from the weights' region and returns it there (in the `ids`
/// build `formica-id`, from an ID blob: an anonymous blob is refused with `NoIdSection` and
/// the fallback decides; the roster entry comes with each task list, [`Model::use_roster`]).
///
/// Never inlined, and written into the caller's one slot: the blob's checks first, then the
/// model built straight into the slot, so that neither the model (2 KiB with its state and
/// cache) nor a `Result` of it is a temporary of this frame or of `main`'s (the core returns
/// its model by value).
#[inline(never)]
pub fn build<'t>(
    slot: &'t mut core::mem::MaybeUninit<Model<'t>>,
    tables: &'t mut Tables,
) -> &'t mut Model<'t> {
    let checked =
        blob(region()).and_then(|b| Ok((id_section(&b)?, RobotQuantWeights::<Act>::new(b)?)));
    match checked {
        Ok((id, weights)) => {
            slot.write(Model::Learned(learned(weights.with_dsp_tables(tables), id)))
        }
        Err(e) => slot.write(Model::Fallback(fallback(), e)),
    }
}

/// What the learned model needs of the blob besides the weights: nothing.
#[cfg(not(feature = "ids"))]
fn id_section(_: &Blob<'_>) -> Result<(), BlobError> {
    Ok(())
}

/// What the learned model needs of the blob besides the weights: `formica-id`'s correction.
#[cfg(feature = "ids")]
fn id_section(b: &Blob<'_>) -> Result<formica_core::id_rule::IdCorrection, BlobError> {
    b.id_correction().ok_or(BlobError::NoIdSection)
}

/// The learned model: the weights under the blob's rule.
#[cfg(not(feature = "ids"))]
#[inline(always)]
fn learned<'t>(weights: RobotQuantWeights<'t, Act>, _: ()) -> Learned<'t> {
    let rule = weights.rule();
    Deployed::new(RobotQuantModel::<Act, CACHE>::new(weights), rule)
}

/// The learned model: `formica-id`, the weights under the blob's anonymous rule corrected by
/// the deal, for a roster entry set before each decision.
#[cfg(feature = "ids")]
#[inline(always)]
fn learned<'t>(
    weights: RobotQuantWeights<'t, Act>,
    correction: formica_core::id_rule::IdCorrection,
) -> Learned<'t> {
    formica_core::id_rule::IdOwned::new(
        RobotQuantModel::<Act, CACHE>::new(weights).deployed_anonymous(),
        correction,
        formica_core::roster::Roster { id: 0, robots: 0 },
    )
}
