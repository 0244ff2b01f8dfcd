//! `host-cli validate --plot`: measured against predicted, one panel per channel (as the
//! thesis' Fig. 4.2-4.7), drawn with plotters into a PNG with a bundled font.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use kraken_identify::validate::ValidationReport;
use plotters::prelude::*;

/// DejaVu Sans (Bitstream Vera licence, `assets/DejaVuSans.LICENSE`): no system font needed.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Draw `report` into `path` (PNG), 1600 px wide, one row of panels per pair of channels.
///
/// # Errors
/// The font cannot be registered, nothing to draw, or the file cannot be written.
pub(crate) fn plot(report: &ValidationReport, path: &Path) -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the bundled font does not load"))?;
    let channels = report.channels.len();
    if channels == 0 || report.t.is_empty() {
        return Err(anyhow!("nothing to plot"));
    }
    let rows = channels.div_ceil(2) as u32;
    let root = BitMapBackend::new(path, (1600, 300 * rows)).into_drawing_area();
    let draw = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let panels = root.split_evenly((rows as usize, 2));
    let (t0, t1) = (report.t[0], *report.t.last().expect("not empty"));
    for (k, (c, area)) in report.channels.iter().zip(&panels).enumerate() {
        let (m, p) = (&report.measured[k], &report.predicted[k]);
        let lo = m.iter().chain(p).copied().fold(f64::INFINITY, f64::min);
        let hi = m.iter().chain(p).copied().fold(f64::NEG_INFINITY, f64::max);
        let pad = 0.05 * (hi - lo).max(1e-9);
        let unit = if c.name.starts_with('F') { "N" } else { "N·m" };
        let caption =
            format!("{} [{unit}]: rms error {:.4} ({:.2} % of spread)", c.name, c.rms, 100.0 * c.ratio);
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1.max(t0 + 1e-9), (lo - pad)..(hi + pad))
            .map_err(|e| draw(&e))?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| draw(&e))?;
        let series = |v: &[f64]| report.t.iter().copied().zip(v.iter().copied()).collect::<Vec<_>>();
        chart
            .draw_series(LineSeries::new(series(m), BLUE.stroke_width(2)))
            .map_err(|e| draw(&e))?
            .label("measured (filtered)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .draw_series(LineSeries::new(series(p), RED))
            .map_err(|e| draw(&e))?
            .label("predicted")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| draw(&e))?;
    }
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
