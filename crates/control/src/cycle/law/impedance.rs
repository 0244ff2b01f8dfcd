//! The Cartesian impedance law: torque from the anchor's motion error, no position loop;
//! its null space on a redundant arm, and the soft limits' wall.

use super::super::Controller;
use super::super::sample::Interaction;
use crate::cartesian::orientation_error;
use crate::contact::Contact;
use crate::interaction::Anchor;
use crate::trajectory::Setpoint;
use kraken_dynamics::{JointVector, ToolKinematics, Vec3};

impl<const N: usize> Controller<N> {
    /// Impedance at the anchor toward where the trajectory's set-point `sp` puts it (and
    /// its orientation, at the tool where the axes are the pose), plus gravity, the null
    /// space on a redundant arm, and the soft limits' wall.
    pub(super) fn impedance_law(
        &mut self,
        sp: &Setpoint<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        seen: &Interaction,
    ) -> JointVector<N> {
        let contact = &seen.contact;
        let dt = self.cfg.dt_s;
        self.update_anchor(q, contact);
        let link = self.anchor.link;
        // tau = g(q) + Jvᵀ (K (x_d - x) + D (xd_d - xd)) - D_joint qd at the anchor,
        // + Jwᵀ (K_r log(R_d Rᵀ) + D_r (w_d - w)) at the tool where the axes are the pose.
        let q_traj = JointVector::from(sp.q);
        let traj_qd = JointVector::from(sp.qd);
        let traj = self.anchor_kinematics(&q_traj);
        let x_d = traj.position();
        self.equilibrium = x_d;
        let xd_d = traj.linear_jacobian() * traj_qd;
        self.q_cmd = q_traj;
        self.qd_cmd = traj_qd;
        self.qdd_cmd = JointVector::from(sp.qdd);
        let here = if self.anchor == Anchor::tool(&self.chain) { *tool } else { self.anchor_kinematics(q) };
        let (x, jv) = (here.position(), here.linear_jacobian());
        let xd = jv * qd;
        let p = *self.impedance.step(dt);
        let f = Vec3::from_fn(|i, _| p.stiffness[i] * (x_d[i] - x[i]) + p.damping[i] * (xd_d[i] - xd[i]));
        let mut tau = jv.transpose() * f - qd * p.joint_damping;
        if self.pose_at_anchor() {
            let jw = here.angular_jacobian();
            let e_r = orientation_error(&traj.pose.rotation, &here.pose.rotation);
            let w_err = traj.angular_jacobian() * traj_qd - jw * qd;
            let m =
                Vec3::from_fn(|i, _| p.rotational_stiffness[i] * e_r[i] + p.rotational_damping[i] * w_err[i]);
            tau += jw.transpose() * m;
            if self.redundant() {
                tau += self.null_space_impedance(&here, q, qd, &sp.q, contact, dt);
            }
        }
        // The joints past the anchor's link: the position loop holds their trajectory.
        for j in link + 1..self.chain.dof() {
            tau[j] += self.cfg.kp[j] * (sp.q[j] - q[j]) + self.cfg.kd[j] * (sp.qd[j] - qd[j]);
        }
        tau += self.gravity_q;
        tau + self.soft_limit_push(q, qd)
    }

    /// Impedance's null space on a redundant arm: a joint-space spring and damper toward
    /// the posture (each joint's kept out of its limit zone), `N (K (q_p - q) - D qd)` with
    /// the null-space admittance's stiffness and damping per joint and the kinematic
    /// projector `N = I - J⁺J` of the tool's Jacobian at the measured joints (symmetric, so
    /// the same in torque space; not dynamically consistent: a little of it reaches the
    /// tool, which the tool's own stiffness takes). With the load fed forward
    /// ([`ControllerConfig::force_feedforward`]) the share of a push located before the last
    /// link that the tool's task would feel, `(I - N) J_cᵀ F`, is cancelled: the tool holds
    /// and the null space alone yields to it.
    fn null_space_impedance(
        &mut self,
        here: &ToolKinematics<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        trajectory_q: &[f64; N],
        contact: &Contact,
        dt: f64,
    ) -> JointVector<N> {
        // The gains ramp as in admittance (its state stays at rest: no force drives it).
        self.null.step(&[0.0; N], dt);
        let p = *self.null.params();
        let j = &here.jacobian;
        let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
        let Some(c) = jjt.cholesky() else { return JointVector::zeros() };
        let null = nalgebra::SMatrix::<f64, N, N>::identity() - j.transpose() * c.solve(j);
        let posture = self.cfg.posture.unwrap_or(*trajectory_q);
        let spring = JointVector::from_fn(|i, _| {
            let (lower, upper) = self.soft_bounds(i);
            let zone = self.cfg.null_limit_zone_rad.min(0.5 * (upper - lower));
            let target = posture[i].clamp(lower + zone, upper - zone);
            p[i].stiffness * (target - q[i]) - p[i].damping() * qd[i]
        });
        let mut tau = null * spring;
        if self.cfg.force_feedforward > 0.0 {
            let push = self.proximal_push_torques(q, contact);
            tau -= (push - null * push) * self.cfg.force_feedforward;
        }
        tau
    }

    /// Impedance has no reference to clamp: a joint pushed past a soft limit meets a wall,
    /// the position loop's stiffness from the soft limit, damped while it moves outwards.
    fn soft_limit_push(&mut self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        let mut tau = JointVector::zeros();
        for j in 0..self.chain.dof() {
            let (lower, upper) = self.soft_bounds(j);
            let (past, outward) = if q[j] > upper {
                (q[j] - upper, qd[j].max(0.0))
            } else if q[j] < lower {
                (q[j] - lower, qd[j].min(0.0))
            } else {
                continue;
            };
            tau[j] = -self.cfg.kp[j] * past - self.cfg.kd[j] * outward;
            self.soft_limited |= 1 << j;
        }
        tau
    }
}
