//! `formica-host train`: the two-phase training of the density model (paper Algorithm 1,
//! SPEC.md §5, docs/training.md). Every hyper-parameter is an option; `--preset` gives the
//! starting values (`paper`: histograms, TAR, quantile rule; `best`: equilibrium teacher,
//! swarm loss, marginal-value rule) and any option given overrides them. An option of a loss
//! or rule the preset does not use is an error.

use crate::checkpoint::Checkpoint;
use crate::formica::DeployRule;
use crate::loss::TarConfig;
use crate::loss::{BetaUnits, HClamp, LossWeight, Normalisation, TakeCap};
use crate::scenario::{Preset, ScenarioParams};
use crate::swarm_loss::{LambdaGrad, SampledConfig, SwarmConfig};
use crate::train::{
    bench, train, write_csv, write_svg, Phase1Target, Phase2LossConfig, Progress, TrainConfig,
    TrainPreset, TrainScale,
};
use anyhow::{bail, Context};
use formica_core::quantile::QuantileRule;
use std::path::PathBuf;

/// A Phase 2 loss by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Phase2LossKind {
    /// The paper's TAR (`--preset paper`).
    Tar,
    /// The expected objective of the soft marginal-value policy (`--preset best`).
    Swarm,
    /// The sampled objective of the deployed randomised rule, score-function gradient.
    Sampled,
}

/// Arguments of `train`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainArgs {
    /// Training seed (scenarios of the training domain, initial weights, robot draws).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Where to write the checkpoint (not needed with --bench).
    #[arg(long, value_name = "PATH", required_unless_present = "bench")]
    pub out: Option<PathBuf>,
    /// Per-step losses as CSV (default: the checkpoint path with extension .csv).
    #[arg(long, value_name = "PATH")]
    pub csv: Option<PathBuf>,
    /// Loss-curve SVG (default: the checkpoint path with extension .svg).
    #[arg(long, value_name = "PATH")]
    pub svg: Option<PathBuf>,
    /// The preset and every hyper-parameter.
    #[command(flatten)]
    pub options: TrainOptions,
    /// Time training against a forward-only baseline instead of writing a checkpoint.
    #[arg(long)]
    pub bench: bool,
    /// Repeats of the benchmark (the best is reported).
    #[arg(long, default_value_t = 3)]
    pub bench_repeats: u32,
    /// After training, compare formica with greedy and amf on this many small evaluation
    /// scenarios (Domain::Eval, seed 1; the full harness is `formica-host eval`).
    #[arg(long, default_value_t = 0)]
    pub quick_eval: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Train `formica-id` (docs/ids.md §3b): the anonymous model of these options (or
    /// `--ids-base`), then the ID correction fitted on validation scenarios of the seed.
    #[arg(long)]
    pub ids: bool,
    /// With `--ids`: correct this anonymous checkpoint instead of training one.
    #[arg(long, value_name = "PATH", requires = "ids")]
    pub ids_base: Option<PathBuf>,
}

/// The preset and hyper-parameters of a training run (shared by `train` and `seeds`).
#[derive(Debug, Clone, clap::Args)]
pub struct TrainOptions {
    /// Starting values of every hyper-parameter.
    #[arg(long, value_enum, default_value = "best")]
    pub preset: TrainPreset,
    /// Phase 1 steps p₁ (paper: 400).
    #[arg(long)]
    pub steps1: Option<u32>,
    /// Phase 1 learning rate α (paper: 3e-3).
    #[arg(long)]
    pub lr1: Option<f32>,
    /// Phase 2 steps p₂ (paper: 1200).
    #[arg(long)]
    pub steps2: Option<u32>,
    /// Phase 2 learning rate (paper: α = 3e-3).
    #[arg(long)]
    pub lr2: Option<f32>,
    /// Steepness β of the Phase 2 loss: TAR's soft knapsack (paper: 3.5, b' units) or the
    /// swarm loss's soft policy (best: 100, units of v/b).
    #[arg(long)]
    pub beta: Option<f32>,
    /// Quantile level q_h, in training and at deployment (paper: 0.70).
    #[arg(long)]
    pub q_h: Option<f32>,
    /// Subtractive tempering Δb', in training and at deployment (paper: 1.6).
    #[arg(long)]
    pub shift: Option<f32>,
    /// Dual step η (paper: 1e-3).
    #[arg(long)]
    pub eta: Option<f32>,
    /// Soft-quantile temperature γ, probability units (paper: 0.08).
    #[arg(long)]
    pub gamma: Option<f32>,
    /// Soft-allocation normalisation (paper preset: capacity).
    #[arg(long, value_enum)]
    pub normalisation: Option<Normalisation>,
    /// Units of β (paper preset: normalised).
    #[arg(long, value_enum)]
    pub beta_units: Option<BetaUnits>,
    /// Per-task weight of the regret (paper preset: reward).
    #[arg(long, value_enum)]
    pub loss_weight: Option<LossWeight>,
    /// Reading of x̃/C (paper preset: clip).
    #[arg(long, value_enum)]
    pub take_cap: Option<TakeCap>,
    /// Clamp of ĥ' in training (paper preset: none).
    #[arg(long, value_enum)]
    pub h_clamp: Option<HClamp>,
    /// Weight of the Phase 1 cross-entropy added to the Phase 2 loss (paper: 0).
    #[arg(long)]
    pub ce_anchor: Option<f32>,
    /// Phase 2 loss instead of the preset's (its settings start at their defaults: TAR the
    /// paper's, swarm best's, sampled β = best's with 32 samples).
    #[arg(long, value_enum)]
    pub phase2_loss: Option<Phase2LossKind>,
    /// Sampled loss: noise samples per step (default 32).
    #[arg(long)]
    pub samples: Option<u32>,
    /// Swarm loss: how λ_i enters the gradient (best: implicit).
    #[arg(long, value_enum)]
    pub lambda_grad: Option<LambdaGrad>,
    /// Teacher targets: scenarios in the pool, computed once (best: 64).
    #[arg(long)]
    pub pool: Option<u32>,
    /// Teacher targets: Frank–Wolfe iterations (best: 40).
    #[arg(long)]
    pub mfe_iterations: Option<usize>,
    /// Teacher targets: virtual robots, 0 = max(512, 2N) (best: 256).
    #[arg(long)]
    pub mfe_virtual: Option<usize>,
    /// Deploy the marginal-value rule with the robot's own logistic noise on v/b of scale
    /// 1/B (best: 300, `train::BEST_DEPLOY_BETA`; with --beta alone B follows the trained β).
    #[arg(long, value_name = "B")]
    pub deploy_beta: Option<f32>,
    /// Deploy the deterministic marginal-value rule, optionally with log-normal noise of
    /// this σ on v (`formica_core::marginal::Noise`; 0: deterministic).
    #[arg(long, value_name = "SIGMA", conflicts_with = "deploy_beta")]
    pub noise_sigma: Option<f32>,
    /// Seed of the robot's own deployment noise (best: 0).
    #[arg(long)]
    pub noise_seed: Option<u64>,
    /// Model width D (robot shape `formica_core::model::ROBOT_SHAPE`: 8; eval and export load only
    /// that shape, others are for training studies).
    #[arg(long)]
    pub dim: Option<u32>,
    /// Inducing points M per ISAB block (robot shape: 8).
    #[arg(long)]
    pub inducing: Option<u32>,
    /// Attention heads H, a divisor of D (robot shape: 2).
    #[arg(long)]
    pub heads: Option<u32>,
    /// Feed-forward width F inside each MAB (robot shape: 16).
    #[arg(long)]
    pub ff: Option<u32>,
    /// Hidden width G of the density head (robot shape: 16).
    #[arg(long)]
    pub head_hidden: Option<u32>,
    /// A further training family `N:T:W:H:POOL:STEPS2` (robots, tasks, width, height, teacher
    /// pool, Phase 2 steps; the other generator parameters of the small preset); repeat for
    /// several. Replaces the preset's families (best: `64:512:950:632:16:300`).
    #[arg(long, value_name = "N:T:W:H:POOL:STEPS2")]
    pub family: Vec<String>,
    /// Restarts of both phases from derived seeds, the best kept on held-out selection
    /// scenarios (best: 3; 1 = a single run).
    #[arg(long)]
    pub restarts: Option<u32>,
    /// Selection scenarios of the base family and of each further family, `BASE:FAMILY`
    /// (best: 64:8).
    #[arg(long, value_name = "BASE:FAMILY")]
    pub select_scenarios: Option<String>,
    /// Candidate deployment β, comma-separated, fitted per family as β(N) (best:
    /// 100,200,400,1000,3000); `none` deploys the configured rule as it is.
    #[arg(long, value_name = "B1,B2,..|none")]
    pub fit_betas: Option<String>,
    /// Keep the best restart even if its 8-bit blob misses int8 parity on the selection
    /// scenarios (best: the first restart by score that keeps it is kept; if none does, the
    /// best one gets the int8 repair, quantisation-aware fine-tuning until it keeps it).
    #[arg(long)]
    pub no_int8_parity: bool,
    /// Train on the base family only (no further families).
    #[arg(long, conflicts_with = "family")]
    pub single_scale: bool,
    /// Keep Adam's moments from Phase 1 into Phase 2 (default: fresh moments).
    #[arg(long)]
    pub keep_adam: bool,
    /// Validation scenarios for the before/after losses (default 16).
    #[arg(long)]
    pub validation: Option<u32>,
}

impl TrainArgs {
    /// The configuration: the preset, then every option given.
    ///
    /// # Errors
    /// An option that belongs to a loss, target or rule the preset does not use.
    pub fn config(&self) -> anyhow::Result<TrainConfig> {
        self.options.config(self.seed)
    }
}

impl TrainOptions {
    /// The configuration for `seed`: the preset, then every option given.
    ///
    /// # Errors
    /// An option that belongs to a loss, target or rule the preset does not use.
    pub fn config(&self, seed: u64) -> anyhow::Result<TrainConfig> {
        let mut c = TrainConfig::preset(self.preset, seed);
        let set = |dst: &mut f32, v: Option<f32>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        if let Some(v) = self.steps1 {
            c.phase1.steps = v;
        }
        if let Some(v) = self.steps2 {
            c.phase2.steps = v;
        }
        set(&mut c.phase1.lr, self.lr1);
        set(&mut c.phase2.lr, self.lr2);
        set(&mut c.phase2.ce_anchor, self.ce_anchor);
        let tar_only = [
            ("--q-h", self.q_h.is_some()),
            ("--shift", self.shift.is_some()),
            ("--eta", self.eta.is_some()),
            ("--gamma", self.gamma.is_some()),
            ("--normalisation", self.normalisation.is_some()),
            ("--beta-units", self.beta_units.is_some()),
            ("--loss-weight", self.loss_weight.is_some()),
            ("--take-cap", self.take_cap.is_some()),
            ("--h-clamp", self.h_clamp.is_some()),
        ];
        if let Some(kind) = self.phase2_loss {
            c.phase2.loss = match (kind, c.phase2.loss) {
                (Phase2LossKind::Tar, Phase2LossConfig::Tar(t)) => Phase2LossConfig::Tar(t),
                (Phase2LossKind::Tar, _) => Phase2LossConfig::Tar(TarConfig::PAPER),
                (Phase2LossKind::Swarm, Phase2LossConfig::Swarm(w)) => Phase2LossConfig::Swarm(w),
                (Phase2LossKind::Swarm, _) => Phase2LossConfig::Swarm(SwarmConfig::BEST),
                (Phase2LossKind::Sampled, Phase2LossConfig::Sampled(w)) => {
                    Phase2LossConfig::Sampled(w)
                }
                (Phase2LossKind::Sampled, _) => Phase2LossConfig::Sampled(SampledConfig {
                    beta: SwarmConfig::BEST.beta,
                    samples: 32,
                }),
            };
        }
        if self.samples.is_some() && !matches!(c.phase2.loss, Phase2LossConfig::Sampled(_)) {
            bail!("--samples is an option of the sampled loss (--phase2-loss sampled)");
        }
        match &mut c.phase2.loss {
            Phase2LossConfig::Tar(t) => {
                if self.lambda_grad.is_some() {
                    bail!("--lambda-grad is an option of the swarm loss (--preset best)");
                }
                set(&mut t.beta, self.beta);
                set(&mut t.level, self.q_h);
                set(&mut t.shift, self.shift);
                set(&mut t.eta, self.eta);
                set(&mut t.gamma, self.gamma);
                if let Some(v) = self.normalisation {
                    t.normalisation = v;
                }
                if let Some(v) = self.beta_units {
                    t.beta_units = v;
                }
                if let Some(v) = self.loss_weight {
                    t.weight = v;
                }
                if let Some(v) = self.take_cap {
                    t.take_cap = v;
                }
                if let Some(v) = self.h_clamp {
                    t.h_clamp = v;
                }
            }
            Phase2LossConfig::Swarm(w) => {
                if let Some((name, _)) = tar_only.iter().find(|x| x.1) {
                    bail!("{name} is an option of the TAR loss (--preset paper)");
                }
                set(&mut w.beta, self.beta);
                if let Some(v) = self.lambda_grad {
                    w.lambda_grad = v;
                }
            }
            Phase2LossConfig::Sampled(w) => {
                if let Some((name, _)) = tar_only.iter().find(|x| x.1) {
                    bail!("{name} is an option of the TAR loss (--preset paper)");
                }
                if self.lambda_grad.is_some() {
                    bail!("--lambda-grad is an option of the swarm loss");
                }
                set(&mut w.beta, self.beta);
                if let Some(v) = self.samples {
                    w.samples = v;
                }
            }
        }
        let (q_h, shift) = (self.q_h, self.shift);
        if let DeployRule::RandomisedMarginal { beta, seed } = c.deploy {
            if let Some(sigma) = self.noise_sigma {
                c.deploy = DeployRule::Marginal { sigma, seed };
            } else if let Some(b) = self.deploy_beta.or(match c.phase2.loss {
                Phase2LossConfig::Swarm(w) if self.beta.is_some() => Some(w.beta),
                Phase2LossConfig::Sampled(w) if self.beta.is_some() => Some(w.beta),
                _ => None,
            }) {
                c.deploy = DeployRule::RandomisedMarginal { beta: b, seed };
            } else {
                c.deploy = DeployRule::RandomisedMarginal { beta, seed };
            }
        }
        match &mut c.deploy {
            DeployRule::Quantile(rule) => {
                if self.noise_sigma.is_some()
                    || self.noise_seed.is_some()
                    || self.deploy_beta.is_some()
                {
                    bail!("--deploy-beta/--noise-sigma/--noise-seed are options of the marginal rules (--preset best)");
                }
                if q_h.is_some() || shift.is_some() {
                    *rule = QuantileRule {
                        level: q_h.unwrap_or(rule.level),
                        shift: shift.unwrap_or(rule.shift),
                    };
                }
            }
            DeployRule::Marginal { seed, .. }
            | DeployRule::RandomisedMarginal { seed, .. }
            | DeployRule::ScaledRandomisedMarginal { seed, .. } => {
                if let Some(v) = self.noise_seed {
                    *seed = v;
                }
            }
        }
        match &mut c.phase1.target {
            Phase1Target::Histogram => {
                if self.pool.is_some()
                    || self.mfe_iterations.is_some()
                    || self.mfe_virtual.is_some()
                {
                    bail!("--pool/--mfe-iterations/--mfe-virtual are options of the teacher targets (--preset best)");
                }
            }
            Phase1Target::Equilibrium { pool, mfe } => {
                if let Some(v) = self.pool {
                    *pool = v;
                }
                if let Some(v) = self.mfe_iterations {
                    mfe.iterations = v;
                }
                if let Some(v) = self.mfe_virtual {
                    mfe.virtual_robots = v;
                }
            }
        }
        for (dst, v) in [
            (&mut c.shape.dim, self.dim),
            (&mut c.shape.inducing, self.inducing),
            (&mut c.shape.heads, self.heads),
            (&mut c.shape.ff, self.ff),
            (&mut c.shape.head_hidden, self.head_hidden),
        ] {
            if let Some(v) = v {
                *dst = v;
            }
        }
        if self.single_scale {
            c.scales.clear();
        }
        if let Some(r) = self.restarts {
            if r == 0 {
                bail!("--restarts must be at least 1");
            }
            c.selection.restarts = r;
        }
        if self.no_int8_parity {
            c.selection.int8_parity = false;
        }
        if let Some(text) = &self.select_scenarios {
            let (a, b) = text
                .split_once(':')
                .with_context(|| format!("--select-scenarios {text}: expected BASE:FAMILY"))?;
            let parse = |v: &str| {
                v.trim().parse::<u32>().with_context(|| {
                    format!("--select-scenarios {text}: `{v}` is not a whole number")
                })
            };
            (c.selection.base_scenarios, c.selection.family_scenarios) = (parse(a)?, parse(b)?);
        }
        if let Some(text) = &self.fit_betas {
            c.selection.betas = if text.trim() == "none" {
                Vec::new()
            } else {
                text.split(',')
                    .map(|v| {
                        let b: f32 = v.trim().parse().with_context(|| {
                            format!("--fit-betas {text}: `{v}` is not a number")
                        })?;
                        if !(b.is_finite() && b > 0.0) {
                            bail!("--fit-betas {text}: every β must be finite and > 0");
                        }
                        Ok(b)
                    })
                    .collect::<anyhow::Result<_>>()?
            };
        }
        if !self.family.is_empty() {
            c.scales = self
                .family
                .iter()
                .map(|f| parse_family(f))
                .collect::<anyhow::Result<_>>()?;
        }
        if self.keep_adam {
            c.adam.reset_between_phases = false;
        }
        if let Some(v) = self.validation {
            c.validation = v;
        }
        Ok(c)
    }
}

/// Parses `N:T:W:H:POOL:STEPS2` (see [`TrainOptions::family`]).
///
/// # Errors
/// A field that is missing, does not parse, or is out of range.
pub fn parse_family(text: &str) -> anyhow::Result<TrainScale> {
    let f: Vec<&str> = text.split(':').collect();
    let [n, t, w, h, pool, steps] = f[..] else {
        bail!("--family {text}: expected N:T:W:H:POOL:STEPS2 (six fields)");
    };
    let int = |name: &str, v: &str| -> anyhow::Result<u32> {
        v.parse::<u32>()
            .with_context(|| format!("--family {text}: {name} `{v}` is not a whole number"))
    };
    let real = |name: &str, v: &str| -> anyhow::Result<f32> {
        let x: f32 = v
            .parse()
            .with_context(|| format!("--family {text}: {name} `{v}` is not a number"))?;
        if !(x.is_finite() && x > 0.0) {
            bail!("--family {text}: {name} must be finite and > 0");
        }
        Ok(x)
    };
    let (robots, tasks) = (int("N", n)?, int("T", t)?);
    if robots == 0 || tasks == 0 {
        bail!("--family {text}: N and T must be at least 1");
    }
    Ok(TrainScale {
        params: ScenarioParams {
            robots,
            tasks: tasks as usize,
            width: real("W", w)?,
            height: real("H", h)?,
            ..ScenarioParams::preset(Preset::Small)
        },
        pool: int("POOL", pool)?,
        phase2_steps: int("STEPS2", steps)?,
    })
}

/// Runs `train`.
///
/// # Errors
/// Bad options, a diverging run, or outputs that cannot be written.
pub fn run_train(args: TrainArgs) -> anyhow::Result<()> {
    args.check_values()?;
    let cfg = args.config()?;
    cfg.check()?;
    if args.bench {
        let r = bench(&cfg, args.bench_repeats)?;
        println!(
            "train {} steps ({} + {}): {:.3} s (phase 1 {:.3} s, phase 2 {:.3} s), {:.0} µs/step",
            r.steps,
            cfg.phase1.steps,
            cfg.phase2.steps,
            r.train_seconds,
            r.phase1_seconds,
            r.phase2_seconds,
            1e6 * r.train_seconds / f64::from(r.steps.max(1))
        );
        println!(
            "forward-only baseline, same scenarios: {:.3} s ({:.0} µs/step); train / forward = {:.2}",
            r.forward_seconds,
            1e6 * r.forward_seconds / f64::from(r.steps.max(1)),
            r.ratio
        );
        if let (Some(a), Some(b)) = (r.train_cpu_seconds, r.forward_cpu_seconds) {
            println!(
                "CPU time of the thread: train {a:.3} s, forward-only {b:.3} s, ratio {:.2} \
                 (wall minus CPU is time lost to other processes on the cores)",
                a / b
            );
        }
        return Ok(());
    }
    let out = args
        .out
        .clone()
        .context("--out PATH is required unless --bench")?;
    if args.ids {
        return run_train_ids(&args, &cfg, &out);
    }
    let csv = args
        .csv
        .clone()
        .unwrap_or_else(|| out.with_extension("csv"));
    let svg = args
        .svg
        .clone()
        .unwrap_or_else(|| out.with_extension("svg"));
    let bar = progress_bar(
        u64::from(cfg.phase1.steps + cfg.phase2_steps()),
        !args.quiet,
    );
    let outcome = train(&cfg, &mut |p| match p {
        Progress::Phase { phase, .. } => bar.set_message(format!("phase {phase}")),
        Progress::Step(_) => bar.inc(1),
    })?;
    bar.finish_and_clear();
    let ckpt: &Checkpoint = &outcome.checkpoint;
    for path in [&out, &csv, &svg] {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    // the checkpoint last; if any of the three fails, none of this run's files stays
    let written = (|| -> anyhow::Result<()> {
        write_csv(&csv, &outcome.steps)?;
        write_svg(&svg, &outcome.steps)?;
        ckpt.save(&out)?;
        Ok(())
    })();
    if let Err(e) = written {
        for p in [&csv, &svg] {
            let _ = std::fs::remove_file(p);
        }
        return Err(e);
    }
    let s = &ckpt.summary;
    println!(
        "validation cross-entropy: {:.4} (initial) → {:.4} (after phase 1) → {:.4} (after phase 2)",
        s.cross_entropy[0], s.cross_entropy[1], s.cross_entropy[2]
    );
    println!(
        "  (reference: the analytic mean-field density scores {:.4})",
        s.amf_cross_entropy
    );
    println!(
        "validation phase 2 loss:  {:.4} (initial) → {:.4} (after phase 1) → {:.4} (after phase 2); λ = {}",
        s.phase2_loss[0], s.phase2_loss[1], s.phase2_loss[2], s.lambda
    );
    let t = &outcome.timing;
    println!(
        "wall time {:.3} s (teacher targets {:.3} s; restarts {:.3} s, in parallel: phase 1 {:.3} s, phase 2 {:.3} s, validation {:.3} s, selection {:.3} s summed over them; int8 parity {:.3} s)",
        t.total, t.teacher, t.restarts, t.phase1, t.phase2, t.validation, t.selection, t.parity
    );
    for (k, p) in &outcome.parity {
        println!(
            "restart {k}: 8-bit blob agreement {:.3} %, objective difference {:.3} % on the selection scenarios ({})",
            100.0 * p.agreement,
            100.0 * p.objective,
            if p.holds() { "kept" } else { "misses int8 parity" }
        );
    }
    for (r, p) in outcome.repair.iter().enumerate() {
        println!(
            "int8 repair of the best-scoring restart, after {} steps: 8-bit blob agreement {:.3} %, objective difference {:.3} %, score {:.4} (before {:.4}) on the selection scenarios ({})",
            (r as u32 + 1) * crate::train::REPAIR_STEPS,
            100.0 * p.parity.agreement,
            100.0 * p.parity.objective,
            p.score,
            p.before,
            if p.accepted() {
                "kept"
            } else if p.parity.holds() {
                "loses too much score"
            } else {
                "misses int8 parity"
            }
        );
    }
    let repaired = outcome.repair.last().is_some_and(|p| p.accepted());
    if outcome.parity.last().is_some_and(|(_, p)| !p.holds()) && !repaired {
        eprintln!(
            "warning: no restart's 8-bit blob keeps int8 parity, nor the int8 repair's; the best-scoring restart is kept: export it with --act-bits 16 and check it with firmware-sim"
        );
    }
    println!(
        "wrote {} ({} parameters), {}, {}",
        out.display(),
        ckpt.weights.len(),
        csv.display(),
        svg.display()
    );
    println!("deploys {:?}", ckpt.config.deploy);
    if !ckpt.summary.selection.is_empty() {
        let list: Vec<String> = ckpt
            .summary
            .selection
            .iter()
            .map(|s| format!("{s:.4}"))
            .collect();
        println!(
            "restarts scored (mean objective / greedy's on the selection scenarios): {}",
            list.join(", ")
        );
    }
    if args.quick_eval > 0 {
        quick_report(ckpt, args.quick_eval)?;
    }
    Ok(())
}

fn quick_report(ckpt: &Checkpoint, n: u64) -> anyhow::Result<()> {
    use crate::formica::{policy_from_checkpoint, quick_eval};
    use crate::policy::{CorePolicy, Policy};
    use formica_core::{DensityCompetition, Greedy};
    let formica = policy_from_checkpoint(ckpt)?;
    let greedy = CorePolicy::new("greedy", Greedy);
    let amf = CorePolicy::new("amf", DensityCompetition::amf_paper());
    let policies: [&dyn Policy; 3] = [formica.as_ref(), &greedy, &amf];
    let res = quick_eval(&policies, &ckpt.config.scenario, n, 1)?;
    let base = &res[1].objectives;
    println!("quick evaluation, {n} small scenarios (Domain::Eval, seed 1):");
    println!("method   objective (mean ± sd)  coverage  ratio to greedy  wins/ties vs greedy");
    for r in &res {
        let m = r.objectives.iter().sum::<f64>() / n as f64;
        let sd = (r.objectives.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64).sqrt();
        let ratio = r
            .objectives
            .iter()
            .zip(base)
            .map(|(a, b)| a / b)
            .sum::<f64>()
            / n as f64;
        let wins = r.objectives.iter().zip(base).filter(|(a, b)| a > b).count();
        let ties = r
            .objectives
            .iter()
            .zip(base)
            .filter(|(a, b)| a == b)
            .count();
        println!(
            "{:8} {:7.3} ± {:5.3}        {:5.1}%    {:6.4}           {}/{} of {}",
            r.method,
            m,
            sd,
            100.0 * r.coverage,
            ratio,
            wins,
            ties,
            n
        );
    }
    Ok(())
}

/// An indicatif bar on stderr, hidden unless `enabled` and stderr is a terminal.
fn progress_bar(len: u64, enabled: bool) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !enabled || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{msg} [{elapsed_precise}] {wide_bar} {pos}/{len}")
    {
        bar.set_style(style);
    }
    bar
}

impl TrainArgs {
    /// Each numeric option on its own, named with its value (`TrainConfig::check` then checks
    /// the whole configuration): rates, β, γ, B finite and > 0; η, σ, the anchor finite and
    /// ≥ 0; q_h in [0, 1]; Δb' finite; at least 1 validation scenario and benchmark repeat.
    ///
    /// # Errors
    /// The first refused option.
    pub fn check_values(&self) -> anyhow::Result<()> {
        let positive = [
            ("--lr1", self.options.lr1),
            ("--lr2", self.options.lr2),
            ("--beta", self.options.beta),
            ("--gamma", self.options.gamma),
            ("--deploy-beta", self.options.deploy_beta),
        ];
        for (name, v) in positive {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
                bail!("{name} must be finite and > 0, got {v}");
            }
        }
        let non_negative = [
            ("--eta", self.options.eta),
            ("--noise-sigma", self.options.noise_sigma),
            ("--ce-anchor", self.options.ce_anchor),
        ];
        for (name, v) in non_negative {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
                bail!("{name} must be finite and >= 0, got {v}");
            }
        }
        if let Some(v) = self.options.q_h.filter(|v| !(0.0..=1.0).contains(v)) {
            bail!("--q-h must be in [0, 1], got {v}");
        }
        if let Some(v) = self.options.shift.filter(|v| !v.is_finite()) {
            bail!("--shift must be finite, got {v}");
        }
        if self.options.validation == Some(0) {
            bail!("--validation must be at least 1, got 0");
        }
        if self.bench_repeats == 0 {
            bail!("--bench-repeats must be at least 1, got 0");
        }
        Ok(())
    }
}

/// `train --ids`: the anonymous checkpoint (trained here, written beside `out` as
/// `<out>.anon.ckpt`, or `--ids-base`), then the fitted correction (`crate::ids::learn::fit`).
fn run_train_ids(args: &TrainArgs, cfg: &TrainConfig, out: &std::path::Path) -> anyhow::Result<()> {
    use crate::ids::learn::{fit, FitConfig, IdModel};
    let base = match &args.ids_base {
        Some(path) => {
            Checkpoint::load(path).with_context(|| format!("--ids-base {}", path.display()))?
        }
        None => {
            let bar = progress_bar(
                u64::from(cfg.phase1.steps + cfg.phase2_steps()),
                !args.quiet,
            );
            let outcome = train(cfg, &mut |p| match p {
                Progress::Phase { phase, .. } => bar.set_message(format!("phase {phase}")),
                Progress::Step(_) => bar.inc(1),
            })?;
            bar.finish_and_clear();
            let anon = out.with_extension("anon.ckpt");
            outcome.checkpoint.save(&anon)?;
            println!("wrote the anonymous model {}", anon.display());
            outcome.checkpoint
        }
    };
    let start = std::time::Instant::now();
    let report = fit(&base, args.seed, &FitConfig::default())?;
    let c = report.correction;
    println!(
        "formica-id correction (validation seed of training seed {}): {:?} \
         (validation objective {:.4} small, {:.4} at 64 x 256); {:?} ({:.4}); fit {:.1} s",
        args.seed,
        c.small,
        report.validation[0],
        report.mid,
        c.large,
        report.validation[1],
        start.elapsed().as_secs_f64()
    );
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    IdModel {
        base,
        correction: c,
        validation: report.validation,
    }
    .save(out)?;
    println!("wrote {}", out.display());
    Ok(())
}
