//! `firmware-sim`: the int8 swarm against the float model, fault curves, the firmware's
//! per-robot report, and the callgrind benchmark (see the library docs and
//! docs/quantization.md).
//!
//! ```text
//! firmware-sim --weights weights.fmw --model model.ckpt --scale small|large --scenarios N
//!              --seed S [--json PATH] [--dropout F,..] [--believed-robots N',..]
//!              [--position-noise S,..] [--plots DIR]
//! firmware-sim --weights id.fmw --model id.ckpt ...   (formica-id: a blob with an ID section
//!              and its `train --ids` model; robot k has ID k; no faults)
//! firmware-sim report --weights weights.fmw [--act-bits 8|16] [--capacity 64|4096] INPUT.bin...
//! firmware-sim bench --weights weights.fmw --model model.ckpt --scale small --impl int8|f32
//! firmware-sim memory --weights weights.fmw
//! ```

use anyhow::{bail, Context};
use clap::{Args, Parser, Subcommand, ValueEnum};
use firmware_sim::bench::{decision_marker_f32, decision_marker_int8};
use firmware_sim::id::simulate_id;
use firmware_sim::plot::fault_svg;
use firmware_sim::report::{report_text, Image};
use firmware_sim::sim::{simulate, Agreement, SimConfig, SimReport};
use firmware_sim::swarm::{BlobCopies, Swarm};
use formica_core::blob::Blob;
use formica_core::model::{RobotModel, RobotWeights, ROBOT_SHAPE};
use formica_core::quant::rule::{BlobRule, Deployed};
use formica_core::quant::{Activation, QState, RobotQuantModel};
use formica_core::{Choice, Robot, Scenario, Scratch};
use formica_host::checkpoint::Checkpoint;
use formica_host::cli::parse;
use formica_host::formica::model_from_checkpoint;
use formica_host::ids::learn::{is_id_model, IdModel};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, Parser)]
#[command(
    name = "firmware-sim",
    version,
    about,
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    compare: CompareArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the firmware report of each input file (docs/firmware.md), byte for byte.
    Report(ReportArgs),
    /// One decision of robot 0 in a marker function (for callgrind), or a timed round.
    Bench(BenchArgs),
    /// Sizes of the robot's model, state and scratch.
    Memory(MemoryArgs),
}

#[derive(Debug, Args)]
struct CompareArgs {
    /// The int8 weight blob (`formica-host export`).
    #[arg(long, value_name = "PATH")]
    weights: Option<PathBuf>,
    /// The float checkpoint it was exported from (for a blob with formica-id's ID section:
    /// the `train --ids` model).
    #[arg(long, value_name = "PATH")]
    model: Option<PathBuf>,
    /// Scenario preset.
    #[arg(long, value_enum, default_value = "small")]
    scale: Preset,
    /// Evaluation scenarios.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..))]
    scenarios: u32,
    /// Evaluation seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the report as JSON here.
    #[arg(long, value_name = "PATH")]
    json: Option<PathBuf>,
    /// Dropout shares (robots failing after deciding) in [0, 1], comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = parse::unit_f64)]
    dropout: Vec<f64>,
    /// Swarm sizes every robot believes in (at least 1), comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..))]
    believed_robots: Vec<u32>,
    /// Standard deviations (>= 0) of the task-position noise, workspace units,
    /// comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = parse::non_negative_f64)]
    position_noise: Vec<f64>,
    /// Write the fault curves as SVG into this directory.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct ReportArgs {
    /// The int8 weight blob the image embeds.
    #[arg(long, value_name = "PATH")]
    weights: PathBuf,
    /// Activation bits of the image's model type (8 or 16).
    #[arg(long, default_value_t = 16, value_parser = parse::act_bits)]
    act_bits: u8,
    /// Task capacity of the image's memory profile (64 or 4096).
    #[arg(long, default_value_t = 4096, value_parser = image_capacity)]
    capacity: usize,
    /// The image's model name [formica_core::quant::model_name(act_bits), with --ids
    /// id_model_name(act_bits)].
    #[arg(long)]
    name: Option<String>,
    /// The image's `ids` build: formica-id from an ID blob, the robot's ID its input's robot
    /// index (small profile: --capacity 64).
    #[arg(long)]
    ids: bool,
    /// Firmware input files.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Impl {
    /// The quantised core model.
    Int8,
    /// The core's f32 model.
    F32,
}

#[derive(Debug, Args)]
struct BenchArgs {
    /// The int8 weight blob.
    #[arg(long, value_name = "PATH")]
    weights: PathBuf,
    /// The float checkpoint.
    #[arg(long, value_name = "PATH")]
    model: PathBuf,
    /// Scenario preset (evaluation scenario 0 of seed 1).
    #[arg(long, value_enum, default_value = "small")]
    scale: Preset,
    /// Which model decides.
    #[arg(long = "impl", value_enum, default_value = "int8")]
    implementation: Impl,
    /// Time one whole swarm round (all N cores) instead of one marker decision.
    #[arg(long)]
    round: bool,
    /// The marker decision with the model's activation cache for every task (as the T = 64
    /// firmware image; int8 or f32); without it every task is streamed (as the T = 4096
    /// image). The decision is the same either way.
    #[arg(long)]
    cache: bool,
}

#[derive(Debug, Args)]
struct MemoryArgs {
    /// The int8 weight blob.
    #[arg(long, value_name = "PATH")]
    weights: PathBuf,
}

/// A memory profile's task capacity: 64 or 4096.
fn image_capacity(s: &str) -> Result<usize, String> {
    match s
        .trim()
        .parse::<usize>()
        .map_err(|e| format!("`{s}`: {e}"))?
    {
        c @ (64 | 4096) => Ok(c),
        c => Err(format!("must be 64 or 4096, got {c}")),
    }
}

fn read(path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}

fn act_bits(blob: &[u8], path: &Path) -> anyhow::Result<u8> {
    Ok(Blob::parse(blob)
        .map_err(|e| anyhow::anyhow!("weights {}: {e}", path.display()))?
        .act_bits())
}

/// The agreement lines of both modes' summaries; `pairs` the (robot, task) pairs compared.
fn print_agreement(a: &Agreement, pairs: u64) {
    println!(
        "  decision agreement {:.4}% ({} of {} (robot, task) pairs differ, {} robots chose otherwise)",
        100.0 * a.decision_agreement,
        a.pair_disagreements,
        pairs,
        a.robots_with_other_choice
    );
    println!(
        "  objective float {:.4}, int8 {:.4}: rel. diff {:.4}% (max per scenario {:.4}%)",
        a.objective_float_mean,
        a.objective_quant_mean,
        100.0 * a.objective_rel_diff,
        100.0 * a.objective_rel_diff_max
    );
}

fn print_summary(r: &SimReport) {
    println!(
        "{} x {} ({}, {} scenarios, seed {}), int8 weights / {}-bit activations:",
        r.robots, r.tasks, r.scale, r.scenarios, r.seed, r.act_bits
    );
    print_agreement(
        &r.agreement,
        u64::from(r.scenarios) * u64::from(r.robots) * r.tasks as u64,
    );
    println!(
        "  h error: max {:.2} LSB, mean {:.3} LSB (LSB = 2^-8 normalised bid); zero/non-zero agree on {:.4}%",
        r.h_max_abs_err_lsb,
        r.h_mean_abs_err_lsb,
        100.0 * r.h_zero_agreement
    );
    println!(
        "  round wall time: mean {:.3} s, max {:.3} s",
        r.round_seconds_mean, r.round_seconds_max
    );
    for (name, pts) in [
        ("dropout", &r.faults.dropout),
        ("believed robots", &r.faults.believed_robots),
        ("position noise", &r.faults.position_noise),
    ] {
        for p in pts {
            println!(
                "  fault {name} {}: objective x{:.4} (int8){}",
                p.size,
                p.objective_quant_ratio,
                p.objective_float_ratio
                    .map(|f| format!(", x{f:.4} (float)"))
                    .unwrap_or_default()
            );
        }
    }
}

fn compare(args: CompareArgs) -> anyhow::Result<()> {
    let (Some(weights), Some(model)) = (&args.weights, &args.model) else {
        bail!("--weights and --model are required (or use a subcommand, see --help)");
    };
    let cfg = SimConfig {
        scale: args.scale,
        scenarios: args.scenarios,
        seed: args.seed,
        dropout: args.dropout,
        believed_robots: args.believed_robots,
        position_noise: args.position_noise,
    };
    cfg.validate()?;
    let blob = read(weights)?;
    let id_blob = Blob::parse(&blob)
        .map_err(|e| anyhow::anyhow!("weights {}: {e}", weights.display()))?
        .id_correction()
        .is_some();
    match (id_blob, is_id_model(model)) {
        (true, true) => {
            anyhow::ensure!(
                args.plots.is_none(),
                "--plots: the formica-id comparison runs no fault curves"
            );
            return compare_id(args.json.as_deref(), &cfg, &blob, weights, model);
        }
        (true, false) => bail!(
            "weights {} carry formica-id's ID section: give the formica-id model it was exported from (`train --ids`) as --model",
            weights.display()
        ),
        (false, true) => bail!(
            "model {} is a formica-id model but weights {} are an anonymous blob: export the model again (`formica-host export --model {}`)",
            model.display(),
            weights.display(),
            model.display()
        ),
        (false, false) => {}
    }
    let ckpt = Checkpoint::load(model).with_context(|| format!("model {}", model.display()))?;
    if let Some(dir) = &args.plots {
        // before the run, so an unusable directory fails at once
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let report = match act_bits(&blob, weights)? {
        8 => simulate::<i8>(&blob, &ckpt, &cfg)?,
        _ => simulate::<i16>(&blob, &ckpt, &cfg)?,
    };
    print_summary(&report);
    if let Some(path) = &args.json {
        formica_host::atomic::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(dir) = &args.plots {
        let scale = &report.scale;
        for (file, title, x, pts) in [
            (
                "dropout",
                "robots failing after deciding",
                "share of robots failing",
                &report.faults.dropout,
            ),
            (
                "believed-robots",
                "every robot assumes another swarm size",
                "believed N",
                &report.faults.believed_robots,
            ),
            (
                "position-noise",
                "noisy task positions",
                "position noise sigma (workspace units)",
                &report.faults.position_noise,
            ),
        ] {
            if pts.is_empty() {
                continue;
            }
            let path = dir.join(format!("{scale}-{file}.svg"));
            fault_svg(&path, &format!("{scale}: {title}"), x, pts).map_err(anyhow::Error::msg)?;
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}

/// The comparison of a blob with an ID section against the float `formica-id` of its model.
fn compare_id(
    json: Option<&Path>,
    cfg: &SimConfig,
    blob: &[u8],
    weights: &Path,
    model: &Path,
) -> anyhow::Result<()> {
    let m = IdModel::load(model).with_context(|| format!("model {}", model.display()))?;
    let r = match act_bits(blob, weights)? {
        8 => simulate_id::<i8>(blob, &m, cfg)?,
        _ => simulate_id::<i16>(blob, &m, cfg)?,
    };
    println!(
        "formica-id, {} x {} ({}, {} scenarios, seed {}), int8 weights / {}-bit activations, robot k has ID k:",
        r.robots, r.tasks, r.scale, r.scenarios, r.seed, r.act_bits
    );
    print_agreement(
        &r.agreement,
        u64::from(r.scenarios) * u64::from(r.robots) * r.tasks as u64,
    );
    println!(
        "  parity (agreement >= {}%, objective within {}%): {}; {} int8 robots fell back to the anonymous rule{}",
        100.0 * formica_host::train::PARITY_AGREEMENT,
        100.0 * formica_host::train::PARITY_OBJECTIVE,
        if r.agreement.holds() { "holds" } else { "MISSED" },
        r.anonymous_fallbacks,
        if r.correction_is_models && r.rule_is_models {
            ""
        } else {
            " (the blob's rule or correction differs from the model file's: the float side runs the blob's)"
        }
    );
    println!("  round wall time: mean {:.3} s", r.round_seconds_mean);
    if let Some(path) = json {
        formica_host::atomic::write(path, serde_json::to_string_pretty(&r)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn report(args: ReportArgs) -> anyhow::Result<()> {
    let blob = read(&args.weights)?;
    let image = Image {
        act_bits: args.act_bits,
        capacity: args.capacity,
        name: args.name.clone(),
        ids: args.ids,
    };
    let mut refused = Vec::new();
    for input in &args.inputs {
        let (text, ok) = report_text(&image, &blob, &read(input)?).map_err(anyhow::Error::msg)?;
        print!("{text}");
        if !ok {
            refused.push(input.display().to_string());
        }
    }
    if !refused.is_empty() {
        // as the image: a robot that did not decide exits non-zero (its report says why)
        bail!("no decision for {} (see the report)", refused.join(", "));
    }
    Ok(())
}

fn bench_int8<A: Activation>(blob: &[u8], args: &BenchArgs) -> anyhow::Result<()> {
    let params = ScenarioParams::preset(args.scale);
    let data = generate(&params, Domain::Eval, 1, 0);
    if args.round {
        let copies = BlobCopies::new(blob, data.robots.len());
        let mut swarm = Swarm::<A>::new(&copies)?;
        let views = firmware_sim::sim::views(&data);
        let start = Instant::now();
        let d = swarm.round(&views)?;
        println!(
            "one {} x {} int8 round: {:.3} s ({} threads), robot 0 chose {:?}",
            data.robots.len(),
            data.tasks.len(),
            start.elapsed().as_secs_f64(),
            rayon::current_num_threads(),
            d.first().map(|d| d.chosen.len())
        );
        return Ok(());
    }
    let scn = data.core()?;
    match (args.cache, scn.len() <= 64) {
        (false, _) => marker_int8::<A, 0>(blob, &scn, &data.robots[0]),
        (true, true) => marker_int8::<A, 64>(blob, &scn, &data.robots[0]),
        (true, false) => marker_int8::<A, 4096>(blob, &scn, &data.robots[0]),
    }
}

/// One int8 decision of `me` in the marker, with an activation cache of `C` tasks.
fn marker_int8<A: Activation, const C: usize>(
    blob: &[u8],
    scn: &Scenario<'_>,
    me: &Robot,
) -> anyhow::Result<()> {
    let mut model = Box::new(RobotQuantModel::<A, C>::from_bytes(blob)?.deployed());
    timed_decision("int8", C, scn, |scratch, out| {
        decision_marker_int8(scn, me, &mut model, scratch, out)
    })
}

/// Runs `decide` (one of the markers) once on fresh scratch memory and prints its wall time
/// and choice.
fn timed_decision(
    label: &str,
    cache: usize,
    scn: &Scenario<'_>,
    decide: impl FnOnce(&mut Scratch<4096>, &mut Choice<4096>) -> formica_core::Result<()>,
) -> anyhow::Result<()> {
    let mut scratch = Box::new(Scratch::<4096>::new());
    let mut out = Box::new(Choice::<4096>::new());
    let start = Instant::now();
    decide(&mut scratch, &mut out)?;
    println!(
        "{label} decision of robot 0 ({} tasks, cache {cache}): {:?}, chose {:?}",
        scn.len(),
        start.elapsed(),
        out.as_slice()
    );
    Ok(())
}

fn bench(args: BenchArgs) -> anyhow::Result<()> {
    let blob = read(&args.weights)?;
    match args.implementation {
        Impl::Int8 => match act_bits(&blob, &args.weights)? {
            8 => bench_int8::<i8>(&blob, &args),
            _ => bench_int8::<i16>(&blob, &args),
        },
        Impl::F32 => {
            let ckpt = Checkpoint::load(&args.model)
                .with_context(|| format!("model {}", args.model.display()))?;
            // the blob's rule, as in the comparison
            let rule = Blob::parse(&blob)
                .map_err(|e| anyhow::anyhow!("weights {}: {e}", args.weights.display()))?
                .rule();
            let weights = model_from_checkpoint(&ckpt)?.weights().clone();
            let data = generate(&ScenarioParams::preset(args.scale), Domain::Eval, 1, 0);
            let scn = data.core()?;
            match (args.cache, scn.len() <= 64) {
                (false, _) => marker_f32::<0>(weights, rule, &scn, &data.robots[0]),
                (true, true) => marker_f32::<64>(weights, rule, &scn, &data.robots[0]),
                (true, false) => marker_f32::<4096>(weights, rule, &scn, &data.robots[0]),
            }
        }
    }
}

/// One f32 decision of `me` in the marker, with an activation cache of `C` tasks.
fn marker_f32<const C: usize>(
    weights: RobotWeights<Arc<[f32]>>,
    rule: BlobRule,
    scn: &Scenario<'_>,
    me: &Robot,
) -> anyhow::Result<()> {
    let mut model = Box::new(Deployed::new(RobotModel::<_, C>::with_cache(weights), rule));
    timed_decision("f32", C, scn, |scratch, out| {
        decision_marker_f32(scn, me, &mut model, scratch, out)
    })
}

fn memory_of<A: Activation>(blob: &[u8]) {
    type M<'a, A> = Deployed<RobotQuantModel<'a, A>>;
    println!("activations: {} bits", A::BITS);
    println!("blob (flash): {} bytes", blob.len());
    println!("model incl. state (RAM): {} bytes", size_of::<M<'_, A>>());
    type S<A, const C: usize> =
        QState<A, { ROBOT_SHAPE.dim as usize }, { ROBOT_SHAPE.inducing as usize }, C>;
    println!("  of which state QState: {} bytes", size_of::<S<A, 0>>());
    println!(
        "activation cache (optional, RobotQuantModel<A, C>): {} bytes a task",
        (size_of::<S<A, 64>>() - size_of::<S<A, 0>>()) / 64
    );
    for t in [64usize, 4096] {
        let (s, c) = if t == 64 {
            (size_of::<Scratch<64>>(), size_of::<Choice<64>>())
        } else {
            (size_of::<Scratch<4096>>(), size_of::<Choice<4096>>())
        };
        println!("T = {t}: Scratch {s} bytes, Choice {c} bytes");
    }
    println!("(sizes of this host build: pointers are 8 bytes here, 4 on a Cortex-M)");
}

fn memory(args: MemoryArgs) -> anyhow::Result<()> {
    let blob = read(&args.weights)?;
    match act_bits(&blob, &args.weights)? {
        8 => memory_of::<i8>(&blob),
        _ => memory_of::<i16>(&blob),
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    formica_host::cli::exit::main_with(run)
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => compare(cli.compare),
        Some(Command::Report(a)) => report(a),
        Some(Command::Bench(a)) => bench(a),
        Some(Command::Memory(a)) => memory(a),
    }
}
