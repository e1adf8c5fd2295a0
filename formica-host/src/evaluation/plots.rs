//! SVG figures of an evaluation (plotters): paired per-scenario ratio histograms like the
//! paper's Fig. 1, and allocation maps of one scenario (who took what).
//!
//! Ratio histograms ([`RatioPanel`], [`ratio_histograms`]): for a numerator method A and a
//! reference B, the per-scenario ratio `J_A / J_B` over the scenarios where both have an
//! objective and `J_B > 0` (SPEC.md §6; the same pairing as the harness, [`crate::eval`]).
//! Each panel is a count histogram (whole counts on the y axis, no minor grid) with a
//! vertical line at 1, a headline saying what to see ([`RatioPanel::verdict`]: in how many
//! scenarios A does better, right of the line) and under it the mean ± sample std (n − 1) of
//! the ratios and the win rate (strictly greater, ties counted apart, as in the harness's
//! tables). Panels are read from the harness's JSON ([`EvalReport::to_json`]'s
//! per-method `objective` arrays), so a saved `eval.json` can be drawn again later.
//!
//! Allocation maps ([`allocation_map`]): the workspace Ω = [0, W] × [0, H], every task as one
//! circle whose radius grows linearly with its reward (3 to 9 px over the scenario's reward
//! range), every robot as one triangle, and a line from each robot to each task it took (in
//! the robot's colour). Task colours: grey for untaken, green for taken once, red for taken by
//! two or more robots (a conflict, SPEC.md §6). One panel per method, side by side; the panel
//! title gives the objective, the coverage and the number of conflicts from
//! [`crate::metrics::evaluate`], which also rejects allocations with out-of-range indices;
//! under the figure's heading a line says what to see (which panel scores highest, and where
//! tasks were taken twice).
//!
//! Element counts (used by the tests): a map panel draws exactly T `<circle>` and N
//! `<polygon>` elements and one line per (robot, task) pair taken; a ratio panel draws one
//! `<rect>` per non-empty bin besides the background.

use crate::eval::EvalReport;
use crate::metrics::{evaluate, MetricsError, ScenarioMetrics};
use crate::policy::Allocation;
use crate::scenario::ScenarioData;
use crate::stats::{compare, summary, Summary};
use plotters::prelude::*;
use serde_json::Value;
use std::path::Path;

/// Why a figure cannot be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The drawing backend failed (usually the file cannot be written).
    #[error("{path}: {reason}")]
    Draw {
        /// The figure's path.
        path: String,
        /// The backend's message.
        reason: String,
    },
    /// A method is not in the evaluation, or has no `objective` array.
    #[error("method `{0}` is not in the evaluation (or has no per-scenario objectives)")]
    MissingMethod(String),
    /// The two methods have no scenario in common with a positive reference objective.
    #[error("no scenario where both `{num}` and `{den}` have an objective (and `{den}`'s is > 0)")]
    NoPairs {
        /// Numerator method.
        num: String,
        /// Reference method.
        den: String,
    },
    /// An allocation does not score on the scenario.
    #[error("allocation of `{method}`: {source}")]
    Allocation {
        /// The panel's label.
        method: String,
        /// What is wrong with it.
        source: MetricsError,
    },
    /// Nothing to draw.
    #[error("no panels to draw")]
    Empty,
}

fn draw_err(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// One histogram of paired per-scenario ratios.
#[derive(Debug, Clone, PartialEq)]
pub struct RatioPanel {
    /// What the panel shows, e.g. `FORMICA / AMF`.
    pub label: String,
    /// `J_A / J_B` per paired scenario, in scenario order.
    pub ratios: Vec<f64>,
    /// Paired scenarios where `J_A > J_B`.
    pub wins: usize,
    /// Paired scenarios where `J_A == J_B`.
    pub ties: usize,
}

fn objectives(eval: &Value, method: &str) -> Result<Vec<Option<f64>>, PlotError> {
    let arr = eval
        .get(method)
        .and_then(|m| m.get("objective"))
        .and_then(Value::as_array)
        .ok_or_else(|| PlotError::MissingMethod(method.to_string()))?;
    Ok(arr.iter().map(Value::as_f64).collect())
}

impl RatioPanel {
    /// The ratios of `num` over `den` in an evaluation JSON ([`EvalReport::to_json`]).
    ///
    /// # Errors
    /// [`PlotError::MissingMethod`] if a method is absent, [`PlotError::NoPairs`] if no
    /// scenario pairs up.
    ///
    /// # Examples
    /// ```
    /// use formica_host::plots::RatioPanel;
    /// let eval = serde_json::json!({
    ///     "formica": {"objective": [2.0, 3.0, null]},
    ///     "amf": {"objective": [1.0, 3.0, 1.0]},
    /// });
    /// let p = RatioPanel::from_json(&eval, "formica", "amf", "FORMICA / AMF")?;
    /// assert_eq!(p.ratios, vec![2.0, 1.0]);
    /// assert_eq!((p.wins, p.ties), (1, 1));
    /// # Ok::<(), formica_host::plots::PlotError>(())
    /// ```
    pub fn from_json(eval: &Value, num: &str, den: &str, label: &str) -> Result<Self, PlotError> {
        let a = objectives(eval, num)?;
        let b = objectives(eval, den)?;
        let ratios: Vec<f64> = a
            .iter()
            .zip(&b)
            .filter_map(|(x, y)| match (x, y) {
                (Some(x), Some(y)) if *y > 0.0 => Some(x / y),
                _ => None,
            })
            .collect();
        if ratios.is_empty() {
            return Err(PlotError::NoPairs {
                num: num.to_string(),
                den: den.to_string(),
            });
        }
        let c = compare(&a, &b);
        Ok(Self {
            label: label.to_string(),
            ratios,
            wins: c.wins,
            ties: c.ties,
        })
    }

    /// The ratios of `num` over `den` in an evaluation report.
    ///
    /// # Errors
    /// As [`RatioPanel::from_json`].
    pub fn from_report(
        report: &EvalReport,
        num: &str,
        den: &str,
        label: &str,
    ) -> Result<Self, PlotError> {
        Self::from_json(&report.to_json(), num, den, label)
    }

    /// Mean and sample std of the ratios.
    pub fn summary(&self) -> Summary {
        summary(&self.ratios)
    }

    /// Share of paired scenarios won (strictly greater objective).
    pub fn win_rate(&self) -> f64 {
        self.wins as f64 / self.ratios.len().max(1) as f64
    }

    /// What a reader should see in the panel: in how many of the paired scenarios the
    /// numerator method (the label's part before ` / `) does better, i.e. how many ratios lie
    /// right of the line at 1, and in how many worse.
    pub fn verdict(&self) -> String {
        let n = self.ratios.len();
        let worse = n.saturating_sub(self.wins + self.ties);
        let (num, den) = self
            .label
            .split_once(" / ")
            .unwrap_or((self.label.as_str(), "the reference"));
        format!(
            "{num} beats {den} in {} of {n} scenarios, loses in {worse} (red line: equal)",
            self.wins
        )
    }

    /// The panel's title: label, mean ± std, win rate (and ties when there are any), n.
    pub fn title(&self) -> String {
        let s = self.summary();
        let n = self.ratios.len();
        let ties = if self.ties > 0 {
            format!(", ties {:.0}%", 100.0 * self.ties as f64 / n as f64)
        } else {
            String::new()
        };
        format!(
            "{}: {:.3} ± {:.3}, wins {:.0}%{ties} (n = {n})",
            self.label,
            s.mean,
            if s.std.is_finite() { s.std } else { 0.0 },
            100.0 * self.win_rate(),
        )
    }
}

/// Bin edges and counts of `xs` over a range that always contains 1.
fn bins(xs: &[f64]) -> (f64, f64, Vec<usize>) {
    let (lo, hi) = xs
        .iter()
        .fold((1.0f64, 1.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    let span = (hi - lo).max(0.02);
    let (lo, hi) = (lo - 0.05 * span, hi + 0.05 * span);
    let k = ((2.0 * (xs.len() as f64).sqrt()).ceil() as usize).clamp(8, 30);
    let mut counts = vec![0usize; k];
    let w = (hi - lo) / k as f64;
    for &x in xs {
        let i = (((x - lo) / w).floor().max(0.0) as usize).min(k - 1);
        if let Some(c) = counts.get_mut(i) {
            *c += 1;
        }
    }
    (lo, hi, counts)
}

/// Draws the panels side by side (one row) under `heading` into an SVG at `path`.
///
/// # Errors
/// [`PlotError::Empty`] without panels, [`PlotError::Draw`] if the file cannot be written.
pub fn ratio_histograms(
    path: &Path,
    heading: &str,
    panels: &[RatioPanel],
) -> Result<(), PlotError> {
    if panels.is_empty() {
        return Err(PlotError::Empty);
    }
    let err = draw_err(path);
    let width = 520 * panels.len() as u32;
    let out = crate::atomic::Pending::new(path);
    let tmp = out.path().to_path_buf();
    let root = SVGBackend::new(&tmp, (width, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(heading, ("sans-serif", 20))
        .map_err(|e| err(&e))?;
    let areas = root.split_evenly((1, panels.len()));
    for (area, panel) in areas.iter().zip(panels) {
        let (lo, hi, counts) = bins(&panel.ratios);
        let w = (hi - lo) / counts.len() as f64;
        let top = counts.iter().copied().max().unwrap_or(0);
        // whole counts on the y axis: an integer range, so every tick is an integer
        let y_top = u32::try_from(top + top.div_ceil(8))
            .unwrap_or(u32::MAX)
            .max(1);
        let area = area
            .titled(&panel.verdict(), ("sans-serif", 15))
            .map_err(|e| err(&e))?;
        let mut chart = ChartBuilder::on(&area)
            .caption(panel.title(), ("sans-serif", 13))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(lo..hi, 0u32..y_top)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .y_labels(usize::try_from(y_top).unwrap_or(10).clamp(2, 11))
            .x_label_formatter(&|v| format!("{v:.2}"))
            .x_desc(format!("per-scenario objective ratio ({})", panel.label))
            .y_desc("scenarios")
            .draw()
            .map_err(|e| err(&e))?;
        let bars = counts
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0)
            .map(|(i, c)| {
                let x0 = lo + w * i as f64;
                Rectangle::new(
                    [
                        (x0 + 0.04 * w, 0),
                        (x0 + 0.96 * w, u32::try_from(*c).unwrap_or(u32::MAX)),
                    ],
                    RGBColor(90, 130, 200).filled(),
                )
            });
        chart.draw_series(bars).map_err(|e| err(&e))?;
        chart
            .draw_series(LineSeries::new(
                [(1.0, 0), (1.0, y_top)],
                RED.stroke_width(2),
            ))
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    out.commit().map_err(|e| err(&e))?;
    Ok(())
}

/// One method's allocation for [`allocation_map`].
#[derive(Debug, Clone, Copy)]
pub struct MapPanel<'a> {
    /// Panel label, e.g. `FORMICA`.
    pub label: &'a str,
    /// What the method allocated.
    pub allocation: &'a Allocation,
}

/// What a reader should see in an allocation map: the highest-scoring panel (when there are
/// several) and which panels took a task twice (red circles).
fn map_verdict(panels: &[MapPanel<'_>], metrics: &[ScenarioMetrics]) -> String {
    let conflicts = |m: &ScenarioMetrics| match m.conflicts {
        0 => "no task taken twice".to_string(),
        1 => "1 task taken twice (red)".to_string(),
        k => format!("{k} tasks taken twice (red)"),
    };
    let best = panels
        .iter()
        .zip(metrics)
        .max_by(|a, b| a.1.objective.total_cmp(&b.1.objective));
    match (panels, best) {
        ([p], Some((_, m))) => format!(
            "{} covers {:.0}% of the tasks, {}",
            p.label,
            100.0 * m.coverage,
            conflicts(m)
        ),
        (_, Some((p, m))) => {
            let twice: Vec<String> = panels
                .iter()
                .zip(metrics)
                .filter(|(_, m)| m.conflicts > 0)
                .map(|(p, m)| format!("{} {}", p.label, m.conflicts))
                .collect();
            format!(
                "{} scores highest ({:.3}); tasks taken twice (red): {}",
                p.label,
                m.objective,
                if twice.is_empty() {
                    "none".to_string()
                } else {
                    twice.join(", ")
                }
            )
        }
        _ => String::new(),
    }
}

/// Draws one panel per method of scenario `scn` side by side into an SVG at `path`, and
/// returns each panel's metrics.
///
/// # Errors
/// [`PlotError::Empty`] without panels, [`PlotError::Allocation`] for an allocation that does
/// not score (wrong robot count, task index out of range, over capacity),
/// [`PlotError::Draw`] if the file cannot be written.
pub fn allocation_map(
    path: &Path,
    scn: &ScenarioData,
    heading: &str,
    panels: &[MapPanel<'_>],
) -> Result<Vec<ScenarioMetrics>, PlotError> {
    if panels.is_empty() {
        return Err(PlotError::Empty);
    }
    let bids = scn.bid_matrix();
    let metrics = panels
        .iter()
        .map(|p| {
            evaluate(scn, &bids, p.allocation).map_err(|source| PlotError::Allocation {
                method: p.label.to_string(),
                source,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let err = draw_err(path);
    let (w, h) = (
        f64::from(scn.world.width).max(1e-3),
        f64::from(scn.world.height).max(1e-3),
    );
    let panel_w = 620u32;
    let panel_h = ((f64::from(panel_w - 70) * h / w) as u32 + 110).clamp(260, 900);
    let out = crate::atomic::Pending::new(path);
    let tmp = out.path().to_path_buf();
    let full =
        SVGBackend::new(&tmp, (panel_w * panels.len() as u32, panel_h + 40)).into_drawing_area();
    full.fill(&WHITE).map_err(|e| err(&e))?;
    let (body, foot) = full.split_vertically(panel_h + 14);
    let root = body
        .titled(heading, ("sans-serif", 20))
        .map_err(|e| err(&e))?
        .titled(&map_verdict(panels, &metrics), ("sans-serif", 15))
        .map_err(|e| err(&e))?;
    let (rmin, rmax) = scn
        .tasks
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), t| {
            (a.min(t.reward), b.max(t.reward))
        });
    let radius = |r: f32| -> i32 {
        if rmax > rmin {
            (3.0 + 6.0 * (r - rmin) / (rmax - rmin)).round() as i32
        } else {
            5
        }
    };
    let areas = root.split_evenly((1, panels.len()));
    for ((area, panel), m) in areas.iter().zip(panels).zip(&metrics) {
        let mut takers = vec![0usize; scn.tasks.len()];
        for tasks in &panel.allocation.per_robot {
            for &j in tasks {
                if let Some(c) = takers.get_mut(usize::from(j)) {
                    *c += 1;
                }
            }
        }
        let caption = format!(
            "{}: objective {:.3}, coverage {:.1}%, {} conflict{}",
            panel.label,
            m.objective,
            100.0 * m.coverage,
            m.conflicts,
            if m.conflicts == 1 { "" } else { "s" }
        );
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 15))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..w, 0.0..h)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .x_desc("x")
            .y_desc("y")
            .draw()
            .map_err(|e| err(&e))?;
        // who took what: one line per (robot, task) pair
        for (i, (robot, tasks)) in scn
            .robots
            .iter()
            .zip(&panel.allocation.per_robot)
            .enumerate()
        {
            let colour = Palette99::pick(i).mix(0.7);
            let lines = tasks.iter().filter_map(|&j| {
                let t = scn.tasks.get(usize::from(j))?;
                Some(PathElement::new(
                    vec![
                        (f64::from(robot.x), f64::from(robot.y)),
                        (f64::from(t.x), f64::from(t.y)),
                    ],
                    colour.stroke_width(1),
                ))
            });
            chart.draw_series(lines).map_err(|e| err(&e))?;
        }
        let tasks = scn.tasks.iter().zip(&takers).map(|(t, &k)| {
            let style = match k {
                0 => RGBColor(170, 170, 170).mix(0.8).filled(),
                1 => RGBColor(40, 160, 70).mix(0.85).filled(),
                _ => RGBColor(220, 30, 30).filled(),
            };
            Circle::new((f64::from(t.x), f64::from(t.y)), radius(t.reward), style)
        });
        chart.draw_series(tasks).map_err(|e| err(&e))?;
        let robots = scn.robots.iter().enumerate().map(|(i, r)| {
            TriangleMarker::new(
                (f64::from(r.x), f64::from(r.y)),
                7,
                Palette99::pick(i).filled(),
            )
        });
        chart.draw_series(robots).map_err(|e| err(&e))?;
    }
    let legend = "▲ robot   ● task (radius ∝ reward): grey untaken, green taken once, red taken by ≥ 2 robots   — robot → task it took";
    foot.draw(&Text::new(
        legend,
        (10, 4),
        ("sans-serif", 13).into_font().color(&BLACK),
    ))
    .map_err(|e| err(&e))?;
    full.present().map_err(|e| err(&e))?;
    out.commit().map_err(|e| err(&e))?;
    Ok(metrics)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};
    use serde_json::json;

    /// Checks that `svg` is well-formed XML as far as elements go (every start tag closed in
    /// order, one root `<svg>`), and returns the number of elements per tag name.
    fn check_svg(svg: &str) -> std::collections::HashMap<String, usize> {
        let mut counts = std::collections::HashMap::new();
        let mut stack: Vec<String> = Vec::new();
        let mut roots = 0;
        let mut rest = svg;
        while let Some(start) = rest.find('<') {
            let after = &rest[start + 1..];
            let end = after.find('>').expect("unterminated tag");
            let tag = &after[..end];
            rest = &after[end + 1..];
            if tag.starts_with('?') || tag.starts_with('!') {
                continue;
            }
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(
                    stack.pop().as_deref(),
                    Some(name.trim()),
                    "mismatched </{name}>"
                );
                continue;
            }
            let name = tag
                .split(|c: char| c.is_whitespace() || c == '/')
                .next()
                .expect("tag name")
                .to_string();
            if stack.is_empty() {
                roots += 1;
                assert_eq!(name, "svg", "root element");
            }
            *counts.entry(name.clone()).or_insert(0) += 1;
            if !tag.ends_with('/') {
                stack.push(name);
            }
        }
        assert!(stack.is_empty(), "unclosed elements: {stack:?}");
        assert_eq!(roots, 1);
        counts
    }

    /// The text content of every `<text>` element.
    fn texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| {
                let body = &t[t.find('>')? + 1..];
                Some(body[..body.find("</text>")?].trim().to_string())
            })
            .collect()
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("formica-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join(name)
    }

    #[test]
    fn ratio_panel_pairs_and_counts() {
        let eval = json!({
            "formica": {"objective": [2.0, 1.0, 0.5, null, 3.0]},
            "amf": {"objective": [1.0, 1.0, 1.0, 2.0, 0.0]},
        });
        let p = RatioPanel::from_json(&eval, "formica", "amf", "F / A").expect("pairs");
        // scenario 3 has no formica value, scenario 4 a zero reference
        assert_eq!(p.ratios, vec![2.0, 1.0, 0.5]);
        // compare pairs 4 scenarios (zero reference included): wins at 0 and 4, a tie at 1
        assert_eq!((p.wins, p.ties), (2, 1));
        let s = p.summary();
        assert!((s.mean - 3.5 / 3.0).abs() < 1e-12);
        assert!(p.title().starts_with("F / A: 1.167 ± "), "{}", p.title());
        assert!(matches!(
            RatioPanel::from_json(&eval, "formica", "milp", "x"),
            Err(PlotError::MissingMethod(m)) if m == "milp"
        ));
        let none = json!({"a": {"objective": [null]}, "b": {"objective": [1.0]}});
        assert!(matches!(
            RatioPanel::from_json(&none, "a", "b", "x"),
            Err(PlotError::NoPairs { .. })
        ));
    }

    #[test]
    fn histogram_bins_cover_every_ratio_and_one() {
        let xs = [0.9, 1.1, 1.2, 1.2, 1.5];
        let (lo, hi, counts) = bins(&xs);
        assert!(lo < 0.9 && hi > 1.5);
        assert_eq!(counts.iter().sum::<usize>(), xs.len());
        let (lo, hi, counts) = bins(&[1.3; 4]);
        assert!(lo < 1.0 && hi > 1.3, "range always holds 1");
        assert_eq!(counts.iter().sum::<usize>(), 4);
    }

    #[test]
    fn ratio_histograms_write_valid_svg() {
        let eval = json!({
            "formica": {"objective": [2.0, 1.1, 0.9, 1.3, 1.25, 1.05]},
            "amf": {"objective": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]},
            "greedy": {"objective": [1.9, 1.0, 1.0, 1.2, 1.25, 1.0]},
        });
        let panels = [
            RatioPanel::from_json(&eval, "formica", "amf", "FORMICA / AMF").expect("amf"),
            RatioPanel::from_json(&eval, "formica", "greedy", "FORMICA / greedy").expect("g"),
        ];
        let path = tmp("ratios.svg");
        ratio_histograms(&path, "small", &panels).expect("drawn");
        let svg = std::fs::read_to_string(&path).expect("written");
        let counts = check_svg(&svg);
        // background + at least one bar per panel
        assert!(counts.get("rect").copied().unwrap_or(0) >= 3, "{counts:?}");
        assert!(svg.contains("FORMICA / AMF: 1.267 ± "), "title with mean");
        assert!(svg.contains("wins 83%"), "5 of 6 wins against AMF");
        assert!(svg.contains("ties 17%"), "1 of 6 ties against greedy");
        assert!(
            svg.contains("FORMICA beats AMF in 5 of 6 scenarios, loses in 1"),
            "the headline says what to see"
        );
        assert!(matches!(
            ratio_histograms(&path, "x", &[]),
            Err(PlotError::Empty)
        ));
        let bad = Path::new("/nonexistent-dir/x.svg");
        assert!(matches!(
            ratio_histograms(bad, "x", &panels),
            Err(PlotError::Draw { .. })
        ));
    }

    #[test]
    fn histogram_y_ticks_are_whole_counts() {
        // 200 scenarios, most of them in a few bins: counts in the tens
        let num: Vec<f64> = (0..200).map(|i| 1.0 + f64::from(i % 7) * 0.01).collect();
        let eval = json!({"a": {"objective": num}, "b": {"objective": vec![1.0; 200]}});
        let panel = RatioPanel::from_json(&eval, "a", "b", "A / B").expect("pairs");
        let path = tmp("counts.svg");
        ratio_histograms(&path, "counts", &[panel]).expect("drawn");
        let svg = std::fs::read_to_string(&path).expect("written");
        check_svg(&svg);
        let numbers: Vec<String> = texts(&svg)
            .into_iter()
            .filter(|t| !t.is_empty() && t.chars().all(|c| c.is_ascii_digit() || c == '.'))
            .collect();
        let whole: Vec<&String> = numbers.iter().filter(|t| !t.contains('.')).collect();
        assert!(whole.len() >= 3, "integer y ticks: {numbers:?}");
        assert!(
            numbers.iter().all(|t| !t.ends_with(".0")),
            "no `.0` tick labels: {numbers:?}"
        );
        // x ticks: ratios with two decimals
        assert!(
            numbers.iter().any(|t| t.len() == 4 && t.contains('.')),
            "{numbers:?}"
        );
        assert!(svg.contains("A beats B in "), "verdict");
    }

    #[test]
    fn allocation_map_draws_every_robot_task_and_pair() {
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 1, 0);
        let policy = crate::methods::policy_by_name("greedy", &Default::default()).expect("g");
        let (greedy, _) = policy.allocate(&scn).expect("allocates");
        // a hand-made allocation with a known duplicate: robots 0 and 1 both take task 0
        let mut dup = Allocation {
            per_robot: vec![Vec::new(); scn.robots.len()],
        };
        dup.per_robot[0].push(0);
        dup.per_robot[1].push(0);
        let bids = scn.bid_matrix();
        let t = scn.tasks.len();
        assert!(
            bids[0] <= 0.5 && bids[t] <= 0.5,
            "single tasks fit a capacity"
        );
        let path = tmp("map.svg");
        let m = allocation_map(
            &path,
            &scn,
            "scenario 0",
            &[
                MapPanel {
                    label: "greedy",
                    allocation: &greedy,
                },
                MapPanel {
                    label: "dup",
                    allocation: &dup,
                },
            ],
        )
        .expect("drawn");
        assert_eq!(m[1].conflicts, 1);
        assert_eq!(m[1].covered, 1);
        let svg = std::fs::read_to_string(&path).expect("written");
        let counts = check_svg(&svg);
        assert_eq!(counts.get("circle").copied(), Some(2 * scn.tasks.len()));
        assert_eq!(counts.get("polygon").copied(), Some(2 * scn.robots.len()));
        let pairs: usize = greedy.per_robot.iter().map(Vec::len).sum::<usize>() + 2;
        assert!(pairs > 2, "greedy takes tasks");
        assert!(
            counts.get("polyline").copied().unwrap_or(0) >= pairs,
            "{counts:?}"
        );
        assert!(
            svg.contains("dup: objective") && svg.contains("1 conflict\n"),
            "caption"
        );
        assert!(
            svg.contains("rgb(220,30,30)") || svg.contains("#DC1E1E"),
            "red duplicate"
        );
        let verdict = format!(
            "greedy scores highest ({:.3}); tasks taken twice (red): ",
            m[0].objective
        );
        assert!(
            svg.contains(&verdict),
            "the heading's second line: {verdict}"
        );
        assert!(svg.contains(" dup 1"), "and where the conflict is");

        let mut bad = greedy.clone();
        bad.per_robot[0].push(u16::MAX);
        assert!(matches!(
            allocation_map(
                &path,
                &scn,
                "x",
                &[MapPanel {
                    label: "bad",
                    allocation: &bad
                }]
            ),
            Err(PlotError::Allocation { .. })
        ));
        assert!(matches!(
            allocation_map(&path, &scn, "x", &[]),
            Err(PlotError::Empty)
        ));
    }
}
