//! One control cycle over the HAL traits: measure, estimate, supervise, control, command.
//!
//! ```text
//! encoders -> g-h-k estimator -> q, qd, qdd ----------------------------+
//! JR3 -> reading - bias - W_model(q, qd, qdd) -> W_ext -> tool force F  |
//!            mode: position   q_cmd = trajectory                        |
//!                  admittance q_cmd = trajectory (+) M x'' + D x' + K x = F
//!                  impedance  tau   = g(q) + J^T (K e + D e')           |
//!                  (Cartesian admittance and impedance at the tool or the contact)
//! PD: tau = Kp (q_cmd - q) + Kd (qd_cmd - qd) + g(q) -> drive model -> volts -> drives
//! supervisor: limits, NaN, sensor, encoders, drives, collision, overruns -> latched fault
//! ```
//!
//! The phases are `Init -> Tare -> Ready -> Running(mode)`, and `Fault` from anywhere; a
//! fault's safe state is to hold the present position or to switch the drives off.

use crate::admittance::{Admittance, AdmittanceLimits, AxisParams, ParamError};
use crate::cartesian::{
    CartesianAxes, TaskAxis, dls, dls_damped, manipulability, orientation_error, singular_damping,
};
use crate::contact::{Contact, ContactLocator, ContactState, LocatorConfig};
use crate::delay::SensorFilterReplica;
use crate::estimate::JointEstimator;
use crate::external::{ExternalEstimate, ExternalWrenchEstimator};
use crate::impedance::LiveImpedance;
pub use crate::impedance::{ImpedanceLimits, ImpedanceParams};
use crate::interaction::{Anchor, DISTAL_RETURN_S, InteractionPoint, REANCHOR_M};
use crate::payload::{Payload, PayloadError};

/// Time constant (s) with which the command follows the null space's reference within the
/// null space (a posture far from the start is approached, not jumped to).
pub const NULL_RETURN_S: f64 = 0.05;

/// Weight of a joint held at the edge of its limit zone in the null-space step, against 1
/// for the others ([`ControllerConfig::null_limit_zone_rad`]): it keeps its edge to within
/// about 1 % of what the posture asks of it.
pub const LIMIT_WEIGHT: f64 = 100.0;
use crate::base_motion::{BaseMotionConfig, BaseMotionFilter};
use crate::safety::{ClearRefused, Fault, FaultSet, Heartbeat, StopCategory, Supervisor};
use crate::stop::{Stop, StopConfig, StopOutput};
use crate::trajectory::{Setpoint, Trajectory};
use kraken_dynamics::geometry::{Geometry, GeometryError};
use kraken_dynamics::{
    BaseMotion, Chain, CycleKinematics, Jacobian, JointVector, Pose, ToolKinematics, Vec3, Wrench,
};
use kraken_hal::imu::{BaseMotionSensor, ImuSample};
use kraken_hal::lowpass::LowPass;
use kraken_hal::{DriveModel, Encoders, Error, ErrorKind, FilterStage, ForceTorqueSensor, MotorDrives};
use nalgebra::{Rotation3, SVector};

/// What the running arm does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Mode {
    /// Follow the trajectory with the PD loop.
    Position = 0,
    /// Joint-space admittance: each joint yields to its external torque.
    JointAdmittance = 1,
    /// Cartesian admittance: the tool yields to the external force.
    CartesianAdmittance = 2,
    /// Cartesian impedance: torque from the tool's motion error, no position loop.
    Impedance = 3,
}

impl Mode {
    /// Every mode, in code order.
    pub const ALL: [Mode; 4] =
        [Mode::Position, Mode::JointAdmittance, Mode::CartesianAdmittance, Mode::Impedance];

    /// The mode's name, as Python and the logs spell it: `position`, `joint_admittance`,
    /// `cartesian_admittance`, `impedance`. [`str::parse`] takes it back (and kebab case,
    /// as kraken-ctl's configuration and host-cli write it).
    pub fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::JointAdmittance => "joint_admittance",
            Self::CartesianAdmittance => "cartesian_admittance",
            Self::Impedance => "impedance",
        }
    }

    /// The mode for people: `position`, `joint admittance`, `Cartesian admittance`,
    /// `impedance` (host-cli monitor, Foxglove).
    pub fn label(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::JointAdmittance => "joint admittance",
            Self::CartesianAdmittance => "Cartesian admittance",
            Self::Impedance => "impedance",
        }
    }

    /// The mode of a code (`Mode as u8`); `None` for another number (255 in a telemetry
    /// sample: not running).
    pub fn from_code(code: u32) -> Option<Mode> {
        Self::ALL.into_iter().find(|m| *m as u32 == code)
    }
}

/// A name that is no mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownMode;

impl core::fmt::Display for UnknownMode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(
            "unknown mode (position, joint_admittance, cartesian_admittance or admittance, impedance)",
        )
    }
}

impl core::error::Error for UnknownMode {}

impl core::str::FromStr for Mode {
    type Err = UnknownMode;

    /// A [`Mode::name`], ASCII case-insensitive, with `-` or `_` between words; also
    /// `admittance` (Cartesian) and `cartesian_impedance`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let is = |canonical: &str| {
            canonical.len() == s.len()
                && canonical
                    .bytes()
                    .zip(s.bytes())
                    .all(|(c, g)| c == if g == b'-' { b'_' } else { g.to_ascii_lowercase() })
        };
        if let Some(m) = Self::ALL.into_iter().find(|m| is(m.name())) {
            return Ok(m);
        }
        if is("admittance") {
            Ok(Self::CartesianAdmittance)
        } else if is("cartesian_impedance") {
            Ok(Self::Impedance)
        } else {
            Err(UnknownMode)
        }
    }
}

/// Where the controller is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Waiting for the first valid measurements.
    Init,
    /// Holding still and averaging the sensor to find its bias.
    Tare,
    /// Tared, holding position, waiting for a start.
    Ready,
    /// Running a mode.
    Running(Mode),
    /// A latched fault; its safe state is in force.
    Fault,
}

impl Phase {
    /// `init`, `tare`, `ready`, `running`, `fault` (Python, the logs, host-cli).
    pub fn name(self) -> &'static str {
        Self::name_of_code(self.code())
    }

    /// The name of a [`Phase::code`]; `unknown` for another number.
    pub fn name_of_code(code: u8) -> &'static str {
        match code {
            0 => "init",
            1 => "tare",
            2 => "ready",
            3 => "running",
            4 => "fault",
            _ => "unknown",
        }
    }

    /// A small integer for telemetry: 0 init, 1 tare, 2 ready, 3 running, 4 fault.
    pub fn code(self) -> u8 {
        match self {
            Self::Init => 0,
            Self::Tare => 1,
            Self::Ready => 2,
            Self::Running(_) => 3,
            Self::Fault => 4,
        }
    }
}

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
        let axis = AxisParams { mass: 0.5, stiffness: 3.0, damping_ratio: 1.0 };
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
            rotational: AxisParams { mass: 0.05, stiffness: 5.0, damping_ratio: 1.0 },
            cartesian_axes: CartesianAxes::Auto,
            null_space: AxisParams { mass: 0.5, stiffness: 20.0, damping_ratio: 1.0 },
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

/// Peak speed and acceleration of a minimum-jerk move of unit length over unit time:
/// `15/8` and `10/sqrt(3)`.
const MIN_JERK_PEAK_SPEED: f64 = 1.875;
const MIN_JERK_PEAK_ACCEL: f64 = 5.773_502_691_896_258;

/// A request from the operator or the runtime.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command<const N: usize> {
    /// Re-tare (from ready or running: goes back to tare, then ready).
    Tare,
    /// Start a mode from ready, following `trajectory` (times from the start).
    Start {
        /// Mode.
        mode: Mode,
        /// Trajectory; `None` holds the present position.
        trajectory: Option<Trajectory<N>>,
    },
    /// Back to ready, holding the present position.
    Stop,
    /// While running: move the trajectory to `q` by a minimum-jerk path of `duration_s`
    /// (the set-point). Refused outside the joint limits or for non-finite values.
    MoveTo {
        /// Target positions (rad).
        q: [f64; N],
        /// Time for the move (s), > 0.
        duration_s: f64,
    },
    /// New Cartesian (translational) and joint admittance parameters (reached smoothly).
    SetAdmittance(AxisParams),
    /// New rotational admittance parameters of the tool (inertia kg·m², N·m/rad, damping
    /// ratio; reached smoothly).
    SetRotationalAdmittance(AxisParams),
    /// New admittance parameters on one task axis of the tool (kg or kg·m², N/m or
    /// N·m/rad, damping ratio; reached smoothly).
    SetAxisAdmittance {
        /// The axis.
        axis: TaskAxis,
        /// Its parameters.
        params: AxisParams,
    },
    /// New impedance stiffness and damping on one task axis (N/m and N·s/m along, N·m/rad
    /// and N·m·s/rad about), reached smoothly.
    SetAxisImpedance {
        /// The axis.
        axis: TaskAxis,
        /// Stiffness.
        stiffness: f64,
        /// Damping.
        damping: f64,
    },
    /// New null-space admittance parameters (inertia kg·m², stiffness N·m/rad, damping
    /// ratio) on every joint, reached smoothly.
    SetNullSpace(AxisParams),
    /// New rotational impedance stiffness (N·m/rad) and damping (N·m·s/rad) about every
    /// axis, reached smoothly.
    SetRotationalImpedance {
        /// Stiffness (N·m/rad).
        stiffness: f64,
        /// Damping (N·m·s/rad).
        damping: f64,
    },
    /// Where the Cartesian admittance and the impedance act from now on (any phase; a
    /// contact needs a surface). While a mode runs the change takes effect at once, without
    /// a jump (`crate::interaction`).
    SetInteraction(InteractionPoint),
    /// New impedance stiffness (N/m) and damping (N·s/m) on every axis, reached smoothly
    /// (at [`ImpedanceLimits::rate_per_s`]) while impedance runs.
    SetImpedance {
        /// Stiffness (N/m).
        stiffness: f64,
        /// Damping (N·s/m).
        damping: f64,
    },
    /// Clear latched faults once their causes are gone: back to ready holding the
    /// position, or to tare when the tare never completed or was lost (the sensor answered
    /// not ready: it restarted, on the JR3 after a watchdog or with a new head; the drives
    /// are re-enabled after a stop 0, which the cycle does).
    ClearFaults,
    /// The operator station is there (accepted in every phase; see
    /// [`ControllerConfig::heartbeat`]).
    Heartbeat,
    /// What the gripper holds from now on ([`crate::payload`]; any phase): the model's last
    /// link carries it, so the estimator does not read its weight as an external force.
    /// [`Payload::NONE`] when it is put down.
    SetPayload(Payload),
}

/// Why a command was refused (nothing changed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CommandError {
    /// Not allowed in this phase.
    NotAllowed(Phase),
    /// Parameters out of range.
    Invalid(ParamError),
    /// A set-point outside the joint limits or not finite (the joint).
    SetPoint(usize),
    /// A move faster than the joint can make safely: `min_duration_s` is the shortest.
    TooFast {
        /// The joint that binds.
        joint: usize,
        /// The shortest duration allowed (s).
        min_duration_s: f64,
    },
    /// A clear refused: a fault's cause is still present.
    Clear(ClearRefused),
    /// A start without a recent operator heartbeat, which this arm requires.
    NoOperator,
    /// The law is to act at the contact, but the controller has no surface to locate it on.
    NoSurface,
    /// A rotational gain for an arm that controls its tool's position only (its joints).
    NoOrientation(usize),
    /// A payload the arm cannot hold, or not a physical one.
    Payload(PayloadError),
}

impl core::error::Error for CommandError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Invalid(e) => Some(e),
            Self::Clear(e) => Some(e),
            Self::Payload(e) => Some(e),
            _ => None,
        }
    }
}

impl core::fmt::Display for CommandError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotAllowed(p) => write!(f, "not allowed in phase {p:?}"),
            Self::Invalid(e) => write!(f, "{e}"),
            Self::SetPoint(j) => {
                write!(f, "set-point of joint {} is outside its limits or not finite", j + 1)
            }
            Self::Clear(e) => write!(f, "cannot clear: {e}"),
            Self::Payload(e) => write!(f, "{e}"),
            Self::NoOrientation(dof) => write!(
                f,
                "this arm controls its tool's position only ({dof} joints): it has no rotational axis to set"
            ),
            Self::NoSurface => f.write_str(
                "acting at the contact needs the arm's surface to locate it on (a built-in model's or the URDF's collisions)",
            ),
            Self::NoOperator => f.write_str(
                "no operator heartbeat: this arm runs a mode only while an operator station sends one (host-cli heartbeat)",
            ),
            Self::TooFast { joint, min_duration_s } => write!(
                f,
                "the move is too fast for joint {}: it needs at least {min_duration_s:.2} s within its speed and acceleration limits",
                joint + 1
            ),
        }
    }
}

/// Everything one cycle saw and did: the telemetry sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleSample<const N: usize> {
    /// Controller time (s).
    pub time_s: f64,
    /// Measured joint positions (rad).
    pub q: [f64; N],
    /// Estimated rates (rad/s).
    pub qd: [f64; N],
    /// Estimated accelerations (rad/s²).
    pub qdd: [f64; N],
    /// Commanded positions (rad).
    pub q_cmd: [f64; N],
    /// Torques asked of the drives (N·m).
    pub torque_cmd: [f64; N],
    /// Volts sent.
    pub volts: [f64; N],
    /// Raw sensor reading (load on the sensor, sensor frame).
    pub wrench_raw: [f64; 6],
    /// Estimated external wrench on the arm (base frame, about its origin).
    pub wrench_ext: [f64; 6],
    /// Estimated tool force (base frame, N).
    pub tool_force: [f64; 3],
    /// Share of the external wrench a tool force cannot explain.
    pub unexplained: f64,
    /// Sensor sample counter.
    pub sensor_counter: u16,
    /// Phase.
    pub phase: Phase,
    /// Latched faults.
    pub faults: FaultSet,
    /// The stop carried out (in the fault phase).
    pub stop: Option<StopCategory>,
    /// Joints held at a soft limit this cycle, bit `j` for joint `j`.
    pub soft_limited: u32,
    /// The manipulability of the tool's controlled directions at the measured joints
    /// ([`crate::cartesian::task_manipulability`]): zero at a singularity (m³ and rad³ for
    /// the pose; m², m³ for the position of an arm of 2, 3 or more joints).
    pub manipulability: f64,
    /// Where the arm is touched ([`Controller::set_surface`]): located from the external
    /// wrench low-passed like the tool force, in ready and running.
    pub contact: Contact,
    /// The base's motion and gravity in the model the cycle subtracted: the configured
    /// gravity on a fixed base, the IMU's estimate on a moving one
    /// ([`Controller::step_on_moving_base`]; the last good estimate after it was lost).
    pub base: BaseMotion,
    /// The rest point of the Cartesian spring at the anchor, base frame (m): where the
    /// trajectory puts the anchor, under Cartesian admittance and impedance; NaN in the other
    /// modes (joint admittance's springs are per joint) and when not running.
    pub equilibrium: [f64; 3],
}

/// What the cycle saw of the arm's surroundings, for the law: the located contact and the
/// external wrench low-passed (base frame, about its origin).
#[derive(Clone, Copy, Debug)]
struct Interaction {
    contact: Contact,
    wrench: Wrench,
}

/// One cycle's force/torque reading.
#[derive(Clone, Copy, Debug)]
struct SensorReading {
    /// The raw reading (load on the sensor, sensor frame); zeros without a sample.
    wrench: [f64; 6],
    /// The sensor's sample counter.
    counter: u16,
    /// Finite and without a fault flag: the estimate and the tare may use it.
    usable: bool,
}

/// The controller of an `N`-joint arm.
#[derive(Clone, Debug)]
pub struct Controller<const N: usize> {
    chain: Chain<N>,
    cfg: ControllerConfig<N>,
    estimator: JointEstimator<N>,
    external: ExternalWrenchEstimator,
    /// The JR3 stages the model's wrench goes through, for a delay-consistent estimate.
    replica: Option<SensorFilterReplica>,
    cartesian: Admittance<3>,
    /// The tool's rotational admittance (used where the axes are the pose).
    rotational: Admittance<3>,
    /// The null space's joint-space admittance (a redundant arm's pose).
    null: Admittance<N>,
    /// The tool directions the Cartesian laws control (resolved for the chain).
    axes: CartesianAxes,
    joint: Admittance<N>,
    impedance: LiveImpedance,
    supervisor: Supervisor,
    phase: Phase,
    time_s: f64,
    run_start_s: f64,
    trajectory: Trajectory<N>,
    hold_q: [f64; N],
    q_cmd: JointVector<N>,
    qd_cmd: JointVector<N>,
    /// The acceleration last commanded (telemetry).
    qdd_cmd: JointVector<N>,
    /// A slower tracker of the same encoders for the model's own-motion terms: the
    /// acceleration noise grows with the bandwidth squared (quantisation), and the model
    /// must use the arm's actual motion (a commanded acceleration turns the inertia
    /// compensation into positive feedback when the virtual mass is below the arm's).
    model_estimator: JointEstimator<N>,
    /// The base's motion the model uses this cycle: the configured one, or the IMU's.
    base: BaseMotion,
    /// The IMU's samples to the base's motion (on a moving base).
    base_filter: BaseMotionFilter,
    /// Low-pass of the tool force and joint torques fed to the admittance and the reflex.
    force_filter: LowPass<3>,
    /// The external wrench for the contact locator, low-passed like the tool force.
    contact_filter: LowPass<6>,
    locator: Option<ContactLocator>,
    /// The external joint torques for the locator, low-passed like its wrench.
    contact_torque_filter: LowPass<N>,
    /// The torques the drives were commanded in the last cycle (N·m; zero while off).
    last_torque: JointVector<N>,
    /// `g(q)` at this cycle's measured joints (buoyancy included in water), from its
    /// kinematic workspace ([`Chain::cycle_kinematics`]): what the PD loop and the
    /// impedance compensate.
    /// The Cartesian spring's rest point this cycle (NaN without one): for the sample.
    equilibrium: Vec3,
    gravity_q: JointVector<N>,
    /// Where the Cartesian admittance and the impedance act.
    interaction: InteractionPoint,
    /// The point they act at in this run (the tool until a contact is located).
    anchor: Anchor,
    /// The trajectory's joints in the last Cartesian-admittance cycle (its motion since is
    /// fed into the command).
    traj_q_prev: JointVector<N>,
    torque_filter: LowPass<N>,
    last_q: Option<[f64; N]>,
    /// Sum of the unexplained base wrench (base frame) over the tare so far.
    tare_sum: [f64; 6],
    /// Readings still to discard before the tare averages.
    tare_skip: u32,
    tare_count: u32,
    late_cycles: u32,
    saturated_cycles: u32,
    drives_wanted: bool,
    /// The stop carried out while in [`Phase::Fault`].
    stop: Option<Stop<N>>,
    /// A tare has completed since the start (a clear goes back to tare otherwise).
    tared: bool,
    /// The previous usable sensor reading, for the plausibility of the next.
    last_wrench: Option<[f64; 6]>,
    /// Joints at a soft limit in this cycle (bit per joint).
    soft_limited: u32,
    /// Controller time of the operator's last heartbeat.
    last_heartbeat_s: Option<f64>,
    /// A mode started under the heartbeat's watch and not yet stopped or cleared: its loss
    /// is a fault.
    operator_armed: bool,
    /// The model's last link as configured, before any payload.
    unloaded_last: kraken_dynamics::RigidInertia,
    /// What the model's last link carries besides.
    payload: Payload,
}

impl<const N: usize> Controller<N> {
    /// A controller for `chain`.
    ///
    /// # Errors
    /// [`ParamError`] when the configured admittance or impedance is outside its limits.
    pub fn new(chain: Chain<N>, cfg: ControllerConfig<N>) -> Result<Self, ParamError> {
        cfg.stop.check().map_err(ParamError::Setting)?;
        if cfg.estop_category == StopCategory::Stop2 {
            return Err(ParamError::Setting("estop_category (stop 0 or stop 1)"));
        }
        if !(cfg.move_accel_rad_s2.is_finite() && cfg.move_accel_rad_s2 > 0.0) {
            return Err(ParamError::Setting("move_accel_rad_s2"));
        }
        let m = cfg.soft_limit_margin_rad;
        // Both soft limits inside the range, with room between them.
        if !(m.is_finite()
            && m >= 0.0
            && chain.joints().iter().all(|j| j.limits.upper - j.limits.lower > 2.0 * m))
        {
            return Err(ParamError::Setting("soft_limit_margin_rad (below half of every joint's range)"));
        }
        if cfg.cartesian_axes.resolve(chain.dof()) == CartesianAxes::Pose && chain.dof() < 6 {
            return Err(ParamError::Setting("cartesian_axes (the tool's pose needs 6 joints or more)"));
        }
        if let Some(posture) = cfg.posture
            && !chain
                .joints()
                .iter()
                .zip(posture)
                .all(|(j, q)| (j.limits.lower + m..=j.limits.upper - m).contains(&q))
        {
            return Err(ParamError::Setting("posture (every joint within its soft limits)"));
        }
        let zone = cfg.null_limit_zone_rad;
        if !(zone.is_finite() && zone >= 0.0) {
            return Err(ParamError::Setting("null_limit_zone_rad (0 or more)"));
        }
        if !(cfg.max_payload_kg.is_finite() && cfg.max_payload_kg >= 0.0) {
            return Err(ParamError::Setting("max_payload_kg (0 or more)"));
        }
        if !(0.0..=1.0).contains(&cfg.force_feedforward) {
            return Err(ParamError::Setting("force_feedforward (a share, 0 to 1)"));
        }
        if let Some(h) = cfg.heartbeat
            && !(h.timeout_s.is_finite() && h.timeout_s > 0.0)
        {
            return Err(ParamError::Setting("heartbeat timeout_s"));
        }
        Ok(Self {
            estimator: JointEstimator::new(cfg.dt_s, cfg.estimator_bandwidth_hz),
            model_estimator: JointEstimator::new(cfg.dt_s, cfg.model_bandwidth_hz),
            base: cfg.base,
            base_filter: BaseMotionFilter::new(cfg.imu, cfg.dt_s, cfg.model_bandwidth_hz),
            force_filter: LowPass::new(cfg.dt_s, cfg.force_filter_hz),
            contact_filter: LowPass::new(cfg.dt_s, cfg.force_filter_hz),
            locator: None,
            contact_torque_filter: LowPass::new(cfg.dt_s, cfg.force_filter_hz),
            last_torque: JointVector::zeros(),
            gravity_q: JointVector::zeros(),
            equilibrium: Vec3::repeat(f64::NAN),
            interaction: cfg.interaction,
            anchor: Anchor::tool(&chain),
            traj_q_prev: JointVector::zeros(),
            torque_filter: LowPass::new(cfg.dt_s, cfg.force_filter_hz),
            external: ExternalWrenchEstimator::new(cfg.sensor_in_base),
            replica: cfg.sensor_filter_replica.map(|stage| SensorFilterReplica::new(stage, cfg.dt_s)),
            cartesian: Admittance::new(cfg.cartesian, cfg.admittance_limits)?,
            rotational: Admittance::new(cfg.rotational, cfg.admittance_limits)?,
            null: Admittance::new(cfg.null_space, cfg.admittance_limits)?,
            axes: cfg.cartesian_axes.resolve(chain.dof()),
            joint: Admittance::new(cfg.joint, cfg.admittance_limits)?,
            impedance: LiveImpedance::new(cfg.impedance, cfg.impedance_limits)?,
            supervisor: Supervisor::default(),
            phase: Phase::Init,
            time_s: 0.0,
            run_start_s: 0.0,
            trajectory: Trajectory::Hold([0.0; N]),
            hold_q: [0.0; N],
            q_cmd: JointVector::zeros(),
            qd_cmd: JointVector::zeros(),
            qdd_cmd: JointVector::zeros(),
            last_q: None,
            tare_sum: [0.0; 6],
            tare_skip: 0,
            tare_count: 0,
            late_cycles: 0,
            saturated_cycles: 0,
            drives_wanted: true,
            stop: None,
            tared: false,
            last_wrench: None,
            soft_limited: 0,
            last_heartbeat_s: None,
            operator_armed: false,
            unloaded_last: chain.links().last().map_or(kraken_dynamics::RigidInertia::ZERO, |l| l.inertia),
            payload: Payload::NONE,
            chain,
            cfg,
        })
    }

    /// Locate contacts on `geometry` from now on (every cycle in ready and running, with
    /// the base sensor alone), with `config`'s thresholds.
    ///
    /// # Errors
    /// [`GeometryError::NoSuchLink`] for a collider on a link the chain does not have.
    pub fn set_surface(&mut self, geometry: Geometry, config: LocatorConfig) -> Result<(), GeometryError> {
        geometry.check(self.chain.dof())?;
        self.locator = Some(ContactLocator::new(geometry, config));
        Ok(())
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// True once a tare has completed since the start and the sensor has not restarted
    /// since (a clear then returns to ready). A tare may complete in the very cycle a fault
    /// trips: the phase then goes from tare to fault, and the bias it found stands.
    pub fn tared(&self) -> bool {
        self.tared
    }

    /// The supervisor (latched faults and the first of them).
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// The model.
    pub fn chain(&self) -> &Chain<N> {
        &self.chain
    }

    /// The admittance parameters in force (Cartesian), on their way to
    /// [`Controller::cartesian_target`].
    pub fn cartesian_params(&self) -> AxisParams {
        self.cartesian.params()[0]
    }

    /// The admittance parameters asked for last: a change of one parameter composes on
    /// these (the ones in force may still be ramping, and would undo the last change).
    pub fn cartesian_target(&self) -> AxisParams {
        self.cartesian.target()[0]
    }

    /// Where the Cartesian admittance and the impedance act.
    pub fn interaction(&self) -> InteractionPoint {
        self.interaction
    }

    /// The point they act at in this run: the tool, or the contact last located (its link
    /// and the point in the link's frame).
    pub fn anchor(&self) -> Anchor {
        self.anchor
    }

    /// The rotational admittance parameters asked for last (about x).
    pub fn rotational_target(&self) -> AxisParams {
        self.rotational.target()[0]
    }

    /// The null space's admittance parameters asked for last.
    pub fn null_space_target(&self) -> AxisParams {
        self.null.target()[0]
    }

    /// The admittance parameters asked for last on one task axis.
    pub fn axis_target(&self, axis: TaskAxis) -> AxisParams {
        match axis.index() {
            i @ 0..3 => self.cartesian.target()[i],
            i => self.rotational.target()[i - 3],
        }
    }

    /// The tool directions the Cartesian laws control (`Auto` resolved for the chain).
    pub fn cartesian_axes(&self) -> CartesianAxes {
        self.axes
    }

    /// The impedance gains in force (moving towards [`Controller::impedance_target`]).
    pub fn impedance_params(&self) -> ImpedanceParams {
        *self.impedance.params()
    }

    /// The impedance gains asked for last.
    pub fn impedance_target(&self) -> ImpedanceParams {
        *self.impedance.target()
    }

    /// Apply a command.
    ///
    /// # Errors
    /// [`CommandError`]; nothing changes then.
    pub fn command(&mut self, cmd: Command<N>) -> Result<(), CommandError> {
        let rotational = match cmd {
            Command::SetRotationalAdmittance(_)
            | Command::SetRotationalImpedance { .. }
            | Command::SetNullSpace(_) => true,
            Command::SetAxisAdmittance { axis, .. } | Command::SetAxisImpedance { axis, .. } => {
                axis.is_rotational()
            }
            _ => false,
        };
        if rotational && self.axes != CartesianAxes::Pose {
            return Err(CommandError::NoOrientation(self.chain.dof()));
        }
        match (cmd, self.phase) {
            (Command::SetPayload(p), _) => self.set_payload(p),
            (Command::Tare, Phase::Ready | Phase::Running(_)) => {
                self.begin_tare();
                Ok(())
            }
            (Command::Start { mode, trajectory }, Phase::Ready) => {
                if self.cfg.heartbeat.is_some() && !self.operator_present() {
                    return Err(CommandError::NoOperator);
                }
                if self.interaction == InteractionPoint::Contact && self.locator.is_none() {
                    return Err(CommandError::NoSurface);
                }
                self.operator_armed = self.cfg.heartbeat.is_some();
                self.anchor = Anchor::tool(&self.chain);
                self.trajectory = trajectory.unwrap_or(Trajectory::Hold(self.hold_q));
                self.run_start_s = self.time_s;
                self.cartesian.reset();
                self.rotational.reset();
                self.null.reset();
                self.joint.reset();
                let sp = self.trajectory.at(0.0);
                self.traj_q_prev = JointVector::from(sp.q);
                self.q_cmd = JointVector::from(sp.q);
                self.qd_cmd = JointVector::from(sp.qd);
                self.qdd_cmd = JointVector::from(sp.qdd);
                self.phase = Phase::Running(mode);
                Ok(())
            }
            (Command::Stop, Phase::Running(_)) => {
                self.hold_here();
                self.operator_armed = false;
                self.phase = Phase::Ready;
                Ok(())
            }
            (Command::MoveTo { q, duration_s }, Phase::Running(_)) => {
                for (j, qj) in q.iter().enumerate().take(self.chain.dof()) {
                    let (lower, upper) = self.soft_bounds(j);
                    if !(qj.is_finite() && *qj >= lower && *qj <= upper) {
                        return Err(CommandError::SetPoint(j));
                    }
                }
                if !(duration_s.is_finite() && duration_s > 0.0) {
                    return Err(CommandError::SetPoint(0));
                }
                let (joint, min_duration_s) = self.move_duration(&q);
                if duration_s < min_duration_s {
                    return Err(CommandError::TooFast { joint, min_duration_s });
                }
                let t = self.time_s - self.run_start_s;
                let from = self.trajectory.at(t).q;
                self.trajectory =
                    Trajectory::MinJerk(crate::trajectory::MinJerk { from, to: q, start_s: t, duration_s });
                Ok(())
            }
            (Command::SetAdmittance(p), _) => {
                self.cartesian.set_target(p).map_err(CommandError::Invalid)?;
                self.joint.set_target(p).map_err(CommandError::Invalid)?;
                Ok(())
            }
            (Command::SetInteraction(point), _) => {
                if point == InteractionPoint::Contact && self.locator.is_none() {
                    return Err(CommandError::NoSurface);
                }
                self.interaction = point;
                Ok(())
            }
            (Command::SetRotationalAdmittance(p), _) => {
                self.rotational.set_target(p).map_err(CommandError::Invalid)
            }
            (Command::SetNullSpace(p), _) => self.null.set_target(p).map_err(CommandError::Invalid),
            (Command::SetAxisAdmittance { axis, params }, _) => {
                let (adm, i) = if axis.is_rotational() {
                    (&mut self.rotational, axis.index() - 3)
                } else {
                    (&mut self.cartesian, axis.index())
                };
                adm.set_axis_target(i, params).map_err(CommandError::Invalid)
            }
            (Command::SetAxisImpedance { axis, stiffness, damping }, _) => self
                .impedance
                .set_axis_target(axis.index(), stiffness, damping)
                .map_err(CommandError::Invalid),
            (Command::SetRotationalImpedance { stiffness, damping }, _) => {
                self.impedance.set_rotational_target(stiffness, damping).map_err(CommandError::Invalid)
            }
            (Command::SetImpedance { stiffness, damping }, _) => {
                self.impedance.set_target(stiffness, damping).map_err(CommandError::Invalid)
            }
            (Command::ClearFaults, Phase::Fault) => {
                self.supervisor.clear().map_err(CommandError::Clear)?;
                self.stop = None;
                // The force filters froze with the fault (no estimate while stopped): what
                // they held then must not trip the reflex again in ready.
                self.force_filter.reset();
                self.contact_filter.reset();
                self.contact_torque_filter.reset();
                self.torque_filter.reset();
                self.drives_wanted = true;
                self.late_cycles = 0;
                self.saturated_cycles = 0;
                self.operator_armed = false;
                if self.tared {
                    self.hold_here();
                    self.phase = Phase::Ready;
                } else if self.last_q.is_some() {
                    self.begin_tare();
                } else {
                    self.phase = Phase::Init;
                }
                Ok(())
            }
            (Command::Heartbeat, _) => {
                self.last_heartbeat_s = Some(self.time_s);
                Ok(())
            }
            (_, phase) => Err(CommandError::NotAllowed(phase)),
        }
    }

    /// A heartbeat younger than the configured timeout (false without a heartbeat setting).
    /// The payload the model carries now.
    pub fn payload(&self) -> Payload {
        self.payload
    }

    /// Carry `p` on the model's last link from now on, checked first.
    fn set_payload(&mut self, p: Payload) -> Result<(), CommandError> {
        p.check(self.cfg.max_payload_kg).map_err(CommandError::Payload)?;
        let Some(last) = self.chain.dof().checked_sub(1) else {
            return Err(CommandError::NotAllowed(self.phase));
        };
        let held = self.unloaded_last.combined(&p.inertia_in_link(self.chain.tool()));
        self.chain
            .set_link_inertia(last, held)
            .map_err(|_| CommandError::Payload(PayloadError::NotFinite))?;
        self.payload = p;
        Ok(())
    }

    fn operator_present(&self) -> bool {
        match (self.cfg.heartbeat, self.last_heartbeat_s) {
            (Some(h), Some(t)) => self.time_s - t <= h.timeout_s,
            _ => false,
        }
    }

    /// The soft limits of joint `j`: its position limits, `soft_limit_margin_rad` inside.
    pub fn soft_bounds(&self, j: usize) -> (f64, f64) {
        let l = self.chain.joints()[j].limits;
        (l.lower + self.cfg.soft_limit_margin_rad, l.upper - self.cfg.soft_limit_margin_rad)
    }

    /// The shortest minimum-jerk move from the present set-point to `q` that keeps every
    /// joint within [`MOVE_SPEED_SHARE`] of its speed limit and `move_accel_rad_s2`, and
    /// the joint that binds.
    pub fn move_duration(&self, q: &[f64; N]) -> (usize, f64) {
        let from = self.trajectory.at(self.time_s - self.run_start_s).q;
        let mut out = (0, 0.0);
        for (j, joint) in self.chain.joints().iter().enumerate() {
            let d = (q[j] - from[j]).abs();
            let by_speed = MIN_JERK_PEAK_SPEED * d / (MOVE_SPEED_SHARE * joint.limits.velocity);
            let by_accel = libm::sqrt(MIN_JERK_PEAK_ACCEL * d / self.cfg.move_accel_rad_s2);
            let t = by_speed.max(by_accel);
            if t > out.1 {
                out = (j, t);
            }
        }
        out
    }

    fn begin_tare(&mut self) {
        self.hold_here();
        self.force_filter.reset();
        self.contact_filter.reset();
        self.contact_torque_filter.reset();
        self.torque_filter.reset();
        self.tare_sum = [0.0; 6];
        self.tare_count = 0;
        self.tare_skip = self.cfg.tare_settle_cycles;
        self.phase = Phase::Tare;
    }

    fn hold_here(&mut self) {
        let s = self.estimator.state();
        self.hold_q = s.q;
        self.trajectory = Trajectory::Hold(s.q);
        self.q_cmd = JointVector::from(s.q);
        self.qd_cmd = JointVector::zeros();
        self.qdd_cmd = JointVector::zeros();
    }

    fn trip(&mut self, fault: Fault, index: Option<usize>) {
        self.trip_caused(fault, index, None);
    }

    /// A fault a device's error caused, its [`ErrorKind`] kept in the record. The first
    /// fault begins its stop; a later one escalates it if its category is stricter.
    fn trip_caused(&mut self, fault: Fault, index: Option<usize>, cause: Option<ErrorKind>) {
        self.supervisor.trip_caused(fault, index.map(|i| i as u8), self.time_s, cause);
        let category = match (fault, self.cfg.heartbeat) {
            (Fault::EStop, _) => self.cfg.estop_category,
            (Fault::OperatorLost, Some(h)) => h.category,
            _ => fault.stop_category(),
        };
        let st = self.estimator.state();
        match &mut self.stop {
            Some(stop) if self.phase == Phase::Fault => {
                stop.escalate(category, self.time_s, &st.q, &st.qd, &self.cfg.stop);
            }
            _ => {
                // Before the first reading (init) there is no motion to control: power off.
                let category = if self.last_q.is_none() { StopCategory::Stop0 } else { category };
                self.hold_here();
                self.stop = Some(Stop::new(category, self.time_s, &st.q, &st.qd, &self.cfg.stop));
                self.phase = Phase::Fault;
            }
        }
    }

    /// The stop carried out, while in the fault phase.
    pub fn stop_category(&self) -> Option<StopCategory> {
        self.stop.as_ref().filter(|_| self.phase == Phase::Fault).map(Stop::category)
    }

    /// One cycle on a fixed base (the configured [`ControllerConfig::base`]): read,
    /// estimate, supervise, control, command. `late_us` is how late the runtime woke for
    /// this cycle (a simulator may inject lateness).
    pub fn step<S, E, D>(
        &mut self,
        sensor: &mut S,
        encoders: &mut E,
        drives: &mut D,
        late_us: u32,
    ) -> CycleSample<N>
    where
        S: ForceTorqueSensor,
        E: Encoders<N>,
        D: MotorDrives<N>,
    {
        self.step_with(sensor, encoders, drives, None, late_us)
    }

    /// One cycle on a moving base (an ROV): as [`Controller::step`], with the base's motion
    /// and gravity from `imu` in the model the cycle subtracts. An IMU that fails, stops or
    /// reads an impossible motion trips [`Fault::BaseMotionLost`] (a stop 2: force sensing
    /// is lost, the position loop holds on the last good estimate).
    pub fn step_on_moving_base<S, E, D, I>(
        &mut self,
        sensor: &mut S,
        encoders: &mut E,
        drives: &mut D,
        imu: &mut I,
        late_us: u32,
    ) -> CycleSample<N>
    where
        S: ForceTorqueSensor,
        E: Encoders<N>,
        D: MotorDrives<N>,
        I: BaseMotionSensor,
    {
        let mut read = || imu.read_motion().map_err(|e| e.kind());
        self.step_with(sensor, encoders, drives, Some(&mut read), late_us)
    }

    /// The base's motion from the IMU's sample, if the base moves.
    fn read_base(&mut self, imu: Option<&mut dyn FnMut() -> Result<ImuSample, ErrorKind>>) {
        let Some(read) = imu else { return };
        match self.base_filter.update(read()) {
            Ok(m) => self.base = m,
            Err(e) => self.trip_caused(Fault::BaseMotionLost, None, Some(e.kind())),
        }
    }

    fn step_with<S, E, D>(
        &mut self,
        sensor: &mut S,
        encoders: &mut E,
        drives: &mut D,
        imu: Option<&mut dyn FnMut() -> Result<ImuSample, ErrorKind>>,
        late_us: u32,
    ) -> CycleSample<N>
    where
        S: ForceTorqueSensor,
        E: Encoders<N>,
        D: MotorDrives<N>,
    {
        self.time_s += self.cfg.dt_s;
        self.soft_limited = 0;
        self.supervisor.begin_cycle();
        self.supervise_timing(late_us);
        self.read_base(imu);
        let measured = self.read_joints(encoders);
        let st = self.estimator.state();
        let (q, qd) = (JointVector::from(st.q), JointVector::from(st.qd));
        self.supervise_joint_limits(&q, &qd);
        self.supervise_following(&q);
        let reading = self.read_sensor(sensor);
        self.supervise_stop_input(drives);
        self.supervise_operator();
        self.advance_phase(measured.is_some(), &reading, &st.q, &qd);
        // The kinematic workspace of the cycle: the tool's pose and Jacobian and the gravity
        // torques at the measured joints, from one forward pass for the estimate and the mode.
        let kin = self.chain.cycle_kinematics(&q, &self.base.gravity);
        let tool = kin.tool;
        self.gravity_q = kin.gravity_torques;
        let est = self.estimate_external(&reading, &kin);
        let seen = self.locate_contact(&q, &est);
        let contact = seen.contact;
        self.collision_reflex(&est, &contact);
        self.equilibrium = Vec3::repeat(f64::NAN);
        let torque = self.control_law(&q, &qd, &tool, &est, &seen);
        let volts = self.volts_for(&torque);
        let volts = self.command_drives(drives, volts);
        self.last_torque = JointVector::from_fn(|j, _| {
            if j < self.chain.dof() { volts[j] * self.cfg.drives[j].torque_per_volt() } else { 0.0 }
        });
        CycleSample {
            time_s: self.time_s,
            q: st.q,
            qd: st.qd,
            qdd: st.qdd,
            q_cmd: core::array::from_fn(|i| self.q_cmd[i]),
            torque_cmd: core::array::from_fn(|i| torque[i]),
            volts,
            wrench_raw: reading.wrench,
            wrench_ext: core::array::from_fn(|k| est.wrench_base[k]),
            tool_force: [est.tool_force.x, est.tool_force.y, est.tool_force.z],
            unexplained: est.unexplained,
            sensor_counter: reading.counter,
            phase: self.phase,
            faults: self.supervisor.latched(),
            stop: self.stop_category(),
            soft_limited: self.soft_limited,
            manipulability: crate::cartesian::task_manipulability(&tool, self.axes),
            contact,
            base: self.base,
            equilibrium: self.equilibrium.into(),
        }
    }

    /// The contact of this cycle's external wrench (and joint torques, when configured),
    /// low-passed; none before the tare, in a fault, and without a surface.
    fn locate_contact(&mut self, q: &JointVector<N>, est: &ExternalEstimate<N>) -> Interaction {
        let w = self.contact_filter.update(&core::array::from_fn(|k| est.wrench_base[k]));
        let live = matches!(self.phase, Phase::Ready | Phase::Running(_));
        let tau = (live && self.cfg.contact_joint_torques).then(|| {
            let t = est.model_torque - self.last_torque;
            JointVector::from(self.contact_torque_filter.update(&core::array::from_fn(|j| t[j])))
        });
        let contact = match &self.locator {
            Some(locator) if live => locator.locate(&self.chain, q, &Wrench::from(w), tau.as_ref()),
            Some(_) => Contact::none(ContactState::NoForce, Vec3::zeros(), f64::NAN),
            None => Contact::none(ContactState::NoSurface, Vec3::zeros(), f64::NAN),
        };
        Interaction { contact, wrench: Wrench::from(w) }
    }

    /// Lateness above half a period, more than `max_late_cycles` in a row, is an overrun.
    /// and so is one stall longer than `max_stall_periods`.
    fn supervise_timing(&mut self, late_us: u32) {
        let late_s = f64::from(late_us) * 1e-6;
        if late_s > f64::from(self.cfg.max_stall_periods) * self.cfg.dt_s {
            self.trip(Fault::Overrun, None);
        }
        if late_s > self.cfg.dt_s / 2.0 {
            self.late_cycles += 1;
            if self.late_cycles > self.cfg.max_late_cycles {
                self.trip(Fault::Overrun, None);
            }
        } else {
            self.late_cycles = 0;
        }
    }

    /// The encoders: finite, no jump larger than `max_encoder_step_rad`, into both
    /// trackers. `None` when there is no usable reading this cycle (the fault is tripped).
    fn read_joints<E: Encoders<N>>(&mut self, encoders: &mut E) -> Option<[f64; N]> {
        let measured = match encoders.read_positions_rad() {
            Ok(q) if q.iter().all(|v| v.is_finite()) => Some(q),
            Ok(_) => {
                self.trip(Fault::NotFinite, None);
                None
            }
            Err(e) => {
                self.trip_caused(Fault::EncoderFault, None, Some(e.kind()));
                None
            }
        };
        if let (Some(q), Some(last)) = (measured, self.last_q)
            && let Some(j) = (0..N).find(|&j| (q[j] - last[j]).abs() > self.cfg.max_encoder_step_rad)
        {
            self.trip(Fault::EncoderJump, Some(j));
        }
        if let Some(q) = measured {
            self.last_q = Some(q);
            self.estimator.update(&q);
            self.model_estimator.update(&q);
        }
        measured
    }

    /// Position and speed limits, in every phase once the joints have been read.
    fn supervise_joint_limits(&mut self, q: &JointVector<N>, qd: &JointVector<N>) {
        if self.phase == Phase::Init {
            return;
        }
        for j in 0..self.chain.dof() {
            let limits = self.chain.joints()[j].limits;
            if q[j] < limits.lower || q[j] > limits.upper {
                self.trip(Fault::PositionLimit, Some(j));
            }
            if qd[j].abs() > limits.velocity {
                self.trip(Fault::VelocityLimit, Some(j));
            }
        }
    }

    /// The following error while the position loop runs (not in impedance, which has no
    /// position loop, nor with the power off): the arm must be near last cycle's command.
    fn supervise_following(&mut self, q: &JointVector<N>) {
        let position_loop = match self.phase {
            Phase::Init => false,
            Phase::Running(mode) => mode != Mode::Impedance,
            Phase::Fault => self.stop_category().is_some_and(|c| c != StopCategory::Stop0),
            Phase::Tare | Phase::Ready => true,
        };
        if !position_loop {
            return;
        }
        if let Some(j) =
            (0..self.chain.dof()).find(|&j| (q[j] - self.q_cmd[j]).abs() > self.cfg.max_following_error_rad)
        {
            self.trip(Fault::FollowingError, Some(j));
        }
    }

    /// The E-stop input, every cycle in every phase: pressed trips the E-stop; a drive that
    /// cannot tell is a drive fault.
    fn supervise_stop_input<D: MotorDrives<N>>(&mut self, drives: &mut D) {
        match drives.stop_input() {
            Ok(kraken_hal::StopInput::Released) => {}
            Ok(kraken_hal::StopInput::Pressed) => self.trip(Fault::EStop, None),
            Err(e) => self.trip_caused(Fault::DriveFault, None, Some(e.kind())),
        }
    }

    /// The operator's heartbeat, while a mode it started runs (and in the fault that
    /// followed, so a clear waits for the operator's return).
    fn supervise_operator(&mut self) {
        if self.operator_armed && !self.operator_present() {
            self.trip(Fault::OperatorLost, None);
        }
    }

    /// A finite reading beyond full scale, or a step between samples no load makes.
    fn implausible_axis(&self, w: &[f64; 6], previous: Option<[f64; 6]>) -> Option<usize> {
        let beyond = (0..6).find(|&k| w[k].abs() > self.cfg.sensor_full_scale[k]);
        let jump =
            previous.and_then(|last| (0..6).find(|&k| (w[k] - last[k]).abs() > self.cfg.max_wrench_step[k]));
        beyond.or(jump)
    }

    /// The force/torque sensor: a finite, plausible reading without a fault flag is
    /// usable; anything else trips its fault (the position loop stays sound: a held fault).
    fn read_sensor<S: ForceTorqueSensor>(&mut self, sensor: &mut S) -> SensorReading {
        let mut reading = SensorReading { wrench: [0.0; 6], counter: 0, usable: false };
        // The step is checked between consecutive usable readings only, from the tare on
        // (the first reading after power-up or a gap has nothing to step from).
        let previous = self.last_wrench.take();
        match sensor.read_wrench() {
            Ok(s) => {
                reading.wrench = s.wrench_sensor;
                reading.counter = s.counter;
                if !reading.wrench.iter().all(|v| v.is_finite()) {
                    self.trip(Fault::SensorFault, None);
                } else {
                    match s.status.fault() {
                        None => match self.implausible_axis(&reading.wrench, previous) {
                            None => {
                                reading.usable = true;
                                if self.phase != Phase::Init {
                                    self.last_wrench = Some(reading.wrench);
                                }
                            }
                            Some(k) => self.trip(Fault::SensorImplausible, Some(k)),
                        },
                        Some(ErrorKind::Saturated) => {
                            self.trip_caused(Fault::SensorSaturated, None, Some(ErrorKind::Saturated));
                        }
                        Some(kind) => self.trip_caused(Fault::SensorFault, None, Some(kind)),
                    }
                }
            }
            Err(e) => {
                let f = if e.kind() == ErrorKind::Stale { Fault::SensorStale } else { Fault::SensorFault };
                self.trip_caused(f, None, Some(e.kind()));
                if e.kind() == ErrorKind::NotReady {
                    // The sensor is (re)starting: on the JR3 after a watchdog or with a new
                    // head, its zero and calibration are read again. The tare's bias is no
                    // longer the sensor's: the clear re-tares.
                    self.tared = false;
                }
            }
        }
        reading
    }

    /// The phase changes the measurements drive: init -> tare once both devices read, and
    /// the tare's average (at rest only, restarted whenever a joint moves: the model's
    /// gravity reaction is subtracted, so any pose will do) -> ready.
    fn advance_phase(
        &mut self,
        joints_read: bool,
        reading: &SensorReading,
        q: &[f64; N],
        qd: &JointVector<N>,
    ) {
        if self.phase == Phase::Init && joints_read && reading.usable {
            self.estimator.reset(q);
            self.model_estimator.reset(q);
            self.begin_tare();
        }
        if self.phase != Phase::Tare {
            return;
        }
        // The average restarts whenever a joint moves; the PD keeps holding where the tare
        // began (a set-point that followed the arm would let a falling arm fall).
        if !qd.iter().all(|v| v.abs() < self.cfg.tare_rest_rad_s) {
            self.tare_sum = [0.0; 6];
            self.tare_count = 0;
            return;
        }
        if !reading.usable {
            return;
        }
        if self.tare_skip > 0 {
            self.tare_skip -= 1;
            return;
        }
        // What the model leaves unexplained at this cycle's state: an arm at rest still
        // settles a little, and a heavy one's inertia shows in the base wrench.
        let m = self.model_estimator.state();
        let unexplained = self.external.unexplained(
            &self.chain,
            &JointVector::from(*q),
            &JointVector::from(m.qd),
            &JointVector::from(m.qdd),
            &reading.wrench,
            &self.base,
        );
        for (s, r) in self.tare_sum.iter_mut().zip(unexplained.iter()) {
            *s += r;
        }
        self.tare_count += 1;
        if self.tare_count >= self.cfg.tare_cycles {
            let n = f64::from(self.tare_count);
            self.external.set_bias(Wrench::from(self.tare_sum.map(|s| s / n)));
            self.tared = true;
            self.phase = Phase::Ready;
        }
    }

    /// The external wrench once tared (zero before and without a usable reading), its tool
    /// force and joint torques low-passed, and the collision reflex (ready and running).
    fn estimate_external(
        &mut self,
        reading: &SensorReading,
        kin: &CycleKinematics<N>,
    ) -> ExternalEstimate<N> {
        if !(reading.usable && matches!(self.phase, Phase::Ready | Phase::Running(_))) {
            if let Some(r) = &mut self.replica {
                r.unprime();
            }
            return ExternalEstimate {
                wrench_base: Wrench::zeros(),
                tool_force: Vec3::zeros(),
                tau_ext: JointVector::zeros(),
                unexplained: 0.0,
                model_torque: JointVector::zeros(),
            };
        }
        let m = self.model_estimator.state();
        let (mqd, mqdd) = (JointVector::from(m.qd), JointVector::from(m.qdd));
        // At the measured joints, from the cycle's joint transforms.
        let model = self.chain.inverse_dynamics_in(kin, &mqd, &mqdd, &self.base, None);
        let seen = match &mut self.replica {
            Some(r) => r.filter(&model.base_wrench),
            None => model.base_wrench,
        };
        let mut e = self.external.compare(&seen, &model.torque, &kin.tool, &reading.wrench);
        let f = self.force_filter.update(&[e.tool_force.x, e.tool_force.y, e.tool_force.z]);
        e.tool_force = Vec3::from(f);
        e.tau_ext = JointVector::from(self.torque_filter.update(&core::array::from_fn(|j| e.tau_ext[j])));
        e
    }

    /// The collision reflex wherever the tared estimate is live (holding in ready, and
    /// running; the estimate is zero elsewhere), naming the link hit when the contact is
    /// located.
    fn collision_reflex(&mut self, est: &ExternalEstimate<N>, contact: &Contact) {
        if est.tool_force.norm() > self.cfg.collision_force_n {
            let link = contact.is_located().then_some(contact.link);
            self.trip(Fault::Collision, link);
        }
    }

    /// The joint torques of the phase: the mode's law while running, nothing with the
    /// drives off or before the first reading, else the PD holding the held position.
    fn control_law(
        &mut self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> JointVector<N> {
        match self.phase {
            Phase::Running(mode) => self.run(mode, q, qd, tool, est, seen),
            Phase::Fault => self.carry_out_stop(q, qd),
            Phase::Init => JointVector::zeros(),
            _ => {
                let sp = Setpoint::at_rest(self.hold_q);
                self.q_cmd = JointVector::from(sp.q);
                self.pd(&sp, q, qd)
            }
        }
    }

    /// The stop's set-point through the PD loop (stop 2, stop 1), nothing at stop 0.
    fn carry_out_stop(&mut self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        let present = !self.supervisor.present().is_empty();
        let (t, dt) = (self.time_s, self.cfg.dt_s);
        let (qa, qda): ([f64; N], [f64; N]) =
            (core::array::from_fn(|j| q[j]), core::array::from_fn(|j| qd[j]));
        let out = match &mut self.stop {
            Some(stop) => stop.update(t, dt, &qa, &qda, present, &self.cfg.stop),
            None => StopOutput::PowerOff,
        };
        match out {
            StopOutput::Track(sp) => {
                self.q_cmd = JointVector::from(sp.q);
                self.qd_cmd = JointVector::from(sp.qd);
                self.qdd_cmd = JointVector::from(sp.qdd);
                self.pd(&sp, q, qd)
            }
            StopOutput::PowerOff => JointVector::zeros(),
        }
    }

    /// Torques to drive volts within the joint's and the drive's torque limits; a limit
    /// hit for more than `max_saturated_cycles` in a row is a fault, a value that is not
    /// finite commands 0 V and trips one.
    fn volts_for(&mut self, torque: &JointVector<N>) -> [f64; N] {
        let mut volts = [0.0; N];
        let mut saturated = false;
        for j in 0..N.min(self.chain.dof()) {
            let limit = self.chain.joints()[j].limits.effort.min(self.cfg.drives[j].max_torque);
            let t = torque[j].clamp(-limit, limit);
            saturated |= t != torque[j];
            let v = self.cfg.drives[j].volts_for_torque(t);
            saturated |= (v * self.cfg.drives[j].torque_per_volt() - t).abs() > 1e-9;
            volts[j] = v;
        }
        if !volts.iter().all(|v| v.is_finite()) {
            self.trip(Fault::NotFinite, None);
            volts = [0.0; N];
        }
        self.saturated_cycles = if saturated { self.saturated_cycles + 1 } else { 0 };
        if self.saturated_cycles > self.cfg.max_saturated_cycles {
            self.trip(Fault::TorqueLimit, None);
        }
        volts
    }

    /// The drives: off in init and in a drives-off fault, else enabled (when wanted) and
    /// commanded; returns the volts really sent.
    fn command_drives<D: MotorDrives<N>>(&mut self, drives: &mut D, volts: [f64; N]) -> [f64; N] {
        let drives_off = self.stop_category() == Some(StopCategory::Stop0);
        if drives_off || self.phase == Phase::Init {
            drives.safe_stop();
            return [0.0; N];
        }
        if !drives.is_enabled()
            && self.drives_wanted
            && let Err(e) = drives.enable()
        {
            self.trip_caused(Fault::DriveFault, None, Some(e.kind()));
        }
        match drives.command_volts(&volts) {
            Ok(clamped) if !clamped.is_empty() => {
                self.trip(Fault::VoltageLimit, None);
                volts
            }
            Ok(_) => volts,
            Err(e) => {
                self.trip_caused(Fault::DriveFault, None, Some(e.kind()));
                drives.safe_stop();
                [0.0; N]
            }
        }
    }

    /// PD with gravity compensation: `tau = Kp (q_d - q) + Kd (qd_d - qd) + g(q)`, plus,
    /// with [`ControllerConfig::inertia_feedforward`], the model's inertial torques along
    /// the reference (the RNEA at `q`, `qd_d`, `qdd_d` without gravity) and its friction
    /// at `qd_d`.
    fn pd(&self, sp: &Setpoint<N>, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        // Not under admittance: its reference's acceleration carries the estimated force's
        // noise, which M(q) qdd_d would hand straight to the motors.
        let admittance =
            matches!(self.phase, Phase::Running(Mode::JointAdmittance | Mode::CartesianAdmittance));
        let gravity = if self.cfg.gravity_compensation { self.base.gravity } else { Vec3::zeros() };
        let mut tau = if self.cfg.inertia_feedforward && !admittance {
            // One RNEA for both: it is affine in the base's acceleration (gravity folded
            // in), so with gravity at the reference's rates it is g(q) plus the weightless
            // RNEA (in water too: buoyancy sees only gravity, added mass and drag only the
            // motion).
            let qd_d = JointVector::from(sp.qd);
            self.chain.rnea(q, &qd_d, &JointVector::from(sp.qdd), &BaseMotion::fixed(gravity))
                + self.chain.friction_torques(&qd_d)
        } else if self.cfg.gravity_compensation {
            // `q` is the measured joints: this cycle's workspace has g(q).
            self.gravity_q
        } else {
            JointVector::zeros()
        };
        for j in 0..self.chain.dof() {
            tau[j] += self.cfg.kp[j] * (sp.q[j] - q[j]) + self.cfg.kd[j] * (sp.qd[j] - qd[j]);
        }
        tau
    }

    /// Move the anchor to this cycle's contact when the law acts at the contact and one is
    /// located on another link or farther than [`REANCHOR_M`]; back to the tool when it
    /// acts at the tool. True when it moved.
    fn update_anchor(&mut self, q: &JointVector<N>, contact: &Contact) -> bool {
        let next = match self.interaction {
            InteractionPoint::Tool => Anchor::tool(&self.chain),
            InteractionPoint::Contact if contact.is_located() => {
                let link_pose = self.chain.link_poses(q)[contact.link];
                let point = link_pose.inverse_transform_point(&contact.point.into()).coords;
                let near =
                    self.anchor.link == contact.link && (self.anchor.point - point).norm() <= REANCHOR_M;
                if near { self.anchor } else { Anchor { link: contact.link, point } }
            }
            InteractionPoint::Contact => self.anchor,
        };
        let moved = next != self.anchor;
        self.anchor = next;
        moved
    }

    /// The force and moment the Cartesian admittance yields to at the anchor. At the tool:
    /// where the axes are the position, the tool force that explains the external wrench
    /// best; where they are the pose, the whole external wrench taken to the tool (force,
    /// and moment about the tool point). At the contact: the located force (none while
    /// nothing is located).
    fn anchor_wrench(
        &self,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> ([f64; 3], [f64; 3]) {
        let contact = &seen.contact;
        match self.interaction {
            // A redundant arm holds its tool against a push located before its last link:
            // the null space yields to it (`null_space`).
            InteractionPoint::Tool
                if self.redundant() && contact.is_located() && contact.link + 1 < self.chain.dof() =>
            {
                ([0.0; 3], [0.0; 3])
            }
            InteractionPoint::Tool if self.axes == CartesianAxes::Pose => {
                let f = Vec3::new(seen.wrench[0], seen.wrench[1], seen.wrench[2]);
                let m = Vec3::new(seen.wrench[3], seen.wrench[4], seen.wrench[5]) - tool.position().cross(&f);
                ([f.x, f.y, f.z], [m.x, m.y, m.z])
            }
            InteractionPoint::Tool => ([est.tool_force.x, est.tool_force.y, est.tool_force.z], [0.0; 3]),
            InteractionPoint::Contact if contact.is_located() && contact.link == self.anchor.link => {
                ([contact.force.x, contact.force.y, contact.force.z], [0.0; 3])
            }
            InteractionPoint::Contact => ([0.0; 3], [0.0; 3]),
        }
    }

    fn run(
        &mut self,
        mode: Mode,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> JointVector<N> {
        let contact = &seen.contact;
        let dt = self.cfg.dt_s;
        let sp = self.trajectory.at(self.time_s - self.run_start_s);
        let moved =
            matches!(mode, Mode::CartesianAdmittance | Mode::Impedance) && self.update_anchor(q, contact);
        let (link, frame) = (self.anchor.link, self.anchor.frame());
        // The anchor is on a link of the chain (the tool's, or a located contact's, checked
        // against the chain by `set_surface`); only a chain without joints has none, and
        // then, as `tool_kinematics`, the frame itself with no Jacobian.
        let at = |chain: &Chain<N>, q: &JointVector<N>| {
            chain
                .frame_kinematics(q, link, &frame)
                .unwrap_or(ToolKinematics { pose: frame, jacobian: Jacobian::zeros() })
        };
        match mode {
            Mode::Position => {
                self.q_cmd = JointVector::from(sp.q);
                self.qd_cmd = JointVector::from(sp.qd);
                self.qdd_cmd = JointVector::from(sp.qdd);
                self.track_within_soft_limits(q, qd)
            }
            Mode::JointAdmittance => {
                let tau: [f64; N] = core::array::from_fn(|j| est.tau_ext[j]);
                let (x, xd, xdd) = self.joint.step(&tau, dt);
                self.q_cmd = JointVector::from_fn(|j, _| sp.q[j] + x[j]);
                self.qd_cmd = JointVector::from_fn(|j, _| sp.qd[j] + xd[j]);
                self.qdd_cmd = JointVector::from_fn(|j, _| sp.qdd[j] + xdd[j]);
                self.track_within_soft_limits(q, qd) - est.tau_ext * self.cfg.force_feedforward
            }
            Mode::CartesianAdmittance => {
                // The anchor's target: where the trajectory puts it plus the admittance
                // offset (and at the tool, where the axes are the pose, its orientation
                // turned by the rotational offset); the joint command follows it by one
                // damped least-squares step per cycle.
                let traj = at(&self.chain, &JointVector::from(sp.q));
                let traj_qd = JointVector::from(sp.qd);
                // The trajectory's own joint motion goes into the command as it is (near a
                // singularity a least-squares step could not rebuild it from the tool's
                // motion); the step below corrects what the admittance adds.
                self.q_cmd += JointVector::from(sp.q) - self.traj_q_prev;
                self.traj_q_prev = JointVector::from(sp.q);
                let commanded = at(&self.chain, &self.q_cmd);
                let (here, jv) = (commanded.position(), commanded.linear_jacobian());
                if moved {
                    // The new point's own offset and rate: the command does not jump.
                    let x = here - traj.position();
                    let xd = jv * self.qd_cmd - traj.linear_jacobian() * traj_qd;
                    self.cartesian.set_state([x.x, x.y, x.z], [xd.x, xd.y, xd.z]);
                }
                let (force, moment) = self.anchor_wrench(tool, est, seen);
                let (x, xd, _) = self.cartesian.step(&force, dt);
                self.equilibrium = traj.position();
                let target = traj.position() + Vec3::from(x);
                // The rates: the trajectory's joints, plus the admittance's own.
                let (step, adm_qd) = if self.pose_at_anchor() {
                    let (th, thd, _) = self.rotational.step(&moment, dt);
                    let r_target = Rotation3::new(Vec3::from(th)) * traj.pose.rotation;
                    let e_r = orientation_error(&r_target, &commanded.pose.rotation);
                    let e = SVector::<f64, 6>::from_fn(
                        |i, _| if i < 3 { target[i] - here[i] } else { e_r[i - 3] },
                    );
                    let v = SVector::<f64, 6>::from_fn(|i, _| if i < 3 { xd[i] } else { thd[i - 3] });
                    // Near a singularity the step is damped more (its gain in the lost
                    // direction bounded), so noise there does not throw the joints about.
                    let lambda2 = singular_damping(manipulability(&commanded.jacobian));
                    (
                        dls_damped(&commanded.jacobian, &e, lambda2),
                        dls_damped(&commanded.jacobian, &v, lambda2),
                    )
                } else {
                    (dls(&jv, &(target - here)), dls(&jv, &Vec3::from(xd)))
                };
                let mut qd_cmd = traj_qd + adm_qd;
                self.q_cmd += step;
                if self.pose_at_anchor() && self.redundant() {
                    // The null space: its admittance yields to the external joint torques the
                    // tool's task does not take, about the posture; the command moves there
                    // within the null space of the tool's Jacobian (the tool holds).
                    let j = &commanded.jacobian;
                    let jjt =
                        j * j.transpose() + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
                    if let Some(c) = jjt.cholesky() {
                        let null = nalgebra::SMatrix::<f64, N, N>::identity() - j.transpose() * c.solve(j);
                        let tau = null * self.proximal_push_torques(q, contact);
                        let (z, zd, _) = self.null.step(&core::array::from_fn(|i| tau[i]), dt);
                        let posture = self.cfg.posture.unwrap_or(sp.q);
                        // Joint-limit avoidance: the reference stays out of each joint's
                        // zone inside its soft limits (at most half the soft range: the
                        // middle of a narrow joint), and a joint held at the zone's edge
                        // weighs LIMIT_WEIGHT times the others in the null-space step (the
                        // weighted least-squares motion in the null space toward the
                        // reference; with equal weights the projection): the others give way.
                        let mut weight = JointVector::<N>::from_element(1.0);
                        let reference = JointVector::from_fn(|i, _| {
                            let (lower, upper) = self.soft_bounds(i);
                            let zone = self.cfg.null_limit_zone_rad.min(0.5 * (upper - lower));
                            let wanted = posture[i] + z[i];
                            let r = wanted.clamp(lower + zone, upper - zone);
                            if r != wanted {
                                weight[i] = LIMIT_WEIGHT;
                            }
                            r
                        });
                        let back = 1.0 - libm::exp(-dt / NULL_RETURN_S);
                        let e = reference - self.q_cmd;
                        let step = if weight.iter().all(|&w| w == 1.0) {
                            null * e
                        } else {
                            // min (e - s)ᵀ W (e - s) with J s = 0: s = (I - W⁻¹Jᵀ(J W⁻¹ Jᵀ)⁻¹ J) e,
                            // damped as the projector.
                            let w_inv =
                                nalgebra::SMatrix::<f64, N, N>::from_diagonal(&weight.map(|w| 1.0 / w));
                            let jw = w_inv * j.transpose();
                            let a = j * jw + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
                            a.cholesky().map_or(null * e, |c| e - jw * c.solve(&(j * e)))
                        };
                        self.q_cmd += step * back;
                        qd_cmd += null * JointVector::from(zd);
                    }
                }
                // The joints past the anchor's link do not move it: back to the trajectory.
                let back = 1.0 - libm::exp(-dt / DISTAL_RETURN_S);
                for j in link + 1..self.chain.dof() {
                    self.q_cmd[j] += back * (sp.q[j] - self.q_cmd[j]);
                    qd_cmd[j] = sp.qd[j] + (sp.q[j] - self.q_cmd[j]) / DISTAL_RETURN_S;
                }
                self.qdd_cmd = (qd_cmd - self.qd_cmd) / dt;
                self.qd_cmd = qd_cmd;
                // The clamp acts on the integrated command itself: no wind-up past the limit.
                let tau = self.track_within_soft_limits(q, qd);
                if self.cfg.force_feedforward > 0.0 {
                    let here =
                        if self.anchor == Anchor::tool(&self.chain) { *tool } else { at(&self.chain, q) };
                    let load = self.yielded_torques(&here, &force, &moment, q, contact);
                    tau - load * self.cfg.force_feedforward
                } else {
                    tau
                }
            }
            Mode::Impedance => {
                // tau = g(q) + Jvᵀ (K (x_d - x) + D (xd_d - xd)) - D_joint qd at the anchor,
                // + Jwᵀ (K_r log(R_d Rᵀ) + D_r (w_d - w)) at the tool where the axes are the pose.
                let q_traj = JointVector::from(sp.q);
                let traj_qd = JointVector::from(sp.qd);
                let traj = at(&self.chain, &q_traj);
                let x_d = traj.position();
                self.equilibrium = x_d;
                let xd_d = traj.linear_jacobian() * traj_qd;
                self.q_cmd = q_traj;
                self.qd_cmd = traj_qd;
                self.qdd_cmd = JointVector::from(sp.qdd);
                let here = if self.anchor == Anchor::tool(&self.chain) { *tool } else { at(&self.chain, q) };
                let (x, jv) = (here.position(), here.linear_jacobian());
                let xd = jv * qd;
                let p = *self.impedance.step(dt);
                let f =
                    Vec3::from_fn(|i, _| p.stiffness[i] * (x_d[i] - x[i]) + p.damping[i] * (xd_d[i] - xd[i]));
                let mut tau = jv.transpose() * f - qd * p.joint_damping;
                if self.pose_at_anchor() {
                    let jw = here.angular_jacobian();
                    let e_r = orientation_error(&traj.pose.rotation, &here.pose.rotation);
                    let w_err = traj.angular_jacobian() * traj_qd - jw * qd;
                    let m = Vec3::from_fn(|i, _| {
                        p.rotational_stiffness[i] * e_r[i] + p.rotational_damping[i] * w_err[i]
                    });
                    tau += jw.transpose() * m;
                    if self.redundant() {
                        tau += self.null_space_impedance(&here, q, qd, &sp.q, contact, dt);
                    }
                }
                // The joints past the anchor's link: the position loop holds their trajectory.
                for j in link + 1..self.chain.dof() {
                    tau[j] += self.cfg.kp[j] * (sp.q[j] - q[j]) + self.cfg.kd[j] * (sp.qd[j] - qd[j]);
                }
                tau += self.gravity_q;
                tau + self.soft_limit_push(q, qd)
            }
        }
    }

    /// Impedance's null space on a redundant arm: a joint-space spring and damper toward
    /// the posture (each joint's kept out of its limit zone), `N (K (q_p - q) - D qd)` with
    /// the null-space admittance's stiffness and damping per joint and the kinematic
    /// projector `N = I - J⁺J` of the tool's Jacobian at the measured joints (symmetric, so
    /// the same in torque space; not dynamically consistent: a little of it reaches the
    /// tool, which the tool's own stiffness takes). With the load fed forward
    /// ([`ControllerConfig::force_feedforward`]) the share of a push located before the last
    /// link that the tool's task would feel, `(I - N) J_cᵀ F`, is cancelled: the tool holds
    /// and the null space alone yields to it.
    fn null_space_impedance(
        &mut self,
        here: &ToolKinematics<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        trajectory_q: &[f64; N],
        contact: &Contact,
        dt: f64,
    ) -> JointVector<N> {
        // The gains ramp as in admittance (its state stays at rest: no force drives it).
        self.null.step(&[0.0; N], dt);
        let p = *self.null.params();
        let j = &here.jacobian;
        let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
        let Some(c) = jjt.cholesky() else { return JointVector::zeros() };
        let null = nalgebra::SMatrix::<f64, N, N>::identity() - j.transpose() * c.solve(j);
        let posture = self.cfg.posture.unwrap_or(*trajectory_q);
        let spring = JointVector::from_fn(|i, _| {
            let (lower, upper) = self.soft_bounds(i);
            let zone = self.cfg.null_limit_zone_rad.min(0.5 * (upper - lower));
            let target = posture[i].clamp(lower + zone, upper - zone);
            p[i].stiffness * (target - q[i]) - p[i].damping() * qd[i]
        });
        let mut tau = null * spring;
        if self.cfg.force_feedforward > 0.0 {
            let push = self.proximal_push_torques(q, contact);
            tau -= (push - null * push) * self.cfg.force_feedforward;
        }
        tau
    }

    /// The joint torques of a push located before the last link, `J_cᵀ F` at the located
    /// point from the base sensor's force (which joint friction does not hide, unlike the
    /// motor torques); zero otherwise.
    fn proximal_push_torques(&self, q: &JointVector<N>, contact: &Contact) -> JointVector<N> {
        if !(contact.is_located() && contact.link + 1 < self.chain.dof()) {
            return JointVector::zeros();
        }
        let point =
            self.chain.link_poses(q)[contact.link].inverse_transform_point(&contact.point.into()).coords;
        self.chain
            .point_jacobian(q, contact.link, &point)
            .map_or(JointVector::zeros(), |j| j.fixed_rows::<3>(0).transpose() * contact.force)
    }

    /// The joint torques of the load the Cartesian admittance yields to: its `force` and
    /// `moment` at the anchor (`here`, at the measured joints) through the anchor's
    /// Jacobian, plus, on a redundant arm, the push located before the last link that the
    /// null space yields to.
    fn yielded_torques(
        &self,
        here: &ToolKinematics<N>,
        force: &[f64; 3],
        moment: &[f64; 3],
        q: &JointVector<N>,
        contact: &Contact,
    ) -> JointVector<N> {
        let mut tau = here.linear_jacobian().transpose() * Vec3::from(*force);
        if self.pose_at_anchor() {
            tau += here.angular_jacobian().transpose() * Vec3::from(*moment);
            if self.redundant() {
                tau += self.proximal_push_torques(q, contact);
            }
        }
        tau
    }

    /// More joints than the tool's pose needs: a null space to use.
    fn redundant(&self) -> bool {
        self.axes == CartesianAxes::Pose && self.chain.dof() > 6
    }

    /// The law controls the anchor's orientation too: the axes are the pose and the anchor
    /// is the tool (a contact is a point: its law is translational).
    fn pose_at_anchor(&self) -> bool {
        self.axes == CartesianAxes::Pose && self.anchor == Anchor::tool(&self.chain)
    }

    /// The PD loop on the commanded reference, each joint's reference first clamped into
    /// its soft limits (at rest there: its speed and acceleration zeroed), flagged in
    /// [`CycleSample::soft_limited`].
    fn track_within_soft_limits(&mut self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        for j in 0..self.chain.dof() {
            let (lower, upper) = self.soft_bounds(j);
            let c = self.q_cmd[j];
            if c < lower || c > upper {
                self.q_cmd[j] = c.clamp(lower, upper);
                self.qd_cmd[j] = 0.0;
                self.qdd_cmd[j] = 0.0;
                self.soft_limited |= 1 << j;
            }
        }
        let sp = Setpoint {
            q: core::array::from_fn(|j| self.q_cmd[j]),
            qd: core::array::from_fn(|j| self.qd_cmd[j]),
            qdd: core::array::from_fn(|j| self.qdd_cmd[j]),
        };
        self.pd(&sp, q, qd)
    }

    /// Impedance has no reference to clamp: a joint pushed past a soft limit meets a wall,
    /// the position loop's stiffness from the soft limit, damped while it moves outwards.
    fn soft_limit_push(&mut self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        let mut tau = JointVector::zeros();
        for j in 0..self.chain.dof() {
            let (lower, upper) = self.soft_bounds(j);
            let (past, outward) = if q[j] > upper {
                (q[j] - upper, qd[j].max(0.0))
            } else if q[j] < lower {
                (q[j] - lower, qd[j].min(0.0))
            } else {
                continue;
            };
            tau[j] = -self.cfg.kp[j] * past - self.cfg.kd[j] * outward;
            self.soft_limited |= 1 << j;
        }
        tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one table of mode and phase names: each name parses back to its mode, in the
    /// spellings the configuration (kebab), Python (snake) and operators use.
    #[test]
    fn mode_and_phase_names_round_trip() {
        for m in Mode::ALL {
            assert_eq!(m.name().parse::<Mode>(), Ok(m));
            assert_eq!(m.name().replace('_', "-").to_uppercase().parse::<Mode>(), Ok(m));
            assert_eq!(Mode::from_code(m as u32), Some(m));
        }
        assert_eq!("admittance".parse::<Mode>(), Ok(Mode::CartesianAdmittance));
        assert_eq!(" cartesian-impedance ".parse::<Mode>(), Ok(Mode::Impedance));
        assert_eq!("force".parse::<Mode>(), Err(UnknownMode));
        assert_eq!("joint_admittanc".parse::<Mode>(), Err(UnknownMode));
        assert_eq!(Mode::from_code(4), None);
        assert_eq!(Mode::CartesianAdmittance.label(), "Cartesian admittance");
        let phases = [Phase::Init, Phase::Tare, Phase::Ready, Phase::Running(Mode::Impedance), Phase::Fault];
        let names: [&str; 5] = core::array::from_fn(|i| phases[i].name());
        assert_eq!(names, ["init", "tare", "ready", "running", "fault"]);
        assert_eq!(Phase::name_of_code(9), "unknown");
    }

    /// A share fed forward outside 0..=1 (or NaN) and a posture past a soft limit are
    /// refused by name; the edges are accepted.
    #[test]
    fn feedforward_share_and_posture_are_checked() {
        let chain = kraken_dynamics::models::lab_2dof();
        let with = |ff: f64, posture: Option<[f64; 2]>| {
            let cfg = ControllerConfig { force_feedforward: ff, posture, ..ControllerConfig::<2>::lab() };
            Controller::new(chain.clone(), cfg).map(|_| ())
        };
        assert_eq!(with(0.0, None), Ok(()));
        assert_eq!(with(1.0, Some([0.0, 1.0])), Ok(()));
        for ff in [-0.1, 1.01, f64::NAN] {
            assert_eq!(with(ff, None), Err(ParamError::Setting("force_feedforward (a share, 0 to 1)")));
        }
        let upper = chain.joints()[1].limits.upper;
        for bad in [upper, upper - 0.01, f64::NAN] {
            assert_eq!(
                with(0.0, Some([0.0, bad])),
                Err(ParamError::Setting("posture (every joint within its soft limits)"))
            );
        }
    }
}
