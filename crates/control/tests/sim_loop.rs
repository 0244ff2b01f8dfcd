//! The control cycle closed around the simulated lab arm, asserting physics: admittance
//! steady state, frequency and overshoot; the obstacle; impedance stiffness; the estimated
//! external force in free motion; and every injected fault's named fault and safe state.

use core::cell::RefCell;
use kraken_control::admittance::AxisParams;
use kraken_control::trajectory::{Bell, Trajectory};
use kraken_control::{Command, Controller, ControllerConfig, CycleSample, Fault, Mode, Phase, StopCategory};
use kraken_dynamics::{JointVector, Vec3, models};
use kraken_hal::sim::world::{Obstacle, ScriptedForce};
use kraken_hal::sim::{Fault as SimFault, FaultEvent, SimArm, SimConfig};
use kraken_hal::{ErrorKind, FilterStage, ForceTorqueSensor, MotorDrives};

const DT: f64 = 0.002;
/// Link 2 horizontal along x: the tool at (0.3, 0, 0.25), free to move along y (joint 1)
/// and z (joint 2).
const HORIZONTAL: [f64; 2] = [0.0, core::f64::consts::FRAC_PI_2];

struct Rig<const N: usize = 2> {
    sim: RefCell<SimArm<N>>,
    ctrl: Controller<N>,
    /// Lateness (us) handed to the next cycle only: one stall.
    stall_us: u32,
    /// The JR3 filter stage read.
    stage: FilterStage,
}

impl<const N: usize> Rig<N> {
    fn new(sim_cfg: SimConfig<N>, cfg: ControllerConfig<N>) -> Self {
        let chain = sim_cfg.chain.clone();
        Self {
            sim: RefCell::new(SimArm::new(sim_cfg)),
            ctrl: Controller::new(chain, cfg).unwrap(),
            stall_us: 0,
            stage: FilterStage::F1,
        }
    }

    /// Run for `seconds`, calling `each` after every cycle.
    fn run(&mut self, seconds: f64, mut each: impl FnMut(&CycleSample<N>, &SimArm<N>)) {
        let (mut sensor, mut enc, mut drives) = SimArm::handles(&self.sim);
        sensor.set_filter(self.stage).unwrap();
        for _ in 0..(seconds / DT).round() as usize {
            let late = self
                .sim
                .borrow()
                .injected_lateness_us()
                .unwrap_or(0)
                .max(core::mem::take(&mut self.stall_us));
            let s = self.ctrl.step(&mut sensor, &mut enc, &mut drives, late);
            self.sim.borrow_mut().advance(DT);
            each(&s, &self.sim.borrow());
        }
    }

    /// Tare and get ready.
    fn ready(&mut self) {
        self.run(0.5, |_, _| {});
        assert_eq!(self.ctrl.phase(), Phase::Ready, "{:?}", self.ctrl.supervisor().first());
    }

    fn tool(&self) -> Vec3 {
        let sim = self.sim.borrow();
        sim.config().chain.tool_pose(sim.q()).translation.vector
    }
}

fn lab_sim() -> SimConfig<2> {
    let mut cfg = SimConfig::new(models::lab_2dof());
    cfg.initial_q = HORIZONTAL;
    cfg
}

fn push(force: Vec3, start_s: f64, hold_s: f64) -> Option<ScriptedForce> {
    Some(ScriptedForce {
        link: 1,
        point_link: Vec3::zeros(),
        force_base: force,
        start_s,
        hold_s,
        ramp_s: 0.0,
    })
}

/// A force step at the tool along y: the tool settles at F / K, oscillates at sqrt(K / M)
/// and overshoots as xi says, for the thesis' K in {1, 3} and M in {0.1, 0.5}.
#[test]
fn admittance_step_has_the_commanded_dynamics() {
    for (m, k) in [(0.1, 1.0), (0.1, 3.0), (0.5, 1.0), (0.5, 3.0)] {
        for xi in [1.0, 0.3] {
            let f = 0.04 * k; // 4 cm at steady state
            let mut sim = lab_sim();
            sim.world.forces[0] = push(Vec3::new(0.0, f, 0.0), 1.0, 60.0);
            let mut cfg = ControllerConfig::<2>::lab();
            cfg.cartesian = AxisParams { inertia: m, stiffness: k, damping_ratio: xi };
            cfg.admittance_limits.damping_ratio.0 = 0.1;
            let mut rig = Rig::new(sim, cfg);
            rig.ready();
            rig.ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
            // Where the tool rests just before the push (a compliant axis wanders a little
            // with the sensor noise).
            let mut y0 = 0.0;
            rig.run(0.5, |_, arm| y0 = arm.config().chain.tool_pose(arm.q()).translation.vector.y);
            let wn = libm::sqrt(k / m);
            let settle = 1.0 + 10.0 / (xi * wn);
            let (mut peak, mut t_peak, mut sum, mut n) = (0.0_f64, 0.0, 0.0, 0);
            let mut prev = 0.0;
            let mut rising = true;
            rig.run(settle + 2.0, |s, arm| {
                let y = arm.config().chain.tool_pose(arm.q()).translation.vector.y - y0;
                if s.time_s > settle {
                    sum += y;
                    n += 1;
                }
                if rising && y < prev && s.time_s > 1.1 {
                    rising = false;
                    t_peak = s.time_s;
                }
                prev = y;
                peak = peak.max(y);
            });
            assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
            let steady = sum / n as f64;
            println!(
                "M={m} K={k} xi={xi}: steady {steady:.5} m (F/K {:.5}), peak {peak:.5} at {t_peak:.3} s",
                f / k
            );
            let expect = f / k;
            assert!((steady / expect - 1.0).abs() < 0.05, "M={m} K={k} xi={xi}: steady {steady} vs {expect}");
            let overshoot = peak / steady - 1.0;
            if xi >= 1.0 {
                assert!(overshoot < 0.03, "M={m} K={k}: overshoot {overshoot} for xi = 1");
            } else {
                let want = libm::exp(-core::f64::consts::PI * xi / libm::sqrt(1.0 - xi * xi));
                assert!(
                    (overshoot - want).abs() < 0.1,
                    "M={m} K={k} xi={xi}: overshoot {overshoot} vs {want}"
                );
                let wd = wn * libm::sqrt(1.0 - xi * xi);
                let t = t_peak - (1.0 + 0.5 * DT);
                assert!(
                    (t * wd / core::f64::consts::PI - 1.0).abs() < 0.1,
                    "M={m} K={k}: first peak at {t} s, w_d {wd}"
                );
            }
        }
    }
}

/// A quicker bell than the thesis' on joint 1 (out by pi/2 and back within 4 s), link 2
/// horizontal.
fn quick_bell() -> Trajectory<2> {
    Trajectory::Bell(Bell {
        base: HORIZONTAL,
        amplitude: [core::f64::consts::FRAC_PI_2, 0.0],
        a_s: 1.0,
        b: 4,
        c_s: 2.0,
    })
}

/// Free motion along the thesis' bell move: the raw sensor swings with the arm's inertia,
/// the estimated external force stays near zero.
#[test]
fn free_motion_leaves_the_external_force_near_zero() {
    let mut rig = Rig::new(lab_sim(), ControllerConfig::lab());
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::Position, trajectory: Some(quick_bell()) }).unwrap();
    let (mut raw_lo, mut raw_hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    let (mut sq, mut n) = (0.0, 0);
    rig.run(6.0, |s, _| {
        for k in 0..2 {
            raw_lo[k] = raw_lo[k].min(s.wrench_raw[k]);
            raw_hi[k] = raw_hi[k].max(s.wrench_raw[k]);
        }
        sq += s.tool_force.iter().map(|f| f * f).sum::<f64>();
        n += 1;
    });
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
    let rms = libm::sqrt(sq / n as f64);
    let swing = (raw_hi[0] - raw_lo[0]).max(raw_hi[1] - raw_lo[1]);
    println!("bell move: raw horizontal force swings {swing:.2} N, estimated external force RMS {rms:.3} N");
    assert!(swing > 2.0, "the arm's inertia shows in the raw sensor: {swing}");
    assert!(rms < 0.1 * swing, "the model removes it: rms {rms}");
}

/// Delay-consistent estimation: at F4 (34 ms group delay) the reading lags the arm's
/// motion, and the model's wrench subtracted as it is leaves that lag as a spurious force
/// along the bell move; through the replica of the cascade both sides lag alike. The same
/// arm, trajectory and noise, with and without.
#[test]
fn the_delay_consistent_estimate_removes_a_slow_stages_lag() {
    let rms_of = |replica: bool| {
        let mut cfg = ControllerConfig::lab();
        cfg.sensor_filter_replica = replica.then_some(FilterStage::F4);
        cfg.tare_settle_cycles = 100;
        let mut rig = Rig::new(lab_sim(), cfg);
        rig.stage = FilterStage::F4;
        rig.ready();
        rig.ctrl.command(Command::Start { mode: Mode::Position, trajectory: Some(quick_bell()) }).unwrap();
        let (mut sq, mut n) = (0.0, 0);
        rig.run(5.0, |s, _| {
            sq += s.tool_force.iter().map(|f| f * f).sum::<f64>();
            n += 1;
        });
        assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
        libm::sqrt(sq / n as f64)
    };
    let (plain, matched) = (rms_of(false), rms_of(true));
    println!("F4, bell move: estimated force rms {plain:.4} N as it is, {matched:.4} N delay-consistent");
    assert!(matched < plain / 4.0, "{matched} vs {plain}");
}

/// Computed-torque feed-forward: with the model's inertia, Coriolis and friction along the
/// reference added, the PD corrects only what the model misses (the sensor noise, the
/// encoders' quantisation): on a fast Fourier trajectory the tracking error falls by an
/// order of magnitude against gravity compensation alone (the model is the plant's own).
#[test]
fn computed_torque_feedforward_leaves_the_pd_little_to_correct() {
    let rms_of = |feedforward: bool| {
        let mut cfg = ControllerConfig::lab();
        cfg.inertia_feedforward = feedforward;
        let mut rig = Rig::new(lab_sim(), cfg);
        rig.ready();
        let mut f = kraken_control::trajectory::Fourier::<2> {
            q0: HORIZONTAL,
            a: [[0.0; kraken_control::trajectory::MAX_HARMONICS]; 2],
            b: [[0.0; kraken_control::trajectory::MAX_HARMONICS]; 2],
            harmonics: 3,
            omega_f: core::f64::consts::TAU * 0.2,
        };
        // Sine terms only: q(0) = q0 where the arm holds; it starts moving at once.
        f.b[0][..3].copy_from_slice(&[0.3, 0.2, 0.1]);
        f.b[1][..3].copy_from_slice(&[0.2, -0.1, 0.05]);
        rig.ctrl
            .command(Command::Start { mode: Mode::Position, trajectory: Some(Trajectory::Fourier(f)) })
            .unwrap();
        // From 0.5 s on: the sine terms start the trajectory at speed, a step the loop
        // catches up with first.
        let (mut sq, mut n, mut k) = (0.0, 0, 0);
        rig.run(5.0, |s, _| {
            k += 1;
            if k > 250 {
                sq += (0..2).map(|j| (s.q_cmd[j] - s.q[j]).powi(2)).sum::<f64>();
                n += 1;
            }
        });
        assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
        libm::sqrt(sq / n as f64)
    };
    let (pd, ff) = (rms_of(false), rms_of(true));
    println!(
        "Fourier trajectory: tracking error rms {:.3} mrad PD + gravity, {:.3} mrad with feed-forward",
        1e3 * pd,
        1e3 * ff
    );
    assert!(ff < pd / 5.0, "{ff} vs {pd}");
}

/// Each injected fault trips its named fault and takes the arm to that fault's safe state.
#[test]
fn every_injected_fault_trips_its_named_fault() {
    // With the driver's error kind the first fault record keeps, where a device's error
    // (not the cycle's own check) tripped it.
    // Each for 50 ms from t = 1 s unless said.
    let cases = [
        (SimFault::SensorDropout, 0.05, Fault::SensorFault, Some(ErrorKind::Disconnected)),
        (SimFault::SensorNan, 0.05, Fault::SensorFault, None),
        (SimFault::SensorStuck, 0.05, Fault::SensorStale, Some(ErrorKind::Stale)),
        (SimFault::SensorSaturation { axis: 2 }, 0.05, Fault::SensorSaturated, Some(ErrorKind::Saturated)),
        // 50 N and 50 N·m on every axis from one sample to the next: no load does that.
        (SimFault::SensorSpike { magnitude: 50.0 }, 0.05, Fault::SensorImplausible, None),
        // 25 N and N·m held: plausible, and a tool force above the reflex's threshold.
        (SimFault::SensorSpike { magnitude: 25.0 }, 0.3, Fault::Collision, None),
        (SimFault::EncoderGlitch { joint: 0, counts: 40_000 }, 0.05, Fault::EncoderJump, None),
        (SimFault::DriveFault, 0.05, Fault::DriveFault, Some(ErrorKind::DeviceFault)),
        (SimFault::LateCycle { late_us: 1500 }, 0.05, Fault::Overrun, None),
    ];
    for (inject, duration_s, expect, cause) in cases {
        let mut sim = lab_sim();
        sim.faults[0] = Some(FaultEvent { fault: inject, start_s: 1.0, duration_s });
        let mut rig = Rig::new(sim, ControllerConfig::lab());
        rig.ready();
        rig.ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
        rig.run(1.5, |_, _| {});
        let sup = rig.ctrl.supervisor();
        assert!(sup.latched().contains(expect), "{inject:?}: expected {expect}, got {:?}", sup.first());
        assert_eq!(sup.first().map(|r| (r.fault, r.cause)), Some((expect, cause)), "{inject:?}");
        assert_eq!(rig.ctrl.phase(), Phase::Fault);
        let enabled = |rig: &Rig| SimArm::handles(&rig.sim).2.is_enabled();
        match expect.stop_category() {
            // Stop 0 at once; stop 1 from rest ends in stop 0 within its rest cycles.
            StopCategory::Stop0 | StopCategory::Stop1 => {
                assert_eq!(rig.ctrl.stop_category(), Some(StopCategory::Stop0), "{inject:?}");
                assert!(!enabled(&rig), "{inject:?}: drives must be off");
            }
            StopCategory::Stop2 => {
                // Holding: the arm stays put after the fault, power on.
                assert_eq!(rig.ctrl.stop_category(), Some(StopCategory::Stop2), "{inject:?}");
                let before = *rig.sim.borrow().q();
                rig.run(1.0, |_, _| {});
                let after = *rig.sim.borrow().q();
                assert!(
                    (after - before).norm() < 2e-3,
                    "{inject:?}: moved {} rad while holding",
                    (after - before).norm()
                );
                assert!(enabled(&rig));
            }
        }
        // Latched until cleared, and clearing brings the arm back to ready.
        assert_eq!(rig.ctrl.phase(), Phase::Fault);
        rig.ctrl.command(Command::ClearFaults).unwrap();
        rig.run(0.2, |_, _| {});
        assert_eq!(rig.ctrl.phase(), Phase::Ready, "{inject:?}: {:?}", rig.ctrl.supervisor().first());
    }
}

/// The spring-like obstacle of the thesis (Fig. 4.19-4.22): pushed towards a wall of
/// stiffness k_w by a force F, the admittance (stiffness K) and the wall share it, so the
/// tool stops at `F / (K + k_w)` past the contact... here with the wall at the start: the
/// deflection into the wall is `F / (K + k_w)` and the contact force `k_w F / (K + k_w)`.
#[test]
fn obstacle_contact_force_and_deviation_are_as_predicted() {
    let (k, k_wall, f) = (3.0, 6.0, 0.27);
    let mut sim = lab_sim();
    let tool0 = models::lab_2dof().tool_pose(&JointVector::<2>::from(HORIZONTAL)).translation.vector;
    sim.world.forces[0] = push(Vec3::new(0.0, f, 0.0), 1.0, 60.0);
    // The wall's surface passes through the tool's start, normal -y: pushing +y enters it.
    sim.world.obstacles[0] = Some(Obstacle {
        link: 1,
        point_link: Vec3::zeros(),
        normal_base: -Vec3::y(),
        offset_m: -tool0.y,
        stiffness: k_wall,
        damping: 0.5,
    });
    let mut cfg = ControllerConfig::<2>::lab();
    cfg.cartesian = AxisParams { inertia: 0.5, stiffness: k, damping_ratio: 1.0 };
    let mut rig = Rig::new(sim, cfg);
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
    rig.run(14.0, |_, _| {});
    let dy = rig.tool().y - tool0.y;
    let expect = f / (k + k_wall);
    assert!((dy / expect - 1.0).abs() < 0.05, "deflection {dy} vs {expect}");
    let contact = rig.sim.borrow().config().world.obstacles[0].unwrap().force(&rig.tool(), &Vec3::zeros());
    assert!((contact.norm() / (k_wall * expect) - 1.0).abs() < 0.05, "contact {contact}");
}

/// Impedance: the same push gives the commanded stiffness on a frictionless plant; with
/// the harmonic drives' friction (not compensated: impedance has no position loop to hide
/// it) the force balance is off by at most the joint's Coulomb friction seen at the tool.
#[test]
fn impedance_gives_the_commanded_stiffness() {
    let (k, f) = (300.0, 6.0);
    for friction in [false, true] {
        let mut sim = lab_sim();
        sim.friction = friction;
        sim.world.forces[0] = push(Vec3::new(0.0, f, 0.0), 1.0, 60.0);
        let fc_at_tool = sim.chain.joints()[0].friction.coulomb / 0.3;
        let mut rig = Rig::new(sim, ControllerConfig::lab());
        rig.ready();
        let y0 = rig.tool().y;
        rig.ctrl.command(Command::Start { mode: Mode::Impedance, trajectory: None }).unwrap();
        rig.run(4.0, |_, _| {});
        assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
        let dy = rig.tool().y - y0;
        println!("impedance K={k} F={f}: deflection {dy:.5} m (F/K {:.5}), friction {friction}", f / k);
        if friction {
            assert!((k * dy - f).abs() <= fc_at_tool * 1.05 && dy > 0.0, "k dy = {} N vs F = {f} N", k * dy);
        } else {
            assert!((dy / (f / k) - 1.0).abs() < 0.05, "deflection {dy} vs {}", f / k);
        }
    }
}

/// Regression: the impedance gains came from the configuration only. A live change of the
/// impedance stiffness moves the equilibrium deflection to F / K_new on a frictionless plant,
/// smoothly (rate-limited gains: no jump of the tool in any cycle), and a bad one is refused.
#[test]
fn impedance_stiffness_changes_live_and_smoothly() {
    let f = 6.0;
    let mut sim = lab_sim();
    sim.friction = false;
    sim.world.forces[0] = push(Vec3::new(0.0, f, 0.0), 1.0, 60.0);
    let mut rig = Rig::new(sim, ControllerConfig::lab());
    rig.ready();
    let y0 = rig.tool().y;
    rig.ctrl.command(Command::Start { mode: Mode::Impedance, trajectory: None }).unwrap();
    rig.run(4.0, |_, _| {});
    let before = rig.tool().y - y0;
    assert!((before / (f / 300.0) - 1.0).abs() < 0.05, "deflection {before} at K = 300");
    // Half the stiffness, the damping at the same ratio.
    rig.ctrl.command(Command::SetImpedance { stiffness: 150.0, damping: 30.0 / 2f64.sqrt() }).unwrap();
    assert!(rig.ctrl.command(Command::SetImpedance { stiffness: -5.0, damping: 10.0 }).is_err());
    assert!(rig.ctrl.command(Command::SetImpedance { stiffness: 100.0, damping: f64::NAN }).is_err());
    let mut prev = rig.tool().y;
    let mut worst_step = 0.0_f64;
    rig.run(4.0, |_, arm| {
        let y = arm.config().chain.tool_pose(arm.q()).translation.vector.y;
        worst_step = worst_step.max((y - prev).abs());
        prev = y;
    });
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
    assert_eq!(rig.ctrl.impedance_params().stiffness, [150.0; 3]);
    let after = rig.tool().y - y0;
    println!(
        "impedance K 300 -> 150, F = {f} N: deflection {before:.5} -> {after:.5} m, largest step {worst_step:.2e} m"
    );
    assert!((after / (f / 150.0) - 1.0).abs() < 0.05, "deflection {after} at K = 150");
    // 0.02 m more, reached over many cycles (the gain halves in ~0.17 s = 87 cycles).
    assert!(worst_step < 5e-4, "largest step in one cycle {worst_step} m");
}

/// A live stiffness change takes effect smoothly: no position jump beyond the motion the
/// new equilibrium asks for, spread over many cycles.
#[test]
fn stiffness_changes_smoothly_while_running() {
    let mut sim = lab_sim();
    sim.world.forces[0] = push(Vec3::new(0.0, 0.1, 0.0), 1.0, 60.0);
    let mut rig = Rig::new(sim, ControllerConfig::lab());
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
    rig.run(8.0, |_, _| {});
    let before = rig.tool().y;
    rig.ctrl
        .command(Command::SetAdmittance(AxisParams { inertia: 0.5, stiffness: 1.0, damping_ratio: 1.0 }))
        .unwrap();
    assert!(
        rig.ctrl
            .command(Command::SetAdmittance(AxisParams {
                inertia: 0.5,
                stiffness: f64::NAN,
                damping_ratio: 1.0
            }))
            .is_err()
    );
    let mut prev = before;
    let mut worst_step = 0.0_f64;
    rig.run(12.0, |_, arm| {
        let y = arm.config().chain.tool_pose(arm.q()).translation.vector.y;
        worst_step = worst_step.max((y - prev).abs());
        prev = y;
    });
    let after = rig.tool().y;
    // From 0.1 / 3 to 0.1 / 1 m, and never more than 0.5 mm in one cycle.
    assert!((after - before - (0.1 - 0.1 / 3.0)).abs() < 0.005, "moved {}", after - before);
    assert!(worst_step < 5e-4, "largest step in one cycle {worst_step} m");
}

/// Joint-space admittance: a torque on joint 1 (a push at the tool, perpendicular to the
/// arm) turns it to `tau / K` and holds there.
#[test]
fn joint_admittance_yields_by_tau_over_k() {
    let (k, f) = (3.0, 0.3);
    let mut sim = lab_sim();
    sim.world.forces[0] = push(Vec3::new(0.0, f, 0.0), 1.0, 60.0);
    let mut cfg = ControllerConfig::<2>::lab();
    cfg.joint = AxisParams { inertia: 0.5, stiffness: k, damping_ratio: 1.0 };
    let mut rig = Rig::new(sim, cfg);
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::JointAdmittance, trajectory: None }).unwrap();
    let q0 = rig.sim.borrow().q()[0];
    rig.run(8.0, |_, _| {});
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
    // tau_1 = r F with the tool 0.3 m from the joint-1 axis; it falls a little as the arm turns.
    let dq = rig.sim.borrow().q()[0] - q0;
    let expect = 0.3 * f * libm::cos(dq) / k;
    assert!((dq / expect - 1.0).abs() < 0.05, "joint 1 turned {dq} rad, expected {expect}");
}

/// The 7-joint arm under Cartesian admittance: the tool yields by F / K along the push.
#[test]
fn seven_joint_arm_yields_by_f_over_k() {
    let q0 = [0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2];
    let mut sim = SimConfig::new(models::kraken_7dof());
    sim.initial_q = q0;
    let (k, f) = (50.0, 2.0);
    sim.world.forces[0] = Some(ScriptedForce {
        link: 6,
        point_link: Vec3::new(0.0, 0.0, 0.15),
        force_base: Vec3::new(0.0, f, 0.0),
        start_s: 1.0,
        hold_s: 60.0,
        ramp_s: 0.0,
    });
    let mut cfg = ControllerConfig::<7>::lab();
    cfg.cartesian = AxisParams { inertia: 2.0, stiffness: k, damping_ratio: 1.0 };
    let mut rig = Rig::new(sim, cfg);
    rig.ready();
    let y0 = rig.tool().y;
    rig.ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
    rig.run(6.0, |_, _| {});
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
    let dy = rig.tool().y - y0;
    assert!((dy / (f / k) - 1.0).abs() < 0.05, "tool moved {dy} m, expected {}", f / k);
}

/// A set-point while running moves the arm there along a minimum-jerk path; one outside the
/// joint limits is refused and changes nothing.
#[test]
fn set_point_moves_the_arm_and_bad_ones_are_refused() {
    let mut rig = Rig::new(lab_sim(), ControllerConfig::lab());
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::Position, trajectory: None }).unwrap();
    let target = [0.5, 1.2];
    assert!(rig.ctrl.command(Command::MoveTo { q: [0.5, 9.0], duration_s: 2.0 }).is_err());
    assert!(rig.ctrl.command(Command::MoveTo { q: [f64::NAN, 1.0], duration_s: 2.0 }).is_err());
    rig.ctrl.command(Command::MoveTo { q: target, duration_s: 2.0 }).unwrap();
    rig.run(3.0, |_, _| {});
    let q = *rig.sim.borrow().q();
    assert!((q[0] - target[0]).abs() < 2e-3 && (q[1] - target[1]).abs() < 2e-3, "{q}");
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
}

/// A set-point move's duration follows from the joint's speed and acceleration limits: a
/// long move of the 7-joint arm's shoulder in 3 s (peak 1.56 rad/s against its 1.2 rad/s)
/// is refused with the shortest duration it needs, and that duration runs to the target
/// with the peak speed inside the limit and no fault.
#[test]
fn a_set_point_move_is_as_fast_as_the_joints_allow_and_no_faster() {
    let mut sim = SimConfig::new(models::kraken_7dof());
    sim.initial_q = [0.0, 0.6, 0.0, 1.2, 0.0, -0.5, 0.0];
    let mut rig = Rig::<7>::new(sim, ControllerConfig::lab());
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::Position, trajectory: None }).unwrap();
    let mut target = [0.0, 0.6, 0.0, 1.2, 0.0, -0.5, 0.0];
    target[0] = 2.5;
    let refused = rig.ctrl.command(Command::MoveTo { q: target, duration_s: 3.0 });
    let (joint, min_s) = rig.ctrl.move_duration(&target);
    assert_eq!(joint, 0);
    assert_eq!(refused, Err(kraken_control::CommandError::TooFast { joint: 0, min_duration_s: min_s }));
    // 15/8 d / (0.8 v): the speed binds the shoulder.
    assert!((min_s - 1.875 * 2.5 / (0.8 * 1.2)).abs() < 1e-9, "{min_s}");
    rig.ctrl.command(Command::MoveTo { q: target, duration_s: min_s }).unwrap();
    let mut peak = 0.0_f64;
    rig.run(min_s + 1.0, |s, _| peak = peak.max(s.qd[0].abs()));
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
    assert!((rig.sim.borrow().q()[0] - 2.5).abs() < 0.01, "{}", rig.sim.borrow().q()[0]);
    assert!(peak < 1.2 && peak > 0.7 * 1.2, "peak {peak} rad/s");
}

/// One stop 1 at the peak speed of a set-point move; returns (speed at the trip, time to
/// the stop 0, distance from the trip to the stop 0, the reference's distance v²/2a).
fn stop_1_at_speed<const N: usize>(sim: SimConfig<N>, start: [f64; N], reach: f64) -> (f64, f64, f64, f64) {
    let mut target = start;
    target[0] += reach;
    let mut sim = sim;
    sim.initial_q = start;
    let mut rig = Rig::<N>::new(sim, ControllerConfig::lab());
    rig.ready();
    rig.ctrl.command(Command::Start { mode: Mode::Position, trajectory: None }).unwrap();
    let (_, t_move) = rig.ctrl.move_duration(&target);
    rig.ctrl.command(Command::MoveTo { q: target, duration_s: t_move }).unwrap();
    // A single stall of fifteen periods at the peak speed: an overrun, a stop 1.
    rig.run(t_move / 2.0, |_, _| {});
    rig.stall_us = 30_000;
    let (mut trip, mut end) = (None, None);
    rig.run(6.0, |s, sim| {
        if trip.is_none() && !s.faults.is_empty() {
            trip = Some((s.time_s, sim.q()[0], sim.qd()[0]));
        }
        // Stop 0 sends exactly 0 V.
        if end.is_none() && trip.is_some() && s.volts.iter().all(|v| *v == 0.0) {
            end = Some((s.time_s, sim.q()[0]));
        }
    });
    let ((t0, q0, v0), (t1, q1)) = (trip.expect("tripped"), end.expect("reached stop 0"));
    assert!(rig.ctrl.supervisor().latched().contains(Fault::Overrun));
    let a = ControllerConfig::<N>::lab().stop.decel_rad_s2;
    (v0, t1 - t0, q1 - q0, v0 * v0 / (2.0 * a))
}

/// Stop 1 from the peak speed of a move on both arms: the arm decelerates at the
/// configured rate to rest along its path and then powers off, within the ramp and the
/// rest cycles, travelling the reference's v²/2a to within 10 % (the tracking lag).
#[test]
fn stop_1_decelerates_both_arms_to_rest_then_powers_off() {
    let mut lab = SimConfig::new(models::lab_2dof());
    lab.friction = true;
    let seven = SimConfig::new(models::kraken_7dof());
    let results = [
        ("lab_2dof", stop_1_at_speed(lab, HORIZONTAL, 1.5)),
        ("kraken_7dof", stop_1_at_speed(seven, [0.0, 0.6, 0.0, 1.2, 0.0, -0.5, 0.0], 2.5)),
    ];
    let cfg = kraken_control::StopConfig::DEFAULT;
    for (name, (v, t, d, ideal)) in results {
        println!(
            "{name}: stop 1 at {v:.2} rad/s: stop 0 after {t:.3} s (ramp {:.3} s), {d:.3} rad travelled against {ideal:.3} rad ({:+.1} %)",
            v / cfg.decel_rad_s2,
            100.0 * (d / ideal - 1.0)
        );
        assert!(v > 0.5, "{name}: tripped at speed {v}");
        assert!(t >= v / cfg.decel_rad_s2 && t < v / cfg.decel_rad_s2 + 0.2, "{name}: {t} s");
        assert!((d / ideal - 1.0).abs() < 0.1, "{name}: {d} vs {ideal}");
    }
}

/// Soft limits: joint 1 of the lab arm limited to ±0.15 rad (soft ±0.10) and pushed at the
/// tool harder than its compliance allows (joint admittance 0.2 rad, Cartesian admittance
/// further, impedance 0.13 rad at equilibrium): in every mode the joint stops at the soft
/// limit (a reference clamped, or the impedance's wall), flagged in the sample, and the
/// position-limit fault never trips; a set-point past the soft limit is refused.
#[test]
fn soft_limits_keep_every_mode_inside_the_joint_limits() {
    for (mode, force) in
        [(Mode::JointAdmittance, 2.0), (Mode::CartesianAdmittance, 2.0), (Mode::Impedance, 12.0)]
    {
        let mut sim = lab_sim();
        let l = sim.chain.joints()[0].limits;
        sim.chain.set_limits(0, kraken_dynamics::JointLimits { lower: -0.15, upper: 0.15, ..l }).unwrap();
        sim.world.forces[0] = push(Vec3::new(0.0, force, 0.0), 1.0, 60.0);
        let mut cfg = ControllerConfig::<2>::lab();
        cfg.joint = AxisParams { inertia: 0.5, stiffness: 3.0, damping_ratio: 1.0 };
        let mut rig = Rig::new(sim, cfg);
        rig.ready();
        let (lower, upper) = rig.ctrl.soft_bounds(0);
        assert!((lower + 0.1).abs() < 1e-12 && (upper - 0.1).abs() < 1e-12, "{lower} {upper}");
        rig.ctrl.command(Command::Start { mode, trajectory: None }).unwrap();
        let (mut peak, mut flagged) = (f64::NEG_INFINITY, 0);
        rig.run(6.0, |s, arm| {
            peak = peak.max(arm.q()[0]);
            flagged += usize::from(s.soft_limited & 1 != 0);
            assert!(s.q_cmd[0] <= 0.1 + 1e-12 || mode == Mode::Impedance, "{mode:?}: {}", s.q_cmd[0]);
        });
        assert!(rig.ctrl.supervisor().latched().is_empty(), "{mode:?}: {:?}", rig.ctrl.supervisor().first());
        // A reference stopped at the soft limit at speed overshoots by a few mrad, well
        // inside the 50 mrad margin; at rest the joint sits on the soft limit.
        let rest = rig.sim.borrow().q()[0];
        println!("{mode:?}: peak {peak:.5} rad, at rest {rest:.5} rad");
        assert!(peak < 0.106, "{mode:?}: joint 1 reached {peak} rad (soft limit 0.10)");
        assert!((rest - 0.1).abs() < 1.5e-3, "{mode:?}: joint 1 rests at {rest} rad (soft limit 0.10)");
        assert!(flagged > 1000, "{mode:?}: flagged in {flagged} cycles");
        let q1 = rig.sim.borrow().q()[1];
        assert_eq!(
            rig.ctrl.command(Command::MoveTo { q: [0.12, q1], duration_s: 3.0 }),
            Err(kraken_control::CommandError::SetPoint(0)),
            "inside the hard limit but past the soft one"
        );
    }
}

/// The operator heartbeat (required, 0.2 s, its loss a stop 1): no start without one; its
/// loss while running trips the operator-lost fault and its stop (a stop 1 ending in a
/// stop 0); a clear waits for the operator's return; a stop back to ready ends the watch.
#[test]
fn a_required_heartbeat_gates_the_modes_and_its_loss_stops_the_arm() {
    use kraken_control::safety::Heartbeat;
    let heartbeat = Some(Heartbeat { timeout_s: 0.2, category: StopCategory::Stop1 });
    let mut rig = Rig::new(lab_sim(), ControllerConfig { heartbeat, ..ControllerConfig::lab() });
    rig.ready();
    let start = Command::Start { mode: Mode::Position, trajectory: None };
    assert_eq!(rig.ctrl.command(start), Err(kraken_control::CommandError::NoOperator));
    rig.ctrl.command(Command::Heartbeat).unwrap();
    rig.run(0.25, |_, _| {});
    assert_eq!(rig.ctrl.command(start), Err(kraken_control::CommandError::NoOperator), "a stale heartbeat");
    // An operator beating at 10 Hz: the mode starts and runs.
    let beat = |rig: &mut Rig, seconds: f64| {
        for _ in 0..(seconds / 0.1).round() as usize {
            rig.ctrl.command(Command::Heartbeat).unwrap();
            rig.run(0.1, |_, _| {});
        }
    };
    beat(&mut rig, 0.3);
    rig.ctrl.command(start).unwrap();
    beat(&mut rig, 2.0);
    assert_eq!(rig.ctrl.phase(), Phase::Running(Mode::Position));
    // The operator goes: after the timeout, the fault and its stop 1, then a stop 0.
    let (mut tripped_at, mut silent_from) = (None, None);
    rig.run(3.0, |s, _| {
        // The last heartbeat came 0.1 s before this run's first cycle.
        silent_from.get_or_insert(s.time_s - 0.1);
        if tripped_at.is_none() && s.faults.contains(Fault::OperatorLost) {
            tripped_at = Some(s.time_s);
        }
    });
    let first = rig.ctrl.supervisor().first().unwrap();
    assert_eq!(first.fault, Fault::OperatorLost);
    assert_eq!(rig.ctrl.stop_category(), Some(StopCategory::Stop0), "the stop 1 ended in a stop 0");
    assert!(!rig.sim.borrow().enable_output() && rig.sim.borrow().brakes_engaged());
    let after = tripped_at.expect("tripped") - silent_from.unwrap();
    assert!((after - 0.2).abs() < 0.005, "tripped {after} s after the last heartbeat (timeout 0.2 s)");
    let clear = rig.ctrl.command(Command::ClearFaults);
    assert!(matches!(clear, Err(kraken_control::CommandError::Clear(r)) if r.fault == Fault::OperatorLost));
    beat(&mut rig, 0.3);
    rig.ctrl.command(Command::ClearFaults).unwrap();
    assert_eq!(rig.ctrl.phase(), Phase::Ready);
    // Back in ready the controller holds on its own: no heartbeat needed to stay there.
    rig.run(1.0, |_, _| {});
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
    // And a mode stopped by the operator ends the watch too.
    beat(&mut rig, 0.2);
    rig.ctrl.command(start).unwrap();
    rig.ctrl.command(Command::Stop).unwrap();
    rig.run(1.0, |_, _| {});
    assert!(rig.ctrl.supervisor().latched().is_empty(), "{:?}", rig.ctrl.supervisor().first());
}
