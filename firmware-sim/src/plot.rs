//! Fault curves as SVG (plotters): the objective under a fault relative to the fault-free run
//! of the same scenarios, int8 swarm (and float model where it was run), over the fault's size.
//! Under the caller's title a second line says what to see ([`fault_verdict`]: how much of
//! the fault-free objective the swarm keeps at the worst point); no minor grid, and tick
//! labels without trailing zeros (`4`, not `4.0`).

use crate::sim::FaultPoint;
use plotters::prelude::*;
use std::path::Path;

/// What a reader should see in a fault curve: the share of the fault-free objective the int8
/// swarm keeps at its worst point, and how far the float model is from it there.
pub fn fault_verdict(x_desc: &str, points: &[FaultPoint]) -> String {
    let worst = points
        .iter()
        .min_by(|a, b| a.objective_quant_ratio.total_cmp(&b.objective_quant_ratio));
    let Some(w) = worst else {
        return "no fault sizes run".to_string();
    };
    let float = match w.objective_float_ratio {
        Some(f) => format!("; float model {}", tidy(f)),
        None => String::new(),
    };
    format!(
        "the int8 swarm keeps {:.0}% of the fault-free objective at worst ({x_desc} {}){float}",
        100.0 * w.objective_quant_ratio,
        tidy(w.size)
    )
}

/// A tick or value label without trailing zeros: `4`, `0.5`, `0.857`.
fn tidy(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// Writes one curve to `path`.
///
/// # Errors
/// The drawing backend's error, as text.
pub fn fault_svg(
    path: &Path,
    title: &str,
    x_desc: &str,
    points: &[FaultPoint],
) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let out = formica_host::atomic::Pending::new(path);
    let tmp = out.path().to_path_buf();
    let root = SVGBackend::new(&tmp, (640, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 18))
        .map_err(|e| err(&e))?
        .titled(&fault_verdict(x_desc, points), ("sans-serif", 14))
        .map_err(|e| err(&e))?;
    let xs: Vec<f64> = points.iter().map(|p| p.size).collect();
    let (x0, x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let (x0, x1) = if x0.is_finite() && x1 > x0 {
        (x0, x1)
    } else {
        (x0.min(0.0), x0.max(0.0) + 1.0)
    };
    let ys = points
        .iter()
        .flat_map(|p| std::iter::once(p.objective_quant_ratio).chain(p.objective_float_ratio));
    let (y0, y1) = ys.fold((1.0f64, 1.0f64), |(a, b), y| (a.min(y), b.max(y)));
    let pad = ((y1 - y0) * 0.1).max(0.01);
    let mut chart = ChartBuilder::on(&root)
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&|v| tidy(*v))
        .y_label_formatter(&|v| tidy(*v))
        .x_desc(x_desc)
        .y_desc("objective / fault-free objective")
        .draw()
        .map_err(|e| err(&e))?;
    let quant: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.size, p.objective_quant_ratio))
        .collect();
    chart
        .draw_series(LineSeries::new(quant.clone(), BLUE.stroke_width(2)))
        .map_err(|e| err(&e))?
        .label("int8 swarm")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE));
    chart
        .draw_series(quant.iter().map(|&p| Circle::new(p, 3, BLUE.filled())))
        .map_err(|e| err(&e))?;
    let float: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|p| p.objective_float_ratio.map(|y| (p.size, y)))
        .collect();
    if !float.is_empty() {
        chart
            .draw_series(LineSeries::new(float, RED.stroke_width(1)))
            .map_err(|e| err(&e))?
            .label("float model")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    out.commit().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(size: f64, q: f64, f: Option<f64>) -> FaultPoint {
        FaultPoint {
            size,
            objective_quant_ratio: q,
            objective_float_ratio: f,
            objective_quant_mean: q,
            over_capacity_share: 0.0,
            dropped_task_share: 0.0,
        }
    }

    #[test]
    fn labels_have_no_trailing_zeros() {
        assert_eq!(tidy(4.0), "4");
        assert_eq!(tidy(0.5), "0.5");
        assert_eq!(tidy(0.8571), "0.857");
        assert_eq!(tidy(-0.0001), "0");
    }

    #[test]
    fn curve_says_what_to_see_and_renders() {
        let pts = [
            point(0.0, 1.0, Some(1.0)),
            point(0.1, 0.9, Some(0.91)),
            point(0.5, 0.557, Some(0.56)),
        ];
        let v = fault_verdict("dropout", &pts);
        assert!(v.starts_with("the int8 swarm keeps 56% "), "{v}");
        assert!(v.contains("(dropout 0.5); float model 0.56"), "{v}");
        let dir = std::env::temp_dir().join(format!("formica-fault-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("dropout.svg");
        fault_svg(&path, "small: dropout", "dropout", &pts).expect("drawn");
        let svg = std::fs::read_to_string(&path).expect("written");
        assert!(svg.starts_with("<svg") || svg.contains("<svg"), "an SVG");
        assert!(
            svg.contains("the int8 swarm keeps 56%"),
            "the second title line"
        );
        assert!(
            !svg.contains(">0.50<") && !svg.contains(">1.0<"),
            "tidy ticks"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
