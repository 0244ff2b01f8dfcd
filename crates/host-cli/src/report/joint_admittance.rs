//! Fig. 4.11-4.18: joint admittance's response to a push, for K, M and the damping ratio.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use kraken_dynamics::Vec3;

use super::analysis::{end_of_hold, mean, secs, step_metrics, thin};
use super::config::push_of;
use super::contact::torque_z;
use super::page::{Page, Section, fill};
use super::runner::{Run, Runner, float};
use crate::plot::{Line, Panel, figure};

/// One run: its name and label, stiffness K (N·m/rad), virtual mass M (kg·m²), damping
/// ratio xi.
struct Variant {
    name: String,
    label: String,
    k: f64,
    m: f64,
    xi: f64,
}

/// Fig. 4.11-4.18: joint admittance responses to a push for K in {1, 3}, M in {0.1, 0.5},
/// and the damping ratio's effect.
pub(super) fn joint_admittance(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let mut table = String::from(
        "| run | settled q1 - q_ref | tau/K | overshoot | ideal overshoot | 2 % settling |\n|---|---|---|---|---|---|\n",
    );
    let mut plots = Plots::default();
    let (mut worst, mut underdamped) = (0.0f64, None);
    for (k_idx, v) in variants(runner.quick).iter().enumerate() {
        let overrides = [
            ("controller.stiffness", float(v.k)),
            ("controller.mass", float(v.m)),
            ("controller.damping_ratio", float(v.xi)),
        ];
        let r = runner.run("joint_admittance.toml", &v.name, &v.label, &overrides)?;
        let res = Response::of(&r, v)?;
        worst = worst.max((res.settled / (res.tau_hold / v.k) - 1.0).abs());
        if v.xi < 1.0 {
            underdamped = Some((v.xi, res.overshoot, res.ideal_overshoot));
        }
        let _ = writeln!(
            table,
            "| {} | {:.4} rad | {:.4} rad | {:.1} % | {:.1} % | {:.2} s |",
            v.label,
            res.settled,
            res.tau_hold / v.k,
            100.0 * res.overshoot,
            100.0 * res.ideal_overshoot,
            res.settle
        );
        plots.add(k_idx, v, &res);
    }
    let adm_key = format!(
        "settled within {:.1} % of tau/K{}",
        100.0 * worst,
        underdamped.map_or(String::new(), |(xi, o, i)| format!(
            "; xi = {xi} overshoots {:.1} % (the ideal second order {:.1} %)",
            100.0 * o,
            100.0 * i
        ))
    );
    let name = "joint_admittance.png";
    plots.draw(&out.join(name))?;
    page.sections.push(Section {
        title: "Admittance responses (Fig. 4.11-4.18)".into(),
        figure: name.into(),
        thesis: fill(include_str!("text/joint_admittance_thesis.md"), &[]),
        body: fill(include_str!("text/joint_admittance.md"), &[("table", &table)]),
        key: adm_key,
        thesis_key: "K, M effects shown; claims xi >= 0.707 avoids overshoot".into(),
    });
    Ok(())
}

/// The thesis' four (K, M) critically damped, and K=1 M=0.5 at xi = 0.707 (`quick`: the
/// first only).
fn variants(quick: bool) -> Vec<Variant> {
    let mut variants = Vec::new();
    for (k, m) in [(1.0, 0.1), (3.0, 0.1), (1.0, 0.5), (3.0, 0.5)] {
        variants.push(Variant {
            name: format!("adm_k{k}_m{m}"),
            label: format!("K={k} M={m} xi=1"),
            k,
            m,
            xi: 1.0,
        });
    }
    variants.push(Variant {
        name: "adm_k1_m0.5_xi0.707".into(),
        label: "K=1 M=0.5 xi=0.707".into(),
        k: 1.0,
        m: 0.5,
        xi: 0.707,
    });
    if quick {
        variants.truncate(1);
    }
    variants
}

/// A run's response to its push, beside the ideal second order's.
struct Response {
    /// Time (s) from the mode's start.
    t: Vec<f64>,
    /// Joint 1 from its reference (rad).
    dq: Vec<f64>,
    /// The ideal response to the same torque (rad).
    ideal: Vec<f64>,
    /// The torque the push applied about joint 1 (N·m).
    applied: Vec<f64>,
    /// The external torque about joint 1 estimated from the base sensor (N·m).
    estimated: Vec<f64>,
    /// The push's start and hold (s).
    t_push: f64,
    hold: f64,
    /// The applied torque and the displacement at the end of the hold.
    tau_hold: f64,
    settled: f64,
    /// Overshoot (share), 2 % settling time (s), and the ideal's overshoot.
    overshoot: f64,
    settle: f64,
    ideal_overshoot: f64,
}

impl Response {
    /// The response of the run `r` of the variant `v`.
    fn of(r: &Run, v: &Variant) -> Result<Self> {
        let (t_push, hold, f) = push_of(&r.config)?;
        let (s, t0) = r.running(0)?;
        let q_ref = s[0].q_cmd[0];
        let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
        let dq: Vec<f64> = s.iter().map(|x| x.q[0] - q_ref).collect();
        // The torque the push puts on joint 1 at the measured pose, and its settled value.
        let applied: Vec<f64> = (0..s.len())
            .map(|i| push_profile(t[i] - t_push, hold) * torque_z([s[i].q[0], s[i].q[1]], &f))
            .collect();
        let tau_hold = mean(end_of_hold(&t, t_push, hold).map(|i| applied[i]));
        let q_series: Vec<[f64; 2]> = s.iter().map(|x| [x.q[0], x.q[1]]).collect();
        let torque_at = |tt: f64| {
            let i = t.partition_point(|&x| x < tt).min(t.len() - 1);
            push_profile(tt - t_push, hold) * torque_z(q_series[i], &f)
        };
        let ideal = ideal_response(&t, torque_at, v.m, v.k, v.xi);
        let settled = mean(end_of_hold(&t, t_push, hold).map(|i| dq[i]));
        let (overshoot, settle) = step_metrics(&t, &dq, t_push, t_push + hold, settled);
        let (ideal_overshoot, _) = step_metrics(&t, &ideal, t_push, t_push + hold, tau_hold / v.k);
        let estimated = s.iter().map(|x| x.wrench_ext[5]).collect();
        Ok(Self {
            t,
            dq,
            ideal,
            applied,
            estimated,
            t_push,
            hold,
            tau_hold,
            settled,
            overshoot,
            settle,
            ideal_overshoot,
        })
    }

    /// `v` over the run's time, thinned for a figure.
    fn points(&self, v: &[f64]) -> Vec<(f64, f64)> {
        thin(self.t.iter().copied().zip(v.iter().copied()).collect(), 3000)
    }
}

/// The figure's panels as they fill: displacement, torque, and the damping ratio's effect.
#[derive(Default)]
struct Plots {
    disp: Vec<Line>,
    force: Vec<Line>,
    xi_panel: Vec<Line>,
}

impl Plots {
    /// The `k_idx`-th run's lines: the critically damped on the first two panels, K=1
    /// M=0.5 on the third.
    fn add(&mut self, k_idx: usize, v: &Variant, r: &Response) {
        let label = v.label.as_str();
        if v.xi == 1.0 {
            self.disp.push(Line::run(k_idx, label, r.points(&r.dq)));
            self.force.push(Line::run(k_idx, format!("{label}: estimated"), r.points(&r.estimated)));
            if k_idx == 0 {
                self.force.push(Line::reference("applied (the sim's push)", r.points(&r.applied)));
            }
            let tau_k = r.tau_hold / v.k;
            self.disp.push(Line {
                width: 1,
                ..Line::run(
                    k_idx,
                    format!("{label}: tau/K"),
                    vec![(r.t_push + 0.3, tau_k), (r.t_push + r.hold, tau_k)],
                )
            });
        }
        if v.k == 1.0 && v.m == 0.5 {
            let xi = v.xi;
            self.xi_panel.push(Line::run(
                self.xi_panel.len() / 2,
                format!("xi={xi}: measured"),
                r.points(&r.dq),
            ));
            self.xi_panel.push(Line {
                width: 1,
                ..Line::run(
                    self.xi_panel.len() / 2,
                    format!("xi={xi}: ideal second order"),
                    r.points(&r.ideal),
                )
            });
        }
    }

    /// The figure, at `path` (the damping ratio's panel if a run was drawn on it).
    fn draw(self, path: &Path) -> Result<()> {
        let mut panels = vec![
            Panel::over_time("joint 1 displacement from the reference", "q1 - q_ref [rad]", self.disp),
            Panel::over_time("external torque about joint 1", "tau_ext [N·m]", self.force),
        ];
        if !self.xi_panel.is_empty() {
            panels.push(Panel::over_time(
                "damping ratio, K=1 M=0.5: xi = 1 against 0.707",
                "q1 - q_ref [rad]",
                self.xi_panel,
            ));
        }
        figure(path, "Joint admittance: a push at the tool (the thesis' virtual force)", &panels, 1)
    }
}

/// The response of the ideal `M x'' + D x' + K x = tau(t)` (D from the damping ratio),
/// integrated at the log's own times (semi-implicit Euler at 0.1 ms): what the admittance
/// should do with the torque it was given.
fn ideal_response(times: &[f64], tau: impl Fn(f64) -> f64, m: f64, k: f64, xi: f64) -> Vec<f64> {
    let d = 2.0 * xi * (k * m).sqrt();
    let (mut x, mut v, mut t) = (0.0, 0.0, times.first().copied().unwrap_or(0.0));
    let h = 1e-4;
    times
        .iter()
        .map(|&until| {
            while t < until {
                v += h * (tau(t) - d * v - k * x) / m;
                x += h * v;
                t += h;
            }
            x
        })
        .collect()
}

/// The strength (0..=1) at `x` s after its start of a push held `hold` s, as the simulator
/// applies a scripted push.
fn push_profile(x: f64, hold: f64) -> f64 {
    use kraken_hal::sim::world::{PUSH_RAMP_S, ScriptedForce};
    let push = ScriptedForce {
        link: 0,
        point_link: Vec3::zeros(),
        force_base: Vec3::zeros(),
        start_s: 0.0,
        hold_s: hold,
        ramp_s: PUSH_RAMP_S,
    };
    push.profile(x)
}
