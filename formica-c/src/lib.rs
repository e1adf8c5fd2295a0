//! # formica-c: the robot core behind a C interface
//!
//! A `staticlib` (and `rlib`) of [`formica_core`] for firmware written in C: the header
//! `include/formica.h` is generated from this file by cbindgen (`formica-c/check.sh`).
//! docs/integration.md shows it in a Crazyflie-style app, a Rust firmware and a C++ host
//! controller.
//!
//! - **Caller-owned memory only**: no globals, no allocator. [`formica_sizes`] gives the
//!   arena (the model, its state and, on Cortex-M4/M7, its DSP tables) and the scratch (10
//!   bytes a task) for a task capacity; the caller provides both.
//! - [`formica_init`] validates a weight blob once (pointer and length, e.g. a flash sector;
//!   [`formica_blob_extent`] finds a blob's length at the start of a region) into the arena.
//!   A refused blob leaves the arena in **fallback** mode: [`formica_decide`] then runs the
//!   analytic rule (AMF with the paper's quantile rule, which equals greedy on the presets) and
//!   returns `FORMICA_STATUS_FALLBACK`, so a robot with a corrupt weight sector still allocates.
//! - [`formica_decide`]: world, own position and capacity, task array → status, chosen
//!   indices in the order the knapsack took them, optionally the bids and ĥ.
//! - Every pointer is checked (NULL, alignment, length, overlap of the output buffers), every
//!   value by the core's border checks; refusals are [`FormicaStatus`] values with a static
//!   message ([`formica_status_message`]) and, for the core's and the blob's typed errors, a
//!   detailed line ([`formica_status_write`]). Nothing panics (firmware-c/ci.sh checks that
//!   the linked C image holds no `core::panicking` symbol).
//! - The serial frame ([`frame`]) and the tasks message (the input format of
//!   docs/firmware.md) for firmware that receives tasks at run time, and the report text.
//!
//! Safety contract for C callers (the header repeats it): pointers point to the number of
//! elements given; the arena stays at its address and the blob stays readable and unchanged
//! for as long as the arena is used; one call at a time per arena.
#![no_std]
#![allow(unsafe_code)] // the C interface: raw pointers checked at the border, documented below
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

#[cfg(any(feature = "std", test))]
extern crate std;

pub mod frame;
pub mod status;

use core::ffi::{c_char, c_void};
use core::fmt;
use core::mem::{align_of, offset_of, size_of};
use core::ptr;

use formica_core::blob::{Blob, BlobError};
use formica_core::density::Amf;
use formica_core::quant::rule::Deployed;
use formica_core::quant::{DspTables, RobotQuantModel, RobotQuantWeights};
use formica_core::{
    decide_prepared_into, CompetitionModel, DensityCompetition, Error, Robot, Scenario,
    ScratchSlices, Task, World,
};
#[cfg(feature = "ids")]
use formica_core::{
    id_deal::{DealSlices, DealStore, IdDealIn, IdError},
    id_rule::{IdCorrection, IdOwnedSlices, ShareSlices},
    roster::Roster,
};
use formica_fw_report::checksum::Fnv1a64;
use formica_fw_report::{Input, Outcome, Report};

pub use frame::FormicaFrameKind;
pub use status::FormicaStatus;

/// No panic is reachable; this handler only satisfies the linker of bare-metal C images.
#[cfg(all(feature = "panic-handler", target_os = "none"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {
        core::hint::spin_loop();
    }
}

/// The workspace and the swarm (as `formica_core::World`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormicaWorld {
    /// Workspace width W.
    pub width: f32,
    /// Workspace height H.
    pub height: f32,
    /// Swarm size N, this robot included.
    pub robots: u32,
    /// Bid regulariser ε (0.5).
    pub eps: f32,
}

/// This robot (as `formica_core::Robot`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormicaRobot {
    /// x position, 0 ≤ x ≤ W.
    pub x: f32,
    /// y position, 0 ≤ y ≤ H.
    pub y: f32,
    /// Capacity C_k > 0 on the sum of accepted bids.
    pub capacity: f32,
}

/// A task (the same layout as `formica_core::Task`: read in place, never copied).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormicaTask {
    /// x position.
    pub x: f32,
    /// y position.
    pub y: f32,
    /// Reward R_j > 0.
    pub reward: f32,
}

const _: () = {
    assert!(FORMICA_FRAME_OVERHEAD as usize == frame::HEADER_LEN + frame::CRC_LEN);
    assert!(FORMICA_FRAME_HEADER_LEN as usize == frame::HEADER_LEN);
    assert!(
        FORMICA_INPUT_OVERHEAD as usize
            == formica_fw_report::input::HEADER_LEN + formica_fw_report::input::CRC_LEN
    );
    assert!(FORMICA_INPUT_TASK_BYTES as usize == formica_fw_report::input::TASK_LEN);
    assert!(FORMICA_CACHE_TASKS as usize == CACHE);
    assert!(size_of::<FormicaTask>() == size_of::<Task>());
    assert!(align_of::<FormicaTask>() == align_of::<Task>());
    assert!(offset_of!(FormicaTask, x) == offset_of!(Task, x));
    assert!(offset_of!(FormicaTask, y) == offset_of!(Task, y));
    assert!(offset_of!(FormicaTask, reward) == offset_of!(Task, reward));
};

/// The memory a task capacity needs ([`formica_sizes`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FormicaSizes {
    /// Bytes of the arena (model, state, tables): the same for every capacity.
    pub arena_bytes: usize,
    /// Alignment the arena needs.
    pub arena_align: usize,
    /// Bytes of the scratch for this capacity (10 a task, rounded up to 4).
    pub scratch_bytes: usize,
    /// Alignment the scratch needs (4).
    pub scratch_align: usize,
}

/// The header of a tasks message ([`formica_input_parse`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormicaInputHeader {
    /// The robot's index in its scenario (reported, not used).
    pub robot_index: u32,
    /// The workspace and swarm.
    pub world: FormicaWorld,
    /// This robot.
    pub robot: FormicaRobot,
    /// Task count T.
    pub tasks: u32,
}

/// Tasks whose block inputs the learned model caches (16 bytes each, 1 KiB in the arena);
/// further tasks are recomputed, with the same result.
pub const CACHE: usize = 64;
/// Bytes of a frame around its payload (header 12, CRC 4; docs/integration.md).
pub const FORMICA_FRAME_OVERHEAD: u32 = 16;
/// Bytes of a frame header (magic, kind, reserved, payload length).
pub const FORMICA_FRAME_HEADER_LEN: u32 = 12;
/// Bytes of a tasks message around its tasks (header 44, CRC 4; docs/firmware.md).
pub const FORMICA_INPUT_OVERHEAD: u32 = 48;
/// Bytes of one task in a tasks message (x, y, reward as f32).
pub const FORMICA_INPUT_TASK_BYTES: u32 = 12;
/// Tasks whose block inputs the learned model keeps in the arena.
pub const FORMICA_CACHE_TASKS: u32 = 64;
/// Magic of an initialised arena.
const ARENA_MAGIC: u32 = 0x5843_4d46; // "FMCX"
/// Largest task capacity (u16 indices).
const MAX_CAPACITY: u32 = u16::MAX as u32;

/// The learned model: the int8 quantised model under the blob's deployment rule.
type Learned = Deployed<RobotQuantModel<'static, i8, CACHE>>;

// the arena holds one model in place, never moved: the variants' sizes do not matter
#[allow(clippy::large_enum_variant)]
enum Model {
    Learned(Learned),
    Fallback(DensityCompetition<Amf>),
}

/// What lives in the caller's arena.
struct Context {
    magic: u32,
    capacity: u32,
    /// `Ok`, or why the weights were refused.
    weights: FormicaStatus,
    weights_error: Option<BlobError>,
    /// The core's error of the last refused decision.
    last_error: Option<Error>,
    model: Model,
    /// The report name of the rule that made the last decision (NUL-terminated).
    decided: &'static [u8],
    /// The ID blob's correction (`formica-id`, [`formica_decide_id`]): the learned model is
    /// then the blob's anonymous rule, which [`formica_decide`] refuses to run alone.
    #[cfg(feature = "ids")]
    id: Option<IdCorrection>,
    /// The learned model's rows laid out for the DSP loops (borrowed by `model`).
    tables: DspTables,
}

/// The fallback's name in reports.
const FALLBACK_NAME: &[u8] = b"amf-paper\0";
/// The learned model's name in reports (`formica_core::quant::model_name(8)`).
const LEARNED_NAME: &[u8] = b"formica-w8a8\0";
/// `formica-id`'s name in reports (`formica_core::quant::id_model_name(8)`).
#[cfg(feature = "ids")]
const ID_NAME: &[u8] = b"formica-id-w8a8\0";
/// The ID fallback's name in reports ([`formica_decide_id`] without an ID blob).
#[cfg(feature = "ids")]
const ID_DEAL_NAME: &[u8] = b"id-deal\0";

fn name_str(n: &'static [u8]) -> &'static str {
    core::str::from_utf8(n.split_last().map_or(&[][..], |(_, s)| s)).unwrap_or("")
}

const fn scratch_bytes(capacity: usize) -> usize {
    (capacity * 10).div_ceil(4) * 4
}

/// Where [`formica_decide_id`]'s scratch keeps the rule's state (the deal's ranks, 2 bytes a
/// task, then the owners' shares, 1): its working memory starts at this offset, 8-aligned.
#[cfg(feature = "ids")]
const fn id_kept_bytes(capacity: usize) -> usize {
    (capacity * 3).div_ceil(8) * 8
}

/// [`formica_decide_id`]'s scratch: the rule's state, then the rule's working memory (the
/// deal's keys, 8 bytes a task, and the owners' shares' order and bids, 2 + 4), whose bytes
/// the decision ([`scratch_bytes`], 10) takes over once the rule has let go of it.
#[cfg(feature = "ids")]
const fn id_scratch_bytes(capacity: usize) -> usize {
    id_kept_bytes(capacity) + id_bids_at(capacity) + 4 * capacity
}

/// Where the owners' shares' bids start in the rule's working memory (after the keys and the
/// order), 4-aligned.
#[cfg(feature = "ids")]
const fn id_bids_at(capacity: usize) -> usize {
    8 * capacity + (2 * capacity).div_ceil(4) * 4
}

/// The ID rule's state (ranks, shares' counts) and working memory (keys; order, bids) in the
/// scratch at `sp`, for `n` tasks, the working memory from byte `work`.
///
/// # Safety
/// `sp` is 8-aligned and points to `id_scratch_bytes(n)` writable bytes that nothing else
/// uses while the slices live; `work = id_kept_bytes(n)`.
#[cfg(feature = "ids")]
#[allow(clippy::type_complexity)]
unsafe fn id_slices<'a>(
    sp: *mut u8,
    n: usize,
    work: usize,
) -> (
    (&'a mut [u16], &'a mut [u8]),
    &'a mut [u64],
    &'a mut [u16],
    &'a mut [f32],
) {
    // SAFETY: disjoint ranges inside the caller's id_scratch_bytes(n), each aligned for its
    // type (8-aligned base, offsets multiples of the type's size).
    unsafe {
        (
            (
                core::slice::from_raw_parts_mut(sp.cast::<u16>(), n),
                core::slice::from_raw_parts_mut(sp.add(2 * n), n),
            ),
            core::slice::from_raw_parts_mut(sp.add(work).cast::<u64>(), n),
            core::slice::from_raw_parts_mut(sp.add(work + 8 * n).cast::<u16>(), n),
            core::slice::from_raw_parts_mut(sp.add(work + id_bids_at(n)).cast::<f32>(), n),
        )
    }
}

fn aligned<T>(p: *const T) -> bool {
    (p as usize).is_multiple_of(align_of::<T>())
}

/// Checks a pointer to `T`: not NULL, aligned.
fn check_ptr<T>(p: *const T) -> Result<(), FormicaStatus> {
    if p.is_null() {
        Err(FormicaStatus::NullPointer)
    } else if !aligned(p) {
        Err(FormicaStatus::Misaligned)
    } else {
        Ok(())
    }
}

/// True if two byte ranges overlap (empty ranges never do).
fn overlap(a: (usize, usize), b: (usize, usize)) -> bool {
    a.1 > 0 && b.1 > 0 && a.0 < b.0.saturating_add(b.1) && b.0 < a.0.saturating_add(a.1)
}

/// The initialised context in `arena`, or why not.
///
/// # Safety
/// `arena` is NULL or points to memory that `formica_init` may have initialised.
unsafe fn context<'a>(arena: *mut c_void) -> Result<&'a mut Context, FormicaStatus> {
    let ctx = arena as *mut Context;
    check_ptr(ctx)?;
    // SAFETY: non-NULL and aligned; the caller gives an arena of formica_sizes' bytes. The
    // magic is read before anything else and written last by init.
    let magic = unsafe { ptr::addr_of!((*ctx).magic).read() };
    if magic != ARENA_MAGIC {
        return Err(FormicaStatus::NotInitialised);
    }
    // SAFETY: initialised by formica_init (magic), one call at a time per arena (contract).
    Ok(unsafe { &mut *ctx })
}

/// The interface version, `major << 16 | minor << 8 | patch` (this crate's version).
#[no_mangle]
pub extern "C" fn formica_version() -> u32 {
    let p = |s: &str| s.parse::<u32>().unwrap_or(0);
    (p(env!("CARGO_PKG_VERSION_MAJOR")) << 16)
        | (p(env!("CARGO_PKG_VERSION_MINOR")) << 8)
        | p(env!("CARGO_PKG_VERSION_PATCH"))
}

/// The weight blob format version this build reads (docs/weights-format.md).
#[no_mangle]
pub extern "C" fn formica_blob_format_version() -> u32 {
    u32::from(formica_core::blob::VERSION)
}

/// A static, NUL-terminated message for a status (any value: unknown ones get one too).
#[no_mangle]
pub extern "C" fn formica_status_message(status: u32) -> *const c_char {
    FormicaStatus::from_raw(status)
        .map_or("unknown status\0", FormicaStatus::message)
        .as_ptr()
        .cast()
}

/// 1 for `FORMICA_STATUS_OK`, `FORMICA_STATUS_FALLBACK` and `FORMICA_STATUS_ROSTER_REFUSED`
/// (the call did its work), else 0.
#[no_mangle]
pub extern "C" fn formica_status_is_ok(status: u32) -> i32 {
    i32::from(FormicaStatus::from_raw(status).is_some_and(FormicaStatus::is_ok))
}

/// The arena and scratch a task capacity (1 … 65 535) needs.
///
/// # Safety
/// `out` is NULL or points to a `FormicaSizes`.
#[no_mangle]
pub unsafe extern "C" fn formica_sizes(capacity: u32, out: *mut FormicaSizes) -> FormicaStatus {
    if let Err(s) = check_ptr(out) {
        return s;
    }
    if capacity == 0 || capacity > MAX_CAPACITY {
        return FormicaStatus::CapacityOutOfRange;
    }
    let sizes = FormicaSizes {
        arena_bytes: size_of::<Context>(),
        arena_align: align_of::<Context>(),
        scratch_bytes: scratch_bytes(capacity as usize),
        scratch_align: align_of::<f32>(),
    };
    // SAFETY: checked non-NULL and aligned; the caller's FormicaSizes.
    unsafe { out.write(sizes) };
    FormicaStatus::Ok
}

/// The arena and scratch [`formica_decide_id`] needs for a task capacity (1 … 65 535): the
/// arena of [`formica_sizes`]; a scratch of 17 bytes a task and a little padding, 8-aligned
/// (the rule's 3 bytes a task, and 14 of working memory that the decision reuses).
///
/// # Safety
/// `out` is NULL or points to a `FormicaSizes`.
#[cfg(feature = "ids")]
#[no_mangle]
pub unsafe extern "C" fn formica_id_sizes(capacity: u32, out: *mut FormicaSizes) -> FormicaStatus {
    // SAFETY: forwarded contract.
    let s = unsafe { formica_sizes(capacity, out) };
    if s == FormicaStatus::Ok {
        // SAFETY: written by formica_sizes: non-NULL and aligned.
        unsafe {
            (*out).scratch_bytes = id_scratch_bytes(capacity as usize);
            (*out).scratch_align = align_of::<u64>();
        }
    }
    s
}

/// Reads a canonical LEB128 varint of at most 5 bytes at `at`: (value, next offset).
fn varint(b: &[u8], at: usize) -> Option<(u32, usize)> {
    let mut v = 0u32;
    for i in 0..5usize {
        let byte = *b.get(at + i)?;
        v |= u32::from(byte & 0x7f) << (7 * i);
        if byte & 0x80 == 0 {
            return Some((v, at + i + 1));
        }
    }
    None
}

/// The length of the weight blob at the start of `region` (a flash sector holds the blob
/// followed by erased bytes): magic, version and payload length are read, nothing is
/// validated beyond that (init does).
fn blob_extent(region: &[u8]) -> Result<usize, FormicaStatus> {
    if region.len() < 4 {
        return Err(FormicaStatus::BlobTruncated);
    }
    if region.get(..4) != Some(&formica_core::blob::MAGIC[..]) {
        return Err(FormicaStatus::BlobBadMagic);
    }
    let (_version, at) = varint(region, 4).ok_or(FormicaStatus::BlobMalformed)?;
    let (len, at) = varint(region, at).ok_or(FormicaStatus::BlobMalformed)?;
    let end = (len as usize)
        .checked_add(at)
        .and_then(|e| e.checked_add(4))
        .ok_or(FormicaStatus::BlobTruncated)?;
    if end > region.len() {
        return Err(FormicaStatus::BlobTruncated);
    }
    Ok(end)
}

/// The length of the weight blob at the start of a region of `region_len` bytes (for a blob
/// flashed alone into a sector): `FORMICA_STATUS_OK` and `*blob_len`, or the blob status
/// that [`formica_init`] would also report (an erased sector: `BLOB_BAD_MAGIC`).
///
/// # Safety
/// `region` points to `region_len` readable bytes; `blob_len` to a `size_t`.
#[no_mangle]
pub unsafe extern "C" fn formica_blob_extent(
    region: *const u8,
    region_len: usize,
    blob_len: *mut usize,
) -> FormicaStatus {
    if let Err(s) = check_ptr(region).and(check_ptr(blob_len)) {
        return s;
    }
    // SAFETY: non-NULL; the caller's region of region_len bytes.
    let r = unsafe { core::slice::from_raw_parts(region, region_len) };
    match blob_extent(r) {
        Ok(n) => {
            // SAFETY: checked non-NULL and aligned.
            unsafe { blob_len.write(n) };
            FormicaStatus::Ok
        }
        Err(s) => s,
    }
}

/// Initialises `arena` for decisions of up to `capacity` tasks with the weight blob
/// `blob[0 .. blob_len]` (NULL and 0 for none). The blob is validated here, once: framing,
/// CRC-32, shapes, the deployment rule (the core's blob check).
///
/// Returns `FORMICA_STATUS_OK` (the learned model will decide) or `FORMICA_STATUS_FALLBACK`
/// (the blob was refused, [`formica_weights_status`] says why; the analytic rule will
/// decide): in both cases the arena is ready. Any other status leaves it uninitialised.
///
/// # Safety
/// `arena` points to `arena_len` writable bytes, aligned to `formica_sizes`' `arena_align`;
/// `blob` to `blob_len` readable bytes (or is NULL with `blob_len` 0). The arena must not
/// move and the blob must stay readable and unchanged while the arena is in use.
#[no_mangle]
pub unsafe extern "C" fn formica_init(
    arena: *mut c_void,
    arena_len: usize,
    capacity: u32,
    blob: *const u8,
    blob_len: usize,
) -> FormicaStatus {
    let ctx = arena as *mut Context;
    if let Err(s) = check_ptr(ctx) {
        return s;
    }
    if arena_len < size_of::<Context>() {
        return FormicaStatus::BufferTooSmall;
    }
    if capacity == 0 || capacity > MAX_CAPACITY {
        return FormicaStatus::CapacityOutOfRange;
    }
    if blob.is_null() && blob_len != 0 {
        return FormicaStatus::NullPointer;
    }
    let bytes: &'static [u8] = if blob.is_null() {
        &[]
    } else {
        // SAFETY: the caller's blob of blob_len bytes, readable while the arena is used
        // (contract); u8 needs no alignment.
        unsafe { core::slice::from_raw_parts(blob, blob_len) }
    };
    // SAFETY: ctx is non-NULL, aligned and has size_of::<Context>() writable bytes. Zero
    // bytes are a valid DspTables (integers only); the magic stays 0 until the end.
    unsafe { ptr::write_bytes(ctx.cast::<u8>(), 0, size_of::<Context>()) };
    // SAFETY: the tables field of the zeroed context; it lives as long as the arena, which
    // outlives every use of the model that borrows it (contract: the arena does not move).
    let tables: &'static mut DspTables = unsafe { &mut *ptr::addr_of_mut!((*ctx).tables) };
    let (model, weights, weights_error, id) = match learned(bytes, tables) {
        Ok((m, id)) => (Model::Learned(m), FormicaStatus::Ok, None, id),
        Err(e) => (
            Model::Fallback(DensityCompetition::amf_paper()),
            FormicaStatus::from(e),
            Some(e),
            IdPart::default(),
        ),
    };
    let decided = match model {
        Model::Learned(_) => LEARNED_NAME,
        Model::Fallback(_) => FALLBACK_NAME,
    };
    // SAFETY: fields of the caller's aligned, writable context, written before the magic.
    unsafe {
        ptr::addr_of_mut!((*ctx).model).write(model);
        ptr::addr_of_mut!((*ctx).capacity).write(capacity);
        ptr::addr_of_mut!((*ctx).weights).write(weights);
        ptr::addr_of_mut!((*ctx).weights_error).write(weights_error);
        ptr::addr_of_mut!((*ctx).last_error).write(None);
        ptr::addr_of_mut!((*ctx).decided).write(decided);
        #[cfg(feature = "ids")]
        ptr::addr_of_mut!((*ctx).id).write(id);
        #[cfg(not(feature = "ids"))]
        let () = id;
        ptr::addr_of_mut!((*ctx).magic).write(ARENA_MAGIC);
    }
    if weights == FormicaStatus::Ok {
        FormicaStatus::Ok
    } else {
        FormicaStatus::Fallback
    }
}

/// What an ID blob adds to the learned model: its correction (nothing without `ids`).
#[cfg(feature = "ids")]
type IdPart = Option<IdCorrection>;
/// What an ID blob adds to the learned model: its correction (nothing without `ids`).
#[cfg(not(feature = "ids"))]
type IdPart = ();

/// The learned model from validated bytes, its rows laid out in `tables`, and an ID blob's
/// correction (the model is then the blob's anonymous rule). Never inlined: the temporaries
/// of building it stay out of the caller's frame.
#[inline(never)]
fn learned(
    bytes: &'static [u8],
    tables: &'static mut DspTables,
) -> Result<(Learned, IdPart), BlobError> {
    let weights = RobotQuantWeights::<i8>::new(Blob::parse(bytes)?)?.with_dsp_tables(tables);
    #[cfg(feature = "ids")]
    {
        let id = weights.blob().id_correction();
        Ok((RobotQuantModel::new(weights).deployed_anonymous(), id))
    }
    #[cfg(not(feature = "ids"))]
    {
        let rule = weights.rule();
        Ok((Deployed::new(RobotQuantModel::new(weights), rule), ()))
    }
}

/// Why the arena's weights were refused (`FORMICA_STATUS_OK` if they were not), or
/// `NOT_INITIALISED`.
///
/// # Safety
/// `arena` is NULL or an arena given to [`formica_init`].
#[no_mangle]
pub unsafe extern "C" fn formica_weights_status(arena: *mut c_void) -> FormicaStatus {
    // SAFETY: forwarded contract.
    match unsafe { context(arena) } {
        Ok(c) => c.weights,
        Err(s) => s,
    }
}

/// The name of the model that decides in reports: `formica-w8a8` or `amf-paper` (the
/// fallback), `formica-id-w8a8` for an ID blob (which only [`formica_decide_id`] runs); `""`
/// for an arena that is not initialised.
///
/// # Safety
/// As [`formica_weights_status`].
#[no_mangle]
pub unsafe extern "C" fn formica_model_name(arena: *mut c_void) -> *const c_char {
    // SAFETY: forwarded contract.
    let n: &[u8] = match unsafe { context(arena) } {
        Ok(c) => model_name(c),
        Err(_) => b"\0",
    };
    n.as_ptr().cast()
}

/// The name of the model [`formica_decide_id`] decides with for a roster entry the core takes:
/// `formica-id-w8a8` (an ID blob) or `id-deal` (no ID blob); `""` for an arena that is not
/// initialised.
///
/// # Safety
/// As [`formica_weights_status`].
#[cfg(feature = "ids")]
#[no_mangle]
pub unsafe extern "C" fn formica_id_model_name(arena: *mut c_void) -> *const c_char {
    // SAFETY: forwarded contract.
    let n: &[u8] = match unsafe { context(arena) } {
        Ok(c) if c.id.is_some() && matches!(c.model, Model::Learned(_)) => ID_NAME,
        Ok(_) => ID_DEAL_NAME,
        Err(_) => b"\0",
    };
    n.as_ptr().cast()
}

fn model_name(c: &Context) -> &'static [u8] {
    #[cfg(feature = "ids")]
    if c.id.is_some() {
        return ID_NAME;
    }
    match c.model {
        Model::Learned(_) => LEARNED_NAME,
        Model::Fallback(_) => FALLBACK_NAME,
    }
}

/// One decision. `tasks[0 .. task_count]` (at most the init capacity) with `world` and this
/// `robot`; `scratch` of at least `formica_sizes(task_count).scratch_bytes` bytes (4-aligned);
/// `chosen` of `chosen_len ≥ task_count` entries receives the chosen task indices in the
/// order the knapsack took them, `*chosen_count` their number. `bids` and `h` are NULL or
/// hold `values_len ≥ task_count` floats: this robot's bids b_kj and the model's ĥ_j.
///
/// Returns `FORMICA_STATUS_OK` (learned model) or `FORMICA_STATUS_FALLBACK` (analytic rule)
/// after a decision; any other status leaves `chosen`, `*chosen_count`, `bids` and `h`
/// untouched (the previous decision stands), and [`formica_status_write`] gives the detail.
/// The output buffers must not overlap each other, the scratch or the arena
/// (`FORMICA_STATUS_BUFFERS_OVERLAP` if they do).
///
/// # Safety
/// Every pointer points to the number of elements given (see above); `arena` was given to
/// [`formica_init`]; one call at a time per arena.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn formica_decide(
    arena: *mut c_void,
    world: *const FormicaWorld,
    robot: *const FormicaRobot,
    tasks: *const FormicaTask,
    task_count: u32,
    scratch: *mut c_void,
    scratch_len: usize,
    chosen: *mut u16,
    chosen_len: u32,
    chosen_count: *mut u32,
    bids: *mut f32,
    h: *mut f32,
    values_len: u32,
) -> FormicaStatus {
    // SAFETY: forwarded contract.
    unsafe {
        decide_checked(
            arena,
            None,
            world,
            robot,
            tasks,
            task_count,
            scratch,
            scratch_len,
            chosen,
            chosen_len,
            chosen_count,
            bids,
            h,
            values_len,
        )
    }
    .unwrap_or_else(|s| s)
}

/// One decision of the robot with ID `id` in a swarm of `world->robots` (its roster entry),
/// as [`formica_decide`] otherwise, with a scratch of [`formica_id_sizes`]' bytes, 8-aligned.
///
/// With an ID blob (`formica-host export` of a `train --ids` model) the learned `formica-id`
/// decides: `FORMICA_STATUS_OK`. Without one (none, refused, or an anonymous blob) `id-deal`
/// decides, which needs only the roster entry: `FORMICA_STATUS_FALLBACK`. A roster entry the
/// core refuses (ID ≥ N, N < 2) makes the blob's anonymous rule decide (greedy without an ID
/// blob): `FORMICA_STATUS_ROSTER_REFUSED`, a success. The report ([`formica_report_write`])
/// names the rule that decided: `formica-id-w8a8`, `id-deal` or `formica-w8a8`. Any other
/// status leaves the outputs untouched.
///
/// # Safety
/// As [`formica_decide`].
#[cfg(feature = "ids")]
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn formica_decide_id(
    arena: *mut c_void,
    world: *const FormicaWorld,
    robot: *const FormicaRobot,
    id: u32,
    tasks: *const FormicaTask,
    task_count: u32,
    scratch: *mut c_void,
    scratch_len: usize,
    chosen: *mut u16,
    chosen_len: u32,
    chosen_count: *mut u32,
    bids: *mut f32,
    h: *mut f32,
    values_len: u32,
) -> FormicaStatus {
    // SAFETY: forwarded contract.
    unsafe {
        decide_checked(
            arena,
            Some(id),
            world,
            robot,
            tasks,
            task_count,
            scratch,
            scratch_len,
            chosen,
            chosen_len,
            chosen_count,
            bids,
            h,
            values_len,
        )
    }
    .unwrap_or_else(|s| s)
}

/// [`formica_decide`] and [`formica_decide_id`] (`id`): the arena and every argument checked,
/// then the decision. Inlined into each entry point, whose `id` is a
/// constant: a firmware that calls one of them keeps that path alone, and its frame holds
/// that path's locals alone.
///
/// # Safety
/// As [`formica_decide`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn decide_checked(
    arena: *mut c_void,
    id: Option<u32>,
    world: *const FormicaWorld,
    robot: *const FormicaRobot,
    tasks: *const FormicaTask,
    task_count: u32,
    scratch: *mut c_void,
    scratch_len: usize,
    chosen: *mut u16,
    chosen_len: u32,
    chosen_count: *mut u32,
    bids: *mut f32,
    h: *mut f32,
    values_len: u32,
) -> Result<FormicaStatus, FormicaStatus> {
    // SAFETY: forwarded contract.
    let ctx = unsafe { context(arena) }?;
    check_ptr(world)?;
    check_ptr(robot)?;
    check_ptr(chosen_count)?;
    check_ptr(chosen)?;
    let n = task_count as usize;
    if n == 0 {
        ctx.last_error = Some(Error::NoTasks);
        return Err(FormicaStatus::NoTasks);
    }
    check_ptr(tasks)?;
    if task_count > ctx.capacity {
        ctx.last_error = Some(Error::TooManyTasks {
            tasks: n,
            capacity: ctx.capacity as usize,
        });
        return Err(FormicaStatus::TooManyTasks);
    }
    let sp = scratch as *mut f32;
    check_ptr(sp)?;
    #[cfg(feature = "ids")]
    let (need, work) = match id {
        Some(_) => {
            check_ptr(scratch as *mut u64)?;
            (id_scratch_bytes(n), id_kept_bytes(n))
        }
        None => (scratch_bytes(n), 0),
    };
    #[cfg(not(feature = "ids"))]
    let (need, work) = (scratch_bytes(n), 0usize);
    if scratch_len < need || chosen_len < task_count {
        return Err(FormicaStatus::BufferTooSmall);
    }
    for p in [bids, h] {
        if !p.is_null() {
            if !aligned(p) {
                return Err(FormicaStatus::Misaligned);
            }
            if values_len < task_count {
                return Err(FormicaStatus::BufferTooSmall);
            }
        }
    }
    let regions = [
        (arena as usize, size_of::<Context>()),
        (sp as usize, need),
        (chosen as usize, 2 * n),
        (chosen_count as usize, 4),
        (bids as usize, if bids.is_null() { 0 } else { 4 * n }),
        (h as usize, if h.is_null() { 0 } else { 4 * n }),
    ];
    for (i, a) in regions.iter().enumerate() {
        if regions.iter().skip(i + 1).any(|b| overlap(*a, *b)) {
            return Err(FormicaStatus::BuffersOverlap);
        }
    }
    // SAFETY: every pointer checked non-NULL and aligned above, the lengths are the caller's
    // (contract), and the mutable regions do not overlap each other or the arena.
    let (world, robot, tasks, out, h_out) = unsafe {
        let w = *world;
        let r = *robot;
        let t = core::slice::from_raw_parts(tasks.cast::<Task>(), n);
        let out = core::slice::from_raw_parts_mut(chosen, n);
        let h_out = if h.is_null() {
            None
        } else {
            Some(core::slice::from_raw_parts_mut(h, n))
        };
        (w, r, t, out, h_out)
    };
    // the decision's scratch (values, bids, order: 10 bytes a task) from byte `work` on
    // SAFETY: `work + 10·n ≤ need ≤ scratch_len`, `work` a multiple of 8 (the scratch is
    // 4-aligned, 8-aligned for an ID decision); made only after the ID rule's working memory,
    // which shares these bytes, was let go (`rule.release()`).
    let decision_scratch = || unsafe {
        let sp = sp.cast::<u8>().add(work).cast::<f32>();
        ScratchSlices {
            values: core::slice::from_raw_parts_mut(sp, n),
            weights: core::slice::from_raw_parts_mut(sp.add(n), n),
            order: core::slice::from_raw_parts_mut(sp.add(2 * n).cast::<u16>(), n),
        }
    };
    let world = World {
        width: world.width,
        height: world.height,
        robots: world.robots,
        eps: world.eps,
    };
    let robot = Robot {
        x: robot.x,
        y: robot.y,
        capacity: robot.capacity,
    };
    let refuse = |ctx: &mut Context, e: Error| {
        ctx.last_error = Some(e);
        FormicaStatus::from(e)
    };
    let scn = match Scenario::new(tasks, world) {
        Ok(s) => s,
        Err(e) => return Err(refuse(ctx, e)),
    };
    if let Err(e) = robot.check(scn.world()) {
        return Err(refuse(ctx, e));
    }
    let decided = match id {
        #[cfg(feature = "ids")]
        Some(id) => {
            // SAFETY: the scratch's first `need` bytes, 8-aligned (checked), apart from the
            // decision's outputs (checked); the decision's slices come after the rule lets go.
            let (kept, keys, order, bids) = unsafe { id_slices(sp.cast::<u8>(), n, work) };
            let roster = Roster {
                id,
                robots: scn.world().robots,
            };
            let deal = DealSlices { rank: kept.0, keys };
            let shares = ShareSlices {
                left: kept.1,
                order,
                bids,
            };
            let correction = ctx.id;
            decide_id(
                &mut ctx.model,
                correction,
                &scn,
                &robot,
                roster,
                (deal, shares),
                decision_scratch,
                out,
                h_out,
            )
        }
        _ => decide_anonymous(ctx, &scn, &robot, decision_scratch, out, h_out),
    };
    let (k, ok, name) = decided.map_err(|e| refuse(ctx, e))?;
    if !bids.is_null() {
        // SAFETY: the bids are the decision scratch's weights, n floats from byte
        // `work + 4·n`, written by the decision; `bids` holds n floats (checked) and does not
        // overlap the scratch.
        unsafe {
            ptr::copy_nonoverlapping(sp.cast::<u8>().add(work).cast::<f32>().add(n), bids, n)
        };
    }
    ctx.decided = name;
    // SAFETY: checked non-NULL and aligned.
    unsafe { chosen_count.write(k as u32) };
    ctx.last_error = None;
    Ok(ok)
}

/// A decision, the status it ends with and the report name of the rule that made it.
type Decided = Result<(usize, FormicaStatus, &'static [u8]), Error>;

/// The decision after the model's set-level pass (`decide_prepared_into`). Never inlined: its
/// frame and the pass's ([`prepare`]) are each on the stack alone.
#[inline(never)]
fn decide_prepared<M: CompetitionModel>(
    scn: &Scenario<'_>,
    robot: &Robot,
    model: &M,
    scratch: ScratchSlices<'_>,
    out: &mut [u16],
    h: Option<&mut [f32]>,
) -> Result<usize, Error> {
    decide_prepared_into(scn, robot, model, scratch, out, h)
}

/// [`formica_decide`]'s decision after the checks. Inlined: its locals join the caller's
/// frame rather than adding one to the set-level pass's chain (the deepest).
#[inline(always)]
fn decide_anonymous<'s>(
    ctx: &mut Context,
    scn: &Scenario<'_>,
    robot: &Robot,
    scratch: impl FnOnce() -> ScratchSlices<'s>,
    out: &mut [u16],
    h: Option<&mut [f32]>,
) -> Decided {
    #[cfg(feature = "ids")]
    if ctx.id.is_some() {
        return Err(Error::RosterRequired);
    }
    prepare(&mut ctx.model, scn)?;
    match &ctx.model {
        Model::Learned(m) => Ok((
            decide_prepared(scn, robot, m, scratch(), out, h)?,
            FormicaStatus::Ok,
            LEARNED_NAME,
        )),
        Model::Fallback(m) => Ok((
            decide_prepared(scn, robot, m, scratch(), out, h)?,
            FormicaStatus::Fallback,
            FALLBACK_NAME,
        )),
    }
}

/// [`formica_decide_id`]'s decision after the checks: `formica-id` with an ID blob's
/// correction, else `id-deal`; a roster entry the core refuses makes the blob's anonymous
/// rule (or, without one, greedy) decide.
#[cfg(feature = "ids")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn decide_id<'s>(
    model: &mut Model,
    correction: Option<IdCorrection>,
    scn: &Scenario<'_>,
    robot: &Robot,
    roster: Roster,
    (deal, shares): (DealSlices<'_>, ShareSlices<'_>),
    scratch: impl FnOnce() -> ScratchSlices<'s>,
    out: &mut [u16],
    h: Option<&mut [f32]>,
) -> Decided {
    match (model, correction) {
        (Model::Learned(m), Some(c)) => {
            let mut rule = IdOwnedSlices::with_store(m, c, roster, deal, shares);
            rule.assume_capacity(robot.capacity);
            let (ok, name) = match begin_id(&mut rule, scn) {
                Ok(()) => (FormicaStatus::Ok, ID_NAME),
                Err(IdError::Roster(_)) => (FormicaStatus::RosterRefused, LEARNED_NAME),
                Err(IdError::Core(e)) => return Err(e),
            };
            rule.release();
            Ok((
                decide_prepared(scn, robot, &rule, scratch(), out, h)?,
                ok,
                name,
            ))
        }
        _ => {
            let mut rule = IdDealIn::with_store(roster, deal);
            rule.prepare(scn)?;
            rule.store_mut().release();
            let ok = if rule.refused().is_some() {
                FormicaStatus::RosterRefused
            } else {
                FormicaStatus::Fallback
            };
            Ok((
                decide_prepared(scn, robot, &rule, scratch(), out, h)?,
                ok,
                ID_DEAL_NAME,
            ))
        }
    }
}

/// The ID rule's set-level work (the deal, the model's pass, the owners' shares). Never
/// inlined, as [`prepare`].
#[cfg(feature = "ids")]
#[inline(never)]
fn begin_id(rule: &mut IdOwnedSlices<'_, &mut Learned>, scn: &Scenario<'_>) -> Result<(), IdError> {
    rule.begin(scn)
}

/// The model's set-level pass. Never inlined: its working memory (for the learned model, the
/// running sums over the task set) lives in a frame that is gone before the per-task work,
/// so the two do not add up on the caller's stack.
#[inline(never)]
fn prepare(model: &mut Model, scn: &Scenario<'_>) -> Result<(), Error> {
    match model {
        Model::Learned(m) => m.prepare(scn),
        Model::Fallback(m) => m.prepare(scn),
    }
}

/// A `fmt::Write` into a byte buffer that refuses to overflow.
struct Buf<'a> {
    out: &'a mut [u8],
    len: usize,
}

impl fmt::Write for Buf<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len.checked_add(s.len()).ok_or(fmt::Error)?;
        let dst = self.out.get_mut(self.len..end).ok_or(fmt::Error)?;
        frame::put(dst, 0, s.as_bytes());
        self.len = end;
        Ok(())
    }
}

/// Runs `f` on a buffer over `out[0 .. out_len]` and stores the bytes written in `*written`.
///
/// # Safety
/// `out` points to `out_len` writable bytes; `written` to a `size_t`.
unsafe fn with_text(
    out: *mut c_char,
    out_len: usize,
    written: *mut usize,
    f: impl FnOnce(&mut Buf<'_>) -> fmt::Result,
) -> FormicaStatus {
    if let Err(s) = check_ptr(out).and(check_ptr(written)) {
        return s;
    }
    // SAFETY: non-NULL; the caller's buffer of out_len bytes.
    let bytes = unsafe { core::slice::from_raw_parts_mut(out.cast::<u8>(), out_len) };
    let mut b = Buf { out: bytes, len: 0 };
    if f(&mut b).is_err() {
        return FormicaStatus::BufferTooSmall;
    }
    // SAFETY: checked non-NULL and aligned.
    unsafe { written.write(b.len) };
    FormicaStatus::Ok
}

fn fnv_of(values: &[f32]) -> u64 {
    let mut f = Fnv1a64::new();
    for v in values {
        f.write(&v.to_bits().to_le_bytes());
    }
    f.finish()
}

/// Writes the decision report of docs/firmware.md ("Report format": model, robot, tasks,
/// chosen indices, the FNV-1a 64 checksums of the bids and of ĥ, `ok`) into
/// `out[0 .. out_len]` (not NUL-terminated) and its length into `*written`. `header` is the
/// tasks message's header (NULL: no robot and tasks lines), `chosen[0 .. chosen_count]`, `bids`
/// and `h` the `count` values [`formica_decide`] wrote.
///
/// # Safety
/// Every pointer points to the number of elements given; `arena` was given to
/// [`formica_init`].
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn formica_report_write(
    arena: *mut c_void,
    header: *const FormicaInputHeader,
    chosen: *const u16,
    chosen_count: u32,
    bids: *const f32,
    h: *const f32,
    count: u32,
    out: *mut c_char,
    out_len: usize,
    written: *mut usize,
) -> FormicaStatus {
    // SAFETY: forwarded contract.
    let ctx = match unsafe { context(arena) } {
        Ok(c) => c,
        Err(s) => return s,
    };
    if let Err(s) = check_ptr(chosen).and(check_ptr(bids)).and(check_ptr(h)) {
        return s;
    }
    if !header.is_null() && !aligned(header) {
        return FormicaStatus::Misaligned;
    }
    // SAFETY: checked non-NULL and aligned; the caller's element counts.
    let (hd, chosen, bids, h) = unsafe {
        (
            header.as_ref().copied(),
            core::slice::from_raw_parts(chosen, chosen_count as usize),
            core::slice::from_raw_parts(bids, count as usize),
            core::slice::from_raw_parts(h, count as usize),
        )
    };
    let report = Report {
        model: name_str(ctx.decided),
        robot: hd.map(|x| x.robot_index),
        tasks: hd.map(|x| x.tasks),
        outcome: Outcome::Decided {
            chosen,
            b_fnv1a64: fnv_of(bids),
            h_fnv1a64: fnv_of(h),
        },
    };
    // SAFETY: forwarded contract.
    unsafe { with_text(out, out_len, written, |b| report.write_to(b)) }
}

/// Writes a status line, `status <name>: <message>`, and for an arena's own refusals the
/// detail the core gives: `error core: <detail>` after a refused decision (the line
/// docs/firmware.md's reports print), `error blob: <detail>` for `formica_weights_status`.
/// Lines end in `\n`; not NUL-terminated; `*written` gets the length. `arena` may be NULL.
///
/// # Safety
/// `out` points to `out_len` writable bytes, `written` to a `size_t`; `arena` is NULL or was
/// given to [`formica_init`].
#[no_mangle]
pub unsafe extern "C" fn formica_status_write(
    arena: *mut c_void,
    status: u32,
    out: *mut c_char,
    out_len: usize,
    written: *mut usize,
) -> FormicaStatus {
    let st = FormicaStatus::from_raw(status);
    // SAFETY: forwarded contract (NULL is refused by `context`).
    let ctx = unsafe { context(arena) }.ok();
    let core_error = ctx.as_ref().and_then(|c| c.last_error);
    let blob_error = ctx.as_ref().and_then(|c| c.weights_error);
    // SAFETY: forwarded contract.
    unsafe {
        with_text(out, out_len, written, |b| {
            use fmt::Write as _;
            match st {
                Some(s) => {
                    let m = s.message();
                    writeln!(
                        b,
                        "status {}: {}",
                        s.name(),
                        m.strip_suffix('\0').unwrap_or(m)
                    )?;
                    let code = s as u32;
                    if (10..30).contains(&code) {
                        if let Some(e) = core_error {
                            writeln!(b, "error core: {e}")?;
                        }
                    } else if (30..50).contains(&code) || s == FormicaStatus::Fallback {
                        if let Some(e) = blob_error {
                            writeln!(b, "error blob: {e}")?;
                        }
                    }
                    Ok(())
                }
                None => writeln!(b, "status {status}: unknown status"),
            }
        })
    }
}

/// Checks a tasks message (the input format of docs/firmware.md: `FMFI` v1, header, tasks,
/// CRC-32) of `len` bytes and gives its header and a pointer to its tasks, read in place:
/// `*tasks` points into `payload` (at byte 44, so `payload` must be 4-aligned).
///
/// # Safety
/// `payload` points to `len` readable bytes; `header` to a `FormicaInputHeader`; `tasks` to
/// a pointer.
#[no_mangle]
pub unsafe extern "C" fn formica_input_parse(
    payload: *const u8,
    len: usize,
    header: *mut FormicaInputHeader,
    tasks: *mut *const FormicaTask,
) -> FormicaStatus {
    if let Err(s) = check_ptr(payload)
        .and(check_ptr(header))
        .and(check_ptr(tasks))
    {
        return s;
    }
    if cfg!(target_endian = "big") {
        return FormicaStatus::InputUnsupported;
    }
    // SAFETY: non-NULL; the caller's len bytes.
    let bytes = unsafe { core::slice::from_raw_parts(payload, len) };
    let input = match Input::parse(bytes) {
        Ok(i) => i,
        Err(e) => return FormicaStatus::from(e),
    };
    let first = payload.wrapping_add(formica_fw_report::input::HEADER_LEN);
    if !aligned(first.cast::<FormicaTask>()) {
        return FormicaStatus::Misaligned;
    }
    let hd = input.header();
    let value = FormicaInputHeader {
        robot_index: hd.robot_index,
        world: FormicaWorld {
            width: hd.world.width,
            height: hd.world.height,
            robots: hd.world.robots,
            eps: hd.world.eps,
        },
        robot: FormicaRobot {
            x: hd.robot.x,
            y: hd.robot.y,
            capacity: hd.robot.capacity,
        },
        tasks: hd.tasks,
    };
    // SAFETY: checked non-NULL and aligned; `first` lies within the payload (the framing
    // check passed, so the payload holds 44 + 12·T + 4 bytes) and is 4-aligned.
    unsafe {
        header.write(value);
        tasks.write(first.cast::<FormicaTask>());
    }
    FormicaStatus::Ok
}

/// Checks a frame header (its first 12 bytes of `len`) for a receiver holding at most
/// `max_payload` payload bytes: `*kind` and `*payload_len` are set on `OK`, and
/// `*payload_len` also on `FRAME_TOO_LONG` and `FRAME_UNKNOWN_KIND` (to skip the frame).
///
/// # Safety
/// `bytes` points to `len` readable bytes; `kind` to a byte; `payload_len` to a `uint32_t`.
#[no_mangle]
pub unsafe extern "C" fn formica_frame_header(
    bytes: *const u8,
    len: usize,
    max_payload: u32,
    kind: *mut u8,
    payload_len: *mut u32,
) -> FormicaStatus {
    if let Err(s) = check_ptr(bytes)
        .and(check_ptr(kind))
        .and(check_ptr(payload_len))
    {
        return s;
    }
    // SAFETY: non-NULL; the caller's len bytes.
    let b = unsafe { core::slice::from_raw_parts(bytes, len) };
    match frame::parse_header(b, max_payload) {
        Ok(hd) => {
            // SAFETY: checked non-NULL and aligned.
            unsafe {
                kind.write(hd.kind as u8);
                payload_len.write(hd.len);
            }
            FormicaStatus::Ok
        }
        Err((s, l)) => {
            if matches!(
                s,
                FormicaStatus::FrameTooLong | FormicaStatus::FrameUnknownKind
            ) {
                // SAFETY: checked non-NULL and aligned.
                unsafe { payload_len.write(l) };
            }
            s
        }
    }
}

/// Checks a whole frame of exactly `len` bytes (header, payload, CRC-32).
///
/// # Safety
/// `bytes` points to `len` readable bytes.
#[no_mangle]
pub unsafe extern "C" fn formica_frame_check(bytes: *const u8, len: usize) -> FormicaStatus {
    if let Err(s) = check_ptr(bytes) {
        return s;
    }
    // SAFETY: non-NULL; the caller's len bytes.
    let b = unsafe { core::slice::from_raw_parts(bytes, len) };
    match frame::check(b) {
        Ok(_) => FormicaStatus::Ok,
        Err(s) => s,
    }
}

/// Writes a frame of `kind` around `payload[0 .. len]` (NULL with 0 for none) into
/// `out[0 .. out_len]`; `*written` gets its length (`16 + len`).
///
/// # Safety
/// `payload` points to `len` readable bytes (or is NULL with `len` 0); `out` to `out_len`
/// writable bytes not overlapping it; `written` to a `size_t`.
#[no_mangle]
pub unsafe extern "C" fn formica_frame_write(
    kind: u8,
    payload: *const u8,
    len: usize,
    out: *mut u8,
    out_len: usize,
    written: *mut usize,
) -> FormicaStatus {
    let Some(k) = FormicaFrameKind::from_raw(kind) else {
        return FormicaStatus::FrameUnknownKind;
    };
    if let Err(s) = check_ptr(out).and(check_ptr(written)) {
        return s;
    }
    if payload.is_null() && len != 0 {
        return FormicaStatus::NullPointer;
    }
    if !payload.is_null() && overlap((payload as usize, len), (out as usize, out_len)) {
        return FormicaStatus::BuffersOverlap;
    }
    // SAFETY: non-NULL (or empty) and the caller's lengths; the two do not overlap.
    let (p, o) = unsafe {
        (
            if payload.is_null() {
                &[][..]
            } else {
                core::slice::from_raw_parts(payload, len)
            },
            core::slice::from_raw_parts_mut(out, out_len),
        )
    };
    match frame::write(k, p, o) {
        Ok(n) => {
            // SAFETY: checked non-NULL and aligned.
            unsafe { written.write(n) };
            FormicaStatus::Ok
        }
        Err(s) => s,
    }
}

/// Seals a frame in place: the payload is already at `buf[12 .. 12 + len]` (a report written
/// there by [`formica_report_write`], say); writes the header before it and the CRC-32 after
/// it, and `*written` gets the frame's length (`16 + len`). No second buffer, no copy.
///
/// # Safety
/// `buf` points to `buf_len` writable bytes; `written` to a `size_t`.
#[no_mangle]
pub unsafe extern "C" fn formica_frame_seal(
    kind: u8,
    buf: *mut u8,
    buf_len: usize,
    len: usize,
    written: *mut usize,
) -> FormicaStatus {
    let Some(k) = FormicaFrameKind::from_raw(kind) else {
        return FormicaStatus::FrameUnknownKind;
    };
    if let Err(s) = check_ptr(buf).and(check_ptr(written)) {
        return s;
    }
    // SAFETY: non-NULL; the caller's buf_len bytes.
    let b = unsafe { core::slice::from_raw_parts_mut(buf, buf_len) };
    match frame::seal(k, b, len) {
        Ok(n) => {
            // SAFETY: checked non-NULL and aligned.
            unsafe { written.write(n) };
            FormicaStatus::Ok
        }
        Err(s) => s,
    }
}
