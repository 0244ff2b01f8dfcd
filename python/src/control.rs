//! `kraken.Controller` (the 500 Hz cycle stepped from Python) and `kraken.SimArm` (the
//! project's simulated arm, steppable).
//!
//! `Controller<N>::step` reads a force/torque sensor, encoders and drives through the HAL
//! traits. For sim-in-the-loop with another simulator (MuJoCo, PyBullet) the binding
//! implements those traits over the numbers Python gives: the joint angles become encoder
//! counts (quantised with the configured scale, as real encoders are), the measured wrench
//! a sensor sample with a fresh counter, and the drives capture the volts the cycle writes,
//! which come back as joint torques through the drive model. The joint count is dispatched
//! to `Controller<N>` / `SimArm<N>` with `N` in 1..=8, as kraken-ctl does.

use crate::arrays::{mat2, vec1, vector};
use crate::dynamics::Robot;
use crate::errors::{CommandRefused, err};
use kraken_control::admittance::AxisParams;
use kraken_control::cartesian::AxisSelection;
use kraken_control::contact::LocatorConfig;
use kraken_control::{
    Command, Controller as Ctrl, ControllerConfig, CycleSample, InteractionPoint, Mode, Payload, Phase,
};
use kraken_dynamics::{Chain, HostChain, JointVector, Vec3};
use kraken_hal::sim::filter::JR3_RATE_HZ;
use kraken_hal::sim::world::ScriptedForce;
use kraken_hal::sim::{SimArm as Sim, SimConfig, Truth, TruthRanges, TruthTerms};
use kraken_hal::{
    DriveModel, EncoderScale, Encoders, ErrorKind, ErrorType, FilterStage, ForceTorqueSensor, JointMask,
    MotorDrives, SensorStatus, StopInput, WrenchSample, clamp_volts,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::cell::RefCell;
use std::sync::Mutex;

use kraken_control::MAX_CONTROL_DOF;

fn resized<const N: usize>(chain: &HostChain) -> PyResult<Chain<N>> {
    chain.resized::<N>().map_err(|e| err(format!("model: {e}")))
}

/// One instance per joint count: `$ty<1>` ... `$ty<8>` (boxed: they differ in size), and
/// `From<$ty<N>>` for each, which `make_dof!` needs for every count of
/// `kraken_control::dispatch_control_dof!` (a count without a variant does not compile).
macro_rules! any_dof {
    ($any:ident, $ty:ident) => {
        any_dof!(@variants $any, $ty, D1 1, D2 2, D3 3, D4 4, D5 5, D6 6, D7 7, D8 8);
    };
    (@variants $any:ident, $ty:ident, $($v:ident $n:literal),*) => {
        enum $any {
            $($v(Box<$ty<$n>>),)*
        }
        $(impl From<$ty<$n>> for $any {
            fn from(x: $ty<$n>) -> Self {
                Self::$v(Box::new(x))
            }
        })*
    };
}

/// Evaluate `$body` with `$v` bound to the instance, whatever its joint count.
macro_rules! with_dof {
    ($any:ident, $e:expr, $v:ident => $body:expr) => {
        match $e {
            $any::D1($v) => $body,
            $any::D2($v) => $body,
            $any::D3($v) => $body,
            $any::D4($v) => $body,
            $any::D5($v) => $body,
            $any::D6($v) => $body,
            $any::D7($v) => $body,
            $any::D8($v) => $body,
        }
    };
}

/// Build the `$any` of `$make::<n>(...)` for the chain's joint count `n`.
macro_rules! make_dof {
    ($any:ident, $dof:expr, $make:ident ( $($arg:expr),* )) => {
        kraken_control::dispatch_control_dof!($dof,
            N => $any::from($make::<N>($($arg),*)?),
            d => return Err(err(format!(
                "the controller and the simulator run arms of 1 to {MAX_CONTROL_DOF} joints; this one has {d}"
            )))
        )
    };
}

// ---- HAL adapters over Python's numbers ---------------------------------------------

/// The measured wrench Python gave, as a sensor sample with a counter that advances
/// once per step (so the cycle never sees it stale).
struct GivenSensor {
    wrench: [f64; 6],
    counter: u16,
}

impl ErrorType for GivenSensor {
    type Error = ErrorKind;
}

impl ForceTorqueSensor for GivenSensor {
    fn read_wrench(&mut self) -> Result<WrenchSample, ErrorKind> {
        Ok(WrenchSample {
            wrench_sensor: self.wrench,
            counter: self.counter,
            status: SensorStatus::default(),
        })
    }
    fn tare(&mut self) -> Result<(), ErrorKind> {
        // The cycle tares in software (its bias estimate); there is no hardware offset here.
        Ok(())
    }
    fn set_filter(&mut self, _stage: FilterStage) -> Result<(), ErrorKind> {
        // The caller's simulator delivers the wrench already filtered as it likes.
        Ok(())
    }
    fn filter(&self) -> FilterStage {
        FilterStage::F0
    }
}

/// The joint angles Python gave, turned into encoder counts.
struct GivenEncoders<const N: usize> {
    q: [f64; N],
    scales: [EncoderScale; N],
}

impl<const N: usize> ErrorType for GivenEncoders<N> {
    type Error = ErrorKind;
}

impl<const N: usize> Encoders<N> for GivenEncoders<N> {
    fn read_counts(&mut self) -> Result<[i64; N], ErrorKind> {
        // NOTE: a NaN angle has no count; a real encoder channel would fail, so does this.
        if self.q.iter().any(|v| !v.is_finite()) {
            return Err(ErrorKind::OutOfRange);
        }
        Ok(core::array::from_fn(|i| self.scales[i].counts(self.q[i])))
    }
    fn scales(&self) -> &[EncoderScale; N] {
        &self.scales
    }
}

/// Drives that remember what the cycle commanded.
struct CapturedDrives<const N: usize> {
    models: [DriveModel; N],
    enabled: bool,
    volts: [f64; N],
}

impl<const N: usize> ErrorType for CapturedDrives<N> {
    type Error = ErrorKind;
}

impl<const N: usize> MotorDrives<N> for CapturedDrives<N> {
    fn enable(&mut self) -> Result<(), ErrorKind> {
        self.volts = [0.0; N];
        self.enabled = true;
        Ok(())
    }
    fn disable(&mut self) -> Result<(), ErrorKind> {
        self.safe_stop();
        Ok(())
    }
    fn safe_stop(&mut self) {
        self.volts = [0.0; N];
        self.enabled = false;
    }
    fn is_enabled(&self) -> bool {
        self.enabled
    }
    fn stop_input(&mut self) -> Result<StopInput, ErrorKind> {
        // Python hands over angles and a wrench only: no E-stop circuit behind these drives.
        Ok(StopInput::Released)
    }
    fn command_volts(&mut self, volts: &[f64; N]) -> Result<JointMask, ErrorKind> {
        if !self.enabled {
            return Err(ErrorKind::NotReady);
        }
        let limits = core::array::from_fn(|i| self.models[i].volt_limit);
        match clamp_volts(volts, &limits) {
            Ok((volts, clamped)) => {
                self.volts = volts;
                Ok(clamped)
            }
            Err(_) => {
                self.volts = [0.0; N];
                Err(ErrorKind::OutOfRange)
            }
        }
    }
}

impl<const N: usize> CapturedDrives<N> {
    /// Joint torques the drives produce for the volts in force (N·m), 0 when disabled.
    fn torque(&self) -> [f64; N] {
        core::array::from_fn(
            |i| if self.enabled { self.models[i].torque_for_volts(self.volts[i]) } else { 0.0 },
        )
    }
}

// ---- Controller ---------------------------------------------------------------------

struct CtrlState<const N: usize> {
    ctrl: Ctrl<N>,
    sensor: GivenSensor,
    encoders: GivenEncoders<N>,
    drives: CapturedDrives<N>,
    dt_s: f64,
    /// Caller's time of the first step and of the last.
    t0: Option<f64>,
    last_t: f64,
    steps: u64,
    last: Option<CycleSample<N>>,
}

/// Settings of a [`Controller`], as Python gives them.
struct Settings {
    dt_s: f64,
    kp: Vec<f64>,
    kd: Vec<f64>,
    gravity_compensation: bool,
    axis: AxisParams,
    collision_force_n: f64,
    tare_cycles: u32,
    tare_settle_cycles: u32,
    counts_per_rev: f64,
    interaction: InteractionPoint,
    force_feedforward: f64,
}

fn new_ctrl<const N: usize>(robot: &Robot, s: &Settings) -> PyResult<CtrlState<N>> {
    let chain = resized::<N>(&robot.chain)?;
    let mut cfg = ControllerConfig::<N>::lab();
    cfg.dt_s = s.dt_s;
    cfg.kp = core::array::from_fn(|i| s.kp[i]);
    cfg.kd = core::array::from_fn(|i| s.kd[i]);
    cfg.gravity_compensation = s.gravity_compensation;
    cfg.cartesian = s.axis;
    cfg.joint = s.axis;
    cfg.collision_force_n = s.collision_force_n;
    cfg.tare_cycles = s.tare_cycles;
    cfg.tare_settle_cycles = s.tare_settle_cycles;
    cfg.base = robot.base;
    cfg.interaction = s.interaction;
    cfg.force_feedforward = s.force_feedforward;
    let drives = cfg.drives;
    let mut ctrl = Ctrl::new(chain, cfg).map_err(|e| err(format!("admittance parameters: {e}")))?;
    // The robot's surface (built-in or the URDF's collisions): the cycle locates contacts.
    match &robot.surface {
        Ok(g) => ctrl
            .set_surface(*g, LocatorConfig::DEFAULT)
            .map_err(|e| err(format!("the robot's surface: {e}")))?,
        Err(why) if s.interaction == InteractionPoint::Contact => {
            return Err(err(format!("interaction=\"contact\" needs a surface to locate contacts on: {why}")));
        }
        Err(_) => {}
    }
    let scale = EncoderScale { counts_per_rev: s.counts_per_rev, sign: 1.0, offset_rad: 0.0 };
    Ok(CtrlState {
        ctrl,
        sensor: GivenSensor { wrench: [0.0; 6], counter: 0 },
        encoders: GivenEncoders { q: [0.0; N], scales: [scale; N] },
        drives: CapturedDrives { models: drives, enabled: false, volts: [0.0; N] },
        dt_s: s.dt_s,
        t0: None,
        last_t: f64::NEG_INFINITY,
        steps: 0,
        last: None,
    })
}

impl<const N: usize> CtrlState<N> {
    fn step(&mut self, time_s: f64, q: &[f64], wrench: &[f64]) -> PyResult<[f64; N]> {
        if !time_s.is_finite() {
            return Err(err(format!("time is {time_s}: it must be finite")));
        }
        if time_s <= self.last_t {
            return Err(err(format!(
                "time {time_s} s does not advance past the last step's {} s",
                self.last_t
            )));
        }
        // The cycle expects one call per period: a call later than its slot is a late wake-up
        // (which the supervisor counts towards an overrun fault).
        let t0 = *self.t0.get_or_insert(time_s);
        let late_s = time_s - (t0 + self.steps as f64 * self.dt_s);
        let late_us = (late_s.max(0.0) * 1e6).round().min(f64::from(u32::MAX / 2)) as u32;
        self.encoders.q = core::array::from_fn(|i| q[i]);
        self.sensor.wrench = core::array::from_fn(|i| wrench[i]);
        self.sensor.counter = self.sensor.counter.wrapping_add(1);
        let sample = self.ctrl.step(&mut self.sensor, &mut self.encoders, &mut self.drives, late_us);
        self.last = Some(sample);
        self.last_t = time_s;
        self.steps += 1;
        Ok(self.drives.torque())
    }

    fn command(&mut self, what: &str, cmd: Command<N>) -> PyResult<()> {
        self.ctrl.command(cmd).map_err(|e| CommandRefused::new_err(format!("{what} refused: {e}")))
    }

    fn sample<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(s) = &self.last else { return Ok(None) };
        // Exhaustive: a new field of the cycle sample does not compile until Python has it.
        let CycleSample {
            time_s,
            q,
            qd,
            qdd,
            q_cmd,
            torque_cmd,
            volts,
            wrench_raw,
            wrench_ext,
            tool_force,
            unexplained,
            sensor_counter,
            phase,
            faults,
            stop,
            soft_limited,
            manipulability,
            contact,
            base,
            equilibrium,
        } = s;
        let d = PyDict::new(py);
        d.set_item("time", time_s)?;
        d.set_item("q", vec1(py, q))?;
        d.set_item("qd", vec1(py, qd))?;
        d.set_item("qdd", vec1(py, qdd))?;
        d.set_item("q_cmd", vec1(py, q_cmd))?;
        d.set_item("torque_cmd", vec1(py, torque_cmd))?;
        d.set_item("volts", vec1(py, volts))?;
        d.set_item("wrench_raw", vec1(py, wrench_raw))?;
        d.set_item("wrench_ext", vec1(py, wrench_ext))?;
        d.set_item("tool_force", vec1(py, tool_force))?;
        d.set_item("unexplained", unexplained)?;
        d.set_item("manipulability", manipulability)?;
        d.set_item("sensor_counter", sensor_counter)?;
        d.set_item("phase", phase.name())?;
        d.set_item("faults", faults.iter().map(|f| f.name()).collect::<Vec<_>>())?;
        d.set_item("stop", stop.map(|c| c.number()))?;
        d.set_item("soft_limited", (0..N).filter(|j| soft_limited & (1 << j) != 0).collect::<Vec<_>>())?;
        // The contact: its state's name, and where (None when not located).
        d.set_item("contact_state", contact.state.name())?;
        let located = contact.is_located();
        d.set_item("contact_link", located.then_some(contact.link))?;
        d.set_item("contact_point", located.then(|| vec1(py, contact.point.as_slice())))?;
        d.set_item("contact_force", located.then(|| vec1(py, contact.force.as_slice())))?;
        // The base motion the model used (base frame): gravity, angular velocity and
        // acceleration, linear acceleration, water velocity.
        d.set_item("base_gravity", vec1(py, base.gravity.as_slice()))?;
        d.set_item("base_angular_velocity", vec1(py, base.angular_velocity.as_slice()))?;
        d.set_item("base_angular_acceleration", vec1(py, base.angular_acceleration.as_slice()))?;
        d.set_item("base_linear_acceleration", vec1(py, base.linear_acceleration.as_slice()))?;
        d.set_item("water_velocity", vec1(py, base.water_velocity.as_slice()))?;
        // The Cartesian spring's rest point (base frame), None without one.
        let rest = equilibrium.iter().all(|v| v.is_finite());
        d.set_item("equilibrium", rest.then(|| vec1(py, equilibrium)))?;
        Ok(Some(d))
    }
}

any_dof!(AnyCtrl, CtrlState);

fn per_joint(name: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    if let Ok(v) = obj.extract::<f64>() {
        if !v.is_finite() {
            return Err(err(format!("{name} is {v}: it must be finite")));
        }
        return Ok(vec![v; n]);
    }
    vector(name, obj, n)
}

/// The Kraken control cycle, stepped from Python (sim-in-the-loop).
#[pyclass(module = "kraken", name = "Controller")]
pub struct Controller {
    inner: AnyCtrl,
    dof: usize,
}

#[pymethods]
impl Controller {
    /// A controller for `robot` (see the stubs for every setting).
    #[new]
    #[pyo3(signature = (
        robot, *, dt = 0.002, kp = None, kd = None, gravity_compensation = true, mass = 0.5,
        stiffness = 3.0, damping_ratio = 1.0, collision_force = 40.0, tare_cycles = 100,
        tare_settle_cycles = 50, counts_per_rev = 800_000.0, interaction = "tool",
        force_feedforward = 0.0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        robot: &Robot,
        dt: f64,
        kp: Option<&Bound<'_, PyAny>>,
        kd: Option<&Bound<'_, PyAny>>,
        gravity_compensation: bool,
        mass: f64,
        stiffness: f64,
        damping_ratio: f64,
        collision_force: f64,
        tare_cycles: u32,
        tare_settle_cycles: u32,
        counts_per_rev: f64,
        interaction: &str,
        force_feedforward: f64,
    ) -> PyResult<Self> {
        let n = robot.chain.dof();
        if !(dt.is_finite() && dt > 0.0) {
            return Err(err(format!("dt is {dt}: it must be a positive number of seconds")));
        }
        if !(counts_per_rev.is_finite() && counts_per_rev > 0.0) {
            return Err(err(format!("counts_per_rev is {counts_per_rev}: it must be positive")));
        }
        if !(0.0..=1.0).contains(&force_feedforward) {
            return Err(err(format!(
                "force_feedforward is {force_feedforward}: it must be a share in 0..=1"
            )));
        }
        if !(collision_force.is_finite() && collision_force > 0.0) {
            return Err(err(format!("collision_force is {collision_force}: it must be positive")));
        }
        let kp = match kp {
            Some(k) => per_joint("kp", k, n)?,
            None => vec![1500.0; n],
        };
        let kd = match kd {
            Some(k) => per_joint("kd", k, n)?,
            None => vec![10.0; n],
        };
        let s = Settings {
            dt_s: dt,
            kp,
            kd,
            gravity_compensation,
            axis: AxisParams { inertia: mass, stiffness, damping_ratio },
            collision_force_n: collision_force,
            tare_cycles: tare_cycles.max(1),
            tare_settle_cycles,
            counts_per_rev,
            interaction: interaction_point(interaction)?,
            force_feedforward,
        };
        let inner = make_dof!(AnyCtrl, n, new_ctrl(robot, &s));
        Ok(Self { inner, dof: n })
    }

    /// One cycle: `time` (s, the caller's clock), joint angles `q` (rad, shape (n,)) and the
    /// measured wrench (shape (6,)) -> joint torque commands (N·m, shape (n,)).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        time: f64,
        q: &Bound<'py, PyAny>,
        measured_wrench: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let q = shaped("q", q, self.dof)?;
        let w = shaped("measured_wrench", measured_wrench, 6)?;
        let tau: Vec<f64> = with_dof!(AnyCtrl, &mut self.inner, c => c.step(time, &q, &w)?.to_vec());
        Ok(vec1(py, &tau))
    }

    /// Re-tare (from ready or running).
    fn tare(&mut self) -> PyResult<()> {
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("tare", Command::Tare))
    }

    /// Start a mode from ready, holding the present position.
    #[pyo3(signature = (mode = "cartesian_admittance"))]
    fn start(&mut self, mode: &str) -> PyResult<()> {
        let Ok(m) = mode.parse::<Mode>() else {
            let known: Vec<&str> = Mode::ALL.iter().map(|m| m.name()).collect();
            return Err(err(format!("unknown mode {mode:?} (known: {})", known.join(", "))));
        };
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("start", Command::Start { mode: m, trajectory: None }))
    }

    /// Back to ready, holding the present position.
    fn stop(&mut self) -> PyResult<()> {
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("stop", Command::Stop))
    }

    /// While running: move to `q` (rad) along a minimum-jerk path of `duration` s.
    fn move_to(&mut self, q: &Bound<'_, PyAny>, duration: f64) -> PyResult<()> {
        let q = vector("q", q, self.dof)?;
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("move_to", Command::MoveTo {
            q: core::array::from_fn(|i| q[i]),
            duration_s: duration,
        }))
    }

    /// New admittance parameters, approached at a bounded rate: on the translational axes
    /// (and the joint admittance) by default, or `axis` one of `x` .. `rz`, `rotation`.
    #[pyo3(signature = (mass, stiffness, damping_ratio, *, axis = "translation"))]
    fn set_admittance(&mut self, mass: f64, stiffness: f64, damping_ratio: f64, axis: &str) -> PyResult<()> {
        let params = AxisParams { inertia: mass, stiffness, damping_ratio };
        let axes = axis_selection(axis)?;
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("set_admittance", admittance_command(axes, params)))
    }

    /// New impedance stiffness and damping, approached at a bounded rate (the gains of the
    /// impedance mode, live): N/m and N·s/m on the translational axes by default, or `axis`
    /// one of `x` .. `rz`, `rotation` (N·m/rad and N·m·s/rad about).
    #[pyo3(signature = (stiffness, damping, *, axis = "translation"))]
    fn set_impedance(&mut self, stiffness: f64, damping: f64, axis: &str) -> PyResult<()> {
        let axes = axis_selection(axis)?;
        if axes == AxisSelection::Null {
            return Err(err(
                "the null space's spring is the same in impedance and admittance: set it with set_admittance(axis=\"null\")",
            ));
        }
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("set_impedance", impedance_command(axes, stiffness, damping)))
    }

    /// What the gripper holds from now on, for the model the estimator subtracts: `mass`
    /// (kg) with its centre at `com` (tool frame, m), a solid sphere of `radius` (m).
    #[pyo3(signature = (mass, *, com = None, radius = 0.0))]
    fn set_payload(&mut self, mass: f64, com: Option<&Bound<'_, PyAny>>, radius: f64) -> PyResult<()> {
        let p = payload(mass, com, radius)?;
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("set_payload", Command::SetPayload(p)))
    }

    /// What the model's last link carries besides: `(mass, com, radius)`.
    #[getter]
    fn payload<'py>(&self, py: Python<'py>) -> (f64, Bound<'py, numpy::PyArray1<f64>>, f64) {
        let p = with_dof!(AnyCtrl, &self.inner, c => c.ctrl.payload());
        (p.mass_kg, vec1(py, &p.com_tool_m), p.radius_m)
    }

    /// Where Cartesian admittance and impedance act from now on: `"tool"` or `"contact"`.
    fn set_interaction(&mut self, point: &str) -> PyResult<()> {
        let p = interaction_point(point)?;
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("set_interaction", Command::SetInteraction(p)))
    }

    /// Where Cartesian admittance and impedance act: `"tool"` or `"contact"`.
    #[getter]
    fn interaction(&self) -> &'static str {
        with_dof!(AnyCtrl, &self.inner, c => c.ctrl.interaction().name())
    }

    /// The point they act at in this run: `(link, point)`, the point (m) in the link's
    /// frame; the tool until a contact is located.
    #[getter]
    fn anchor<'py>(&self, py: Python<'py>) -> (usize, Bound<'py, numpy::PyArray1<f64>>) {
        let a = with_dof!(AnyCtrl, &self.inner, c => c.ctrl.anchor());
        (a.link, vec1(py, a.point.as_slice()))
    }

    /// Clear latched faults (back to ready, holding position).
    fn clear_faults(&mut self) -> PyResult<()> {
        with_dof!(AnyCtrl, &mut self.inner, c => c.command("clear_faults", Command::ClearFaults))
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.dof
    }

    /// "init", "tare", "ready", "running" or "fault".
    #[getter]
    fn phase(&self) -> &'static str {
        with_dof!(AnyCtrl, &self.inner, c => c.ctrl.phase().name())
    }

    /// The running mode, or None when not running.
    #[getter]
    fn mode(&self) -> Option<&'static str> {
        with_dof!(AnyCtrl, &self.inner, c => match c.ctrl.phase() {
            Phase::Running(m) => Some(m.name()),
            _ => None,
        })
    }

    /// Names of the latched faults (empty when none).
    #[getter]
    fn faults(&self) -> Vec<&'static str> {
        with_dof!(AnyCtrl, &self.inner, c => c.ctrl.supervisor().latched().iter().map(|f| f.name()).collect())
    }

    /// The first latched fault as (name, joint or axis index or None, controller time s), or None.
    #[getter]
    fn first_fault(&self) -> Option<(&'static str, Option<u8>, f64)> {
        with_dof!(AnyCtrl, &self.inner, c => c.ctrl.supervisor().first().map(|r| (r.fault.name(), r.index, r.time_s)))
    }

    /// Controller time (s): `dt` times the steps taken.
    #[getter]
    fn time(&self) -> f64 {
        with_dof!(AnyCtrl, &self.inner, c => c.last.map_or(0.0, |s| s.time_s))
    }

    /// Drive commands in force (V), shape (n,).
    #[getter]
    fn volts<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        with_dof!(AnyCtrl, &self.inner, c => vec1(py, &if c.drives.enabled { c.drives.volts } else { [0.0; _] }))
    }

    /// True while the cycle keeps the drives enabled.
    #[getter]
    fn drives_enabled(&self) -> bool {
        with_dof!(AnyCtrl, &self.inner, c => c.drives.enabled)
    }

    /// Everything the last cycle saw and did (a dict), or None before the first step.
    #[getter]
    fn sample<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        with_dof!(AnyCtrl, &self.inner, c => c.sample(py))
    }

    fn __repr__(&self) -> String {
        format!("Controller(dof={}, phase={:?})", self.dof, self.phase())
    }
}

/// The admittance command for `axes`.
fn admittance_command<const N: usize>(axes: AxisSelection, params: AxisParams) -> Command<N> {
    match axes {
        AxisSelection::Translation => Command::SetAdmittance(params),
        AxisSelection::Rotation => Command::SetRotationalAdmittance(params),
        AxisSelection::Axis(axis) => Command::SetAxisAdmittance { axis, params },
        AxisSelection::Null => Command::SetNullSpace(params),
    }
}

/// The impedance command for `axes`.
fn impedance_command<const N: usize>(axes: AxisSelection, stiffness: f64, damping: f64) -> Command<N> {
    match axes {
        AxisSelection::Translation => Command::SetImpedance { stiffness, damping },
        AxisSelection::Rotation => Command::SetRotationalImpedance { stiffness, damping },
        AxisSelection::Axis(axis) => Command::SetAxisImpedance { axis, stiffness, damping },
        AxisSelection::Null => unreachable!("set_impedance refuses the null space"),
    }
}

/// `"translation"`, `"x"` .. `"rz"`, `"rotation"`.
fn axis_selection(name: &str) -> PyResult<AxisSelection> {
    name.parse::<AxisSelection>().map_err(|_| {
        err(format!("unknown axis {name:?} (known: translation, x, y, z, rx, ry, rz, rotation)"))
    })
}

/// A payload from Python's arguments (the controller checks its ranges).
fn payload(mass: f64, com: Option<&Bound<'_, PyAny>>, radius: f64) -> PyResult<Payload> {
    let c = match com {
        Some(c) => vector("com", c, 3)?,
        None => vec![0.0; 3],
    };
    Ok(Payload { mass_kg: mass, com_tool_m: [c[0], c[1], c[2]], radius_m: radius })
}

/// `"tool"` or `"contact"`.
fn interaction_point(name: &str) -> PyResult<InteractionPoint> {
    name.parse::<InteractionPoint>()
        .map_err(|_| err(format!("unknown interaction point {name:?} (known: tool, contact)")))
}

fn shaped(name: &str, obj: &Bound<'_, PyAny>, len: usize) -> PyResult<Vec<f64>> {
    // Finiteness is the supervisor's business here: a NaN reading is a device fault.
    let x = crate::arrays::input(name, obj)?;
    if x.shape != [len] {
        return Err(err(format!(
            "{name}: expected shape ({len},), got {}",
            crate::arrays::shape_str(&x.shape)
        )));
    }
    Ok(x.data)
}

// ---- Simulated arm ------------------------------------------------------------------

/// The simulator in the `RefCell` its device handles share (in a `Mutex` so the Python
/// object is `Sync`; Python's own borrow rules already serialise the calls).
struct SimState<const N: usize> {
    cell: Mutex<RefCell<Sim<N>>>,
    torque_per_volt: [f64; N],
    truth: Truth<N>,
}

/// `SimArm(truth=...)`: `None` or `"nominal"` (the model itself), `"perturbed"` (every
/// term, seed 1), or a dict `{"seed": int, "terms": [names]}` (default seed 1, every term).
fn truth_spec(truth: Option<&Bound<'_, PyAny>>) -> PyResult<(u64, TruthTerms)> {
    let Some(t) = truth else { return Ok((0, TruthTerms::NONE)) };
    if let Ok(name) = t.extract::<String>() {
        return match name.as_str() {
            "nominal" => Ok((0, TruthTerms::NONE)),
            "perturbed" => Ok((1, TruthTerms::ALL)),
            other => Err(err(format!(
                "truth {other:?}: \"nominal\", \"perturbed\" or a dict {{\"seed\", \"terms\"}}"
            ))),
        };
    }
    let d = t
        .cast::<PyDict>()
        .map_err(|_| err("truth: \"nominal\", \"perturbed\" or a dict {\"seed\", \"terms\"}"))?;
    let (mut seed, mut terms) = (1, TruthTerms::ALL);
    for (k, v) in d.iter() {
        match k.extract::<String>()?.as_str() {
            "seed" => seed = v.extract::<u64>().map_err(|_| err("truth seed: a non-negative integer"))?,
            "terms" => {
                terms = TruthTerms::NONE;
                for name in v.extract::<Vec<String>>().map_err(|_| err("truth terms: a list of names"))? {
                    terms = terms.with(&name).map_err(|e| err(format!("truth term {name:?}: {e}")))?;
                }
            }
            other => return Err(err(format!("truth: unknown key {other:?} (seed, terms)"))),
        }
    }
    Ok((seed, terms))
}

/// `SimArm`'s keyword arguments.
#[derive(Clone, Copy)]
struct SimOptions {
    seed: u64,
    friction: bool,
    noise: bool,
    filter: u8,
    brakes: bool,
    truth: (u64, TruthTerms),
}

fn new_sim<const N: usize>(robot: &Robot, q0: &[f64], o: &SimOptions) -> PyResult<SimState<N>> {
    let SimOptions { seed, friction, noise, filter, brakes, truth: (truth_seed, terms) } = *o;
    let chain = resized::<N>(&robot.chain)?;
    let truth = Truth::draw(&chain, truth_seed, terms, &TruthRanges::DEFAULT);
    let mut cfg = SimConfig::new(chain);
    cfg.initial_q = core::array::from_fn(|i| q0[i]);
    cfg.seed = seed;
    cfg.friction = friction;
    // Free joints when unpowered unless asked for: a foreign controller driving the plant
    // straight expects them free, as this class has always simulated them.
    cfg.brakes = brakes;
    cfg.world.base = None;
    if !noise {
        cfg.sensor.noise_std = [0.0; 6];
    }
    let stage = FilterStage::from_index(filter)
        .ok_or_else(|| err(format!("filter {filter}: JR3 stages are 0 to 6")))?;
    // The drive model a controller is given: the nominal one, whatever the truth's gains.
    let torque_per_volt = core::array::from_fn(|i| cfg.motors[i].drive.torque_per_volt());
    truth.apply(&mut cfg).map_err(|e| err(format!("truth: {e}")))?;
    let cell = RefCell::new(Sim::new(cfg));
    {
        let (mut s, _, _) = Sim::handles(&cell);
        s.set_filter(stage).map_err(|e| err(format!("sensor filter: {e}")))?;
    }
    Ok(SimState { cell: Mutex::new(cell), torque_per_volt, truth })
}

impl<const N: usize> SimState<N> {
    fn cell(&mut self) -> &RefCell<Sim<N>> {
        self.cell.get_mut().unwrap_or_else(|p| p.into_inner())
    }
    fn with<T>(&self, f: impl FnOnce(&Sim<N>) -> T) -> T {
        let g = self.cell.lock().unwrap_or_else(|p| p.into_inner());
        f(&g.borrow())
    }

    /// `volts` held over `dt`: commanded again every 2 ms (16 steps at 8 kHz), as a 500 Hz
    /// loop would, so the drives' watchdog sees a live command however long the step.
    fn step(&mut self, dt: f64, volts: Option<Vec<f64>>) -> PyResult<()> {
        const CHUNK_STEPS: u64 = 16;
        let cell = self.cell();
        let Some(v) = volts else {
            Sim::handles(cell).2.safe_stop();
            cell.borrow_mut().advance(dt);
            return Ok(());
        };
        let v: [f64; N] = core::array::from_fn(|i| v[i]);
        let mut left = (dt * JR3_RATE_HZ).round().max(0.0) as u64;
        loop {
            {
                let (_, _, mut d) = Sim::handles(cell);
                if !d.is_enabled() {
                    d.enable().map_err(|e| err(format!("drives: {e}")))?;
                }
                d.command_volts(&v).map_err(|e| err(format!("drives: {e}")))?;
            }
            let n = left.min(CHUNK_STEPS);
            cell.borrow_mut().advance(n as f64 / JR3_RATE_HZ);
            left -= n;
            if left == 0 {
                return Ok(());
            }
        }
    }

    fn read_wrench(&mut self) -> PyResult<[f64; 6]> {
        let (mut s, _, _) = Sim::handles(self.cell());
        s.read_wrench().map(|w| w.wrench_sensor).map_err(|e| err(format!("simulated sensor: {e}")))
    }

    fn read_positions(&mut self) -> PyResult<[f64; N]> {
        let (_, mut e, _) = Sim::handles(self.cell());
        e.read_positions_rad().map_err(|e| err(format!("simulated encoders: {e}")))
    }

    fn push(&mut self, link: usize, point: Vec3, force: Vec3, duration_s: f64, ramp_s: f64) -> PyResult<()> {
        let mut arm = self.cell().borrow_mut();
        let now = arm.time_s();
        let slot = arm.world_mut().forces.iter_mut().find(|f| f.is_none());
        let Some(slot) = slot else {
            return Err(err("the simulated world holds 4 pushes at most: clear_pushes() first"));
        };
        *slot = Some(ScriptedForce {
            link,
            point_link: point,
            force_base: force,
            start_s: now,
            hold_s: duration_s,
            ramp_s,
        });
        Ok(())
    }
}

any_dof!(AnySim, SimState);

/// The project's simulated arm (kraken-hal `sim`): the rigid-body plant with motors,
/// friction and the JR3 model, stepped at 8 kHz inside each `step`. Its joints have no
/// brakes unless `brakes=True` (then, as on the real arm, fail-safe brakes lock them while
/// the drives are off), and `step` feeds the drives' watchdog.
#[pyclass(module = "kraken", name = "SimArm")]
pub struct SimArm {
    inner: AnySim,
    dof: usize,
}

fn jv<const N: usize>(v: &JointVector<N>) -> Vec<f64> {
    v.as_slice().to_vec()
}

#[pymethods]
impl SimArm {
    /// A simulated `robot` at rest at `q0` (rad; default zeros), drives off.
    #[new]
    #[pyo3(signature = (robot, *, q0 = None, seed = 1, friction = true, noise = true, filter = 1, brakes = false, truth = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        robot: &Robot,
        q0: Option<&Bound<'_, PyAny>>,
        seed: u64,
        friction: bool,
        noise: bool,
        filter: u8,
        brakes: bool,
        truth: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let options = SimOptions { seed, friction, noise, filter, brakes, truth: truth_spec(truth)? };
        let n = robot.chain.dof();
        let q0 = match q0 {
            Some(q) => vector("q0", q, n)?,
            None => vec![0.0; n],
        };
        if robot.base.gravity != kraken_dynamics::BaseMotion::EARTH.gravity {
            return Err(err("SimArm simulates standard gravity along -z of the base only"));
        }
        let inner = make_dof!(AnySim, n, new_sim(robot, &q0, &options));
        Ok(Self { inner, dof: n })
    }

    /// Advance by `dt` s (whole 8 kHz steps). Give `volts` (drive commands, V) or `torque`
    /// (N·m, converted with the drive model) for the drives over the step; neither switches
    /// the drives off.
    #[pyo3(signature = (dt, *, volts = None, torque = None))]
    fn step(
        &mut self,
        dt: f64,
        volts: Option<&Bound<'_, PyAny>>,
        torque: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(err(format!("dt is {dt}: it must be a non-negative number of seconds")));
        }
        let n = self.dof;
        let cmd = match (volts, torque) {
            (Some(_), Some(_)) => return Err(err("give volts or torque, not both")),
            (Some(v), None) => Some(vector("volts", v, n)?),
            (None, Some(t)) => {
                let t = vector("torque", t, n)?;
                let tpv: Vec<f64> = with_dof!(AnySim, &self.inner, s => s.torque_per_volt.to_vec());
                Some(t.iter().zip(&tpv).map(|(t, k)| t / k).collect())
            }
            (None, None) => None,
        };
        with_dof!(AnySim, &mut self.inner, s => s.step(dt, cmd))
    }

    /// The JR3 reading (shape (6,)): the wrench the arm exerts on the sensor (minus the
    /// base wrench), sensor frame, with the sensor's bias and noise, after the filter stage.
    fn read_wrench<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let w = with_dof!(AnySim, &mut self.inner, s => s.read_wrench()?);
        Ok(vec1(py, &w))
    }

    /// Encoder angles (rad, shape (n,)): the true angles quantised to counts.
    fn read_positions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let q: Vec<f64> = with_dof!(AnySim, &mut self.inner, s => s.read_positions()?.to_vec());
        Ok(vec1(py, &q))
    }

    /// Push link `link` (default the last) at `point` (link frame, m) with `force` (base
    /// frame, N) from now for `duration` s, with linear ramps of `ramp` s.
    #[pyo3(signature = (force, *, link = None, point = None, duration = f64::INFINITY, ramp = 0.0))]
    fn push(
        &mut self,
        force: &Bound<'_, PyAny>,
        link: Option<usize>,
        point: Option<&Bound<'_, PyAny>>,
        duration: f64,
        ramp: f64,
    ) -> PyResult<()> {
        let f = vector("force", force, 3)?;
        let p = match point {
            Some(p) => vector("point", p, 3)?,
            None => vec![0.0; 3],
        };
        let link = link.unwrap_or(self.dof - 1);
        if link >= self.dof {
            return Err(err(format!("link {link} does not exist in a {}-joint arm", self.dof)));
        }
        if duration.is_nan() || duration < 0.0 || !(ramp.is_finite() && ramp >= 0.0) {
            return Err(err("duration and ramp must be non-negative"));
        }
        with_dof!(AnySim, &mut self.inner, s => s.push(link, Vec3::new(p[0], p[1], p[2]), Vec3::new(f[0], f[1], f[2]), duration, ramp))
    }

    /// The simulated arm picks up an object (it replaces any held): `mass` (kg) centred at
    /// `com` (tool frame, m), a solid sphere of `radius` (m); its weight loads the joints
    /// and the base sensor from now on. `set_payload(0.0)` puts it down.
    #[pyo3(signature = (mass, *, com = None, radius = 0.0))]
    fn set_payload(&mut self, mass: f64, com: Option<&Bound<'_, PyAny>>, radius: f64) -> PyResult<()> {
        let p = payload(mass, com, radius)?;
        p.check(f64::INFINITY).map_err(|e| err(format!("{e}")))?;
        with_dof!(AnySim, &mut self.inner, s => {
            let mut arm = s.cell().borrow_mut();
            let inertia = p.inertia_in_link(arm.config().chain.tool());
            arm.set_payload(inertia).map_err(|e| err(format!("simulated payload: {e}")))
        })
    }

    /// Remove every push.
    fn clear_pushes(&mut self) {
        with_dof!(AnySim, &mut self.inner, s => s.cell().borrow_mut().world_mut().forces = [None; _])
    }

    /// Set the joint state (rad, rad/s).
    fn set_state(&mut self, q: &Bound<'_, PyAny>, qd: &Bound<'_, PyAny>) -> PyResult<()> {
        let q = vector("q", q, self.dof)?;
        let qd = vector("qd", qd, self.dof)?;
        with_dof!(AnySim, &mut self.inner, s => {
            let qv = JointVector::from_fn(|i, _| q[i]);
            let qdv = JointVector::from_fn(|i, _| qd[i]);
            s.cell().borrow_mut().set_state(&qv, &qdv);
        });
        Ok(())
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.dof
    }

    /// What the simulated arm is, against the model it was given (a dict): `seed`, `terms`
    /// (names on), per link `masses` (kg), `coms` (link frame, m, (n, 3)) and `inertias`
    /// (about the centre of mass, (n, 3, 3)); per joint `joint_offsets` (rad, added to the
    /// model's), `amplifier_gains` and `friction_scales` (1: the model's); `mounting` (4x4:
    /// the sensor's true pose in its modelled one); `cable` (bool).
    #[getter]
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        with_dof!(AnySim, &self.inner, s => {
            let t = &s.truth;
            let n = self.dof;
            let names: Vec<&str> = TruthTerms::NAMES.into_iter().filter(|k| t.terms.get(k) == Some(true)).collect();
            d.set_item("seed", t.seed)?;
            d.set_item("terms", names)?;
            d.set_item("masses", vec1(py, &t.links[..n].iter().map(|l| l.mass).collect::<Vec<_>>()))?;
            d.set_item("coms", mat2(py, n, 3, t.links[..n].iter().flat_map(|l| l.com.iter().copied().collect::<Vec<_>>()).collect())?)?;
            let inertia: Vec<f64> = t.links[..n].iter().flat_map(|l| (0..9).map(|k| l.inertia_com[(k / 3, k % 3)]).collect::<Vec<_>>()).collect();
            d.set_item("inertias", {
                use numpy::PyArrayMethods as _;
                numpy::PyArray1::from_vec(py, inertia).reshape([n, 3, 3])?
            })?;
            d.set_item("joint_offsets", vec1(py, &t.joint_offset[..n]))?;
            d.set_item("amplifier_gains", vec1(py, &t.amplifier_gain[..n]))?;
            d.set_item("friction_scales", vec1(py, &t.friction_scale[..n]))?;
            let h = t.mounting.to_homogeneous();
            d.set_item("mounting", mat2(py, 4, 4, (0..16).map(|k| h[(k / 4, k % 4)]).collect())?)?;
            d.set_item("cable", t.cable.is_some())?;
            Ok::<_, PyErr>(())
        })?;
        Ok(d)
    }

    /// Simulated time (s).
    #[getter]
    fn time(&self) -> f64 {
        with_dof!(AnySim, &self.inner, s => s.with(|a| a.time_s()))
    }

    /// True while the brakes lock the joints (only with `brakes=True`, drives off).
    #[getter]
    fn brakes_engaged(&self) -> bool {
        with_dof!(AnySim, &self.inner, s => s.with(|a| a.brakes_engaged()))
    }

    /// True joint positions (rad), shape (n,).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, &with_dof!(AnySim, &self.inner, s => s.with(|a| jv(a.q()))))
    }

    /// True joint rates (rad/s), shape (n,).
    #[getter]
    fn qd<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, &with_dof!(AnySim, &self.inner, s => s.with(|a| jv(a.qd()))))
    }

    /// True joint accelerations at the last internal step (rad/s²), shape (n,).
    #[getter]
    fn qdd<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, &with_dof!(AnySim, &self.inner, s => s.with(|a| jv(a.qdd()))))
    }

    /// Motor torques the drives deliver (N·m), shape (n,).
    #[getter]
    fn motor_torque<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, &with_dof!(AnySim, &self.inner, s => s.with(|a| jv(a.motor_torque()))))
    }

    /// True wrench the base exerts on the arm at the last internal step (base frame), shape (6,).
    #[getter]
    fn base_wrench<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, &with_dof!(AnySim, &self.inner, s => s.with(|a| a.true_base_wrench().as_slice().to_vec())))
    }

    /// Pose of the tool in the base frame (4x4) at the true joint positions.
    #[getter]
    fn tool_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let m: Vec<f64> = with_dof!(AnySim, &self.inner, s => s.with(|a| {
            let h = a.config().chain.tool_pose(a.q()).to_homogeneous();
            (0..16).map(|k| h[(k / 4, k % 4)]).collect()
        }));
        mat2(py, 4, 4, m)
    }

    fn __repr__(&self) -> String {
        format!("SimArm(dof={}, time={})", self.dof, self.time())
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Controller>()?;
    m.add_class::<SimArm>()?;
    Ok(())
}
