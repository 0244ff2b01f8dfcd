//! The position law: the PD loop follows the trajectory, within the soft limits.

use super::super::Controller;
use crate::trajectory::Setpoint;
use kraken_dynamics::JointVector;

impl<const N: usize> Controller<N> {
    /// Follow the trajectory's set-point `sp` with the PD loop.
    pub(super) fn position_law(
        &mut self,
        sp: &Setpoint<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> JointVector<N> {
        self.q_cmd = JointVector::from(sp.q);
        self.qd_cmd = JointVector::from(sp.qd);
        self.qdd_cmd = JointVector::from(sp.qdd);
        self.track_within_soft_limits(q, qd)
    }
}
