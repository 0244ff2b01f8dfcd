//! The joint admittance law: each joint's reference yields to its external torque.

use super::super::Controller;
use crate::external::ExternalEstimate;
use crate::trajectory::Setpoint;
use kraken_dynamics::JointVector;

impl<const N: usize> Controller<N> {
    /// The trajectory's set-point `sp` plus each joint's admittance offset under its
    /// external torque, through the PD loop; with
    /// [`ControllerConfig::force_feedforward`](super::super::ControllerConfig::force_feedforward)
    /// that share of the external torques fed to the motors.
    pub(super) fn joint_admittance_law(
        &mut self,
        sp: &Setpoint<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        est: &ExternalEstimate<N>,
    ) -> JointVector<N> {
        let dt = self.cfg.dt_s;
        let tau: [f64; N] = core::array::from_fn(|j| est.tau_ext[j]);
        let (x, xd, xdd) = self.joint.step(&tau, dt);
        self.q_cmd = JointVector::from_fn(|j, _| sp.q[j] + x[j]);
        self.qd_cmd = JointVector::from_fn(|j, _| sp.qd[j] + xd[j]);
        self.qdd_cmd = JointVector::from_fn(|j, _| sp.qdd[j] + xdd[j]);
        self.track_within_soft_limits(q, qd) - est.tau_ext * self.cfg.force_feedforward
    }
}
