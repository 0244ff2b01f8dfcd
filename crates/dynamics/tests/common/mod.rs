//! Shared test fixtures: a seeded generator of random chains and states.

#![allow(dead_code, unreachable_pub)]

use kraken_dynamics::{
    BaseMotion, Chain, Friction, Joint, JointVector, Link, Name, Pose, RigidInertia, Vec3,
};
use nalgebra::{Matrix3, Rotation3, Translation3};

/// The test kit's generator (seeded, reproducible), with random geometry on top.
pub struct Rng(kraken_testkit::Rng);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(kraken_testkit::Rng::new(seed))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0.uniform(lo, hi)
    }

    pub fn vec3(&mut self, s: f64) -> Vec3 {
        Vec3::new(self.uniform(-s, s), self.uniform(-s, s), self.uniform(-s, s))
    }

    pub fn pose(&mut self, s: f64) -> Pose {
        Pose::from_parts(
            Translation3::from(self.vec3(s)),
            Rotation3::from_euler_angles(
                self.uniform(-3.0, 3.0),
                self.uniform(-1.5, 1.5),
                self.uniform(-3.0, 3.0),
            ),
        )
    }

    /// A physically consistent body: a random box, rotated, at a random centre of mass.
    pub fn body(&mut self) -> RigidInertia {
        let size = Vec3::new(self.uniform(0.02, 0.4), self.uniform(0.02, 0.4), self.uniform(0.02, 0.4));
        let b = RigidInertia::solid_box(self.uniform(0.2, 5.0), size, Vec3::zeros());
        let rot = Rotation3::from_euler_angles(
            self.uniform(-3.0, 3.0),
            self.uniform(-1.5, 1.5),
            self.uniform(-3.0, 3.0),
        );
        b.transformed(&Pose::from_parts(Translation3::from(self.vec3(0.2)), rot))
    }

    pub fn joints<const N: usize>(&mut self, dof: usize, s: f64) -> JointVector<N> {
        let mut v = JointVector::<N>::zeros();
        for i in 0..dof {
            v[i] = self.uniform(-s, s);
        }
        v
    }

    /// A random state `[q, qd, qdd]` of `dof` joints: within 3 rad, 2 rad/s, 5 rad/s².
    pub fn state<const N: usize>(&mut self, dof: usize) -> [JointVector<N>; 3] {
        [self.joints(dof, 3.0), self.joints(dof, 2.0), self.joints(dof, 5.0)]
    }

    pub fn base_motion(&mut self) -> BaseMotion {
        BaseMotion {
            gravity: self.vec3(10.0),
            angular_velocity: self.vec3(1.0),
            angular_acceleration: self.vec3(2.0),
            linear_acceleration: self.vec3(3.0),
            water_velocity: self.vec3(0.5),
        }
    }
}

/// A chain of `dof` joints with skewed axes, offset origins, a link frame away from the
/// joint frame, joint offsets, some prismatic joints, and random bodies.
pub fn random_chain<const N: usize>(rng: &mut Rng, dof: usize) -> Chain<N> {
    let mut c = Chain::<N>::new();
    for i in 0..dof {
        let axis = rng.vec3(1.0) + Vec3::new(0.0, 0.0, 0.2);
        let pre = rng.pose(0.3);
        let name = Name::new(&format!("j{i}")).unwrap();
        let joint = if rng.uniform(0.0, 1.0) < 0.2 {
            Joint::prismatic(name, pre, axis)
        } else {
            Joint::revolute(name, pre, axis)
        }
        .with_joint_to_link(rng.pose(0.2))
        .with_offset(rng.uniform(-1.0, 1.0))
        .with_friction(Friction {
            viscous: rng.uniform(0.0, 2.0),
            coulomb: rng.uniform(0.0, 2.0),
            // Half the chains with a smoothed Coulomb term.
            velocity_band: if rng.uniform(0.0, 1.0) < 0.5 { 0.0 } else { rng.uniform(0.01, 0.1) },
        });
        let link = Link { name: Name::new(&format!("l{i}")).unwrap(), inertia: rng.body() };
        c.push(joint, link).unwrap();
    }
    c.set_tool(rng.pose(0.2));
    c
}

/// `max |a - b| / max(1, max |b|)` over two slices.
pub fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0.0_f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// Angular velocity from a rotation's finite difference: `skew(w) = dR/dt Rᵀ`.
pub fn vee(m: &Matrix3<f64>) -> Vec3 {
    Vec3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5
}

/// Two descriptions of one arm (different link frames, file formats, ...) must agree on
/// everything frame-independent: joint torques, base wrench and tool pose, over random
/// states with a moving base.
pub fn assert_same_dynamics<const N: usize>(a: &Chain<N>, b: &Chain<N>, seed: u64, tol: f64) {
    assert_eq!(a.dof(), b.dof());
    let mut rng = Rng::new(seed);
    for _ in 0..20 {
        let [q, qd, qdd] = rng.state::<N>(a.dof());
        let base = rng.base_motion();
        let x = a.inverse_dynamics(&q, &qd, &qdd, &base, None);
        let y = b.inverse_dynamics(&q, &qd, &qdd, &base, None);
        assert!(rel_err(x.torque.as_slice(), y.torque.as_slice()) < tol, "{} vs {}", x.torque, y.torque);
        assert!(
            rel_err(x.base_wrench.as_slice(), y.base_wrench.as_slice()) < tol,
            "{} vs {}",
            x.base_wrench,
            y.base_wrench
        );
        let (ta, tb) = (a.tool_pose(&q).to_homogeneous(), b.tool_pose(&q).to_homogeneous());
        assert!(rel_err(ta.as_slice(), tb.as_slice()) < tol, "{ta} vs {tb}");
    }
}
