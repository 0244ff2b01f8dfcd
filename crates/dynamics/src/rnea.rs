//! Recursive Newton-Euler inverse dynamics with a moving base, the base wrench, the mass
//! matrix (composite rigid bodies), bias and gravity torques, and forward dynamics.
//!
//! All recursions follow Featherstone 2008 (RNEA table 5.1, CRBA table 6.2) in link
//! coordinates. The base frame is the F/T sensor frame; it may move (an ROV): its angular
//! velocity, angular acceleration and the linear acceleration of its origin enter as the
//! initial conditions of the outward pass (thesis eq. 2.9-2.11 with `a_0`, `w_0`, `w'_0`).

use crate::chain::Chain;
use crate::inertia::SpatialInertia;
use crate::spatial::{Force, Motion, Xform};
use crate::{JointVector, Mat3, Pose, Vec3, Wrench, spatial};
use nalgebra::SMatrix;

/// Standard gravity (m/s²).
pub const GRAVITY_EARTH: f64 = 9.80665;

/// The motion of the base (sensor) frame and gravity, all in base-frame coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseMotion {
    /// Gravity acceleration in the base frame (m/s²); `(0, 0, -9.81)` when z is up.
    pub gravity: Vec3,
    /// Angular velocity of the base (rad/s).
    pub angular_velocity: Vec3,
    /// Angular acceleration of the base (rad/s²).
    pub angular_acceleration: Vec3,
    /// Acceleration of the base origin (m/s²), gravity not included.
    pub linear_acceleration: Vec3,
    /// Velocity of the water relative to the base origin (m/s): a current minus the base's
    /// own velocity through the water. Only an arm in water feels it (drag, added mass);
    /// zero in still water on a base at rest.
    pub water_velocity: Vec3,
}

impl BaseMotion {
    /// A base at rest with z up under standard gravity.
    pub const EARTH: BaseMotion = BaseMotion::fixed(Vec3::new(0.0, 0.0, -GRAVITY_EARTH));

    /// A base at rest without gravity.
    pub const ZERO: BaseMotion = BaseMotion::fixed(Vec3::new(0.0, 0.0, 0.0));

    /// A base at rest under `gravity` (base frame, m/s²).
    pub const fn fixed(gravity: Vec3) -> Self {
        Self {
            gravity,
            angular_velocity: Vec3::new(0.0, 0.0, 0.0),
            angular_acceleration: Vec3::new(0.0, 0.0, 0.0),
            linear_acceleration: Vec3::new(0.0, 0.0, 0.0),
            water_velocity: Vec3::new(0.0, 0.0, 0.0),
        }
    }

    /// Spatial velocity of the base: `(w_0, 0)`. The linear velocity of the base origin is
    /// set to zero in base coordinates without loss: forces do not depend on it (Galilean
    /// invariance) once the acceleration is given.
    fn velocity(&self) -> Motion {
        Motion { ang: self.angular_velocity, lin: Vec3::zeros() }
    }

    /// Spatial acceleration of the base with gravity folded in (`a_0 - g`), so that every
    /// link feels gravity as an upward acceleration of its support.
    fn acceleration(&self) -> Motion {
        Motion { ang: self.angular_acceleration, lin: self.linear_acceleration - self.gravity }
    }
}

impl Default for BaseMotion {
    fn default() -> Self {
        Self::EARTH
    }
}

/// Why a dynamics query has no answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// A link index past the chain's joint count.
    #[error("link {link} does not exist in a chain of {dof} joints")]
    NoSuchLink {
        /// Link asked for.
        link: usize,
        /// Joint count of the chain.
        dof: usize,
    },
    /// The mass matrix is not positive definite (massless links, or NaN input).
    #[error("the mass matrix is not positive definite")]
    SingularMassMatrix,
}

/// Joint torques and the base wrench of one inverse-dynamics evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseDynamics<const N: usize> {
    /// Joint torques (N·m) or forces (N) the drives must supply.
    pub torque: JointVector<N>,
    /// Wrench the base exerts on the arm, base frame about its origin,
    /// `[Fx, Fy, Fz, Mx, My, Mz]` (N, N·m).
    pub base_wrench: Wrench,
}

/// Motion of one link in its own coordinates, from the outward pass.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct LinkMotion {
    /// Parent-to-link transform.
    pub(crate) x: Xform,
    /// Spatial velocity.
    pub(crate) v: Motion,
    /// Spatial acceleration (gravity folded in, see [`BaseMotion`]).
    pub(crate) a: Motion,
}

impl Default for Xform {
    fn default() -> Self {
        Self { e: Mat3::identity(), p: Vec3::zeros() }
    }
}

impl<const N: usize> Chain<N> {
    /// Outward pass of the RNEA (Featherstone table 5.1), link by link into `visit`:
    /// `v_i = X_i v_(i-1) + S_i qd_i`, `a_i = X_i a_(i-1) + S_i qdd_i + v_i x S_i qd_i`.
    #[inline]
    pub(crate) fn outward_each(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        visit: impl FnMut(usize, &LinkMotion),
    ) {
        let cache = self.cache();
        self.outward_with(|i| cache[i].xform(q[i]), qd, qdd, base, visit);
    }

    /// [`Chain::outward_each`] with joint `i`'s transform from `xform(i)` (evaluated
    /// already, by a cycle's workspace).
    #[inline]
    pub(crate) fn outward_with(
        &self,
        xform: impl Fn(usize) -> Xform,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        mut visit: impl FnMut(usize, &LinkMotion),
    ) {
        let mut v = base.velocity();
        let mut a = base.acceleration();
        for (i, c) in self.cache().iter().enumerate() {
            let x = xform(i);
            let vj = c.s.scale(qd[i]);
            v = x.motion(&v).add(&vj);
            a = x.motion(&a).add(&c.s.scale(qdd[i])).add(&v.cross_motion(&vj));
            visit(i, &LinkMotion { x, v, a });
        }
    }

    /// [`Chain::outward_each`] into `out[..dof]`.
    #[inline]
    pub(crate) fn outward_into(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        out: &mut [LinkMotion; N],
    ) {
        self.outward_each(q, qd, qdd, base, |i, m| out[i] = *m);
    }

    /// [`Chain::outward_into`] into a fresh array.
    #[inline]
    pub(crate) fn outward(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> [LinkMotion; N] {
        let mut out = [LinkMotion::default(); N];
        self.outward_into(q, qd, qdd, base, &mut out);
        out
    }

    /// Recursive Newton-Euler inverse dynamics with a moving base and external wrenches.
    ///
    /// Inputs: joint positions `q`, rates `qd`, accelerations `qdd` (rad, rad/s, rad/s²,
    /// or m for prismatic joints); the base motion and gravity (base frame); and
    /// optionally the wrench the environment exerts on each link, `f_ext[i]` in link-`i`
    /// coordinates about its origin (`[F; M]`, see [`crate::point_wrench`]).
    ///
    /// Returns the joint torques and the wrench the base exerts on the arm (base frame,
    /// about the base origin). At rest it is `+m_total g` upward: `[0, 0, m g, ...]`;
    /// in water ([`Chain::set_water`]) less the buoyancy, and with the added mass and the
    /// drag of each link ([`crate::hydro`]).
    pub fn inverse_dynamics(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        f_ext: Option<&[Wrench; N]>,
    ) -> InverseDynamics<N> {
        let cache = self.cache();
        self.inverse_dynamics_with(|i| cache[i].xform(q[i]), qd, qdd, base, f_ext)
    }

    /// [`Chain::inverse_dynamics`] at the joints a cycle's workspace was computed at
    /// ([`Chain::cycle_kinematics`]), its joint transforms not evaluated again.
    pub fn inverse_dynamics_in(
        &self,
        kin: &crate::CycleKinematics<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        f_ext: Option<&[Wrench; N]>,
    ) -> InverseDynamics<N> {
        self.inverse_dynamics_with(|i| kin.joint_xform(i), qd, qdd, base, f_ext)
    }

    fn inverse_dynamics_with(
        &self,
        xform: impl Fn(usize) -> Xform,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        f_ext: Option<&[Wrench; N]>,
    ) -> InverseDynamics<N> {
        let mut motion = [LinkMotion::default(); N];
        self.outward_with(xform, qd, qdd, base, |i, m| motion[i] = *m);
        let cache = self.cache();
        // Net force on each link: f_i = I_i a_i + v_i x* I_i v_i - f_ext_i.
        let mut f = [Force::ZERO; N];
        for (i, c) in cache.iter().enumerate() {
            let m = &motion[i];
            let iv = c.inertia.apply(&m.v);
            f[i] = c.inertia.apply(&m.a).add(&m.v.cross_force(&iv));
            if let Some(ext) = f_ext {
                f[i] = f[i].sub(&Force::from_wrench(&ext[i]));
            }
        }
        if let Some((density, hydro)) = self.wet() {
            // Gravity and the water's velocity are uniform: they only rotate link to link.
            let (mut g, mut u) = (base.gravity, base.water_velocity);
            for (i, h) in hydro.iter().enumerate() {
                let m = &motion[i];
                g = m.x.e * g;
                u = m.x.e * u;
                f[i] = f[i].add(&h.force(density, &m.v, &m.a, &g, &u));
            }
        }
        // Inward pass: tau_i = S_iᵀ f_i, f_(i-1) += X_iᵀ f_i.
        let mut torque = JointVector::<N>::zeros();
        let mut base_wrench = Wrench::zeros();
        for i in (0..self.dof()).rev() {
            torque[i] = cache[i].s.dot(&f[i]);
            let to_parent = motion[i].x.force_to_parent(&f[i]);
            if i > 0 {
                f[i - 1] = f[i - 1].add(&to_parent);
            } else {
                base_wrench = to_parent.to_wrench();
            }
        }
        InverseDynamics { torque, base_wrench }
    }

    /// Joint torques of the RNEA (see [`Chain::inverse_dynamics`]), no external wrench.
    pub fn rnea(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> JointVector<N> {
        self.inverse_dynamics(q, qd, qdd, base, None).torque
    }

    /// The wrench the base exerts on the arm, base frame about its origin
    /// (`[Fx, Fy, Fz, Mx, My, Mz]`, N and N·m; thesis eq. 2.17), no external wrench.
    pub fn base_wrench(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> Wrench {
        self.inverse_dynamics(q, qd, qdd, base, None).base_wrench
    }

    /// The base wrench expressed in a sensor frame whose pose in the base frame is
    /// `sensor_in_base`, about the sensor origin.
    pub fn base_wrench_in_sensor(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        sensor_in_base: &Pose,
    ) -> Wrench {
        spatial::wrench_to_frame(&self.base_wrench(q, qd, qdd, base), sensor_in_base)
    }

    /// Gravity torques `g(q)` (N·m) under `gravity` (base frame, m/s²).
    pub fn gravity_torques(&self, q: &JointVector<N>, gravity: &Vec3) -> JointVector<N> {
        let z = JointVector::<N>::zeros();
        self.rnea(q, &z, &z, &BaseMotion::fixed(*gravity))
    }

    /// Bias torques `b(q, qd) = C(q, qd) qd + g(q)` (and base-motion terms): the RNEA at
    /// zero joint acceleration.
    pub fn bias_torques(&self, q: &JointVector<N>, qd: &JointVector<N>, base: &BaseMotion) -> JointVector<N> {
        self.rnea(q, qd, &JointVector::<N>::zeros(), base)
    }

    /// Joint-space mass matrix `M(q)` (N x N, symmetric positive definite in its
    /// `dof x dof` block, zero outside it) by the composite-rigid-body algorithm
    /// (Featherstone table 6.2); in water plus the links' added mass.
    pub fn mass_matrix(&self, q: &JointVector<N>) -> SMatrix<f64, N, N> {
        let cache = self.cache();
        let n = self.dof();
        let mut x = [Xform::default(); N];
        let mut ic = [SpatialInertia::ZERO; N];
        for (i, c) in cache.iter().enumerate() {
            x[i] = c.xform(q[i]);
            ic[i] = c.inertia;
        }
        for i in (1..n).rev() {
            let child = ic[i].in_parent(&x[i].e.transpose(), &x[i].p);
            ic[i - 1] = ic[i - 1].add(&child);
        }
        let mut m = SMatrix::<f64, N, N>::zeros();
        if let Some((_, hydro)) = self.wet() {
            self.add_added_mass(&x, hydro, &mut m);
        }
        for i in 0..n {
            let mut f = ic[i].apply(&cache[i].s);
            m[(i, i)] += cache[i].s.dot(&f);
            let mut j = i;
            while j > 0 {
                f = x[j].force_to_parent(&f);
                j -= 1;
                let mji = cache[j].s.dot(&f);
                m[(j, i)] += mji;
                m[(i, j)] += mji;
            }
        }
        m
    }

    /// Adds the water's share of the mass matrix, `sum_i J_iᵀ M_A,i J_i` with `J_i` link
    /// `i`'s body Jacobian in its coordinates (one column per joint `j <= i`, the joint's
    /// motion subspace carried out to link `i`).
    fn add_added_mass(&self, x: &[Xform; N], hydro: &[crate::hydro::LinkHydro], m: &mut SMatrix<f64, N, N>) {
        let cache = self.cache();
        let mut cols = [Motion::ZERO; N];
        for (i, h) in hydro.iter().enumerate() {
            for c in cols.iter_mut().take(i) {
                *c = x[i].motion(c);
            }
            cols[i] = cache[i].s;
            for j in 0..=i {
                let f = crate::hydro::apply(&h.added_mass, &cols[j]);
                for k in 0..j {
                    let v = cols[k].dot(&f);
                    m[(k, j)] += v;
                    m[(j, k)] += v;
                }
                m[(j, j)] += cols[j].dot(&f);
            }
        }
    }

    /// Forward dynamics: joint accelerations `qdd = M⁻¹ (tau - b(q, qd) + sum J_iᵀ f_ext_i)`
    /// for torques `tau`, base motion and optional external wrenches (as in
    /// [`Chain::inverse_dynamics`]). Solved by Cholesky of the mass matrix.
    ///
    /// # Errors
    /// [`DynamicsError::SingularMassMatrix`] if the mass matrix is not positive definite.
    pub fn forward_dynamics(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
        base: &BaseMotion,
        f_ext: Option<&[Wrench; N]>,
    ) -> Result<JointVector<N>, DynamicsError> {
        let bias = self.inverse_dynamics(q, qd, &JointVector::<N>::zeros(), base, f_ext).torque;
        let mut m = self.mass_matrix(q);
        // Unused joints get a unit diagonal so the padded matrix factorises; their
        // right-hand side is zero, so their acceleration is zero.
        for i in self.dof()..N {
            m[(i, i)] = 1.0;
        }
        let chol = nalgebra::Cholesky::new(m).ok_or(DynamicsError::SingularMassMatrix)?;
        let qdd = chol.solve(&(tau - bias));
        if qdd.iter().all(|v| v.is_finite()) { Ok(qdd) } else { Err(DynamicsError::SingularMassMatrix) }
    }

    /// Kinetic energy `1/2 sum v_iᵀ I_i v_i` (J) of the links, velocities relative to the
    /// base frame's instantaneous rest frame plus the base's own rotation; in water, plus
    /// the water's `1/2 sum v_rᵀ M_A v_r` on the velocities relative to the water.
    pub fn kinetic_energy(&self, q: &JointVector<N>, qd: &JointVector<N>, base: &BaseMotion) -> f64 {
        let z = JointVector::<N>::zeros();
        let motion = self.outward(q, qd, &z, base);
        let rigid: f64 =
            self.cache().iter().zip(&motion).map(|(c, m)| 0.5 * m.v.dot(&c.inertia.apply(&m.v))).sum();
        let Some((_, hydro)) = self.wet() else { return rigid };
        let mut u = base.water_velocity;
        let mut water = 0.0;
        for (h, m) in hydro.iter().zip(&motion) {
            u = m.x.e * u;
            water += h.kinetic_energy(&Motion { ang: m.v.ang, lin: m.v.lin - u });
        }
        rigid + water
    }

    /// Potential energy `-sum m_i g . c_i` (J) of the links in a uniform field `gravity`
    /// (base frame), zero at the base origin; in water, plus buoyancy's
    /// `sum rho V_i g . c_b,i`.
    pub fn potential_energy(&self, q: &JointVector<N>, gravity: &Vec3) -> f64 {
        let poses = self.link_pose_parts(q);
        let rigid: f64 = self
            .links()
            .iter()
            .zip(&poses)
            .map(|(l, (r, p))| -l.inertia.mass * gravity.dot(&(p + r * l.inertia.com)))
            .sum();
        let Some((density, hydro)) = self.wet() else { return rigid };
        let lift: f64 = hydro
            .iter()
            .zip(&poses)
            .map(|(h, (r, p))| density * h.volume * gravity.dot(&(p + r * h.centre)))
            .sum();
        rigid + lift
    }

    /// Spatial momentum of the arm about the base origin in base coordinates,
    /// `[p; L]` (linear momentum N·s, angular momentum N·m·s), for a base at rest: the
    /// links' own (the water's is not included).
    pub fn momentum(&self, q: &JointVector<N>, qd: &JointVector<N>) -> Wrench {
        let z = JointVector::<N>::zeros();
        let motion = self.outward(q, qd, &z, &BaseMotion::ZERO);
        let poses = self.link_pose_parts(q);
        let mut total = Force::ZERO;
        for (i, c) in self.cache().iter().enumerate() {
            let h = c.inertia.apply(&motion[i].v);
            total = total.add(&spatial::force_to_base(&poses[i].0, &poses[i].1, &h));
        }
        total.to_wrench()
    }
}
