//! The lab arm in a tank on a heaving, rolling ROV (±0.2 m at 0.2 Hz, ±5° at 0.1 Hz), the
//! simulated plant integrating buoyancy, added mass and drag: the external force the cycle
//! estimates in free motion, and an admittance push, with the water and the base's motion
//! in the model (from the simulated IMU, with its noise and bias) and without them.

use core::cell::RefCell;
use kraken_control::admittance::AxisParams;
use kraken_control::trajectory::{Bell, Fourier, MAX_HARMONICS, Trajectory};
use kraken_control::{Command, Controller, ControllerConfig, CycleSample, Fault, Mode, Phase, StopCategory};
use kraken_dynamics::{Chain, Vec3, Water, models};
use kraken_hal::sim::world::{BaseProfile, ScriptedForce};
use kraken_hal::sim::{ImuModel, SimArm, SimConfig};
use kraken_hal::{ErrorKind, ErrorType, FilterStage, ForceTorqueSensor, ImuSample};

const DT: f64 = 0.002;
const HORIZONTAL: [f64; 2] = [0.0, core::f64::consts::FRAC_PI_2];
const ROV: BaseProfile =
    BaseProfile { heave_m: 0.2, heave_hz: 0.2, roll_rad: 5.0 * core::f64::consts::PI / 180.0, roll_hz: 0.1 };

fn wet(mut chain: Chain<2>) -> Chain<2> {
    chain.submerge(Water::FRESH, &models::lab_2dof_geometry()).unwrap();
    chain
}

/// Where the arm is, and what the controller's model knows of it.
#[derive(Clone, Copy, Debug)]
struct Case {
    label: &'static str,
    /// The plant is in water.
    water: bool,
    /// The ROV heaves and rolls.
    moving: bool,
    /// The model has the water.
    model_water: bool,
    /// The model reads the base's motion from this IMU.
    imu: Option<ImuModel>,
}

const CASES: [Case; 7] = [
    Case { label: "in air, fixed base", water: false, moving: false, model_water: false, imu: None },
    Case {
        label: "in water, fixed base, model without water",
        water: true,
        moving: false,
        model_water: false,
        imu: None,
    },
    Case {
        label: "in water, fixed base, model with water",
        water: true,
        moving: false,
        model_water: true,
        imu: None,
    },
    Case {
        label: "in water, moving base, model without water or IMU",
        water: true,
        moving: true,
        model_water: false,
        imu: None,
    },
    Case {
        label: "in water, moving base, model with water, no IMU",
        water: true,
        moving: true,
        model_water: true,
        imu: None,
    },
    Case {
        label: "in water, moving base, model with water, IMU without velocity",
        water: true,
        moving: true,
        model_water: true,
        imu: Some(ImuModel::MEMS),
    },
    Case {
        label: "in water, moving base, model with water, IMU and DVL",
        water: true,
        moving: true,
        model_water: true,
        imu: Some(ImuModel::MEMS_DVL),
    },
];

struct Rig {
    sim: RefCell<SimArm<2>>,
    ctrl: Controller<2>,
    imu: Option<ImuModel>,
}

impl Rig {
    fn new(case: Case, cfg: ControllerConfig<2>) -> Self {
        let plant = if case.water { wet(models::lab_2dof()) } else { models::lab_2dof() };
        let model = if case.model_water { wet(models::lab_2dof()) } else { models::lab_2dof() };
        let mut sim = SimConfig::new(plant);
        sim.initial_q = HORIZONTAL;
        if case.moving {
            sim.world.base = Some(ROV);
        }
        Self {
            sim: RefCell::new(SimArm::new(sim)),
            ctrl: Controller::new(model, cfg).unwrap(),
            imu: case.imu,
        }
    }

    fn run(&mut self, seconds: f64, mut each: impl FnMut(&CycleSample<2>, &SimArm<2>)) {
        let (mut sensor, mut enc, mut drives) = SimArm::handles(&self.sim);
        sensor.set_filter(FilterStage::F1).unwrap();
        for _ in 0..(seconds / DT).round() as usize {
            let s = match self.imu {
                Some(model) => {
                    let mut imu = SimArm::imu(&self.sim, model);
                    self.ctrl.step_on_moving_base(&mut sensor, &mut enc, &mut drives, &mut imu, 0)
                }
                None => self.ctrl.step(&mut sensor, &mut enc, &mut drives, 0),
            };
            self.sim.borrow_mut().advance(DT);
            each(&s, &self.sim.borrow());
        }
    }

    fn ready(&mut self) {
        self.run(0.5, |_, _| {});
        assert_eq!(self.ctrl.phase(), Phase::Ready, "{:?}", self.ctrl.supervisor().first());
    }
}

fn bell() -> Trajectory<2> {
    Trajectory::Bell(Bell {
        base: HORIZONTAL,
        amplitude: [core::f64::consts::FRAC_PI_2, 0.0],
        a_s: 1.0,
        b: 4,
        c_s: 2.0,
    })
}

/// A five-harmonic excitation of both joints about the horizontal pose (0.1 Hz
/// fundamental, the thesis' shape scaled to the lab arm's range).
fn fourier() -> Trajectory<2> {
    let mut a = [[0.0; MAX_HARMONICS]; 2];
    let mut b = [[0.0; MAX_HARMONICS]; 2];
    let (ca, cb) = ([0.2, 0.42, 0.02, 1.0, 0.4], [0.2, 0.4, 0.04, 0.4, 0.4]);
    for p in 0..5 {
        a[0][p] = 0.15 * ca[p];
        b[0][p] = 0.15 * cb[p];
        a[1][p] = 0.08 * ca[p];
        b[1][p] = 0.08 * cb[p];
    }
    let q0 = [HORIZONTAL[0] - a[0].iter().sum::<f64>(), HORIZONTAL[1] - a[1].iter().sum::<f64>()];
    Trajectory::Fourier(Fourier { omega_f: core::f64::consts::TAU * 0.1, harmonics: 5, a, b, q0 })
}

/// The estimated tool force's RMS and peak (N) over a free move.
fn free_motion(case: Case, traj: Trajectory<2>, seconds: f64) -> (f64, f64) {
    let mut rig = Rig::new(case, ControllerConfig::lab());
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::Position, trajectory: Some(traj) }).unwrap();
    let (mut sq, mut peak, mut n) = (0.0, 0.0_f64, 0);
    rig.run(seconds, |s, _| {
        let f = Vec3::from(s.tool_force).norm();
        sq += f * f;
        peak = peak.max(f);
        n += 1;
    });
    // Without the model the reflex may trip on the unexplained force: that is the point.
    if case.model_water == case.water && case.imu.is_some() == case.moving {
        assert!(
            rig.ctrl.supervisor().latched().is_empty(),
            "{}: {:?}",
            case.label,
            rig.ctrl.supervisor().first()
        );
    }
    (libm::sqrt(sq / f64::from(n)), peak)
}

/// The free-motion table: with the water and the IMU in the model, the estimate on the
/// heaving, rolling base in water stays within twice the fixed-base figure in air; without
/// them it is many times off.
#[test]
fn free_motion_under_water_on_a_moving_base() {
    for (name, traj, seconds) in [("bell", bell(), 6.0), ("fourier", fourier(), 10.0)] {
        let rows: Vec<(Case, (f64, f64))> =
            CASES.iter().map(|&c| (c, free_motion(c, traj, seconds))).collect();
        println!("{name} move, estimated external tool force:");
        for (c, (rms, peak)) in &rows {
            println!("  {:<64} RMS {rms:7.3} N  peak {peak:7.3} N", c.label);
        }
        let figure = |label: &str| rows.iter().find(|(c, _)| c.label.starts_with(label)).unwrap().1;
        let air = figure("in air, fixed base").0;
        let full = figure("in water, moving base, model with water, IMU and DVL").0;
        let fixed_wet = figure("in water, fixed base, model with water").0;
        let no_model = figure("in water, moving base, model without").0;
        let dry_model = figure("in water, fixed base, model without").0;
        assert!(fixed_wet < 2.0 * air.max(0.05), "{name}: fixed base in water {fixed_wet} vs air {air}");
        assert!(full < 2.0 * air.max(0.05), "{name}: moving base in water {full} vs air {air}");
        assert!(no_model > 5.0 * full, "{name}: without the model {no_model} vs {full}");
        assert!(dry_model > 2.0 * fixed_wet, "{name}: the water unmodelled {dry_model} vs {fixed_wet}");
    }
}

/// Admittance on the heaving, rolling base in water: a 4 N push at the tool moves it by
/// F/K (within 10 %) with the model; without the water and the IMU the arm drifts with the
/// base's motion.
#[test]
fn admittance_push_under_water_on_a_moving_base() {
    let (k, f) = (100.0, 4.0);
    let run = |case: Case| -> (f64, f64) {
        let mut cfg = ControllerConfig::<2>::lab();
        cfg.cartesian = AxisParams { inertia: 1.0, stiffness: k, damping_ratio: 1.0 };
        cfg.collision_force_n = 1e3;
        let mut rig = Rig::new(case, cfg);
        rig.sim.borrow_mut().world_mut().forces[0] = Some(ScriptedForce {
            link: 1,
            point_link: Vec3::zeros(),
            force_base: Vec3::new(0.0, f, 0.0),
            start_s: 4.0,
            hold_s: 60.0,
            ramp_s: 0.5,
        });
        rig.ready();
        rig.ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
        let start = rig.sim.borrow().config().chain.tool_pose(&HORIZONTAL.into()).translation.vector;
        // Before the push: how far the tool wanders (the drift); after it settles: the mean
        // deflection along the push.
        let (mut drift, mut sum, mut n) = (0.0_f64, 0.0, 0);
        rig.run(12.0, |s, arm| {
            let p = arm.config().chain.tool_pose(arm.q()).translation.vector - start;
            if s.time_s < 4.0 {
                drift = drift.max(p.norm());
            } else if s.time_s > 7.0 {
                sum += p.y;
                n += 1;
            }
        });
        (drift, sum / f64::from(n))
    };
    let full = run(CASES[6]);
    let bare = run(CASES[3]);
    println!(
        "push {f} N at K {k} N/m (F/K {:.4} m): with the model drift {:.4} m, deflection {:.4} m; \
         without it drift {:.4} m, deflection {:.4} m",
        f / k,
        full.0,
        full.1,
        bare.0,
        bare.1
    );
    assert!((full.1 / (f / k) - 1.0).abs() < 0.1, "deflection {} vs {}", full.1, f / k);
    assert!(full.0 < 0.1 * f / k, "drift with the model {}", full.0);
    assert!(bare.0 > 5.0 * full.0, "without the model the arm drifts: {} vs {}", bare.0, full.0);
}

/// An IMU that fails mid-run trips `base motion lost`, a stop 2: the arm holds.
#[test]
fn a_lost_imu_is_a_stop_2() {
    struct Failing<'a>(kraken_hal::sim::SimImu<'a, 2>, &'a core::cell::Cell<bool>);
    impl ErrorType for Failing<'_> {
        type Error = ErrorKind;
    }
    impl kraken_hal::BaseMotionSensor for Failing<'_> {
        fn read_motion(&mut self) -> Result<ImuSample, ErrorKind> {
            if self.1.get() {
                return Err(ErrorKind::Disconnected);
            }
            self.0.read_motion().map_err(|e| kraken_hal::Error::kind(&e))
        }
    }
    let mut rig = Rig::new(CASES[6], ControllerConfig::lab());
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
    let lost = core::cell::Cell::new(false);
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&rig.sim);
    for k in 0..1000 {
        lost.set(k >= 200);
        let mut imu = Failing(SimArm::imu(&rig.sim, ImuModel::MEMS_DVL), &lost);
        rig.ctrl.step_on_moving_base(&mut sensor, &mut enc, &mut drives, &mut imu, 0);
        rig.sim.borrow_mut().advance(DT);
    }
    let first = rig.ctrl.supervisor().first().unwrap();
    assert_eq!((first.fault, first.cause), (Fault::BaseMotionLost, Some(ErrorKind::Disconnected)));
    assert_eq!(rig.ctrl.stop_category(), Some(StopCategory::Stop2));
    assert!(drives.is_enabled_now());
}

trait Enabled {
    fn is_enabled_now(&self) -> bool;
}
impl Enabled for kraken_hal::sim::SimDrives<'_, 2> {
    fn is_enabled_now(&self) -> bool {
        kraken_hal::MotorDrives::is_enabled(self)
    }
}
