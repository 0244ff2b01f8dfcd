//! Forward kinematics and geometric Jacobians.

use crate::chain::Chain;
use crate::rnea::DynamicsError;
use crate::spatial::Motion;
use crate::{Jacobian, JointVector, Mat3, Pose, Vec3};
use nalgebra::{Rotation3, Translation3};

/// The tool's pose and geometric Jacobian at one configuration, from one forward-kinematics
/// pass: the per-cycle kinematic workspace (Pinocchio's `Data` to the chain's `Model`) that
/// the controller computes once and hands to the estimator and the modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolKinematics<const N: usize> {
    /// Pose of the tool frame in the base frame.
    pub pose: Pose,
    /// Geometric Jacobian of the tool point, rows `[v; w]` in the base frame
    /// ([`Chain::point_jacobian`]'s convention).
    pub jacobian: Jacobian<N>,
}

impl<const N: usize> ToolKinematics<N> {
    /// The tool point in the base frame (m).
    pub fn position(&self) -> Vec3 {
        self.pose.translation.vector
    }

    /// The translational rows of the Jacobian: `v = Jv qd`, `tau = Jvᵀ F`.
    pub fn linear_jacobian(&self) -> nalgebra::SMatrix<f64, 3, N> {
        self.jacobian.fixed_rows::<3>(0).clone_owned()
    }

    /// The rotational rows: `w = Jw qd`, `tau = Jwᵀ M`.
    pub fn angular_jacobian(&self) -> nalgebra::SMatrix<f64, 3, N> {
        self.jacobian.fixed_rows::<3>(3).clone_owned()
    }
}

/// What a control cycle needs of the model at its measured joints, from one forward pass
/// ([`Chain::cycle_kinematics`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleKinematics<const N: usize> {
    /// The tool's pose and Jacobian.
    pub tool: ToolKinematics<N>,
    /// `g(q)`: the joint torques that hold the arm still against gravity (and, in water,
    /// its buoyancy), N·m.
    pub gravity_torques: JointVector<N>,
    /// Each joint's `(R, p)`, child in parent, for [`Chain::inverse_dynamics_in`].
    joints: [(Mat3, Vec3); N],
}

impl<const N: usize> CycleKinematics<N> {
    /// Joint `i`'s parent-to-child transform.
    #[inline]
    pub(crate) fn joint_xform(&self, i: usize) -> crate::spatial::Xform {
        let (r, p) = &self.joints[i];
        crate::spatial::Xform { e: r.transpose(), p: *p }
    }
}

impl<const N: usize> Chain<N> {
    /// Rotation (link to base coordinates) and origin (m, base frame) of every link frame,
    /// `T_0i = T_01(q_1) ... T_(i-1)i(q_i)`; entries past `dof` are the identity.
    pub(crate) fn link_pose_parts(&self, q: &JointVector<N>) -> [(Mat3, Vec3); N] {
        self.link_poses_from(&self.joint_pose_parts(q))
    }

    /// Each joint's `(R, p)`, child link in parent, at `q`; entries past `dof` the identity.
    fn joint_pose_parts(&self, q: &JointVector<N>) -> [(Mat3, Vec3); N] {
        let mut out = [(Mat3::identity(), Vec3::zeros()); N];
        for (i, c) in self.cache().iter().enumerate() {
            out[i] = c.pose_parts(q[i]);
        }
        out
    }

    /// The link poses in the base from the joints' `(R, p)`.
    fn link_poses_from(&self, joints: &[(Mat3, Vec3); N]) -> [(Mat3, Vec3); N] {
        let mut out = [(Mat3::identity(), Vec3::zeros()); N];
        let mut r = Mat3::identity();
        let mut p = Vec3::zeros();
        for (o, (ri, pi)) in out.iter_mut().zip(joints).take(self.dof()) {
            p += r * pi;
            r *= ri;
            *o = (r, p);
        }
        out
    }

    /// Link poses in the base frame from the parent-to-link transforms of an outward
    /// pass (so the joint transforms are not evaluated twice).
    #[inline]
    pub(crate) fn poses_from_motion(&self, motion: &[crate::rnea::LinkMotion; N]) -> [(Mat3, Vec3); N] {
        let mut out = [(Mat3::identity(), Vec3::zeros()); N];
        let mut r = Mat3::identity();
        let mut p = Vec3::zeros();
        for (m, o) in motion.iter().take(self.dof()).zip(out.iter_mut()) {
            p += r * m.x.p;
            r *= m.x.e.transpose();
            *o = (r, p);
        }
        out
    }

    /// Pose of every link frame in the base frame at joint positions `q` (rad / m).
    ///
    /// `poses[i]` maps link-`i` coordinates to base coordinates; entries past `dof` are
    /// the identity.
    pub fn link_poses(&self, q: &JointVector<N>) -> [Pose; N] {
        self.link_pose_parts(q)
            .map(|(r, p)| Pose::from_parts(Translation3::from(p), Rotation3::from_matrix_unchecked(r)))
    }

    /// Pose of the tool frame in the base frame.
    pub fn tool_pose(&self, q: &JointVector<N>) -> Pose {
        let last = match self.dof() {
            0 => Pose::identity(),
            n => self.link_poses(q)[n - 1],
        };
        last * self.tool()
    }

    /// Motion subspace of every joint in base coordinates, about the base origin: a unit
    /// twist `(w, v)` such that joint `j` moving at `qd_j` alone gives the link a velocity
    /// `v + w x p` at base point `p`.
    pub(crate) fn joint_twists_in_base(&self, poses: &[(Mat3, Vec3); N]) -> [Motion; N] {
        let mut out = [Motion::ZERO; N];
        for (j, c) in self.cache().iter().enumerate() {
            let (r, p) = &poses[j];
            let ang = r * c.s.ang;
            out[j] = Motion { ang, lin: r * c.s.lin + p.cross(&ang) };
        }
        out
    }

    /// Geometric Jacobian (6 x N) of a point fixed to `link`, given in that link's frame
    /// (m): rows `[vx, vy, vz, wx, wy, wz]` of the point's velocity and the link's angular
    /// velocity, both in the base frame, so that `[v; w] = J qd` and `tau = Jᵀ [F; M]`
    /// for a force `F` at the point and a moment `M` (base frame). Columns of joints past
    /// `link` are zero.
    ///
    /// # Errors
    /// [`DynamicsError::NoSuchLink`] when `link >= dof`.
    pub fn point_jacobian(
        &self,
        q: &JointVector<N>,
        link: usize,
        point_in_link: &Vec3,
    ) -> Result<Jacobian<N>, DynamicsError> {
        let frame = Pose::translation(point_in_link.x, point_in_link.y, point_in_link.z);
        self.frame_kinematics(q, link, &frame).map(|k| k.jacobian)
    }

    /// Jacobian of the tool-frame origin (see [`Chain::point_jacobian`]); zero for a
    /// chain without joints.
    pub fn tool_jacobian(&self, q: &JointVector<N>) -> Jacobian<N> {
        self.tool_kinematics(q).jacobian
    }

    /// The tool's pose and Jacobian ([`Self::tool_pose`], [`Self::tool_jacobian`]) from
    /// one forward-kinematics pass.
    pub fn tool_kinematics(&self, q: &JointVector<N>) -> ToolKinematics<N> {
        match self.dof() {
            0 => ToolKinematics { pose: *self.tool(), jacobian: Jacobian::zeros() },
            n => self.frame_kinematics_unchecked(q, n - 1, self.tool()),
        }
    }

    /// The pose and Jacobian of a frame fixed to `link` (`frame_in_link`, in that link's
    /// coordinates) from one forward-kinematics pass: [`Self::tool_kinematics`] for any
    /// point of the arm, such as a contact. Columns of joints past `link` are zero.
    ///
    /// # Errors
    /// [`DynamicsError::NoSuchLink`] when `link >= dof`.
    pub fn frame_kinematics(
        &self,
        q: &JointVector<N>,
        link: usize,
        frame_in_link: &Pose,
    ) -> Result<ToolKinematics<N>, DynamicsError> {
        if link >= self.dof() {
            return Err(DynamicsError::NoSuchLink { link, dof: self.dof() });
        }
        Ok(self.frame_kinematics_unchecked(q, link, frame_in_link))
    }

    fn frame_kinematics_unchecked(&self, q: &JointVector<N>, link: usize, frame: &Pose) -> ToolKinematics<N> {
        let poses = self.link_pose_parts(q);
        let (r, p) = &poses[link];
        let link_pose = Pose::from_parts(Translation3::from(*p), Rotation3::from_matrix_unchecked(*r));
        let pose = link_pose * frame;
        let jacobian = self.jacobian_at(&poses, link, &pose.translation.vector);
        ToolKinematics { pose, jacobian }
    }

    fn jacobian_at(&self, poses: &[(Mat3, Vec3); N], link: usize, point: &Vec3) -> Jacobian<N> {
        jacobian_from_twists(&self.joint_twists_in_base(poses), link, point)
    }

    /// The tool's pose and Jacobian and the gravity torques `g(q)`
    /// ([`Chain::gravity_torques`], buoyancy included in water) from one forward pass: what
    /// a control cycle needs at its measured joints, for about the cost of
    /// [`Chain::tool_kinematics`] alone.
    ///
    /// `g(q)` is taken from the links' weights (less the water they displace) summed from
    /// the tip inward: joint `j` holds the wrench `[-M_j g; -H_j x g]` about the base origin,
    /// `M_j` and `H_j` the mass and first moment (base frame) of links `j..`, and its torque
    /// is that wrench on its twist. At rest, drag and added mass exert nothing.
    pub fn cycle_kinematics(&self, q: &JointVector<N>, gravity: &Vec3) -> CycleKinematics<N> {
        let n = self.dof();
        let joints = self.joint_pose_parts(q);
        if n == 0 {
            return CycleKinematics {
                tool: ToolKinematics { pose: *self.tool(), jacobian: Jacobian::zeros() },
                gravity_torques: JointVector::zeros(),
                joints,
            };
        }
        let poses = self.link_poses_from(&joints);
        let twists = self.joint_twists_in_base(&poses);
        let (r, p) = &poses[n - 1];
        let pose =
            Pose::from_parts(Translation3::from(*p), Rotation3::from_matrix_unchecked(*r)) * self.tool();
        let jacobian = jacobian_from_twists(&twists, n - 1, &pose.translation.vector);
        let density = self.wet().map_or(0.0, |(d, _)| d);
        let (mut mass, mut moment) = (0.0, Vec3::zeros());
        let mut gravity_torques = JointVector::<N>::zeros();
        for j in (0..n).rev() {
            let (link, hydro) = (&self.links()[j].inertia, &self.link_hydro()[j]);
            let displaced = density * hydro.volume;
            let (r, p) = &poses[j];
            mass += link.mass - displaced;
            moment += p * (link.mass - displaced) + r * (link.first_moment() - hydro.centre * displaced);
            let (force, torque) = (-gravity * mass, -moment.cross(gravity));
            gravity_torques[j] = twists[j].ang.dot(&torque) + twists[j].lin.dot(&force);
        }
        CycleKinematics { tool: ToolKinematics { pose, jacobian }, gravity_torques, joints }
    }
}

/// The geometric Jacobian of `point` (base frame) on `link` from the joint twists in base
/// coordinates: columns past `link` are zero.
fn jacobian_from_twists<const N: usize>(twists: &[Motion; N], link: usize, point: &Vec3) -> Jacobian<N> {
    let mut jac = Jacobian::<N>::zeros();
    for (j, t) in twists.iter().enumerate().take(link + 1) {
        let v = t.lin + t.ang.cross(point);
        jac.fixed_view_mut::<3, 1>(0, j).copy_from(&v);
        jac.fixed_view_mut::<3, 1>(3, j).copy_from(&t.ang);
    }
    jac
}
