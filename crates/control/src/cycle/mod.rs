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

pub use crate::impedance::{ImpedanceLimits, ImpedanceParams};
pub use command::{Command, CommandError};
pub use config::{ControllerConfig, MOVE_SPEED_SHARE};
pub use law::{LIMIT_WEIGHT, NULL_RETURN_S};
pub use mode::{Mode, Phase, UnknownMode};
pub use sample::CycleSample;

use crate::admittance::{Admittance, AxisParams, ParamError};
use crate::base_motion::BaseMotionFilter;
use crate::cartesian::{CartesianAxes, TaskAxis};
use crate::contact::{ContactLocator, LocatorConfig};
use crate::delay::SensorFilterReplica;
use crate::estimate::JointEstimator;
use crate::external::ExternalWrenchEstimator;
use crate::impedance::LiveImpedance;
use crate::interaction::{Anchor, InteractionPoint};
use crate::payload::Payload;
#[cfg(doc)]
use crate::safety::Fault;
use crate::safety::{StopCategory, Supervisor};
use crate::stop::Stop;
use crate::trajectory::Trajectory;
use kraken_dynamics::geometry::{Geometry, GeometryError};
use kraken_dynamics::{BaseMotion, Chain, JointVector, Vec3};
use kraken_hal::imu::{BaseMotionSensor, ImuSample};
use kraken_hal::lowpass::LowPass;
use kraken_hal::{Encoders, Error, ErrorKind, ForceTorqueSensor, MotorDrives};

mod command;
mod config;
mod law;
mod mode;
mod output;
mod sample;
mod supervise;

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
    /// The Cartesian spring's rest point this cycle (NaN without one): for the sample.
    equilibrium: Vec3,
    /// `g(q)` at this cycle's measured joints (buoyancy included in water), from its
    /// kinematic workspace ([`Chain::cycle_kinematics`]): what the PD loop and the
    /// impedance compensate.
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
        check_config(&chain, &cfg)?;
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
}

/// The settings [`Controller::new`] refuses before it builds anything (the admittance and
/// impedance parameters are checked as they are built).
fn check_config<const N: usize>(chain: &Chain<N>, cfg: &ControllerConfig<N>) -> Result<(), ParamError> {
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
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
