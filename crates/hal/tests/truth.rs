//! The simulated arm's own truth against closed forms and conservation: drawn arms are
//! physical and within their ranges, reproducible per seed and term; the amplifier gain,
//! the sensor's mounting, the ripple, the Stribeck rise and the cable each do
//! what their formula says; and the nominal truth is today's arm, bit for bit.

use approx::assert_relative_eq;
use core::cell::RefCell;
use kraken_dynamics::{Chain, JointVector, Vec3, models, wrench_to_frame};
use kraken_hal::sim::{JointEffects, SimArm, SimConfig, Truth, TruthRanges, TruthTerms};
use kraken_hal::{Encoders, ForceTorqueSensor, MotorDrives};

fn drawn<const N: usize>(chain: &Chain<N>, seed: u64, terms: TruthTerms) -> Truth<N> {
    Truth::draw(chain, seed, terms, &TruthRanges::DEFAULT)
}

/// The smallest eigenvalue of a link's second-moment matrix `tr(I)/2 - I` over its mass:
/// non-negative exactly when the inertia is physical (the triangle inequalities).
fn second_moment_margin(i: &kraken_dynamics::RigidInertia) -> f64 {
    let sigma = kraken_dynamics::Mat3::identity() * (i.inertia_com.trace() / 2.0) - i.inertia_com;
    sigma.symmetric_eigenvalues().min() / i.mass
}

#[test]
fn drawn_arms_are_physical_within_their_ranges_and_differ_from_the_model() {
    let r = TruthRanges::DEFAULT;
    let chain = models::kraken_7dof();
    let (mut largest_mass, mut largest_com) = (0.0_f64, 0.0_f64);
    for seed in 0..200 {
        let t = drawn(&chain, seed, TruthTerms::ALL);
        for (link, truth) in chain.links().iter().zip(&t.links) {
            let model = link.inertia;
            let dm = truth.mass / model.mass - 1.0;
            assert!(dm.abs() <= r.mass + 1e-12, "seed {seed}: mass off by {dm}");
            largest_mass = largest_mass.max(dm.abs());
            let gyration = (model.inertia_com.trace() / (2.0 * model.mass)).sqrt();
            let shift = (truth.com - model.com).amax() / gyration;
            assert!(shift <= r.com + 1e-12, "seed {seed}: centre of mass off by {shift} gyration radii");
            largest_com = largest_com.max(shift);
            assert!(truth.mass > 0.0 && second_moment_margin(truth) >= -1e-12, "seed {seed}: not physical");
            // Each axis's second moment within its range, times the mass's.
            let s = |i: &kraken_dynamics::RigidInertia, k: usize| {
                i.inertia_com.trace() / 2.0 - i.inertia_com[(k, k)]
            };
            for k in 0..3 {
                let ratio = s(truth, k) / (s(&model, k) * truth.mass / model.mass);
                assert!(
                    (ratio - 1.0).abs() <= r.inertia + 1e-9,
                    "seed {seed}: axis {k} moment ratio {ratio}"
                );
            }
        }
        for (g, o) in t.amplifier_gain.iter().zip(&t.joint_offset) {
            assert!((g - 1.0).abs() <= r.amplifier_gain && o.abs() <= r.joint_offset_rad);
        }
        let angle = t.mounting.rotation.angle();
        assert!(angle > 0.0 && angle <= 3.0_f64.sqrt() * r.mounting_rad + 1e-12);
        assert!(t.mounting.translation.vector.amax() <= r.mounting_m);
    }
    // The draws use their ranges, not a corner of them.
    assert!(largest_mass > 0.9 * r.mass && largest_com > 0.9 * r.com, "{largest_mass} {largest_com}");
    // Thin links too: a rod whose inertia is nearly degenerate stays physical.
    let mut rod = models::lab_2dof();
    let thin = kraken_dynamics::RigidInertia::solid_cylinder(1.0, 1e-4, 0.3, 0, Vec3::new(-0.15, 0.0, 0.0));
    rod.set_link_inertia(1, thin).unwrap();
    for seed in 0..200 {
        let t = drawn(&rod, seed, TruthTerms::ALL);
        assert!(second_moment_margin(&t.links[1]) >= -1e-12, "seed {seed}");
    }
}

#[test]
fn a_seed_gives_one_arm_and_a_term_draws_alike_whatever_else_is_on() {
    let chain = models::kraken_7dof();
    assert_eq!(drawn(&chain, 7, TruthTerms::ALL), drawn(&chain, 7, TruthTerms::ALL));
    assert_ne!(drawn(&chain, 7, TruthTerms::ALL).links, drawn(&chain, 8, TruthTerms::ALL).links);
    let only = |name: &str| TruthTerms::NONE.with(name).unwrap();
    let all = drawn(&chain, 7, TruthTerms::ALL);
    assert_eq!(drawn(&chain, 7, only("inertia")).links, all.links);
    assert_eq!(drawn(&chain, 7, only("joint_offsets")).joint_offset, all.joint_offset);
    assert_eq!(drawn(&chain, 7, only("amplifier_gains")).amplifier_gain, all.amplifier_gain);
    assert_eq!(drawn(&chain, 7, only("friction")).effects, all.effects);
    // Off terms are the model's.
    let t = drawn(&chain, 7, only("mounting"));
    assert_eq!(t.links, Truth::nominal(&chain).links);
    assert_eq!((t.amplifier_gain, t.joint_offset, t.cable), ([1.0; 7], [0.0; 7], None));
    let e = TruthTerms::NONE.with("cables").unwrap_err().to_string();
    assert_eq!(
        e,
        "unknown truth term (known: inertia, joint_offsets, mounting, amplifier_gains, friction, cable)"
    );
    for name in TruthTerms::NAMES {
        assert_eq!(only(name).get(name), Some(true));
        assert_eq!(TruthTerms::ALL.get(name), Some(true));
    }
}

/// A simulator of `chain` with its truth applied, noise-free.
fn sim<const N: usize>(
    chain: Chain<N>,
    truth: &Truth<N>,
    tweak: impl FnOnce(&mut SimConfig<N>),
) -> SimArm<N> {
    let mut cfg = SimConfig::new(chain);
    cfg.sensor.noise_std = [0.0; 6];
    tweak(&mut cfg);
    truth.apply(&mut cfg).unwrap();
    SimArm::new(cfg)
}

#[test]
fn the_nominal_truth_is_todays_arm_bit_for_bit() {
    let chain = models::lab_2dof();
    let run = |truth: Option<&Truth<2>>| {
        let mut cfg = SimConfig::new(chain.clone());
        cfg.initial_q = [0.2, 0.4];
        if let Some(t) = truth {
            t.apply(&mut cfg).unwrap();
        }
        let cell = RefCell::new(SimArm::new(cfg));
        let (mut s, mut e, mut d) = SimArm::handles(&cell);
        d.enable().unwrap();
        let mut out = Vec::new();
        for k in 0..200 {
            d.command_volts(&[0.5 * (k as f64 * 0.05).sin(), -0.3]).unwrap();
            cell.borrow_mut().advance(0.002);
            out.push((s.read_wrench().unwrap().wrench_sensor, e.read_counts().unwrap()));
        }
        out
    };
    assert_eq!(run(None), run(Some(&Truth::nominal(&chain))));
    // And a truth with every term is another arm.
    assert_ne!(run(None), run(Some(&drawn(&chain, 3, TruthTerms::ALL))));
}

#[test]
fn an_amplifier_gain_scales_the_torque_the_joint_gets() {
    let chain = models::lab_2dof();
    let mut t = Truth::nominal(&chain);
    t.terms = TruthTerms::NONE.with("amplifier_gains").unwrap();
    t.amplifier_gain = [1.08, 0.93];
    let cell = RefCell::new(sim(chain.clone(), &t, |c| c.brakes = false));
    let (_, _, mut d) = SimArm::handles(&cell);
    d.enable().unwrap();
    d.command_volts(&[1.0, -2.0]).unwrap();
    cell.borrow_mut().advance(0.004); // ten current-loop time constants
    let model = kraken_hal::DriveModel::SC610_FHA8C;
    let tau = *cell.borrow().motor_torque();
    assert_relative_eq!(tau[0], 1.08 * model.torque_for_volts(1.0), max_relative = 1e-3);
    assert_relative_eq!(tau[1], 0.93 * model.torque_for_volts(-2.0), max_relative = 1e-3);
}

#[test]
fn a_mounting_error_turns_and_moves_the_reading_as_the_pose_says() {
    let chain = models::lab_2dof();
    let mut t = drawn(&chain, 11, TruthTerms::NONE.with("mounting").unwrap());
    t.mounting = kraken_dynamics::Pose::from_parts(
        nalgebra::Translation3::new(0.002, -0.003, 0.001),
        nalgebra::Rotation3::from_euler_angles(0.02, -0.01, 0.015),
    );
    let read = |truth: &Truth<2>| {
        let cell = RefCell::new(sim(chain.clone(), truth, |c| c.initial_q = [0.3, 0.9]));
        let (mut s, _, _) = SimArm::handles(&cell);
        cell.borrow_mut().advance(0.05);
        let w = s.read_wrench().unwrap().wrench_sensor;
        let bias = cell.borrow().config().sensor.bias;
        let load: [f64; 6] = core::array::from_fn(|k| w[k] - bias[k]);
        (load, *cell.borrow().true_base_wrench())
    };
    let (load, base) = read(&t);
    // The load the base takes, seen in the true sensor frame.
    let expected = wrench_to_frame(&(-base), &t.mounting);
    for k in 0..6 {
        assert_relative_eq!(load[k], expected[k], epsilon = 1e-6);
    }
    let (nominal, _) = read(&Truth::nominal(&chain));
    assert!((load[0] - nominal[0]).abs() > 0.1, "a 20 mrad tilt moves the weight into x");
}

#[test]
fn the_ripple_is_conservative_and_the_stribeck_rise_fades_with_speed() {
    let e = JointEffects {
        stribeck_rise_nm: 0.4,
        stribeck_velocity_rad_s: 0.05,
        cogging_nm: 0.1,
        cogging_cycles_per_rev: 200.0,
        cogging_phase_rad: 0.7,
    };
    // Stribeck: the full rise near rest (past the smoothing), e^-1 of it at v_s, none fast.
    assert_relative_eq!(e.stribeck(0.002, 1e-4), 0.4 * (-0.0016_f64).exp(), max_relative = 1e-6);
    assert_relative_eq!(e.stribeck(0.05, 1e-4), 0.4 * (-1.0_f64).exp(), max_relative = 1e-9);
    assert!(e.stribeck(1.0, 1e-4) < 1e-100 && e.stribeck(-0.05, 1e-4) < 0.0);
    // Ripple: the slope of its energy (a central difference), zero mean over a cycle.
    for q in [-1.0, 0.0, 0.3, 2.0] {
        let h = 1e-7;
        let slope = (e.ripple_energy(q + h) - e.ripple_energy(q - h)) / (2.0 * h);
        assert_relative_eq!(slope, e.ripple(q), epsilon = 1e-6);
    }
    let period = core::f64::consts::TAU / 200.0;
    let mean: f64 = (0..1000).map(|k| e.ripple(0.3 + period * k as f64 / 1000.0)).sum::<f64>() / 1000.0;
    assert!(mean.abs() < 1e-12, "{mean}");

    // In the plant: a frictionless, unbraked arm with ripple on every joint conserves its
    // energy with the ripple's potential.
    let chain = models::lab_2dof();
    let mut t = Truth::nominal(&chain);
    t.terms = TruthTerms::NONE.with("friction").unwrap();
    t.effects = [JointEffects { cogging_cycles_per_rev: 20.0, cogging_nm: 0.5, ..e }; 2];
    let mut arm = sim(chain, &t, |c| {
        c.friction = false;
        c.brakes = false;
    });
    arm.set_state(&JointVector::<2>::new(0.3, 1.2), &JointVector::<2>::new(1.0, -2.0));
    let e0 = arm.mechanical_energy();
    let mut worst = 0.0_f64;
    for _ in 0..50 {
        arm.advance(0.1);
        worst = worst.max((arm.mechanical_energy() - e0).abs());
    }
    assert!(worst / e0.abs() < 1e-7, "energy drift {worst} of {e0}");
}

#[test]
fn the_cable_pulls_once_the_arm_turns_away_from_its_start() {
    let chain = models::lab_2dof();
    let t = drawn(&chain, 1, TruthTerms::NONE.with("cable").unwrap());
    let cable = t.cable.expect("the cable term adds one");
    let cfg_at = |q1: f64| {
        let arm = sim(chain.clone(), &t, |c| {
            c.initial_q = [q1, 0.0];
            c.motors.iter_mut().for_each(|m| m.rotor_inertia = 1e9);
        });
        (arm.external_force(), arm)
    };
    let (f0, arm) = cfg_at(0.0);
    // At the start the cable only holds its preload.
    assert_relative_eq!(f0.norm(), cable.preload_n, epsilon = 1e-9);
    let (f1, _) = cfg_at(1.2);
    // Turned away, it stretches: preload plus stiffness times the stretch, along the cable.
    let poses = arm.config().chain.link_poses(&JointVector::<2>::new(1.2, 0.0));
    let tie = (poses[0] * nalgebra::Point3::from(cable.point_link)).coords;
    let d = cable.anchor_base - tie;
    let tension = cable.preload_n + cable.stiffness * (d.norm() - cable.rest_length_m);
    assert!(d.norm() > cable.rest_length_m + 0.01);
    assert_relative_eq!(f1, d.normalize() * tension, epsilon = 1e-9);
}
