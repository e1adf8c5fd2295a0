//! # formica-demo: the whole FORMICA pipeline on built-in defaults, into one report folder
//!
//! [`run`] does, in order (docs/demo.md has the defaults, the files and measured times):
//! 1. **train** the `paper` preset and, when this build has it, the `best` preset
//!    (`formica_host::train`, seed 1; SPEC.md §5): checkpoint, per-step CSV, loss SVG each;
//! 2. **evaluate small**: [`DemoConfig::small_scenarios`] `Domain::Eval` scenarios of the
//!    small preset (SPEC.md §1, §6) with `formica` (best), `formica-paper`, `amf`, `greedy`,
//!    `mfe` (when the registry has it), `milp` (HiGHS, [`DEMO_MILP_TIME_LIMIT`] s per
//!    scenario by default) and `auction`, and the ID rules (docs/ids.md) `id-deal`, `id-br`
//!    and `formica-id` (the best checkpoint with the correction of `train --ids`, fitted in a
//!    stage of its own and written as `formica-id.ckpt`);
//! 3. **evaluate large**: [`DemoConfig::large_scenarios`] scenarios of the large preset with
//!    the same methods except the MILP (on with [`DemoConfig::large_milp`]) and `id-br`; `mfe`
//!    runs there unless [`DemoConfig::large_mfe`] is off (about 5 s per 256 × 4096 scenario);
//! 4. **figures**: paired per-scenario ratio histograms (paper Fig. 1) for small and large,
//!    allocation maps of small scenario 0 for FORMICA, greedy and the MILP
//!    (`formica_host::plots`);
//! 5. **export** the headline model (best, else paper) to `weights.fmw`
//!    (`formica_host::export`: int8 weights, activations of [`DemoConfig::act_bits`] bits)
//!    with the model's own deployment rule: the blob carries the quantile rule, the marginal
//!    value, the randomised marginal value, or the randomised marginal value whose β follows
//!    the swarm size (rule tags 0–3, docs/weights-format.md). Only a model whose rule the
//!    blob cannot hold goes in with [`DemoConfig::fallback_rule`], said in the summary;
//! 6. **simulate** the swarm of independent quantised cores against the float model at both
//!    scales (`firmware_sim::sim::simulate`): decision agreement, objective float vs int8;
//!    then the **radio**: a small network sweep ([`DemoConfig::network_scenarios`] small
//!    scenarios; `cbba`, `formica-claims`, `greedy-claims` over losses [`DEMO_NET_LOSSES`],
//!    range [`DEMO_NET_RANGES`] and budgets [`DEMO_NET_BUDGETS`], beside `formica`, `greedy`
//!    and `auction`) into `network/`, with one table in the summary (docs/network.md);
//! 7. **summary.md**: the Table 1 / Table 2 shaped tables of every method, the parity table,
//!    links to the figures, the equivalent commands and the wall time of every stage.
//!
//! A method the build lacks (`best`, `mfe`) is left out with a line in the summary, never
//! replaced by a stand-in. Everything is seeded: the same config gives the same checkpoints,
//! blob, scenario draws and objectives, except the wall times and the time-limited MILP
//! (whose incumbent depends on how fast HiGHS runs within its limit).

mod network;
pub use network::{NetworkSection, DEMO_NET_BUDGETS, DEMO_NET_LOSSES, DEMO_NET_RANGES};

use clap::ValueEnum;
use firmware_sim::sim::{simulate, SimConfig, SimError, SimReport};
use formica_core::quantile::QuantileRule;
use formica_host::calibrate::CalibConfig;
use formica_host::checkpoint::{Checkpoint, CheckpointError};
use formica_host::eval::{self, EvalConfig, EvalError, EvalReport};
use formica_host::export::{export_file, ExportConfig, ExportError, ExportReport};
use formica_host::methods::{policy_by_name, MethodError, MethodOptions, MilpOptions, METHODS};
use formica_host::plots::{allocation_map, ratio_histograms, MapPanel, PlotError, RatioPanel};
use formica_host::policy::{Allocation, PolicyError, RunInfo};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use formica_host::train::TrainPreset;
use formica_host::train::{train, write_csv, write_svg, Progress, TrainConfig, TrainError};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The demo's MILP time limit per small scenario, seconds: long enough for HiGHS to reach
/// its plateau incumbent on the small preset (0.2 s gives within 1 % of what 5 s gives,
/// TOOLCHAIN.md), short enough that 100 scenarios take under two minutes on two cores.
pub const DEMO_MILP_TIME_LIMIT: f64 = 2.0;

/// Everything the demo does, with its defaults in [`DemoConfig::full`].
#[derive(Debug, Clone, PartialEq)]
pub struct DemoConfig {
    /// The report folder.
    pub out: PathBuf,
    /// Training seed (`Domain::Train`).
    pub seed: u64,
    /// Evaluation and simulation seed (`Domain::Eval`).
    pub eval_seed: u64,
    /// Steps of phase 1 and phase 2, overriding the presets' (quick runs).
    pub steps: Option<(u32, u32)>,
    /// Validation scenarios of the trainer, overriding the presets'.
    pub validation: Option<u32>,
    /// Small evaluation scenarios.
    pub small_scenarios: usize,
    /// Large evaluation scenarios (0: no large evaluation).
    pub large_scenarios: usize,
    /// MILP time limit per scenario, seconds.
    pub milp_time_limit: f64,
    /// Run the MILP at the large preset too.
    pub large_milp: bool,
    /// Run `mfe` at the large preset too (when the build has it; on in [`DemoConfig::full`],
    /// off in [`DemoConfig::quick`]).
    pub large_mfe: bool,
    /// More registry methods for the small evaluation (e.g. `milp-cbc`).
    pub extra_methods: Vec<String>,
    /// Calibration scenarios of each preset for the export.
    pub calib_scenarios: u32,
    /// Activation width of the exported blob (8 or 16; weights are int8 either way).
    pub act_bits: u8,
    /// The quantile rule written into the blob when it cannot hold the exported model's own
    /// deployment rule (every rule the presets train fits in it): q_h = 0.70, Δb' = 0 by
    /// default, the paper's level without its shift, because with Δb' = 1.6 every ĥ clamps to
    /// 0 (as for AMF, SPEC.md §3) and the parity check would compare greedy with greedy.
    pub fallback_rule: QuantileRule,
    /// Simulated small scenarios (0: none).
    pub sim_small: u32,
    /// Simulated large scenarios (0: none).
    pub sim_large: u32,
    /// Evaluation worker threads (None: one per core).
    pub jobs: Option<usize>,
    /// Small scenarios of the radio stage's network sweep (0: no radio stage; see
    /// [`DEMO_NET_LOSSES`], [`DEMO_NET_RANGES`], [`DEMO_NET_BUDGETS`]).
    pub network_scenarios: usize,
    /// The command line that started the demo (quoted in the summary).
    pub command_line: String,
}

impl DemoConfig {
    /// The full demo: the presets' training steps, 100 small and 20 large scenarios, MILP at
    /// 2 s (small only), `mfe` at both scales, export calibrated on 16 + 16 scenarios with 16-bit activations (the
    /// exporter's default), 10 small and 2 large simulated scenarios.
    pub fn full(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            seed: 1,
            eval_seed: 1,
            steps: None,
            validation: None,
            small_scenarios: 100,
            large_scenarios: 20,
            milp_time_limit: DEMO_MILP_TIME_LIMIT,
            large_milp: false,
            large_mfe: true,
            extra_methods: Vec::new(),
            calib_scenarios: 16,
            act_bits: 16,
            fallback_rule: QuantileRule {
                level: 0.70,
                shift: 0.0,
            },
            sim_small: 10,
            sim_large: 2,
            jobs: None,
            network_scenarios: 20,
            command_line: String::new(),
        }
    }

    /// Checks every setting before anything runs: at least 1 small evaluation scenario, a
    /// finite positive MILP time limit, at least 1 calibration scenario, 8 or 16 activation
    /// bits, a fallback rule with q_h in [0, 1] and a finite shift, at least 1 worker
    /// thread and known extra methods.
    ///
    /// # Errors
    /// [`DemoError::Config`] naming the option and its value.
    pub fn validate(&self) -> Result<(), DemoError> {
        let bad = |s: String| Err(DemoError::Config(s));
        if self.small_scenarios == 0 {
            return bad("--small-scenarios must be at least 1, got 0".into());
        }
        if !(self.milp_time_limit.is_finite() && self.milp_time_limit > 0.0) {
            return bad(format!(
                "--milp-time-limit must be a positive number of seconds, got {}",
                self.milp_time_limit
            ));
        }
        if self.calib_scenarios == 0 {
            return bad("--calib-scenarios must be at least 1, got 0".into());
        }
        if self.act_bits != 8 && self.act_bits != 16 {
            return bad(format!("--act-bits must be 8 or 16, got {}", self.act_bits));
        }
        let r = self.fallback_rule;
        if !(0.0..=1.0).contains(&r.level) || !r.shift.is_finite() {
            return bad(format!(
                "--export-rule needs a level in [0, 1] and a finite shift, got {},{}",
                r.level, r.shift
            ));
        }
        if self.jobs == Some(0) {
            return bad("--jobs must be at least 1, got 0".into());
        }
        if let Some(m) = self
            .extra_methods
            .iter()
            .find(|m| !formica_host::methods::METHODS.contains(&m.trim()))
        {
            return bad(format!(
                "--extra-methods: unknown method `{m}` (known: {})",
                formica_host::methods::METHODS.join(", ")
            ));
        }
        Ok(())
    }

    /// A smoke run: 20 + 20 training steps, 3 small and 3 large scenarios, MILP at 0.5 s,
    /// no `mfe` at the large preset, calibration on 2 + 2 scenarios, 3 small and 1 large
    /// simulated scenario.
    pub fn quick(out: impl Into<PathBuf>) -> Self {
        Self {
            steps: Some((20, 20)),
            validation: Some(2),
            small_scenarios: 3,
            large_scenarios: 3,
            milp_time_limit: 0.5,
            large_mfe: false,
            calib_scenarios: 2,
            sim_small: 3,
            sim_large: 1,
            network_scenarios: 2,
            ..Self::full(out)
        }
    }
}

/// Why the demo stopped.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// Bad settings.
    #[error("invalid settings: {0}")]
    Config(String),
    /// A file or folder could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Training failed.
    #[error("training `{preset}`: {source}")]
    Train {
        /// Preset name.
        preset: String,
        /// What went wrong.
        source: TrainError,
    },
    /// A checkpoint could not be written or read.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// An evaluation failed.
    #[error("evaluation ({scale}): {source}")]
    Eval {
        /// `small` or `large`.
        scale: &'static str,
        /// What went wrong.
        source: EvalError,
    },
    /// A method could not be built for the allocation map.
    #[error(transparent)]
    Method(#[from] MethodError),
    /// Fitting `formica-id`'s correction failed (docs/ids.md §3b).
    #[error("formica-id: {0}")]
    IdFit(#[from] formica_host::ids::learn::IdModelError),
    /// A method failed on the mapped scenario.
    #[error("allocation map, method `{method}`: {source}")]
    Policy {
        /// Method name.
        method: String,
        /// What went wrong.
        source: PolicyError,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The export failed.
    #[error("export: {0}")]
    Export(#[from] ExportError),
    /// The radio stage's network sweep failed.
    #[error("network sweep: {0}")]
    Network(#[from] formica_host::network_sweep::SweepError),
    /// The simulation failed.
    #[error("firmware-sim ({scale}): {source}")]
    Sim {
        /// `small` or `large`.
        scale: &'static str,
        /// What went wrong.
        source: SimError,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DemoError + '_ {
    move |source| DemoError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn write(path: &Path, text: &str) -> Result<(), DemoError> {
    formica_host::atomic::write(path, text).map_err(io(path))
}

/// One stage and its wall time.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage {
    /// What ran.
    pub name: String,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// One trained model.
#[derive(Debug, Clone)]
pub struct Trained {
    /// Preset name (`paper`, `best`).
    pub preset: String,
    /// The checkpoint file.
    pub path: PathBuf,
    /// The checkpoint.
    pub checkpoint: Checkpoint,
    /// Wall time of `train`, seconds.
    pub seconds: f64,
}

/// What the demo produced.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// The summary file.
    pub summary: PathBuf,
    /// Every stage with its wall time, in order.
    pub stages: Vec<Stage>,
    /// The trained models (paper first).
    pub models: Vec<Trained>,
    /// The small evaluation.
    pub small: EvalReport,
    /// The large evaluation, if run.
    pub large: Option<EvalReport>,
    /// The export report.
    pub export: ExportReport,
    /// Preset of the exported (and simulated) model.
    pub exported: String,
    /// The rule written into the blob instead of the model's own, if any.
    pub export_rule: Option<QuantileRule>,
    /// Simulation reports (small, then large), as run.
    pub sims: Vec<SimReport>,
    /// The radio stage, if run.
    pub network: Option<NetworkSection>,
    /// Everything that was left out, in words.
    pub omitted: Vec<String>,
    /// Every file written, relative to the report folder.
    pub files: Vec<String>,
}

/// The training preset named `name` (`paper`, `best`), if this build has it.
pub fn train_preset(name: &str) -> Option<TrainPreset> {
    TrainPreset::value_variants()
        .iter()
        .copied()
        .find(|p| p.to_possible_value().is_some_and(|v| v.get_name() == name))
}

struct Ctx<'a> {
    cfg: &'a DemoConfig,
    log: &'a mut dyn FnMut(&str),
    stages: Vec<Stage>,
    files: Vec<String>,
    omitted: Vec<String>,
}

impl Ctx<'_> {
    fn say(&mut self, msg: &str) {
        (self.log)(msg);
    }
    fn path(&mut self, name: &str) -> PathBuf {
        self.files.push(name.to_string());
        self.cfg.out.join(name)
    }
    fn omit(&mut self, what: String) {
        (self.log)(&format!("left out: {what}"));
        self.omitted.push(what);
    }
    fn stage<T>(
        &mut self,
        name: &str,
        f: impl FnOnce(&mut Self) -> Result<T, DemoError>,
    ) -> Result<T, DemoError> {
        self.say(&format!("== {name}"));
        let t0 = Instant::now();
        let out = f(self)?;
        let seconds = t0.elapsed().as_secs_f64();
        self.say(&format!("   {name}: {seconds:.1} s"));
        self.stages.push(Stage {
            name: name.to_string(),
            seconds,
        });
        Ok(out)
    }
}

fn train_one(ctx: &mut Ctx<'_>, preset: TrainPreset, name: &str) -> Result<Trained, DemoError> {
    let cfg = ctx.cfg;
    let mut tc = TrainConfig::preset(preset, cfg.seed);
    if let Some((a, b)) = cfg.steps {
        // a shortened run: the further families and the selection shrink with it
        let full = tc.phase2.steps.max(1);
        tc.phase1.steps = a;
        tc.phase2.steps = b;
        for sc in &mut tc.scales {
            sc.phase2_steps = (u64::from(sc.phase2_steps) * u64::from(b) / u64::from(full)) as u32;
            sc.pool = sc.pool.min(2);
        }
        let sel = &mut tc.selection;
        sel.restarts = sel.restarts.min(2);
        sel.base_scenarios = sel.base_scenarios.min(8);
        sel.family_scenarios = sel.family_scenarios.min(1);
    }
    if let Some(v) = cfg.validation {
        tc.validation = v;
    }
    let every = ((tc.phase1.steps + tc.phase2.steps) / 8).max(1);
    let t0 = Instant::now();
    let log = &mut *ctx.log;
    let outcome = train(&tc, &mut |p| match p {
        Progress::Phase { phase, steps } => {
            log(&format!("   train {name}: phase {phase}, {steps} steps"));
        }
        Progress::Step(r) if (r.step + 1) % every == 0 => {
            log(&format!(
                "   train {name}: phase {} step {} loss {:.4}",
                r.phase,
                r.step + 1,
                r.loss
            ));
        }
        Progress::Step(_) => {}
    })
    .map_err(|source| DemoError::Train {
        preset: name.to_string(),
        source,
    })?;
    let seconds = t0.elapsed().as_secs_f64();
    let terr = |source| DemoError::Train {
        preset: name.to_string(),
        source,
    };
    let path = ctx.path(&format!("model-{name}.ckpt"));
    outcome.checkpoint.save(&path)?;
    let csv = ctx.path(&format!("train-{name}.csv"));
    write_csv(&csv, &outcome.steps).map_err(terr)?;
    let svg = ctx.path(&format!("train-{name}-loss.svg"));
    write_svg(&svg, &outcome.steps).map_err(terr)?;
    let s = &outcome.checkpoint.summary;
    ctx.say(&format!(
        "   train {name}: {seconds:.1} s; validation cross-entropy {:.4} → {:.4} → {:.4}",
        s.cross_entropy[0], s.cross_entropy[1], s.cross_entropy[2]
    ));
    Ok(Trained {
        preset: name.to_string(),
        path,
        checkpoint: outcome.checkpoint,
        seconds,
    })
}

/// Which methods run at a scale, given what was trained and what the build has.
fn methods(ctx: &mut Ctx<'_>, large: bool, has_best: bool) -> Vec<String> {
    let cfg = ctx.cfg;
    let mut m: Vec<&str> = Vec::new();
    if has_best {
        m.push("formica");
    }
    m.extend(["formica-paper", "amf", "greedy"]);
    let mfe_built = METHODS.contains(&"mfe");
    if mfe_built && (!large || cfg.large_mfe) {
        m.push("mfe");
    }
    if !large || cfg.large_milp {
        m.push("milp");
    }
    m.push("auction");
    // the ID rules (docs/ids.md): id-br's equilibrium costs minutes per large scenario
    m.push("id-deal");
    if !large {
        m.push("id-br");
    }
    if has_best {
        m.push("formica-id");
    }
    if !large {
        for e in &cfg.extra_methods {
            if !m.contains(&e.as_str()) {
                m.push(e.as_str());
            }
        }
    }
    let scale = if large { "large" } else { "small" };
    if !mfe_built {
        ctx.omit(format!(
            "`mfe` ({scale}): this build's method registry has no `mfe` (known: {})",
            METHODS.join(", ")
        ));
    } else if large && !cfg.large_mfe {
        ctx.omit(
            "`mfe` (large): off (`--quick` or `--no-large-mfe`; `--large-mfe` turns it on)".into(),
        );
    }
    if large {
        ctx.omit(
            "`id-br` (large): off (its per-ID equilibrium needs minutes per 256 × 4096 \
             scenario, docs/ids.md §3)"
                .into(),
        );
    }
    if large && !cfg.large_milp {
        ctx.omit(
            "`milp` (large): off by default at the large preset (`--large-milp`; HiGHS \
             needs minutes per 256 × 4096 scenario, docs/foundation-results.md)"
                .into(),
        );
    }
    m.into_iter().map(String::from).collect()
}

// `..default()` keeps this building when the registry's options grow a field.
#[allow(clippy::needless_update)]
fn options(cfg: &DemoConfig, best: Option<&Trained>, paper: &Trained) -> MethodOptions {
    MethodOptions {
        milp: MilpOptions {
            time_limit: cfg.milp_time_limit,
            ..MilpOptions::default()
        },
        model: best.map(|b| b.path.clone()),
        paper_model: Some(paper.path.clone()),
        ..MethodOptions::default()
    }
}

fn evaluate_scale(
    ctx: &mut Ctx<'_>,
    scale: Preset,
    scenarios: usize,
    methods: Vec<String>,
    opts: &MethodOptions,
) -> Result<EvalReport, DemoError> {
    let name: &'static str = match scale {
        Preset::Small => "small",
        Preset::Large => "large",
    };
    let mut ec = EvalConfig::new(scale, scenarios, ctx.cfg.eval_seed, &[]);
    ec.methods = methods;
    ec.options = opts.clone();
    ec.jobs = ctx.cfg.jobs;
    ec.progress = true;
    ctx.say(&format!(
        "   eval {name}: {scenarios} scenarios, methods {}",
        ec.methods.join(",")
    ));
    let report = eval::run(&ec).map_err(|source| DemoError::Eval {
        scale: name,
        source,
    })?;
    let path = ctx.path(&format!("eval-{name}.json"));
    let json = serde_json::to_string_pretty(&report.to_json()).unwrap_or_default();
    write(&path, &json)?;
    Ok(report)
}

/// The ratio figure of `formica_name` against the references that ran.
fn ratio_figure(
    ctx: &mut Ctx<'_>,
    report: &EvalReport,
    file: &str,
    formica_name: &str,
    label: &str,
    heading: &str,
) -> Result<(), DemoError> {
    let json = report.to_json();
    let mut panels = Vec::new();
    for (den, den_label) in [("amf", "AMF"), ("greedy", "greedy"), ("milp", "MILP")] {
        if report.config.methods.iter().any(|m| m == den) {
            panels.push(RatioPanel::from_json(
                &json,
                formica_name,
                den,
                &format!("{label} / {den_label}"),
            )?);
        }
    }
    let path = ctx.path(file);
    ratio_histograms(&path, heading, &panels)?;
    Ok(())
}

fn heading(report: &EvalReport, what: &str) -> String {
    let p = &report.config.params;
    format!(
        "{what}: {} robots, {} tasks, {} scenarios (seed {})",
        p.robots,
        p.tasks,
        report.results.len(),
        report.config.seed
    )
}

struct MapRun {
    label: String,
    file: String,
    alloc: Allocation,
    info: RunInfo,
}

fn allocation_maps(
    ctx: &mut Ctx<'_>,
    headline: &str,
    headline_label: &str,
    opts: &MethodOptions,
) -> Result<Vec<(String, String)>, DemoError> {
    let params = ScenarioParams::preset(Preset::Small);
    let scn = generate(&params, Domain::Eval, ctx.cfg.eval_seed, 0);
    let mut runs = Vec::new();
    for (method, label) in [
        (headline, headline_label.to_string()),
        ("greedy", "greedy".to_string()),
        ("milp", "MILP (HiGHS)".to_string()),
    ] {
        let policy = policy_by_name(method, opts)?;
        let (alloc, info) = policy.allocate(&scn).map_err(|source| DemoError::Policy {
            method: method.to_string(),
            source,
        })?;
        let label = match (method, info.gap) {
            ("milp", Some(g)) => format!("{label}, gap {:.2}%", 100.0 * g),
            _ => label,
        };
        let file = format!(
            "alloc-small-0-{}.svg",
            method.replace("formica-paper", "formica")
        );
        runs.push(MapRun {
            label,
            file,
            alloc,
            info,
        });
    }
    let mut written = Vec::new();
    let title = format!(
        "small scenario 0 (seed {}): {} robots, {} tasks",
        ctx.cfg.eval_seed,
        scn.robots.len(),
        scn.tasks.len()
    );
    for r in &runs {
        let path = ctx.path(&r.file);
        allocation_map(
            &path,
            &scn,
            &title,
            &[MapPanel {
                label: &r.label,
                allocation: &r.alloc,
            }],
        )?;
        written.push((r.label.clone(), r.file.clone()));
    }
    let panels: Vec<MapPanel<'_>> = runs
        .iter()
        .map(|r| MapPanel {
            label: &r.label,
            allocation: &r.alloc,
        })
        .collect();
    let path = ctx.path("alloc-small-0.svg");
    allocation_map(&path, &scn, &title, &panels)?;
    written.push(("all three side by side".into(), "alloc-small-0.svg".into()));
    if let Some(m) = runs.iter().find(|r| r.file.ends_with("milp.svg")) {
        if let Some(status) = &m.info.status {
            ctx.say(&format!("   allocation map: MILP status {status}"));
        }
    }
    Ok(written)
}

fn sim_scale(
    ctx: &mut Ctx<'_>,
    scale: Preset,
    scenarios: u32,
    blob: &[u8],
    ckpt: &Checkpoint,
) -> Result<SimReport, DemoError> {
    let name: &'static str = match scale {
        Preset::Small => "small",
        Preset::Large => "large",
    };
    ctx.say(&format!("   firmware-sim {name}: {scenarios} scenarios"));
    let sc = SimConfig {
        scale,
        scenarios,
        seed: ctx.cfg.eval_seed,
        dropout: Vec::new(),
        believed_robots: Vec::new(),
        position_noise: Vec::new(),
    };
    let report = if ctx.cfg.act_bits == 8 {
        simulate::<i8>(blob, ckpt, &sc)
    } else {
        simulate::<i16>(blob, ckpt, &sc)
    }
    .map_err(|source| DemoError::Sim {
        scale: name,
        source,
    })?;
    let path = ctx.path(&format!("sim-{name}.json"));
    write(
        &path,
        &serde_json::to_string_pretty(&report).unwrap_or_default(),
    )?;
    ctx.say(&format!(
        "   firmware-sim {name}: decision agreement {:.4}%, objective float {:.4} vs int8 {:.4} ({:+.4}%)",
        100.0 * report.agreement.decision_agreement,
        report.agreement.objective_float_mean,
        report.agreement.objective_quant_mean,
        100.0 * report.agreement.objective_rel_diff
    ));
    Ok(report)
}

/// Runs the whole demo; `log` gets one progress line at a time.
///
/// # Errors
/// [`DemoError`]: bad settings, unwritable report folder, or a stage that fails.
///
/// A run that fails removes every file it had written into the report folder (each file is
/// written whole, through a temporary file and a rename), so no report is left half-made;
/// files of an earlier run that this one had not yet rewritten stay as they were.
pub fn run(cfg: &DemoConfig, log: &mut dyn FnMut(&str)) -> Result<DemoOutcome, DemoError> {
    cfg.validate()?;
    std::fs::create_dir_all(&cfg.out).map_err(io(&cfg.out))?;
    let mut ctx = Ctx {
        cfg,
        log,
        stages: Vec::new(),
        files: Vec::new(),
        omitted: Vec::new(),
    };
    let out = run_in(&mut ctx);
    if out.is_err() {
        for f in &ctx.files {
            let _ = std::fs::remove_file(cfg.out.join(f));
        }
    }
    out
}

fn run_in(ctx: &mut Ctx<'_>) -> Result<DemoOutcome, DemoError> {
    let cfg = ctx.cfg;
    let start = Instant::now();

    // 1. training
    let paper_preset = train_preset("paper")
        .ok_or_else(|| DemoError::Config("this build has no `paper` training preset".into()))?;
    let paper = ctx.stage("train paper preset", |c| {
        train_one(c, paper_preset, "paper")
    })?;
    let best = match train_preset("best") {
        Some(p) => Some(ctx.stage("train best preset", |c| train_one(c, p, "best"))?),
        None => {
            ctx.omit(
                "`formica` with the `best` preset: this build's trainer has no `best` preset \
                 (TrainPreset has only `paper`); FORMICA below is the paper preset"
                    .into(),
            );
            None
        }
    };
    let (headline, headline_label) = if best.is_some() {
        ("formica", "FORMICA (best)")
    } else {
        ("formica-paper", "FORMICA (paper)")
    };
    let opts = options(cfg, best.as_ref(), &paper);
    // formica-id: the best checkpoint with the ID correction fitted on validation scenarios
    // of the training seed; `formica` plays the anonymous checkpoint inside the same file
    let opts = match &best {
        Some(b) => {
            let path = ctx.stage("fit formica-id", |c| fit_formica_id(c, b))?;
            MethodOptions {
                model: Some(path),
                ..opts
            }
        }
        None => opts,
    };

    // 2.–3. evaluation
    let small_methods = methods(ctx, false, best.is_some());
    let small = ctx.stage("evaluate small", |c| {
        evaluate_scale(c, Preset::Small, cfg.small_scenarios, small_methods, &opts)
    })?;
    let large = if cfg.large_scenarios > 0 {
        let large_methods = methods(ctx, true, best.is_some());
        Some(ctx.stage("evaluate large", |c| {
            evaluate_scale(c, Preset::Large, cfg.large_scenarios, large_methods, &opts)
        })?)
    } else {
        ctx.omit("the large evaluation (`--large-scenarios 0`)".into());
        None
    };

    // 4. figures
    let maps = ctx.stage("figures", |c| {
        ratio_figure(
            c,
            &small,
            "ratios-small.svg",
            headline,
            "FORMICA",
            &heading(&small, &format!("{headline_label}, small preset")),
        )?;
        if best.is_some() {
            ratio_figure(
                c,
                &small,
                "ratios-small-paper.svg",
                "formica-paper",
                "FORMICA paper",
                &heading(&small, "FORMICA (paper preset), small preset"),
            )?;
        }
        if let Some(large) = &large {
            ratio_figure(
                c,
                large,
                "ratios-large.svg",
                headline,
                "FORMICA",
                &heading(large, &format!("{headline_label}, large preset")),
            )?;
            if best.is_some() {
                ratio_figure(
                    c,
                    large,
                    "ratios-large-paper.svg",
                    "formica-paper",
                    "FORMICA paper",
                    &heading(large, "FORMICA (paper preset), large preset"),
                )?;
            }
        }
        allocation_maps(c, headline, headline_label, &opts)
    })?;

    // 5. export: the headline model with its own deployment rule; if the blob cannot hold
    // that rule (an `ExportError::Config`), the same network with
    // `DemoConfig::fallback_rule`, named under "Left out"
    let exported = best.as_ref().unwrap_or(&paper);
    let weights = ctx.path("weights.fmw");
    let (export, export_rule) = ctx.stage("export", |c| {
        let mut ec = ExportConfig::for_bits(cfg.act_bits);
        ec.calib = CalibConfig {
            scenarios: cfg.calib_scenarios,
            ..CalibConfig::default()
        };
        let (r, rule) = match export_file(&exported.path, &weights, &ec) {
            Ok(r) => (r, None),
            Err(ExportError::Config(why)) => {
                let rule = cfg.fallback_rule;
                c.omit(format!(
                    "the `{}` model's own deployment rule in the blob: {why}. weights.fmw \
                     holds its network with the quantile rule q_h = {}, Δb' = {} instead \
                     (`--export-rule`), so the firmware-sim table checks the int8 network, not \
                     the deployed `{}` policy",
                    exported.preset, rule.level, rule.shift, exported.preset
                ));
                ec.rule = Some(rule);
                (export_file(&exported.path, &weights, &ec)?, Some(rule))
            }
            Err(e) => return Err(e.into()),
        };
        c.say(&format!(
            "   export {}: {} bytes, CRC-32 {:#010x}",
            exported.preset, r.bytes, r.crc
        ));
        let path = c.path("export.json");
        write(&path, &serde_json::to_string_pretty(&r).unwrap_or_default())?;
        Ok((r, rule))
    })?;
    let exported_preset = exported.preset.clone();

    // 6. firmware-sim
    let blob = std::fs::read(&weights).map_err(io(&weights))?;
    let mut sims = Vec::new();
    for (scale, n) in [
        (Preset::Small, cfg.sim_small),
        (Preset::Large, cfg.sim_large),
    ] {
        if n == 0 {
            ctx.omit(format!(
                "firmware-sim at the {scale:?} preset (0 scenarios)"
            ));
            continue;
        }
        let name = format!(
            "firmware-sim {}",
            if scale == Preset::Small {
                "small"
            } else {
                "large"
            }
        );
        sims.push(ctx.stage(&name, |c| {
            sim_scale(c, scale, n, &blob, &exported.checkpoint)
        })?);
    }

    // 6b. the radio: a small network sweep with the headline model
    let network = if cfg.network_scenarios > 0 {
        let model = best.as_ref().unwrap_or(&paper).path.clone();
        Some(ctx.stage("network sweep", |c| {
            network::network_stage(c, cfg.network_scenarios, &model)
        })?)
    } else {
        ctx.omit("the radio stage (`--network-scenarios 0`)".into());
        None
    };

    // 7. summary
    let total = start.elapsed().as_secs_f64();
    let mut models = vec![paper];
    models.extend(best);
    let summary_path = ctx.path("summary.md");
    let mut outcome = DemoOutcome {
        summary: summary_path.clone(),
        stages: std::mem::take(&mut ctx.stages),
        models,
        small,
        large,
        export,
        exported: exported_preset,
        export_rule,
        sims,
        network,
        omitted: std::mem::take(&mut ctx.omitted),
        files: ctx.files.clone(),
    };
    let text = summary(cfg, &outcome, headline, headline_label, &maps, total);
    write(&summary_path, &text)?;
    outcome.stages.push(Stage {
        name: "total".into(),
        seconds: total,
    });
    (ctx.log)(&format!(
        "wrote {} ({} files) in {total:.1} s",
        summary_path.display(),
        outcome.files.len()
    ));
    Ok(outcome)
}

fn secs(s: f64) -> String {
    if s >= 60.0 {
        format!("{:.0} min {:.0} s", (s / 60.0).floor(), s % 60.0)
    } else if s >= 1.0 {
        format!("{s:.1} s")
    } else {
        format!("{:.0} ms", 1e3 * s)
    }
}

fn pct(x: f64) -> String {
    format!("{:.4}%", 100.0 * x)
}

/// The equivalent `formica-host` / `firmware-sim` commands of the demo's stages.
fn commands(cfg: &DemoConfig, o: &DemoOutcome) -> String {
    let out = cfg.out.display();
    let mut s = String::new();
    let steps = cfg.steps.map_or(String::new(), |(a, b)| {
        format!(" --steps1 {a} --steps2 {b}")
    });
    let val = cfg
        .validation
        .map_or(String::new(), |v| format!(" --validation {v}"));
    for m in &o.models {
        let _ = writeln!(
            s,
            "formica-host train --preset {} --seed {}{steps}{val} --out {out}/model-{}.ckpt",
            m.preset, cfg.seed, m.preset
        );
    }
    let best = o.models.iter().any(|m| m.preset == "best");
    let model_args = if best {
        format!(" --model {out}/model-best.ckpt --paper-model {out}/model-paper.ckpt")
    } else {
        format!(" --paper-model {out}/model-paper.ckpt")
    };
    let mut evals = vec![("small", &o.small)];
    if let Some(l) = &o.large {
        evals.push(("large", l));
    }
    for (name, r) in evals {
        let milp = if r.config.methods.iter().any(|m| m == "milp") {
            format!(" --milp-time-limit {}", cfg.milp_time_limit)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "formica-host eval --scale {name} --scenarios {} --seed {} --methods {}{model_args}{milp} --json {out}/eval-{name}.json",
            r.results.len(),
            r.config.seed,
            r.config.methods.join(",")
        );
    }
    let exported = &o.exported;
    let _ = writeln!(
        s,
        "formica-host export --model {out}/model-{exported}.ckpt --out {out}/weights.fmw --calib-scenarios {} --act-bits {}{}",
        cfg.calib_scenarios,
        cfg.act_bits,
        o.export_rule.map_or(String::new(), |r| format!(
            " --rule-level {} --rule-shift {}",
            r.level, r.shift
        ))
    );
    if let Some(n) = &o.network {
        let _ = writeln!(s, "{}", network::network_command(n, &out.to_string()));
    }
    for r in &o.sims {
        let _ = writeln!(
            s,
            "firmware-sim --weights {out}/weights.fmw --model {out}/model-{exported}.ckpt --scale {} --scenarios {} --seed {} --json {out}/sim-{}.json",
            r.scale, r.scenarios, r.seed, r.scale
        );
    }
    s
}

fn summary(
    cfg: &DemoConfig,
    o: &DemoOutcome,
    headline: &str,
    headline_label: &str,
    maps: &[(String, String)],
    total: f64,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# FORMICA demo report\n");
    let _ = writeln!(
        s,
        "Written by `formica-demo` {} in {} (training seed {}, evaluation seed {}). \
         FORMICA in the figures is `{headline}`, {headline_label}. docs/demo.md explains every \
         file and default.\n",
        env!("CARGO_PKG_VERSION"),
        secs(total),
        cfg.seed,
        cfg.eval_seed
    );
    let _ = writeln!(s, "## Wall times\n");
    let _ = writeln!(s, "| stage | wall time |\n|---|---|");
    for st in &o.stages {
        let _ = writeln!(s, "| {} | {} |", st.name, secs(st.seconds));
    }
    let _ = writeln!(s, "| **total** | **{}** |\n", secs(total));
    let _ = writeln!(
        s,
        "Wall times on a shared machine; evaluation threads: {}.\n",
        cfg.jobs
            .map_or("one per core".to_string(), |j| j.to_string())
    );

    let _ = writeln!(s, "## Training\n");
    let _ = writeln!(
        s,
        "| preset | steps (phase 1 + 2) | validation CE: initial → phase 1 → phase 2 | AMF CE | phase-2 loss: initial → phase 1 → phase 2 | train wall time | files |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for m in &o.models {
        let c = &m.checkpoint;
        let sm = &c.summary;
        let _ = writeln!(
            s,
            "| {} | {} + {} | {:.4} → {:.4} → {:.4} | {:.4} | {:.4} → {:.4} → {:.4} | {} | [ckpt](model-{p}.ckpt), [csv](train-{p}.csv), [loss](train-{p}-loss.svg) |",
            m.preset,
            c.config.phase1.steps,
            c.config.phase2.steps,
            sm.cross_entropy[0],
            sm.cross_entropy[1],
            sm.cross_entropy[2],
            sm.amf_cross_entropy,
            sm.phase2_loss[0],
            sm.phase2_loss[1],
            sm.phase2_loss[2],
            secs(m.seconds),
            p = m.preset
        );
    }
    let _ = writeln!(s);
    for m in &o.models {
        let _ = writeln!(
            s,
            "![{} loss curves](train-{}-loss.svg)\n",
            m.preset, m.preset
        );
    }

    let mut evals = vec![("Small preset (Table 1)", "small", &o.small)];
    if let Some(l) = &o.large {
        evals.push(("Large preset (Table 2)", "large", l));
    }
    let best = o.models.iter().any(|m| m.preset == "best");
    for (title, name, r) in evals {
        let _ = writeln!(s, "## {title}\n");
        let mut notes = Vec::new();
        if best {
            notes.push("`formica` = best preset".to_string());
        }
        notes.push("`formica-paper` = paper preset".to_string());
        if r.config.methods.iter().any(|m| m == "milp") {
            notes.push(format!(
                "`milp` = HiGHS with a {} s limit per scenario (an incumbent; its gap is below the tables)",
                cfg.milp_time_limit
            ));
        }
        let _ = writeln!(
            s,
            "{}. JSON: [eval-{name}.json](eval-{name}.json).\n",
            notes.join("; ")
        );
        s.push_str(&r.table());
        let _ = writeln!(s);
        let _ = writeln!(s, "![ratios {name}](ratios-{name}.svg)\n");
        if best {
            let _ = writeln!(
                s,
                "![ratios {name}, paper preset](ratios-{name}-paper.svg)\n"
            );
        }
    }

    if !o.sims.is_empty() {
        let _ = writeln!(s, "## Quantised swarm vs float model (firmware-sim)\n");
        let e = &o.export;
        let _ = writeln!(
            s,
            "[weights.fmw](weights.fmw) (the `{}` model{}): {} bytes, int8 weights, {}-bit activations, CRC-32 {:#010x}, calibrated on {} scenarios ([export.json](export.json)). \
             Every robot is an independent core with its own copy of the blob; scenarios are `Domain::Eval`, unseen in training and calibration.\n",
            o.exported,
            o.export_rule.map_or(String::new(), |r| format!(
                "'s network with the quantile rule q_h = {}, Δb' = {}, see Left out",
                r.level, r.shift
            )),
            e.bytes,
            e.act_bits,
            e.crc,
            e.ranges.scenarios
        );
        let _ = writeln!(
            s,
            "| scale | robots × tasks | scenarios | decision agreement | differing pairs | objective float | objective int8 | rel. diff (mean) | rel. diff (max) | ĥ max err (LSB) | ĥ mean err (LSB) | round wall time (mean) | JSON |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for r in &o.sims {
            let _ = writeln!(
                s,
                "| {} | {} × {} | {} | {} | {} | {:.4} | {:.4} | {} | {} | {:.2} | {:.3} | {:.3} s | [sim-{}.json](sim-{}.json) |",
                r.scale,
                r.robots,
                r.tasks,
                r.scenarios,
                pct(r.agreement.decision_agreement),
                r.agreement.pair_disagreements,
                r.agreement.objective_float_mean,
                r.agreement.objective_quant_mean,
                pct(r.agreement.objective_rel_diff),
                pct(r.agreement.objective_rel_diff_max),
                r.h_max_abs_err_lsb,
                r.h_mean_abs_err_lsb,
                r.round_seconds_mean,
                r.scale,
                r.scale
            );
        }
        for r in &o.sims {
            if r.agreement.objective_float_mean == 0.0 || r.h_max_abs_err_lsb == 0.0 {
                let _ = writeln!(
                    s,
                    "\n**Caveat ({}):** {} — this check compares two trivial decisions and says little about the int8 path.",
                    r.scale,
                    if r.agreement.objective_float_mean == 0.0 {
                        "the exported model takes no task at all (objective 0)"
                    } else {
                        "ĥ is identical in float and int8 on every task (typically every ĥ clamps to 0, so both sides are greedy)"
                    }
                );
            }
        }
        let _ = writeln!(
            s,
            "\nLSB = 2^-8 of normalised bid. The simulated scenarios are the first ones of the evaluation above (same seed){}.\n",
            if o.export_rule.is_none() {
                ", so the float objective is that of the exported model's row there, over those scenarios"
            } else {
                "; the float side decides with the blob's rule, not the model's own, so its objective differs from the evaluation's row"
            }
        );
    }

    let _ = writeln!(s, "## Allocation maps (small scenario 0)\n");
    let _ = writeln!(
        s,
        "Robots as triangles, tasks as circles (radius by reward; green taken once, red taken by two or more robots, grey untaken), a line from each robot to each task it took. The MILP here is a fresh {} s run on the same scenario.\n",
        cfg.milp_time_limit
    );
    for (label, file) in maps {
        let _ = writeln!(s, "- [{label}]({file})");
    }
    let _ = writeln!(s, "\n![allocation maps](alloc-small-0.svg)\n");

    if let Some(n) = &o.network {
        s.push_str(&network::network_summary(n));
    }

    if !o.omitted.is_empty() {
        let _ = writeln!(s, "## Left out\n");
        for w in &o.omitted {
            let _ = writeln!(s, "- {w}");
        }
        let _ = writeln!(s);
    }

    let _ = writeln!(s, "## Commands\n");
    let _ = writeln!(s, "This report:\n\n```sh\n{}\n```\n", cfg.command_line);
    let _ = writeln!(
        s,
        "The same stages one by one (`formica-host` and `firmware-sim` binaries):\n\n```sh\n{}```\n",
        commands(cfg, o)
    );
    let _ = writeln!(s, "## Files\n");
    for f in &o.files {
        let _ = writeln!(s, "- [{f}]({f})");
    }
    s
}

/// Fits `formica-id` on the best checkpoint (`formica-host train --ids`; a reduced grid and
/// fewer validation scenarios when the training steps are shortened) and writes
/// `formica-id.ckpt`.
fn fit_formica_id(ctx: &mut Ctx<'_>, best: &Trained) -> Result<PathBuf, DemoError> {
    use formica_host::ids::learn::{fit, FitConfig, IdModel};
    let mut fc = FitConfig::default();
    if ctx.cfg.steps.is_some() {
        fc.own = vec![0.25, 1.0];
        fc.anon = vec![0.0, 0.1];
        fc.bid = vec![0.5];
        fc.free = vec![0.0];
        fc.small.1 = fc.small.1.min(4);
        fc.large.1 = fc.large.1.min(1);
    }
    let report = fit(&best.checkpoint, ctx.cfg.seed, &fc)?;
    let path = ctx.path("formica-id.ckpt");
    IdModel {
        base: best.checkpoint.clone(),
        correction: report.correction,
        validation: report.validation,
    }
    .save(&path)?;
    ctx.say(&format!(
        "   formica-id: {:?} and {:?}",
        report.correction.small, report.correction.large
    ));
    Ok(path)
}
