//! Regressors linear in the standard parameters: joint torques `tau = Y phi` (thesis eq.
//! 2.22), base wrench `W_b = Y_b phi` (eq. 2.17), and the combined model with friction
//! (eq. 2.23-2.25).

use crate::chain::Chain;
use crate::inertia::PARAMS_PER_LINK;
use crate::rnea::BaseMotion;
use crate::spatial::skew;
use crate::{JointVector, Mat3, Vec3};
use nalgebra::{SMatrix, SVector};

/// Parameters per link in the combined model: the 10 standard ones, then viscous and
/// Coulomb friction of the link's joint: `[phi_i, fv_i, fc_i]`.
pub const PARAMS_PER_LINK_WITH_FRICTION: usize = PARAMS_PER_LINK + 2;

/// 6 x 10 regressor of one link: rows `[F; M]`, columns its standard parameters
/// ([`RigidInertia::to_parameters`](crate::RigidInertia::to_parameters) order).
pub type LinkRegressor = SMatrix<f64, 6, PARAMS_PER_LINK>;
type LinkBlock = LinkRegressor;

/// Regressor of one link's Newton-Euler wrench about its origin, in its own coordinates
/// (thesis eq. 2.5): `[F; M] = A(w, w', a) phi` with `a` the classical acceleration of the
/// origin with gravity folded in,
/// `F = m a + (skew(w') + skew(w)²) h`,
/// `M = [.w'] I + skew(w) [.w] I - skew(a) h`.
///
/// The textbook form, kept as the reference [`base_block`] is checked against.
#[cfg(test)]
#[allow(non_snake_case)]
fn link_block(w: &Vec3, wd: &Vec3, a: &Vec3) -> LinkBlock {
    let mut A = LinkBlock::zeros();
    A.fixed_view_mut::<3, 1>(0, 0).copy_from(a);
    let sw = skew(w);
    A.fixed_view_mut::<3, 3>(0, 1).copy_from(&(skew(wd) + sw * sw));
    A.fixed_view_mut::<3, 3>(3, 1).copy_from(&(-skew(a)));
    // [.b] of eq. 2.8 (its last entry misprinted there as b_x): I b = [.b] (Ixx, Ixy, Ixz, Iyy, Iyz, Izz).
    let dot = |b: &Vec3| {
        SMatrix::<f64, 3, 6>::new(
            b.x, b.y, b.z, 0.0, 0.0, 0.0, 0.0, b.x, 0.0, b.y, b.z, 0.0, 0.0, 0.0, b.x, 0.0, b.y, b.z,
        )
    };
    A.fixed_view_mut::<3, 6>(3, 4).copy_from(&(dot(wd) + sw * dot(w)));
    A
}

/// Column `k` of `[.b]` (eq. 2.8): `I b` for the unit inertia with only entry `k` of
/// `(Ixx, Ixy, Ixz, Iyy, Iyz, Izz)` set (and its mirror).
#[inline]
fn dot_column(b: &Vec3, k: usize) -> Vec3 {
    match k {
        0 => Vec3::new(b.x, 0.0, 0.0),
        1 => Vec3::new(b.y, b.x, 0.0),
        2 => Vec3::new(b.z, 0.0, b.x),
        3 => Vec3::new(0.0, b.y, 0.0),
        4 => Vec3::new(0.0, b.z, b.y),
        _ => Vec3::new(0.0, 0.0, b.z),
    }
}

/// One link's regressor block in base coordinates about the base origin, from its motion
/// in its own coordinates (`w`, `w'`, classical origin acceleration `a`) and its pose
/// `(r, p)` in the base: `to_base(link_block(w, w', a), r, p)` computed without the
/// block's zeros. Force rows: `[r a, r K, 0]` with `K = skew(w') + skew(w)²` (no inertia);
/// moment rows: `[p x r a, skew(p) r K - skew(r a) r, r ([.w'] + skew(w) [.w])]`
/// (`r skew(a) = skew(r a) r`: column `c` is `r a x r_c`).
#[inline]
fn base_block(w: &Vec3, wd: &Vec3, a: &Vec3, r: &Mat3, p: &Vec3) -> LinkBlock {
    let ra = r * a;
    // skew(w)² = w wᵀ - |w|² 1.
    let k = skew(wd) + w * w.transpose() - Mat3::from_diagonal_element(w.norm_squared());
    let rk = r * k;
    let mut out = LinkBlock::zeros();
    out.fixed_view_mut::<3, 1>(0, 0).copy_from(&ra);
    out.fixed_view_mut::<3, 1>(3, 0).copy_from(&p.cross(&ra));
    for c in 0..3 {
        let f = rk.column(c).into_owned();
        out.fixed_view_mut::<3, 1>(0, 1 + c).copy_from(&f);
        out.fixed_view_mut::<3, 1>(3, 1 + c).copy_from(&(p.cross(&f) - ra.cross(&r.column(c))));
    }
    for k in 0..6 {
        let d = dot_column(wd, k) + w.cross(&dot_column(w, k));
        out.fixed_view_mut::<3, 1>(3, 4 + k).copy_from(&(r * d));
    }
    out
}

/// `S · B` for a joint twist `S = (w, v)` in base coordinates and a link's base block `B`
/// (rows `[F; M]`): the joint torque's row over that link's parameters, `vᵀ F + wᵀ M`. The
/// force rows' inertia columns are zero and skipped.
#[inline]
fn project(s: &crate::spatial::Motion, b: &LinkBlock) -> [f64; PARAMS_PER_LINK] {
    let mut out = [0.0; PARAMS_PER_LINK];
    for (k, o) in out.iter_mut().enumerate() {
        let c = b.column(k);
        let m = s.ang.x * c[3] + s.ang.y * c[4] + s.ang.z * c[5];
        *o = if k < 4 { m + s.lin.x * c[0] + s.lin.y * c[1] + s.lin.z * c[2] } else { m };
    }
    out
}

impl<const N: usize> Chain<N> {
    /// The base-wrench regressor link by link, for callers that need only some of its
    /// columns: `visit(i, b)` gets link `i`'s 6 x 10 block of [`Chain::base_regressor`]
    /// (columns `10 i ..`), in link order, without the full matrix being built.
    #[inline]
    pub fn base_regressor_each(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        mut visit: impl FnMut(usize, &LinkRegressor),
    ) {
        self.each_base_block(q, qd, qdd, base, |i, _, b| visit(i, b));
    }

    /// Each link's regressor in base coordinates about the base origin, handed to `visit`
    /// with the link's index and its joint's twist in base coordinates (link order):
    /// `W_b = sum_i blocks[i] phi_i`, `tau_j = S_j · sum_(i >= j) blocks[i] phi_i`.
    #[inline]
    fn each_base_block(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
        mut visit: impl FnMut(usize, &crate::spatial::Motion, &LinkBlock),
    ) {
        let (mut r, mut p) = (Mat3::identity(), Vec3::zeros());
        let cache = self.cache();
        self.outward_each(q, qd, qdd, base, |i, m| {
            p += r * m.x.p;
            r *= m.x.e.transpose();
            // Spatial to classical acceleration of the origin: a_c = a + w x v.
            let a = m.a.lin + m.v.ang.cross(&m.v.lin);
            let block = base_block(&m.v.ang, &m.a.ang, &a, &r, &p);
            let s = &cache[i].s;
            let ang = r * s.ang;
            let twist = crate::spatial::Motion { ang, lin: r * s.lin + p.cross(&ang) };
            visit(i, &twist, &block);
        });
    }

    /// Base-wrench regressor `Y_b` (6 x P, `P = 10 N`; thesis eq. 2.17): the wrench the
    /// base exerts on the arm (base frame, about its origin, `[F; M]`) is `Y_b phi` with
    /// `phi` from [`Chain::parameters`]. Columns past `10 dof` are zero.
    pub fn base_regressor<const P: usize>(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> SMatrix<f64, 6, P> {
        const { assert!(P == PARAMS_PER_LINK * N, "P must be 10 * N") };
        let mut y = SMatrix::<f64, 6, P>::zeros();
        self.each_base_block(q, qd, qdd, base, |i, _, b| {
            y.fixed_view_mut::<6, PARAMS_PER_LINK>(0, PARAMS_PER_LINK * i).copy_from(b);
        });
        y
    }

    /// Joint-torque regressor `Y` (N x P, `P = 10 N`; thesis eq. 2.22): the RNEA torques
    /// are `Y phi`. Row `j` sees links `i >= j` only (upper block triangular, eq. 2.14).
    pub fn joint_regressor<const P: usize>(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> SMatrix<f64, N, P> {
        const { assert!(P == PARAMS_PER_LINK * N, "P must be 10 * N") };
        let mut y = SMatrix::<f64, N, P>::zeros();
        let mut twists = [crate::spatial::Motion::ZERO; N];
        self.each_base_block(q, qd, qdd, base, |i, twist, b| {
            twists[i] = *twist;
            for (j, s) in twists.iter().enumerate().take(i + 1) {
                for (k, v) in project(s, b).into_iter().enumerate() {
                    y[(j, PARAMS_PER_LINK * i + k)] = v;
                }
            }
        });
        y
    }

    /// Each link's `6 x K` block side by side: the base-wrench rows over `P = K N` columns.
    fn stack_base<const K: usize, const P: usize>(
        &self,
        blocks: &[SMatrix<f64, 6, K>; N],
    ) -> SMatrix<f64, 6, P> {
        let mut y = SMatrix::<f64, 6, P>::zeros();
        for (i, b) in blocks.iter().enumerate().take(self.dof()) {
            y.fixed_view_mut::<6, K>(0, K * i).copy_from(b);
        }
        y
    }

    /// Row `j`: the projection of links `i >= j`'s blocks on joint `j`'s twist.
    fn stack_joints<const K: usize, const P: usize>(
        &self,
        blocks: &[SMatrix<f64, 6, K>; N],
        twists: &[crate::spatial::Motion; N],
    ) -> SMatrix<f64, N, P> {
        let mut y = SMatrix::<f64, N, P>::zeros();
        for j in 0..self.dof() {
            let s = joint_row(&twists[j]);
            for i in j..self.dof() {
                y.fixed_view_mut::<1, K>(j, K * i).copy_from(&(s * blocks[i]));
            }
        }
        y
    }

    /// Combined regressor (thesis eq. 2.23 with friction, eq. 2.25), `R = 6 + N` rows by
    /// `Q = 12 N` columns: rows `[W_b (6); tau (N)]`, columns per link
    /// `[phi_i (10), fv_i, fc_i]` so that the motor torques are
    /// `tau_rnea + fv qd + fc sign(qd)` (the sign as [`Friction::coulomb_sign`](crate::Friction::coulomb_sign) of each
    /// joint, smoothed in its velocity band) and the base wrench does not see friction
    /// (internal to the arm). Pair it with [`Chain::parameters_with_friction`].
    pub fn combined_regressor<const R: usize, const Q: usize>(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> SMatrix<f64, R, Q> {
        const {
            assert!(R == 6 + N, "R must be 6 + N");
            assert!(Q == PARAMS_PER_LINK_WITH_FRICTION * N, "Q must be 12 * N");
        };
        let mut y = SMatrix::<f64, R, Q>::zeros();
        let mut twists = [crate::spatial::Motion::ZERO; N];
        self.each_base_block(q, qd, qdd, base, |i, twist, b| {
            let col = PARAMS_PER_LINK_WITH_FRICTION * i;
            y.fixed_view_mut::<6, PARAMS_PER_LINK>(0, col).copy_from(b);
            twists[i] = *twist;
            for (j, s) in twists.iter().enumerate().take(i + 1) {
                for (k, v) in project(s, b).into_iter().enumerate() {
                    y[(6 + j, col + k)] = v;
                }
            }
        });
        for j in 0..self.dof() {
            let col = PARAMS_PER_LINK_WITH_FRICTION * j;
            y[(6 + j, col + PARAMS_PER_LINK)] = qd[j];
            y[(6 + j, col + PARAMS_PER_LINK + 1)] = self.joints()[j].friction.coulomb_sign(qd[j]);
        }
        y
    }

    /// Parameters of the combined model, `[phi_i, fv_i, fc_i]` per link (`Q = 12 N`).
    pub fn parameters_with_friction<const Q: usize>(&self) -> SVector<f64, Q> {
        const { assert!(Q == PARAMS_PER_LINK_WITH_FRICTION * N, "Q must be 12 * N") };
        let mut out = SVector::<f64, Q>::zeros();
        for (i, (link, joint)) in self.links().iter().zip(self.joints()).enumerate() {
            let col = PARAMS_PER_LINK_WITH_FRICTION * i;
            out.fixed_rows_mut::<PARAMS_PER_LINK>(col).copy_from(&link.inertia.to_parameters());
            out[col + PARAMS_PER_LINK] = joint.friction.viscous;
            out[col + PARAMS_PER_LINK + 1] = joint.friction.coulomb;
        }
        out
    }

    /// Friction torques `fv qd + fc sign(qd)` (eq. 2.24), `sign(0) = 0`, the sign smoothed
    /// in each joint's velocity band ([`Friction::coulomb_sign`](crate::Friction::coulomb_sign)).
    pub fn friction_torques(&self, qd: &JointVector<N>) -> JointVector<N> {
        let mut out = JointVector::<N>::zeros();
        for (i, j) in self.joints().iter().enumerate() {
            out[i] = j.friction.viscous * qd[i] + j.friction.coulomb * j.friction.coulomb_sign(qd[i]);
        }
        out
    }
}

/// A link's regressor block moved from its coordinates about its origin to base
/// coordinates about the base origin: force rows rotate, moment rows rotate and gain
/// `p x F` (force transmission, thesis eq. 2.12).
#[inline]
fn to_base<const K: usize>(local: &SMatrix<f64, 6, K>, r: &Mat3, p: &Vec3) -> SMatrix<f64, 6, K> {
    let f = r * local.fixed_rows::<3>(0);
    let n = r * local.fixed_rows::<3>(3) + skew(p) * f;
    let mut out = SMatrix::<f64, 6, K>::zeros();
    out.fixed_rows_mut::<3>(0).copy_from(&f);
    out.fixed_rows_mut::<3>(3).copy_from(&n);
    out
}

/// The joint torque of a base-frame wrench `[F; M]` is `S · [M; F]` with the joint twist
/// `S = (w, v)`: as a row over `[F; M]`, `[vᵀ, wᵀ]`.
#[inline]
fn joint_row(s: &crate::spatial::Motion) -> SMatrix<f64, 1, 6> {
    SMatrix::<f64, 1, 6>::new(s.lin.x, s.lin.y, s.lin.z, s.ang.x, s.ang.y, s.ang.z)
}

/// 6 x 25 regressor of one link's water force about its origin in its own coordinates,
/// columns as [`crate::HYDRO_PARAMS_PER_LINK`]: buoyancy `[rho V, rho V c_b]` (only
/// gravity moves them), then the 21 added-mass entries.
type HydroBlock = SMatrix<f64, 6, { crate::HYDRO_PARAMS_PER_LINK }>;

impl<const N: usize> Chain<N> {
    /// Each link's water regressor in base coordinates about the base origin, and the
    /// joint twists: the hydrodynamic share of the base wrench is
    /// `sum_i blocks[i] psi_i` (drag excluded, see [`crate::hydro`]).
    fn hydro_blocks(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> ([HydroBlock; N], [crate::spatial::Motion; N]) {
        use crate::spatial::Motion;
        let motion = self.outward(q, qd, qdd, base);
        let poses = self.poses_from_motion(&motion);
        let mut blocks = [HydroBlock::zeros(); N];
        for i in 0..self.dof() {
            let m = &motion[i];
            let (r, p): &(Mat3, Vec3) = &poses[i];
            let g = r.tr_mul(&base.gravity);
            let u = r.tr_mul(&base.water_velocity);
            let mut local = HydroBlock::zeros();
            // The force the link needs: buoyancy's [rho V g; (rho V c_b) x g].
            local.fixed_view_mut::<3, 1>(0, 0).copy_from(&g);
            local.fixed_view_mut::<3, 3>(3, 1).copy_from(&(-skew(&g)));
            // Added mass: E a_r + v_r x* E v_r for each basis matrix E.
            let vr = Motion { ang: m.v.ang, lin: m.v.lin - u };
            let ar = Motion { ang: m.a.ang, lin: m.a.lin + g + m.v.ang.cross(&u) };
            for k in 0..crate::hydro::ADDED_MASS_PARAMS {
                let e = crate::hydro::added_mass_basis(k);
                let f = crate::hydro::apply(&e, &ar).add(&vr.cross_force(&crate::hydro::apply(&e, &vr)));
                local.fixed_view_mut::<3, 1>(0, 4 + k).copy_from(&f.lin);
                local.fixed_view_mut::<3, 1>(3, 4 + k).copy_from(&f.ang);
            }
            blocks[i] = to_base(&local, r, p);
        }
        (blocks, self.joint_twists_in_base(&poses))
    }

    /// Base-wrench regressor of the water (6 x P, `P = 25 N`): the buoyancy and added-mass
    /// share of the base wrench an arm in water adds to [`Chain::base_regressor`]'s is
    /// `Y_h psi` with `psi` from [`Chain::hydro_parameters`] (columns per link as
    /// [`crate::HYDRO_PARAMS_PER_LINK`]). Drag is not in it. Whether the chain is in
    /// water does not matter: the columns are the same.
    pub fn hydro_base_regressor<const P: usize>(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> SMatrix<f64, 6, P> {
        const { assert!(P == crate::HYDRO_PARAMS_PER_LINK * N, "P must be 25 * N") };
        self.stack_base(&self.hydro_blocks(q, qd, qdd, base).0)
    }

    /// Joint-torque regressor of the water (N x P, `P = 25 N`), the counterpart of
    /// [`Chain::joint_regressor`]: row `j` sees links `i >= j`.
    pub fn hydro_joint_regressor<const P: usize>(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base: &BaseMotion,
    ) -> SMatrix<f64, N, P> {
        const { assert!(P == crate::HYDRO_PARAMS_PER_LINK * N, "P must be 25 * N") };
        let (blocks, twists) = self.hydro_blocks(q, qd, qdd, base);
        self.stack_joints(&blocks, &twists)
    }

    /// The water parameters `psi` (`P = 25 N`, per link [`crate::LinkHydro::parameters`]
    /// at the chain's water density; zero in air).
    pub fn hydro_parameters<const P: usize>(&self) -> SVector<f64, P> {
        const { assert!(P == crate::HYDRO_PARAMS_PER_LINK * N, "P must be 25 * N") };
        let mut out = SVector::<f64, P>::zeros();
        if let Some(w) = self.water() {
            for (i, h) in self.link_hydro().iter().enumerate() {
                out.fixed_rows_mut::<{ crate::HYDRO_PARAMS_PER_LINK }>(crate::HYDRO_PARAMS_PER_LINK * i)
                    .copy_from(&h.parameters(w.density));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// The fused base-frame block equals the textbook one (local block, then moved to the
    /// base), and the torque projection equals the twist row times the block.
    #[test]
    fn base_block_equals_the_local_block_moved_to_the_base() {
        let mut rng = kraken_testkit::Rng::new(21);
        let mut next = move || rng.uniform(-2.0, 2.0);
        for _ in 0..100 {
            let mut v = || Vec3::new(next(), next(), next());
            let (w, wd, a, p, e) = (v(), v(), v(), v(), v());
            let r = *Rotation3::from_euler_angles(e.x, e.y, e.z).matrix();
            let fused = base_block(&w, &wd, &a, &r, &p);
            let reference = to_base(&link_block(&w, &wd, &a), &r, &p);
            assert!((fused - reference).abs().max() < 1e-13, "{fused} vs {reference}");
            let twist = crate::spatial::Motion { ang: v(), lin: v() };
            let row = joint_row(&twist) * reference;
            for (k, x) in project(&twist, &fused).iter().enumerate() {
                assert!((x - row[k]).abs() < 1e-13);
            }
        }
    }
}
