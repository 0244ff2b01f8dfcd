//! Every fault injected in every phase (init, tare, ready, running in each mode, and a
//! stop-2 hold) on the simulated lab arm, through devices that fail as real ones do and a
//! plant that is moved under the controller: the named fault latches, the stop carried out
//! is the strictest latched category (a stop 1 ending in a stop 0), the drives' power is
//! what that category says, and a hold does not move. And `docs/FAULTS.md` is the table of
//! the faults, kept equal to the code here.

use core::cell::{Cell, RefCell};
use kraken_control::safety::Heartbeat;
use kraken_control::{Command, Controller, ControllerConfig, Fault, Mode, Phase, StopCategory};
use kraken_dynamics::{Chain, JointLimits, JointVector, models};
use kraken_hal::sim::{ImuModel, SimArm, SimConfig, SimDrives, SimEncoders, SimImu, SimSensor};
use kraken_hal::{
    AxisMask, BaseMotionSensor, EncoderScale, Encoders, ErrorKind, ErrorType, FilterStage, ForceTorqueSensor,
    ImuSample, JointMask, MotorDrives, StopInput, WrenchSample,
};

const DT: f64 = 0.002;
const HORIZONTAL: [f64; 2] = [0.0, core::f64::consts::FRAC_PI_2];

/// What the devices or the plant do wrong, from the injection on.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Inject {
    None,
    /// The encoders fail to read.
    EncoderError,
    /// The encoders read NaN.
    EncoderNan,
    /// The encoders read one step further than a joint moves in a period.
    EncoderStep(f64),
    /// The plant's joint 0 is moved at this rate (rad per cycle) up to this offset
    /// (rad) from where it was, whatever the drives do.
    Move {
        per_cycle: f64,
        to: f64,
    },
    /// The sensor fails with this kind.
    SensorError(ErrorKind),
    /// The sensor reads NaN.
    SensorNan,
    /// The sensor flags an axis at full scale.
    SensorSaturated,
    /// A finite reading beyond full scale.
    SensorBeyond,
    /// A plausible load on the sensor along z (N): a tool force.
    SensorLoad(f64),
    /// The drives refuse commands.
    DriveError,
    /// The drives clamp joint 0.
    DriveClamp,
    /// The drives turn the wrong way (a swapped motor lead).
    DriveReversed,
    /// One wake-up this late (µs).
    Stall(u32),
    /// The E-stop pressed.
    EStop,
    /// The operator station stops sending its heartbeat.
    OperatorSilent,
    /// The base's IMU fails with this kind.
    ImuError(ErrorKind),
}

struct Bench {
    inject: Cell<Inject>,
    /// Offset of the encoders' reading (EncoderStep), rad.
    step: Cell<f64>,
}

struct Enc<'a>(SimEncoders<'a, 2>, &'a Bench);
struct Sensor<'a>(SimSensor<'a, 2>, &'a Bench);
struct Drives<'a>(SimDrives<'a, 2>, &'a Bench);
struct Imu<'a>(SimImu<'a, 2>, &'a Bench);

impl ErrorType for Imu<'_> {
    type Error = ErrorKind;
}
impl BaseMotionSensor for Imu<'_> {
    fn read_motion(&mut self) -> Result<ImuSample, ErrorKind> {
        if let Inject::ImuError(kind) = self.1.inject.get() {
            return Err(kind);
        }
        self.0.read_motion().map_err(|e| kraken_hal::Error::kind(&e))
    }
}

impl ErrorType for Enc<'_> {
    type Error = ErrorKind;
}
impl Encoders<2> for Enc<'_> {
    fn read_counts(&mut self) -> Result<[i64; 2], ErrorKind> {
        self.0.read_counts().map_err(|e| kraken_hal::Error::kind(&e))
    }
    fn scales(&self) -> &[EncoderScale; 2] {
        self.0.scales()
    }
    fn read_positions_rad(&mut self) -> Result<[f64; 2], ErrorKind> {
        let mut q = self.0.read_positions_rad().map_err(|e| kraken_hal::Error::kind(&e))?;
        match self.1.inject.get() {
            Inject::EncoderError => return Err(ErrorKind::Disconnected),
            Inject::EncoderNan => q[0] = f64::NAN,
            Inject::EncoderStep(d) => self.1.step.set(d),
            _ => {}
        }
        q[0] += self.1.step.get();
        Ok(q)
    }
}

impl ErrorType for Sensor<'_> {
    type Error = ErrorKind;
}
impl ForceTorqueSensor for Sensor<'_> {
    fn read_wrench(&mut self) -> Result<WrenchSample, ErrorKind> {
        let mut s = self.0.read_wrench().map_err(|e| kraken_hal::Error::kind(&e))?;
        match self.1.inject.get() {
            Inject::SensorError(kind) => return Err(kind),
            Inject::SensorNan => s.wrench_sensor[1] = f64::NAN,
            Inject::SensorSaturated => s.status.saturated = AxisMask::NONE.with(2),
            Inject::SensorBeyond => s.wrench_sensor[2] = 2000.0,
            Inject::SensorLoad(f) => s.wrench_sensor[2] += f,
            _ => {}
        }
        Ok(s)
    }
    fn tare(&mut self) -> Result<(), ErrorKind> {
        self.0.tare().map_err(|e| kraken_hal::Error::kind(&e))
    }
    fn set_filter(&mut self, f: FilterStage) -> Result<(), ErrorKind> {
        self.0.set_filter(f).map_err(|e| kraken_hal::Error::kind(&e))
    }
    fn filter(&self) -> FilterStage {
        self.0.filter()
    }
}

impl ErrorType for Drives<'_> {
    type Error = ErrorKind;
}
impl MotorDrives<2> for Drives<'_> {
    fn enable(&mut self) -> Result<(), ErrorKind> {
        self.0.enable().map_err(|e| kraken_hal::Error::kind(&e))
    }
    fn disable(&mut self) -> Result<(), ErrorKind> {
        self.0.disable().map_err(|e| kraken_hal::Error::kind(&e))
    }
    fn safe_stop(&mut self) {
        self.0.safe_stop();
    }
    fn is_enabled(&self) -> bool {
        self.0.is_enabled()
    }
    fn brakes_engaged(&self) -> bool {
        self.0.brakes_engaged()
    }
    fn stop_input(&mut self) -> Result<StopInput, ErrorKind> {
        if self.1.inject.get() == Inject::EStop {
            return Ok(StopInput::Pressed);
        }
        self.0.stop_input().map_err(|e| kraken_hal::Error::kind(&e))
    }
    fn command_volts(&mut self, v: &[f64; 2]) -> Result<JointMask, ErrorKind> {
        let out = match self.1.inject.get() {
            Inject::DriveError => return Err(ErrorKind::DeviceFault),
            Inject::DriveReversed => self.0.command_volts(&v.map(|x| -x)),
            _ => self.0.command_volts(v),
        };
        let mask = out.map_err(|e| kraken_hal::Error::kind(&e))?;
        Ok(if self.1.inject.get() == Inject::DriveClamp { mask.with(0) } else { mask })
    }
}

/// How each fault is injected.
fn injection(f: Fault) -> Inject {
    match f {
        // Past joint 0's limit of ±0.15 rad at 0.5 rad/s (below its speed limit).
        Fault::PositionLimit => Inject::Move { per_cycle: 0.001, to: 0.17 },
        // 2 rad/s against a limit of 1 rad/s, for 60 mrad.
        Fault::VelocityLimit => Inject::Move { per_cycle: 0.004, to: 0.06 },
        // Pushed 80 mrad off its command at 0.5 rad/s and held there: the base sensor feels
        // the push (the collision reflex holds first where the estimate is live), and the
        // hold asks for more than the joint's 44.8 N·m.
        Fault::TorqueLimit => Inject::Move { per_cycle: 0.001, to: 0.08 },
        Fault::VoltageLimit => Inject::DriveClamp,
        Fault::NotFinite => Inject::EncoderNan,
        Fault::SensorStale => Inject::SensorError(ErrorKind::Stale),
        Fault::SensorSaturated => Inject::SensorSaturated,
        Fault::SensorFault => Inject::SensorNan,
        Fault::SensorImplausible => Inject::SensorBeyond,
        Fault::EncoderJump => Inject::EncoderStep(0.08),
        Fault::EncoderFault => Inject::EncoderError,
        Fault::DriveFault => Inject::DriveError,
        // 150 N on the sensor: a tool force far above the 40 N threshold.
        Fault::Collision => Inject::SensorLoad(150.0),
        // One stall of fifteen periods.
        Fault::Overrun => Inject::Stall(30_000),
        Fault::FollowingError => Inject::DriveReversed,
        Fault::EStop => Inject::EStop,
        Fault::OperatorLost => Inject::OperatorSilent,
        Fault::BaseMotionLost => Inject::ImuError(ErrorKind::Disconnected),
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum At {
    Init,
    Tare,
    Ready,
    Running(Mode),
    /// A stop 2 (after a sensor fault that has passed).
    Hold,
}

const PHASES: [At; 8] = [
    At::Init,
    At::Tare,
    At::Ready,
    At::Running(Mode::Position),
    At::Running(Mode::JointAdmittance),
    At::Running(Mode::CartesianAdmittance),
    At::Running(Mode::Impedance),
    At::Hold,
];

/// Why a fault cannot arise in a phase (`None`: it must trip there).
fn not_applicable(f: Fault, at: At) -> Option<&'static str> {
    match (f, at) {
        (Fault::Collision, At::Init | At::Tare | At::Hold) => {
            Some("the reflex needs the tared estimate, which feeds ready and running")
        }
        (Fault::FollowingError, At::Running(Mode::Impedance)) => {
            Some("impedance has no position loop to follow")
        }
        (Fault::EncoderJump, At::Init) => Some("the first reading has no previous one to step from"),
        (Fault::TorqueLimit, At::Init | At::Tare) => {
            Some("the tare holds wherever the arm comes to rest: a moved arm takes its set-point along")
        }
        (Fault::OperatorLost, At::Init | At::Tare | At::Ready | At::Hold) => Some(
            "the heartbeat watches the modes an operator started; the controller holds on its own otherwise",
        ),
        (Fault::TorqueLimit, At::Running(Mode::Impedance)) => {
            Some("impedance asks K e at the tool: the position limit trips long before the torque limit")
        }
        _ => None,
    }
}

fn controller_chain() -> Chain<2> {
    let mut chain = models::lab_2dof();
    let l = chain.joints()[0].limits;
    chain.set_limits(0, JointLimits { lower: -0.15, upper: 0.15, velocity: 1.0, ..l }).unwrap();
    chain
}

struct Outcome {
    first: Option<kraken_control::safety::FaultRecord>,
    latched: kraken_control::FaultSet,
    stop: Option<StopCategory>,
    enabled: bool,
    /// The simulated brakes applied.
    brakes: bool,
    /// Largest joint move over the last half second.
    drift: f64,
}

/// The lab settings, with an operator heartbeat required (0.2 s, its loss a stop 2) as on
/// the ROV.
fn config() -> ControllerConfig<2> {
    let heartbeat = Some(Heartbeat { timeout_s: 0.2, category: StopCategory::Stop2 });
    ControllerConfig { heartbeat, ..ControllerConfig::lab() }
}

/// The simulated lab arm behind failing devices, and the controller.
struct Arm {
    sim: RefCell<SimArm<2>>,
    bench: Bench,
    moved_from: Cell<Option<(JointVector<2>, f64)>>,
    ctrl: Controller<2>,
}

impl Arm {
    fn new() -> Self {
        let mut sim_cfg = SimConfig::new(models::lab_2dof());
        sim_cfg.initial_q = HORIZONTAL;
        let arm = Self {
            sim: RefCell::new(SimArm::new(sim_cfg)),
            bench: Bench { inject: Cell::new(Inject::None), step: Cell::new(0.0) },
            moved_from: Cell::new(None),
            ctrl: Controller::new(controller_chain(), config()).unwrap(),
        };
        SimArm::handles(&arm.sim).0.set_filter(FilterStage::F1).unwrap();
        arm
    }

    fn inject(&self, inject: Inject) {
        self.bench.inject.set(inject);
        self.moved_from.set(None);
    }

    /// One period: the plant moved if so injected, the controller's cycle, the plant.
    fn cycle(&mut self) {
        let bench = &self.bench;
        let late = match bench.inject.get() {
            Inject::Stall(us) => {
                bench.inject.set(Inject::None);
                us
            }
            _ => 0,
        };
        if let Inject::Move { per_cycle, to } = bench.inject.get() {
            // Something outside moves joint 0 and holds it there, whatever the drives do.
            let mut arm = self.sim.borrow_mut();
            let (from, moved) = self.moved_from.get().unwrap_or((*arm.q(), 0.0));
            let moved = (moved + per_cycle).min(to);
            self.moved_from.set(Some((from, moved)));
            let mut q = *arm.q();
            q[0] = from[0] + moved;
            arm.set_state(&q, &JointVector::zeros());
        }
        if bench.inject.get() != Inject::OperatorSilent {
            self.ctrl.command(Command::Heartbeat).expect("a heartbeat is taken in every phase");
        }
        let (s, e, d) = SimArm::handles(&self.sim);
        let (mut sensor, mut enc, mut drives) = (Sensor(s, bench), Enc(e, bench), Drives(d, bench));
        // The ROV's IMU on the lab's fixed base: the moving-base cycle, reading a base at rest.
        let mut imu = Imu(SimArm::imu(&self.sim, ImuModel::MEMS), bench);
        self.ctrl.step_on_moving_base(&mut sensor, &mut enc, &mut drives, &mut imu, late);
        self.sim.borrow_mut().advance(DT);
    }

    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            self.cycle();
        }
    }

    fn enabled(&self) -> bool {
        SimArm::handles(&self.sim).2.is_enabled()
    }
}

/// Bring the arm to `at`, inject `inject`, run on; report.
fn run_case(at: At, inject: Inject) -> Outcome {
    let mut arm = Arm::new();
    match at {
        At::Init => {}
        At::Tare => arm.run(0.01),
        _ => arm.run(0.5),
    }
    let expect = match at {
        At::Init => Phase::Init,
        At::Tare => Phase::Tare,
        _ => Phase::Ready,
    };
    assert_eq!(arm.ctrl.phase(), expect, "{at:?}: {:?}", arm.ctrl.supervisor().first());
    match at {
        At::Running(mode) => arm.ctrl.command(Command::Start { mode, trajectory: None }).unwrap(),
        At::Hold => {
            arm.inject(Inject::SensorError(ErrorKind::Stale));
            arm.run(0.01);
            arm.inject(Inject::None);
            arm.run(0.1);
            assert_eq!(arm.ctrl.stop_category(), Some(StopCategory::Stop2), "the hold");
        }
        _ => {}
    }
    arm.inject(inject);
    arm.run(0.8);
    arm.inject(Inject::None);
    arm.run(1.7);
    let q0 = *arm.sim.borrow().q();
    let mut drift = 0.0_f64;
    for _ in 0..250 {
        arm.cycle();
        drift = drift.max((arm.sim.borrow().q() - q0).abs().max());
    }
    Outcome {
        first: arm.ctrl.supervisor().first(),
        latched: arm.ctrl.supervisor().latched(),
        stop: arm.ctrl.stop_category(),
        enabled: arm.enabled(),
        brakes: arm.sim.borrow().brakes_engaged(),
        drift,
    }
}

/// The named fault latched, the strictest latched stop carried out (a stop 1 ends in a
/// stop 0), the power and the brakes as the stop says, and nothing moving: a hold within
/// 2 mrad, a braked arm not at all.
fn check(f: Fault, out: &Outcome) -> Result<(), String> {
    if !out.latched.contains(f) {
        return Err("not latched".into());
    }
    let strictest = out.latched.stop_category().unwrap();
    let expect = if strictest == StopCategory::Stop1 { StopCategory::Stop0 } else { strictest };
    if out.stop < Some(expect) || out.stop < Some(f.stop_category()) {
        return Err(format!("stop {:?}, expected {expect}", out.stop));
    }
    match out.stop {
        Some(StopCategory::Stop0) if out.enabled || !out.brakes => {
            Err("stop 0 with the drives on or the brakes off".into())
        }
        Some(StopCategory::Stop0) if out.drift >= 1e-6 => {
            Err(format!("the braked arm moved {} rad", out.drift))
        }
        Some(StopCategory::Stop2) if !out.enabled || out.brakes => Err("a stop 2 without power".into()),
        Some(StopCategory::Stop2) if out.drift >= 2e-3 => Err(format!("the hold moved {} rad", out.drift)),
        Some(StopCategory::Stop0 | StopCategory::Stop2) => Ok(()),
        other => Err(format!("ended in {other:?}")),
    }
}

#[test]
fn every_fault_in_every_phase_trips_its_stop() {
    let (mut cases, mut skipped, mut failures) = (0, 0, Vec::new());
    for f in Fault::ALL {
        for at in PHASES {
            if not_applicable(f, at).is_some() {
                skipped += 1;
                continue;
            }
            cases += 1;
            let out = run_case(at, injection(f));
            if let Err(why) = check(f, &out) {
                let latched: Vec<_> = out.latched.iter().collect();
                failures.push(format!("{f} in {at:?}: latched {latched:?}, first {:?}: {why}", out.first));
            }
        }
    }
    assert!(failures.is_empty(), "{} of {cases} cases failed:\n{}", failures.len(), failures.join("\n"));
    println!("fault x phase: {cases} cases run, {skipped} not applicable");
    assert_eq!(cases + skipped, Fault::ALL.len() * PHASES.len());
    assert!(cases >= 110, "{cases}");
}

/// The escalation of each category, as carried out by `kraken_control::stop`.
fn escalation(c: StopCategory) -> &'static str {
    match c {
        StopCategory::Stop2 => {
            "stop 1 when the cause persists `hold_escalate_s` (10 s) or the arm is `hold_max_error_rad` (0.1 rad) off the hold"
        }
        StopCategory::Stop1 => "stop 0 at rest, or `settle_s` (1 s) after the deceleration ramp",
        StopCategory::Stop0 => "final",
    }
}

/// `docs/FAULTS.md`'s table.
fn faults_table() -> String {
    let mut t = String::from(
        "| fault | trips when | stop | escalates to | cleared when | injected here as |\n|---|---|---|---|---|---|\n",
    );
    for f in Fault::ALL {
        let na: Vec<String> = PHASES
            .iter()
            .filter_map(|&at| not_applicable(f, at).map(|why| format!("not in {at:?}: {why}")))
            .collect();
        let inject = format!(
            "`{:?}`{}",
            injection(f),
            if na.is_empty() { String::new() } else { format!(" ({})", na.join("; ")) }
        );
        t.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            f.name(),
            f.trigger(),
            f.stop_category(),
            escalation(f.stop_category()),
            f.cleared_when(),
            inject
        ));
    }
    t
}

#[test]
fn the_faults_document_is_the_table_of_the_code() {
    let doc = include_str!("../../../docs/FAULTS.md");
    let table = faults_table();
    assert!(doc.contains(&table), "docs/FAULTS.md must hold this table (regenerate it):\n{table}");
}

/// One step of an operator's or a failing arm's sequence.
#[derive(Clone, Debug)]
enum Act {
    Run(u32),
    Fail(usize, u32),
    Tare,
    Start(usize),
    Stop,
    Clear,
    MoveTo(f64, f64),
    Admittance(f64, f64),
    Impedance(f64),
}

fn act() -> impl proptest::strategy::Strategy<Value = Act> {
    use proptest::prelude::*;
    prop_oneof![
        (1u32..150).prop_map(Act::Run),
        (0..Fault::ALL.len(), 1u32..40).prop_map(|(f, n)| Act::Fail(f, n)),
        Just(Act::Tare),
        (0..Mode::ALL.len()).prop_map(Act::Start),
        Just(Act::Stop),
        Just(Act::Clear),
        (-0.2..0.2f64, 0.0..3.0f64).prop_map(|(q, t)| Act::MoveTo(q, t)),
        (-1.0..20.0f64, 0.0..3.0f64).prop_map(|(k, m)| Act::Admittance(k, m)),
        (-100.0..6000.0f64).prop_map(Act::Impedance),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 48, ..Default::default() })]

    /// Whatever the operator sends and whatever fails, in any order: the controller runs a
    /// mode only with nothing latched, after a completed tare, and after an accepted clear
    /// of every fault it saw; a start is accepted only from ready; every command is
    /// answered (accepted or refused, never a panic) and a refused one changes no phase.
    #[test]
    fn nothing_runs_without_a_tare_and_an_accepted_clear(acts in proptest::collection::vec(act(), 1..25)) {
        let mut arm = Arm::new();
        let (mut tared, mut cleared) = (false, true);
        let observe = |arm: &Arm, tared: &mut bool, cleared: &mut bool, last: Phase| {
            // A tare completes from tare to ready, or in the very cycle a fault trips (from
            // tare to fault, `Controller::tared` then saying so).
            if last == Phase::Tare && (arm.ctrl.phase() == Phase::Ready || arm.ctrl.tared()) {
                *tared = true;
            }
            if !arm.ctrl.supervisor().latched().is_empty() {
                *cleared = false;
            }
            if let Phase::Running(_) = arm.ctrl.phase() {
                assert!(*tared && *cleared && arm.ctrl.supervisor().latched().is_empty(), "running untared or uncleared");
            }
        };
        for a in acts {
            let before = arm.ctrl.phase();
            let cmd = match a {
                Act::Run(n) | Act::Fail(_, n) => {
                    if let Act::Fail(f, _) = a {
                        arm.inject(injection(Fault::ALL[f]));
                    }
                    for _ in 0..n {
                        let last = arm.ctrl.phase();
                        arm.cycle();
                        observe(&arm, &mut tared, &mut cleared, last);
                    }
                    arm.inject(Inject::None);
                    continue;
                }
                Act::Tare => Command::Tare,
                Act::Start(m) => Command::Start { mode: Mode::ALL[m], trajectory: None },
                Act::Stop => Command::Stop,
                Act::Clear => Command::ClearFaults,
                Act::MoveTo(dq, t) => Command::MoveTo { q: [HORIZONTAL[0] + dq, HORIZONTAL[1]], duration_s: t },
                Act::Admittance(k, m) => Command::SetAdmittance(kraken_control::admittance::AxisParams {
                    inertia: m,
                    stiffness: k,
                    damping_ratio: 1.0,
                }),
                Act::Impedance(k) => Command::SetImpedance { stiffness: k, damping: 30.0 },
            };
            let start = matches!(cmd, Command::Start { .. });
            let clear = cmd == Command::ClearFaults;
            let answer = arm.ctrl.command(cmd);
            if answer.is_err() {
                assert_eq!(arm.ctrl.phase(), before, "a refused command changed the phase");
            }
            if start && answer.is_ok() {
                assert_eq!(before, Phase::Ready);
            }
            if clear && answer.is_ok() {
                cleared = true;
                assert!(arm.ctrl.supervisor().latched().is_empty());
                if !tared {
                    assert_ne!(arm.ctrl.phase(), Phase::Ready, "a clear before any tare went to ready");
                }
            }
            observe(&arm, &mut tared, &mut cleared, before);
        }
    }
}
