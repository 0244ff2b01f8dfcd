//! The JR3 filter stages F0-F6 in the loop (thesis future work): step, free motion, stability.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use kraken_dynamics::Vec3;
use kraken_hal::FilterStage;
use kraken_telemetry::TelemetrySample;

use super::analysis::{end_of_hold, mean, oscillation, rms, secs, step_metrics, thin};
use super::config::push_of;
use super::page::{Page, Section, fill};
use super::runner::{Runner, float};
use crate::plot::{Line, Panel, figure};

/// The JR3 filter stage study (thesis future work): for each stage F0-F6, the joint
/// admittance step (K = 3, M = 0.5), the estimated force in free motion with and without
/// the delay-consistent estimate, and the smallest virtual mass that stays stable at K = 3.
pub(super) fn filter_study(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let stages: Vec<usize> = if runner.quick { vec![2] } else { (0..7).collect() };
    let mut table = String::from(
        "| stage | cut-off | step overshoot | 2 % settling | free-motion force rms | rms, delay-consistent | peak | peak, delay-consistent | smallest stable M at K = 3 |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    let mut plots = Plots::default();
    let (mut gains, mut masses) = (Vec::new(), Vec::new());
    for (i, &k) in stages.iter().enumerate() {
        let stage = FilterStage::ALL[k].name();
        let filter = ("sensor.filter", toml::Value::String(stage.to_owned()));
        let (overshoot, settle, step_line) = step(runner, i, stage, &filter)?;
        plots.steps.push(step_line);
        let free = free_motion(runner, stage, &filter)?;
        gains.push(format!("{stage} {:.1}x", free[0].0 / free[1].0));
        plots.plain.push((k as f64, free[0].0.log10()));
        plots.matched.push((k as f64, free[1].0.log10()));
        let m_min = lightest_stable(runner, stage)?;
        masses.push(format!("{stage} {m_min}"));
        if let Lightest::At(m) = m_min {
            plots.lightest.push((k as f64, m.log10()));
        }
        let _ = writeln!(
            table,
            "| {stage} | {} | {:.1} % | {:.2} s | {:.4} N | {:.4} N | {:.3} N | {:.3} N | {m_min} kg·m² |",
            cutoff(FilterStage::ALL[k]),
            100.0 * overshoot,
            settle,
            free[0].0,
            free[1].0,
            free[0].1,
            free[1].1,
        );
    }
    let filter_key = format!(
        "free-motion force rms, model as it is / delay-consistent: {}; lightest stable M in contact (kg·m²): {}",
        gains.join(", "),
        masses.join(", ")
    );
    let name = "filter_study.png";
    plots.draw(&out.join(name))?;
    page.sections.push(Section {
        title: "The JR3 filter stage (thesis future work)".into(),
        figure: name.into(),
        thesis: fill(include_str!("text/filter_study_thesis.md"), &[]),
        body: fill(include_str!("text/filter_study.md"), &[("table", &table)]),
        key: filter_key,
        thesis_key: "future work".into(),
    });
    Ok(())
}

/// The joint admittance step through `stage` (the `i`-th drawn; `filter` its override):
/// overshoot (share), 2 % settling time (s), and its line.
fn step(
    runner: &mut Runner,
    i: usize,
    stage: &str,
    filter: &(&str, toml::Value),
) -> Result<(f64, f64, Line)> {
    let r = runner.run(
        "joint_admittance.toml",
        &format!("filter_{stage}"),
        stage,
        std::slice::from_ref(filter),
    )?;
    let (t_push, hold, _) = push_of(&r.config)?;
    let (s, t0) = r.running(0)?;
    let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
    let q_ref = s[0].q_cmd[0];
    let dq: Vec<f64> = s.iter().map(|x| x.q[0] - q_ref).collect();
    let settled = mean(end_of_hold(&t, t_push, hold).map(|j| dq[j]));
    let (overshoot, settle) = step_metrics(&t, &dq, t_push, t_push + hold, settled);
    let line = Line::run(i, stage, thin(t.iter().copied().zip(dq.iter().copied()).collect(), 3000));
    Ok((overshoot, settle, line))
}

/// Free motion through `stage`: the bell move with nothing touching the arm, the estimate
/// all error. The estimated force's rms and peak (N), the model's wrench subtracted as it
/// is and delay-consistent.
fn free_motion(runner: &mut Runner, stage: &str, filter: &(&str, toml::Value)) -> Result<[(f64, f64); 2]> {
    let mut free = [(0.0, 0.0); 2];
    for (m, on) in [false, true].into_iter().enumerate() {
        let name = format!("free_{stage}{}", if on { "_dc" } else { "" });
        let r = runner.run(
            "free_motion.toml",
            &name,
            stage,
            &[
                filter.clone(),
                ("sensor.delay_consistent", toml::Value::String(if on { "on" } else { "off" }.to_owned())),
            ],
        )?;
        let (s, _) = r.running(0)?;
        let norm = |x: &TelemetrySample| Vec3::from(x.tool_force).norm();
        free[m] = (rms(s.iter().map(norm)), s.iter().map(norm).fold(0.0, f64::max));
    }
    Ok(free)
}

/// The figure's panels as they fill: the steps, and per stage (k, log10) the free-motion
/// force rms as it is (`plain`) and delay-consistent (`matched`), and the lightest stable
/// mass found by bisection.
#[derive(Default)]
struct Plots {
    steps: Vec<Line>,
    plain: Vec<(f64, f64)>,
    matched: Vec<(f64, f64)>,
    lightest: Vec<(f64, f64)>,
}

impl Plots {
    /// The figure, at `path`.
    fn draw(self, path: &Path) -> Result<()> {
        figure(
            path,
            "JR3 filter stages F0-F6 in the loop",
            &[
                Panel::over_time("joint admittance step, K=3 M=0.5", "q1 - q_ref [rad]", self.steps),
                Panel::new(
                    "free motion (the bell move): estimated force rms",
                    "stage k (Fk)",
                    "log10 of |F| rms [N]",
                    vec![
                        Line::run(0, "model subtracted as it is", self.plain),
                        Line::run(1, "delay-consistent", self.matched),
                    ],
                ),
                Panel::new(
                    "smallest virtual mass stable at K = 3",
                    "stage k (Fk)",
                    "log10 of M [kg·m²]",
                    vec![Line::run(2, "bisection on kraken-ctl runs", self.lightest)],
                ),
            ],
            1,
        )
    }
}

/// The lightest stable virtual mass of a stage (kg·m²).
#[derive(Clone, Copy, Debug)]
enum Lightest {
    /// Even the configuration's floor is stable.
    Floor(f64),
    /// Found by bisection.
    At(f64),
    /// Not even the heaviest tried is.
    Above(f64),
}

impl std::fmt::Display for Lightest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Floor(m) => write!(f, "<= {m:.3}"),
            Self::At(m) => write!(f, "{m:.3}"),
            Self::Above(m) => write!(f, "unstable at {m:.3}"),
        }
    }
}

/// A stage's cut-off as the table shows it.
fn cutoff(stage: FilterStage) -> String {
    match stage {
        FilterStage::F0 => "8 kHz (raw)".to_owned(),
        s => format!("{:.2} Hz", s.cutoff_hz()),
    }
}

/// The smallest `controller.mass` (kg·m²) for which the bell move into the stiff obstacle
/// of `contact_stability.toml` under joint admittance at K = 3 through `stage` is stable
/// (no fault, and no oscillation over the bell's top: joint 1 within 20 mrad of its
/// least-squares parabola over 15.5-17.5 s), by bisection on a log scale in [0.01, 50].
fn lightest_stable(runner: &mut Runner, stage: &str) -> Result<Lightest> {
    let stable = |runner: &mut Runner, m: f64| -> Result<bool> {
        let overrides = [
            ("sensor.filter", toml::Value::String(stage.to_owned())),
            ("controller.stiffness", float(3.0)),
            ("controller.mass", float(m)),
        ];
        let r = runner.run("contact_stability.toml", &format!("mass_{stage}_{m:.4}"), stage, &overrides)?;
        if r.samples.iter().any(|x| x.faults != 0) {
            return Ok(false);
        }
        let Ok((s, t0)) = r.running(0) else { return Ok(false) };
        // Over the bell's flat top, joint 1 less its slow drift (a heavy arm that bounced
        // off the obstacle comes back slowly): what is left is oscillation.
        let top: Vec<(f64, f64)> =
            s.iter().map(|x| (secs(x) - t0, x.q[0])).filter(|(t, _)| (15.5..17.5).contains(t)).collect();
        Ok(top.len() > 10 && oscillation(&top) < 0.02)
    };
    let (mut lo, mut hi) = (0.01f64, 50.0f64);
    if stable(runner, lo)? {
        return Ok(Lightest::Floor(lo));
    }
    if !stable(runner, hi)? {
        return Ok(Lightest::Above(hi));
    }
    let iterations = if runner.quick { 1 } else { 8 };
    for _ in 0..iterations {
        let mid = (lo * hi).sqrt();
        if stable(runner, mid)? { hi = mid } else { lo = mid }
    }
    Ok(Lightest::At(hi))
}
