//! The joint torques of the phase: the running mode's law, and the PD loop they share.

use super::sample::Interaction;
use super::{Controller, Mode, Phase};
#[cfg(doc)]
use super::{ControllerConfig, CycleSample};
use crate::cartesian::{CartesianAxes, dls, dls_damped, manipulability, orientation_error, singular_damping};
use crate::contact::Contact;
use crate::external::ExternalEstimate;
use crate::interaction::{Anchor, DISTAL_RETURN_S, InteractionPoint, REANCHOR_M};
use crate::trajectory::Setpoint;
use kraken_dynamics::{BaseMotion, Chain, Jacobian, JointVector, ToolKinematics, Vec3};
use nalgebra::{Rotation3, SVector};

/// Time constant (s) with which the command follows the null space's reference within the
/// null space (a posture far from the start is approached, not jumped to).
pub const NULL_RETURN_S: f64 = 0.05;

/// Weight of a joint held at the edge of its limit zone in the null-space step, against 1
/// for the others ([`ControllerConfig::null_limit_zone_rad`]): it keeps its edge to within
/// about 1 % of what the posture asks of it.
pub const LIMIT_WEIGHT: f64 = 100.0;

impl<const N: usize> Controller<N> {
    /// The joint torques of the phase: the mode's law while running, nothing with the
    /// drives off or before the first reading, else the PD holding the held position.
    pub(in crate::cycle) fn control_law(
        &mut self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> JointVector<N> {
        match self.phase {
            Phase::Running(mode) => self.run(mode, q, qd, tool, est, seen),
            Phase::Fault => self.carry_out_stop(q, qd),
            Phase::Init => JointVector::zeros(),
            _ => {
                let sp = Setpoint::at_rest(self.hold_q);
                self.q_cmd = JointVector::from(sp.q);
                self.pd(&sp, q, qd)
            }
        }
    }

    pub(in crate::cycle) fn run(
        &mut self,
        mode: Mode,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> JointVector<N> {
        let contact = &seen.contact;
        let dt = self.cfg.dt_s;
        let sp = self.trajectory.at(self.time_s - self.run_start_s);
        let moved =
            matches!(mode, Mode::CartesianAdmittance | Mode::Impedance) && self.update_anchor(q, contact);
        let (link, frame) = (self.anchor.link, self.anchor.frame());
        // The anchor is on a link of the chain (the tool's, or a located contact's, checked
        // against the chain by `set_surface`); only a chain without joints has none, and
        // then, as `tool_kinematics`, the frame itself with no Jacobian.
        let at = |chain: &Chain<N>, q: &JointVector<N>| {
            chain
                .frame_kinematics(q, link, &frame)
                .unwrap_or(ToolKinematics { pose: frame, jacobian: Jacobian::zeros() })
        };
        match mode {
            Mode::Position => {
                self.q_cmd = JointVector::from(sp.q);
                self.qd_cmd = JointVector::from(sp.qd);
                self.qdd_cmd = JointVector::from(sp.qdd);
                self.track_within_soft_limits(q, qd)
            }
            Mode::JointAdmittance => {
                let tau: [f64; N] = core::array::from_fn(|j| est.tau_ext[j]);
                let (x, xd, xdd) = self.joint.step(&tau, dt);
                self.q_cmd = JointVector::from_fn(|j, _| sp.q[j] + x[j]);
                self.qd_cmd = JointVector::from_fn(|j, _| sp.qd[j] + xd[j]);
                self.qdd_cmd = JointVector::from_fn(|j, _| sp.qdd[j] + xdd[j]);
                self.track_within_soft_limits(q, qd) - est.tau_ext * self.cfg.force_feedforward
            }
            Mode::CartesianAdmittance => {
                // The anchor's target: where the trajectory puts it plus the admittance
                // offset (and at the tool, where the axes are the pose, its orientation
                // turned by the rotational offset); the joint command follows it by one
                // damped least-squares step per cycle.
                let traj = at(&self.chain, &JointVector::from(sp.q));
                let traj_qd = JointVector::from(sp.qd);
                // The trajectory's own joint motion goes into the command as it is (near a
                // singularity a least-squares step could not rebuild it from the tool's
                // motion); the step below corrects what the admittance adds.
                self.q_cmd += JointVector::from(sp.q) - self.traj_q_prev;
                self.traj_q_prev = JointVector::from(sp.q);
                let commanded = at(&self.chain, &self.q_cmd);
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
                let (step, adm_qd) = if self.pose_at_anchor() {
                    let (th, thd, _) = self.rotational.step(&moment, dt);
                    let r_target = Rotation3::new(Vec3::from(th)) * traj.pose.rotation;
                    let e_r = orientation_error(&r_target, &commanded.pose.rotation);
                    let e = SVector::<f64, 6>::from_fn(
                        |i, _| if i < 3 { target[i] - here[i] } else { e_r[i - 3] },
                    );
                    let v = SVector::<f64, 6>::from_fn(|i, _| if i < 3 { xd[i] } else { thd[i - 3] });
                    // Near a singularity the step is damped more (its gain in the lost
                    // direction bounded), so noise there does not throw the joints about.
                    let lambda2 = singular_damping(manipulability(&commanded.jacobian));
                    (
                        dls_damped(&commanded.jacobian, &e, lambda2),
                        dls_damped(&commanded.jacobian, &v, lambda2),
                    )
                } else {
                    (dls(&jv, &(target - here)), dls(&jv, &Vec3::from(xd)))
                };
                let mut qd_cmd = traj_qd + adm_qd;
                self.q_cmd += step;
                if self.pose_at_anchor() && self.redundant() {
                    // The null space: its admittance yields to the external joint torques the
                    // tool's task does not take, about the posture; the command moves there
                    // within the null space of the tool's Jacobian (the tool holds).
                    let j = &commanded.jacobian;
                    let jjt =
                        j * j.transpose() + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
                    if let Some(c) = jjt.cholesky() {
                        let null = nalgebra::SMatrix::<f64, N, N>::identity() - j.transpose() * c.solve(j);
                        let tau = null * self.proximal_push_torques(q, contact);
                        let (z, zd, _) = self.null.step(&core::array::from_fn(|i| tau[i]), dt);
                        let posture = self.cfg.posture.unwrap_or(sp.q);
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
                            let w_inv =
                                nalgebra::SMatrix::<f64, N, N>::from_diagonal(&weight.map(|w| 1.0 / w));
                            let jw = w_inv * j.transpose();
                            let a = j * jw + nalgebra::Matrix6::identity() * crate::cartesian::DLS_DAMPING;
                            a.cholesky().map_or(null * e, |c| e - jw * c.solve(&(j * e)))
                        };
                        self.q_cmd += step * back;
                        qd_cmd += null * JointVector::from(zd);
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
                        if self.anchor == Anchor::tool(&self.chain) { *tool } else { at(&self.chain, q) };
                    let load = self.yielded_torques(&here, &force, &moment, q, contact);
                    tau - load * self.cfg.force_feedforward
                } else {
                    tau
                }
            }
            Mode::Impedance => {
                // tau = g(q) + Jvᵀ (K (x_d - x) + D (xd_d - xd)) - D_joint qd at the anchor,
                // + Jwᵀ (K_r log(R_d Rᵀ) + D_r (w_d - w)) at the tool where the axes are the pose.
                let q_traj = JointVector::from(sp.q);
                let traj_qd = JointVector::from(sp.qd);
                let traj = at(&self.chain, &q_traj);
                let x_d = traj.position();
                self.equilibrium = x_d;
                let xd_d = traj.linear_jacobian() * traj_qd;
                self.q_cmd = q_traj;
                self.qd_cmd = traj_qd;
                self.qdd_cmd = JointVector::from(sp.qdd);
                let here = if self.anchor == Anchor::tool(&self.chain) { *tool } else { at(&self.chain, q) };
                let (x, jv) = (here.position(), here.linear_jacobian());
                let xd = jv * qd;
                let p = *self.impedance.step(dt);
                let f =
                    Vec3::from_fn(|i, _| p.stiffness[i] * (x_d[i] - x[i]) + p.damping[i] * (xd_d[i] - xd[i]));
                let mut tau = jv.transpose() * f - qd * p.joint_damping;
                if self.pose_at_anchor() {
                    let jw = here.angular_jacobian();
                    let e_r = orientation_error(&traj.pose.rotation, &here.pose.rotation);
                    let w_err = traj.angular_jacobian() * traj_qd - jw * qd;
                    let m = Vec3::from_fn(|i, _| {
                        p.rotational_stiffness[i] * e_r[i] + p.rotational_damping[i] * w_err[i]
                    });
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
        }
    }

    /// PD with gravity compensation: `tau = Kp (q_d - q) + Kd (qd_d - qd) + g(q)`, plus,
    /// with [`ControllerConfig::inertia_feedforward`], the model's inertial torques along
    /// the reference (the RNEA at `q`, `qd_d`, `qdd_d` without gravity) and its friction
    /// at `qd_d`.
    pub(in crate::cycle) fn pd(
        &self,
        sp: &Setpoint<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> JointVector<N> {
        // Not under admittance: its reference's acceleration carries the estimated force's
        // noise, which M(q) qdd_d would hand straight to the motors.
        let admittance =
            matches!(self.phase, Phase::Running(Mode::JointAdmittance | Mode::CartesianAdmittance));
        let gravity = if self.cfg.gravity_compensation { self.base.gravity } else { Vec3::zeros() };
        let mut tau = if self.cfg.inertia_feedforward && !admittance {
            // One RNEA for both: it is affine in the base's acceleration (gravity folded
            // in), so with gravity at the reference's rates it is g(q) plus the weightless
            // RNEA (in water too: buoyancy sees only gravity, added mass and drag only the
            // motion).
            let qd_d = JointVector::from(sp.qd);
            self.chain.rnea(q, &qd_d, &JointVector::from(sp.qdd), &BaseMotion::fixed(gravity))
                + self.chain.friction_torques(&qd_d)
        } else if self.cfg.gravity_compensation {
            // `q` is the measured joints: this cycle's workspace has g(q).
            self.gravity_q
        } else {
            JointVector::zeros()
        };
        for j in 0..self.chain.dof() {
            tau[j] += self.cfg.kp[j] * (sp.q[j] - q[j]) + self.cfg.kd[j] * (sp.qd[j] - qd[j]);
        }
        tau
    }

    /// Move the anchor to this cycle's contact when the law acts at the contact and one is
    /// located on another link or farther than [`REANCHOR_M`]; back to the tool when it
    /// acts at the tool. True when it moved.
    pub(in crate::cycle) fn update_anchor(&mut self, q: &JointVector<N>, contact: &Contact) -> bool {
        let next = match self.interaction {
            InteractionPoint::Tool => Anchor::tool(&self.chain),
            InteractionPoint::Contact if contact.is_located() => {
                let link_pose = self.chain.link_poses(q)[contact.link];
                let point = link_pose.inverse_transform_point(&contact.point.into()).coords;
                let near =
                    self.anchor.link == contact.link && (self.anchor.point - point).norm() <= REANCHOR_M;
                if near { self.anchor } else { Anchor { link: contact.link, point } }
            }
            InteractionPoint::Contact => self.anchor,
        };
        let moved = next != self.anchor;
        self.anchor = next;
        moved
    }

    /// The force and moment the Cartesian admittance yields to at the anchor. At the tool:
    /// where the axes are the position, the tool force that explains the external wrench
    /// best; where they are the pose, the whole external wrench taken to the tool (force,
    /// and moment about the tool point). At the contact: the located force (none while
    /// nothing is located).
    pub(in crate::cycle) fn anchor_wrench(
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

    /// Impedance's null space on a redundant arm: a joint-space spring and damper toward
    /// the posture (each joint's kept out of its limit zone), `N (K (q_p - q) - D qd)` with
    /// the null-space admittance's stiffness and damping per joint and the kinematic
    /// projector `N = I - J⁺J` of the tool's Jacobian at the measured joints (symmetric, so
    /// the same in torque space; not dynamically consistent: a little of it reaches the
    /// tool, which the tool's own stiffness takes). With the load fed forward
    /// ([`ControllerConfig::force_feedforward`]) the share of a push located before the last
    /// link that the tool's task would feel, `(I - N) J_cᵀ F`, is cancelled: the tool holds
    /// and the null space alone yields to it.
    pub(in crate::cycle) fn null_space_impedance(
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

    /// The joint torques of a push located before the last link, `J_cᵀ F` at the located
    /// point from the base sensor's force (which joint friction does not hide, unlike the
    /// motor torques); zero otherwise.
    pub(in crate::cycle) fn proximal_push_torques(
        &self,
        q: &JointVector<N>,
        contact: &Contact,
    ) -> JointVector<N> {
        if !(contact.is_located() && contact.link + 1 < self.chain.dof()) {
            return JointVector::zeros();
        }
        let point =
            self.chain.link_poses(q)[contact.link].inverse_transform_point(&contact.point.into()).coords;
        self.chain
            .point_jacobian(q, contact.link, &point)
            .map_or(JointVector::zeros(), |j| j.fixed_rows::<3>(0).transpose() * contact.force)
    }

    /// The joint torques of the load the Cartesian admittance yields to: its `force` and
    /// `moment` at the anchor (`here`, at the measured joints) through the anchor's
    /// Jacobian, plus, on a redundant arm, the push located before the last link that the
    /// null space yields to.
    pub(in crate::cycle) fn yielded_torques(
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

    /// More joints than the tool's pose needs: a null space to use.
    pub(in crate::cycle) fn redundant(&self) -> bool {
        self.axes == CartesianAxes::Pose && self.chain.dof() > 6
    }

    /// The law controls the anchor's orientation too: the axes are the pose and the anchor
    /// is the tool (a contact is a point: its law is translational).
    pub(in crate::cycle) fn pose_at_anchor(&self) -> bool {
        self.axes == CartesianAxes::Pose && self.anchor == Anchor::tool(&self.chain)
    }

    /// The PD loop on the commanded reference, each joint's reference first clamped into
    /// its soft limits (at rest there: its speed and acceleration zeroed), flagged in
    /// [`CycleSample::soft_limited`].
    pub(in crate::cycle) fn track_within_soft_limits(
        &mut self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> JointVector<N> {
        for j in 0..self.chain.dof() {
            let (lower, upper) = self.soft_bounds(j);
            let c = self.q_cmd[j];
            if c < lower || c > upper {
                self.q_cmd[j] = c.clamp(lower, upper);
                self.qd_cmd[j] = 0.0;
                self.qdd_cmd[j] = 0.0;
                self.soft_limited |= 1 << j;
            }
        }
        let sp = Setpoint {
            q: core::array::from_fn(|j| self.q_cmd[j]),
            qd: core::array::from_fn(|j| self.qd_cmd[j]),
            qdd: core::array::from_fn(|j| self.qdd_cmd[j]),
        };
        self.pd(&sp, q, qd)
    }

    /// Impedance has no reference to clamp: a joint pushed past a soft limit meets a wall,
    /// the position loop's stiffness from the soft limit, damped while it moves outwards.
    pub(in crate::cycle) fn soft_limit_push(
        &mut self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> JointVector<N> {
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
