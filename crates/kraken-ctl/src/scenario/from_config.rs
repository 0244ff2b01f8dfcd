//! The scenario a configuration asks for, checked against the arm before anything moves.

use super::{Action, Scenario, thesis_bell};
use crate::config::{
    Config, GripperAction, PerJoint, ScenarioKind, ScriptStep, SetParameter, StepTrajectory,
};
use anyhow::{Context, Result, bail};
use kraken_control::Command;
use kraken_control::cartesian::AxisSelection;
use kraken_control::trajectory::Trajectory;
use kraken_dynamics::{Chain, JointLimits, Vec3};
use kraken_formats::excitation::ExcitationFile;
use kraken_telemetry::ipc::{GRIPPER_GRIP, GRIPPER_OPEN, GRIPPER_RELEASE, OperatorCommand};

/// The scenario `scenario.kind` names, for the arm `chain`: an excitation, poses or a
/// script checked against its soft limits before anything is opened or moves.
///
/// # Errors
/// A trajectory file, pose or step that does not fit the arm, naming the key.
pub(crate) fn configured<const N: usize>(cfg: &Config, chain: &Chain<N>) -> Result<Scenario<N>> {
    let mode = cfg.controller.mode.0;
    let push = Vec3::from(cfg.scenario.push_n);
    let scenario = match cfg.scenario.kind {
        ScenarioKind::Hold => Scenario::hold(mode),
        ScenarioKind::Excitation => excitation_scenario(cfg, &soft_limited(cfg, chain)?)?,
        ScenarioKind::Poses => poses_scenario(cfg, &soft_limited(cfg, chain)?)?,
        ScenarioKind::Default => Scenario::default_run(mode, push, chain.joints()[0].limits.velocity),
        ScenarioKind::Script => script_scenario(cfg, &soft_limited(cfg, chain)?)?,
    };
    Ok(scenario)
}

/// The model with its joints' position limits moved `safety.soft_limit_margin_rad` inwards:
/// the soft limits, where the running reference is clamped, which a scenario stays within.
fn soft_limited<const N: usize>(cfg: &Config, chain: &Chain<N>) -> Result<Chain<N>> {
    let m = cfg.safety.soft_limit_margin_rad;
    let mut soft = chain.clone();
    for (j, joint) in chain.joints().iter().enumerate() {
        let l = joint.limits;
        soft.set_limits(j, JointLimits { lower: l.lower + m, upper: l.upper - m, ..l })?;
    }
    Ok(soft)
}

/// The excitation run of `scenario.trajectory`, checked against the model before anything
/// is opened or moves: readable, this format, the model's joints by name and count, and the
/// whole trajectory (one period at 1 ms, it repeats) within the joints' speed limits and
/// soft position limits (`chain` has them), its highest harmonic below the loop's Nyquist
/// frequency: a file designed for other limits, or edited by hand, is refused, not run into
/// the safety supervisor.
fn excitation_scenario<const N: usize>(cfg: &Config, chain: &Chain<N>) -> Result<Scenario<N>> {
    let path = cfg.scenario.trajectory.as_deref().context("scenario.trajectory: not given")?;
    let file =
        ExcitationFile::load(path).with_context(|| format!("scenario.trajectory {}", path.display()))?;
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    if file.joint_names != names {
        bail!(
            "scenario.trajectory {}: designed for joints {:?} (model {}), the arm has {names:?}",
            path.display(),
            file.joint_names,
            file.model
        );
    }
    file.check_sampling(cfg.run_loop.rate_hz)
        .with_context(|| format!("scenario.trajectory {} at loop.rate_hz", path.display()))?;
    let fourier = file.fourier::<N>().with_context(|| format!("scenario.trajectory {}", path.display()))?;
    kraken_formats::limits::check_fourier(&fourier, file.duration_s, chain).with_context(|| {
        format!(
            "scenario.trajectory {} (the limits are the soft limits, safety.soft_limit_margin_rad inside the model's)",
            path.display()
        )
    })?;
    let limits: Vec<_> = chain.joints().iter().map(|j| j.limits).collect();
    let lower = core::array::from_fn(|j| limits[j].lower);
    let upper = core::array::from_fn(|j| limits[j].upper);
    Ok(Scenario::excitation(fourier, file.duration_s, lower, upper))
}

/// The static-poses run of `scenario.poses`, checked against the model before anything
/// is opened or moves: one angle per joint, every pose within the joints' soft limits
/// (`chain` has them).
fn poses_scenario<const N: usize>(cfg: &Config, chain: &Chain<N>) -> Result<Scenario<N>> {
    let poses = cfg.scenario.poses.as_deref().context("scenario.poses: not given")?;
    let limits: Vec<_> = chain.joints().iter().map(|j| j.limits).collect();
    let mut out = Vec::with_capacity(poses.len());
    for (i, pose) in poses.iter().enumerate() {
        let q = PerJoint::Each(pose.clone()).resolve(chain.dof(), &format!("scenario.poses[{i}]"))?;
        for (j, l) in limits.iter().enumerate() {
            if !(q[j] >= l.lower && q[j] <= l.upper) {
                bail!(
                    "scenario.poses[{i}]: q{} = {} rad is outside the joint's soft limits [{}, {}] (safety.soft_limit_margin_rad inside the model's)",
                    j + 1,
                    q[j],
                    l.lower,
                    l.upper
                );
            }
        }
        out.push(core::array::from_fn(|j| q[j]));
    }
    let lower = core::array::from_fn(|j| limits[j].lower);
    let upper = core::array::from_fn(|j| limits[j].upper);
    Ok(Scenario::poses(out, cfg.scenario.hold_s, lower, upper))
}

/// The `kind = "script"` timeline for the arm `soft` (its joints' soft limits): each step
/// checked against the arm (a move's joint count and its soft limits, a pushed link), then
/// turned into the action it names.
fn script_scenario<const N: usize>(cfg: &Config, soft: &Chain<N>) -> Result<Scenario<N>> {
    let mut steps = Vec::with_capacity(cfg.scenario.steps.len());
    for (i, step) in cfg.scenario.steps.iter().enumerate() {
        let action = script_action(step, i, soft)?;
        steps.push((step.at_s, action));
    }
    Ok(Scenario::script(steps))
}

/// The action step `i` (0-based) names, checked against the arm `soft`.
///
/// # Errors
/// A move or a push that does not fit the arm, naming the step and key.
fn script_action<const N: usize>(step: &ScriptStep, i: usize, soft: &Chain<N>) -> Result<Action<N>> {
    let key = |name: &str| format!("scenario.steps[{}].{name}", i + 1);
    let action = if let Some(mode) = &step.start {
        let trajectory = step.trajectory.map(|t| match t {
            StepTrajectory::Bell => Trajectory::Bell(thesis_bell::<N>(soft.joints()[0].limits.velocity)),
        });
        Action::Command(Command::Start { mode: mode.0, trajectory })
    } else if step.stop {
        Action::Command(Command::Stop)
    } else if step.tare {
        Action::Command(Command::Tare)
    } else if step.end {
        Action::End
    } else if let Some(q) = &step.move_to {
        move_action(step, q, soft, &key)?
    } else if let Some(force) = step.push_n {
        push_action(step, force, soft, &key)?
    } else if let Some(param) = step.set {
        set_action(step, param, &key)?
    } else if let Some(point) = &step.interaction {
        Action::Operator(OperatorCommand::set_interaction(point.0))
    } else if let Some(g) = step.gripper {
        let v = step.value.unwrap_or(0.0);
        Action::Operator(match g {
            GripperAction::Open => OperatorCommand::gripper(GRIPPER_OPEN, v),
            GripperAction::Grip => OperatorCommand::gripper(GRIPPER_GRIP, v),
            GripperAction::Release => OperatorCommand::gripper(GRIPPER_RELEASE, 0.0),
        })
    } else {
        unreachable!("the configuration's check gives every step one action")
    };
    Ok(action)
}

/// A step's `move_to` the joints `q`, within the soft limits of `soft`: timed by
/// `duration_s`, else as a set-point (timed by the joints, as `host-cli set-point`).
///
/// # Errors
/// The wrong number of angles, or one past a soft limit.
fn move_action<const N: usize>(
    step: &ScriptStep,
    q: &[f64],
    soft: &Chain<N>,
    key: &impl Fn(&str) -> String,
) -> Result<Action<N>> {
    if q.len() != soft.dof() {
        bail!("{}: {} angles for an arm of {} joints", key("move_to"), q.len(), soft.dof());
    }
    for (j, joint) in soft.joints().iter().enumerate() {
        let l = joint.limits;
        if !(l.lower..=l.upper).contains(&q[j]) {
            bail!(
                "{}: joint {} at {} rad, outside its soft limits {:.3}..={:.3} rad",
                key("move_to"),
                j + 1,
                q[j],
                l.lower,
                l.upper
            );
        }
    }
    Ok(match step.duration_s {
        Some(duration_s) => {
            Action::Command(Command::MoveTo { q: core::array::from_fn(|j| q[j]), duration_s })
        }
        None => Action::Operator(OperatorCommand::set_point(q)),
    })
}

/// A step's `push_n` of the simulated arm: at the tool, or at `point_m` of `link`.
///
/// # Errors
/// A link the arm `soft` lacks.
fn push_action<const N: usize>(
    step: &ScriptStep,
    force: [f64; 3],
    soft: &Chain<N>,
    key: &impl Fn(&str) -> String,
) -> Result<Action<N>> {
    let on = match step.link {
        Some(link) if link >= soft.dof() => {
            bail!("{}: link {link} of an arm whose links are 0..={}", key("link"), soft.dof() - 1)
        }
        Some(link) => Some((link, Vec3::from(step.point_m.unwrap_or([0.0; 3])))),
        None => None,
    };
    Ok(Action::Push { force: Vec3::from(force), hold_s: step.hold_s.unwrap_or(0.0), on })
}

/// A step's `set` of `param` to its `value`, on its `axis` (default the translation), as
/// `host-cli set` sends it.
///
/// # Errors
/// An axis that is none (the configuration's check names it first).
fn set_action<const N: usize>(
    step: &ScriptStep,
    param: SetParameter,
    key: &impl Fn(&str) -> String,
) -> Result<Action<N>> {
    let value = step.value.unwrap_or(f64::NAN);
    let cmd = match param {
        SetParameter::Stiffness => OperatorCommand::set_stiffness(value),
        SetParameter::Mass => OperatorCommand::set_mass(value),
        SetParameter::DampingRatio => OperatorCommand::set_damping_ratio(value),
    };
    let axes = match &step.axis {
        Some(a) => a.parse::<AxisSelection>().map_err(|_| anyhow::anyhow!("{}: {a:?}", key("axis")))?,
        None => AxisSelection::Translation,
    };
    Ok(Action::Operator(cmd.on_axes(axes)))
}

/// The mode a run uses, for the summary: an excitation runs in position mode whatever
/// `controller.mode` says.
pub(crate) fn mode_label(cfg: &Config) -> String {
    match (cfg.scenario.kind, &cfg.scenario.trajectory) {
        (ScenarioKind::Excitation, Some(path)) => format!("position (excitation {})", path.display()),
        (ScenarioKind::Poses, _) => format!("position (static poses, {} s each)", cfg.scenario.hold_s),
        (ScenarioKind::Script, _) => format!("a script of {} steps", cfg.scenario.steps.len()),
        _ => cfg.controller.mode.name(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_control::Phase;
    use kraken_dynamics::models;

    /// A script's steps against the arm: a move of the wrong joint count or past a soft
    /// limit and a link the arm lacks are named; a good script becomes its actions, a
    /// set-point without a duration timed by the joints as `host-cli set-point` is.
    #[test]
    fn script_steps_are_checked_against_the_arm() {
        let chain = models::lab_2dof();
        let script = |body: &str| {
            let cfg = crate::config::Config::parse(&format!(
                "[scenario]\nkind = \"script\"\n[[scenario.steps]]\n{body}"
            ))
            .unwrap();
            script_scenario::<2>(&cfg, &soft_limited(&cfg, &chain).unwrap()).map(|_| ())
        };
        for (body, expect) in [
            ("at_s = 0.0\nmove_to = [0.1]", "scenario.steps[1].move_to: 1 angles for an arm of 2 joints"),
            ("at_s = 0.0\nmove_to = [0.1, 9.0]", "joint 2 at 9 rad, outside its soft limits"),
            (
                "at_s = 0.0\npush_n = [0.0, 1.0, 0.0]\nhold_s = 1.0\nlink = 2",
                "link 2 of an arm whose links are 0..=1",
            ),
        ] {
            let e = script(body).unwrap_err().to_string();
            assert!(e.contains(expect), "{body:?}: {e}");
        }
        assert!(
            script("at_s = 0.0\npush_n = [0.0, 1.0, 0.0]\nhold_s = 1.0\nlink = 1\npoint_m = [0.1, 0.0, 0.0]")
                .is_ok()
        );
        let cfg = crate::config::Config::parse(
            "[scenario]\nkind = \"script\"\n[[scenario.steps]]\nat_s = 0.5\nmove_to = [0.1, 1.2]\n[[scenario.steps]]\nat_s = 3.0\nend = true",
        )
        .unwrap();
        let mut s = script_scenario::<2>(&cfg, &chain).unwrap();
        assert_eq!(s.length_s(), Some(3.0 + 10.0), "the end, and time for the tare");
        assert_eq!(s.next_due(Phase::Ready, 0.0, &[0.0; 2]), None);
        assert_eq!(
            s.next_due(Phase::Ready, 0.6, &[0.0; 2]),
            Some(Action::Operator(OperatorCommand::set_point(&[0.1, 1.2])))
        );
    }
}
