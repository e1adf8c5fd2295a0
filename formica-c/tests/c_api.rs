//! The C interface through its extern fns, on the host: the same decisions as the core's Rust
//! API and firmware-sim's committed reports, the fallback, and every refusal of a bad
//! argument.
#![allow(unsafe_code)] // calls the C entry points, as a C caller would

use std::ffi::CStr;
use std::path::PathBuf;

use formica::*;
use formica_core::quant::rule::Deployed;
use formica_core::quant::{RobotQuantModel, RobotQuantWeights};
use formica_core::{decide, Choice, Scenario, Scratch};

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

fn read(p: &str) -> Vec<u8> {
    std::fs::read(repo(p)).unwrap()
}

struct Robot {
    arena: Vec<u64>,
    scratch: Vec<u32>,
}

impl Robot {
    fn new(cap: u32, blob: Option<&'static [u8]>) -> (Self, FormicaStatus) {
        let mut sz = FormicaSizes::default();
        assert_eq!(unsafe { formica_sizes(cap, &mut sz) }, FormicaStatus::Ok);
        assert!(sz.arena_align <= 8);
        let mut r = Robot {
            arena: vec![0; sz.arena_bytes.div_ceil(8)],
            scratch: vec![0; sz.scratch_bytes / 4],
        };
        let (p, n) = blob.map_or((std::ptr::null(), 0), |b| (b.as_ptr(), b.len()));
        let s = unsafe { formica_init(r.arena.as_mut_ptr().cast(), sz.arena_bytes, cap, p, n) };
        (r, s)
    }

    fn arena(&mut self) -> *mut core::ffi::c_void {
        self.arena.as_mut_ptr().cast()
    }

    /// Decides the tasks message `msg` and returns (status, report or status text).
    fn run(&mut self, msg: &[u8]) -> (FormicaStatus, String) {
        let words: Vec<u32> = msg
            .chunks(4)
            .map(|c| {
                let mut w = [0u8; 4];
                w[..c.len()].copy_from_slice(c);
                u32::from_le_bytes(w)
            })
            .collect();
        let mut hd = unsafe { std::mem::zeroed::<FormicaInputHeader>() };
        let mut tasks = std::ptr::null();
        let s =
            unsafe { formica_input_parse(words.as_ptr().cast(), msg.len(), &mut hd, &mut tasks) };
        assert_eq!(s, FormicaStatus::Ok);
        let n = hd.tasks as usize;
        let (mut chosen, mut bids, mut h) = (vec![0u16; n], vec![0f32; n], vec![0f32; n]);
        let mut count = 0u32;
        let s = unsafe {
            formica_decide(
                self.arena(),
                &hd.world,
                &hd.robot,
                tasks,
                hd.tasks,
                self.scratch.as_mut_ptr().cast(),
                self.scratch.len() * 4,
                chosen.as_mut_ptr(),
                n as u32,
                &mut count,
                bids.as_mut_ptr(),
                h.as_mut_ptr(),
                n as u32,
            )
        };
        let mut text = vec![0u8; 64 * 1024];
        let mut w = 0usize;
        let t = if formica_status_is_ok(s as u32) == 1 {
            unsafe {
                formica_report_write(
                    self.arena(),
                    &hd,
                    chosen.as_ptr(),
                    count,
                    bids.as_ptr(),
                    h.as_ptr(),
                    hd.tasks,
                    text.as_mut_ptr().cast(),
                    text.len(),
                    &mut w,
                )
            }
        } else {
            unsafe {
                formica_status_write(
                    self.arena(),
                    s as u32,
                    text.as_mut_ptr().cast(),
                    text.len(),
                    &mut w,
                )
            }
        };
        assert_eq!(t, FormicaStatus::Ok);
        text.truncate(w);
        (s, String::from_utf8(text).unwrap())
    }
}

fn leak(v: Vec<u8>) -> &'static [u8] {
    Box::leak(v.into_boxed_slice())
}

#[test]
fn reports_equal_firmware_sims_committed_ones() {
    let golden = leak(read("firmware/inputs/robot-w8a8.fmw"));
    let best = leak(read("firmware/inputs/best-w8a8.fmw"));
    for (blob, input, want, status) in [
        (Some(golden), "small-r0", "int8-small-r0", FormicaStatus::Ok),
        (
            Some(golden),
            "small-r11",
            "int8-small-r11",
            FormicaStatus::Ok,
        ),
        (Some(best), "small-r0", "best-small-r0", FormicaStatus::Ok),
        (Some(best), "large-r0", "best-large-r0", FormicaStatus::Ok),
        (None, "small-r5", "small-r5", FormicaStatus::Fallback),
    ] {
        let (mut r, s) = Robot::new(4096, blob);
        assert_eq!(s, status, "{want}");
        let (s, text) = r.run(&read(&format!("firmware/inputs/{input}.bin")));
        assert_eq!(s, status, "{want}");
        assert_eq!(
            text,
            String::from_utf8(read(&format!("firmware/expected/{want}.report"))).unwrap(),
            "{want}"
        );
    }
}

/// The C interface's view of a tasks message's tasks and header.
fn c_inputs(
    tasks: &[formica_core::Task],
    hd: &formica_fw_report::input::Header,
) -> (Vec<FormicaTask>, FormicaWorld, FormicaRobot) {
    let words = tasks
        .iter()
        .map(|t| FormicaTask {
            x: t.x,
            y: t.y,
            reward: t.reward,
        })
        .collect();
    let world = FormicaWorld {
        width: hd.world.width,
        height: hd.world.height,
        robots: hd.world.robots,
        eps: hd.world.eps,
    };
    let me = FormicaRobot {
        x: hd.robot.x,
        y: hd.robot.y,
        capacity: hd.robot.capacity,
    };
    (words, world, me)
}

#[test]
fn the_same_decision_as_the_rust_api() {
    let blob = leak(read("firmware/inputs/best-w8a8.fmw"));
    let msg = read("firmware/inputs/small-r5.bin");
    let input = formica_fw_report::Input::parse(&msg).unwrap();
    let tasks: Vec<_> = input.tasks().collect();
    let hd = *input.header();
    let scn = Scenario::new(&tasks, hd.world).unwrap();
    let w = RobotQuantWeights::<i8>::from_bytes(blob).unwrap();
    let mut model = Deployed::new(RobotQuantModel::<i8, 64>::new(w), w.rule());
    let (mut scratch, mut out) = (Scratch::<64>::new(), Choice::<64>::new());
    decide(&scn, &hd.robot, &mut model, &mut scratch, &mut out).unwrap();
    let (mut r, _) = Robot::new(64, Some(blob));
    let (words, world, me) = c_inputs(&tasks, &hd);
    let (mut chosen, mut bids) = ([0u16; 64], [0f32; 64]);
    let mut count = 0;
    let s = unsafe {
        formica_decide(
            r.arena(),
            &world,
            &me,
            words.as_ptr(),
            64,
            r.scratch.as_mut_ptr().cast(),
            640,
            chosen.as_mut_ptr(),
            64,
            &mut count,
            bids.as_mut_ptr(),
            std::ptr::null_mut(),
            64,
        )
    };
    assert_eq!(s, FormicaStatus::Ok);
    assert_eq!(&chosen[..count as usize], out.as_slice());
    assert_eq!(bids.map(f32::to_bits), scratch.bids().map(f32::to_bits));
}

#[test]
fn weights_from_a_flash_region_and_every_fallback() {
    let blob = read("firmware/inputs/robot-w8a8.fmw");
    let mut region = blob.clone();
    region.resize(128 * 1024, 0xff);
    let mut n = 0;
    assert_eq!(
        unsafe { formica_blob_extent(region.as_ptr(), region.len(), &mut n) },
        FormicaStatus::Ok
    );
    assert_eq!(n, blob.len());
    let erased = vec![0xffu8; 1024];
    assert_eq!(
        unsafe { formica_blob_extent(erased.as_ptr(), erased.len(), &mut n) },
        FormicaStatus::BlobBadMagic
    );
    assert_eq!(
        unsafe { formica_blob_extent(region.as_ptr(), 100, &mut n) },
        FormicaStatus::BlobTruncated
    );
    let mut old = blob.clone();
    old[4] = 1;
    let mut corrupt = blob.clone();
    corrupt[1000] ^= 1;
    for (bytes, why) in [
        (old, FormicaStatus::BlobUnsupportedVersion),
        (corrupt, FormicaStatus::BlobCrcMismatch),
        (erased, FormicaStatus::BlobBadMagic),
        (
            read("tests/golden/robot-w8a16.fmw"),
            FormicaStatus::BlobUnsupportedShape,
        ),
        (
            read("tests/golden/tiny-w8a8.fmw"),
            FormicaStatus::BlobUnsupportedShape,
        ),
    ] {
        let (mut r, s) = Robot::new(64, Some(leak(bytes)));
        assert_eq!(s, FormicaStatus::Fallback);
        assert_eq!(unsafe { formica_weights_status(r.arena()) }, why);
        let name = unsafe { CStr::from_ptr(formica_model_name(r.arena())) };
        assert_eq!(name.to_str().unwrap(), "amf-paper");
        let (s, text) = r.run(&read("firmware/inputs/small-r0.bin"));
        assert_eq!(s, FormicaStatus::Fallback);
        assert_eq!(
            text,
            String::from_utf8(read("firmware/expected/small-r0.report")).unwrap()
        );
        let mut buf = [0u8; 256];
        let mut w = 0;
        unsafe {
            formica_status_write(
                r.arena(),
                FormicaStatus::Fallback as u32,
                buf.as_mut_ptr().cast(),
                256,
                &mut w,
            )
        };
        assert!(
            std::str::from_utf8(&buf[..w])
                .unwrap()
                .contains("\nerror blob: "),
            "{why:?}"
        );
    }
}

#[test]
fn bad_arguments_are_refused_and_outputs_stay() {
    let (mut r, _) = Robot::new(4, None);
    let world = FormicaWorld {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };
    let me = FormicaRobot {
        x: 0.0,
        y: 0.0,
        capacity: 0.5,
    };
    let tasks = [
        FormicaTask {
            x: 10.0,
            y: 0.0,
            reward: 6.0,
        },
        FormicaTask {
            x: 30.0,
            y: 0.0,
            reward: 6.0,
        },
    ];
    let mut scratch = vec![0u32; 16];
    let mut chosen = [9u16; 8];
    let mut count = 77u32;
    let mut bids = [0f32; 8];
    let sp: *mut core::ffi::c_void = scratch.as_mut_ptr().cast();
    let arena = r.arena();
    let call = |arena: *mut core::ffi::c_void,
                w: *const FormicaWorld,
                t: *const FormicaTask,
                n: u32,
                sp: *mut core::ffi::c_void,
                sl: usize,
                c: *mut u16,
                cl: u32,
                k: *mut u32,
                b: *mut f32| unsafe {
        formica_decide(
            arena,
            w,
            &me,
            t,
            n,
            sp,
            sl,
            c,
            cl,
            k,
            b,
            std::ptr::null_mut(),
            8,
        )
    };
    let (c, k, b) = (
        chosen.as_mut_ptr(),
        &mut count as *mut u32,
        bids.as_mut_ptr(),
    );
    assert_eq!(
        call(
            std::ptr::null_mut(),
            &world,
            tasks.as_ptr(),
            2,
            sp,
            64,
            c,
            8,
            k,
            b
        ),
        FormicaStatus::NullPointer
    );
    assert_eq!(
        call(
            arena.wrapping_byte_add(1),
            &world,
            tasks.as_ptr(),
            2,
            sp,
            64,
            c,
            8,
            k,
            b
        ),
        FormicaStatus::Misaligned
    );
    assert_eq!(
        call(
            arena,
            std::ptr::null(),
            tasks.as_ptr(),
            2,
            sp,
            64,
            c,
            8,
            k,
            b
        ),
        FormicaStatus::NullPointer
    );
    assert_eq!(
        call(arena, &world, std::ptr::null(), 2, sp, 64, c, 8, k, b),
        FormicaStatus::NullPointer
    );
    assert_eq!(
        call(arena, &world, tasks.as_ptr(), 0, sp, 64, c, 8, k, b),
        FormicaStatus::NoTasks
    );
    assert_eq!(
        call(arena, &world, tasks.as_ptr(), 5, sp, 64, c, 8, k, b),
        FormicaStatus::TooManyTasks
    );
    assert_eq!(
        call(arena, &world, tasks.as_ptr(), 2, sp, 19, c, 8, k, b),
        FormicaStatus::BufferTooSmall
    );
    assert_eq!(
        call(
            arena,
            &world,
            tasks.as_ptr(),
            2,
            sp.wrapping_byte_add(2),
            60,
            c,
            8,
            k,
            b
        ),
        FormicaStatus::Misaligned
    );
    assert_eq!(
        call(arena, &world, tasks.as_ptr(), 2, sp, 64, c, 1, k, b),
        FormicaStatus::BufferTooSmall
    );
    assert_eq!(
        call(
            arena,
            &world,
            tasks.as_ptr(),
            2,
            sp,
            64,
            c.wrapping_byte_add(1),
            7,
            k,
            b
        ),
        FormicaStatus::Misaligned
    );
    // the bids overlap the scratch
    assert_eq!(
        call(arena, &world, tasks.as_ptr(), 2, sp, 64, c, 8, k, sp.cast()),
        FormicaStatus::BuffersOverlap
    );
    let bad_world = FormicaWorld { robots: 0, ..world };
    assert_eq!(
        call(arena, &bad_world, tasks.as_ptr(), 2, sp, 64, c, 8, k, b),
        FormicaStatus::ZeroRobots
    );
    assert_eq!(chosen, [9; 8]);
    assert_eq!(count, 77);
    assert_eq!(bids, [0.0; 8]);
    let mut text = [0u8; 128];
    let mut w = 0;
    unsafe {
        formica_status_write(
            arena,
            FormicaStatus::ZeroRobots as u32,
            text.as_mut_ptr().cast(),
            128,
            &mut w,
        )
    };
    assert_eq!(
        std::str::from_utf8(&text[..w]).unwrap(),
        "status zero-robots: the swarm has zero robots\nerror core: the swarm has zero robots\n"
    );
    assert_eq!(
        unsafe { formica_status_write(arena, 0, text.as_mut_ptr().cast(), 10, &mut w) },
        FormicaStatus::BufferTooSmall
    );
    assert_eq!(
        call(arena, &world, tasks.as_ptr(), 2, sp, 64, c, 8, k, b),
        FormicaStatus::Fallback
    );
    assert_eq!((count, chosen[0]), (1, 1));
    // an arena never initialised, and init's own refusals
    let mut other = vec![0u64; 1024];
    assert_eq!(
        call(
            other.as_mut_ptr().cast(),
            &world,
            tasks.as_ptr(),
            2,
            sp,
            64,
            c,
            8,
            k,
            b
        ),
        FormicaStatus::NotInitialised
    );
    let o: *mut core::ffi::c_void = other.as_mut_ptr().cast();
    assert_eq!(
        unsafe { formica_init(o, 8, 4, std::ptr::null(), 0) },
        FormicaStatus::BufferTooSmall
    );
    assert_eq!(
        unsafe { formica_init(o, 8192, 0, std::ptr::null(), 0) },
        FormicaStatus::CapacityOutOfRange
    );
    assert_eq!(
        unsafe { formica_init(o, 8192, 4, std::ptr::null(), 5) },
        FormicaStatus::NullPointer
    );
}

#[test]
fn statuses_have_messages_names_and_round_trip() {
    let mut names = std::collections::HashSet::new();
    for s in FormicaStatus::ALL {
        assert_eq!(FormicaStatus::from_raw(s as u32), Some(s));
        assert!(names.insert(s.name()));
        let m = unsafe { CStr::from_ptr(formica_status_message(s as u32)) };
        assert!(!m.to_bytes().is_empty() && !m.to_bytes().contains(&0));
        assert_eq!(formica_status_is_ok(s as u32) == 1, s.is_ok());
    }
    assert_eq!(
        unsafe { CStr::from_ptr(formica_status_message(12345)) }
            .to_str()
            .unwrap(),
        "unknown status"
    );
    assert_eq!(formica_version(), 0x0000_0100);
    assert_eq!(
        formica_blob_format_version(),
        u32::from(formica_core::blob::VERSION)
    );
    assert_eq!(formica_core::quant::model_name(8), "formica-w8a8");
}

#[test]
fn ids_decide_as_the_rust_api() {
    use formica_core::id_deal::IdDealModel;
    use formica_core::id_rule::{decide_or_anonymous, Decided};
    use formica_core::roster::Roster;
    let blob = leak(read("firmware/inputs/id-w8a8.fmw"));
    let msg = read("firmware/inputs/small-r0.bin");
    let input = formica_fw_report::Input::parse(&msg).unwrap();
    let tasks: Vec<_> = input.tasks().collect();
    let hd = *input.header();
    let scn = Scenario::new(&tasks, hd.world).unwrap();
    let (words, world, me) = c_inputs(&tasks, &hd);
    let mut sz = FormicaSizes::default();
    assert_eq!(unsafe { formica_id_sizes(64, &mut sz) }, FormicaStatus::Ok);
    assert_eq!((sz.scratch_bytes, sz.scratch_align), (1088, 8));
    let mut scratch = vec![0u64; sz.scratch_bytes / 8];
    let decide_c = |arena: *mut core::ffi::c_void, scratch: &mut [u64], id: u32| {
        let (mut chosen, mut h) = ([0u16; 64], [0f32; 64]);
        let mut count = 0;
        let s = unsafe {
            formica_decide_id(
                arena,
                &world,
                &me,
                id,
                words.as_ptr(),
                64,
                scratch.as_mut_ptr().cast(),
                scratch.len() * 8,
                chosen.as_mut_ptr(),
                64,
                &mut count,
                std::ptr::null_mut(),
                h.as_mut_ptr(),
                64,
            )
        };
        (s, chosen[..count as usize].to_vec(), h.map(f32::to_bits))
    };
    // formica-id from the ID blob, for every ID and one refused (ID = N)
    let (mut r, s) = Robot::new(64, Some(blob));
    assert_eq!(s, FormicaStatus::Ok);
    let name = |p: *const core::ffi::c_char| unsafe { CStr::from_ptr(p) }.to_str().unwrap();
    assert_eq!(
        name(unsafe { formica_model_name(r.arena()) }),
        "formica-id-w8a8"
    );
    for id in 0..=16u32 {
        let roster = Roster { id, robots: 16 };
        let model = RobotQuantModel::<i8, 64>::from_bytes(blob).unwrap();
        let mut rule = Box::new(model.deployed_id::<64>(roster).unwrap());
        let (mut sc, mut out) = (Scratch::<64>::new(), Choice::<64>::new());
        let decided = decide_or_anonymous(&scn, &hd.robot, &mut rule, &mut sc, &mut out).unwrap();
        let (s, chosen, h) = decide_c(r.arena(), &mut scratch, id);
        let want = match decided {
            Decided::Id => FormicaStatus::Ok,
            Decided::Anonymous(_) => FormicaStatus::RosterRefused,
        };
        assert_eq!(
            (s, id == 16),
            (want, want == FormicaStatus::RosterRefused),
            "ID {id}"
        );
        assert_eq!(chosen, out.as_slice(), "ID {id}");
        let want_h: Vec<u32> = (0..64)
            .map(|j| {
                use formica_core::CompetitionModel;
                rule.competing_bid(&scn, j, &hd.robot, sc.bids()[j])
                    .to_bits()
            })
            .collect();
        assert_eq!(h.to_vec(), want_h, "ID {id}");
    }
    // the anonymous entry point refuses an ID blob, and the outputs stay
    let mut count = 7;
    let mut chosen = [9u16; 64];
    let s = unsafe {
        formica_decide(
            r.arena(),
            &world,
            &me,
            words.as_ptr(),
            64,
            scratch.as_mut_ptr().cast(),
            scratch.len() * 8,
            chosen.as_mut_ptr(),
            64,
            &mut count,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
        )
    };
    assert_eq!((s, count, chosen[0]), (FormicaStatus::RosterRequired, 7, 9));
    // without weights, and with an anonymous blob: id-deal
    let anonymous = leak(read("firmware/inputs/best-w8a8.fmw"));
    for blob in [None, Some(anonymous)] {
        let (mut r, _) = Robot::new(64, blob);
        for id in [0u32, 5, 16] {
            let mut m = IdDealModel::<64>::new(Roster { id, robots: 16 });
            let (mut sc, mut out) = (Scratch::<64>::new(), Choice::<64>::new());
            decide(&scn, &hd.robot, &mut m, &mut sc, &mut out).unwrap();
            let (s, chosen, _) = decide_c(r.arena(), &mut scratch, id);
            let want = if id == 16 {
                FormicaStatus::RosterRefused
            } else {
                FormicaStatus::Fallback
            };
            assert_eq!(s, want, "ID {id}");
            assert_eq!(chosen, out.as_slice(), "ID {id}");
        }
    }
    // a short ID scratch
    let s = decide_c(r.arena(), &mut scratch[..1], 0).0;
    assert_eq!(s, FormicaStatus::BufferTooSmall);
}
