//! The TOML configuration of `kraken-ctl`, checked in full before anything moves: an
//! unknown key, a wrong type or a value out of range is an error that names the key.
//!
//! Every key has a default, so an empty file (or none) runs the lab arm in simulation.
//!
//! The full configuration, every key with its default and meaning, is
//! `examples/full.toml` (a test checks it names every key):
//!
#![doc = concat!("```toml\n", include_str!("../../../examples/full.toml"), "```")]

use anyhow::{Context, Result, bail};
use kraken_control::{CartesianAxes, InteractionPoint, Mode};
use kraken_dynamics::Pose;
use kraken_hal::{EncoderScale, FilterStage};
use nalgebra::{Rotation3, Translation3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The whole configuration.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The arm model.
    pub model: ModelSection,
    /// Control law and gains.
    pub controller: ControllerSection,
    /// Stops and the limits supervised.
    pub safety: SafetySection,
    /// The operator station's heartbeat.
    pub operator: OperatorSection,
    /// What the run does.
    pub scenario: ScenarioSection,
    /// The force/torque sensor: filter stage and mounting.
    pub sensor: SensorSection,
    /// Encoder calibration.
    pub encoders: EncoderSection,
    /// Hardware or simulation.
    pub hal: HalSection,
    /// The simulated arm.
    pub sim: SimSection,
    /// The gripper.
    pub gripper: GripperSection,
    /// The water the arm is in.
    pub water: WaterSection,
    /// The base: fixed, or an ROV whose IMU the cycle reads.
    pub base: BaseSection,
    /// The MCAP log.
    pub log: LogSection,
    /// The real-time loop.
    #[serde(rename = "loop")]
    pub run_loop: LoopSection,
    /// Telemetry.
    pub telemetry: TelemetrySection,
}

/// `[model]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// A built-in model name.
    pub name: Option<String>,
    /// A URDF file instead.
    pub urdf: Option<PathBuf>,
    /// The URDF link that is the tool; default: the chain's leaf link (a flange, `tool0`: fixed links included) when it is unique, else the last moving link.
    pub tip_link: Option<String>,
    /// Identified parameters for the controller's model (`host-cli identify`'s result);
    /// absent: the model's own. The simulated arm always stays the model itself.
    pub parameters: Option<PathBuf>,
}

impl Default for ModelSection {
    fn default() -> Self {
        Self { name: Some("lab_2dof".into()), urdf: None, tip_link: None, parameters: None }
    }
}

/// A gain for every joint, or one per joint.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum PerJoint {
    /// The same for all.
    All(f64),
    /// One per joint.
    Each(Vec<f64>),
}

impl PerJoint {
    /// The values for `n` joints.
    ///
    /// # Errors
    /// A list of the wrong length.
    pub fn resolve(&self, n: usize, key: &str) -> Result<Vec<f64>> {
        match self {
            Self::All(v) => Ok(vec![*v; n]),
            Self::Each(v) if v.len() == n => Ok(v.clone()),
            Self::Each(v) => bail!("{key}: {} values for a {n}-joint arm", v.len()),
        }
    }

    /// The values given, whatever the joint count.
    fn values(&self) -> &[f64] {
        match self {
            Self::All(v) => std::slice::from_ref(v),
            Self::Each(v) => v,
        }
    }
}

/// A configuration value that is one of a few names: deserialised by name, an unknown
/// one refused naming its key and the names it may take.
macro_rules! named_enum {
    ($(#[$m:meta])* $ty:ident, $key:literal, { $($(#[$vm:meta])* $v:ident => $name:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum $ty { $($(#[$vm])* $v),+ }

        impl $ty {
            /// The name the configuration spells.
            pub fn name(self) -> &'static str {
                match self { $(Self::$v => $name),+ }
            }
        }

        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                match s.as_str() {
                    $($name => Ok(Self::$v),)+
                    _ => Err(serde::de::Error::custom(format!(
                        concat!($key, " = {:?}: must be one of ", $(concat!("\"", $name, "\" ")),+),
                        s
                    ))),
                }
            }
        }
    };
}

/// `[sensor] delay_consistent`: whether the model's wrench goes through the stages:
/// `"auto"`, `"on"`, `"off"`, or `true` / `false` for on / off.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DelayConsistent {
    /// From F3 on: where the stage's delay is longer than the model estimator's own lag.
    Auto,
    /// Always.
    On,
    /// Never (the model's wrench subtracted as it is).
    Off,
}

impl<'de> Deserialize<'de> for DelayConsistent {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Given {
            Flag(bool),
            Name(String),
        }
        match Given::deserialize(d) {
            Ok(Given::Flag(true)) => Ok(Self::On),
            Ok(Given::Flag(false)) => Ok(Self::Off),
            Ok(Given::Name(n)) if n == "auto" => Ok(Self::Auto),
            Ok(Given::Name(n)) if n == "on" => Ok(Self::On),
            Ok(Given::Name(n)) if n == "off" => Ok(Self::Off),
            Ok(Given::Name(n)) => Err(serde::de::Error::custom(format!(
                "sensor.delay_consistent = {n:?}: must be \"auto\", \"on\", \"off\", true or false"
            ))),
            Err(_) => Err(serde::de::Error::custom(
                "sensor.delay_consistent: must be \"auto\", \"on\", \"off\", true or false",
            )),
        }
    }
}

impl SensorSection {
    /// Whether the estimate is delay-consistent at the configured stage.
    pub fn delay_consistent(&self) -> bool {
        match self.delay_consistent {
            DelayConsistent::On => true,
            DelayConsistent::Off => false,
            DelayConsistent::Auto => self.filter_stage() >= FilterStage::F3,
        }
    }

    /// Cycles the tare waits, at a loop period of `dt_s`, for the stage to settle after the
    /// arm comes to rest: 1.5 / cut-off (its step is within 0.1 % by about 0.95 / cut-off),
    /// at least 50 (F1-F3 settle within a few ms; F6 needs 3 s).
    pub fn tare_settle_cycles(&self, dt_s: f64) -> u32 {
        let stage = self.filter_stage();
        if stage == FilterStage::F0 {
            return 50;
        }
        ((1.5 / stage.cutoff_hz() / dt_s).ceil() as u32).max(50)
    }
}

named_enum!(
    /// `[controller] feedforward`: what the model adds to the joints' PD.
    Feedforward, "controller.feedforward", {
    /// The PD alone (the thesis' lab).
    None => "none",
    /// The model's gravity torques.
    Gravity => "gravity",
    /// Gravity and the model's inertial and friction torques along the reference.
    InverseDynamics => "inverse-dynamics",
});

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

named_enum!(
    /// `[hal] backend`.
    Backend, "hal.backend", {
    /// The simulated arm.
    Sim => "sim",
    /// A JR3 PCI card and a Quanser Q8.
    Jr3Q8 => "jr3-q8",
});

/// `[controller] mode`: a [`Mode`] by its name (kebab or snake case, as `Mode`'s
/// `FromStr` takes it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModeSetting(pub Mode);

impl ModeSetting {
    /// The configuration's spelling: kebab case.
    pub fn name(self) -> String {
        self.0.name().replace('_', "-")
    }
}

impl<'de> Deserialize<'de> for ModeSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse::<Mode>().map(Self).map_err(|_| {
            serde::de::Error::custom(format!(
                "controller.mode = {s:?}: must be one of \"position\", \"joint-admittance\", \"cartesian-admittance\", \"impedance\""
            ))
        })
    }
}

/// `[controller] interaction`: an [`InteractionPoint`] by its name, `tool` or `contact`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InteractionSetting(pub InteractionPoint);

impl<'de> Deserialize<'de> for InteractionSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse::<InteractionPoint>().map(Self).map_err(|_| {
            serde::de::Error::custom(format!(
                "controller.interaction = {s:?}: must be \"tool\" or \"contact\""
            ))
        })
    }
}

/// `[controller] axes`: [`CartesianAxes`] by name, `auto`, `translation` or `pose`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AxesSetting(pub CartesianAxes);

impl<'de> Deserialize<'de> for AxesSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse::<CartesianAxes>().map(Self).map_err(|_| {
            serde::de::Error::custom(format!(
                "controller.axes = {s:?}: must be \"auto\", \"translation\" or \"pose\""
            ))
        })
    }
}

/// `[sensor] filter`: a JR3 [`FilterStage`] by its name, `"F0"` to `"F6"` (lower case too,
/// as [`FilterStage::from_name`] takes it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FilterSetting(pub FilterStage);

impl<'de> Deserialize<'de> for FilterSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        FilterStage::from_name(&s)
            .map(Self)
            .ok_or_else(|| serde::de::Error::custom(format!("sensor.filter = {s:?}: must be one of F0..F6")))
    }
}

/// `[controller]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSection {
    /// position | joint-admittance | cartesian-admittance | impedance.
    pub mode: ModeSetting,
    /// PD proportional gain (N·m/rad).
    pub kp: PerJoint,
    /// PD derivative gain (N·m·s/rad).
    pub kd: PerJoint,
    /// What the model adds to the PD.
    pub feedforward: Feedforward,
    /// Admittance mass.
    pub mass: f64,
    /// Admittance stiffness.
    pub stiffness: f64,
    /// Admittance damping ratio.
    pub damping_ratio: f64,
    /// Impedance stiffness (N/m).
    pub impedance_stiffness: f64,
    /// Impedance damping (N·s/m).
    pub impedance_damping: f64,
    /// Collision reflex threshold (N).
    pub collision_force_n: f64,
    /// Rotational admittance inertia (kg·m²).
    pub rotational_inertia: f64,
    /// Rotational admittance stiffness (N·m/rad).
    pub rotational_stiffness: f64,
    /// Rotational admittance damping ratio.
    pub rotational_damping_ratio: f64,
    /// Rotational impedance stiffness (N·m/rad).
    pub impedance_rotational_stiffness: f64,
    /// Rotational impedance damping (N·m·s/rad).
    pub impedance_rotational_damping: f64,
    /// Null-space admittance inertia per joint (kg·m²).
    pub null_inertia: f64,
    /// Null-space admittance stiffness per joint (N·m/rad).
    pub null_stiffness: f64,
    /// Null-space admittance damping ratio.
    pub null_damping_ratio: f64,
    /// The tool directions controlled: auto | translation | pose.
    pub axes: AxesSetting,
    /// Where Cartesian admittance and impedance act: tool | contact.
    pub interaction: InteractionSetting,
    /// Share (0 to 1) of the load the admittance yields to fed forward to the motors.
    pub force_feedforward: f64,
    /// The null space's posture (rad, one per joint); absent: the trajectory's joints.
    pub posture: Option<Vec<f64>>,
    /// Joint-limit avoidance zone of the null space inside the soft limits (rad).
    pub null_limit_zone_rad: f64,
}

impl Default for ControllerSection {
    fn default() -> Self {
        Self {
            mode: ModeSetting(Mode::CartesianAdmittance),
            kp: PerJoint::All(1500.0),
            kd: PerJoint::All(10.0),
            feedforward: Feedforward::Gravity,
            mass: 0.5,
            stiffness: 3.0,
            damping_ratio: 1.0,
            impedance_stiffness: 300.0,
            impedance_damping: 30.0,
            collision_force_n: 40.0,
            rotational_inertia: 0.05,
            rotational_stiffness: 5.0,
            rotational_damping_ratio: 1.0,
            impedance_rotational_stiffness: 20.0,
            impedance_rotational_damping: 2.0,
            null_inertia: 0.5,
            null_stiffness: 20.0,
            null_damping_ratio: 1.0,
            axes: AxesSetting(CartesianAxes::Auto),
            interaction: InteractionSetting(InteractionPoint::Tool),
            force_feedforward: 0.0,
            posture: None,
            null_limit_zone_rad: 0.2,
        }
    }
}

/// `[safety]`: how stops are carried out and what the supervisor checks beyond the model's
/// limits (defaults: `kraken_control`'s).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// Stop 1: deceleration of the fastest joint (rad/s²).
    pub stop1_decel_rad_s2: f64,
    /// Stop 1: time beyond the ramp to come to rest before a stop 0 (s).
    pub stop1_settle_s: f64,
    /// Stop 2: a cause present this long makes it a stop 1 (s).
    pub hold_escalate_s: f64,
    /// Stop 2: this far off the held position makes it a stop 1 (rad).
    pub hold_max_error_rad: f64,
    /// Following-error bound while the position loop runs (rad).
    pub max_following_error_rad: f64,
    /// One wake-up this many periods late is an overrun.
    pub max_stall_periods: u32,
    /// More wake-ups than this in a row, each half a period late, are an overrun.
    pub max_late_cycles: u32,
    /// The E-stop input's stop category: 0 or 1.
    pub estop_category: u8,
    /// Peak acceleration of a set-point move (rad/s²).
    pub move_accel_rad_s2: f64,
    /// The sensor's full scale per axis (N, N·m).
    pub sensor_full_scale: [f64; 6],
    /// Largest plausible change of a sensor axis between samples (N, N·m).
    pub max_wrench_step: [f64; 6],
    /// Soft limits: the running reference stays this far inside the joint limits (rad).
    pub soft_limit_margin_rad: f64,
}

impl Default for SafetySection {
    fn default() -> Self {
        let c = kraken_control::ControllerConfig::<1>::lab();
        Self {
            stop1_decel_rad_s2: c.stop.decel_rad_s2,
            stop1_settle_s: c.stop.settle_s,
            hold_escalate_s: c.stop.hold_escalate_s,
            hold_max_error_rad: c.stop.hold_max_error_rad,
            max_following_error_rad: c.max_following_error_rad,
            max_stall_periods: c.max_stall_periods,
            max_late_cycles: c.max_late_cycles,
            estop_category: c.estop_category.number(),
            move_accel_rad_s2: c.move_accel_rad_s2,
            sensor_full_scale: c.sensor_full_scale,
            max_wrench_step: c.max_wrench_step,
            soft_limit_margin_rad: c.soft_limit_margin_rad,
        }
    }
}

impl SafetySection {
    /// Every setting finite and positive (a stall of at least one period).
    fn validate(&self) -> Result<()> {
        for (v, key) in [
            (self.stop1_decel_rad_s2, "safety.stop1_decel_rad_s2"),
            (self.stop1_settle_s, "safety.stop1_settle_s"),
            (self.hold_escalate_s, "safety.hold_escalate_s"),
            (self.hold_max_error_rad, "safety.hold_max_error_rad"),
            (self.max_following_error_rad, "safety.max_following_error_rad"),
            (self.move_accel_rad_s2, "safety.move_accel_rad_s2"),
        ] {
            check(v.is_finite() && v > 0.0, key, v, "> 0")?;
        }
        check(self.max_stall_periods >= 1, "safety.max_stall_periods", self.max_stall_periods, ">= 1")?;
        check(
            self.estop_category <= 1,
            "safety.estop_category",
            self.estop_category,
            "0 or 1 (stop 0, stop 1)",
        )?;
        for (key, v) in [
            ("safety.sensor_full_scale", &self.sensor_full_scale),
            ("safety.max_wrench_step", &self.max_wrench_step),
        ] {
            check_debug(v.iter().all(|x| x.is_finite() && *x > 0.0), key, v, "six values > 0")?;
        }
        // Against each joint's range once the model is known (`run::controller_config`).
        let m = self.soft_limit_margin_rad;
        check(m.is_finite() && m >= 0.0, "safety.soft_limit_margin_rad", m, ">= 0")?;
        Ok(())
    }
}

/// Whether the arm needs an operator station's heartbeat.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum HeartbeatSetting {
    /// No operator link to supervise (the lab).
    #[default]
    None,
    /// A mode runs only while heartbeats arrive (the ROV).
    Required,
}

/// `[operator]`: the operator station's heartbeat.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorSection {
    /// `none` or `required`.
    pub heartbeat: HeartbeatSetting,
    /// Age beyond which the operator counts as lost (s).
    pub heartbeat_timeout_s: f64,
    /// The stop its loss calls for: 0, 1 or 2.
    pub heartbeat_loss_stop: u8,
}

impl Default for OperatorSection {
    fn default() -> Self {
        Self { heartbeat: HeartbeatSetting::None, heartbeat_timeout_s: 0.5, heartbeat_loss_stop: 2 }
    }
}

impl OperatorSection {
    fn validate(&self, rate_hz: f64) -> Result<()> {
        let t = self.heartbeat_timeout_s;
        // At least two loop periods, so one late cycle is no loss.
        check(
            t.is_finite() && t * rate_hz >= 2.0 && t <= 60.0,
            "operator.heartbeat_timeout_s",
            t,
            "at least two loop periods and at most 60 s",
        )?;
        check(
            self.heartbeat_loss_stop <= 2,
            "operator.heartbeat_loss_stop",
            self.heartbeat_loss_stop,
            "0, 1 or 2 (stop 0, stop 1, stop 2)",
        )
    }

    /// The controller's heartbeat setting.
    pub fn heartbeat(&self) -> Option<kraken_control::safety::Heartbeat> {
        use kraken_control::StopCategory;
        let category = match self.heartbeat_loss_stop {
            0 => StopCategory::Stop0,
            1 => StopCategory::Stop1,
            _ => StopCategory::Stop2,
        };
        (self.heartbeat == HeartbeatSetting::Required)
            .then_some(kraken_control::safety::Heartbeat { timeout_s: self.heartbeat_timeout_s, category })
    }
}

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

/// `[sensor]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSection {
    /// JR3 filter stage, `"F0"` to `"F6"`.
    pub filter: FilterSetting,
    /// Sensor frame origin in the base frame (m).
    pub mounting_xyz: [f64; 3],
    /// Sensor frame orientation in the base frame, URDF roll-pitch-yaw (rad).
    pub mounting_rpy: [f64; 3],
    /// Delay-consistent estimation: the model's wrench through the same stages as the
    /// reading before the two are compared.
    pub delay_consistent: DelayConsistent,
}

impl Default for SensorSection {
    fn default() -> Self {
        Self {
            filter: FilterSetting(FilterStage::F2),
            mounting_xyz: [0.0; 3],
            mounting_rpy: [0.0; 3],
            delay_consistent: DelayConsistent::Auto,
        }
    }
}

impl SensorSection {
    /// The filter stage.
    pub fn filter_stage(&self) -> FilterStage {
        self.filter.0
    }

    /// The sensor's pose in the base frame.
    pub fn sensor_in_base(&self) -> Pose {
        pose_of(self.mounting_xyz, self.mounting_rpy)
    }
}

/// A pose from a translation (m) and URDF roll-pitch-yaw angles (rad):
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn pose_of(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Whole counts for every joint, or one per joint.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum PerJointCounts {
    /// The same for all.
    All(i64),
    /// One per joint.
    Each(Vec<i64>),
}

/// `[encoders]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderSection {
    /// Counts per joint revolution.
    pub counts_per_rev: PerJoint,
    /// +1 or -1 per joint.
    pub sign: PerJoint,
    /// Joint angle at zero counts (rad); exclusive with `home_rad`.
    pub offset_rad: Option<PerJoint>,
    /// Counts read at the home pose (with `home_rad`).
    pub zero_counts: Option<PerJointCounts>,
    /// Joint angles of the home pose (rad, with `zero_counts`).
    pub home_rad: Option<PerJoint>,
}

impl Default for EncoderSection {
    fn default() -> Self {
        Self {
            counts_per_rev: PerJoint::All(EncoderScale::FHA8C_100.counts_per_rev),
            sign: PerJoint::All(1.0),
            offset_rad: None,
            zero_counts: None,
            home_rad: None,
        }
    }
}

impl EncoderSection {
    /// The scale of each of `n` joints: `q = sign * 2 pi (counts - zero) / cpr + home`, that
    /// is an offset (angle at zero counts) of `home - sign * 2 pi zero / cpr`.
    ///
    /// # Errors
    /// A list of the wrong length, naming the key.
    pub fn scales(&self, n: usize) -> Result<Vec<EncoderScale>> {
        let cpr = self.counts_per_rev.resolve(n, "encoders.counts_per_rev")?;
        let sign = self.sign.resolve(n, "encoders.sign")?;
        let offset = match (&self.offset_rad, &self.zero_counts, &self.home_rad) {
            (Some(o), None, None) => o.resolve(n, "encoders.offset_rad")?,
            (None, Some(zero), Some(home)) => {
                let zero = match zero {
                    PerJointCounts::All(z) => vec![*z; n],
                    PerJointCounts::Each(z) if z.len() == n => z.clone(),
                    PerJointCounts::Each(z) => {
                        bail!("encoders.zero_counts: {} values for a {n}-joint arm", z.len())
                    }
                };
                let home = home.resolve(n, "encoders.home_rad")?;
                (0..n).map(|j| home[j] - sign[j] * core::f64::consts::TAU * zero[j] as f64 / cpr[j]).collect()
            }
            (None, None, None) => vec![0.0; n],
            // Config::validate refuses the other combinations.
            _ => bail!("encoders: give offset_rad, or zero_counts with home_rad"),
        };
        Ok((0..n)
            .map(|j| EncoderScale { counts_per_rev: cpr[j], sign: sign[j], offset_rad: offset[j] })
            .collect())
    }
}

/// `[hal]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HalSection {
    /// sim | jr3-q8.
    pub backend: Backend,
    /// PCI address of the JR3 card (`jr3-q8`), e.g. "0000:03:00.0"; first JR3 found if absent.
    pub jr3_pci: Option<String>,
    /// JR3 channel on the card.
    pub jr3_channel: usize,
    /// JR3 firmware (IDM) to download at start; absent: the card is already running.
    pub jr3_firmware: Option<PathBuf>,
    /// PCI address of the Q8 card (`jr3-q8`).
    pub q8_pci: Option<String>,
    /// Directory of the per-card lock files; absent: `$KRAKEN_LOCK_DIR`, else `/run/lock`.
    pub lock_dir: Option<PathBuf>,
    /// The start-up encoder sign check (`kraken_control::sign_check`); absent: on for
    /// `jr3-q8`, off for `sim`.
    pub sign_check: Option<bool>,
}

impl HalSection {
    /// Whether the encoder sign check runs before the loop.
    pub fn sign_check(&self) -> bool {
        self.sign_check.unwrap_or(self.backend == Backend::Jr3Q8)
    }
}

impl Default for HalSection {
    fn default() -> Self {
        Self {
            backend: Backend::Sim,
            jr3_pci: None,
            jr3_channel: 0,
            jr3_firmware: None,
            q8_pci: None,
            lock_dir: None,
            sign_check: None,
        }
    }
}

/// `[sim]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimSection {
    /// Noise seed.
    pub seed: u64,
    /// Sensor noise on.
    pub noise: bool,
    /// Joint friction on.
    pub friction: bool,
    /// The simulated sensor's true origin in the base frame (m).
    pub sensor_xyz: [f64; 3],
    /// The simulated sensor's true orientation, URDF roll-pitch-yaw (rad).
    pub sensor_rpy: [f64; 3],
    /// The simulated encoders' true sign.
    pub encoder_sign: PerJoint,
    /// The simulated encoders' true angle at zero counts (rad).
    pub encoder_offset_rad: PerJoint,
    /// The ROV's heave amplitude along the base's z (m).
    pub heave_m: f64,
    /// Heave frequency (Hz).
    pub heave_hz: f64,
    /// The ROV's roll amplitude about the base's x (degrees).
    pub roll_deg: f64,
    /// Roll frequency (Hz).
    pub roll_hz: f64,
    /// A constant current in the world frame (m/s), felt by an arm in water.
    pub current_m_s: [f64; 3],
    /// The simulated IMU of `base.kind = "imu"`.
    pub imu: SimImuKind,
    /// Spring-like plane obstacles (at most [`kraken_hal::sim::world::MAX_ITEMS`]).
    pub obstacles: Vec<ObstacleSection>,
}

/// `[[sim.obstacles]]`: a plane that pushes back on one point of the arm.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSection {
    /// A point of the surface (base frame, m).
    pub point_m: [f64; 3],
    /// The surface's normal, into free space (base frame; normalised, not zero).
    pub normal: [f64; 3],
    /// Stiffness (N/m).
    pub stiffness_n_m: f64,
    /// Damping while in contact (N·s/m).
    #[serde(default = "default_obstacle_damping")]
    pub damping_n_s_m: f64,
    /// The link whose point meets the surface (0-based; default the last).
    #[serde(default)]
    pub link: Option<usize>,
    /// That point in the link's frame (m); default the tool's origin on the last link.
    #[serde(default)]
    pub link_point_m: Option<[f64; 3]>,
}

fn default_obstacle_damping() -> f64 {
    0.5
}

impl ObstacleSection {
    fn validate(&self, k: usize) -> Result<()> {
        let key = |f: &str| format!("sim.obstacles[{k}].{f}");
        let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && x.abs() <= 100.0);
        check_debug(finite(&self.point_m), &key("point_m"), self.point_m, "finite, within 100 m")?;
        let n = nalgebra::Vector3::from(self.normal).norm();
        check_debug(
            finite(&self.normal) && n > 1e-6,
            &key("normal"),
            self.normal,
            "a finite direction, not zero",
        )?;
        check(
            self.stiffness_n_m.is_finite() && self.stiffness_n_m > 0.0 && self.stiffness_n_m <= 1e7,
            &key("stiffness_n_m"),
            self.stiffness_n_m,
            "in (0, 1e7] N/m",
        )?;
        check(
            self.damping_n_s_m.is_finite() && (0.0..=1e5).contains(&self.damping_n_s_m),
            &key("damping_n_s_m"),
            self.damping_n_s_m,
            "in 0..=1e5 N·s/m",
        )?;
        if let Some(p) = &self.link_point_m {
            check_debug(finite(p), &key("link_point_m"), p, "finite, within 100 m")?;
        }
        Ok(())
    }

    /// The simulated obstacle on an arm whose last link is `last` and whose tool sits at
    /// `tool_point` on it; a link beyond the arm is refused.
    pub fn obstacle(
        &self,
        k: usize,
        last: usize,
        tool_point: [f64; 3],
    ) -> Result<kraken_hal::sim::world::Obstacle> {
        let link = self.link.unwrap_or(last);
        if link > last {
            bail!("sim.obstacles[{k}].link = {link}: the arm's links are 0..={last}");
        }
        let point = self.link_point_m.unwrap_or(if link == last { tool_point } else { [0.0; 3] });
        let normal = nalgebra::Vector3::from(self.normal).normalize();
        Ok(kraken_hal::sim::world::Obstacle {
            link,
            point_link: point.into(),
            normal_base: normal,
            offset_m: normal.dot(&nalgebra::Vector3::from(self.point_m)),
            stiffness: self.stiffness_n_m,
            damping: self.damping_n_s_m,
        })
    }
}

impl Default for SimSection {
    fn default() -> Self {
        Self {
            seed: 1,
            noise: true,
            friction: true,
            sensor_xyz: [0.0; 3],
            sensor_rpy: [0.0; 3],
            encoder_sign: PerJoint::All(1.0),
            encoder_offset_rad: PerJoint::All(0.0),
            heave_m: 0.0,
            heave_hz: 0.2,
            roll_deg: 0.0,
            roll_hz: 0.1,
            current_m_s: [0.0; 3],
            imu: SimImuKind::MemsDvl,
            obstacles: Vec::new(),
        }
    }
}

impl SimSection {
    /// The ROV's motion, if it moves.
    pub fn base_profile(&self) -> Option<kraken_hal::sim::world::BaseProfile> {
        (self.heave_m > 0.0 || self.roll_deg > 0.0).then(|| kraken_hal::sim::world::BaseProfile {
            heave_m: self.heave_m,
            heave_hz: self.heave_hz,
            roll_rad: self.roll_deg.to_radians(),
            roll_hz: self.roll_hz,
        })
    }

    fn validate_motion(&self) -> Result<()> {
        let most = kraken_hal::sim::world::MAX_ITEMS;
        if self.obstacles.len() > most {
            bail!("sim.obstacles: {} given, the simulator holds at most {most}", self.obstacles.len());
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            o.validate(k)?;
        }
        for (v, key, hi, range) in [
            (self.heave_m, "sim.heave_m", 2.0, "in 0..=2 m"),
            (self.heave_hz, "sim.heave_hz", 2.0, "in 0..=2 Hz"),
            (self.roll_deg, "sim.roll_deg", 30.0, "in 0..=30 degrees"),
            (self.roll_hz, "sim.roll_hz", 2.0, "in 0..=2 Hz"),
        ] {
            check(v.is_finite() && (0.0..=hi).contains(&v), key, v, range)?;
        }
        check_debug(
            self.current_m_s.iter().all(|c| c.is_finite() && c.abs() <= 3.0),
            "sim.current_m_s",
            self.current_m_s,
            "each within 3 m/s",
        )
    }
}

named_enum!(
    /// `[sim] imu`: the simulated IMU's errors (`kraken_hal::sim::ImuModel`).
    SimImuKind, "sim.imu", {
    /// A MEMS AHRS: noise, bias, attitude error, no velocity through the water.
    Mems => "mems",
    /// The MEMS IMU in the ROV's INS aided by a DVL: also the velocity through the water.
    MemsDvl => "mems-dvl",
    /// Perfect, with the water's velocity.
    Ideal => "ideal",
});

impl SimImuKind {
    /// The simulated IMU.
    pub fn model(self, seed: u64) -> kraken_hal::sim::ImuModel {
        use kraken_hal::sim::ImuModel;
        let m = match self {
            Self::Mems => ImuModel::MEMS,
            Self::MemsDvl => ImuModel::MEMS_DVL,
            Self::Ideal => ImuModel::IDEAL,
        };
        ImuModel { seed: seed ^ 0x1A2B, ..m }
    }
}

named_enum!(
    /// `[water] medium`.
    Medium, "water.medium", {
    /// In air: no hydrodynamics.
    Air => "air",
    /// Fresh water (1000 kg/m³): a lab tank.
    Fresh => "fresh",
    /// Sea water (1025 kg/m³).
    Sea => "sea",
});

/// `[water]`: the arm under water. The simulated arm is in it; the controller's model
/// holds its buoyancy, added mass and drag unless `in_model = false`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WaterSection {
    /// Air, fresh or sea water.
    pub medium: Medium,
    /// The density instead of the medium's (kg/m³).
    pub density: Option<f64>,
    /// A sidecar TOML (`kraken-hydro/1`, docs/hydro-format.md) whose entries, keyed by
    /// link name, replace the hydrodynamics derived from the model's surface.
    pub hydro: Option<PathBuf>,
    /// The controller's model includes the water (off: to see what it costs not to).
    pub in_model: bool,
}

impl Default for WaterSection {
    fn default() -> Self {
        Self { medium: Medium::Air, density: None, hydro: None, in_model: true }
    }
}

impl WaterSection {
    /// The water, `None` in air.
    pub fn water(&self) -> Option<kraken_dynamics::Water> {
        let density = match self.medium {
            Medium::Air => return None,
            Medium::Fresh => kraken_dynamics::hydro::FRESH_WATER_DENSITY,
            Medium::Sea => kraken_dynamics::hydro::SEA_WATER_DENSITY,
        };
        Some(kraken_dynamics::Water { density: self.density.unwrap_or(density) })
    }

    fn validate(&self) -> Result<()> {
        if let Some(d) = self.density {
            check(d.is_finite() && (900.0..=1100.0).contains(&d), "water.density", d, "in 900..=1100 kg/m³")?;
        }
        if self.medium == Medium::Air && (self.density.is_some() || self.hydro.is_some()) {
            bail!("water.density / water.hydro: the arm is in air; set water.medium = \"fresh\" or \"sea\"");
        }
        Ok(())
    }
}

named_enum!(
    /// `[base] kind`.
    BaseKind, "base.kind", {
    /// A fixed base (the lab; an ROV sitting on the seabed).
    Fixed => "fixed",
    /// An ROV that moves: the cycle reads its IMU and subtracts the base's motion.
    Imu => "imu",
});

/// `[base]`: the arm's base, and what an IMU sample must satisfy
/// (`kraken_control::base_motion::BaseMotionConfig`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BaseSection {
    /// Fixed, or read from the IMU.
    pub kind: BaseKind,
    /// Reads in a row that may find the IMU's counter unchanged.
    pub stale_reads: u32,
    /// Largest departure of the IMU's gravity from 9.81 m/s² (m/s²).
    pub gravity_tolerance: f64,
    /// Largest specific force (m/s²).
    pub max_specific_force: f64,
    /// Largest angular rate (rad/s).
    pub max_angular_rate: f64,
}

impl Default for BaseSection {
    fn default() -> Self {
        let c = kraken_control::base_motion::BaseMotionConfig::ROV;
        Self {
            kind: BaseKind::Fixed,
            stale_reads: c.stale_reads,
            gravity_tolerance: c.gravity_tolerance,
            max_specific_force: c.max_specific_force,
            max_angular_rate: c.max_angular_rate,
        }
    }
}

impl BaseSection {
    /// The IMU's limits for the controller.
    pub fn imu_config(&self) -> kraken_control::base_motion::BaseMotionConfig {
        kraken_control::base_motion::BaseMotionConfig {
            stale_reads: self.stale_reads,
            gravity_tolerance: self.gravity_tolerance,
            max_specific_force: self.max_specific_force,
            max_angular_rate: self.max_angular_rate,
        }
    }

    fn validate(&self, backend: Backend) -> Result<()> {
        check(self.stale_reads <= 100, "base.stale_reads", self.stale_reads, "in 0..=100")?;
        for (v, key, lo, hi, range) in [
            (self.gravity_tolerance, "base.gravity_tolerance", 0.05, 5.0, "in 0.05..=5 m/s²"),
            (self.max_specific_force, "base.max_specific_force", 10.0, 200.0, "in 10..=200 m/s²"),
            (self.max_angular_rate, "base.max_angular_rate", 0.1, 20.0, "in 0.1..=20 rad/s"),
        ] {
            check(v.is_finite() && (lo..=hi).contains(&v), key, v, range)?;
        }
        if self.kind == BaseKind::Imu && backend != Backend::Sim {
            bail!(
                "base.kind = \"imu\": this build has no IMU driver for the hardware backend yet; only the simulated arm's IMU (hal.backend = \"sim\")"
            );
        }
        Ok(())
    }
}

named_enum!(
    /// `[gripper] kind`.
    GripperKind, "gripper.kind", {
    /// No gripper.
    None => "none",
    /// The simulated ROV gripper (simulated arm only).
    Sim => "sim",
});

/// `[gripper]`: a gripper axis outside the arm chain, stepped with each cycle.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GripperSection {
    /// Which gripper.
    pub kind: GripperKind,
    /// The fingers' opening at the start (m).
    pub open_m: f64,
    /// Simulated: an object between the fingers from the start, this wide (m).
    pub object_width_m: Option<f64>,
    /// Simulated: its stiffness when squeezed (N/m).
    pub object_stiffness_n_m: f64,
}

impl Default for GripperSection {
    fn default() -> Self {
        Self { kind: GripperKind::None, open_m: 0.08, object_width_m: None, object_stiffness_n_m: 20_000.0 }
    }
}

impl GripperSection {
    /// Within the simulated gripper's stroke; an object only for a simulated one.
    fn validate(&self, backend: Backend) -> Result<()> {
        let stroke = kraken_hal::sim::SimGripperConfig::ROV.max_width_m;
        check(
            self.open_m.is_finite() && (0.0..=stroke).contains(&self.open_m),
            "gripper.open_m",
            self.open_m,
            "within the stroke, 0..=0.1 m",
        )?;
        if let Some(w) = self.object_width_m {
            check(w.is_finite() && w > 0.0 && w < self.open_m, "gripper.object_width_m", w, "in 0..open_m")?;
        }
        check(
            self.object_stiffness_n_m.is_finite() && (1.0..=1e6).contains(&self.object_stiffness_n_m),
            "gripper.object_stiffness_n_m",
            self.object_stiffness_n_m,
            "in 1..=1e6 N/m",
        )?;
        if self.kind == GripperKind::Sim && backend != Backend::Sim {
            bail!(
                "gripper.kind = \"sim\": the simulated gripper goes with the simulated arm (hal.backend = \"sim\")"
            );
        }
        if self.kind == GripperKind::None && self.object_width_m.is_some() {
            bail!("gripper.object_width_m: an object for the simulated gripper, with kind = \"sim\"");
        }
        Ok(())
    }
}

/// `[log]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    /// MCAP file to write; absent: `kraken-YYYYmmdd-HHMMSS.mcap` (the start, UTC) in the
    /// working directory. An existing file is never overwritten: the run is refused.
    pub path: Option<PathBuf>,
    /// `/tf` and `/kraken/markers` per second of controller time (the arm drawn in
    /// Foxglove: `/robot_description` and `/tf_static` once, at the start), computed on the
    /// log's writer thread from the logged joint angles; 0 leaves the robot topics out.
    /// Default 50; at most 500 (every sample).
    pub tf_rate_hz: f64,
}

impl Default for LogSection {
    fn default() -> Self {
        Self { path: None, tf_rate_hz: kraken_telemetry::log::DEFAULT_TF_RATE_HZ }
    }
}

impl LogSection {
    fn validate(&self) -> Result<()> {
        let max = kraken_telemetry::log::MAX_TF_RATE_HZ;
        check(
            self.tf_rate_hz == 0.0 || (self.tf_rate_hz > 0.0 && self.tf_rate_hz <= max),
            "log.tf_rate_hz",
            self.tf_rate_hz,
            &format!("0 (no robot topics) or a rate in (0, {max}] Hz"),
        )
    }

    /// The log's path for a run that starts at `now`: `path`, or the name that carries the
    /// start time (with `-2`, `-3`, ... when a run in the same second took it).
    pub fn path_at(&self, now: jiff::Timestamp) -> PathBuf {
        if let Some(p) = &self.path {
            return p.clone();
        }
        let stem = format!("kraken-{}", now.strftime("%Y%m%d-%H%M%S"));
        (1..)
            .map(|k| PathBuf::from(if k == 1 { format!("{stem}.mcap") } else { format!("{stem}-{k}.mcap") }))
            .find(|p| !p.exists())
            .expect("an unused name")
    }
}

/// `[loop]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LoopSection {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Ask for SCHED_FIFO and mlockall.
    pub realtime: bool,
    /// SCHED_FIFO priority.
    pub priority: i32,
    /// CPU to pin the loop to (the log writer and relay threads are kept off it).
    pub cpu: Option<usize>,
    /// Hold `/dev/cpu_dma_latency` at 0 while running in real time.
    pub cpu_dma_latency: bool,
    /// How the loop waits for its deadline.
    pub wake: WakeKind,
    /// Hybrid wake: how long before the deadline the loop stops sleeping and spins (us).
    pub spin_us: f64,
}

impl Default for LoopSection {
    fn default() -> Self {
        Self {
            rate_hz: 500.0,
            realtime: true,
            priority: 50,
            cpu: None,
            cpu_dma_latency: true,
            wake: WakeKind::Sleep,
            spin_us: 450.0,
        }
    }
}

named_enum!(
    /// `[loop] wake`: how the loop waits for each deadline.
    WakeKind, "loop.wake", {
    /// Sleep until the deadline (clock_nanosleep): no CPU while waiting, the host's
    /// wake-up latency in the tail.
    Sleep => "sleep",
    /// Sleep until `spin_us` before the deadline, then spin on the clock: on time, at the
    /// CPU cost of the spin (`spin_us` per period).
    Hybrid => "hybrid",
});

/// `[telemetry]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetrySection {
    /// iceoryx2 instance name (services `kraken/<instance>/...`).
    pub instance: String,
}

impl Default for TelemetrySection {
    fn default() -> Self {
        Self { instance: "default".into() }
    }
}

impl Config {
    /// The embedded default, `kraken-ctl` without `--config`: [`Config::default`] on the
    /// simulated arm, waking hybrid at the default `spin_us` (450 us). On this project's
    /// 2-core VM that is what wakes the loop within 20 us at the 99.9th percentile (1 us
    /// measured, sleep: 114 us) for 21 % of a core (docs/realtime.md). A configuration file
    /// keeps `wake = "sleep"` unless it says otherwise: on a PREEMPT_RT target with an
    /// isolated CPU sleeping is usually on time, and the spin's CPU is the file's choice.
    pub fn embedded() -> Self {
        Self { run_loop: LoopSection { wake: WakeKind::Hybrid, ..LoopSection::default() }, ..Self::default() }
    }

    /// Read and check a file.
    ///
    /// # Errors
    /// Unreadable file, TOML error (with the key and line), or a value out of range.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("bad config {}", path.display()))
    }

    /// Parse and check TOML text.
    ///
    /// # Errors
    /// As [`Config::load`].
    pub fn parse(text: &str) -> Result<Self> {
        let mut cfg: Config = toml::from_str(text)?;
        // `[model] urdf` alone: the built-in model a config without `[model]` runs is not
        // also named (that would read as both given).
        let table: toml::Table = toml::from_str(text)?;
        let named = table.get("model").and_then(|m| m.get("name")).is_some();
        if cfg.model.urdf.is_some() && !named {
            cfg.model.name = None;
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every value that has a range.
    ///
    /// # Errors
    /// The first key out of range, named.
    pub fn validate(&self) -> Result<()> {
        self.controller.validate()?;
        self.safety.validate()?;
        self.operator.validate(self.run_loop.rate_hz)?;
        self.scenario.validate()?;
        self.gripper.validate(self.hal.backend)?;
        self.water.validate()?;
        self.base.validate(self.hal.backend)?;
        self.sim.validate_motion()?;
        self.validate_sensor_and_encoders()?;
        if self.hal.backend == Backend::Jr3Q8 && self.hal.q8_pci.is_none() {
            bail!("hal.q8_pci: the PCI address of the Q8 card is needed with backend = \"jr3-q8\"");
        }
        self.run_loop.validate()?;
        self.model.validate()?;
        self.log.validate()?;
        check(!self.telemetry.instance.is_empty(), "telemetry.instance", "\"\"", "a non-empty name")?;
        Ok(())
    }

    /// `[sensor]`, `[encoders]` and the simulated hardware's own mounting and encoders.
    fn validate_sensor_and_encoders(&self) -> Result<()> {
        let sn = &self.sensor;
        let xyz_ok = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && x.abs() <= 5.0);
        let rpy_ok = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && x.abs() <= core::f64::consts::TAU);
        check_debug(xyz_ok(&sn.mounting_xyz), "sensor.mounting_xyz", sn.mounting_xyz, "finite, within 5 m")?;
        check_debug(
            rpy_ok(&sn.mounting_rpy),
            "sensor.mounting_rpy",
            sn.mounting_rpy,
            "finite, within 2 pi rad",
        )?;
        let sim = &self.sim;
        check_debug(xyz_ok(&sim.sensor_xyz), "sim.sensor_xyz", sim.sensor_xyz, "finite, within 5 m")?;
        check_debug(rpy_ok(&sim.sensor_rpy), "sim.sensor_rpy", sim.sensor_rpy, "finite, within 2 pi rad")?;
        let e = &self.encoders;
        for &v in e.counts_per_rev.values() {
            check_debug(v.is_finite() && v >= 1.0, "encoders.counts_per_rev", v, "a count of at least 1")?;
        }
        for (key, g) in [("encoders.sign", &e.sign), ("sim.encoder_sign", &sim.encoder_sign)] {
            for &v in g.values() {
                check_debug(v == 1.0 || v == -1.0, key, v, "1 or -1")?;
            }
        }
        let angle_ok = |v: f64| v.is_finite() && v.abs() <= 100.0;
        for (key, g) in [
            ("encoders.offset_rad", e.offset_rad.as_ref()),
            ("encoders.home_rad", e.home_rad.as_ref()),
            ("sim.encoder_offset_rad", Some(&sim.encoder_offset_rad)),
        ] {
            for &v in g.map(PerJoint::values).unwrap_or_default() {
                check_debug(angle_ok(v), key, v, "a finite angle within 100 rad")?;
            }
        }
        e.validate_reference()
    }
}

/// `Ok` when `ok`, else the error `key = v: must be range`.
fn check(ok: bool, key: &str, v: impl std::fmt::Display, range: &str) -> Result<()> {
    if ok { Ok(()) } else { bail!("{key} = {v}: must be {range}") }
}

/// [`check`] with the value in its `Debug` form (lists, and numbers as TOML would not
/// spell them: `1e20`).
fn check_debug(ok: bool, key: &str, v: impl std::fmt::Debug, range: &str) -> Result<()> {
    check(ok, key, format_args!("{v:?}"), range)
}

impl ControllerSection {
    /// Every gain within its range.
    fn validate(&self) -> Result<()> {
        for (v, key, lo, hi, range) in [
            (self.mass, "controller.mass", 0.01, 100.0, "in 0.01..=100"),
            (self.stiffness, "controller.stiffness", 0.0, 10_000.0, "in 0..=10000"),
            (self.damping_ratio, "controller.damping_ratio", 0.3, 5.0, "in 0.3..=5"),
            (self.impedance_stiffness, "controller.impedance_stiffness", 0.0, 5000.0, "in 0..=5000"),
            (self.impedance_damping, "controller.impedance_damping", 0.0, 500.0, "in 0..=500"),
            (self.rotational_inertia, "controller.rotational_inertia", 0.01, 100.0, "in 0.01..=100"),
            (self.rotational_stiffness, "controller.rotational_stiffness", 0.0, 10_000.0, "in 0..=10000"),
            (self.rotational_damping_ratio, "controller.rotational_damping_ratio", 0.3, 5.0, "in 0.3..=5"),
            (
                self.impedance_rotational_stiffness,
                "controller.impedance_rotational_stiffness",
                0.0,
                500.0,
                "in 0..=500",
            ),
            (
                self.impedance_rotational_damping,
                "controller.impedance_rotational_damping",
                0.0,
                50.0,
                "in 0..=50",
            ),
            (self.null_inertia, "controller.null_inertia", 0.01, 100.0, "in 0.01..=100"),
            (self.null_stiffness, "controller.null_stiffness", 0.0, 10_000.0, "in 0..=10000"),
            (self.null_damping_ratio, "controller.null_damping_ratio", 0.3, 5.0, "in 0.3..=5"),
            (self.force_feedforward, "controller.force_feedforward", 0.0, 1.0, "in 0..=1"),
            (self.null_limit_zone_rad, "controller.null_limit_zone_rad", 0.0, 1.0, "in 0..=1"),
        ] {
            check(v.is_finite() && (lo..=hi).contains(&v), key, v, range)?;
        }
        check(
            self.collision_force_n.is_finite() && self.collision_force_n > 0.0,
            "controller.collision_force_n",
            self.collision_force_n,
            "> 0",
        )?;
        for (key, g) in [("controller.kp", &self.kp), ("controller.kd", &self.kd)] {
            for &v in g.values() {
                check(v.is_finite() && (0.0..=100_000.0).contains(&v), key, v, "in 0..=100000")?;
            }
        }
        Ok(())
    }
}

impl ScenarioSection {
    /// The keys each kind needs, given only with that kind, within their ranges.
    fn validate(&self) -> Result<()> {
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

impl EncoderSection {
    /// The angle reference: `offset_rad`, or `zero_counts` with `home_rad`, or neither.
    fn validate_reference(&self) -> Result<()> {
        match (&self.offset_rad, &self.zero_counts, &self.home_rad) {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => bail!(
                "encoders.offset_rad: give either offset_rad (the angle at zero counts) or the homing \
                 reference zero_counts + home_rad, not both"
            ),
            (None, Some(_), None) => {
                bail!("encoders.home_rad: zero_counts needs the home pose's angles (home_rad)")
            }
            (None, None, Some(_)) => {
                bail!("encoders.zero_counts: home_rad needs the counts read at the home pose (zero_counts)")
            }
            _ => {}
        }
        if let Some(PerJointCounts::Each(z)) = &self.zero_counts {
            check_debug(!z.is_empty(), "encoders.zero_counts", z, "one count per joint")?;
        }
        Ok(())
    }
}

impl LoopSection {
    /// Rate and priority within range.
    fn validate(&self) -> Result<()> {
        check(
            self.rate_hz.is_finite() && (10.0..=4000.0).contains(&self.rate_hz),
            "loop.rate_hz",
            self.rate_hz,
            "in 10..=4000",
        )?;
        check((1..=99).contains(&self.priority), "loop.priority", self.priority, "in 1..=99")?;
        let period_us = 1e6 / self.rate_hz;
        check(
            self.spin_us.is_finite() && self.spin_us > 0.0 && self.spin_us < period_us,
            "loop.spin_us",
            self.spin_us,
            &format!("more than 0 and less than the period ({period_us:.0} us)"),
        )
    }

    /// The spin window of a hybrid wake, `None` when the loop sleeps.
    pub fn spin(&self) -> Option<std::time::Duration> {
        (self.wake == WakeKind::Hybrid).then(|| std::time::Duration::from_secs_f64(self.spin_us * 1e-6))
    }
}

impl ModelSection {
    /// A built-in model's name or a URDF file, not both.
    fn validate(&self) -> Result<()> {
        match (&self.name, &self.urdf) {
            (Some(_), Some(_)) => bail!("model: give either name or urdf, not both"),
            (None, None) => bail!("model: give name (a built-in model) or urdf (a file)"),
            (Some(n), None) => check(
                kraken_dynamics::models::BUILTIN_MODELS.contains(&n.as_str()),
                "model.name",
                n,
                &format!("one of {:?}", kraken_dynamics::models::BUILTIN_MODELS),
            ),
            (None, Some(_)) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_config_is_the_lab_arm_in_simulation() {
        let c = Config::parse("").unwrap();
        assert_eq!(c.model.name.as_deref(), Some("lab_2dof"));
        assert_eq!(c.hal.backend, Backend::Sim);
        assert_eq!(c.run_loop.rate_hz, 500.0);
    }

    #[test]
    fn bad_configs_name_the_key() {
        let e = format!("{:#}", Config::parse("[controller]\nstifness = 3").unwrap_err());
        assert!(e.contains("stifness"), "{e}");
        let e = format!("{:#}", Config::parse("[controller]\nstiffness = -3.0").unwrap_err());
        assert!(e.contains("controller.stiffness"), "{e}");
        let e = format!("{:#}", Config::parse("[controller]\nmode = \"dance\"").unwrap_err());
        assert!(e.contains("controller.mode"), "{e}");
        let e = format!("{:#}", Config::parse("[model]\nname = \"octopus\"").unwrap_err());
        assert!(e.contains("model.name"), "{e}");
        // A URDF alone is the model; naming a built-in one too is refused.
        let c = Config::parse("[model]\nurdf = \"arm.urdf\"").unwrap();
        assert_eq!((c.model.name, c.model.urdf), (None, Some("arm.urdf".into())));
        let e =
            format!("{:#}", Config::parse("[model]\nname = \"lab_2dof\"\nurdf = \"a.urdf\"").unwrap_err());
        assert!(e.contains("either name or urdf"), "{e}");
        let e = format!("{:#}", Config::parse("[loop]\nrate_hz = \"fast\"").unwrap_err());
        assert!(e.contains("rate_hz"), "{e}");
        let e = format!("{:#}", Config::parse("[hal]\nbackend = \"jr3-q8\"").unwrap_err());
        assert!(e.contains("hal.q8_pci"), "{e}");
        let e = format!("{:#}", Config::parse("[controller]\nkp = [1.0, nan]").unwrap_err());
        assert!(e.contains("controller.kp"), "{e}");
        let e = format!("{:#}", Config::parse("[scenario]\nkind = \"excitation\"").unwrap_err());
        assert!(e.contains("scenario.trajectory"), "{e}");
        let e = format!("{:#}", Config::parse("[scenario]\ntrajectory = \"e.toml\"").unwrap_err());
        assert!(e.contains("scenario.trajectory"), "{e}");
        let ok = Config::parse("[scenario]\nkind = \"excitation\"\ntrajectory = \"e.toml\"").unwrap();
        assert_eq!(ok.scenario.trajectory.as_deref(), Some(Path::new("e.toml")));
    }

    fn err(text: &str) -> String {
        format!("{:#}", Config::parse(text).unwrap_err())
    }

    #[test]
    fn sensor_filter_is_chosen_and_a_bad_stage_is_named() {
        assert_eq!(Config::parse("").unwrap().sensor.filter_stage(), FilterStage::F2);
        let c = Config::parse("[sensor]\nfilter = \"F4\"").unwrap();
        assert_eq!(c.sensor.filter_stage(), FilterStage::F4);
        for bad in ["\"F7\"", "\"2\"", "\"\"", "3"] {
            let e = err(&format!("[sensor]\nfilter = {bad}"));
            assert!(e.contains("sensor.filter") || e.contains("filter"), "{bad}: {e}");
        }
        assert!(err("[sensor]\nfilter = \"F9\"").contains("sensor.filter"));
        assert!(err("[sensor]\nfiltre = \"F3\"").contains("filtre"));
    }

    /// The wake mode by name; the spin window within the period.
    #[test]
    fn the_wake_mode_and_its_spin_are_checked() {
        let c = Config::parse("").unwrap();
        assert_eq!((c.run_loop.wake, c.run_loop.spin()), (WakeKind::Sleep, None));
        // The embedded default wakes hybrid at 450 us, and is valid.
        let e = Config::embedded();
        assert_eq!(e.run_loop.spin(), Some(std::time::Duration::from_micros(450)));
        assert!(e.validate().is_ok());
        assert_eq!(Config { run_loop: LoopSection::default(), ..e }, Config::default());
        let c = Config::parse("[loop]\nwake = \"hybrid\"\nspin_us = 300.0").unwrap();
        assert_eq!(c.run_loop.spin(), Some(std::time::Duration::from_micros(300)));
        assert!(err("[loop]\nwake = \"spin\"").contains("loop.wake"));
        for bad in ["0.0", "-5.0", "2000.0", "nan"] {
            assert!(
                err(&format!("[loop]\nwake = \"hybrid\"\nspin_us = {bad}")).contains("loop.spin_us"),
                "{bad}"
            );
        }
        assert!(err("[loop]\nrate_hz = 1000.0\nspin_us = 1500.0").contains("less than the period (1000 us)"));
    }

    /// The delay-consistent estimate is on from F3 by default (where it wins), forced by
    /// "on" or "off"; the tare waits 1.5 / cut-off for the stage to settle.
    #[test]
    fn delay_consistency_and_the_tare_follow_the_stage() {
        let at = |stage: &str, dc: &str| {
            let c = Config::parse(&format!("[sensor]\nfilter = \"{stage}\"\n{dc}")).unwrap();
            (c.sensor.delay_consistent(), c.sensor.tare_settle_cycles(0.002))
        };
        assert_eq!(at("F2", ""), (false, 50));
        assert_eq!(at("F3", ""), (true, 50));
        assert_eq!(at("F4", ""), (true, 96));
        assert_eq!(at("F6", "delay_consistent = \"off\""), (false, 1536));
        assert_eq!(at("F0", "delay_consistent = \"on\""), (true, 50));
        assert_eq!(at("F4", "delay_consistent = false"), (false, 96));
        assert_eq!(at("F1", "delay_consistent = true"), (true, 50));
        assert!(err("[sensor]\ndelay_consistent = 1").contains("sensor.delay_consistent"));
        assert!(err("[sensor]\ndelay_consistent = \"maybe\"").contains("\"auto\""));
    }

    /// The feed-forward by name; obstacles checked key by key, at most four.
    #[test]
    fn feedforward_and_obstacles_are_checked() {
        assert_eq!(Config::parse("").unwrap().controller.feedforward, Feedforward::Gravity);
        let c = Config::parse("[controller]\nfeedforward = \"inverse-dynamics\"").unwrap();
        assert_eq!(c.controller.feedforward, Feedforward::InverseDynamics);
        assert!(err("[controller]\nfeedforward = \"all\"").contains("controller.feedforward"));
        let wall =
            "[[sim.obstacles]]\npoint_m = [0.0, 0.5, 0.0]\nnormal = [0.0, -2.0, 0.0]\nstiffness_n_m = 10.0\n";
        let c = Config::parse(wall).unwrap();
        let o = c.sim.obstacles[0].obstacle(0, 1, [0.0; 3]).unwrap();
        assert_eq!((o.link, o.stiffness, o.damping), (1, 10.0, 0.5));
        assert!((o.normal_base - nalgebra::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((o.offset_m + 0.5).abs() < 1e-12, "the plane through point_m: {}", o.offset_m);
        assert!(c.sim.obstacles[0].obstacle(0, 0, [0.0; 3]).is_ok());
        let beyond = Config::parse(&format!("{wall}link = 5\n")).unwrap();
        assert!(
            format!("{:#}", beyond.sim.obstacles[0].obstacle(0, 1, [0.0; 3]).unwrap_err())
                .contains("link = 5")
        );
        for (bad, key) in [
            ("normal = [0.0, 0.0, 0.0]", "normal = [0.0, -2.0, 0.0]"),
            ("stiffness_n_m = -1.0", "stiffness_n_m = 10.0"),
            ("point_m = [0.0, nan, 0.0]", "point_m = [0.0, 0.5, 0.0]"),
        ] {
            let e = err(&wall.replace(key, bad));
            let field = bad.split(' ').next().unwrap();
            assert!(e.contains(&format!("sim.obstacles[0].{field}")), "{bad}: {e}");
        }
        assert!(err(&wall.repeat(5)).contains("at most 4"));
        assert!(err(&format!("{wall}depth = 1.0\n")).contains("depth"));
    }

    /// Every stage by its name, lower case too; anything else refused naming the key, the
    /// value and the stages it may be.
    #[test]
    fn sensor_filter_is_a_stage_name_and_a_bad_one_names_the_key_and_the_stages() {
        for stage in FilterStage::ALL {
            for name in [stage.name().to_owned(), stage.name().to_lowercase()] {
                let c = Config::parse(&format!("[sensor]\nfilter = {name:?}")).unwrap();
                assert_eq!(c.sensor.filter_stage(), stage, "{name}");
            }
        }
        for bad in ["F7", "F", "f-2", " F2", "F2 "] {
            let e = err(&format!("[sensor]\nfilter = {bad:?}"));
            assert!(e.contains(&format!("sensor.filter = {bad:?}: must be one of F0..F6")), "{bad}: {e}");
        }
    }

    #[test]
    fn the_tf_rate_is_off_or_a_rate_up_to_the_sample_rate() {
        assert_eq!(Config::parse("").unwrap().log.tf_rate_hz, 50.0);
        for ok in ["0", "0.5", "100", "500"] {
            assert!(Config::parse(&format!("[log]\ntf_rate_hz = {ok}")).is_ok(), "{ok}");
        }
        for bad in ["-1", "501", "nan", "inf"] {
            let e = err(&format!("[log]\ntf_rate_hz = {bad}"));
            assert!(e.contains("log.tf_rate_hz") && e.contains("must be 0 (no robot topics)"), "{bad}: {e}");
        }
    }

    /// URDF rpy: `R = Rz(yaw) Ry(pitch) Rx(roll)`, checked against the product of the three
    /// elementary rotations written out.
    #[test]
    fn mounting_rpy_is_the_urdf_convention() {
        let c =
            Config::parse("[sensor]\nmounting_xyz = [0.01, -0.02, 0.03]\nmounting_rpy = [0.3, -0.5, 1.2]")
                .unwrap();
        let (r, p, y) = (0.3_f64, -0.5_f64, 1.2_f64);
        let rx = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos());
        let ry = nalgebra::Matrix3::new(p.cos(), 0.0, p.sin(), 0.0, 1.0, 0.0, -p.sin(), 0.0, p.cos());
        let rz = nalgebra::Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0);
        let pose = c.sensor.sensor_in_base();
        assert!((pose.rotation.matrix() - rz * ry * rx).norm() < 1e-12);
        assert_eq!(pose.translation.vector, kraken_dynamics::Vec3::new(0.01, -0.02, 0.03));
        assert!(err("[sensor]\nmounting_rpy = [0.0, nan, 0.0]").contains("sensor.mounting_rpy"));
        assert!(err("[sensor]\nmounting_xyz = [0.0, 0.0, 9.0]").contains("sensor.mounting_xyz"));
        assert!(err("[sensor]\nmounting_xyz = [0.0, 0.0]").contains("mounting_xyz"));
        assert!(err("[sim]\nsensor_rpy = [0.0, 0.0, inf]").contains("sim.sensor_rpy"));
    }

    /// The homing reference: at the home pose the counts read `zero_counts` and the angles
    /// are `home_rad`; a quarter turn of counts later a -1 joint is a quarter turn lower.
    #[test]
    fn encoder_homing_gives_the_home_angles_at_the_home_counts() {
        let c = Config::parse(
            "[encoders]\nsign = [1, -1]\nzero_counts = [1000, -2000]\nhome_rad = [0.0, 1.5]\ncounts_per_rev = 800000",
        )
        .unwrap();
        let s = c.encoders.scales(2).unwrap();
        assert!((s[0].angle_rad(1000) - 0.0).abs() < 1e-12);
        assert!((s[1].angle_rad(-2000) - 1.5).abs() < 1e-12);
        assert!((s[1].angle_rad(-2000 + 200_000) - (1.5 - core::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert!((s[0].angle_rad(1000 + 400_000) - core::f64::consts::PI).abs() < 1e-12);
        // offset_rad is the angle at zero counts.
        let c = Config::parse("[encoders]\noffset_rad = [0.25, -1.0]").unwrap();
        let s = c.encoders.scales(2).unwrap();
        assert_eq!((s[0].angle_rad(0), s[1].angle_rad(0)), (0.25, -1.0));
        // The default: angles from the power-on (zero) counts, FHA-8C-100 resolution.
        let s = Config::parse("").unwrap().encoders.scales(2).unwrap();
        assert_eq!(s[1], EncoderScale::FHA8C_100);
    }

    #[test]
    fn bad_encoder_keys_are_named() {
        assert!(err("[encoders]\nsign = [1, 0.5]").contains("encoders.sign"));
        assert!(err("[encoders]\ncounts_per_rev = 0").contains("encoders.counts_per_rev"));
        assert!(err("[encoders]\noffset_rad = [0.0, nan]").contains("encoders.offset_rad"));
        assert!(err("[encoders]\nzero_counts = [1, 2]").contains("encoders.home_rad"));
        assert!(err("[encoders]\nhome_rad = [1, 2]").contains("encoders.zero_counts"));
        let both = err("[encoders]\noffset_rad = 0.1\nzero_counts = 0\nhome_rad = 0.0");
        assert!(both.contains("encoders.offset_rad"), "{both}");
        assert!(err("[encoders]\nzero_counts = [0.5, 1]\nhome_rad = 0.0").contains("zero_counts"));
        assert!(err("[sim]\nencoder_sign = 2").contains("sim.encoder_sign"));
        let c = Config::parse("[encoders]\nsign = [1, -1, 1]").unwrap();
        let e = format!("{:#}", c.encoders.scales(2).unwrap_err());
        assert!(e.contains("encoders.sign: 3 values for a 2-joint arm"), "{e}");
        let c = Config::parse("[encoders]\nzero_counts = [1, 2, 3]\nhome_rad = 0.0").unwrap();
        assert!(format!("{:#}", c.encoders.scales(2).unwrap_err()).contains("encoders.zero_counts"));
    }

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

    /// `[gripper]`: its opening within the stroke, an object narrower than it and only for
    /// the simulated gripper, which goes with the simulated arm; a script's gripper step
    /// takes its value.
    #[test]
    fn gripper_section_is_checked() {
        let ok = Config::parse("[gripper]\nkind = \"sim\"\nobject_width_m = 0.03").unwrap();
        assert_eq!((ok.gripper.kind, ok.gripper.object_width_m), (GripperKind::Sim, Some(0.03)));
        for (text, expect) in [
            ("[gripper]\nkind = \"sim\"\nopen_m = 0.5", "gripper.open_m = 0.5"),
            ("[gripper]\nkind = \"sim\"\nobject_width_m = 0.09", "gripper.object_width_m = 0.09"),
            ("[gripper]\nobject_width_m = 0.03", "with kind = \"sim\""),
            ("[gripper]\nkind = \"hydraulic\"", "gripper.kind = \"hydraulic\""),
            (
                "[gripper]\nkind = \"sim\"\n[hal]\nbackend = \"jr3-q8\"\nq8_pci = \"0000:04:00.0\"",
                "goes with the simulated arm",
            ),
            (
                "[scenario]\nkind = \"script\"\n[[scenario.steps]]\nat_s = 0.0\ngripper = \"grip\"",
                "scenario.steps[1].value",
            ),
            (
                "[scenario]\nkind = \"script\"\n[[scenario.steps]]\nat_s = 0.0\ngripper = \"release\"\nvalue = 1.0",
                "a release takes no value",
            ),
        ] {
            let e = err(text);
            assert!(e.contains(expect), "{text:?}: {e}");
        }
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

    /// The fields serde expects where `unknown_key` is refused: its own list, from the
    /// error message of `deny_unknown_fields` ("expected one of `a`, `b`").
    fn fields_expected(toml_text: &str) -> Vec<String> {
        let e = toml::from_str::<Config>(toml_text).unwrap_err().to_string();
        let list = e.split("expected").nth(1).unwrap_or_else(|| panic!("no field list in: {e}"));
        list.split('`').skip(1).step_by(2).map(str::to_owned).collect()
    }

    #[test]
    fn the_full_example_names_every_key() {
        let text = include_str!("../../../examples/full.toml");
        // Valid as it stands: every value in range, the keys of one backend and mode.
        Config::parse(text).unwrap();
        let table: toml::Table = toml::from_str(text).unwrap();
        // Each key given, or shown commented out (`# key = ...`), in its section.
        let named = |section: &str, key: &str| {
            let mut inside = false;
            text.lines().any(|line| {
                let l = line.trim_start_matches('#').trim();
                if l.starts_with('[') {
                    let name = l.trim_matches(|c| c == '[' || c == ']').split(']').next().unwrap_or("");
                    // A table or array of tables under the section names its key.
                    if name == format!("{section}.{key}") {
                        return true;
                    }
                    inside = name == section || name.starts_with(&format!("{section}."));
                }
                inside && (l.starts_with(&format!("{key} =")) || l.starts_with(&format!("{key}=")))
            })
        };
        let sections = fields_expected("unknown_key = 1");
        assert!(sections.len() >= 10, "{sections:?}");
        let mut missing = Vec::new();
        for section in &sections {
            if !table.contains_key(section) {
                missing.push(format!("[{section}]"));
                continue;
            }
            if !table[section].is_table() {
                continue;
            }
            for key in fields_expected(&format!("[{section}]\nunknown_key = 1")) {
                if !named(section, &key) {
                    missing.push(format!("{section}.{key}"));
                }
            }
        }
        assert!(missing.is_empty(), "examples/full.toml lacks {missing:?}");
    }
}
