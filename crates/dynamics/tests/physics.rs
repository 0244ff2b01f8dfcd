//! Physics cross-checks that cannot pass by accident: each algorithm against a second,
//! independent formulation (regressors, energy, momentum, Jacobians by finite
//! differences, the Lagrangian mass matrix, virtual joints for a moving base, and the
//! thesis' closed form).

mod common;

use approx::assert_relative_eq;
use common::{Rng, random_chain, rel_err, vee};
use kraken_dynamics::{
    BaseMotion, Chain, HostChain, Joint, JointVector, Link, Name, Pose, RigidInertia, Vec3, Wrench, models,
    point_wrench,
};
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;

const N: usize = 6;
const P: usize = 10 * N;

fn cases() -> ProptestConfig {
    ProptestConfig { cases: 96, ..ProptestConfig::default() }
}

proptest! {
    #![proptest_config(cases())]

    /// Thesis eq. 2.17 and 2.22: `Y phi` equals the RNEA torques and base wrench, with a
    /// moving base, on random chains (skewed axes, offset frames, prismatic joints).
    #[test]
    fn regressors_times_parameters_equal_rnea(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = random_chain(&mut rng, dof);
        let [q, qd, qdd] = rng.state::<N>(dof);
        let base = rng.base_motion();
        let id = chain.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let phi = chain.parameters::<P>();
        let y = chain.joint_regressor::<P>(&q, &qd, &qdd, &base);
        let yb = chain.base_regressor::<P>(&q, &qd, &qdd, &base);
        prop_assert!(rel_err((y * phi).as_slice(), id.torque.as_slice()) < 1e-10);
        prop_assert!(rel_err((yb * phi).as_slice(), id.base_wrench.as_slice()) < 1e-10);

        // Combined model with friction (eq. 2.23, 2.25).
        let yc = chain.combined_regressor::<{ 6 + N }, { 12 * N }>(&q, &qd, &qdd, &base);
        let pc = chain.parameters_with_friction::<{ 12 * N }>();
        let pred = yc * pc;
        let motor = id.torque + chain.friction_torques(&qd);
        prop_assert!(rel_err(&pred.as_slice()[..6], id.base_wrench.as_slice()) < 1e-10);
        prop_assert!(rel_err(&pred.as_slice()[6..], motor.as_slice()) < 1e-10);
    }

    /// Joint power balance: with a fixed base and no friction, `tau . qd = dE/dt`, the
    /// derivative of kinetic plus potential energy taken by central differences along
    /// the motion `q(t) = q + qd t + qdd t²/2`.
    #[test]
    fn joint_power_equals_rate_of_energy(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = random_chain(&mut rng, dof);
        let [q, qd, qdd] = rng.state::<N>(dof);
        let g = rng.vec3(10.0);
        let base = BaseMotion::fixed(g);
        let energy = |t: f64| {
            let qt = q + qd * t + qdd * (t * t / 2.0);
            let qdt = qd + qdd * t;
            chain.kinetic_energy(&qt, &qdt, &BaseMotion::ZERO) + chain.potential_energy(&qt, &g)
        };
        let h = 1e-5;
        let de_dt = (energy(h) - energy(-h)) / (2.0 * h);
        let power = chain.rnea(&q, &qd, &qdd, &base).dot(&qd);
        prop_assert!((power - de_dt).abs() < 1e-6 * (1.0 + power.abs()), "power {power} dE/dt {de_dt}");
    }

    /// Newton-Euler for the whole arm: the base wrench equals the rate of change of the
    /// arm's spatial momentum about the base origin minus the gravity wrench,
    /// `W_b = dh/dt - sum [m_i g; c_i x m_i g]`, by central differences.
    #[test]
    fn base_wrench_equals_momentum_rate_minus_gravity(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = random_chain(&mut rng, dof);
        let [q, qd, qdd] = rng.state::<N>(dof);
        let g = rng.vec3(10.0);
        let momentum = |t: f64| chain.momentum(&(q + qd * t + qdd * (t * t / 2.0)), &(qd + qdd * t));
        let h = 1e-5;
        let dh_dt = (momentum(h) - momentum(-h)) / (2.0 * h);
        let poses = chain.link_poses(&q);
        let mut gravity = Wrench::zeros();
        for (l, pose) in chain.links().iter().zip(&poses) {
            let c = (pose * nalgebra::Point3::from(l.inertia.com)).coords;
            gravity += point_wrench(&c, &(g * l.inertia.mass));
        }
        let w = chain.base_wrench(&q, &qd, &qdd, &BaseMotion::fixed(g));
        prop_assert!(rel_err(w.as_slice(), (dh_dt - gravity).as_slice()) < 1e-6, "{w} vs {}", dh_dt - gravity);
    }

    /// Geometric Jacobian of a point on any link against finite differences of forward
    /// kinematics: linear rows from the point's displacement, angular rows from `dR Rᵀ`.
    #[test]
    fn jacobians_match_finite_differences(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = random_chain(&mut rng, dof);
        let q = rng.joints::<N>(dof, 3.0);
        let link = (rng.next_u64() as usize) % dof;
        let point = rng.vec3(0.5);
        let jac = chain.point_jacobian(&q, link, &point).unwrap();
        let h = 1e-6;
        for j in 0..N {
            let mut dq = JointVector::<N>::zeros();
            dq[j] = h;
            let plus = chain.link_poses(&(q + dq))[link];
            let minus = chain.link_poses(&(q - dq))[link];
            let p = |pose: &Pose| (pose * nalgebra::Point3::from(point)).coords;
            let v = (p(&plus) - p(&minus)) / (2.0 * h);
            let r = chain.link_poses(&q)[link].rotation;
            let w = vee(&((plus.rotation.matrix() - minus.rotation.matrix()) / (2.0 * h) * r.matrix().transpose()));
            let col = jac.column(j);
            prop_assert!((col.fixed_rows::<3>(0) - v).norm() < 1e-6, "joint {j}: {} vs {v}", col.fixed_rows::<3>(0));
            prop_assert!((col.fixed_rows::<3>(3) - w).norm() < 1e-6, "joint {j}: {} vs {w}", col.fixed_rows::<3>(3));
        }
        // The tool Jacobian is the point Jacobian of the tool origin on the last link.
        let tool = chain.tool_jacobian(&q);
        let last = chain.point_jacobian(&q, dof - 1, &chain.tool().translation.vector).unwrap();
        prop_assert!((tool - last).norm() < 1e-12);
        // One pass for both (the controller's per-cycle workspace): the pose of the link
        // poses times the tool offset, and the same Jacobian.
        let both = chain.tool_kinematics(&q);
        let pose = chain.link_poses(&q)[dof - 1] * chain.tool();
        prop_assert!((both.pose.to_homogeneous() - pose.to_homogeneous()).norm() < 1e-12);
        prop_assert!((both.jacobian - last).norm() < 1e-12);
        prop_assert!((both.linear_jacobian() - last.fixed_rows::<3>(0)).norm() < 1e-12);
        prop_assert!((both.angular_jacobian() - last.fixed_rows::<3>(3)).norm() < 1e-12);
        // Any frame on any link (a contact): the link's pose times the frame, the point
        // Jacobian of its origin; a link past the chain is refused.
        let frame = Pose::translation(point.x, point.y, point.z);
        let at = chain.frame_kinematics(&q, link, &frame).unwrap();
        prop_assert!((at.pose.to_homogeneous() - (chain.link_poses(&q)[link] * frame).to_homogeneous()).norm() < 1e-12);
        prop_assert!((at.jacobian - jac).norm() < 1e-12);
        prop_assert!(chain.frame_kinematics(&q, dof, &frame).is_err());
    }

    /// The mass matrix: symmetric positive definite, equal column by column to the RNEA
    /// with unit accelerations and no gravity, and equal to the Lagrangian form built
    /// from centre-of-mass Jacobians, `sum m Jvᵀ Jv + Jwᵀ R I_C Rᵀ Jw`.
    #[test]
    fn mass_matrix_three_ways(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = random_chain(&mut rng, dof);
        let q = rng.joints::<N>(dof, 3.0);
        let m = chain.mass_matrix(&q);
        prop_assert!((m - m.transpose()).norm() < 1e-12);
        let block = m.view((0, 0), (dof, dof)).clone_owned();
        prop_assert!(block.cholesky().is_some());
        let z = JointVector::<N>::zeros();
        for j in 0..dof {
            let mut e = z;
            e[j] = 1.0;
            let col = chain.rnea(&q, &z, &e, &BaseMotion::ZERO);
            prop_assert!(rel_err(m.column(j).as_slice(), col.as_slice()) < 1e-10);
        }
        let poses = chain.link_poses(&q);
        let mut lagrange = SMatrix::<f64, N, N>::zeros();
        for (i, l) in chain.links().iter().enumerate() {
            let jac = chain.point_jacobian(&q, i, &l.inertia.com).unwrap();
            let jv = jac.fixed_rows::<3>(0);
            let jw = jac.fixed_rows::<3>(3);
            let r = poses[i].rotation.matrix();
            let i_world = r * l.inertia.inertia_com * r.transpose();
            lagrange += jv.transpose() * jv * l.inertia.mass + jw.transpose() * i_world * jw;
        }
        prop_assert!(rel_err(m.as_slice(), lagrange.as_slice()) < 1e-10);
        // Gravity torques are the negative gradient of potential energy: -Jvᵀ m g.
        let g = rng.vec3(10.0);
        let mut grav = JointVector::<N>::zeros();
        for (i, l) in chain.links().iter().enumerate() {
            let jv = chain.point_jacobian(&q, i, &l.inertia.com).unwrap().fixed_rows::<3>(0).clone_owned();
            grav -= jv.transpose() * (g * l.inertia.mass);
        }
        prop_assert!(rel_err(chain.gravity_torques(&q, &g).as_slice(), grav.as_slice()) < 1e-10);
    }

    /// Forward dynamics inverts inverse dynamics, with a moving base and external wrenches.
    #[test]
    fn forward_dynamics_inverts_rnea(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = random_chain(&mut rng, dof);
        let [q, qd, qdd] = rng.state::<N>(dof);
        let base = rng.base_motion();
        let mut ext = [Wrench::zeros(); N];
        for w in ext.iter_mut().take(dof) {
            *w = point_wrench(&rng.vec3(0.3), &rng.vec3(20.0));
        }
        let tau = chain.inverse_dynamics(&q, &qd, &qdd, &base, Some(&ext)).torque;
        let back = chain.forward_dynamics(&q, &qd, &tau, &base, Some(&ext)).unwrap();
        prop_assert!(rel_err(back.as_slice(), qdd.as_slice()) < 1e-8);
    }

    /// External wrenches: `tau(f_ext) = tau(0) - J_pᵀ F` for a force F at point p of a
    /// link, and the base wrench loses that force (moved to the base origin).
    #[test]
    fn external_force_maps_through_the_point_jacobian(seed in any::<u64>(), dof in 1usize..=N) {
        let mut rng = Rng::new(seed);
        let chain: Chain<N> = random_chain(&mut rng, dof);
        let [q, qd, qdd] = rng.state::<N>(dof);
        let base = BaseMotion::fixed(rng.vec3(10.0));
        let link = (rng.next_u64() as usize) % dof;
        let point = rng.vec3(0.4);
        let f_base = rng.vec3(30.0);
        let pose = chain.link_poses(&q)[link];
        let f_link = pose.rotation.inverse() * f_base;
        let mut ext = [Wrench::zeros(); N];
        ext[link] = point_wrench(&point, &f_link);
        let with = chain.inverse_dynamics(&q, &qd, &qdd, &base, Some(&ext));
        let without = chain.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let jac = chain.point_jacobian(&q, link, &point).unwrap();
        let expect = without.torque - jac.fixed_rows::<3>(0).transpose() * f_base;
        prop_assert!(rel_err(with.torque.as_slice(), expect.as_slice()) < 1e-10);
        let p_base = (pose * nalgebra::Point3::from(point)).coords;
        let expect_w = without.base_wrench - point_wrench(&p_base, &f_base);
        prop_assert!(rel_err(with.base_wrench.as_slice(), expect_w.as_slice()) < 1e-10);
    }

    /// A moving base is the same as a fixed base carrying massless virtual joints: three
    /// prismatic joints (x, y, z) accelerating at `a` and a revolute joint about `u`
    /// turning at `w`, `w'` (both along `u`). At zero virtual positions the frames
    /// coincide, so the arm's torques and the base wrench must agree.
    #[test]
    fn moving_base_equals_virtual_joints(seed in any::<u64>(), dof in 1usize..=4) {
        let mut rng = Rng::new(seed);
        let arm: Chain<4> = random_chain(&mut rng, dof);
        let mut virt = Chain::<8>::new();
        let massless = |k: usize| Link { name: Name::new(&format!("v{k}")).unwrap(), inertia: RigidInertia::ZERO };
        let u = rng.vec3(1.0).normalize();
        for (k, axis) in [Vec3::x(), Vec3::y(), Vec3::z()].into_iter().enumerate() {
            virt.push(Joint::prismatic(Name::EMPTY, Pose::identity(), axis), massless(k)).unwrap();
        }
        virt.push(Joint::revolute(Name::EMPTY, Pose::identity(), u), massless(3)).unwrap();
        for (j, l) in arm.joints().iter().zip(arm.links()) {
            virt.push(*j, *l).unwrap();
        }
        let [q, qd, qdd] = rng.state::<4>(dof);
        let (w, wd, a) = (rng.uniform(-1.0, 1.0), rng.uniform(-2.0, 2.0), rng.vec3(3.0));
        let g = rng.vec3(10.0);
        let base = BaseMotion { gravity: g, angular_velocity: u * w, angular_acceleration: u * wd, linear_acceleration: a, water_velocity: Vec3::zeros() };
        let moving = arm.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let (mut vq, mut vqd, mut vqdd) = (SVector::<f64, 8>::zeros(), SVector::<f64, 8>::zeros(), SVector::<f64, 8>::zeros());
        vqd[3] = w;
        vqdd[0] = a.x;
        vqdd[1] = a.y;
        vqdd[2] = a.z;
        vqdd[3] = wd;
        for i in 0..dof {
            vq[4 + i] = q[i];
            vqd[4 + i] = qd[i];
            vqdd[4 + i] = qdd[i];
        }
        let fixed = virt.inverse_dynamics(&vq, &vqd, &vqdd, &BaseMotion::fixed(g), None);
        prop_assert!(rel_err(&fixed.torque.as_slice()[4..4 + dof], &moving.torque.as_slice()[..dof]) < 1e-10);
        prop_assert!(rel_err(fixed.base_wrench.as_slice(), moving.base_wrench.as_slice()) < 1e-10);
    }

    /// A host chain (capacity 12, run-time joint count) gives what the exact-size
    /// firmware chain gives.
    #[test]
    fn host_chain_equals_firmware_chain(seed in any::<u64>()) {
        let mut rng = Rng::new(seed);
        let fw = models::kraken_7dof();
        let host: HostChain = fw.resized().unwrap();
        let [q, qd, qdd] = rng.state::<7>(7);
        let base = rng.base_motion();
        let pad = |v: &JointVector<7>| {
            let mut o = JointVector::<12>::zeros();
            o.fixed_rows_mut::<7>(0).copy_from(v);
            o
        };
        let a = fw.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let b = host.inverse_dynamics(&pad(&q), &pad(&qd), &pad(&qdd), &base, None);
        prop_assert_eq!(a.torque.as_slice(), &b.torque.as_slice()[..7]);
        prop_assert!(b.torque.as_slice()[7..].iter().all(|v| *v == 0.0));
        prop_assert_eq!(a.base_wrench, b.base_wrench);
        let yb = host.base_regressor::<120>(&pad(&q), &pad(&qd), &pad(&qdd), &base);
        prop_assert_eq!(yb.columns(0, 70).clone_owned(), fw.base_regressor::<70>(&q, &qd, &qdd, &base).columns(0, 70).clone_owned());
        prop_assert!(yb.columns(70, 50).iter().all(|v| *v == 0.0));
    }
}

/// Thesis eq. 4.1: the lab arm's tool pose in closed form.
#[test]
fn lab_arm_forward_kinematics_is_thesis_eq_4_1() {
    let arm = models::lab_2dof();
    for (q1, q2) in [(0.0, 0.0), (0.3, -1.2), (-2.0, 0.7), (1.5, 2.0)] {
        let t = arm.tool_pose(&JointVector::<2>::new(q1, q2)).to_homogeneous();
        let (s1, c1) = f64::sin_cos(q1);
        let (s2, c2) = f64::sin_cos(q2);
        #[rustfmt::skip]
        let expect = nalgebra::Matrix4::new(
            c1 * s2, c1 * c2, -s1, 0.3 * c1 * s2,
            s1 * s2, c2 * s1, c1, 0.3 * s1 * s2,
            c2, -s2, 0.0, 0.3 * c2 + 0.25,
            0.0, 0.0, 0.0, 1.0,
        );
        assert_relative_eq!(t, expect, epsilon = 1e-12);
    }
    // At q = 0 the arm points up.
    let up = arm.tool_pose(&JointVector::<2>::zeros()).translation.vector;
    assert_relative_eq!(up, Vec3::new(0.0, 0.0, 0.55), epsilon = 1e-12);
}

/// At rest the base carries the weight: `+m_total g` upward, and the moment of the
/// weight about the base origin; in a sensor frame it is re-expressed.
#[test]
fn base_wrench_at_rest_is_the_weight() {
    let arm = models::kraken_7dof();
    let mut rng = Rng::new(7);
    let q = rng.joints::<7>(7, 2.0);
    let z = JointVector::<7>::zeros();
    let w = arm.base_wrench(&q, &z, &z, &BaseMotion::EARTH);
    let mg = arm.total_mass() * kraken_dynamics::GRAVITY_EARTH;
    assert_relative_eq!(w.fixed_rows::<3>(0).clone_owned(), Vec3::new(0.0, 0.0, mg), epsilon = 1e-9);
    // Moment: the base supports the weight acting at the arm's centre of mass c, so
    // M = -(c x m g) = c x (m g z).
    let poses = arm.link_poses(&q);
    let c: Vec3 = arm
        .links()
        .iter()
        .zip(&poses)
        .map(|(l, p)| (p * nalgebra::Point3::from(l.inertia.com)).coords * l.inertia.mass)
        .sum::<Vec3>()
        / arm.total_mass();
    assert_relative_eq!(
        w.fixed_rows::<3>(3).clone_owned(),
        c.cross(&Vec3::new(0.0, 0.0, mg)),
        epsilon = 1e-9
    );
    // A sensor frame 5 cm below the base, turned 90 degrees about z.
    let sensor = Pose::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, -0.05),
        nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), std::f64::consts::FRAC_PI_2),
    );
    let ws = arm.base_wrench_in_sensor(&q, &z, &z, &BaseMotion::EARTH, &sensor);
    assert_relative_eq!(ws[2], mg, epsilon = 1e-9);
    let back = kraken_dynamics::wrench_to_frame(&ws, &sensor.inverse());
    assert_relative_eq!(back, w, epsilon = 1e-9);
}

/// The lab arm from standard DH, and the same arm written with joint frames as link
/// frames (URDF style: inertias moved by `joint_to_link`), have the same dynamics.
#[test]
fn standard_dh_link_frames_give_frame_independent_dynamics() {
    let dh = models::lab_2dof();
    let mut joint_frames = Chain::<2>::new();
    for (i, (j, l)) in dh.joints().iter().zip(dh.links()).enumerate() {
        // Move the fixed part after the motion into the next joint's origin.
        let pre =
            if i == 0 { j.parent_to_joint } else { dh.joints()[i - 1].joint_to_link * j.parent_to_joint };
        let joint = Joint::revolute(j.name, pre, *j.axis).with_offset(j.offset);
        let link = Link { name: l.name, inertia: l.inertia.transformed(&j.joint_to_link) };
        joint_frames.push(joint, link).unwrap();
    }
    joint_frames.set_tool(dh.joints()[1].joint_to_link);
    common::assert_same_dynamics(&dh, &joint_frames, 3, 1e-12);
}

/// The mass matrix of a single pendulum in closed form: `I_O` about the axis.
#[test]
fn pendulum_closed_form() {
    let mut c = Chain::<1>::new();
    let body = RigidInertia::solid_cylinder(2.0, 0.02, 0.5, 0, Vec3::new(0.25, 0.0, 0.0));
    c.push(
        Joint::revolute(Name::EMPTY, Pose::identity(), Vec3::y()),
        Link { name: Name::EMPTY, inertia: body },
    )
    .unwrap();
    // Rod along x from the axis, pivot about y: I_O = m l²/3 (+ the small radius term).
    let i_o = 2.0 * (3.0 * 0.02f64.powi(2) + 0.25) / 12.0 + 2.0 * 0.25f64.powi(2);
    let q = JointVector::<1>::new(0.4);
    assert_relative_eq!(c.mass_matrix(&q)[(0, 0)], i_o, epsilon = 1e-12);
    // Gravity along -z: the rod at angle q about y has its centre at (0.25 cos q, 0, -0.25 sin q),
    // and holding it takes tau = dV/dq = d(m g z_c)/dq = -m g 0.25 cos q.
    let tau = c.gravity_torques(&q, &Vec3::new(0.0, 0.0, -9.81));
    assert_relative_eq!(tau[0], -2.0 * 9.81 * 0.25 * 0.4f64.cos(), epsilon = 1e-12);
}
