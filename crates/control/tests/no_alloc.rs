//! The 500 Hz path allocates nothing: a counting global allocator sees no allocation on
//! this thread while the controller runs thousands of cycles against the simulated arm, in
//! every mode, through a stop 2 and a stop 1 ending in a stop 0, and their clearing, with
//! the operator's heartbeat required and sent every cycle, and a soft limit reached.

use core::cell::RefCell;
use kraken_control::contact::LocatorConfig;
use kraken_control::safety::Heartbeat;
use kraken_control::{Command, Controller, ControllerConfig, InteractionPoint, Mode, StopCategory};
use kraken_dynamics::{Vec3, models};
use kraken_hal::drive::DriveModel;
use kraken_hal::sim::world::ScriptedForce;
use kraken_hal::sim::{Fault, FaultEvent, SimArm, SimConfig};
use kraken_testkit::{CountingAllocator, allocations, assert_counting};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn thousands_of_cycles_allocate_nothing() {
    assert_counting();

    let mut cfg = SimConfig::new(models::lab_2dof());
    cfg.initial_q = [0.0, 1.5];
    cfg.world.forces[0] = Some(ScriptedForce {
        link: 1,
        point_link: Vec3::zeros(),
        force_base: Vec3::new(0.0, 0.6, 0.0),
        start_s: 1.5,
        hold_s: 1.0,
        ramp_s: 0.1,
    });
    cfg.faults[0] = Some(FaultEvent { fault: Fault::SensorStuck, start_s: 7.0, duration_s: 0.1 });
    // A stall: an overrun, a stop 1 that ends in a stop 0 (power off, brakes on).
    cfg.faults[1] =
        Some(FaultEvent { fault: Fault::LateCycle { late_us: 30_000 }, start_s: 8.5, duration_s: 0.002 });
    // The controller believes joint 1 ends at ±0.15 rad (soft ±0.10): the push reaches it.
    let mut chain = cfg.chain.clone();
    let l = chain.joints()[0].limits;
    chain.set_limits(0, kraken_dynamics::JointLimits { lower: -0.15, upper: 0.15, ..l }).unwrap();
    let sim = RefCell::new(SimArm::new(cfg));
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    let heartbeat = Some(Heartbeat { timeout_s: 0.1, category: StopCategory::Stop2 });
    let mut ctrl = Controller::new(chain, ControllerConfig { heartbeat, ..ControllerConfig::lab() }).unwrap();
    // The contact locator too, with a threshold under the push.
    let locate = LocatorConfig { min_force_n: 0.3, ..LocatorConfig::DEFAULT };
    ctrl.set_surface(models::lab_2dof_geometry(), locate).unwrap();
    let mut soft_limited = 0;
    let mut located = 0;

    let start = allocations();
    let mut cycles = 0;
    let mut run = |ctrl: &mut Controller<2>, seconds: f64| {
        for _ in 0..(seconds / 0.002) as usize {
            let late = sim.borrow().injected_lateness_us().unwrap_or(0);
            ctrl.command(Command::Heartbeat).unwrap();
            let s = ctrl.step(&mut sensor, &mut enc, &mut drives, late);
            soft_limited += usize::from(s.soft_limited != 0);
            located += usize::from(s.contact.is_located());
            std::hint::black_box(&s);
            sim.borrow_mut().advance(0.002);
            cycles += 1;
        }
    };
    run(&mut ctrl, 0.5);
    for mode in [Mode::CartesianAdmittance, Mode::JointAdmittance, Mode::Impedance, Mode::Position] {
        ctrl.command(Command::Start { mode, trajectory: None }).unwrap();
        run(&mut ctrl, 0.75);
        // Half of the run at the tool, half at the contact (the switch while running too).
        ctrl.command(Command::SetInteraction(InteractionPoint::Contact)).unwrap();
        run(&mut ctrl, 0.75);
        ctrl.command(Command::SetInteraction(InteractionPoint::Tool)).unwrap();
        ctrl.command(Command::Stop).unwrap();
        run(&mut ctrl, 0.1);
    }
    // Into a fault (the stuck sensor at 7 s) and out again.
    run(&mut ctrl, 1.0);
    assert!(!ctrl.supervisor().latched().is_empty(), "the stuck sensor tripped a fault");
    ctrl.command(Command::ClearFaults).unwrap();
    run(&mut ctrl, 0.5);
    ctrl.command(Command::Start { mode: Mode::Position, trajectory: None }).unwrap();
    run(&mut ctrl, 1.0);
    assert_eq!(
        ctrl.stop_category(),
        Some(kraken_control::StopCategory::Stop0),
        "{:?}",
        ctrl.supervisor().first()
    );
    ctrl.command(Command::ClearFaults).unwrap();
    run(&mut ctrl, 0.5);
    assert_eq!(allocations() - start, 0, "the cycle allocated");
    assert!(soft_limited > 10, "the push reached the soft limit in {soft_limited} cycles");
    assert!(cycles > 4000, "{cycles} cycles");
    assert!(located > 100, "the push was located in {located} cycles");
}

/// The 7-joint arm's laws on the tool's pose (the 6-row least-squares step, the
/// orientation error) and at a located contact allocate nothing either.
#[test]
fn the_7_joint_pose_laws_allocate_nothing() {
    assert_counting();
    let chain = models::kraken_7dof();
    let mut cfg = SimConfig::new(chain.clone());
    cfg.initial_q = [0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2];
    cfg.sensor.full_scale = cfg.sensor.full_scale.map(|s| 4.0 * s);
    cfg.world.forces[0] = Some(ScriptedForce {
        link: 6,
        point_link: chain.tool().translation.vector,
        force_base: Vec3::new(0.0, 8.0, 0.0),
        start_s: 0.7,
        hold_s: 10.0,
        ramp_s: 0.1,
    });
    // Drives sized to each joint's torque (the lab's SC-610 scaled).
    let sized: [DriveModel; 7] = core::array::from_fn(|j| {
        let effort = chain.joints()[j].limits.effort;
        DriveModel::SC610_FHA8C.sized_for(effort)
    });
    for (m, d) in cfg.motors.iter_mut().zip(&sized) {
        m.drive = *d;
    }
    let sim = RefCell::new(SimArm::new(cfg));
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    let mut ctrl_cfg = ControllerConfig::<7>::lab();
    ctrl_cfg.drives = sized;
    ctrl_cfg.sensor_full_scale = ctrl_cfg.sensor_full_scale.map(|s| 4.0 * s);
    ctrl_cfg.collision_force_n = 1e6;
    // A stiff tool (the lab's 3 N/m would let the push run the arm into a speed limit).
    ctrl_cfg.cartesian =
        kraken_control::admittance::AxisParams { inertia: 5.0, stiffness: 500.0, damping_ratio: 1.0 };
    let mut ctrl = Controller::new(chain, ctrl_cfg).unwrap();
    ctrl.set_surface(models::kraken_7dof_geometry(), LocatorConfig::DEFAULT).unwrap();
    let start = allocations();
    let mut run = |ctrl: &mut Controller<7>, seconds: f64| {
        for _ in 0..(seconds / 0.002) as usize {
            std::hint::black_box(ctrl.step(&mut sensor, &mut enc, &mut drives, 0));
            sim.borrow_mut().advance(0.002);
        }
    };
    run(&mut ctrl, 0.5);
    for mode in [Mode::CartesianAdmittance, Mode::Impedance] {
        let started = ctrl.command(Command::Start { mode, trajectory: None });
        assert!(started.is_ok(), "{mode:?}: {started:?}, {:?}", ctrl.supervisor().first());
        run(&mut ctrl, 0.5);
        ctrl.command(Command::SetInteraction(InteractionPoint::Contact)).unwrap();
        run(&mut ctrl, 0.3);
        ctrl.command(Command::SetInteraction(InteractionPoint::Tool)).unwrap();
        assert!(ctrl.supervisor().latched().is_empty(), "{mode:?}: {:?}", ctrl.supervisor().first());
        ctrl.command(Command::Stop).unwrap();
        run(&mut ctrl, 0.1);
    }
    assert_eq!(allocations() - start, 0, "the cycle allocated");
    assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
    assert_eq!(ctrl.cartesian_axes(), kraken_control::CartesianAxes::Pose);
}

/// The 7-joint arm in sea water on a heaving, rolling ROV, its model with the water and the
/// IMU's base motion (the moving-base cycle), allocates nothing either; nor do the
/// delay-consistent estimate (the JR3 cascade replica) and the computed-torque feed-forward.
#[test]
fn the_7_joint_arm_under_water_on_a_moving_base_allocates_nothing() {
    assert_counting();
    let mut chain = models::kraken_7dof();
    chain.submerge(kraken_dynamics::Water::SEA, &models::kraken_7dof_geometry()).unwrap();
    let mut cfg = SimConfig::new(chain.clone());
    cfg.initial_q = [0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2];
    cfg.world.base = Some(kraken_hal::sim::world::BaseProfile {
        heave_m: 0.2,
        heave_hz: 0.2,
        roll_rad: 0.087,
        roll_hz: 0.1,
    });
    cfg.world.current = Vec3::new(0.2, 0.0, 0.0);
    let sized: [DriveModel; 7] =
        core::array::from_fn(|j| DriveModel::SC610_FHA8C.sized_for(chain.joints()[j].limits.effort));
    for (m, d) in cfg.motors.iter_mut().zip(&sized) {
        m.drive = *d;
    }
    let sim = RefCell::new(SimArm::new(cfg));
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    let mut ctrl_cfg = ControllerConfig::<7>::lab();
    ctrl_cfg.drives = sized;
    ctrl_cfg.collision_force_n = 1e6;
    ctrl_cfg.cartesian =
        kraken_control::admittance::AxisParams { inertia: 5.0, stiffness: 500.0, damping_ratio: 1.0 };
    ctrl_cfg.sensor_filter_replica = Some(kraken_hal::FilterStage::F2);
    ctrl_cfg.inertia_feedforward = true;
    let mut ctrl = Controller::new(chain, ctrl_cfg).unwrap();
    let start = allocations();
    let mut run = |ctrl: &mut Controller<7>, seconds: f64| {
        for _ in 0..(seconds / 0.002) as usize {
            let mut imu = SimArm::imu(&sim, kraken_hal::sim::ImuModel::MEMS_DVL);
            std::hint::black_box(ctrl.step_on_moving_base(&mut sensor, &mut enc, &mut drives, &mut imu, 0));
            sim.borrow_mut().advance(0.002);
        }
    };
    run(&mut ctrl, 0.5);
    for mode in [Mode::CartesianAdmittance, Mode::Impedance, Mode::Position] {
        let started = ctrl.command(Command::Start { mode, trajectory: None });
        assert!(started.is_ok(), "{mode:?}: {started:?}, {:?}", ctrl.supervisor().first());
        run(&mut ctrl, 0.5);
        assert!(ctrl.supervisor().latched().is_empty(), "{mode:?}: {:?}", ctrl.supervisor().first());
        ctrl.command(Command::Stop).unwrap();
        run(&mut ctrl, 0.1);
    }
    assert_eq!(allocations() - start, 0, "the cycle allocated");
}
