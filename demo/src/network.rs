//! The demo's radio stage (issue 17, docs/network.md): a small network sweep of `cbba`,
//! `formica-claims` and `greedy-claims` beside the radio-free methods, written to
//! `network/` (JSON, text table, SVG figures) and summarised as one table in summary.md.

use crate::{write, Ctx, DemoError};
use formica_host::network::NetConfig;
use formica_host::network_sweep::{run, NetScale, SweepConfig, SweepReport};
use std::fmt::Write as _;
use std::path::Path;

/// Losses of the demo's sweep (unlimited range).
pub const DEMO_NET_LOSSES: [f64; 3] = [0.0, 0.3, 0.7];
/// Ranges of the demo's sweep, times the connectivity radius (no loss).
pub const DEMO_NET_RANGES: [f64; 1] = [1.0];
/// Round budgets of the demo's sweep (`None`: until settled).
pub const DEMO_NET_BUDGETS: [Option<u32>; 3] = [Some(1), Some(3), None];

/// What the radio stage gives the summary.
#[derive(Debug, Clone)]
pub struct NetworkSection {
    /// The sweep.
    pub report: SweepReport,
    /// The figures, relative to the report folder.
    pub figures: Vec<String>,
}

/// Runs the sweep on `scenarios` small scenarios with `model` as FORMICA's checkpoint (the
/// demo's headline model, which `formica` and `formica-claims` deploy) and
/// writes `network/network.json`, `network/network.txt` and the figures.
pub(crate) fn network_stage(
    ctx: &mut Ctx<'_>,
    scenarios: usize,
    model: &Path,
) -> Result<NetworkSection, DemoError> {
    let cfg = ctx.cfg;
    let mut methods: Vec<String> = ["cbba", "formica-claims", "greedy-claims"]
        .into_iter()
        .map(String::from)
        .collect();
    methods.extend(["formica", "greedy", "auction"].map(String::from));
    let sweep = SweepConfig {
        scale: NetScale::Small,
        params: NetScale::Small.params(),
        scenarios,
        seed: cfg.eval_seed,
        methods,
        model: Some(model.to_path_buf()),
        losses: DEMO_NET_LOSSES.to_vec(),
        ranges: DEMO_NET_RANGES.to_vec(),
        budgets: DEMO_NET_BUDGETS.to_vec(),
        burst: None,
        base: NetConfig::default(),
        jobs: cfg.jobs,
    };
    ctx.say(&format!(
        "   network: {scenarios} small scenarios, methods {}",
        sweep.methods.join(",")
    ));
    let report = run(&sweep)?;
    let json = ctx.path("network/network.json");
    let dir = json.parent().map(Path::to_path_buf).unwrap_or_default();
    std::fs::create_dir_all(&dir).map_err(crate::io(&dir))?;
    write(
        &json,
        &serde_json::to_string_pretty(&report.to_json()).unwrap_or_default(),
    )?;
    let txt = ctx.path("network/network.txt");
    write(&txt, &report.table())?;
    let mut figures = Vec::new();
    for f in report.figures(&dir)? {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            let rel = format!("network/{name}");
            ctx.files.push(rel.clone());
            figures.push(rel);
        }
    }
    Ok(NetworkSection { report, figures })
}

/// The summary's section: objective [packets sent] per point and budget for each radio
/// method, the radio-free means, and the figures.
pub(crate) fn network_summary(n: &NetworkSection) -> String {
    let r = &n.report;
    let mut s = String::new();
    let _ = writeln!(s, "## Allocation over a radio (network sweep)\n");
    let _ = writeln!(
        s,
        "{} small scenarios (seed {}), 60-byte packets. Objective mean, packets sent per \
         scenario in brackets; `range 1x` is the connectivity radius with no loss. \
         docs/network.md has the full sweep and its targets.\n",
        r.config.scenarios, r.config.seed
    );
    let _ = write!(s, "| point | rounds |");
    for m in &r.net_methods {
        let _ = write!(s, " {m} |");
    }
    let _ = write!(s, "\n|---|---|");
    for _ in &r.net_methods {
        let _ = write!(s, "---|");
    }
    s.push('\n');
    let count = r.scenarios.len().max(1) as f64;
    for (p, pt) in r.points.iter().enumerate() {
        let point = match pt.axis {
            "range" => format!("range {}", pt.range),
            _ => format!("loss {}", pt.loss),
        };
        let rounds = pt
            .rounds
            .map_or("until settled".to_string(), |k| k.to_string());
        let _ = write!(s, "| {point} | {rounds} |");
        for m in 0..r.net_methods.len() {
            let packets: f64 = r
                .scenarios
                .iter()
                .map(|sc| sc.net[p][m].counts.packets as f64)
                .sum::<f64>()
                / count;
            let _ = write!(s, " {:.3} [{packets:.0}] |", r.objective_mean(p, m));
        }
        s.push('\n');
    }
    let fixed: Vec<String> = r
        .fixed_methods
        .iter()
        .enumerate()
        .map(|(k, m)| format!("`{m}` {:.3}", r.fixed_mean(k)))
        .collect();
    let _ = writeln!(s, "\nWithout the radio: {}.\n", fixed.join(", "));
    for f in &n.figures {
        let _ = writeln!(s, "- [{f}]({f})");
    }
    s.push('\n');
    s
}

/// The `formica-host network` command of the same sweep, writing into `out/network`.
pub(crate) fn network_command(n: &NetworkSection, out: &str) -> String {
    let c = &n.report.config;
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let budgets: Vec<String> = c
        .budgets
        .iter()
        .map(|b| b.map_or("unlimited".to_string(), |k| k.to_string()))
        .collect();
    let model = c
        .model
        .as_ref()
        .map_or(String::new(), |m| format!(" --model {}", m.display()));
    format!(
        "formica-host network --scale small --scenarios {} --seed {} --methods {}{model} --losses {} --ranges {} --budgets {} --burst 0 --out-dir {out}/network",
        c.scenarios,
        c.seed,
        c.methods.join(","),
        list(&c.losses),
        list(&c.ranges),
        budgets.join(",")
    )
}
