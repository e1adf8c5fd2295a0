//! `formica-host export`: a float checkpoint becomes the robot's int8 weight blob (see
//! `crate::export` for the steps, docs/weights-format.md for the bytes).

use crate::calibrate::CalibConfig;
use crate::checkpoint::Checkpoint;
use crate::export::{export_checkpoint, ExportConfig};
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `export`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// The float checkpoint (`formica-host train --out`), or a `formica-id` model
    /// (`train --ids --out`): its blob then also carries the ID correction.
    #[arg(long, value_name = "PATH")]
    pub model: PathBuf,
    /// Where to write the blob.
    #[arg(long, value_name = "PATH")]
    pub out: PathBuf,
    /// Calibration scenarios of each preset (small and large), from the calibration domain
    /// (disjoint from training and evaluation).
    #[arg(long, default_value_t = 16)]
    pub calib_scenarios: u32,
    /// Seed of the calibration scenarios.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Activation width in bits: 8 (i8), 16 (i16), or `auto`: 8 if the 8-bit blob keeps int8
    /// parity on the checkpoint's selection scenarios, else 16. Weights are int8 either way.
    #[arg(long, default_value = "16", value_parser = act_width)]
    pub act_bits: ActWidth,
    /// Factor on every calibrated activation range [16-bit: 2, 8-bit: 1].
    #[arg(long)]
    pub headroom: Option<f64>,
    /// Factor on every calibrated input-feature range [16-bit: 2, 8-bit: 1.25].
    #[arg(long)]
    pub input_headroom: Option<f64>,
    /// Write the quantile rule with this level q_h into the blob instead of the checkpoint's
    /// rule [the checkpoint's].
    #[arg(long, requires = "rule_shift")]
    pub rule_level: Option<f32>,
    /// Shift Δb' of the deployment rule written into the blob [the checkpoint's].
    #[arg(long, requires = "rule_level")]
    pub rule_shift: Option<f32>,
    /// Also write the export report (ranges, scales) as JSON here.
    #[arg(long, value_name = "PATH")]
    pub report: Option<PathBuf>,
}

/// An activation width, or the choice by int8 parity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActWidth {
    /// 8 or 16 bits.
    Bits(u8),
    /// 8 bits if they keep int8 parity on the checkpoint's selection scenarios, else 16.
    Auto,
}

fn act_width(s: &str) -> Result<ActWidth, String> {
    if s == "auto" {
        return Ok(ActWidth::Auto);
    }
    crate::cli::parse::act_bits(s)
        .map(ActWidth::Bits)
        .map_err(|e| format!("{e} (or auto)"))
}

/// Runs `export`.
///
/// # Errors
/// Unreadable or invalid checkpoints, unwritable outputs, unrepresentable scales.
pub fn run_export(args: ExportArgs) -> anyhow::Result<()> {
    let bytes =
        std::fs::read(&args.model).with_context(|| format!("reading {}", args.model.display()))?;
    // a formica-id model (`train --ids`): its anonymous checkpoint, plus the ID section
    let (ckpt, id) = if bytes.starts_with(&crate::ids::learn::MAGIC) {
        let m = crate::ids::learn::IdModel::from_bytes(&bytes)
            .with_context(|| format!("model {}", args.model.display()))?;
        (m.base, Some(m.correction))
    } else {
        let c = Checkpoint::from_bytes(&bytes)
            .with_context(|| format!("checkpoint {}", args.model.display()))?;
        (c, None)
    };
    // the export settings at `bits`-bit activations, with every option given
    let config = |bits: u8| {
        let mut cfg = ExportConfig::for_bits(bits);
        cfg.calib = CalibConfig {
            scenarios: args.calib_scenarios,
            seed: args.seed,
            ..CalibConfig::default()
        };
        if let Some(h) = args.headroom {
            cfg.headroom = h;
        }
        if let Some(h) = args.input_headroom {
            cfg.input_headroom = h;
        }
        if let (Some(level), Some(shift)) = (args.rule_level, args.rule_shift) {
            cfg.rule = Some(formica_core::quantile::QuantileRule { level, shift });
        }
        cfg
    };
    // the parity of the blob exported, when the width choice has already measured it
    let (cfg, checked) = match args.act_bits {
        ActWidth::Bits(b) => (config(b), None),
        ActWidth::Auto => {
            anyhow::ensure!(
                args.rule_level.is_none(),
                "--act-bits auto checks the checkpoint's own rule: give 8 or 16 with --rule-level"
            );
            let eight = config(8);
            eight.validate()?;
            match crate::train::int8_parity(&ckpt, &eight)? {
                Some(p) if p.holds() => (eight, Some(p)),
                Some(_) => (config(16), None),
                None => anyhow::bail!(
                    "--act-bits auto: checkpoint {} has no selection scenarios to check int8 parity on (give 8 or 16)",
                    args.model.display()
                ),
            }
        }
    };
    // the report (if any) is written first but appears only with the blob (crate::atomic)
    let pending = args
        .report
        .as_ref()
        .map(|path| (path, crate::atomic::Pending::new(path)));
    cfg.validate()?;
    // the parity checks below run the anonymous rule (the ID rule's is firmware-sim's)
    let export_cfg = ExportConfig { id, ..cfg.clone() };
    let (blob, report) = export_checkpoint(&ckpt, &bytes, &export_cfg)?;
    if let Some((path, p)) = &pending {
        std::fs::write(p.path(), serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    crate::atomic::write(&args.out, &blob)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some((path, p)) = pending {
        p.commit()
            .with_context(|| format!("writing {}", path.display()))?;
    }
    println!(
        "{}: {} bytes, int8 weights, {}-bit activations, CRC-32 {:#010x}, calibrated on {} scenarios{}{}",
        args.out.display(),
        report.bytes,
        report.act_bits,
        report.crc,
        report.ranges.scenarios,
        if report.clamped_biases > 0 {
            format!(", {} biases clamped", report.clamped_biases)
        } else {
            String::new()
        },
        if id.is_some() {
            ", with formica-id's ID section (decide with a roster: firmware-sim checks its parity)"
        } else {
            ""
        }
    );
    if cfg.rule.is_none() {
        let parity = match checked {
            Some(p) => Some(p),
            None => crate::train::int8_parity(&ckpt, &cfg)?,
        };
        if let Some(p) = parity {
            println!(
                "int8 parity{} on the checkpoint's selection scenarios: agreement {:.3} %, objective difference {:.3} % ({})",
                if id.is_some() { " of the anonymous rule" } else { "" },
                100.0 * p.agreement,
                100.0 * p.objective,
                if p.holds() {
                    "holds"
                } else {
                    "MISSED: check this blob with firmware-sim before it ships"
                }
            );
        }
    }
    Ok(())
}
