//! Fig. 4.19-4.22: the bell move into a spring-like obstacle under joint admittance.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Result, anyhow};
use kraken_control::trajectory::Bell;
use kraken_telemetry::TelemetrySample;

use super::analysis::{bell_top, mean, secs, thin};
use super::contact::{Wall, series_equilibrium};
use super::page::{Page, Section, fill};
use super::runner::{Run, Runner, float};
use crate::plot::{Line, Panel, figure};

/// Fig. 4.19-4.22: the bell move into a spring-like obstacle under joint admittance.
pub(super) fn obstacle(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let mut pairs = vec![(1.0, 0.1), (3.0, 0.1), (1.0, 0.5), (3.0, 0.5)];
    if runner.quick {
        pairs.truncate(1);
    }
    let mut table = String::from(
        "| K, M | contact torque (plateau) | predicted | q1 at the plateau | predicted |\n|---|---|---|---|---|\n",
    );
    let (mut pos, mut tau) = (Vec::new(), Vec::new());
    let mut worst = 0.0f64;
    for (k_idx, (k, m)) in pairs.iter().enumerate() {
        let label = format!("K={k} M={m}");
        let overrides = [("controller.stiffness", float(*k)), ("controller.mass", float(*m))];
        let r = runner.run("obstacle_bell.toml", &format!("obstacle_k{k}_m{m}"), &label, &overrides)?;
        let c = Contact::of(&r, *k)?;
        worst = worst.max((c.measured_tau / c.ptau - 1.0).abs());
        let _ = writeln!(
            table,
            "| {label} | {:.4} N·m | {:.4} N·m | {:.4} rad | {:.4} rad |",
            c.measured_tau, c.ptau, c.measured_q, c.pq
        );
        c.lines(k_idx, *k, &label, &mut pos, &mut tau);
    }
    let obs_key = format!(
        "contact torque within {:.1} % of the admittance and obstacle springs in series",
        100.0 * worst
    );
    let name = "obstacle.png";
    figure(
        &out.join(name),
        "The bell move into a spring-like obstacle under joint admittance",
        &[
            Panel::over_time("joint 1", "q1 [rad]", pos),
            Panel::over_time(
                "contact torque about joint 1 (estimated from the base sensor)",
                "tau_ext [N·m]",
                tau,
            ),
        ],
        1,
    )?;
    page.sections.push(Section {
        title: "Trajectory with an obstacle (Fig. 4.19-4.22)".into(),
        figure: name.into(),
        thesis: fill(include_str!("text/obstacle_thesis.md"), &[]),
        body: fill(include_str!("text/obstacle.md"), &[("table", &table)]),
        key: obs_key,
        thesis_key: "overshoot into the obstacle shown, no prediction".into(),
    });
    Ok(())
}

/// A run against the obstacle: the contact on the bell's top, measured and predicted.
struct Contact<'a> {
    s: &'a [TelemetrySample],
    t0: f64,
    /// Time (s) from the mode's start.
    t: Vec<f64>,
    wall: Wall,
    /// Joint 1 at the start and the bell's top (its reference on the plateau), joint 2.
    q0: f64,
    q_ref: f64,
    q2: f64,
    /// The contact torque (N·m) and joint 1 (rad) on the plateau.
    measured_tau: f64,
    measured_q: f64,
    /// The same, as the admittance spring and the obstacle in series predict them.
    ptau: f64,
    pq: f64,
}

impl<'a> Contact<'a> {
    /// The contact of the run `r` at the stiffness `k` (N·m/rad).
    fn of(r: &'a Run, k: f64) -> Result<Self> {
        let (s, t0) = r.running(0)?;
        let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
        let q0 = s[0].q_cmd[0];
        let plateau: Vec<usize> = bell_top(&t).collect();
        let wall = Wall::of(&r.config)?;
        let q_ref = q0 + core::f64::consts::FRAC_PI_2;
        let q2 = s[0].q[1];
        let measured_tau = mean(plateau.iter().map(|&i| s[i].wrench_ext[5]));
        let measured_q = mean(plateau.iter().map(|&i| s[i].q[0]));
        let (pq, ptau) = series_equilibrium(q_ref, q2, |q| k * (q_ref - q), &wall, 0.0)
            .ok_or_else(|| anyhow!("the obstacle does not meet the bell's reference"))?;
        Ok(Self { s, t0, t, wall, q0, q_ref, q2, measured_tau, measured_q, ptau, pq })
    }

    /// The `k_idx`-th run's lines on the panels of joint 1 (`pos`) and the torque (`tau`),
    /// the bell and the obstacle's surface with the first, the prediction once per K.
    fn lines(&self, k_idx: usize, k: f64, label: &str, pos: &mut Vec<Line>, tau: &mut Vec<Line>) {
        let s = self.s;
        let pts = |v: Vec<f64>| thin(self.t.iter().copied().zip(v).collect(), 3000);
        if k_idx == 0 {
            pos.push(Line::reference(
                "bell reference",
                pts(s.iter().map(|x| bell(self.q0, x, self.t0)).collect()),
            ));
        }
        pos.push(Line::run(k_idx, label, pts(s.iter().map(|x| x.q[0]).collect())));
        tau.push(Line::run(
            k_idx,
            format!("{label}: estimated"),
            pts(s.iter().map(|x| x.wrench_ext[5]).collect()),
        ));
        if !tau.iter().any(|l: &Line| l.label == format!("K={k}: spring in series")) {
            tau.push(Line::reference(
                format!("K={k}: spring in series"),
                vec![(13.0, self.ptau), (17.0, self.ptau)],
            ));
        }
        if k_idx == 0 {
            let surface = self.wall.contact(self.q0, self.q_ref, self.q2);
            pos.push(Line::reference("the obstacle's surface", vec![(11.0, surface), (19.0, surface)]));
        }
    }
}

/// The thesis' bell (eq. 4.2, [`Bell::thesis`]) on joint 1 from `q0` at the time of `x`
/// since `t0`.
fn bell(q0: f64, x: &TelemetrySample, t0: f64) -> f64 {
    Bell::<2>::thesis([q0, 0.0]).at(secs(x) - t0).q[0]
}
