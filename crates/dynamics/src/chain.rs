//! The serial chain: joints, links, the tool, and the per-joint data the recursions use.

use crate::hydro::{HydroError, LinkHydro, Water};
use crate::inertia::{PARAMS_PER_LINK, SpatialInertia};
use crate::name::{Name, NameTooLong};
use crate::spatial::{Motion, Xform, skew};
use crate::{JointVector, Mat3, Pose, RigidInertia, Vec3};
use nalgebra::{SVector, Unit};

/// How a joint moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum JointKind {
    /// Rotation about the axis by `q + offset` (rad).
    #[default]
    Revolute,
    /// Translation along the axis by `q + offset` (m).
    Prismatic,
}

/// Joint limits (rad, rad/s, N·m for revolute joints; m, m/s, N for prismatic).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lowest position.
    pub lower: f64,
    /// Highest position.
    pub upper: f64,
    /// Largest speed magnitude.
    pub velocity: f64,
    /// Largest torque (or force) magnitude.
    pub effort: f64,
}

impl JointLimits {
    /// No limits.
    pub const NONE: JointLimits = JointLimits {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        effort: f64::INFINITY,
    };
}

impl Default for JointLimits {
    fn default() -> Self {
        Self::NONE
    }
}

/// Why a joint's limits are physically impossible ([`JointLimits::check`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LimitError {
    /// A NaN limit.
    #[error("a limit is NaN")]
    NaN,
    /// `lower` above `upper`, `lower = +inf` or `upper = -inf`: no position satisfies them.
    #[error("the lower position limit is above the upper one")]
    EmptyRange,
    /// A speed limit below zero.
    #[error("the velocity limit is negative")]
    NegativeVelocity,
    /// A torque (or force) limit below zero.
    #[error("the effort limit is negative")]
    NegativeEffort,
}

impl JointLimits {
    /// Check that some motion satisfies the limits: none NaN, `lower <= upper` (a position
    /// limit may be infinite on its own side only), velocity and effort `>= 0` (`+inf` for
    /// none). The cycle clamps with them (`clamp(-effort, effort)` panics for a negative
    /// effort), so a chain holds only limits that pass.
    ///
    /// # Errors
    /// The first [`LimitError`].
    pub fn check(&self) -> Result<(), LimitError> {
        let all = [self.lower, self.upper, self.velocity, self.effort];
        if all.iter().any(|v| v.is_nan()) {
            return Err(LimitError::NaN);
        }
        if self.lower > self.upper || self.lower == f64::INFINITY || self.upper == f64::NEG_INFINITY {
            return Err(LimitError::EmptyRange);
        }
        if self.velocity < 0.0 {
            return Err(LimitError::NegativeVelocity);
        }
        if self.effort < 0.0 {
            return Err(LimitError::NegativeEffort);
        }
        Ok(())
    }
}

/// Joint friction: `tau_f = viscous qd + coulomb sign(qd)` (thesis eq. 2.24-2.25), the sign
/// smoothed to `tanh(qd / velocity_band)` when a band is given.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Friction {
    /// Viscous coefficient (N·m·s/rad or N·s/m).
    pub viscous: f64,
    /// Coulomb level (N·m or N).
    pub coulomb: f64,
    /// Velocity band of the Coulomb term (rad/s or m/s): `0` is the ideal sign (with
    /// `sign(0) = 0`); a band `v` gives `tanh(qd / v)`, 76 % of the level at `qd = v`. An
    /// identified model uses the band it was fitted with, so that the noise of a rate
    /// estimated at rest does not flip the term between `+fc` and `-fc`.
    pub velocity_band: f64,
}

impl Friction {
    /// `sign(qd)`, or its smooth version in the band: the factor of `coulomb`.
    #[inline]
    pub fn coulomb_sign(&self, qd: f64) -> f64 {
        if self.velocity_band > 0.0 {
            libm::tanh(qd / self.velocity_band)
        } else if qd > 0.0 {
            1.0
        } else if qd < 0.0 {
            -1.0
        } else {
            0.0
        }
    }
}

/// One joint: `T_parent_link(q) = parent_to_joint · motion(axis, q + offset) · joint_to_link`.
///
/// URDF joints have `joint_to_link` = identity; standard DH rows put the fixed part
/// `Tz(d) Tx(a) Rx(alpha)` there, since their link frame sits at the far end of the link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Joint {
    /// Name (URDF joint name, or `joint<i>` for DH models).
    pub name: Name,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Fixed transform from the parent link frame to the joint frame.
    pub parent_to_joint: Pose,
    /// Unit axis of motion in the joint frame.
    pub axis: Unit<Vec3>,
    /// Fixed transform from the moved joint frame to this joint's child link frame.
    pub joint_to_link: Pose,
    /// Added to `q` before the motion (rad or m): the DH `offset` column.
    pub offset: f64,
    /// Position, speed and effort limits.
    pub limits: JointLimits,
    /// Joint friction.
    pub friction: Friction,
}

impl Joint {
    /// A revolute joint about `axis` (need not be unit length; not zero) of the joint frame.
    pub fn revolute(name: Name, parent_to_joint: Pose, axis: Vec3) -> Self {
        Self {
            name,
            kind: JointKind::Revolute,
            parent_to_joint,
            axis: Unit::new_unchecked(axis),
            joint_to_link: Pose::identity(),
            offset: 0.0,
            limits: JointLimits::NONE,
            friction: Friction::default(),
        }
    }

    /// A prismatic joint along `axis` of the joint frame.
    pub fn prismatic(name: Name, parent_to_joint: Pose, axis: Vec3) -> Self {
        Self { kind: JointKind::Prismatic, ..Self::revolute(name, parent_to_joint, axis) }
    }

    /// This joint with `joint_to_link` set.
    pub fn with_joint_to_link(mut self, joint_to_link: Pose) -> Self {
        self.joint_to_link = joint_to_link;
        self
    }

    /// This joint with `offset` set.
    pub fn with_offset(mut self, offset: f64) -> Self {
        self.offset = offset;
        self
    }

    /// This joint with `limits` set.
    pub fn with_limits(mut self, limits: JointLimits) -> Self {
        self.limits = limits;
        self
    }

    /// This joint with `friction` set.
    pub fn with_friction(mut self, friction: Friction) -> Self {
        self.friction = friction;
        self
    }

    /// The transform of the child link frame in the parent link frame at position `q`.
    pub fn transform(&self, q: f64) -> Pose {
        let x = q + self.offset;
        let motion = match self.kind {
            JointKind::Revolute => Pose::from_parts(
                nalgebra::Translation3::identity(),
                nalgebra::Rotation3::from_axis_angle(&self.axis, x),
            ),
            JointKind::Prismatic => Pose::from_parts(
                nalgebra::Translation3::from(self.axis.into_inner() * x),
                nalgebra::Rotation3::identity(),
            ),
        };
        self.parent_to_joint * motion * self.joint_to_link
    }
}

/// A link: the rigid body carried by a joint, its inertia in its own link frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// Name (URDF link name, or `link<i>`).
    pub name: Name,
    /// Mass, centre of mass and inertia in the link frame.
    pub inertia: RigidInertia,
}

/// Why a chain could not be built or changed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// More joints than the chain's capacity.
    #[error("the chain holds at most {capacity} joints")]
    TooManyJoints {
        /// The capacity `N` of `Chain<N>`.
        capacity: usize,
    },
    /// A joint axis of (nearly) zero length.
    #[error("joint {joint} has a zero-length axis")]
    ZeroAxis {
        /// Index of the joint.
        joint: usize,
    },
    /// A NaN or infinite number in a joint or link.
    #[error("joint or link {index} has a value that is not finite")]
    NotFinite {
        /// Index of the joint and its link.
        index: usize,
    },
    /// Joint limits no motion satisfies (negative effort or speed, lower above upper, NaN).
    #[error("joint {joint} has impossible limits: {why}")]
    BadLimits {
        /// Index of the joint.
        joint: usize,
        /// What is wrong.
        why: LimitError,
    },
    /// A parameter vector whose length is not 10 per joint.
    #[error("expected {expected} parameters (10 per joint), got {got}")]
    ParameterCount {
        /// `10 * dof`.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A name too long to store.
    #[error(transparent)]
    Name(#[from] NameTooLong),
}

/// The closed-form pieces of a joint transform, precomputed so that the recursions
/// need one sine and one cosine per joint: with `K = skew(axis)`,
/// `R(x) = A + sin x B + (1 - cos x) C`, `p(x) = p0 + sin x p1 + (1 - cos x) p2 + x p3`
/// (Rodrigues' formula pushed through the fixed transforms).
#[derive(Clone, Copy, Debug, PartialEq)]
struct JointTransform {
    a: Mat3,
    b: Mat3,
    c: Mat3,
    p0: Vec3,
    p1: Vec3,
    p2: Vec3,
    p3: Vec3,
}

impl JointTransform {
    fn new(joint: &Joint) -> Self {
        let rp = *joint.parent_to_joint.rotation.matrix();
        let pp = joint.parent_to_joint.translation.vector;
        let rl = *joint.joint_to_link.rotation.matrix();
        let pl = joint.joint_to_link.translation.vector;
        let u = joint.axis.into_inner();
        let k = skew(&u);
        let z = Mat3::zeros();
        match joint.kind {
            JointKind::Revolute => Self {
                a: rp * rl,
                b: rp * k * rl,
                c: rp * k * k * rl,
                p0: pp + rp * pl,
                p1: rp * k * pl,
                p2: rp * k * k * pl,
                p3: Vec3::zeros(),
            },
            JointKind::Prismatic => Self {
                a: rp * rl,
                b: z,
                c: z,
                p0: pp + rp * pl,
                p1: Vec3::zeros(),
                p2: Vec3::zeros(),
                p3: rp * u,
            },
        }
    }

    /// `(R, p)` of the child link in the parent at joint coordinate `x = q + offset`.
    #[inline]
    fn eval(&self, x: f64, kind: JointKind) -> (Mat3, Vec3) {
        match kind {
            JointKind::Revolute => {
                let (s, c) = libm_sincos(x);
                let v = 1.0 - c;
                (self.a + self.b * s + self.c * v, self.p0 + self.p1 * s + self.p2 * v)
            }
            JointKind::Prismatic => (self.a, self.p0 + self.p3 * x),
        }
    }
}

/// Sine and cosine in one call, from `libm` on every target, so that firmware and host
/// compute bit-identical kinematics.
#[inline]
fn libm_sincos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// What the recursions need of one joint, derived once from [`Joint`] and [`Link`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct JointCache {
    xf: JointTransform,
    kind: JointKind,
    offset: f64,
    /// Motion subspace of the joint in the child link frame, about its origin.
    pub(crate) s: Motion,
    /// Spatial inertia of the child link in its frame.
    pub(crate) inertia: SpatialInertia,
}

impl JointCache {
    fn new(joint: &Joint, link: &Link) -> Self {
        let rl = joint.joint_to_link.rotation.matrix();
        let pl = joint.joint_to_link.translation.vector;
        let u_link = rl.tr_mul(&joint.axis.into_inner());
        let s = match joint.kind {
            JointKind::Revolute => {
                // The axis passes through the joint-frame origin, which sits at
                // r = -Rᵀ p in link coordinates; the link origin then moves at r x u.
                let r = -rl.tr_mul(&pl);
                Motion { ang: u_link, lin: r.cross(&u_link) }
            }
            JointKind::Prismatic => Motion { ang: Vec3::zeros(), lin: u_link },
        };
        Self {
            xf: JointTransform::new(joint),
            kind: joint.kind,
            offset: joint.offset,
            s,
            inertia: link.inertia.spatial(),
        }
    }

    /// Parent-to-child transform at position `q`.
    #[inline]
    pub(crate) fn xform(&self, q: f64) -> Xform {
        let (r, p) = self.xf.eval(q + self.offset, self.kind);
        Xform { e: r.transpose(), p }
    }

    /// `(R, p)` of the child link frame in the parent frame at position `q`.
    #[inline]
    pub(crate) fn pose_parts(&self, q: f64) -> (Mat3, Vec3) {
        self.xf.eval(q + self.offset, self.kind)
    }
}

/// A serial chain of up to `N` joints from the base (the F/T sensor frame) to the tool.
///
/// `N` is a capacity: firmware uses `Chain<2>` or `Chain<7>` with exactly that many
/// joints, host tools [`crate::HostChain`] with the count known at run time. Every
/// algorithm loops over [`Chain::dof`] joints and leaves entries past it zero, so one
/// implementation serves both (the pinocchio Model/Data split: the chain is constant,
/// the recursions keep their scratch on the stack and never allocate).
///
/// Link `i` (0-based) is carried by joint `i`; its parent is link `i - 1`, or the base
/// for `i = 0`. All frames are right-handed, lengths in m, angles in rad.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain<const N: usize> {
    dof: usize,
    joints: [Joint; N],
    links: [Link; N],
    cache: [JointCache; N],
    tool: Pose,
    base_name: Name,
    tool_name: Name,
    /// The water the arm is in; `None` in air (every link's hydrodynamics ignored).
    water: Option<Water>,
    /// Per link: buoyancy, added mass, drag (used only in water).
    hydro: [LinkHydro; N],
}

const EMPTY_JOINT: Joint = Joint {
    name: Name::EMPTY,
    kind: JointKind::Revolute,
    parent_to_joint: Pose::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.0),
        nalgebra::Rotation3::from_matrix_unchecked(Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)),
    ),
    axis: Unit::new_unchecked(Vec3::new(0.0, 0.0, 1.0)),
    joint_to_link: Pose::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.0),
        nalgebra::Rotation3::from_matrix_unchecked(Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)),
    ),
    offset: 0.0,
    limits: JointLimits::NONE,
    friction: Friction { viscous: 0.0, coulomb: 0.0, velocity_band: 0.0 },
};

const EMPTY_LINK: Link = Link { name: Name::EMPTY, inertia: RigidInertia::ZERO };

impl<const N: usize> Default for Chain<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Chain<N> {
    /// The capacity `N`.
    pub const CAPACITY: usize = N;

    /// A chain with no joints; the tool at the base.
    pub fn new() -> Self {
        let cache = JointCache::new(&EMPTY_JOINT, &EMPTY_LINK);
        Self {
            dof: 0,
            joints: [EMPTY_JOINT; N],
            links: [EMPTY_LINK; N],
            cache: [cache; N],
            tool: Pose::identity(),
            base_name: Name::EMPTY,
            tool_name: Name::EMPTY,
            water: None,
            hydro: [LinkHydro::NONE; N],
        }
    }

    /// Append a joint and the link it carries at the tip of the chain.
    ///
    /// The axis is normalised here.
    ///
    /// # Errors
    /// [`ModelError::TooManyJoints`] past the capacity, [`ModelError::ZeroAxis`], or
    /// [`ModelError::NotFinite`] for NaN or infinite geometry or inertia,
    /// [`ModelError::BadLimits`] for limits that fail [`JointLimits::check`].
    pub fn push(&mut self, mut joint: Joint, link: Link) -> Result<(), ModelError> {
        let i = self.dof;
        if i >= N {
            return Err(ModelError::TooManyJoints { capacity: N });
        }
        let axis = joint.axis.into_inner();
        let finite = pose_finite(&joint.parent_to_joint)
            && pose_finite(&joint.joint_to_link)
            && axis.iter().all(|v| v.is_finite())
            && joint.offset.is_finite()
            && joint.friction.viscous.is_finite()
            && joint.friction.coulomb.is_finite()
            && inertia_finite(&link.inertia);
        if !finite {
            return Err(ModelError::NotFinite { index: i });
        }
        let norm = axis.norm();
        if norm < 1e-9 {
            return Err(ModelError::ZeroAxis { joint: i });
        }
        joint.limits.check().map_err(|why| ModelError::BadLimits { joint: i, why })?;
        joint.axis = Unit::new_unchecked(axis / norm);
        self.cache[i] = JointCache::new(&joint, &link);
        self.joints[i] = joint;
        self.links[i] = link;
        self.dof += 1;
        Ok(())
    }

    /// Number of joints in use (`<= N`).
    #[inline]
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// The joints in use, base first.
    pub fn joints(&self) -> &[Joint] {
        &self.joints[..self.dof]
    }

    /// The links in use, base first.
    pub fn links(&self) -> &[Link] {
        &self.links[..self.dof]
    }

    /// Pose of the tool frame in the last link frame (the base frame if `dof == 0`).
    pub fn tool(&self) -> &Pose {
        &self.tool
    }

    /// Set the tool frame (pose in the last link frame).
    pub fn set_tool(&mut self, tool: Pose) {
        self.tool = tool;
    }

    /// Names of the base and tool frames (URDF link names; may be empty).
    pub fn frame_names(&self) -> (Name, Name) {
        (self.base_name, self.tool_name)
    }

    /// The base frame's name for logs and URDF: its own, else [`crate::frames::BASE`].
    pub fn base_frame(&self) -> &str {
        if self.base_name.as_str().is_empty() { crate::frames::BASE } else { self.base_name.as_str() }
    }

    /// The tool frame's name for logs and URDF: its own, else [`crate::frames::TOOL`].
    pub fn tool_frame(&self) -> &str {
        if self.tool_name.as_str().is_empty() { crate::frames::TOOL } else { self.tool_name.as_str() }
    }

    /// Name the base and tool frames.
    pub fn set_frame_names(&mut self, base: Name, tool: Name) {
        self.base_name = base;
        self.tool_name = tool;
    }

    /// Total mass of the links (kg).
    pub fn total_mass(&self) -> f64 {
        self.links().iter().map(|l| l.inertia.mass).sum()
    }

    /// Replace a link's inertia (for example with identified values).
    ///
    /// # Errors
    /// [`ModelError::NotFinite`]; `link >= dof` gives [`ModelError::TooManyJoints`].
    pub fn set_link_inertia(&mut self, link: usize, inertia: RigidInertia) -> Result<(), ModelError> {
        if link >= self.dof {
            return Err(ModelError::TooManyJoints { capacity: self.dof });
        }
        if !inertia_finite(&inertia) {
            return Err(ModelError::NotFinite { index: link });
        }
        self.links[link].inertia = inertia;
        self.cache[link] = JointCache::new(&self.joints[link], &self.links[link]);
        Ok(())
    }

    /// Replace a joint's limits.
    ///
    /// # Errors
    /// As [`Chain::set_link_inertia`]; NaN limits give [`ModelError::NotFinite`], other
    /// impossible ones [`ModelError::BadLimits`].
    pub fn set_limits(&mut self, joint: usize, limits: JointLimits) -> Result<(), ModelError> {
        if joint >= self.dof {
            return Err(ModelError::TooManyJoints { capacity: self.dof });
        }
        let l = [limits.lower, limits.upper, limits.velocity, limits.effort];
        if l.iter().any(|v| v.is_nan()) {
            return Err(ModelError::NotFinite { index: joint });
        }
        limits.check().map_err(|why| ModelError::BadLimits { joint, why })?;
        self.joints[joint].limits = limits;
        Ok(())
    }

    /// Replace a joint's offset (the DH `offset` column, added to `q` before the motion):
    /// where the arm's true zero sits against its encoders' (a simulated arm's truth, a
    /// calibration).
    ///
    /// # Errors
    /// As [`Chain::set_link_inertia`].
    pub fn set_joint_offset(&mut self, joint: usize, offset: f64) -> Result<(), ModelError> {
        if joint >= self.dof {
            return Err(ModelError::TooManyJoints { capacity: self.dof });
        }
        if !offset.is_finite() {
            return Err(ModelError::NotFinite { index: joint });
        }
        self.joints[joint].offset = offset;
        self.cache[joint] = JointCache::new(&self.joints[joint], &self.links[joint]);
        Ok(())
    }

    /// Replace a joint's friction.
    ///
    /// # Errors
    /// As [`Chain::set_link_inertia`].
    pub fn set_friction(&mut self, joint: usize, friction: Friction) -> Result<(), ModelError> {
        if joint >= self.dof {
            return Err(ModelError::TooManyJoints { capacity: self.dof });
        }
        if !(friction.viscous.is_finite() && friction.coulomb.is_finite()) {
            return Err(ModelError::NotFinite { index: joint });
        }
        self.joints[joint].friction = friction;
        Ok(())
    }

    /// The standard parameter vector `phi` (thesis eq. 2.5), 10 per link, link `i` at
    /// `10 i .. 10 i + 10`; entries past `10 dof` are zero. `P` must equal `10 N`.
    pub fn parameters<const P: usize>(&self) -> SVector<f64, P> {
        const { assert!(P == PARAMS_PER_LINK * N, "P must be 10 * N") };
        let mut phi = SVector::<f64, P>::zeros();
        self.write_parameters(phi.as_mut_slice());
        phi
    }

    /// Write the standard parameters of the `dof` links into `out[..10 dof]`.
    ///
    /// # Panics
    /// If `out` is shorter than `10 dof`.
    pub fn write_parameters(&self, out: &mut [f64]) {
        for (i, link) in self.links().iter().enumerate() {
            out[PARAMS_PER_LINK * i..PARAMS_PER_LINK * (i + 1)]
                .copy_from_slice(link.inertia.to_parameters().as_slice());
        }
    }

    /// Set every link's inertia from a standard parameter vector of length `10 dof`.
    ///
    /// # Errors
    /// [`ModelError::ParameterCount`] or [`ModelError::NotFinite`].
    pub fn set_parameters(&mut self, phi: &[f64]) -> Result<(), ModelError> {
        let expected = PARAMS_PER_LINK * self.dof;
        if phi.len() != expected {
            return Err(ModelError::ParameterCount { expected, got: phi.len() });
        }
        for i in 0..self.dof {
            let mut p = [0.0; PARAMS_PER_LINK];
            p.copy_from_slice(&phi[PARAMS_PER_LINK * i..PARAMS_PER_LINK * (i + 1)]);
            self.set_link_inertia(i, RigidInertia::from_parameters(&p))?;
        }
        Ok(())
    }

    /// Lower and upper position limits as joint vectors.
    pub fn position_limits(&self) -> (JointVector<N>, JointVector<N>) {
        let mut lo = JointVector::<N>::zeros();
        let mut hi = JointVector::<N>::zeros();
        for (i, j) in self.joints().iter().enumerate() {
            lo[i] = j.limits.lower;
            hi[i] = j.limits.upper;
        }
        (lo, hi)
    }

    #[inline]
    pub(crate) fn cache(&self) -> &[JointCache] {
        &self.cache[..self.dof]
    }

    /// Put the arm in `water` (or, with `None`, take it out): from now on every algorithm
    /// includes each link's [`LinkHydro`] ([`Chain::set_link_hydro`], none by default).
    ///
    /// # Errors
    /// [`HydroError::BadDensity`] for a density that is not positive and finite; nothing
    /// changes then.
    pub fn set_water(&mut self, water: Option<Water>) -> Result<(), HydroError> {
        if let Some(w) = &water
            && !(w.density.is_finite() && w.density > 0.0)
        {
            return Err(HydroError::BadDensity);
        }
        self.water = water;
        Ok(())
    }

    /// The water the arm is in, `None` in air.
    pub fn water(&self) -> Option<&Water> {
        self.water.as_ref()
    }

    /// Replace a link's hydrodynamics (see [`crate::hydro`]).
    ///
    /// # Errors
    /// [`HydroError::NoSuchLink`], or what [`LinkHydro::check`] finds; nothing changes then.
    pub fn set_link_hydro(&mut self, link: usize, hydro: LinkHydro) -> Result<(), HydroError> {
        if link >= self.dof {
            return Err(HydroError::NoSuchLink { link, dof: self.dof });
        }
        hydro.check()?;
        self.hydro[link] = hydro;
        Ok(())
    }

    /// The density and each link's hydrodynamics when the arm is in water.
    #[inline]
    pub(crate) fn wet(&self) -> Option<(f64, &[LinkHydro])> {
        self.water.map(|w| (w.density, &self.hydro[..self.dof]))
    }

    /// Each link's hydrodynamics (`dof` entries), whether or not the arm is in water.
    pub fn link_hydro(&self) -> &[LinkHydro] {
        &self.hydro[..self.dof]
    }

    /// The arm in `water` with each link's hydrodynamics from its surface
    /// ([`LinkHydro::from_geometry`] at the water's density).
    ///
    /// # Errors
    /// As [`Chain::set_water`], [`LinkHydro::from_geometry`] (a link's surface refused, named)
    /// and [`Chain::set_link_hydro`]; the water is set only when all succeed.
    pub fn submerge(&mut self, water: Water, geometry: &crate::geometry::Geometry) -> Result<(), HydroError> {
        if !(water.density.is_finite() && water.density > 0.0) {
            return Err(HydroError::BadDensity);
        }
        let hydro = LinkHydro::from_geometry(geometry, self, water.density)?;
        for h in &hydro[..self.dof] {
            h.check()?;
        }
        self.hydro[..self.dof].copy_from_slice(&hydro[..self.dof]);
        self.set_water(Some(water))
    }
}

fn pose_finite(p: &Pose) -> bool {
    p.rotation.matrix().iter().all(|v| v.is_finite()) && p.translation.vector.iter().all(|v| v.is_finite())
}

fn inertia_finite(i: &RigidInertia) -> bool {
    i.mass.is_finite() && i.com.iter().all(|v| v.is_finite()) && i.inertia_com.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Rotation3, Translation3};

    /// A joint's offset moved by `d` is the same arm read at `q + d` on that joint: poses
    /// and torques (the cached transforms follow the new offset).
    #[test]
    fn a_moved_joint_offset_is_the_arm_at_shifted_angles() {
        let chain = crate::models::kraken_7dof();
        let mut moved = chain.clone();
        let d = [0.01, -0.02, 0.0, 0.03, -0.01, 0.02, -0.03];
        for (j, dj) in d.iter().enumerate() {
            let o = chain.joints()[j].offset;
            moved.set_joint_offset(j, o + dj).unwrap();
        }
        let q = crate::JointVector::<7>::from_fn(|i, _| 0.3 * i as f64 - 0.8);
        let shifted = q + crate::JointVector::<7>::from_column_slice(&d);
        let (a, b) = (moved.link_poses(&q), chain.link_poses(&shifted));
        for (pa, pb) in a.iter().zip(&b) {
            assert_relative_eq!(pa.to_homogeneous(), pb.to_homogeneous(), epsilon = 1e-12);
        }
        let (qd, qdd) = (crate::JointVector::<7>::repeat(0.4), crate::JointVector::<7>::repeat(-0.7));
        let base = crate::BaseMotion::fixed(Vec3::new(0.0, 0.0, -9.81));
        let ta = moved.inverse_dynamics(&q, &qd, &qdd, &base, None).torque;
        let tb = chain.inverse_dynamics(&shifted, &qd, &qdd, &base, None).torque;
        assert_relative_eq!(ta, tb, epsilon = 1e-10);
        assert!(moved.set_joint_offset(7, 0.0).is_err() && moved.set_joint_offset(0, f64::NAN).is_err());
    }

    #[test]
    fn closed_form_transform_equals_composed_transforms() {
        let j = Joint::revolute(
            Name::new("j").unwrap(),
            Pose::from_parts(Translation3::new(0.1, 0.2, -0.3), Rotation3::from_euler_angles(0.3, 0.1, -0.4)),
            Vec3::new(0.2, -0.5, 0.8).normalize(),
        )
        .with_joint_to_link(Pose::from_parts(
            Translation3::new(0.0, 0.4, 0.1),
            Rotation3::from_euler_angles(-1.0, 0.2, 0.7),
        ))
        .with_offset(0.3);
        let c = JointCache::new(&j, &EMPTY_LINK);
        for q in [-2.0, -0.1, 0.0, 0.7, 3.0] {
            let (r, p) = c.pose_parts(q);
            let t = j.transform(q);
            assert_relative_eq!(r, *t.rotation.matrix(), epsilon = 1e-12);
            assert_relative_eq!(p, t.translation.vector, epsilon = 1e-12);
        }
        let pj =
            Joint::prismatic(Name::EMPTY, j.parent_to_joint, *j.axis).with_joint_to_link(j.joint_to_link);
        let c = JointCache::new(&pj, &EMPTY_LINK);
        let (r, p) = c.pose_parts(0.25);
        let t = pj.transform(0.25);
        assert_relative_eq!(r, *t.rotation.matrix(), epsilon = 1e-12);
        assert_relative_eq!(p, t.translation.vector, epsilon = 1e-12);
    }

    #[test]
    fn push_rejects_bad_joints() {
        let mut c = Chain::<1>::new();
        let bad = Joint::revolute(Name::EMPTY, Pose::identity(), Vec3::zeros());
        assert_eq!(c.push(bad, EMPTY_LINK), Err(ModelError::ZeroAxis { joint: 0 }));
        let nan = Joint::revolute(Name::EMPTY, Pose::identity(), Vec3::new(f64::NAN, 0.0, 1.0));
        assert_eq!(c.push(nan, EMPTY_LINK), Err(ModelError::NotFinite { index: 0 }));
        let ok = Joint::revolute(Name::EMPTY, Pose::identity(), Vec3::z());
        c.push(ok, EMPTY_LINK).unwrap();
        assert_eq!(c.push(ok, EMPTY_LINK), Err(ModelError::TooManyJoints { capacity: 1 }));
        assert_eq!(c.dof(), 1);
    }

    /// A negative effort limit used to reach the cycle and panic in `clamp(-effort, effort)`.
    #[test]
    fn impossible_limits_are_refused() {
        let ok = JointLimits { lower: -1.0, upper: 1.0, velocity: 2.0, effort: 3.0 };
        assert_eq!(ok.check(), Ok(()));
        assert_eq!(JointLimits::NONE.check(), Ok(()));
        assert_eq!(JointLimits { lower: 0.5, upper: 0.5, velocity: 0.0, effort: 0.0 }.check(), Ok(()));
        let cases = [
            (JointLimits { effort: -1.0, ..ok }, LimitError::NegativeEffort),
            (JointLimits { velocity: -0.1, ..ok }, LimitError::NegativeVelocity),
            (JointLimits { lower: 1.5, ..ok }, LimitError::EmptyRange),
            (JointLimits { lower: f64::INFINITY, upper: f64::INFINITY, ..ok }, LimitError::EmptyRange),
            (
                JointLimits { upper: f64::NEG_INFINITY, lower: f64::NEG_INFINITY, ..ok },
                LimitError::EmptyRange,
            ),
            (JointLimits { effort: f64::NAN, ..ok }, LimitError::NaN),
        ];
        for (limits, why) in cases {
            assert_eq!(limits.check(), Err(why), "{limits:?}");
            let mut c: Chain<1> = Chain::new();
            let j = Joint::revolute(Name::EMPTY, Pose::identity(), Vec3::z()).with_limits(limits);
            assert_eq!(c.push(j, EMPTY_LINK), Err(ModelError::BadLimits { joint: 0, why }));
            let mut c: Chain<1> = Chain::new();
            c.push(Joint::revolute(Name::EMPTY, Pose::identity(), Vec3::z()), EMPTY_LINK).unwrap();
            assert!(c.set_limits(0, limits).is_err());
            assert_eq!(c.joints()[0].limits, JointLimits::NONE);
        }
    }
}
