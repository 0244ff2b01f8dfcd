//! The null space of a redundant arm's tool pose under Cartesian admittance at the tool:
//! its admittance step, and the joint torques of a push located before the last link.

use super::super::Controller;
#[cfg(doc)]
use super::super::ControllerConfig;
use crate::cartesian::CartesianAxes;
use crate::contact::Contact;
use kraken_dynamics::{Jacobian, JointVector};

/// Time constant (s) with which the command follows the null space's reference within the
/// null space (a posture far from the start is approached, not jumped to).
pub const NULL_RETURN_S: f64 = 0.05;

/// Weight of a joint held at the edge of its limit zone in the null-space step, against 1
/// for the others ([`ControllerConfig::null_limit_zone_rad`]): it keeps its edge to within
/// about 1 % of what the posture asks of it.
pub const LIMIT_WEIGHT: f64 = 100.0;

impl<const N: usize> Controller<N> {
    /// One cycle of the null space on a redundant arm: its admittance yields to the
    /// external joint torques the tool's task does not take (a push located before the
    /// last link), about the posture (`trajectory_q` without one), and the command moves
    /// toward there within the null space of `j`, the tool's Jacobian at the commanded
    /// joints (the tool holds). Returns the null space's joint rates, to add to the
    /// commanded ones; `None`, nothing moved, when the damped `J Jᵀ` has no Cholesky factor.
    pub(super) fn null_space_step(
        &mut self,
        j: &Jacobian<N>,
        q: &JointVector<N>,
        contact: &Contact,
        trajectory_q: &[f64; N],
        dt: f64,
    ) -> Option<JointVector<N>> {
        let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
        let c = jjt.cholesky()?;
        let null = nalgebra::SMatrix::<f64, N, N>::identity() - j.transpose() * c.solve(j);
        let tau = null * self.proximal_push_torques(q, contact);
        let (z, zd, _) = self.null.step(&core::array::from_fn(|i| tau[i]), dt);
        let posture = self.cfg.posture.unwrap_or(*trajectory_q);
        // Joint-limit avoidance: the reference stays out of each joint's
        // zone inside its soft limits (at most half the soft range: the
        // middle of a narrow joint), and a joint held at the zone's edge
        // weighs LIMIT_WEIGHT times the others in the null-space step (the
        // weighted least-squares motion in the null space toward the
        // reference; with equal weights the projection): the others give way.
        let mut weight = JointVector::<N>::from_element(1.0);
        let reference = JointVector::from_fn(|i, _| {
            let (lower, upper) = self.soft_bounds(i);
            let zone = self.cfg.null_limit_zone_rad.min(0.5 * (upper - lower));
            let wanted = posture[i] + z[i];
            let r = wanted.clamp(lower + zone, upper - zone);
            if r != wanted {
                weight[i] = LIMIT_WEIGHT;
            }
            r
        });
        let back = 1.0 - libm::exp(-dt / NULL_RETURN_S);
        let e = reference - self.q_cmd;
        let step = if weight.iter().all(|&w| w == 1.0) {
            null * e
        } else {
            // min (e - s)ᵀ W (e - s) with J s = 0: s = (I - W⁻¹Jᵀ(J W⁻¹ Jᵀ)⁻¹ J) e,
            // damped as the projector.
            let w_inv = nalgebra::SMatrix::<f64, N, N>::from_diagonal(&weight.map(|w| 1.0 / w));
            let jw = w_inv * j.transpose();
            let a = j * jw + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
            a.cholesky().map_or(null * e, |c| e - jw * c.solve(&(j * e)))
        };
        self.q_cmd += step * back;
        Some(null * JointVector::from(zd))
    }

    /// The joint torques of a push located before the last link, `J_cᵀ F` at the located
    /// point from the base sensor's force (which joint friction does not hide, unlike the
    /// motor torques); zero otherwise.
    pub(super) fn proximal_push_torques(&self, q: &JointVector<N>, contact: &Contact) -> JointVector<N> {
        if !(contact.is_located() && contact.link + 1 < self.chain.dof()) {
            return JointVector::zeros();
        }
        let point =
            self.chain.link_poses(q)[contact.link].inverse_transform_point(&contact.point.into()).coords;
        self.chain
            .point_jacobian(q, contact.link, &point)
            .map_or(JointVector::zeros(), |j| j.fixed_rows::<3>(0).transpose() * contact.force)
    }

    /// More joints than the tool's pose needs: a null space to use.
    pub(super) fn redundant(&self) -> bool {
        self.axes == CartesianAxes::Pose && self.chain.dof() > 6
    }
}
