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
        // A channel the run leaves still (its spread no more than the error): no ratio.
        let caption = if c.spread > 2.0 * c.rms {
            format!("{} [{unit}]: rms error {:.4} ({:.2} % of spread)", c.name, c.rms, 100.0 * c.ratio)
        } else {
            format!("{} [{unit}]: rms error {:.4} (the channel is still)", c.name, c.rms)
        };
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

/// One curve of a [`Panel`]: `(x, y)` points, a legend label and a colour.
#[derive(Clone, Debug)]
pub(crate) struct Line {
    /// Legend label.
    pub label: String,
    /// Colour (one of [`PALETTE`], or black for a reference).
    pub color: RGBColor,
    /// Width in pixels (2 for a measurement, 1 for a reference).
    pub width: u32,
    /// The points, x rising.
    pub points: Vec<(f64, f64)>,
}

/// Distinguishable colours for overlaid runs.
pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

impl Line {
    /// A measured curve in the `k`-th colour of the palette.
    pub(crate) fn run(k: usize, label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), color: PALETTE[k % PALETTE.len()], width: 2, points }
    }

    /// A thin black reference (a prediction, a set value).
    pub(crate) fn reference(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), color: BLACK, width: 1, points }
    }
}

/// One chart: a title, labelled axes with units, and its curves.
#[derive(Clone, Debug, Default)]
pub(crate) struct Panel {
    /// Caption.
    pub title: String,
    /// x axis label, with its unit.
    pub x_label: String,
    /// y axis label, with its unit.
    pub y_label: String,
    /// The curves.
    pub lines: Vec<Line>,
}

impl Panel {
    /// A panel titled `title` with these axis labels (units in brackets).
    pub(crate) fn new(title: &str, x_label: &str, y_label: &str, lines: Vec<Line>) -> Self {
        Self { title: title.to_owned(), x_label: x_label.to_owned(), y_label: y_label.to_owned(), lines }
    }

    /// A panel over time in seconds.
    pub(crate) fn over_time(title: &str, y_label: &str, lines: Vec<Line>) -> Self {
        Self::new(title, "t [s]", y_label, lines)
    }
}

/// Draw `panels` into the PNG `path` in a grid of `columns`, 800 x 360 px per panel, under
/// `title`; each panel's ranges fit its curves.
///
/// # Errors
/// The font cannot be registered, a panel has no points, or the file cannot be written.
pub(crate) fn figure(path: &Path, title: &str, panels: &[Panel], columns: usize) -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the bundled font does not load"))?;
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns);
    let size = (800 * columns as u32, 360 * rows as u32 + 40);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let draw = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(|e| draw(&e))?;
    for (panel, area) in panels.iter().zip(root.split_evenly((rows, columns)).iter()) {
        let finite =
            || panel.lines.iter().flat_map(|l| &l.points).filter(|(x, y)| x.is_finite() && y.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in finite() {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        if !x0.is_finite() {
            return Err(anyhow!("{}: panel {:?} has nothing to draw", path.display(), panel.title));
        }
        let pad = 0.06 * (y1 - y0).max(1e-9);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
            .map_err(|e| draw(&e))?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| draw(&e))?;
        // The measurements first, the thin references over them.
        let mut lines: Vec<&Line> = panel.lines.iter().collect();
        lines.sort_by_key(|l| std::cmp::Reverse(l.width));
        for line in lines {
            let style = line.color.stroke_width(line.width);
            let color = line.color;
            chart
                .draw_series(LineSeries::new(
                    line.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()),
                    style,
                ))
                .map_err(|e| draw(&e))?
                .label(&line.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| draw(&e))?;
    }
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
