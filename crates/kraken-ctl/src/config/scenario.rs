//! `[scenario]`: what a run does, and the `[[scenario.steps]]` of a script.

use super::check;
use super::values::{InteractionSetting, ModeSetting, named_enum};
use anyhow::{Result, bail};
use serde::Deserialize;
use std::path::PathBuf;

named_enum!(
    /// `[scenario] kind`.
    ScenarioKind, "scenario.kind", {
    /// Tare, the bell move, the mode, a push, release, hold.
    Default => "default",
    /// Tare, then the mode until stopped.
    Hold => "hold",
    /// Tare, move to the start, run `trajectory` in position mode.
    Excitation => "excitation",
    /// Tare, then hold each of `poses` for `hold_s` (for `host-cli calibrate`).
    Poses => "poses",
    /// Tare, then the timeline of `[[scenario.steps]]`.
    Script => "script",
});

named_enum!(
    /// `[[scenario.steps]] set`: which admittance (or, in impedance, stiffness) setting.
    SetParameter, "scenario.steps.set", {
    /// Stiffness (N/m, N·m/rad).
    Stiffness => "stiffness",
    /// Virtual mass or inertia (kg, kg·m²).
    Mass => "mass",
    /// Damping ratio.
    DampingRatio => "damping_ratio",
});

named_enum!(
    /// `[[scenario.steps]] trajectory`: what a started mode follows.
    StepTrajectory, "scenario.steps.trajectory", {
    /// The thesis' bell move on joint 1 (eq. 4.2), from where the arm is.
    Bell => "bell",
});

named_enum!(
    /// `[[scenario.steps]] gripper`: what the gripper does (`value`: the opening m, the
    /// grip force N).
    GripperAction, "scenario.steps.gripper", {
    /// Move the fingers to the opening `value` (m).
    Open => "open",
    /// Grip with the force `value` (N).
    Grip => "grip",
    /// No current.
    Release => "release",
});

/// `[scenario]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioSection {
    /// What the run does.
    pub kind: ScenarioKind,
    /// The virtual push at the tool in the simulator (base frame, N).
    pub push_n: [f64; 3],
    /// The excitation trajectory file (`kind = "excitation"`).
    pub trajectory: Option<PathBuf>,
    /// The poses to hold in turn (`kind = "poses"`), joint angles (rad).
    pub poses: Option<Vec<Vec<f64>>>,
    /// Time at rest in each pose (s, `kind = "poses"`).
    pub hold_s: f64,
    /// The timeline (`kind = "script"`).
    pub steps: Vec<ScriptStep>,
}

impl Default for ScenarioSection {
    fn default() -> Self {
        Self {
            kind: ScenarioKind::Default,
            push_n: [0.0, 0.15, 0.0],
            trajectory: None,
            poses: None,
            hold_s: 4.0,
            steps: Vec::new(),
        }
    }
}

impl ScenarioSection {
    /// The keys each kind needs, given only with that kind, within their ranges.
    pub(super) fn validate(&self) -> Result<()> {
        match (self.kind, &self.trajectory) {
            (ScenarioKind::Excitation, None) => {
                bail!("scenario.trajectory: kind = \"excitation\" needs a trajectory file (host-cli excite)")
            }
            (ScenarioKind::Excitation, Some(_)) | (_, None) => {}
            (kind, Some(_)) => {
                bail!("scenario.trajectory: only used with kind = \"excitation\", not {:?}", kind.name())
            }
        }
        check(
            self.push_n.iter().all(|v| v.is_finite() && v.abs() <= 100.0),
            "scenario.push_n",
            format!("{:?}", self.push_n),
            "finite, within 100 N",
        )?;
        match (self.kind, self.steps.is_empty()) {
            (ScenarioKind::Script, true) => {
                bail!("scenario.steps: kind = \"script\" needs [[scenario.steps]], at least one")
            }
            (ScenarioKind::Script, false) => self.validate_steps()?,
            (kind, false) => {
                bail!("scenario.steps: only used with kind = \"script\", not {:?}", kind.name())
            }
            (_, true) => {}
        }
        match (self.kind, &self.poses) {
            (ScenarioKind::Poses, None) => {
                bail!("scenario.poses: kind = \"poses\" needs a list of joint angle lists")
            }
            (ScenarioKind::Poses, Some(p)) => self.validate_poses(p),
            (kind, Some(_)) => {
                bail!("scenario.poses: only used with kind = \"poses\", not {:?}", kind.name())
            }
            (_, None) => Ok(()),
        }
    }

    /// Each step on its own, and their times in order.
    fn validate_steps(&self) -> Result<()> {
        check(self.steps.len() <= 10_000, "scenario.steps", self.steps.len(), "at most 10000 steps")?;
        let mut last = 0.0;
        for (i, step) in self.steps.iter().enumerate() {
            step.validate(i + 1)?;
            if step.at_s < last {
                bail!(
                    "scenario.steps[{}].at_s = {}: before the step above it ({last} s); the steps go in time order",
                    i + 1,
                    step.at_s
                );
            }
            last = step.at_s;
        }
        Ok(())
    }

    /// `poses` and `hold_s` of a poses run.
    fn validate_poses(&self, poses: &[Vec<f64>]) -> Result<()> {
        check(!poses.is_empty(), "scenario.poses", "[]", "at least one pose")?;
        for pose in poses {
            check(
                !pose.is_empty() && pose.iter().all(|v| v.is_finite()),
                "scenario.poses",
                format!("{pose:?}"),
                "lists of finite joint angles (rad)",
            )?;
        }
        check(
            self.hold_s.is_finite() && (0.5..=600.0).contains(&self.hold_s),
            "scenario.hold_s",
            self.hold_s,
            "in 0.5..=600 s",
        )
    }
}

/// One step of a `kind = "script"` scenario: when (`at_s`, seconds after the tare is done)
/// and exactly one action. The keys that go with an action are refused with another.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScriptStep {
    /// Seconds after the arm is tared and ready; the steps in order.
    pub at_s: f64,
    /// Start this mode (from ready).
    pub start: Option<ModeSetting>,
    /// With `start`: the trajectory the mode follows; `"bell"`, the thesis' bell move on
    /// joint 1 from where the arm is (eq. 4.2); absent, holding where it is.
    pub trajectory: Option<StepTrajectory>,
    /// Stop the mode (back to ready, holding).
    #[serde(default)]
    pub stop: bool,
    /// Tare again.
    #[serde(default)]
    pub tare: bool,
    /// End the run.
    #[serde(default)]
    pub end: bool,
    /// A minimum-jerk move of the joints to these angles (rad), while running.
    pub move_to: Option<Vec<f64>>,
    /// The move's duration (s); absent: as fast as the joints' limits allow, at least 1 s.
    pub duration_s: Option<f64>,
    /// Push the simulated arm with this force (base frame, N), ramped in and out in 0.3 s.
    pub push_n: Option<[f64; 3]>,
    /// The link pushed, 0-based as `contact_link` (link `i` moves with joint `i`); absent:
    /// the tool.
    pub link: Option<usize>,
    /// The point pushed, in the link's frame (m); with `link` only (default its origin).
    pub point_m: Option<[f64; 3]>,
    /// How long the push holds at full strength (s).
    pub hold_s: Option<f64>,
    /// Set an admittance parameter (in impedance: the stiffness), as `host-cli set`.
    pub set: Option<SetParameter>,
    /// The value `set` sets.
    pub value: Option<f64>,
    /// The axes `set` acts on, as `host-cli set --axis` (default `translation`).
    pub axis: Option<String>,
    /// Where Cartesian admittance and impedance act from now on: tool | contact.
    pub interaction: Option<InteractionSetting>,
    /// The gripper: open (to `value` m) | grip (with `value` N) | release.
    pub gripper: Option<GripperAction>,
}

impl ScriptStep {
    /// The names of the actions this step has.
    fn actions(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        for (on, name) in [
            (self.start.is_some(), "start"),
            (self.stop, "stop"),
            (self.tare, "tare"),
            (self.end, "end"),
            (self.move_to.is_some(), "move_to"),
            (self.push_n.is_some(), "push_n"),
            (self.set.is_some(), "set"),
            (self.interaction.is_some(), "interaction"),
            (self.gripper.is_some(), "gripper"),
        ] {
            if on {
                out.push(name);
            }
        }
        out
    }

    /// One action, its own keys only, every number in range; `k` is its place (from 1).
    fn validate(&self, k: usize) -> Result<()> {
        let key = |name: &str| format!("scenario.steps[{k}].{name}");
        check(self.at_s.is_finite() && self.at_s >= 0.0, &key("at_s"), self.at_s, ">= 0 s")?;
        self.validate_action(k, &key)?;
        self.validate_move_and_push(&key)?;
        self.validate_set_and_gripper(&key)
    }

    /// Exactly one action, and no key that goes with another.
    fn validate_action(&self, k: usize, key: &impl Fn(&str) -> String) -> Result<()> {
        let actions = self.actions();
        let [action] = actions.as_slice() else {
            bail!(
                "scenario.steps[{k}]: one action per step (start, stop, tare, end, move_to, push_n, set, interaction or gripper), not {actions:?}"
            );
        };
        for (present, name, with) in [
            (self.duration_s.is_some(), "duration_s", "move_to"),
            (self.link.is_some(), "link", "push_n"),
            (self.point_m.is_some(), "point_m", "push_n"),
            (self.hold_s.is_some(), "hold_s", "push_n"),
            (self.trajectory.is_some(), "trajectory", "start"),
            (self.value.is_some() && self.gripper.is_none(), "value", "set"),
            (self.axis.is_some(), "axis", "set"),
        ] {
            if present && *action != with {
                bail!("{}: only with {with}, not {action}", key(name));
            }
        }
        Ok(())
    }

    /// A move's angles and duration; a push's force, its hold and the point pushed.
    fn validate_move_and_push(&self, key: &impl Fn(&str) -> String) -> Result<()> {
        if let Some(q) = &self.move_to {
            check(
                !q.is_empty() && q.iter().all(|v| v.is_finite()),
                &key("move_to"),
                format!("{q:?}"),
                "finite joint angles (rad)",
            )?;
        }
        if let Some(d) = self.duration_s {
            check(d.is_finite() && (0.1..=600.0).contains(&d), &key("duration_s"), d, "in 0.1..=600 s")?;
        }
        if let Some(f) = self.push_n {
            check(
                f.iter().all(|v| v.is_finite() && v.abs() <= 100.0),
                &key("push_n"),
                format!("{f:?}"),
                "finite, within 100 N",
            )?;
            let hold = self.hold_s.unwrap_or(f64::NAN);
            check(
                hold.is_finite() && (0.0..=600.0).contains(&hold),
                &key("hold_s"),
                hold,
                "given, in 0..=600 s",
            )?;
        }
        if self.point_m.is_some() && self.link.is_none() {
            bail!("{}: the point of a link, with link (the tool's push needs neither)", key("point_m"));
        }
        if let Some(p) = self.point_m {
            check(
                p.iter().all(|v| v.is_finite() && v.abs() <= 10.0),
                &key("point_m"),
                format!("{p:?}"),
                "finite, within 10 m",
            )?;
        }
        Ok(())
    }

    /// A setting's value and axes; a gripper action's value.
    fn validate_set_and_gripper(&self, key: &impl Fn(&str) -> String) -> Result<()> {
        if self.set.is_some() {
            let v = self.value.unwrap_or(f64::NAN);
            check(v.is_finite(), &key("value"), v, "given, finite (the controller checks its range)")?;
        }
        match self.gripper {
            Some(GripperAction::Open | GripperAction::Grip) => {
                let v = self.value.unwrap_or(f64::NAN);
                check(
                    v.is_finite() && v >= 0.0,
                    &key("value"),
                    v,
                    "given: the opening (m) or grip force (N)",
                )?;
            }
            Some(GripperAction::Release) if self.value.is_some() => {
                bail!("{}: a release takes no value", key("value"));
            }
            _ => {}
        }
        if let Some(a) = &self.axis {
            a.parse::<kraken_control::cartesian::AxisSelection>().map_err(|_| {
                anyhow::anyhow!(
                    "{} = {a:?}: must be translation, x, y, z, rx, ry, rz, rotation or null",
                    key("axis")
                )
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::config::tests::err;

    /// A script: every step one action with its own keys, in time order, its numbers in
    /// range, each refusal naming the step and key; the shipped example parses.
    #[test]
    fn script_scenario_is_checked() {
        let head = "[scenario]\nkind = \"script\"\n";
        let step = |body: &str| format!("{head}[[scenario.steps]]\n{body}\n");
        let ok =
            Config::parse(&step("at_s = 1.0\nset = \"stiffness\"\nvalue = 50.0\naxis = \"null\"")).unwrap();
        assert_eq!(ok.scenario.steps[0].set, Some(SetParameter::Stiffness));
        for (body, expect) in [
            ("at_s = 0.0", "one action per step"),
            ("at_s = 0.0\nstop = true\ntare = true", "not [\"stop\", \"tare\"]"),
            ("at_s = -1.0\nstop = true", "scenario.steps[1].at_s = -1"),
            ("at_s = 0.0\nstop = true\nvalue = 3.0", "scenario.steps[1].value: only with set, not stop"),
            ("at_s = 0.0\npush_n = [0.0, 1.0, 0.0]", "scenario.steps[1].hold_s"),
            ("at_s = 0.0\npush_n = [0.0, 1e3, 0.0]\nhold_s = 1.0", "within 100 N"),
            ("at_s = 0.0\npush_n = [0.0, 1.0, 0.0]\nhold_s = 1.0\npoint_m = [0.0, 0.0, 0.1]", "with link"),
            ("at_s = 0.0\nset = \"stiffness\"", "scenario.steps[1].value"),
            ("at_s = 0.0\nset = \"stiffness\"\nvalue = 1.0\naxis = \"elbow\"", "axis = \"elbow\""),
            ("at_s = 0.0\nset = \"spring\"\nvalue = 1.0", "scenario.steps.set = \"spring\""),
            ("at_s = 0.0\nmove_to = [0.0, nan]", "scenario.steps[1].move_to"),
            ("at_s = 0.0\nstart = \"position\"\nduration_s = 2.0", "duration_s: only with move_to"),
            ("at_s = 0.0\nstart = \"dance\"", "dance"),
            ("at_s = 0.0\nstop = true\nwhen = 3", "when"),
        ] {
            let e = err(&step(body));
            assert!(e.contains(expect), "{body:?}: {e}");
        }
        let e =
            err(&format!("{}[[scenario.steps]]\nat_s = 1.0\nend = true\n", step("at_s = 2.0\nstop = true")));
        assert!(e.contains("scenario.steps[2].at_s = 1: before the step above it"), "{e}");
        assert!(err(head).contains("needs [[scenario.steps]]"));
        assert!(
            err("[[scenario.steps]]\nat_s = 0.0\nstop = true").contains("only used with kind = \"script\"")
        );
        let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/kraken_7dof.toml");
        let shipped = Config::parse(&std::fs::read_to_string(example).unwrap()).unwrap();
        assert_eq!(shipped.scenario.kind, ScenarioKind::Script);
    }

    #[test]
    fn poses_scenario_is_checked() {
        let c = Config::parse("[scenario]\nkind = \"poses\"\nposes = [[0.0, 1.5], [1.0, 1.0]]\nhold_s = 3.0")
            .unwrap();
        assert_eq!(c.scenario.poses.as_ref().map(Vec::len), Some(2));
        assert!(err("[scenario]\nkind = \"poses\"").contains("scenario.poses"));
        assert!(err("[scenario]\nkind = \"poses\"\nposes = []").contains("scenario.poses"));
        assert!(err("[scenario]\nkind = \"poses\"\nposes = [[0.0, nan]]").contains("scenario.poses"));
        assert!(err("[scenario]\nposes = [[0.0, 1.0]]").contains("scenario.poses"));
        assert!(
            err("[scenario]\nkind = \"poses\"\nposes = [[0.0]]\nhold_s = 0.1").contains("scenario.hold_s")
        );
    }
}
