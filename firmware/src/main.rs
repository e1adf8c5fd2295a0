//! # formica-firmware: one robot's decision on a Cortex-M4F (QEMU mps2-an386)
//!
//! At reset the image paints its stack ([`stack`]), builds its competition model
//! ([`model`]), validates the embedded scenario ([`input`]) with the core's own checks,
//! decides (`formica_core::decide`, SPEC.md §4), and prints over semihosting the report of
//! `formica_fw_report::report` (chosen task indices and the FNV-1a-64 checksum of its ĥ
//! values, or the core's typed error), followed by `# ` measurement lines (stack high-water
//! mark, scratch sizes, the names of the instruction-count intervals of [`markers`]). It
//! exits with status 0 when it decided and 1 otherwise (typed error, panic or fault; never a
//! hang). docs/firmware.md has the formats, the scripts and the measured figures.
//!
//! Memory: the task list and the weight blob are in flash; the core's scratch and the choice
//! list are statics of the profile's capacity `T` (64 with feature `small`, else 4096), so
//! RAM = `.data + .bss` (fixed by T) + the stack (measured).
#![no_std]
#![no_main]

mod input;
mod markers;
mod model;
mod stack;

use core::fmt::{self, Write as _};
use core::hint::black_box;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hio};
use formica_core::{decide, Choice, Scenario, Scratch};
use formica_fw_report::{bid_checksum, h_checksum, Outcome, Report};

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

/// Labels of the instruction-count intervals, in the order they run.
const INTERVALS: [&str; 5] = ["markers", "model", "validate", "decide", "h-checksum"];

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

/// What a run leaves for the measurement lines.
struct Run {
    intervals: usize,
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

/// Validates, decides and returns the report; `run` counts the intervals entered.
fn robot<'a>(
    scratch: &mut Scratch<CAPACITY>,
    out: &'a mut Choice<CAPACITY>,
    run: &mut Run,
) -> Report<'a> {
    selftest();
    markers::calibrate();
    run.intervals = 1;
    // Opaque to the optimiser: the image must not fold the embedded constants at build time.
    let known = match black_box(input::EMBEDDED) {
        Ok(k) => k,
        Err(e) => {
            return Report {
                model: model::NAME,
                robot: None,
                tasks: None,
                outcome: Outcome::Input(e),
            }
        }
    };
    let h = known.header;
    let report = |outcome| Report {
        model: model::NAME,
        robot: Some(h.robot_index),
        tasks: Some(h.tasks),
        outcome,
    };
    run.intervals += 1;
    let mut slot = core::mem::MaybeUninit::uninit();
    let mut tables = model::new_tables();
    let model = match markers::measure((&mut slot, &mut tables), |(s, t)| model::build(s, t)) {
        Ok(m) => m,
        Err(e) => return report(Outcome::Blob(e)),
    };
    run.intervals += 1;
    let scn = match markers::measure((known.tasks, h.world), |(t, w)| Scenario::new(t, w)) {
        Ok(s) => s,
        Err(e) => return report(Outcome::Core(e)),
    };
    let me = h.robot;
    run.intervals += 1;
    let decided = markers::measure((&scn, &me), |(scn, me)| {
        decide(scn, me, model, scratch, out)
    });
    run.stack_decide = Some(stack::peak());
    if let Err(e) = decided {
        return report(Outcome::Core(e));
    }
    run.intervals += 1;
    let h_fnv1a64 = markers::measure((&scn, &me), |(scn, me)| h_checksum(scn, me, model, scratch));
    let b_fnv1a64 = bid_checksum(&scn, scratch);
    report(Outcome::Decided {
        chosen: out.as_slice(),
        b_fnv1a64,
        h_fnv1a64,
    })
}

fn measurements(w: &mut Host, run: &Run) -> fmt::Result {
    writeln!(w, "# profile {PROFILE} capacity {CAPACITY}")?;
    writeln!(w, "# input {}", input::NAME)?;
    write!(w, "# intervals")?;
    for label in INTERVALS.iter().take(run.intervals) {
        write!(w, " {label}")?;
    }
    writeln!(w)?;
    writeln!(w, "# sizeof_scratch {}", size_of::<Scratch<CAPACITY>>())?;
    writeln!(w, "# sizeof_choice {}", size_of::<Choice<CAPACITY>>())?;
    writeln!(w, "# sizeof_model {}", size_of::<model::Model<'static>>())?;
    writeln!(w, "# weights_bytes {}", model::WEIGHTS.len())?;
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
    stack::paint();
    let mut run = Run {
        intervals: 0,
        stack_decide: None,
    };
    let report = robot(SCRATCH, CHOICE, &mut run);
    let mut w = Host::open();
    let printed = report.write_to(&mut w).is_ok() && measurements(&mut w, &run).is_ok();
    debug::exit(if report.is_ok() && printed {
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
