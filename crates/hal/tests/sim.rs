//! The simulated arm against physics and its own specification: energy conservation, the
//! sensor reading at rest, the F0-F6 cut-offs and delays, the world's forces, the drive's
//! limits, water, every injected fault, the brakes, the enable output, the E-stop input and
//! the drives' watchdog.

use approx::assert_relative_eq;
use core::cell::RefCell;
use kraken_dynamics::{BaseMotion, GRAVITY_EARTH, JointVector, Vec3, Water, models};
use kraken_hal::sim::filter::{JR3_RATE_HZ, Jr3Cascade};
use kraken_hal::sim::world::{Cable, Obstacle, ScriptedForce};
use kraken_hal::sim::{Fault, FaultEvent, SimArm, SimConfig};
use kraken_hal::{Encoders, Error, ErrorKind, FilterStage, ForceTorqueSensor, MotorDrives, StopInput};

fn quiet<const N: usize>(mut cfg: SimConfig<N>) -> SimConfig<N> {
    cfg.sensor.noise_std = [0.0; 6];
    cfg
}

/// Joints held still by enormous rotors: the arm is at rest in any pose.
fn held<const N: usize>(mut cfg: SimConfig<N>) -> SimConfig<N> {
    for m in &mut cfg.motors {
        m.rotor_inertia = 1e9;
    }
    cfg
}

#[test]
fn frictionless_undriven_arm_conserves_energy() {
    fn drift<const N: usize>(
        chain: kraken_dynamics::Chain<N>,
        q0: [f64; N],
        qd0: [f64; N],
        seconds: f64,
    ) -> f64 {
        let mut cfg = SimConfig::new(chain);
        cfg.friction = false;
        // Undriven and free: an arm without brakes.
        cfg.brakes = false;
        cfg.initial_q = q0;
        let mut sim = SimArm::new(cfg);
        sim.set_state(&JointVector::<N>::from(q0), &JointVector::<N>::from(qd0));
        let e0 = sim.mechanical_energy();
        let mut worst = 0.0_f64;
        for _ in 0..(seconds * 10.0) as usize {
            sim.advance(0.1);
            worst = worst.max((sim.mechanical_energy() - e0).abs());
        }
        // The arm really moved: it swings under gravity.
        assert!(sim.qd().norm() > 0.1);
        println!("{N} joints: |E - E0| <= {worst:.2e} J over {seconds} s, E0 = {e0:.3} J");
        worst / e0.abs().max(1.0)
    }
    let lab = drift(models::lab_2dof(), [0.3, 1.2], [1.0, -2.0], 10.0);
    let k7 = drift(
        models::kraken_7dof(),
        [0.1, 0.8, -0.3, 1.0, 0.4, -0.6, 0.2],
        [0.5, 0.0, 0.3, -0.2, 0.1, 0.4, -0.3],
        10.0,
    );
    println!("relative energy drift: lab_2dof over 10 s {lab:.2e}, kraken_7dof over 10 s {k7:.2e}");
    assert!(lab < 1e-8, "lab drift {lab}");
    assert!(k7 < 1e-8, "7dof drift {k7}");

    // In ideal fluid (buoyancy and added mass, no drag) the energy with the water's kinetic
    // and buoyancy's potential share is conserved too; with drag it falls.
    fn in_water<const N: usize>(
        mut chain: kraken_dynamics::Chain<N>,
        geometry: &kraken_dynamics::geometry::Geometry,
        drag: bool,
    ) -> kraken_dynamics::Chain<N> {
        chain.submerge(Water::SEA, geometry).unwrap();
        for i in 0..chain.dof() {
            let mut h = chain.link_hydro()[i];
            if !drag {
                h.drag = [None; kraken_dynamics::hydro::MAX_DRAG_STRIPS];
            }
            chain.set_link_hydro(i, h).unwrap();
        }
        chain
    }
    let lab_geometry = models::lab_2dof_geometry();
    let k7_geometry = models::kraken_7dof_geometry();
    let wet_lab = drift(in_water(models::lab_2dof(), &lab_geometry, false), [0.3, 1.2], [1.0, -2.0], 10.0);
    let wet_k7 = drift(
        in_water(models::kraken_7dof(), &k7_geometry, false),
        [0.1, 0.8, -0.3, 1.0, 0.4, -0.6, 0.2],
        [0.5, 0.0, 0.3, -0.2, 0.1, 0.4, -0.3],
        10.0,
    );
    println!("in ideal fluid: lab_2dof {wet_lab:.2e}, kraken_7dof {wet_k7:.2e}");
    assert!(wet_lab < 1e-8, "lab drift in water {wet_lab}");
    assert!(wet_k7 < 1e-8, "7dof drift in water {wet_k7}");
    let mut cfg = SimConfig::new(in_water(models::lab_2dof(), &lab_geometry, true));
    cfg.friction = false;
    cfg.brakes = false;
    cfg.initial_q = [0.3, 1.2];
    let mut sim = SimArm::new(cfg);
    sim.set_state(&JointVector::<2>::from([0.3, 1.2]), &JointVector::<2>::from([1.0, -2.0]));
    let mut last = sim.mechanical_energy();
    let first = last;
    for _ in 0..100 {
        sim.advance(0.05);
        let e = sim.mechanical_energy();
        assert!(e <= last + 1e-9, "drag gave energy: {last} -> {e}");
        last = e;
    }
    assert!(last < first - 0.01, "drag took nothing: {first} -> {last}");
}

#[test]
fn sensor_at_rest_reads_minus_the_base_wrench_plus_bias() {
    let mut cfg = held(quiet(SimConfig::new(models::lab_2dof())));
    cfg.initial_q = [0.7, 1.3];
    let bias = cfg.sensor.bias;
    let chain = cfg.chain.clone();
    let cell = RefCell::new(SimArm::new(cfg));
    let (mut sensor, _, _) = SimArm::handles(&cell);
    cell.borrow_mut().advance(0.5);
    let q = JointVector::<2>::new(0.7, 1.3);
    let z = JointVector::<2>::zeros();
    let w = chain.base_wrench(&q, &z, &z, &BaseMotion::EARTH);
    let r = sensor.read_wrench().unwrap();
    for k in 0..6 {
        assert_relative_eq!(r.wrench_sensor[k], -w[k] + bias[k], epsilon = 1e-6);
    }
    // The load on the sensor is the arm's weight, downward.
    assert_relative_eq!(r.wrench_sensor[2] - bias[2], -chain.total_mass() * GRAVITY_EARTH, epsilon = 1e-6);
    assert!(r.status.fault().is_none());
    // Tare zeroes it.
    sensor.tare().unwrap();
    cell.borrow_mut().advance(0.01);
    let r = sensor.read_wrench().unwrap();
    assert!(r.wrench_sensor.iter().all(|v| v.abs() < 1e-6), "{:?}", r.wrench_sensor);
}

/// Each stage's own -3 dB point is its nominal cut-off (the cascade in front of it takes a
/// few percent more), and its step response settles to 99.9 % in about one over the
/// cut-off (thesis Table 3.1's delay).
#[test]
fn jr3_stages_have_their_cutoffs_and_delays() {
    for stage in FilterStage::ALL.into_iter().skip(1) {
        let fc = stage.cutoff_hz();
        // Sine at the cut-off: steady-state amplitude over the last two periods.
        let mut c = Jr3Cascade::new([0.0; 6]);
        let n = (JR3_RATE_HZ * 12.0 / fc) as usize;
        let mut peak = 0.0_f64;
        for i in 0..n {
            let t = i as f64 / JR3_RATE_HZ;
            let x = libm_sin(core::f64::consts::TAU * fc * t);
            c.push(&[x; 6]);
            if i > n - (2.0 * JR3_RATE_HZ / fc) as usize {
                peak = peak.max(c.output(stage)[0].abs());
            }
        }
        assert!((0.65..=0.72).contains(&peak), "{stage:?}: gain at cut-off {peak}");
        // Step: time to 99.9 %.
        let mut c = Jr3Cascade::new([0.0; 6]);
        let mut settle = None;
        for i in 0..(JR3_RATE_HZ * 3.0 / fc) as usize {
            c.push(&[1.0; 6]);
            if settle.is_none() && c.output(stage)[0] >= 0.999 {
                settle = Some(i as f64 / JR3_RATE_HZ);
            }
        }
        let delay = settle.expect("settles") * fc;
        assert!((0.8..=1.4).contains(&delay), "{stage:?}: settles in {delay} / fc");
        assert_relative_eq!(stage.delay_s() * fc, 1.0, epsilon = 1e-12);
    }
    assert_relative_eq!(FilterStage::F3.cutoff_hz(), 31.25);
    assert_relative_eq!(FilterStage::F6.cutoff_hz(), 500.0 / 1024.0);
}

/// A ramp through the cascade comes out late by the stage's group delay, exactly: what
/// an identification shifts the wrench by. F2 lags 1.81 ms, about one 500 Hz cycle.
#[test]
fn a_ramp_lags_each_stage_by_its_group_delay() {
    for stage in FilterStage::ALL.into_iter().take(4) {
        let mut c = Jr3Cascade::new([0.0; 6]);
        let n = 8000;
        for i in 0..=n {
            c.push(&[i as f64 / JR3_RATE_HZ; 6]);
        }
        let lag = n as f64 / JR3_RATE_HZ - c.output(stage)[0];
        assert_relative_eq!(lag, Jr3Cascade::group_delay_s(stage), epsilon = 1e-9);
    }
    assert_eq!(Jr3Cascade::group_delay_s(FilterStage::F0), 0.0);
    let f2 = Jr3Cascade::group_delay_s(FilterStage::F2);
    assert!((1.7e-3..1.9e-3).contains(&f2), "{f2}");
}

fn libm_sin(x: f64) -> f64 {
    x.sin()
}

#[test]
fn a_push_at_the_tool_shows_in_the_sensor_as_force_and_moment() {
    let mut cfg = held(quiet(SimConfig::new(models::lab_2dof())));
    cfg.initial_q = [0.4, 0.9];
    let force = Vec3::new(3.0, -2.0, 5.0);
    cfg.world.forces[0] = Some(ScriptedForce {
        link: 1,
        point_link: Vec3::zeros(),
        force_base: force,
        start_s: 0.2,
        hold_s: 1.0,
        ramp_s: 0.0,
    });
    let chain = cfg.chain.clone();
    let cell = RefCell::new(SimArm::new(cfg));
    let (mut sensor, _, _) = SimArm::handles(&cell);
    cell.borrow_mut().advance(0.15);
    let before = sensor.read_wrench().unwrap().wrench_sensor;
    cell.borrow_mut().advance(0.5);
    let after = sensor.read_wrench().unwrap().wrench_sensor;
    let tip = chain.tool_pose(&JointVector::<2>::new(0.4, 0.9)).translation.vector;
    let moment = tip.cross(&force);
    let expect = [force.x, force.y, force.z, moment.x, moment.y, moment.z];
    for k in 0..6 {
        assert_relative_eq!(after[k] - before[k], expect[k], epsilon = 1e-5);
    }
}

#[test]
fn the_drive_reaches_its_speed_limit_and_no_further() {
    let mut cfg = quiet(SimConfig::new(models::lab_2dof()));
    cfg.friction = false;
    // Joint 2 held upright (else it falls over and the coupling spins joint 1 past any
    // motor limit, as physics says it should).
    cfg.motors[1].rotor_inertia = 1e9;
    let cell = RefCell::new(SimArm::new(cfg));
    let (_, mut enc, mut drives) = SimArm::handles(&cell);
    assert_eq!(drives.command_volts(&[1.0, 0.0]).unwrap_err().kind(), ErrorKind::NotReady);
    drives.enable().unwrap();
    // Full command on the vertical joint 1 (no gravity load).
    let mut top = 0.0_f64;
    for _ in 0..500 {
        drives.command_volts(&[10.0, 0.0]).unwrap();
        cell.borrow_mut().advance(0.002);
        top = top.max(cell.borrow().qd()[0]);
    }
    let limit = core::f64::consts::TAU;
    assert!(top > 0.95 * limit && top <= limit + 1e-6, "top speed {top} rad/s");
    // The encoders follow the true angle to a count.
    let q = cell.borrow().q()[0];
    let counts = enc.read_counts().unwrap()[0];
    assert!((enc.scales()[0].angle_rad(counts) - q).abs() <= enc.scales()[0].resolution_rad());
    assert_eq!(drives.command_volts(&[f64::NAN, 0.0]).unwrap_err().kind(), ErrorKind::OutOfRange);
    assert!(drives.command_volts(&[12.0, -11.0]).unwrap().contains(0));
    drives.safe_stop();
    assert!(!drives.is_enabled());
}

#[test]
fn an_obstacle_pushes_back_with_its_stiffness() {
    let mut cfg = held(quiet(SimConfig::new(models::lab_2dof())));
    cfg.initial_q = [0.0, 0.5];
    let chain = cfg.chain.clone();
    let tip = chain.tool_pose(&JointVector::<2>::new(0.0, 0.5)).translation.vector;
    // A wall 1 cm beyond the tip along x, normal pointing back at the arm: 1 cm deep.
    let (k, depth) = (500.0, 0.01);
    cfg.world.obstacles[0] = Some(Obstacle {
        link: 1,
        point_link: Vec3::zeros(),
        normal_base: -Vec3::x(),
        offset_m: -(tip.x - depth),
        stiffness: k,
        damping: 10.0,
    });
    let mut sim = SimArm::new(cfg);
    sim.advance(0.01);
    let f = sim.external_wrenches()[1];
    let r = chain.link_poses(&JointVector::<2>::new(0.0, 0.5))[1].rotation;
    let f_base = r * Vec3::new(f[0], f[1], f[2]);
    assert_relative_eq!(f_base, Vec3::new(-k * depth, 0.0, 0.0), epsilon = 1e-6);
}

#[test]
fn cable_tension_loads_the_sensor_depending_on_the_pose() {
    let reading = |q2: f64| {
        let mut cfg = held(quiet(SimConfig::new(models::lab_2dof())));
        cfg.initial_q = [0.0, q2];
        cfg.world.cable = Some(Cable {
            link: 1,
            point_link: Vec3::new(-0.2, 0.0, 0.0),
            anchor_base: Vec3::new(0.2, 0.0, 0.0),
            preload_n: 5.0,
            rest_length_m: 0.3,
            stiffness: 100.0,
        });
        let mut sim = SimArm::new(cfg);
        sim.advance(0.01);
        let no_cable = {
            let c = sim.config().chain.clone();
            let z = JointVector::<2>::zeros();
            c.base_wrench(&JointVector::<2>::new(0.0, q2), &z, &z, &BaseMotion::EARTH)
        };
        sim.true_base_wrench() - no_cable
    };
    let (a, b) = (reading(0.2), reading(1.2));
    assert!(a.norm() > 1.0 && b.norm() > 1.0);
    assert!((a - b).norm() > 1.0, "the cable's load changes with the pose");
}

#[test]
fn buoyancy_lightens_the_arm_on_the_sensor() {
    let mut chain = models::lab_2dof();
    chain.submerge(Water::FRESH, &models::lab_2dof_geometry()).unwrap();
    let volume: f64 = chain.link_hydro().iter().map(|h| h.volume).sum();
    let mut sim = SimArm::new(held(quiet(SimConfig::new(chain))));
    sim.advance(0.01);
    let mass = sim.config().chain.total_mass();
    let expected = (mass - 1000.0 * volume) * GRAVITY_EARTH;
    // At rest added mass and drag weigh nothing: only buoyancy changes the load.
    assert_relative_eq!(sim.true_base_wrench()[2], expected, epsilon = 1e-6);
    assert!(volume > 5e-4, "{volume}");
}

#[test]
fn every_fault_shows_where_the_cycle_looks() {
    let ev = |fault, start_s| Some(FaultEvent { fault, start_s, duration_s: 0.1 });
    let mut cfg = quiet(SimConfig::new(models::lab_2dof()));
    cfg.faults = [
        ev(Fault::SensorDropout, 0.1),
        ev(Fault::SensorNan, 0.3),
        ev(Fault::SensorStuck, 0.5),
        ev(Fault::SensorSaturation { axis: 2 }, 0.7),
        ev(Fault::EncoderGlitch { joint: 1, counts: 5000 }, 0.9),
        ev(Fault::DriveFault, 1.1),
        ev(Fault::LateCycle { late_us: 900 }, 1.3),
        Some(FaultEvent { fault: Fault::SensorSpike { magnitude: 100.0 }, start_s: 1.5, duration_s: 0.004 }),
    ];
    let cell = RefCell::new(SimArm::new(cfg));
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&cell);
    sensor.set_filter(FilterStage::F0).unwrap();
    drives.enable().unwrap();
    let clean_counts = enc.read_counts().unwrap();
    let mut seen = [false; 8];
    let mut t = 0.0;
    while t < 1.7 {
        cell.borrow_mut().advance(0.002);
        t += 0.002;
        let now = cell.borrow().time_s();
        let inside = |s: f64| now > s + 0.01 && now < s + 0.09;
        let r = sensor.read_wrench();
        if inside(0.1) {
            seen[0] |= r.map_err(|e| e.kind()) == Err(ErrorKind::Disconnected);
        }
        if inside(0.3) {
            seen[1] |= r.is_ok_and(|s| s.wrench_sensor.iter().all(|v| v.is_nan()));
        } else if inside(0.5) {
            seen[2] |= r.map_err(|e| e.kind()) == Err(ErrorKind::Stale);
        } else if inside(0.7) {
            seen[3] |= r.is_ok_and(|s| {
                s.status.saturated.contains(2) && s.status.fault() == Some(ErrorKind::Saturated)
            });
        } else if r.is_ok_and(|s| s.wrench_sensor[0] > 50.0) {
            // Only inside the spike's window, and nowhere else.
            seen[7] = now > 1.5 && now <= 1.506;
        }
        let counts = enc.read_counts().unwrap();
        if inside(0.9) {
            seen[4] |= counts[1] - clean_counts[1] == 5000;
        }
        let cmd = drives.command_volts(&[0.0, 0.0]);
        if inside(1.1) {
            seen[5] |= cmd.map_err(|e| e.kind()) == Err(ErrorKind::DeviceFault);
        }
        if inside(1.3) {
            seen[6] |= cell.borrow().injected_lateness_us() == Some(900);
        }
    }
    assert_eq!(seen, [true; 8], "dropout, NaN, stuck, saturation, glitch, drive, late, spike");
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let run = |seed| {
        let mut cfg = SimConfig::new(models::lab_2dof());
        cfg.seed = seed;
        cfg.initial_q = [0.2, 0.4];
        let cell = RefCell::new(SimArm::new(cfg));
        let (mut s, _, _) = SimArm::handles(&cell);
        s.set_filter(FilterStage::F0).unwrap();
        let mut out = Vec::new();
        for _ in 0..50 {
            cell.borrow_mut().advance(0.002);
            out.push(s.read_wrench().unwrap().wrench_sensor);
        }
        out
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

/// Regression: handles made after a filter change report the stage the simulator uses.
#[test]
fn new_handles_report_the_filter_in_use() {
    let cell = RefCell::new(SimArm::new(quiet(SimConfig::new(models::lab_2dof()))));
    let (mut sensor, _, _) = SimArm::handles(&cell);
    sensor.set_filter(FilterStage::F4).unwrap();
    let (again, _, _) = SimArm::handles(&cell);
    assert_eq!(again.filter(), FilterStage::F4);
}

/// The lab arm with link 2 horizontal: joint 2 carries the weight of link 2.
const HORIZONTAL: [f64; 2] = [0.0, core::f64::consts::FRAC_PI_2];

/// One 8 kHz step (s).
const STEP_S: f64 = 1.0 / JR3_RATE_HZ;

#[test]
fn engaged_brakes_hold_a_joint_against_gravity_and_released_it_falls_as_without_brakes() {
    let mut cfg = quiet(SimConfig::new(models::lab_2dof()));
    cfg.initial_q = HORIZONTAL;
    // Frictionless: nothing but the brakes can hold the joint.
    cfg.friction = false;
    let mut free_cfg = cfg.clone();
    free_cfg.brakes = false;
    let chain = cfg.chain.clone();
    let q0 = JointVector::<2>::from(HORIZONTAL);
    let z = JointVector::<2>::zeros();
    let gravity = chain.gravity_torques(&q0, &BaseMotion::EARTH.gravity);
    assert!(gravity[1].abs() > 0.5, "joint 2 is loaded: {gravity:?}");

    let cell = RefCell::new(SimArm::new(cfg));
    let (mut sensor, _, mut drives) = SimArm::handles(&cell);
    assert!(cell.borrow().brakes_engaged() && drives.brakes_engaged() && !cell.borrow().enable_output());
    cell.borrow_mut().advance(0.5);
    {
        let arm = cell.borrow();
        assert_eq!(*arm.q(), q0, "not a step of motion in 0.5 s");
        assert_eq!((*arm.qd(), *arm.qdd()), (z, z));
    }
    // The locked chain still loads the sensor with its weight: the resting reading.
    let w = chain.base_wrench(&q0, &z, &z, &BaseMotion::EARTH);
    let r = sensor.read_wrench().unwrap();
    let bias = cell.borrow().config().sensor.bias;
    for k in 0..6 {
        assert_relative_eq!(r.wrench_sensor[k], -w[k] + bias[k], epsilon = 1e-6);
    }

    // Released (enabled at 0 V, fed every period): the arm falls exactly as one without
    // brakes that was never powered.
    let mut free = SimArm::new(free_cfg);
    drives.enable().unwrap();
    assert!(!drives.brakes_engaged() && cell.borrow().enable_output());
    for _ in 0..100 {
        drives.command_volts(&[0.0, 0.0]).unwrap();
        cell.borrow_mut().advance(0.002);
        free.advance(0.002);
    }
    let arm = cell.borrow();
    assert!((arm.q()[1] - HORIZONTAL[1]).abs() > 0.1, "link 2 fell: {}", arm.q()[1]);
    assert_relative_eq!(*arm.q(), *free.q(), epsilon = 1e-12);
    assert_relative_eq!(*arm.qd(), *free.qd(), epsilon = 1e-12);
}

#[test]
fn no_torque_reaches_the_joints_while_the_drives_are_disabled() {
    // Without brakes, so the joints could move if any torque got through.
    let mut cfg = quiet(SimConfig::new(models::lab_2dof()));
    cfg.brakes = false;
    cfg.friction = false;
    cfg.initial_q = HORIZONTAL;
    let cell = RefCell::new(SimArm::new(cfg.clone()));
    let (_, _, mut drives) = SimArm::handles(&cell);
    drives.enable().unwrap();
    for _ in 0..20 {
        drives.command_volts(&[6.0, 6.0]).unwrap();
        cell.borrow_mut().advance(0.002);
    }
    assert!(cell.borrow().motor_torque().iter().all(|t| t.abs() > 20.0), "the drives were delivering torque");
    drives.disable().unwrap();
    assert_eq!(drives.command_volts(&[6.0, 6.0]).unwrap_err().kind(), ErrorKind::NotReady);
    // From here the driven arm must move exactly as an undriven one from the same state.
    let (q, qd) = (*cell.borrow().q(), *cell.borrow().qd());
    let mut undriven = SimArm::new(cfg);
    undriven.set_state(&q, &qd);
    for _ in 0..50 {
        cell.borrow_mut().advance(STEP_S);
        undriven.advance(STEP_S);
        assert_eq!(*cell.borrow().motor_torque(), JointVector::<2>::zeros());
    }
    assert_relative_eq!(*cell.borrow().q(), *undriven.q(), epsilon = 1e-12);
    assert_relative_eq!(*cell.borrow().qd(), *undriven.qd(), epsilon = 1e-12);
}

#[test]
fn the_watchdog_lets_a_command_every_timeout_pass_and_fires_one_step_later() {
    // Fed every 48 steps (6 ms, the timeout) for 1 s: still enabled. Every 49: fires.
    let run = |every_steps: u32| {
        let mut cfg = held(quiet(SimConfig::new(models::lab_2dof())));
        cfg.initial_q = HORIZONTAL;
        let cell = RefCell::new(SimArm::new(cfg));
        let (_, _, mut drives) = SimArm::handles(&cell);
        drives.enable().unwrap();
        for _ in 0..(8000 / every_steps) {
            if drives.command_volts(&[0.5, 0.5]).is_err() {
                return false;
            }
            cell.borrow_mut().advance(f64::from(every_steps) * STEP_S);
        }
        cell.borrow().enable_output()
    };
    assert!(run(48));
    assert!(!run(49));
}

#[test]
fn commands_that_stop_drop_enable_and_brake_the_arm_within_the_watchdog_bound() {
    // Joint 1 (vertical axis, no gravity) run up at full command, joint 2 held upright.
    let mut cfg = quiet(SimConfig::new(models::lab_2dof()));
    cfg.friction = false;
    cfg.motors[1].rotor_inertia = 1e9;
    let motor = cfg.motors[0];
    let timeout_s = cfg.watchdog_timeout_s;
    assert_eq!(timeout_s, 0.006, "the Q8's default: three periods at 500 Hz");
    let cell = RefCell::new(SimArm::new(cfg));
    let (_, _, mut drives) = SimArm::handles(&cell);
    drives.enable().unwrap();
    for _ in 0..150 {
        drives.command_volts(&[10.0, 0.0]).unwrap();
        cell.borrow_mut().advance(0.002);
        assert!(cell.borrow().enable_output(), "fed every period: the watchdog stays quiet");
    }
    // The last command (kill -9 of the loop right after it).
    drives.command_volts(&[10.0, 0.0]).unwrap();
    let (t_last, q_last, qd_last) = {
        let arm = cell.borrow();
        (arm.time_s(), arm.q()[0], arm.qd()[0])
    };
    assert!(qd_last > 5.0, "joint 1 at speed: {qd_last} rad/s");
    let mut t_stop = None;
    for _ in 0..800 {
        cell.borrow_mut().advance(STEP_S);
        let arm = cell.borrow();
        if t_stop.is_none() && !arm.enable_output() {
            assert!(arm.brakes_engaged() && arm.watchdog_expired(), "enable and brakes together");
            t_stop = Some(arm.time_s() - STEP_S);
        }
    }
    let t_stop = t_stop.expect("the watchdog fired") - t_last;
    // The bound: the timeout, plus the one 8 kHz step in which it is noticed.
    assert!(t_stop >= timeout_s - 1e-9, "not before the timeout: {t_stop} s");
    assert!(t_stop <= timeout_s + STEP_S + 1e-9, "within timeout + one step: {t_stop} s");
    // Stopped: rates zero, and joint 1 travelled no farther than its speed at the last command
    // plus the drive's peak torque on the rotor's inertia (the least a joint has) allow over
    // T = timeout + one step.
    let t = timeout_s + STEP_S;
    let a_max = motor.drive.max_torque / motor.rotor_inertia;
    let bound = qd_last.abs() * t + 0.5 * a_max * t * t;
    let arm = cell.borrow();
    assert_eq!(*arm.qd(), JointVector::<2>::zeros());
    let travelled = (arm.q()[0] - q_last).abs();
    println!(
        "stop 0 {:.3} ms after the last command, joint 1 travelled {travelled:.4} rad (bound {bound:.4})",
        t_stop * 1e3
    );
    assert!(travelled <= bound, "{travelled} rad beyond {bound}");
    // The drives' handle still believes itself enabled until a command reports the expiry.
    drop(arm);
    assert!(drives.is_enabled());
    let e = drives.command_volts(&[10.0, 0.0]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::DeviceFault);
    assert!(!drives.is_enabled() && drives.brakes_engaged());
    // Enabling again releases the brakes and restarts the watchdog.
    drives.enable().unwrap();
    assert!(!cell.borrow().brakes_engaged() && !cell.borrow().watchdog_expired());
}

#[test]
fn the_estop_input_follows_the_button_and_the_injected_fault() {
    let mut cfg = held(quiet(SimConfig::new(models::lab_2dof())));
    cfg.faults[0] = Some(FaultEvent { fault: Fault::EStop, start_s: 0.1, duration_s: 0.05 });
    let cell = RefCell::new(SimArm::new(cfg));
    let (_, _, mut drives) = SimArm::handles(&cell);
    assert_eq!(drives.stop_input().unwrap(), StopInput::Released);
    cell.borrow_mut().set_estop(true);
    assert!(cell.borrow().estop_pressed());
    assert_eq!(drives.stop_input().unwrap(), StopInput::Pressed);
    cell.borrow_mut().set_estop(false);
    assert_eq!(drives.stop_input().unwrap(), StopInput::Released);
    let mut pressed_reads = 0;
    for _ in 0..100 {
        cell.borrow_mut().advance(0.002);
        let now = cell.borrow().time_s();
        let pressed = drives.stop_input().unwrap().is_pressed();
        // Pressed inside [0.1, 0.15) s, released outside (a read at an edge may go either way).
        if (0.1 + 1e-6..0.15 - 1e-6).contains(&now) {
            assert!(pressed, "released inside the window at {now}");
        } else if !(0.1 - 1e-6..=0.15 + 1e-6).contains(&now) {
            assert!(!pressed, "pressed outside the window at {now}");
        }
        pressed_reads += usize::from(pressed);
    }
    assert!((25..=26).contains(&pressed_reads), "{pressed_reads} reads of 2 ms pressed for 50 ms");
    // A borrowed simulator is busy, not "released".
    let held = cell.borrow_mut();
    assert_eq!(drives.stop_input().unwrap_err().kind(), ErrorKind::Busy);
    drop(held);
}

/// The simulated IMU reads the world's base motion: an ideal one exactly (specific force
/// `a - g`, the rate, gravity, the water's velocity through the heave), a MEMS one within its
/// noise and bias; a sample is a function of simulated time (two reads agree, the counter
/// advances at its rate).
#[test]
fn the_simulated_imu_reads_the_rovs_motion() {
    use kraken_hal::BaseMotionSensor;
    use kraken_hal::sim::ImuModel;
    use kraken_hal::sim::world::BaseProfile;
    use std::cell::RefCell;
    let mut cfg = quiet(SimConfig::new(models::lab_2dof()));
    cfg.world.base = Some(BaseProfile { heave_m: 0.2, heave_hz: 0.2, roll_rad: 0.087, roll_hz: 0.1 });
    cfg.world.current = Vec3::new(0.3, 0.0, 0.0);
    let cell = RefCell::new(SimArm::new(cfg));
    cell.borrow_mut().advance(0.1005);
    let truth = { cell.borrow().config().world.base_motion(0.1) };
    let a = SimArm::imu(&cell, ImuModel::IDEAL).read_motion().unwrap();
    let sf = truth.linear_acceleration - truth.gravity;
    for k in 0..3 {
        assert!((a.specific_force[k] - sf[k]).abs() < 1e-12);
        assert!((a.angular_rate[k] - truth.angular_velocity[k]).abs() < 1e-12);
        assert!((a.gravity[k] - truth.gravity[k]).abs() < 1e-12);
        assert!((a.water_velocity.unwrap()[k] - truth.water_velocity[k]).abs() < 1e-12);
    }
    // The heaving base moves through the current: the water's velocity relative to it.
    assert!(
        truth.water_velocity.z.abs() > 0.05 && truth.water_velocity.x > 0.29,
        "{:?}",
        truth.water_velocity
    );
    assert_eq!(a.counter, 100);
    let mut mems = SimArm::imu(&cell, ImuModel::MEMS);
    let (b, c) = (mems.read_motion().unwrap(), mems.read_motion().unwrap());
    assert_eq!(b, c, "two reads of one sample agree");
    assert!(b.water_velocity.is_none(), "a MEMS AHRS knows no velocity");
    for k in 0..3 {
        assert!((b.specific_force[k] - sf[k]).abs() < 0.02 + 6.0 * 0.01, "{k}");
        assert!((b.specific_force[k] - sf[k]).abs() > 0.0);
    }
    cell.borrow_mut().advance(0.001);
    assert_eq!(mems.read_motion().unwrap().counter, 101);
}
