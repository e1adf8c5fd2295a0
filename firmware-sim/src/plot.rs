//! Fault curves as SVG (plotters): the objective under a fault relative to the fault-free run
//! of the same scenarios, int8 swarm (and float model where it was run), over the fault's size.

use crate::sim::FaultPoint;
use plotters::prelude::*;
use std::path::Path;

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
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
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
