//! Fig. 4.8-4.10: PD tracking of the thesis' Fourier trajectory, Kp 1500 against 500.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use kraken_telemetry::TelemetrySample;

use super::analysis::{rms, secs, thin};
use super::page::{Page, Section, fill};
use super::runner::{Run, Runner, float};
use crate::plot::{Line, Panel, figure};

/// The runs: name, label, `controller.kp`, `controller.feedforward`.
const VARIANTS: &[(&str, &str, f64, &str)] = &[
    ("pd_kp1500", "Kp 1500 (thesis)", 1500.0, "none"),
    ("pd_kp500", "Kp 500 (thesis)", 500.0, "none"),
    ("pd_kp1500_ff", "Kp 1500 + model feed-forward", 1500.0, "inverse-dynamics"),
];

/// Fig. 4.8-4.10: PD tracking of the thesis' Fourier trajectory, Kp 1500 vs 500 (Kd 10),
/// and the model's feed-forward.
pub(super) fn pd_tracking(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let variants = if runner.quick { &VARIANTS[..1] } else { VARIANTS };
    let mut runs = Vec::new();
    for (name, label, kp, ff) in variants {
        let overrides = [
            ("controller.kp", float(*kp)),
            ("controller.feedforward", toml::Value::String((*ff).to_owned())),
        ];
        runs.push(runner.run("pd_tracking.toml", name, label, &overrides)?);
    }
    // The Fourier trajectory is the last stretch of running (after the move to its start).
    let mut table = String::from(
        "| run | joint 1 rms error | joint 1 max error | joint 2 rms error | joint 2 max error |\n|---|---|---|---|---|\n",
    );
    let mut plots = Plots::default();
    let mut pd_key = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let (s, t0) = r.running(-1)?;
        if k == 0 {
            plots.reference(s, t0);
        }
        plots.add(k, &r.label, s, t0);
        pd_key.push(format!("{}: {:.2} mrad rms", r.label, 1e3 * rms(errors(s, 0))));
        row(&mut table, r, s);
    }
    let name = "pd_tracking.png";
    plots.draw(&out.join(name))?;
    page.sections.push(Section {
        title: "PD tracking (Fig. 4.8-4.10)".into(),
        figure: name.into(),
        thesis: fill(include_str!("text/pd_tracking_thesis.md"), &[]),
        body: fill(include_str!("text/pd_tracking.md"), &[("table", &table)]),
        key: pd_key.join(", "),
        thesis_key: "Kp 1500 visibly better than 500 (zoom 5-5.35 s), no error figure".into(),
    });
    Ok(())
}

/// Joint `j`'s tracking errors q_ref - q (rad).
fn errors(s: &[TelemetrySample], j: usize) -> impl Iterator<Item = f64> + '_ {
    s.iter().map(move |x| x.q_cmd[j] - x.q[j])
}

/// The run's row of the table: each joint's rms and largest error.
fn row(table: &mut String, r: &Run, s: &[TelemetrySample]) {
    let max = |j: usize| errors(s, j).map(f64::abs).fold(0.0, f64::max);
    let _ = writeln!(
        table,
        "| {} | {:.2} mrad | {:.2} mrad | {:.2} mrad | {:.2} mrad |",
        r.label,
        1e3 * rms(errors(s, 0)),
        1e3 * max(0),
        1e3 * rms(errors(s, 1)),
        1e3 * max(1)
    );
}

/// The figure's panels as they fill: joint 1 and its reference, the zoom on the reference's
/// highest peak, and both joints' errors.
#[derive(Default)]
struct Plots {
    track: Vec<Line>,
    zoom: Vec<Line>,
    err1: Vec<Line>,
    err2: Vec<Line>,
    /// The centre of the zoom (s).
    peak_t: f64,
}

impl Plots {
    /// The reference, from the first run (its samples `s` from `t0`), and the zoom's centre:
    /// its highest peak away from the ends.
    fn reference(&mut self, s: &[TelemetrySample], t0: f64) {
        let t = |x: &TelemetrySample| secs(x) - t0;
        self.track.push(Line::reference(
            "reference q_ref",
            thin(s.iter().map(|x| (t(x), x.q_cmd[0])).collect(), 4000),
        ));
        let end = s.last().map_or(0.0, t);
        self.peak_t = s
            .iter()
            .filter(|x| t(x) > 2.0 && t(x) < end - 2.0)
            .max_by(|a, b| a.q_cmd[0].total_cmp(&b.q_cmd[0]))
            .map_or(0.0, t);
        let near = s.iter().filter(|x| (t(x) - self.peak_t).abs() <= 0.2);
        self.zoom.push(Line::reference("reference q_ref", near.map(|x| (t(x), x.q_cmd[0])).collect()));
    }

    /// The `k`-th run's lines, its samples `s` from `t0`.
    fn add(&mut self, k: usize, label: &str, s: &[TelemetrySample], t0: f64) {
        let t = |x: &TelemetrySample| secs(x) - t0;
        self.track.push(Line::run(k, label, thin(s.iter().map(|x| (t(x), x.q[0])).collect(), 4000)));
        let near = s.iter().filter(|x| (t(x) - self.peak_t).abs() <= 0.2);
        self.zoom.push(Line::run(k, label, near.map(|x| (t(x), x.q[0])).collect()));
        let error = |j: usize| thin(s.iter().map(|x| (t(x), 1e3 * (x.q_cmd[j] - x.q[j]))).collect(), 4000);
        self.err1.push(Line::run(k, label, error(0)));
        self.err2.push(Line::run(k, label, error(1)));
    }

    /// The figure, at `path`.
    fn draw(self, path: &Path) -> Result<()> {
        figure(
            path,
            "PD tracking of the thesis' Fourier trajectory (joint 1; link 2 horizontal)",
            &[
                Panel::over_time("joint 1: reference and measured", "q1 [rad]", self.track),
                Panel::over_time("zoom on the highest peak", "q1 [rad]", self.zoom),
                Panel::over_time("joint 1 error q_ref - q", "e1 [mrad]", self.err1),
                Panel::over_time("joint 2 error q_ref - q (held horizontal)", "e2 [mrad]", self.err2),
            ],
            2,
        )
    }
}
