//! The Cartesian task of the admittance and the impedance: which directions of the tool
//! they control, the orientation error on SO(3), and the damped least-squares step from a
//! task-space error to the joints.
//!
//! Orientation errors are rotation vectors in the base frame: `log(R_a R_bᵀ)`, the rotation
//! (axis times angle, rad) that takes frame `b` to frame `a`. The admittance's rotational
//! offset `θ` puts the target at `exp(θ) R_trajectory`; the impedance's moment is
//! `K_r log(R_d Rᵀ) + D_r (w_d - w)`. Both use the same error, so an admittance and an
//! impedance with the same stiffness hold the same orientation under the same moment.

use core::str::FromStr;
use kraken_dynamics::{JointVector, ToolKinematics, Vec3};
use nalgebra::{Rotation3, SMatrix, SVector};

/// The directions of the tool the Cartesian admittance and impedance control.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CartesianAxes {
    /// Orientation too when the arm has at least 6 joints, else translation only (the lab
    /// arm's 2 joints move its tool on a sphere's patch, and cannot hold an orientation).
    #[default]
    Auto,
    /// The tool's position only: the orientation goes where the joints take it.
    Translation,
    /// Position and orientation (needs 6 joints or more).
    Pose,
}

impl CartesianAxes {
    /// What `Auto` means for an arm of `dof` joints.
    pub fn resolve(self, dof: usize) -> Self {
        match self {
            Self::Auto if dof >= 6 => Self::Pose,
            Self::Auto => Self::Translation,
            other => other,
        }
    }

    /// The name users write: `auto`, `translation`, `pose`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Translation => "translation",
            Self::Pose => "pose",
        }
    }
}

/// A name that is not `auto`, `translation` or `pose`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownAxes;

impl core::fmt::Display for UnknownAxes {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("unknown Cartesian axes (auto, translation or pose)")
    }
}

impl core::error::Error for UnknownAxes {}

impl FromStr for CartesianAxes {
    type Err = UnknownAxes;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [Self::Auto, Self::Translation, Self::Pose]
            .into_iter()
            .find(|a| a.name().eq_ignore_ascii_case(s.trim()))
            .ok_or(UnknownAxes)
    }
}

/// One direction of the tool: along (`X`, `Y`, `Z`) or about (`Rx`, `Ry`, `Rz`) a base axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskAxis {
    /// Along x.
    X = 0,
    /// Along y.
    Y = 1,
    /// Along z.
    Z = 2,
    /// About x.
    Rx = 3,
    /// About y.
    Ry = 4,
    /// About z.
    Rz = 5,
}

impl TaskAxis {
    /// All six, in index order.
    pub const ALL: [TaskAxis; 6] = [Self::X, Self::Y, Self::Z, Self::Rx, Self::Ry, Self::Rz];

    /// The index: 0..3 along x, y, z; 3..6 about them.
    pub fn index(self) -> usize {
        self as usize
    }

    /// About an axis (a rotational direction).
    pub fn is_rotational(self) -> bool {
        self.index() >= 3
    }

    /// `x`, `y`, `z`, `rx`, `ry`, `rz`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z", "rx", "ry", "rz"][self.index()]
    }
}

/// Which admittance or impedance axes a parameter change applies to: every translational
/// one (today's scalar form; in the admittance, the joint admittance too), one task axis,
/// or every rotational one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AxisSelection {
    /// x, y and z (and the joint admittance).
    #[default]
    Translation,
    /// One axis.
    Axis(TaskAxis),
    /// About x, y and z.
    Rotation,
    /// The null space of a redundant arm's tool pose (`ControllerConfig::null_space`, per
    /// joint: kg·m², N·m/rad).
    Null,
}

impl AxisSelection {
    /// The code an operator command carries: 0 translation, 1..=6 x, y, z, rx, ry, rz,
    /// 7 rotation, 8 the null space.
    pub fn code(self) -> u32 {
        match self {
            Self::Translation => 0,
            Self::Axis(a) => a.index() as u32 + 1,
            Self::Rotation => 7,
            Self::Null => 8,
        }
    }

    /// The selection of a code.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Translation),
            1..=6 => Some(Self::Axis(TaskAxis::ALL[code as usize - 1])),
            7 => Some(Self::Rotation),
            8 => Some(Self::Null),
            _ => None,
        }
    }

    /// `translation`, `x` .. `rz`, `rotation`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Translation => "translation",
            Self::Axis(a) => a.name(),
            Self::Rotation => "rotation",
            Self::Null => "null",
        }
    }

    /// Any rotational axis in it, or the null space (which needs the tool's pose).
    pub fn is_rotational(self) -> bool {
        match self {
            Self::Translation => false,
            Self::Axis(a) => a.is_rotational(),
            Self::Rotation | Self::Null => true,
        }
    }
}

impl FromStr for AxisSelection {
    type Err = UnknownAxes;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        (0..=8)
            .filter_map(Self::from_code)
            .find(|a| a.name().eq_ignore_ascii_case(s.trim()))
            .ok_or(UnknownAxes)
    }
}

/// The rotation vector `log(a bᵀ)` (base frame, rad): the rotation that takes `b` to `a`.
///
/// Below a quarter turn from the angle's sine and cosine (`atan2`), exact for the small
/// errors a controller meets even when rounding puts the trace a hair past 3 (where an
/// `acos` of the trace is not a number); beyond, nalgebra's axis and angle.
pub fn orientation_error(a: &Rotation3<f64>, b: &Rotation3<f64>) -> Vec3 {
    let r = a * b.inverse();
    let m = r.matrix();
    // (R - Rᵀ) / 2 = sin(θ) [axis]x, trace = 1 + 2 cos(θ).
    let sin_axis = Vec3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5;
    let cos = (m.trace() - 1.0) / 2.0;
    if cos <= 0.0 {
        return r.scaled_axis();
    }
    let sin = sin_axis.norm();
    if sin == 0.0 { Vec3::zeros() } else { sin_axis * (libm::atan2(sin, cos) / sin) }
}

/// Damping (squared, in the task's units squared) that keeps the least-squares step finite
/// near a singularity.
pub const DLS_DAMPING: f64 = 1e-4;

/// The damped least-squares joint step for task error `e` through Jacobian `j`:
/// `Jᵀ (J Jᵀ + λ² I)⁻¹ e`, zero when the system cannot be solved.
pub fn dls<const R: usize, const N: usize>(j: &SMatrix<f64, R, N>, e: &SVector<f64, R>) -> JointVector<N> {
    dls_damped(j, e, DLS_DAMPING)
}

/// [`dls`] with the damping `lambda2` (λ²).
pub fn dls_damped<const R: usize, const N: usize>(
    j: &SMatrix<f64, R, N>,
    e: &SVector<f64, R>,
    lambda2: f64,
) -> JointVector<N> {
    let jjt = j * j.transpose() + SMatrix::<f64, R, R>::identity() * lambda2;
    jjt.cholesky().map_or(JointVector::zeros(), |c| j.transpose() * c.solve(e))
}

/// The manipulability `sqrt(det(J Jᵀ))` (Yoshikawa) of a task Jacobian with at least as
/// many joints as rows: the product of its singular values, zero at a singularity.
pub fn manipulability<const R: usize, const N: usize>(j: &SMatrix<f64, R, N>) -> f64 {
    sqrt_det_gram(&(j * j.transpose()))
}

/// `sqrt(det(G))` of a Gram matrix (symmetric, positive semi-definite): the product of the
/// pivots of its elimination (those of its Cholesky factor, squared) without the square
/// roots, in place on a copy; zero when a pivot is not positive (singular).
fn sqrt_det_gram<const R: usize>(g: &SMatrix<f64, R, R>) -> f64 {
    let mut a = *g;
    let mut det = 1.0;
    for k in 0..R {
        let pivot = a[(k, k)];
        if pivot.is_nan() || pivot <= 0.0 {
            return 0.0;
        }
        det *= pivot;
        for i in k + 1..R {
            let f = a[(i, k)] / pivot;
            for j in k + 1..R {
                a[(i, j)] -= f * a[(k, j)];
            }
        }
    }
    libm::sqrt(det)
}

/// The manipulability of the tool's directions `axes` controls (the pose, or the
/// position: `Auto` resolved by the caller counts as the position): the product of the
/// singular values of their Jacobian, `sqrt(det(J Jᵀ))`, or `sqrt(det(Jᵀ J))` for an arm of
/// fewer joints than directions (the lab arm's 2 joints move its tool in a plane: the area
/// its joints' unit rates sweep, `l1 l2 |sin q2|`-like).
pub fn task_manipulability<const N: usize>(tool: &ToolKinematics<N>, axes: CartesianAxes) -> f64 {
    fn of<const R: usize, const N: usize>(j: &SMatrix<f64, R, N>) -> f64 {
        if N >= R { manipulability(j) } else { sqrt_det_gram(&(j.transpose() * j)) }
    }
    match axes {
        CartesianAxes::Pose => of(&tool.jacobian),
        CartesianAxes::Translation | CartesianAxes::Auto => of(&tool.linear_jacobian()),
    }
}

/// Manipulability of the tool's pose below which the step's damping grows (the 7-joint
/// arm has 0.06 in its usual poses, 0.01 with the elbow 0.2 rad from straight).
pub const MANIPULABILITY_THRESHOLD: f64 = 0.01;

/// The damping at a singularity (λ, m and rad): the step's gain in a lost direction stays
/// under `1 / (2 λ)` = 5.
pub const SINGULAR_DAMPING: f64 = 0.1;

/// The damping λ² for manipulability `w`: [`DLS_DAMPING`] away from singularities, growing
/// as `(1 - w / w0)²` to [`SINGULAR_DAMPING`]² at one (Nakamura and Hanafusa).
pub fn singular_damping(w: f64) -> f64 {
    let share = (1.0 - w / MANIPULABILITY_THRESHOLD).max(0.0);
    DLS_DAMPING + SINGULAR_DAMPING * SINGULAR_DAMPING * share * share
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_error_takes_one_frame_to_the_other() {
        let b = Rotation3::from_euler_angles(0.3, -0.2, 1.1);
        let turn = Vec3::new(0.01, -0.02, 0.015);
        let a = Rotation3::new(turn) * b;
        assert!((orientation_error(&a, &b) - turn).norm() < 1e-12);
        assert!((orientation_error(&b, &a) + turn).norm() < 1e-12);
        assert!(orientation_error(&a, &a).norm() < 1e-15);
        // Large turns, up to just short of a half turn, against nalgebra's axis and angle.
        for angle in [0.5, 1.5, 2.5, 3.1] {
            let turn = Vec3::new(0.3, -0.5, 0.8).normalize() * angle;
            let a = Rotation3::new(turn) * b;
            assert!((orientation_error(&a, &b) - turn).norm() < 1e-9, "{angle}");
        }
        // A product of rotations whose trace rounds past 3: finite, and zero.
        let c = Rotation3::from_matrix_unchecked(b.matrix() * 1.000_000_000_000_001);
        let e = orientation_error(&c, &b);
        assert!(e.iter().all(|v| v.is_finite()) && e.norm() < 1e-12, "{e}");
    }

    #[test]
    fn auto_axes_follow_the_joint_count_and_names_round_trip() {
        assert_eq!(CartesianAxes::Auto.resolve(2), CartesianAxes::Translation);
        assert_eq!(CartesianAxes::Auto.resolve(7), CartesianAxes::Pose);
        assert_eq!(CartesianAxes::Translation.resolve(7), CartesianAxes::Translation);
        for a in [CartesianAxes::Auto, CartesianAxes::Translation, CartesianAxes::Pose] {
            assert_eq!(a.name().parse::<CartesianAxes>(), Ok(a));
        }
        assert_eq!("wrist".parse::<CartesianAxes>(), Err(UnknownAxes));
        for code in 0..=8 {
            let a = AxisSelection::from_code(code).unwrap();
            assert_eq!((a.code(), a.name().parse::<AxisSelection>()), (code, Ok(a)));
        }
        assert_eq!(AxisSelection::from_code(9), None);
        assert!(
            AxisSelection::Axis(TaskAxis::Ry).is_rotational() && !AxisSelection::Translation.is_rotational()
        );
    }

    #[test]
    fn manipulability_is_the_product_of_the_singular_values_and_the_damping_grows_at_zero() {
        let j = SMatrix::<f64, 2, 3>::new(0.3, 0.0, 0.1, 0.0, 0.25, 0.05);
        let s = j.svd(false, false).singular_values;
        assert!((manipulability(&j) - s[0] * s[1]).abs() < 1e-12);
        let singular = SMatrix::<f64, 2, 3>::new(0.3, 0.0, 0.1, 0.6, 0.0, 0.2);
        assert!(manipulability(&singular) < 1e-9);
        assert_eq!(singular_damping(1.0), DLS_DAMPING);
        assert!((singular_damping(0.0) - DLS_DAMPING - SINGULAR_DAMPING.powi(2)).abs() < 1e-15);
        assert!(singular_damping(0.5 * MANIPULABILITY_THRESHOLD) < singular_damping(0.0));
    }

    /// The lab arm (2 joints, its tool's position): the product of the linear Jacobian's two
    /// singular values, `l1 l2 |sin q2|` for its planar pair of links (checked against an
    /// SVD, and against the closed form's ratio between two elbow angles); zero stretched.
    /// The 7-joint arm's pose: its 6 x 7 Jacobian's six singular values.
    #[test]
    fn task_manipulability_is_the_product_of_the_controlled_singular_values() {
        let lab = kraken_dynamics::models::lab_2dof();
        let at = |q: [f64; 2]| {
            task_manipulability(&lab.tool_kinematics(&JointVector::from(q)), CartesianAxes::Auto)
        };
        let q = [0.3, 1.0];
        let s =
            lab.tool_kinematics(&JointVector::from(q)).linear_jacobian().svd(false, false).singular_values;
        assert!((at(q) - s[0] * s[1]).abs() < 1e-12 && at(q) > 1e-3, "{}", at(q));
        let ratio = at([0.3, 0.5]) / at([0.3, 1.0]);
        assert!((ratio - 0.5f64.sin() / 1.0f64.sin()).abs() < 1e-9, "{ratio}");
        assert!(at([0.3, 0.0]) < 1e-9);
        let arm = kraken_dynamics::models::kraken_7dof();
        let q = JointVector::<7>::from([0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2]);
        let tool = arm.tool_kinematics(&q);
        let s = tool.jacobian.svd(false, false).singular_values;
        assert!((task_manipulability(&tool, CartesianAxes::Pose) - s.iter().product::<f64>()).abs() < 1e-12);
    }

    #[test]
    fn a_reachable_error_is_solved_to_first_order() {
        // A full-rank 3 x 3 Jacobian: J dq = e up to the damping.
        let j = SMatrix::<f64, 3, 3>::new(0.3, 0.0, 0.1, 0.0, 0.25, 0.0, 0.05, 0.0, 0.2);
        let e = SVector::<f64, 3>::new(1e-3, -2e-3, 5e-4);
        let dq = dls(&j, &e);
        assert!((j * dq - e).norm() < 5e-3 * e.norm(), "{}", j * dq - e);
    }
}
