//! `[controller]`, `[safety]` and `[operator]`: control law, gains, stops and heartbeat.
//!
//! The control law and its gains, how stops are carried out and what the supervisor
//! checks beyond the model's limits, and the operator station's heartbeat.

use super::values::{AxesSetting, InteractionSetting, ModeSetting, PerJoint, Setting, named_enum};
use super::{check, check_debug};
use anyhow::Result;
use kraken_control::{CartesianAxes, InteractionPoint, Mode};
use serde::Deserialize;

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
            mode: Setting(Mode::CartesianAdmittance),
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
            axes: Setting(CartesianAxes::Auto),
            interaction: Setting(InteractionPoint::Tool),
            force_feedforward: 0.0,
            posture: None,
            null_limit_zone_rad: 0.2,
        }
    }
}

impl ControllerSection {
    /// Every gain within its range.
    pub(super) fn validate(&self) -> Result<()> {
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
    pub(super) fn validate(&self) -> Result<()> {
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
        // Against each joint's range once the model is known (`run::settings::controller_config`).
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
    pub(super) fn validate(&self, rate_hz: f64) -> Result<()> {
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
