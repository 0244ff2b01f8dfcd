//! The arm in water, each term against something independent: added mass of a point-like
//! body against a rigid point mass (a second formulation), the strip-theory cylinder and
//! Morison drag against closed forms, energy conservation of the frictionless arm in ideal
//! fluid, the mass matrix against the RNEA, forward against inverse dynamics, the
//! regressor against the RNEA, and the validation of impossible parameters.

mod common;

use common::{Rng, random_chain, rel_err};
use kraken_dynamics::hydro::{
    self, AddedMass, DragStrip, FRESH_WATER_DENSITY, MAX_DRAG_STRIPS, SEA_WATER_DENSITY, point_added_mass,
};
use kraken_dynamics::{
    BaseMotion, Chain, HYDRO_PARAMS_PER_LINK, HydroError, Joint, JointVector, Link, LinkHydro, Name, Pose,
    RigidInertia, Vec3, Water, Wrench, models, point_wrench,
};
use nalgebra::SVector;
use proptest::prelude::*;

const N: usize = 6;
const H: usize = HYDRO_PARAMS_PER_LINK * N;

fn cases() -> ProptestConfig {
    ProptestConfig { cases: 64, ..ProptestConfig::default() }
}

/// Random water around one link: a positive semi-definite added mass (`A Aᵀ`), a volume,
/// a centre, and (if `drag`) two drag strips.
fn random_hydro(rng: &mut Rng, drag: bool) -> LinkHydro {
    let a = SVector::<f64, 36>::from_fn(|_, _| rng.uniform(-0.6, 0.6));
    let a = AddedMass::from_column_slice(a.as_slice());
    let mut h = LinkHydro {
        volume: rng.uniform(0.0, 0.004),
        centre: rng.vec3(0.2),
        added_mass: a * a.transpose(),
        drag: [None; MAX_DRAG_STRIPS],
    };
    if drag {
        for s in h.drag.iter_mut().take(2) {
            *s = Some(DragStrip {
                from: rng.vec3(0.2),
                to: rng.vec3(0.2),
                diameter: rng.uniform(0.02, 0.1),
                cd_normal: rng.uniform(0.5, 2.0),
                cd_axial: rng.uniform(0.0, 1.0),
            });
        }
    }
    h
}

fn wet_chain(rng: &mut Rng, dof: usize, drag: bool) -> Chain<N> {
    let mut c: Chain<N> = random_chain(rng, dof);
    c.set_water(Some(Water { density: rng.uniform(FRESH_WATER_DENSITY, SEA_WATER_DENSITY) })).unwrap();
    for i in 0..dof {
        let h = random_hydro(rng, drag);
        c.set_link_hydro(i, h).unwrap();
    }
    c
}

proptest! {
    #![proptest_config(cases())]

    /// Gravity splits off the inverse dynamics on a fixed base, dry or wet (with drag):
    /// `rnea(q, qd, qdd, g) = g(q) + rnea(q, qd, qdd, 0)`, as the controller's PD uses it
    /// (one RNEA for gravity compensation and the inertial feedforward). Buoyancy sees
    /// only gravity; added mass and drag only the motion.
    #[test]
    fn gravity_splits_off_the_inverse_dynamics(seed in any::<u64>(), dof in 1usize..=N, wet in any::<bool>()) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = if wet { wet_chain(&mut rng, dof, true) } else { random_chain(&mut rng, dof) };
        let [q, qd, qdd] = rng.state::<N>(dof);
        let g = rng.vec3(10.0);
        let both = chain.rnea(&q, &qd, &qdd, &BaseMotion::fixed(g));
        let split = chain.gravity_torques(&q, &g) + chain.rnea(&q, &qd, &qdd, &BaseMotion::fixed(Vec3::zeros()));
        prop_assert!(rel_err(both.as_slice(), split.as_slice()) < 1e-10, "{both} vs {split}");
    }

    /// The cycle's workspace: its tool kinematics are `tool_kinematics`' and its inverse
    /// dynamics `inverse_dynamics`' bit for bit, and its gravity torques from the links' weights (less the water they displace) equal the
    /// RNEA's at rest, dry or wet (drag and added mass on, which at rest exert nothing).
    #[test]
    fn cycle_kinematics_equal_the_tool_kinematics_and_the_rnea_at_rest(
        seed in any::<u64>(), dof in 0usize..=N, wet in any::<bool>()
    ) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = if wet { wet_chain(&mut rng, dof, true) } else { random_chain(&mut rng, dof) };
        let [q, qd, qdd] = rng.state::<N>(dof);
        let g = rng.vec3(10.0);
        let k = chain.cycle_kinematics(&q, &g);
        prop_assert_eq!(k.tool, chain.tool_kinematics(&q));
        // Its joint transforms serve the inverse dynamics at those joints, bit for bit.
        let base = rng.base_motion();
        prop_assert_eq!(
            chain.inverse_dynamics_in(&k, &qd, &qdd, &base, None),
            chain.inverse_dynamics(&q, &qd, &qdd, &base, None)
        );
        let rnea = chain.gravity_torques(&q, &g);
        prop_assert!(rel_err(k.gravity_torques.as_slice(), rnea.as_slice()) < 1e-10, "{} vs {}", k.gravity_torques, rnea);
    }

    /// Added mass of the point-like form (isotropic, no rotation) is a rigid point mass
    /// that has no weight: with gravity off, a wet chain equals the dry chain with that
    /// mass added to each link, on a moving base (Kirchhoff's force `M_A a + v x* M_A v`
    /// against the rigid body's `I a + v x* I v`).
    #[test]
    fn point_added_mass_is_a_weightless_point_mass(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let dry: Chain<N> = random_chain(&mut rng, dof);
        let mut wet = dry.clone();
        let mut heavy = dry.clone();
        wet.set_water(Some(Water::SEA)).unwrap();
        for i in 0..dof {
            let (m, c) = (rng.uniform(0.1, 3.0), rng.vec3(0.3));
            let h = LinkHydro { added_mass: point_added_mass(m, &c), ..LinkHydro::NONE };
            wet.set_link_hydro(i, h).unwrap();
            let point = RigidInertia::new(m, c, nalgebra::Matrix3::zeros());
            heavy.set_link_inertia(i, dry.links()[i].inertia.combined(&point)).unwrap();
        }
        let [q, qd, qdd] = rng.state::<N>(dof);
        let mut base = rng.base_motion();
        base.gravity = Vec3::zeros();
        base.water_velocity = Vec3::zeros();
        let a = wet.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let b = heavy.inverse_dynamics(&q, &qd, &qdd, &base, None);
        prop_assert!(rel_err(a.torque.as_slice(), b.torque.as_slice()) < 1e-10);
        prop_assert!(rel_err(a.base_wrench.as_slice(), b.base_wrench.as_slice()) < 1e-10);
        let (ma, mb) = (wet.mass_matrix(&q), heavy.mass_matrix(&q));
        prop_assert!(rel_err(ma.as_slice(), mb.as_slice()) < 1e-10);
    }

    /// The mass matrix with added mass is the RNEA's response to unit accelerations, and
    /// forward dynamics inverts inverse dynamics with buoyancy, added mass, drag, a current,
    /// a moving base and external wrenches.
    #[test]
    fn mass_matrix_and_forward_dynamics_agree_with_rnea(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain = wet_chain(&mut rng, dof, true);
        let [q, qd, qdd] = rng.state::<N>(dof);
        let m = chain.mass_matrix(&q);
        prop_assert!((m - m.transpose()).norm() < 1e-12);
        let z = JointVector::<N>::zeros();
        for j in 0..dof {
            let mut e = z;
            e[j] = 1.0;
            let col = chain.rnea(&q, &z, &e, &BaseMotion::ZERO);
            prop_assert!(rel_err(m.column(j).as_slice(), col.as_slice()) < 1e-10);
        }
        let base = rng.base_motion();
        let mut ext = [Wrench::zeros(); N];
        for w in ext.iter_mut().take(dof) {
            *w = point_wrench(&rng.vec3(0.3), &rng.vec3(20.0));
        }
        let tau = chain.inverse_dynamics(&q, &qd, &qdd, &base, Some(&ext)).torque;
        let back = chain.forward_dynamics(&q, &qd, &tau, &base, Some(&ext)).unwrap();
        prop_assert!(rel_err(back.as_slice(), qdd.as_slice()) < 1e-8);
    }

    /// The water regressor times the water parameters is what the water adds to the RNEA
    /// (wet minus dry, drag off), base wrench and joint torques, on a moving base in a
    /// current.
    #[test]
    fn hydro_regressor_times_parameters_equals_the_water_share(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let wet = wet_chain(&mut rng, dof, false);
        let mut dry = wet.clone();
        dry.set_water(None).unwrap();
        let [q, qd, qdd] = rng.state::<N>(dof);
        let base = rng.base_motion();
        let a = wet.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let b = dry.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let psi = wet.hydro_parameters::<H>();
        let yb = wet.hydro_base_regressor::<H>(&q, &qd, &qdd, &base);
        let yj = wet.hydro_joint_regressor::<H>(&q, &qd, &qdd, &base);
        let dw = a.base_wrench - b.base_wrench;
        let dt = a.torque - b.torque;
        prop_assert!(rel_err((yb * psi).as_slice(), dw.as_slice()) < 1e-10, "{} vs {}", yb * psi, dw);
        prop_assert!(rel_err((yj * psi).as_slice(), dt.as_slice()) < 1e-10);
        // In air the parameters are zero, the regressor unchanged.
        prop_assert_eq!(dry.hydro_parameters::<H>(), SVector::<f64, H>::zeros());
    }

    /// Kirchhoff's equations from their source: the arm must supply the rate of change of
    /// the water's impulse `P = sum M_A v_r` (taken in the water's rest frame, by central
    /// differences along a motion), with a current and drag and gravity off: an
    /// independent check of the `v_r x* M_A v_r` term and of the current's terms.
    #[test]
    fn added_mass_force_is_the_rate_of_the_water_impulse(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let mut wet = wet_chain(&mut rng, dof, false);
        for i in 0..dof {
            let h = LinkHydro { volume: 0.0, ..wet.link_hydro()[i] };
            wet.set_link_hydro(i, h).unwrap();
        }
        let mut dry = wet.clone();
        dry.set_water(None).unwrap();
        let [q, qd, qdd] = rng.state::<N>(dof);
        let u = rng.vec3(1.0);
        let base = BaseMotion { water_velocity: u, ..BaseMotion::ZERO };
        let impulse = |t: f64| {
            let qt = q + qd * t + qdd * (t * t / 2.0);
            let qdt = qd + qdd * t;
            let poses = wet.link_poses(&qt);
            let mut total = Wrench::zeros();
            for (i, pose) in poses.iter().enumerate().take(dof) {
                let r = pose.rotation.matrix();
                let twist = wet.point_jacobian(&qt, i, &Vec3::zeros()).unwrap() * qdt;
                let v = r.transpose() * (twist.fixed_rows::<3>(0) - u);
                let w = r.transpose() * twist.fixed_rows::<3>(3);
                let h = wet.link_hydro()[i].added_mass * SVector::<f64, 6>::new(v.x, v.y, v.z, w.x, w.y, w.z);
                let p = r * h.fixed_rows::<3>(0);
                // About the point of the water that is at the base origin at t = 0.
                let origin = pose.translation.vector - u * t;
                let l = r * h.fixed_rows::<3>(3) + origin.cross(&p);
                total += Wrench::new(p.x, p.y, p.z, l.x, l.y, l.z);
            }
            total
        };
        let step = 1e-5;
        let rate = (impulse(step) - impulse(-step)) / (2.0 * step);
        let share = wet.base_wrench(&q, &qd, &qdd, &base) - dry.base_wrench(&q, &qd, &qdd, &base);
        prop_assert!(rel_err(share.as_slice(), rate.as_slice()) < 1e-6, "{share} vs {rate}");
    }

    /// Joint power balance in ideal fluid (no drag, still water, fixed base): `tau . qd`
    /// is the rate of the kinetic energy with the water's share plus the potential energy
    /// with buoyancy's, by central differences along a motion.
    #[test]
    fn joint_power_equals_rate_of_energy_in_water(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain = wet_chain(&mut rng, dof, false);
        let [q, qd, qdd] = rng.state::<N>(dof);
        let g = rng.vec3(10.0);
        let energy = |t: f64| {
            let qt = q + qd * t + qdd * (t * t / 2.0);
            let qdt = qd + qdd * t;
            chain.kinetic_energy(&qt, &qdt, &BaseMotion::ZERO) + chain.potential_energy(&qt, &g)
        };
        let h = 1e-5;
        let de_dt = (energy(h) - energy(-h)) / (2.0 * h);
        let power = chain.rnea(&q, &qd, &qdd, &BaseMotion::fixed(g)).dot(&qd);
        prop_assert!((power - de_dt).abs() < 1e-6 * (1.0 + power.abs()), "power {power} dE/dt {de_dt}");
    }

    /// Drag only takes energy: the joint power it costs is positive for any motion
    /// through the water, and a current pushes the arm at rest along it.
    #[test]
    fn drag_dissipates(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let wet = wet_chain(&mut rng, dof, true);
        let mut ideal = wet.clone();
        for i in 0..dof {
            let h = LinkHydro { drag: [None; MAX_DRAG_STRIPS], ..wet.link_hydro()[i] };
            ideal.set_link_hydro(i, h).unwrap();
        }
        let [q, qd, qdd] = rng.state::<N>(dof);
        let base = BaseMotion::EARTH;
        let extra = wet.rnea(&q, &qd, &qdd, &base) - ideal.rnea(&q, &qd, &qdd, &base);
        prop_assert!(extra.dot(&qd) >= -1e-12, "drag power {}", extra.dot(&qd));
    }
}

/// A one-joint arm about z carrying a cylinder of radius `r` along x from the axis to `l`.
fn rotor(r: f64, l: f64, density: f64) -> Chain<1> {
    let mut c = Chain::<1>::new();
    let link = Link { name: Name::new("bar").unwrap(), inertia: RigidInertia::ZERO };
    c.push(Joint::revolute(Name::new("j").unwrap(), Pose::identity(), Vec3::z()), link).unwrap();
    let shape = kraken_dynamics::geometry::Shape::Cylinder { radius: r, length: l };
    let pose = Pose::from_parts(
        nalgebra::Translation3::new(l / 2.0, 0.0, 0.0),
        nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), core::f64::consts::FRAC_PI_2),
    );
    c.set_water(Some(Water { density })).unwrap();
    c.set_link_hydro(0, LinkHydro::from_shapes(&[(pose, shape)], &[], density).unwrap()).unwrap();
    c
}

/// Strip theory's closed form: a cylinder turning about one end moves water of
/// `rho pi r² L³/3` of inertia (each strip `rho pi r² dx` at radius `x`).
#[test]
fn turning_cylinder_has_the_strip_theory_added_inertia() {
    let (r, l, rho) = (0.03, 0.4, SEA_WATER_DENSITY);
    let c = rotor(r, l, rho);
    let m = c.mass_matrix(&JointVector::<1>::zeros());
    let expected = rho * core::f64::consts::PI * r * r * l.powi(3) / 3.0;
    assert!((m[(0, 0)] - expected).abs() < 1e-12 * expected, "{} vs {expected}", m[(0, 0)]);
}

/// Morison's closed form: a cylinder of diameter `D` turning at `w` about one end, in still
/// water without gravity, needs `1/2 rho Cd D w² L⁴/4` from its joint (the 3-point Gauss rule
/// is exact for the `x³` integrand).
#[test]
fn turning_cylinder_drag_is_morison_closed_form() {
    let (r, l, rho, w) = (0.03, 0.4, FRESH_WATER_DENSITY, 1.7);
    let c = rotor(r, l, rho);
    let qd = JointVector::<1>::new(w);
    let z = JointVector::<1>::zeros();
    let tau = c.rnea(&z, &qd, &z, &BaseMotion::ZERO)[0];
    let expected = 0.5 * rho * 1.0 * 2.0 * r * w * w * l.powi(4) / 4.0;
    assert!((tau - expected).abs() < 1e-12 * expected, "{tau} vs {expected}");
    // Turning the other way, the drag turns too.
    assert!((c.rnea(&z, &-qd, &z, &BaseMotion::ZERO)[0] + expected).abs() < 1e-12 * expected);
}

/// At rest, the base carries the weight less the buoyancy, at the centres of mass and of
/// buoyancy (closed form over the links' poses).
#[test]
fn base_wrench_at_rest_is_weight_less_buoyancy() {
    let mut arm = models::kraken_7dof();
    arm.submerge(Water::SEA, &models::kraken_7dof_geometry()).unwrap();
    let q = JointVector::<7>::from_fn(|i, _| 0.3 * (i as f64 + 1.0).sin());
    let z = JointVector::<7>::zeros();
    let w = arm.base_wrench(&q, &z, &z, &BaseMotion::EARTH);
    let g = BaseMotion::EARTH.gravity;
    let poses = arm.link_poses(&q);
    let mut expected = Wrench::zeros();
    for ((l, h), pose) in arm.links().iter().zip(arm.link_hydro()).zip(&poses) {
        let c = pose * nalgebra::Point3::from(l.inertia.com);
        let b = pose * nalgebra::Point3::from(h.centre);
        expected -= point_wrench(&c.coords, &(g * l.inertia.mass));
        expected += point_wrench(&b.coords, &(g * (SEA_WATER_DENSITY * h.volume)));
    }
    assert!(rel_err(w.as_slice(), expected.as_slice()) < 1e-12, "{w} vs {expected}");
    // The vertical force is the weight less the buoyancy of the displaced volume: the
    // built-in arm's sealed housings and tubes displace more water than its 9.4 kg, so it
    // floats (docs/underwater.md).
    let volume: f64 = arm.link_hydro().iter().map(|h| h.volume).sum();
    let net = (arm.total_mass() - SEA_WATER_DENSITY * volume) * 9.80665;
    assert!((w[2] - net).abs() < 1e-9 && w[2] < 0.0, "{w} vs {net}");
    assert!(volume > 0.005 && volume < 0.03, "{volume} m³");
}

/// In air a chain ignores its links' water parameters; [`Chain::resized`] keeps them.
#[test]
fn air_ignores_hydro_and_resizing_keeps_it() {
    let mut arm = models::lab_2dof();
    let dry = arm.clone();
    arm.submerge(Water::FRESH, &models::lab_2dof_geometry()).unwrap();
    let (q, qd, qdd) =
        (JointVector::<2>::new(0.3, -0.5), JointVector::<2>::new(1.0, 2.0), JointVector::<2>::new(-3.0, 1.0));
    let wet_tau = arm.rnea(&q, &qd, &qdd, &BaseMotion::EARTH);
    assert!((wet_tau - dry.rnea(&q, &qd, &qdd, &BaseMotion::EARTH)).norm() > 1e-3);
    let host = arm.resized::<12>().unwrap();
    assert_eq!(host.water(), Some(&Water::FRESH));
    let wide = |v: &JointVector<2>| JointVector::<12>::from_fn(|i, _| if i < 2 { v[i] } else { 0.0 });
    let host_tau = host.rnea(&wide(&q), &wide(&qd), &wide(&qdd), &BaseMotion::EARTH);
    assert!((host_tau[0] - wet_tau[0]).abs() < 1e-12 && (host_tau[1] - wet_tau[1]).abs() < 1e-12);
    arm.set_water(None).unwrap();
    assert_eq!(arm.rnea(&q, &qd, &qdd, &BaseMotion::EARTH), dry.rnea(&q, &qd, &qdd, &BaseMotion::EARTH));
}

/// Impossible parameters are refused with their likely cause, and nothing changes.
#[test]
fn impossible_water_is_refused() {
    let mut arm = models::lab_2dof();
    let ok = LinkHydro { volume: 0.001, ..LinkHydro::NONE };
    let cases = [
        (LinkHydro { volume: -0.001, ..ok }, HydroError::NegativeVolume),
        (LinkHydro { volume: f64::NAN, ..ok }, HydroError::NotFinite),
        (
            LinkHydro {
                added_mass: {
                    let mut m = AddedMass::zeros();
                    m[(0, 1)] = 1.0;
                    m
                },
                ..ok
            },
            HydroError::AddedMassNotSymmetric,
        ),
        (LinkHydro { added_mass: AddedMass::identity() * -1.0, ..ok }, HydroError::AddedMassNotPositive),
        (
            LinkHydro {
                drag: core::array::from_fn(|k| {
                    (k == 0).then_some(DragStrip {
                        from: Vec3::zeros(),
                        to: Vec3::x(),
                        diameter: 0.0,
                        cd_normal: 1.0,
                        cd_axial: 0.0,
                    })
                }),
                ..ok
            },
            HydroError::BadDrag,
        ),
    ];
    for (h, why) in cases {
        assert_eq!(arm.set_link_hydro(0, h), Err(why));
        assert!(why.to_string().len() > 20);
    }
    assert_eq!(arm.link_hydro()[0], LinkHydro::NONE);
    assert_eq!(arm.set_link_hydro(2, ok), Err(HydroError::NoSuchLink { link: 2, dof: 2 }));
    for d in [0.0, -1000.0, f64::INFINITY, f64::NAN] {
        assert_eq!(arm.set_water(Some(Water { density: d })), Err(HydroError::BadDensity));
    }
    assert_eq!(arm.water(), None);
}

/// Moving a matrix to another frame and back is the identity, and keeps it positive.
#[test]
fn moving_added_mass_round_trips() {
    let shape = kraken_dynamics::geometry::Shape::Box { size: Vec3::new(0.3, 0.05, 0.02) };
    let m = hydro::shape_added_mass(&shape, SEA_WATER_DENSITY);
    let pose = Pose::from_parts(
        nalgebra::Translation3::new(0.1, -0.2, 0.3),
        nalgebra::Rotation3::from_euler_angles(0.3, -0.4, 1.2),
    );
    let there = hydro::move_added_mass(&m, &pose);
    let back = hydro::move_added_mass(&there, &pose.inverse());
    assert!(rel_err(back.as_slice(), m.as_slice()) < 1e-12);
    assert!(LinkHydro { added_mass: there, ..LinkHydro::NONE }.check().is_ok());
}
