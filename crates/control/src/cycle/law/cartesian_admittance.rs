//! The Cartesian admittance law: the anchor (the tool or the located contact) yields to
//! the external force (and, at the tool where the axes are the pose, moment), the joint
//! command following it by one damped least-squares step per cycle.

use super::super::Controller;
use super::super::sample::Interaction;
use crate::cartesian::{CartesianAxes, dls, dls_damped, manipulability, orientation_error, singular_damping};
use crate::contact::Contact;
use crate::external::ExternalEstimate;
use crate::interaction::{Anchor, DISTAL_RETURN_S, InteractionPoint};
use crate::trajectory::Setpoint;
use kraken_dynamics::{JointVector, ToolKinematics, Vec3};
use nalgebra::{Rotation3, SVector};

impl<const N: usize> Controller<N> {
    /// Cartesian admittance toward where the trajectory's set-point `sp` puts the anchor,
    /// through the PD loop; on a redundant arm the null space yields to a push located
    /// before the last link, and the joints past the anchor's link return to the
    /// trajectory.
    pub(super) fn cartesian_admittance_law(
        &mut self,
        sp: &Setpoint<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> JointVector<N> {
        let contact = &seen.contact;
        let dt = self.cfg.dt_s;
        let moved = self.update_anchor(q, contact);
        let link = self.anchor.link;
        // The anchor's target: where the trajectory puts it plus the admittance
        // offset (and at the tool, where the axes are the pose, its orientation
        // turned by the rotational offset); the joint command follows it by one
        // damped least-squares step per cycle.
        let traj = self.anchor_kinematics(&JointVector::from(sp.q));
        let traj_qd = JointVector::from(sp.qd);
        // The trajectory's own joint motion goes into the command as it is (near a
        // singularity a least-squares step could not rebuild it from the tool's
        // motion); the step below corrects what the admittance adds.
        self.q_cmd += JointVector::from(sp.q) - self.traj_q_prev;
        self.traj_q_prev = JointVector::from(sp.q);
        let commanded = self.anchor_kinematics(&self.q_cmd);
        let (here, jv) = (commanded.position(), commanded.linear_jacobian());
        if moved {
            // The new point's own offset and rate: the command does not jump.
            let x = here - traj.position();
            let xd = jv * self.qd_cmd - traj.linear_jacobian() * traj_qd;
            self.cartesian.set_state([x.x, x.y, x.z], [xd.x, xd.y, xd.z]);
        }
        let (force, moment) = self.anchor_wrench(tool, est, seen);
        let (x, xd, _) = self.cartesian.step(&force, dt);
        self.equilibrium = traj.position();
        let target = traj.position() + Vec3::from(x);
        // The rates: the trajectory's joints, plus the admittance's own.
        let (step, adm_qd) = self.admittance_step(&commanded, &traj, target, xd, &moment, dt);
        let mut qd_cmd = traj_qd + adm_qd;
        self.q_cmd += step;
        if self.pose_at_anchor() && self.redundant() {
            // The null space: its admittance yields to the external joint torques the
            // tool's task does not take, about the posture; the command moves there
            // within the null space of the tool's Jacobian (the tool holds).
            if let Some(null_qd) = self.null_space_step(&commanded.jacobian, q, contact, &sp.q, dt) {
                qd_cmd += null_qd;
            }
        }
        // The joints past the anchor's link do not move it: back to the trajectory.
        let back = 1.0 - libm::exp(-dt / DISTAL_RETURN_S);
        for j in link + 1..self.chain.dof() {
            self.q_cmd[j] += back * (sp.q[j] - self.q_cmd[j]);
            qd_cmd[j] = sp.qd[j] + (sp.q[j] - self.q_cmd[j]) / DISTAL_RETURN_S;
        }
        self.qdd_cmd = (qd_cmd - self.qd_cmd) / dt;
        self.qd_cmd = qd_cmd;
        // The clamp acts on the integrated command itself: no wind-up past the limit.
        let tau = self.track_within_soft_limits(q, qd);
        if self.cfg.force_feedforward > 0.0 {
            let here =
                if self.anchor == Anchor::tool(&self.chain) { *tool } else { self.anchor_kinematics(q) };
            let load = self.yielded_torques(&here, &force, &moment, q, contact);
            tau - load * self.cfg.force_feedforward
        } else {
            tau
        }
    }

    /// One damped least-squares step of the commanded joints (the anchor's kinematics
    /// there: `commanded`) toward `target`, and the joint rates of the admittance's own
    /// rate `xd`; where the law controls the anchor's orientation, the trajectory's (`traj`)
    /// turned by the rotational admittance's offset under `moment` too.
    fn admittance_step(
        &mut self,
        commanded: &ToolKinematics<N>,
        traj: &ToolKinematics<N>,
        target: Vec3,
        xd: [f64; 3],
        moment: &[f64; 3],
        dt: f64,
    ) -> (JointVector<N>, JointVector<N>) {
        let (here, jv) = (commanded.position(), commanded.linear_jacobian());
        if self.pose_at_anchor() {
            let (th, thd, _) = self.rotational.step(moment, dt);
            let r_target = Rotation3::new(Vec3::from(th)) * traj.pose.rotation;
            let e_r = orientation_error(&r_target, &commanded.pose.rotation);
            let e = SVector::<f64, 6>::from_fn(|i, _| if i < 3 { target[i] - here[i] } else { e_r[i - 3] });
            let v = SVector::<f64, 6>::from_fn(|i, _| if i < 3 { xd[i] } else { thd[i - 3] });
            // Near a singularity the step is damped more (its gain in the lost
            // direction bounded), so noise there does not throw the joints about.
            let lambda2 = singular_damping(manipulability(&commanded.jacobian));
            (dls_damped(&commanded.jacobian, &e, lambda2), dls_damped(&commanded.jacobian, &v, lambda2))
        } else {
            (dls(&jv, &(target - here)), dls(&jv, &Vec3::from(xd)))
        }
    }

    /// The force and moment the Cartesian admittance yields to at the anchor. At the tool:
    /// where the axes are the position, the tool force that explains the external wrench
    /// best; where they are the pose, the whole external wrench taken to the tool (force,
    /// and moment about the tool point). At the contact: the located force (none while
    /// nothing is located).
    fn anchor_wrench(
        &self,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> ([f64; 3], [f64; 3]) {
        let contact = &seen.contact;
        match self.interaction {
            // A redundant arm holds its tool against a push located before its last link:
            // the null space yields to it (`null_space`).
            InteractionPoint::Tool
                if self.redundant() && contact.is_located() && contact.link + 1 < self.chain.dof() =>
            {
                ([0.0; 3], [0.0; 3])
            }
            InteractionPoint::Tool if self.axes == CartesianAxes::Pose => {
                let f = Vec3::new(seen.wrench[0], seen.wrench[1], seen.wrench[2]);
                let m = Vec3::new(seen.wrench[3], seen.wrench[4], seen.wrench[5]) - tool.position().cross(&f);
                ([f.x, f.y, f.z], [m.x, m.y, m.z])
            }
            InteractionPoint::Tool => ([est.tool_force.x, est.tool_force.y, est.tool_force.z], [0.0; 3]),
            InteractionPoint::Contact if contact.is_located() && contact.link == self.anchor.link => {
                ([contact.force.x, contact.force.y, contact.force.z], [0.0; 3])
            }
            InteractionPoint::Contact => ([0.0; 3], [0.0; 3]),
        }
    }

    /// The joint torques of the load the Cartesian admittance yields to: its `force` and
    /// `moment` at the anchor (`here`, at the measured joints) through the anchor's
    /// Jacobian, plus, on a redundant arm, the push located before the last link that the
    /// null space yields to.
    fn yielded_torques(
        &self,
        here: &ToolKinematics<N>,
        force: &[f64; 3],
        moment: &[f64; 3],
        q: &JointVector<N>,
        contact: &Contact,
    ) -> JointVector<N> {
        let mut tau = here.linear_jacobian().transpose() * Vec3::from(*force);
        if self.pose_at_anchor() {
            tau += here.angular_jacobian().transpose() * Vec3::from(*moment);
            if self.redundant() {
                tau += self.proximal_push_torques(q, contact);
            }
        }
        tau
    }
}
