//! The joint torques of the phase: the running mode's law (one file per law, the null
//! space of a redundant arm its own), and what the laws share: the PD loop, the soft
//! limits, the anchor.

mod cartesian_admittance;
mod impedance;
mod joint_admittance;
mod null_space;
mod position;

pub use null_space::{LIMIT_WEIGHT, NULL_RETURN_S};

use super::sample::Interaction;
use super::{Controller, Mode, Phase};
#[cfg(doc)]
use super::{ControllerConfig, CycleSample};
use crate::cartesian::CartesianAxes;
use crate::contact::Contact;
use crate::external::ExternalEstimate;
use crate::interaction::{Anchor, InteractionPoint, REANCHOR_M};
use crate::trajectory::Setpoint;
use kraken_dynamics::{BaseMotion, Jacobian, JointVector, ToolKinematics, Vec3};

impl<const N: usize> Controller<N> {
    /// The joint torques of the phase: the mode's law while running, nothing with the
    /// drives off or before the first reading, else the PD holding the held position.
    pub(super) fn control_law(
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

    /// The running mode's law, at the trajectory's set-point of this cycle.
    fn run(
        &mut self,
        mode: Mode,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        est: &ExternalEstimate<N>,
        seen: &Interaction,
    ) -> JointVector<N> {
        let sp = self.trajectory.at(self.time_s - self.run_start_s);
        match mode {
            Mode::Position => self.position_law(&sp, q, qd),
            Mode::JointAdmittance => self.joint_admittance_law(&sp, q, qd, est),
            Mode::CartesianAdmittance => self.cartesian_admittance_law(&sp, q, qd, tool, est, seen),
            Mode::Impedance => self.impedance_law(&sp, q, qd, tool, seen),
        }
    }

    /// The anchor's kinematics at joints `q`. The anchor is on a link of the chain (the
    /// tool's, or a located contact's, checked against the chain by `set_surface`); only a
    /// chain without joints has none, and then, as `tool_kinematics`, the frame itself with
    /// no Jacobian.
    fn anchor_kinematics(&self, q: &JointVector<N>) -> ToolKinematics<N> {
        let (link, frame) = (self.anchor.link, self.anchor.frame());
        self.chain
            .frame_kinematics(q, link, &frame)
            .unwrap_or(ToolKinematics { pose: frame, jacobian: Jacobian::zeros() })
    }

    /// PD with gravity compensation: `tau = Kp (q_d - q) + Kd (qd_d - qd) + g(q)`, plus,
    /// with [`ControllerConfig::inertia_feedforward`], the model's inertial torques along
    /// the reference (the RNEA at `q`, `qd_d`, `qdd_d` without gravity) and its friction
    /// at `qd_d`.
    pub(super) fn pd(&self, sp: &Setpoint<N>, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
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
    fn update_anchor(&mut self, q: &JointVector<N>, contact: &Contact) -> bool {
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

    /// The law controls the anchor's orientation too: the axes are the pose and the anchor
    /// is the tool (a contact is a point: its law is translational).
    fn pose_at_anchor(&self) -> bool {
        self.axes == CartesianAxes::Pose && self.anchor == Anchor::tool(&self.chain)
    }

    /// The PD loop on the commanded reference, each joint's reference first clamped into
    /// its soft limits (at rest there: its speed and acceleration zeroed), flagged in
    /// [`CycleSample::soft_limited`].
    fn track_within_soft_limits(&mut self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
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
}
