//! The competition model this image decides with: the one place to swap (docs/firmware.md,
//! "Swapping in the int8 model").
//!
//! Now: the analytic mean field `amf` with the paper's quantile rule (SPEC.md §3; report name
//! `amf-paper`), the same without tempering (feature `amf-noshift`, the rule
//! `formica_fw_report::NOSHIFT_RULE`: a test model whose ĥ is not 0), or the `greedy` baseline
//! (ĥ = 0, feature `greedy`); these do not read [`WEIGHTS`]. With feature `int8`, the learned
//! quantised model of the core (`formica_core::quant::RobotQuantModel<i8>`, int8 weights and
//! activations, report name `formica-w8a8`): `build` parses and validates [`WEIGHTS`] with the
//! core's own blob check and returns its typed error for a bad blob; the competition model is
//! the blob's deployment rule over it (`formica_core::quant::rule::Deployed`).

use formica_core::blob::BlobError;
use formica_core::CompetitionModel;

include!(concat!(env!("OUT_DIR"), "/weights.rs"));

/// Tasks whose block inputs the int8 model caches (`formica_core::quant`, "Activation
/// cache"; 16 bytes a task): every task of the small profile (1 KiB of RAM), none of the big
/// one, which streams every task (its 64 KiB RAM budget has no room for 64 KiB more).
#[cfg(feature = "int8")]
pub const CACHE: usize = if cfg!(feature = "small") {
    formica_fw_report::SMALL_CAPACITY
} else {
    0
};
/// The model type (borrowing the DSP tables, [`Tables`]).
#[cfg(feature = "int8")]
pub type Model<'t> =
    formica_core::quant::rule::Deployed<formica_core::quant::RobotQuantModel<'t, i8, CACHE>>;
/// The model type.
#[cfg(all(not(feature = "greedy"), not(feature = "int8")))]
pub type Model<'t> = formica_core::DensityCompetition<formica_core::density::Amf>;
/// The model type.
#[cfg(all(feature = "greedy", not(feature = "int8")))]
pub type Model<'t> = formica_core::Greedy;

/// The int8 model's rows laid out for the core's DSP loops (formica-core
/// `quant::DspTables`, 5 964 bytes on the Cortex-M4), which its weights borrow; the
/// analytic models need none.
#[cfg(feature = "int8")]
pub type Tables = formica_core::quant::DspTables;
/// The int8 model's rows laid out for the core's DSP loops: none for the analytic models.
#[cfg(not(feature = "int8"))]
pub struct Tables;

/// Empty [`Tables`], made in place (all zeros: a `memset` of the caller's slot, no copy).
#[inline(always)]
pub const fn new_tables() -> Tables {
    #[cfg(feature = "int8")]
    return formica_core::quant::DspTables::new();
    #[cfg(not(feature = "int8"))]
    Tables
}

/// The model's name in the report (`model <NAME>`).
pub const NAME: &str = if cfg!(feature = "int8") {
    formica_core::quant::model_name(8)
} else if cfg!(feature = "greedy") {
    "greedy"
} else if cfg!(feature = "amf-noshift") {
    "amf-noshift"
} else {
    "amf-paper"
};

/// Builds the model into `slot` (for a learned model: from the validated [`WEIGHTS`]) and
/// returns it there.
///
/// Never inlined, and written into the caller's one slot: the temporaries of the
/// construction (the core returns its model by value) live in this function's frame, which
/// is gone before the decision, instead of as extra copies of the model (2–4 KiB each with
/// the int8 model's state) in `main`'s frame for the whole run.
///
/// # Errors
/// None for the analytic models; the learned model returns the core's [`BlobError`], which
/// the image reports as `error blob: …`.
#[inline(never)]
pub fn build<'t>(
    slot: &'t mut core::mem::MaybeUninit<Model<'t>>,
    tables: &'t mut Tables,
) -> Result<&'t mut Model<'t>, BlobError> {
    #[cfg(feature = "int8")]
    let model = {
        // the small weights view first; the model (with its state) only once, in the rule
        let weights = formica_core::quant::RobotQuantWeights::<i8>::from_bytes(&WEIGHTS)?
            .with_dsp_tables(tables);
        let rule = weights.rule();
        formica_core::quant::rule::Deployed::new(
            formica_core::quant::RobotQuantModel::<i8, CACHE>::new(weights),
            rule,
        )
    };
    #[cfg(all(not(feature = "greedy"), not(feature = "int8")))]
    let model = formica_core::DensityCompetition {
        source: formica_core::density::Amf,
        rule: if cfg!(feature = "amf-noshift") {
            formica_fw_report::NOSHIFT_RULE
        } else {
            formica_core::QuantileRule::PAPER
        },
    };
    #[cfg(all(feature = "greedy", not(feature = "int8")))]
    let model = formica_core::Greedy;
    #[cfg(not(feature = "int8"))]
    let Tables = *tables;
    Ok(slot.write(model))
}

const _: fn() = || {
    fn is_model<M: CompetitionModel>() {}
    is_model::<Model<'static>>();
};
