//! The operator's and the runtime's commands, why one is refused, and how the controller
//! applies them (the payload, the tare's start, a set-point move).

#[cfg(doc)]
use super::ControllerConfig;
use super::{Controller, MOVE_SPEED_SHARE, Mode, Phase};
use crate::admittance::{AxisParams, ParamError};
use crate::cartesian::{CartesianAxes, TaskAxis};
#[cfg(doc)]
use crate::impedance::ImpedanceLimits;
use crate::interaction::{Anchor, InteractionPoint};
use crate::payload::{Payload, PayloadError};
use crate::safety::ClearRefused;
use crate::trajectory::Trajectory;
use kraken_dynamics::JointVector;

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

impl<const N: usize> Command<N> {
    /// A gain about a rotational axis (or of the null space), which only an arm that
    /// controls its tool's pose has.
    fn sets_rotation(&self) -> bool {
        match self {
            Command::SetRotationalAdmittance(_)
            | Command::SetRotationalImpedance { .. }
            | Command::SetNullSpace(_) => true,
            Command::SetAxisAdmittance { axis, .. } | Command::SetAxisImpedance { axis, .. } => {
                axis.is_rotational()
            }
            _ => false,
        }
    }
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

impl<const N: usize> Controller<N> {
    /// Apply a command.
    ///
    /// # Errors
    /// [`CommandError`]; nothing changes then.
    pub fn command(&mut self, cmd: Command<N>) -> Result<(), CommandError> {
        if cmd.sets_rotation() && self.axes != CartesianAxes::Pose {
            return Err(CommandError::NoOrientation(self.chain.dof()));
        }
        match (cmd, self.phase) {
            (Command::SetPayload(p), _) => self.set_payload(p),
            (Command::Tare, Phase::Ready | Phase::Running(_)) => {
                self.begin_tare();
                Ok(())
            }
            (Command::Start { mode, trajectory }, Phase::Ready) => self.start(mode, trajectory),
            (Command::Stop, Phase::Running(_)) => {
                self.hold_here();
                self.operator_armed = false;
                self.phase = Phase::Ready;
                Ok(())
            }
            (Command::MoveTo { q, duration_s }, Phase::Running(_)) => self.move_to(q, duration_s),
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
            (Command::SetAxisAdmittance { axis, params }, _) => self.set_axis_admittance(axis, params),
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
            (Command::ClearFaults, Phase::Fault) => self.clear_faults(),
            (Command::Heartbeat, _) => {
                self.last_heartbeat_s = Some(self.time_s);
                Ok(())
            }
            (_, phase) => Err(CommandError::NotAllowed(phase)),
        }
    }

    /// [`Command::Start`] from ready: the run begins at the trajectory's start (`None`:
    /// holding the present position), the admittances at rest, the anchor at the tool.
    fn start(&mut self, mode: Mode, trajectory: Option<Trajectory<N>>) -> Result<(), CommandError> {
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

    /// [`Command::MoveTo`] while running: a minimum-jerk path from the present set-point
    /// to `q`, checked against the soft limits and the joints' speed and acceleration.
    fn move_to(&mut self, q: [f64; N], duration_s: f64) -> Result<(), CommandError> {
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

    /// [`Command::SetAxisAdmittance`]: the translational or the rotational admittance's axis.
    fn set_axis_admittance(&mut self, axis: TaskAxis, params: AxisParams) -> Result<(), CommandError> {
        let (adm, i) = if axis.is_rotational() {
            (&mut self.rotational, axis.index() - 3)
        } else {
            (&mut self.cartesian, axis.index())
        };
        adm.set_axis_target(i, params).map_err(CommandError::Invalid)
    }

    /// [`Command::ClearFaults`] in a fault: once the causes are gone, back to ready holding
    /// the position, or to tare (the tare never completed or was lost), or to init (no
    /// reading yet).
    fn clear_faults(&mut self) -> Result<(), CommandError> {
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

    /// The payload the model carries now.
    pub fn payload(&self) -> Payload {
        self.payload
    }

    /// Carry `p` on the model's last link from now on, checked first.
    pub(super) fn set_payload(&mut self, p: Payload) -> Result<(), CommandError> {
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

    pub(super) fn begin_tare(&mut self) {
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

    pub(super) fn hold_here(&mut self) {
        let s = self.estimator.state();
        self.hold_q = s.q;
        self.trajectory = Trajectory::Hold(s.q);
        self.q_cmd = JointVector::from(s.q);
        self.qd_cmd = JointVector::zeros();
        self.qdd_cmd = JointVector::zeros();
    }
}
