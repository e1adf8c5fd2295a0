//! # formica-firmware: a robot's decision loop on a Cortex-M4F (QEMU mps2-an386)
//!
//! At reset the image paints its stack ([`stack`]), builds its competition model from the
//! weight blob in its own flash region ([`model`]; without valid weights, the analytic
//! fallback), enables UART0 ([`uart`]) and announces itself with an info frame (`# ready
//! model NAME weights ok` or `… fallback <why>`). Then it loops: read a frame
//! (`formica_core::frame`: length, CRC-32), and for a tasks message (the input format of
//! docs/firmware.md, `formica_fw_report::Input`) validate it with the core's own checks,
//! decide (`formica_core::decide`, SPEC.md §4) and send a report frame (the report of
//! `formica_fw_report::report`: chosen task indices and the FNV-1a-64 checksums of the bids
//! and ĥ). A refused frame or message gets a status frame (the report of the refusal, then
//! `kept chosen N: j …` or `kept none`): the previous decision stands. An end frame makes it
//! print its `# ` measurement lines (stack high-water mark, sizes, the names of the
//! instruction-count intervals of [`markers`]) over semihosting and exit with status 0. A
//! panic or a fault exits 1 (never a hang). docs/firmware.md has the formats, the scripts and
//! the measured figures.
//!
//! Memory: the code in flash, the weights in their own flash region, read in place; the
//! core's scratch, the choice list and the receive buffer (one frame: the task list, read in
//! place) are statics of the profile's capacity `T` (64 with feature `small`, else 4096), so
//! RAM = `.data + .bss` (fixed by T) + the stack (measured).
#![no_std]
#![no_main]

mod markers;
mod model;
mod stack;
mod uart;

use core::fmt::{self, Write as _};
#[cfg(any(feature = "selftest-panic", feature = "selftest-deal"))]
use core::hint::black_box;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hio};
use formica_core::frame::{self, FrameError, Kind};
use formica_core::{decide, Choice, Scenario, Scratch, Task};
use formica_fw_report::{bid_checksum, h_checksum, Input, Outcome, Report};

/// Task capacity of this build (the memory profile's T).
const CAPACITY: usize = if cfg!(feature = "small") {
    formica_fw_report::SMALL_CAPACITY
} else {
    formica_fw_report::BIG_CAPACITY
};
/// Name of the memory profile.
const PROFILE: &str = if cfg!(feature = "small") {
    "small"
} else {
    "big"
};
/// The largest payload this robot takes: one tasks message of `CAPACITY` tasks.
const MAX_PAYLOAD: usize = formica_fw_report::input::HEADER_LEN
    + formica_fw_report::input::TASK_LEN * CAPACITY
    + formica_fw_report::input::CRC_LEN;
/// Bytes of the receive buffer: one frame.
const RX_BYTES: usize = frame::HEADER_LEN + MAX_PAYLOAD + frame::CRC_LEN;

/// Labels of the instruction-count intervals, in the order they run (validate, decide and
/// h-checksum once per tasks message).
const INTERVALS: [&str; 5] = ["markers", "model", "validate", "decide", "h-checksum"];

/// The receive buffer, 4-aligned: a tasks message's payload starts at byte 12, its tasks at
/// byte 12 + 44, so they are read in place as `Task`s.
#[repr(C, align(4))]
struct Rx([u8; RX_BYTES]);

/// Semihosting stdout; output is dropped if the host refuses it.
struct Host(Option<hio::HostStream>);

impl Host {
    fn open() -> Self {
        Self(hio::hstdout().ok())
    }
}

impl fmt::Write for Host {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        match self.0.as_mut() {
            Some(h) => h.write_str(s),
            None => Ok(()),
        }
    }
}

/// What the run leaves for the measurement lines.
struct Run {
    intervals: usize,
    decisions: u32,
    refusals: u32,
    stack_decide: Option<usize>,
}

/// The failure self-tests of features `selftest-panic` and `selftest-fault` (ci.sh): a real
/// bounds-check panic and an undefined instruction must both end in exit status 1.
#[inline(always)]
fn selftest() {
    #[cfg(feature = "selftest-panic")]
    {
        let empty: [u32; 0] = [];
        let _ = empty[black_box(3usize)];
    }
    #[cfg(feature = "selftest-fault")]
    cortex_m::asm::udf();
    // id-deal's reference deal (docs/ids.md §2) must come out here exactly as on x86-64
    #[cfg(feature = "selftest-deal")]
    match black_box(formica_core::id_deal::reference_check()) {
        Ok(()) => {
            let _ = Host::open().write_str("# id-deal reference order: equal\n");
        }
        Err(rank) => fail(format_args!(
            "id-deal reference order differs at rank {rank}\n"
        )),
    }
}

/// Why a frame or a message was refused.
enum Refusal<'a> {
    /// A tasks message the input check or the core refused: its report.
    Message(Report<'a>),
    /// A frame refused before its payload was read.
    Frame(FrameError),
}

/// Sends a frame of `kind` whose payload `text` writes (twice: its length, then its bytes).
/// One instance for every frame (`dyn`): flash over speed, frames are not the hot path.
#[inline(never)]
fn send(kind: Kind, text: &dyn Fn(&mut dyn fmt::Write) -> fmt::Result) {
    // a payload that does not format is not sent; nothing of ours fails to format
    let _ = frame::send_text(kind, text, uart::send);
}

/// The tasks of a framing-checked message, read in place from the receive buffer.
#[allow(unsafe_code)]
fn tasks_in_place<'a>(rx: &'a Rx, input: &Input<'_>) -> &'a [Task] {
    const AT: usize = frame::HEADER_LEN + formica_fw_report::input::HEADER_LEN;
    const _: () = assert!(AT.is_multiple_of(core::mem::align_of::<Task>()));
    const _: () = assert!(core::mem::size_of::<Task>() == formica_fw_report::input::TASK_LEN);
    let n = input.len();
    if cfg!(target_endian = "big") || AT + n * formica_fw_report::input::TASK_LEN > RX_BYTES {
        return &[];
    }
    // SAFETY: `input` was parsed from the payload at rx.0[12 ..]: its framing check passed,
    // so bytes AT … AT + 12·n lie inside the buffer (checked again above) and hold n tasks,
    // each three little-endian f32 (this target is little-endian). `Task` is `repr(C)`,
    // three f32 with no padding, and every bit pattern is a valid f32; the buffer is
    // 4-aligned (`Rx`) and AT is a multiple of 4. The slice borrows `rx`, so the bytes do not
    // change while it lives.
    unsafe { core::slice::from_raw_parts(rx.0.as_ptr().add(AT).cast::<Task>(), n) }
}

/// The robot's loop state.
struct Robot<'m, 'b> {
    model: &'m mut model::Model<'m>,
    scratch: &'b mut Scratch<CAPACITY>,
    out: &'b mut Choice<CAPACITY>,
    /// Whether `out` holds a decision (the one that stands).
    decided: bool,
    run: Run,
}

impl Robot<'_, '_> {
    /// A status frame: the refusal (a report with its `error …` line, or `error frame: …`),
    /// then the decision that stands.
    #[inline(never)]
    fn refuse(&mut self, refusal: Refusal<'_>) {
        self.run.refusals += 1;
        let kept = if self.decided {
            Some(self.out.as_slice())
        } else {
            None
        };
        send(Kind::Status, &|w| {
            match &refusal {
                Refusal::Message(r) => r.write_to(&mut &mut *w)?,
                Refusal::Frame(e) => writeln!(w, "error frame: {e}")?,
            }
            match kept {
                Some(c) => {
                    write!(w, "kept chosen {}:", c.len())?;
                    for j in c {
                        write!(w, " {j}")?;
                    }
                    writeln!(w)
                }
                None => writeln!(w, "kept none"),
            }
        });
    }

    /// One tasks message at rx.0[12 .. 12 + len]: validate, decide, report (or refuse).
    fn on_tasks(&mut self, rx: &Rx, len: usize) {
        let name = self.model.name();
        let payload =
            rx.0.get(frame::HEADER_LEN..frame::HEADER_LEN + len)
                .unwrap_or_default();
        let input = match Input::parse(payload) {
            Ok(i) => i,
            Err(e) => {
                return self.refuse(Refusal::Message(Report {
                    model: name,
                    robot: None,
                    tasks: None,
                    outcome: Outcome::Input(e),
                }))
            }
        };
        let h = *input.header();
        let report = |outcome| Report {
            model: name,
            robot: Some(h.robot_index),
            tasks: Some(h.tasks),
            outcome,
        };
        let tasks = tasks_in_place(rx, &input);
        self.run.intervals = self.run.intervals.max(INTERVALS.len() - 2);
        let scn = match markers::measure((tasks, h.world), |(t, w)| Scenario::new(t, w)) {
            Ok(s) => s,
            Err(e) => return self.refuse(Refusal::Message(report(Outcome::Core(e)))),
        };
        let me = h.robot;
        self.run.intervals = self.run.intervals.max(INTERVALS.len() - 1);
        let (model, scratch, out) = (&mut *self.model, &mut *self.scratch, &mut *self.out);
        // the ids build: the robot's ID is the input's robot index, in a swarm of its N
        #[cfg(feature = "ids")]
        model.use_roster(h.robot_index, h.world.robots);
        let decided = markers::measure((&scn, &me), |(scn, me)| {
            decide_now(scn, me, model, scratch, out)
        });
        self.run.stack_decide = Some(stack::peak());
        // which rule decided: () but in the ids build
        #[allow(clippy::let_unit_value)]
        let rule = match decided {
            Ok(rule) => rule,
            Err(e) => return self.refuse(Refusal::Message(report(Outcome::Core(e)))),
        };
        self.decided = true;
        self.run.decisions += 1;
        self.run.intervals = INTERVALS.len();
        let model = &*self.model;
        let scratch = &*self.scratch;
        let h_fnv1a64 =
            markers::measure((&scn, &me), |(scn, me)| h_checksum(scn, me, model, scratch));
        let b_fnv1a64 = bid_checksum(&scn, scratch);
        let r = Report {
            model: model.decided_by(rule),
            ..report(Outcome::Decided {
                chosen: self.out.as_slice(),
                b_fnv1a64,
                h_fnv1a64,
            })
        };
        send(Kind::Report, &|w| r.write_to(&mut &mut *w));
    }
}

/// The decision, out of line: compiled on its own, not into the frame loop. The `ids`
/// build's learned model decides with `formica-id`, or with the blob's anonymous rule for a
/// roster entry the core refuses (`formica_core::id_rule::decide_or_anonymous`).
#[inline(never)]
fn decide_now(
    scn: &Scenario<'_>,
    me: &formica_core::Robot,
    model: &mut model::Model<'_>,
    scratch: &mut Scratch<CAPACITY>,
    out: &mut Choice<CAPACITY>,
) -> formica_core::Result<model::Decision> {
    #[cfg(feature = "ids")]
    return match model {
        model::Model::Learned(m) => {
            formica_core::id_rule::decide_or_anonymous(scn, me, m, scratch, out).map(Some)
        }
        model::Model::Fallback(..) => decide(scn, me, model, scratch, out).map(|()| None),
    };
    #[cfg(not(feature = "ids"))]
    decide(scn, me, model, scratch, out)
}

fn measurements(w: &mut Host, run: &Run) -> fmt::Result {
    writeln!(w, "# profile {PROFILE} capacity {CAPACITY}")?;
    writeln!(w, "# decisions {} refusals {}", run.decisions, run.refusals)?;
    write!(w, "# intervals")?;
    for label in INTERVALS.iter().take(run.intervals) {
        write!(w, " {label}")?;
    }
    writeln!(w)?;
    writeln!(w, "# sizeof_scratch {}", size_of::<Scratch<CAPACITY>>())?;
    writeln!(w, "# sizeof_choice {}", size_of::<Choice<CAPACITY>>())?;
    writeln!(w, "# sizeof_rx {}", size_of::<Rx>())?;
    writeln!(w, "# sizeof_model {}", size_of::<model::Model<'static>>())?;
    writeln!(w, "# stack_region_bytes {}", stack::region())?;
    if let Some(s) = run.stack_decide {
        writeln!(w, "# stack_peak_decide_bytes {s}")?;
    }
    writeln!(w, "# stack_peak_bytes {}", stack::peak())
}

#[entry]
fn main() -> ! {
    // cortex-m-rt turns these into `&'static mut` (zeroed statics in .bss, no stack copy).
    static mut SCRATCH: Scratch<CAPACITY> = Scratch::new();
    static mut CHOICE: Choice<CAPACITY> = Choice::new();
    static mut RX: Rx = Rx([0; RX_BYTES]);
    stack::paint();
    markers::calibrate();
    let mut slot = core::mem::MaybeUninit::uninit();
    let mut tables = model::Tables::new();
    let model = markers::measure((&mut slot, &mut tables), |(s, t)| model::build(s, t));
    uart::init();
    let (name, why) = match model {
        model::Model::Learned(_) => (model::LEARNED_NAME, None),
        model::Model::Fallback(_, e) => (model::FALLBACK_NAME, Some(*e)),
    };
    send(Kind::Info, &|w| match why {
        None => writeln!(w, "# ready model {name} weights ok"),
        Some(e) => writeln!(w, "# ready model {name} fallback {e}"),
    });
    selftest();
    let mut robot = Robot {
        model,
        scratch: SCRATCH,
        out: CHOICE,
        decided: false,
        run: Run {
            intervals: 2,
            decisions: 0,
            refusals: 0,
            stack_decide: None,
        },
    };
    let rx: &mut Rx = RX;
    let max_payload = MAX_PAYLOAD as u32;
    loop {
        let (head, _) = rx.0.split_at_mut(frame::HEADER_LEN);
        uart::read_exact(head);
        let mut parsed = frame::parse_header(head, max_payload);
        if let Err((e @ (FrameError::BadMagic | FrameError::ReservedNotZero), _)) = parsed {
            robot.refuse(Refusal::Frame(e));
            // slide byte by byte until the four bytes at the front are the magic again
            loop {
                head.copy_within(1.., 0);
                if let Some(last) = head.last_mut() {
                    *last = uart::read_byte();
                }
                if head.starts_with(&frame::MAGIC) {
                    break;
                }
            }
            parsed = frame::parse_header(head, max_payload);
        }
        let h = match parsed {
            Ok(h) => h,
            Err((e @ (FrameError::TooLong | FrameError::UnknownKind), len)) => {
                robot.refuse(Refusal::Frame(e));
                for _ in 0..u64::from(len) + frame::CRC_LEN as u64 {
                    let _ = uart::read_byte(); // skip it
                }
                continue;
            }
            Err((e, _)) => {
                robot.refuse(Refusal::Frame(e));
                continue;
            }
        };
        let len = h.len as usize; // ≤ MAX_PAYLOAD (parse_header)
        let whole = frame::HEADER_LEN + len + frame::CRC_LEN;
        if let Some(rest) = rx.0.get_mut(frame::HEADER_LEN..whole) {
            uart::read_exact(rest);
        }
        if let Err(e) = frame::check(rx.0.get(..whole).unwrap_or_default()) {
            robot.refuse(Refusal::Frame(e));
            continue;
        }
        match h.kind {
            Kind::End => break,
            Kind::Tasks => robot.on_tasks(rx, len),
            _ => robot.refuse(Refusal::Frame(FrameError::UnknownKind)),
        }
    }
    let mut w = Host::open();
    let printed = measurements(&mut w, &robot.run).is_ok();
    debug::exit(if printed {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    #[allow(clippy::empty_loop)]
    loop {}
}

/// Fail loudly and exit non-zero: a fault must never look like a hang or a success.
fn fail(args: fmt::Arguments<'_>) -> ! {
    let _ = Host::open().write_fmt(args);
    debug::exit(debug::EXIT_FAILURE);
    #[allow(clippy::empty_loop)]
    loop {}
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    fail(format_args!("panic: {info}\n"))
}

#[allow(unsafe_code)]
#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    fail(format_args!("hard fault at pc {:#010x}\n", ef.pc()))
}

#[allow(unsafe_code)]
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    fail(format_args!("unexpected exception {irqn}\n"))
}
