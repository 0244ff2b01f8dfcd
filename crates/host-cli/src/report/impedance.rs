//! Cartesian impedance, which the thesis could not make work: a push, and the bell into an obstacle.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Result, anyhow};
use kraken_dynamics::models;

use super::analysis::{bell_top, end_of_hold, mean, secs, step_metrics, thin};
use super::config::push_of;
use super::contact::{Wall, series_equilibrium, tool, torque_z};
use super::page::{Page, Section, fill};
use super::runner::{Runner, float};
use crate::plot::{Line, Panel, figure};

/// The impedance stiffness (N/m) of the run into the obstacle.
const K_OBSTACLE: f64 = 300.0;

/// The impedance controller the thesis could not make work: the same push, stable.
pub(super) fn impedance(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let mut stiffness = vec![300.0, 1000.0];
    if runner.quick {
        stiffness.truncate(1);
    }
    let mut table = String::from(
        "| K | deflection at the end of the hold | F/K | friction band | overshoot |\n|---|---|---|---|---|\n",
    );
    let mut lines = Vec::new();
    let mut imp = Vec::new();
    for (k_idx, k) in stiffness.iter().enumerate() {
        imp.push(push(runner, k_idx, *k, &mut table, &mut lines)?);
    }
    let into = into_obstacle(runner)?;
    into.table(&mut table);
    let imp_key = format!(
        "stable; the deflection at {} N/m short of F/K by {}, within the drives' friction; into the \
         obstacle {:.2} N·m against {:.2} N·m for the springs in series (friction band {:.2} to {:.2})",
        stiffness.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(", "),
        imp.join(", "),
        into.measured,
        into.ptau,
        into.lo,
        into.hi
    );
    let name = "impedance.png";
    figure(
        &out.join(name),
        "Cartesian impedance: a push, and the bell into a stiff obstacle",
        &[
            Panel::over_time("tool displacement along the push", "d [mm]", lines),
            Panel::over_time(
                "the bell into the obstacle: contact torque about joint 1",
                "tau_ext [N·m]",
                into.lines(),
            ),
        ],
        1,
    )?;
    page.sections.push(Section {
        title: "Impedance control, stable".into(),
        figure: name.into(),
        thesis: fill(include_str!("text/impedance_thesis.md"), &[]),
        body: fill(include_str!("text/impedance.md"), &[("table", &table)]),
        key: imp_key,
        thesis_key: "did not work".into(),
    });
    Ok(())
}

/// The push at the stiffness `k` (N/m), the `k_idx`-th run: its row of `table`, its
/// displacement and F/K on the push's panel (`lines`), and how far short of F/K it ends.
fn push(
    runner: &mut Runner,
    k_idx: usize,
    k: f64,
    table: &mut String,
    lines: &mut Vec<Line>,
) -> Result<String> {
    let label = format!("K={k} N/m");
    let r = runner.run(
        "impedance_push.toml",
        &format!("impedance_k{k}"),
        &label,
        &[("controller.impedance_stiffness", float(k))],
    )?;
    let (t_push, hold, f) = push_of(&r.config)?;
    let (s, t0) = r.running(0)?;
    let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
    let p0 = tool([s[0].q[0], s[0].q[1]]);
    let dir = f.normalize();
    let d: Vec<f64> = s.iter().map(|x| dir.dot(&(tool([x.q[0], x.q[1]]) - p0))).collect();
    let settled = mean(end_of_hold(&t, t_push, hold).map(|i| d[i]));
    let (overshoot, _) = step_metrics(&t, &d, t_push, t_push + hold, settled);
    // Joint 1's Coulomb friction seen at the tool (not compensated: impedance has no
    // position loop to hide it): the balance may stop anywhere within it.
    let lever = tool([s[0].q[0], s[0].q[1]]).xy().norm();
    let fc = models::lab_2dof().joints()[0].friction.coulomb / lever;
    let _ = writeln!(
        table,
        "| {k} N/m | {:.2} mm | {:.2} mm | {:.2}-{:.2} mm | {:.1} % |",
        1e3 * settled,
        1e3 * f.norm() / k,
        1e3 * (f.norm() - fc) / k,
        1e3 * (f.norm() + fc) / k,
        100.0 * overshoot
    );
    lines.push(Line::run(
        k_idx,
        &label,
        thin(t.iter().copied().zip(d.iter().map(|v| 1e3 * v)).collect(), 3000),
    ));
    lines.push(Line {
        width: 1,
        ..Line::run(
            k_idx,
            format!("{label}: F/K"),
            vec![(t_push, 1e3 * f.norm() / k), (t_push + hold, 1e3 * f.norm() / k)],
        )
    });
    Ok(format!("{:.1} %", 100.0 * (1.0 - settled * k / f.norm())))
}

/// The bell move into the stiff obstacle under impedance: the contact torque about joint
/// 1 measured on the bell's top, against the impedance spring (at the tool, towards the
/// bell's top) and the obstacle in series, and the band joint 1's Coulomb friction leaves
/// around that balance.
struct IntoObstacle {
    /// Time (s) from the mode's start, and the contact torque estimated from the base
    /// sensor (N·m).
    t: Vec<f64>,
    tau: Vec<f64>,
    /// The obstacle's stiffness (N/m), and joint 1's Coulomb friction (N·m).
    wall_stiffness: f64,
    fc: f64,
    /// The contact torque (N·m): measured on the bell's top, of the springs in series, and
    /// the friction band's ends.
    measured: f64,
    ptau: f64,
    lo: f64,
    hi: f64,
}

/// Run the bell into the obstacle under impedance, and solve its balance.
fn into_obstacle(runner: &mut Runner) -> Result<IntoObstacle> {
    let r =
        runner.run("impedance_obstacle.toml", "impedance_obstacle", "impedance into the obstacle", &[])?;
    let (s, t0) = r.running(0)?;
    let wall = Wall::of(&r.config)?;
    let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
    let (q0, q2) = (s[0].q_cmd[0], s[0].q[1]);
    let q_ref = q0 + core::f64::consts::FRAC_PI_2;
    let spring = |q: f64| torque_z([q, q2], &((tool([q_ref, q2]) - tool([q, q2])) * K_OBSTACLE));
    let fc = models::lab_2dof().joints()[0].friction.coulomb;
    let solve = |bias: f64| {
        series_equilibrium(q_ref, q2, spring, &wall, bias)
            .map(|(_, tau)| tau)
            .ok_or_else(|| anyhow!("the obstacle does not meet the bell's reference"))
    };
    let (ptau, lo, hi) = (solve(0.0)?, solve(fc)?, solve(-fc)?);
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let measured = mean(bell_top(&t).map(|i| s[i].wrench_ext[5]));
    let tau = s.iter().map(|x| x.wrench_ext[5]).collect();
    Ok(IntoObstacle { t, tau, wall_stiffness: wall.stiffness, fc, measured, ptau, lo, hi })
}

impl IntoObstacle {
    /// Its paragraph and table, after the pushes' table.
    fn table(&self, table: &mut String) {
        let text = fill(
            include_str!("text/impedance_obstacle.md"),
            &[("stiffness", &format!("{:.0}", self.wall_stiffness)), ("friction", &self.fc)],
        );
        let _ = write!(
            table,
            "\n{text}\n\n\
             | run | contact torque | springs in series | band from | band to |\n|---|---|---|---|---|\n\
             | into the obstacle, K={K_OBSTACLE} N/m | {:.3} N·m | {:.3} N·m | {:.3} N·m | {:.3} N·m |\n",
            self.measured, self.ptau, self.lo, self.hi
        );
    }

    /// Its panel's lines: the measured contact torque, the springs in series and the band.
    fn lines(&self) -> Vec<Line> {
        let (ptau, lo, hi) = (self.ptau, self.lo, self.hi);
        vec![
            Line::run(
                0,
                "estimated from the base sensor",
                thin(self.t.iter().copied().zip(self.tau.iter().copied()).collect(), 3000),
            ),
            Line::reference("springs in series", vec![(13.0, ptau), (17.0, ptau)]),
            Line::reference(
                "within the friction",
                vec![(13.0, lo), (17.0, lo), (17.0, hi), (13.0, hi), (13.0, lo)],
            ),
        ]
    }
}
