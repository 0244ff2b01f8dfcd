//! Everything the cycle is configured with, and the thesis' lab settings.

#[cfg(doc)]
use super::{Command, Controller};
use crate::admittance::{AdmittanceLimits, AxisParams};
use crate::base_motion::BaseMotionConfig;
use crate::cartesian::CartesianAxes;
use crate::impedance::{ImpedanceLimits, ImpedanceParams};
use crate::interaction::InteractionPoint;
use crate::safety::{Heartbeat, StopCategory};
use crate::stop::StopConfig;
use kraken_dynamics::{BaseMotion, Pose};
use kraken_hal::{DriveModel, FilterStage};

/// Everything the cycle is configured with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerConfig<const N: usize> {
    /// Period (s): 0.002 for 500 Hz.
    pub dt_s: f64,
    /// PD proportional gains (N·m/rad); thesis 1500.
    pub kp: [f64; N],
    /// PD derivative gains (N·m·s/rad); thesis 10.
    pub kd: [f64; N],
    /// Add the model's gravity torques to the PD output.
    pub gravity_compensation: bool,
    /// Delay-consistent estimation: the model's predicted base wrench through a replica of
    /// the JR3 stages up to this one (the stage the sensor is read at) before it is
    /// compared with the reading ([`crate::delay`]); `None`, compared as it is.
    pub sensor_filter_replica: Option<FilterStage>,
    /// Add the model's inertial and friction torques along the reference to the PD output
    /// (computed torque feed-forward, `M(q) qdd_d + C(q, qd_d) qd_d` with the water's added
    /// mass and drag, plus the joints' friction `fv qd_d + fc sign(qd_d)`): the PD then
    /// corrects only what the model misses. Not under admittance (its reference moves with
    /// the estimated force's noise). Off in the thesis.
    pub inertia_feedforward: bool,
    /// Drive model per joint (torque to volts).
    pub drives: [DriveModel; N],
    /// Bandwidth of the joint estimator of the PD loop (Hz).
    pub estimator_bandwidth_hz: f64,
    /// Bandwidth of the joint estimator of the model's own-motion terms (Hz).
    pub model_bandwidth_hz: f64,
    /// Cut-off of the low-pass on the external force before the admittance (Hz): the
    /// admittance lives below a few hertz, the position loop's own ringing (tens of hertz)
    /// and encoder noise should not drive it.
    pub force_filter_hz: f64,
    /// Pose of the F/T sensor in the base frame.
    pub sensor_in_base: Pose,
    /// Gravity and base motion the model assumes on a fixed base ([`Controller::step`]);
    /// on a moving base ([`Controller::step_on_moving_base`]) the IMU's estimate replaces it.
    pub base: BaseMotion,
    /// What an IMU sample on a moving base must satisfy.
    pub imu: BaseMotionConfig,
    /// Cartesian admittance per translational axis (kg, N/m, damping ratio).
    pub cartesian: AxisParams,
    /// Cartesian admittance per rotational axis (kg·m², N·m/rad, damping ratio), where the
    /// arm controls the tool's orientation ([`ControllerConfig::cartesian_axes`]).
    pub rotational: AxisParams,
    /// The tool directions Cartesian admittance and impedance control: `Auto` (the
    /// default) is the pose for 6 joints or more, the position for fewer.
    pub cartesian_axes: CartesianAxes,
    /// The null space of the tool's pose, on an arm of more than 6 joints under Cartesian
    /// admittance at the tool: a joint-space admittance per joint (inertia kg·m², stiffness
    /// N·m/rad toward the posture, damping ratio) driven by the joint torques of a push
    /// located before the last link projected into the null space, so an arm pushed at the
    /// elbow yields there while the tool holds.
    pub null_space: AxisParams,
    /// The posture the null space returns to (rad); `None`: the trajectory's own joints.
    pub posture: Option<[f64; N]>,
    /// Joint-limit avoidance in the null space (rad): its reference keeps every joint this
    /// far inside its soft limits (at most to the middle of a narrow joint), so where the tool's task leaves a joint free the null
    /// space moves it out of this zone (and a push there stops at its edge) before the
    /// soft limit's clamp is needed; 0 turns it off.
    pub null_limit_zone_rad: f64,
    /// Joint admittance per joint.
    pub joint: AxisParams,
    /// Share (0 to 1) of the load the admittance yields to that is fed forward to the
    /// motors as `-Jᵀ W` (joint admittance: its external joint torques), so the position
    /// loop does not bend under it: at 1 the tool moves by the admittance's `F / K` alone,
    /// at 0 (the thesis' law, the default) by that plus the loop's own compliance
    /// `J Kp⁻¹ Jᵀ F`, which a light lab arm makes negligible and the 7-joint arm's lever
    /// arms do not (3 mm and 6 mrad on 2 cm under 10 N with the lab's gains).
    pub force_feedforward: f64,
    /// Allowed admittance parameters and their rate of change.
    pub admittance_limits: AdmittanceLimits,
    /// Locate contacts with the external joint torques too (the model's joint torques less
    /// the torques the drives were commanded over the last period, low-passed like the
    /// wrench): they tell apart the links a line of action passes through. Off for drives
    /// whose torque is not known well; the base sensor alone then.
    pub contact_joint_torques: bool,
    /// Where the Cartesian admittance and the impedance act at the start: the tool, or the
    /// located contact (which needs a surface, [`Controller::set_surface`]);
    /// [`Command::SetInteraction`] changes it.
    pub interaction: InteractionPoint,
    /// Impedance gains at the start.
    pub impedance: ImpedanceParams,
    /// Allowed impedance gains and their rate of change.
    pub impedance_limits: ImpedanceLimits,
    /// External tool force that trips the collision reflex (N).
    pub collision_force_n: f64,
    /// Heaviest payload [`Command::SetPayload`] accepts (kg): what the arm is rated to
    /// hold (the 7-joint model's limits assume 5 kg at full reach).
    pub max_payload_kg: f64,
    /// Largest encoder step in one period (rad) before it is a jump.
    pub max_encoder_step_rad: f64,
    /// Cycles later than half a period, in a row, before it is an overrun fault.
    pub max_late_cycles: u32,
    /// One wake-up later than this many periods is an overrun fault at once (a stall the
    /// periodic timer skips over counts as one late cycle).
    pub max_stall_periods: u32,
    /// Largest distance of a joint from its command while the position loop runs (rad)
    /// before it is a following-error fault.
    pub max_following_error_rad: f64,
    /// The sensor's full scale per axis `[Fx..Mz]` (N, N·m): a finite reading beyond it
    /// is implausible.
    pub sensor_full_scale: [f64; 6],
    /// Largest change of a sensor axis between two samples (N, N·m) a real load makes.
    pub max_wrench_step: [f64; 6],
    /// How stops are carried out and escalate.
    pub stop: StopConfig,
    /// The stop an E-stop calls for: stop 0 (the default) or stop 1 (a cell whose arm must
    /// not drop or coast; a stop 2 is refused).
    pub estop_category: StopCategory,
    /// Peak joint acceleration a set-point move may ask for (rad/s²); its peak speed stays
    /// within [`MOVE_SPEED_SHARE`] of the joint's limit.
    pub move_accel_rad_s2: f64,
    /// Soft limits: the running mode's joint reference is kept this far inside each joint's
    /// position limits (rad), and in impedance a joint past it is pushed back, so the
    /// position-limit fault is the last resort, not the way a push ends.
    pub soft_limit_margin_rad: f64,
    /// The operator station's heartbeat: `None` (the lab: nobody's link to lose), or what
    /// a running mode needs and what its loss calls for.
    pub heartbeat: Option<Heartbeat>,
    /// Cycles a torque or voltage limit may be hit in a row before it is a fault.
    pub max_saturated_cycles: u32,
    /// Cycles averaged for the tare.
    pub tare_cycles: u32,
    /// Readings discarded when a tare begins, while the sensor's own filter settles from
    /// its start (0.1 s by default: the JR3's filters F1 to F3 settle within a few ms; a
    /// slower filter needs more). Without it a heavy arm's tare keeps part of the filter's
    /// rise: the 7-joint arm's bias was 0.5 N off.
    pub tare_settle_cycles: u32,
    /// Joint rates below which the arm counts as at rest for the tare (rad/s).
    pub tare_rest_rad_s: f64,
}

impl<const N: usize> ControllerConfig<N> {
    /// The thesis' lab settings: 500 Hz, PD 1500 / 10 with gravity compensation, SC-610
    /// drives, admittance M = 0.5, K = 3, xi = 1.
    pub fn lab() -> Self {
        let axis = AxisParams { inertia: 0.5, stiffness: 3.0, damping_ratio: 1.0 };
        Self {
            dt_s: 0.002,
            kp: [1500.0; N],
            kd: [10.0; N],
            gravity_compensation: true,
            inertia_feedforward: false,
            sensor_filter_replica: None,
            drives: [DriveModel::SC610_FHA8C; N],
            estimator_bandwidth_hz: 80.0,
            model_bandwidth_hz: 80.0,
            force_filter_hz: 8.0,
            sensor_in_base: Pose::identity(),
            base: BaseMotion::EARTH,
            imu: BaseMotionConfig::ROV,
            cartesian: axis,
            rotational: AxisParams { inertia: 0.05, stiffness: 5.0, damping_ratio: 1.0 },
            cartesian_axes: CartesianAxes::Auto,
            null_space: AxisParams { inertia: 0.5, stiffness: 20.0, damping_ratio: 1.0 },
            posture: None,
            null_limit_zone_rad: 0.2,
            joint: axis,
            force_feedforward: 0.0,
            admittance_limits: AdmittanceLimits::DEFAULT,
            contact_joint_torques: true,
            interaction: InteractionPoint::Tool,
            impedance: ImpedanceParams::uniform(300.0, 30.0, 20.0, 2.0, 1.0),
            impedance_limits: ImpedanceLimits::DEFAULT,
            collision_force_n: 40.0,
            max_payload_kg: 5.0,
            max_encoder_step_rad: 0.05,
            max_late_cycles: 5,
            max_stall_periods: 10,
            max_following_error_rad: 0.2,
            sensor_full_scale: [400.0, 400.0, 800.0, 60.0, 60.0, 60.0],
            max_wrench_step: [200.0, 200.0, 400.0, 30.0, 30.0, 30.0],
            stop: StopConfig::DEFAULT,
            estop_category: StopCategory::Stop0,
            move_accel_rad_s2: 5.0,
            soft_limit_margin_rad: 0.05,
            heartbeat: None,
            max_saturated_cycles: 250,
            tare_cycles: 100,
            tare_settle_cycles: 50,
            tare_rest_rad_s: 0.02,
        }
    }
}

/// Share of a joint's speed limit a set-point move may reach at its peak: the rest is the
/// margin for the admittance on top and for tracking, below the velocity-limit fault.
pub const MOVE_SPEED_SHARE: f64 = 0.8;
