#![doc = include_str!("../README.md")]
#![no_std]
#![cfg_attr(docsrs, feature(doc_cfg))]

#[cfg(feature = "std")]
extern crate std;

mod chain;
mod consistency;
mod dh;
pub mod geometry;
pub mod hydro;
mod inertia;
mod kinematics;

/// The frame names every program uses: the logs, the live view and the URDF export.
pub mod frames {
    /// The arm's base frame when the model names none (a DH table, an unnamed URDF root).
    pub const BASE: &str = "base";
    /// The tool frame when the model names none.
    pub const TOOL: &str = "tool";
    /// The force/torque sensor's frame (the JR3 at the base).
    pub const SENSOR: &str = "jr3";
}
pub mod models;
mod name;
mod regressor;
mod rnea;
#[cfg(feature = "std")]
mod source;
mod spatial;
#[cfg(feature = "std")]
pub mod urdf;
pub mod volume;

pub use chain::{Chain, Friction, Joint, JointKind, JointLimits, LimitError, Link, ModelError};
pub use consistency::{ConsistencyReport, LinkConsistency, Violation};
pub use dh::{DhJoint, DhRow};
pub use hydro::{HYDRO_PARAMS_PER_LINK, HydroError, LinkHydro, Water};
pub use inertia::{PARAMS_PER_LINK, RigidInertia};
pub use kinematics::{CycleKinematics, ToolKinematics};
pub use name::{Name, NameTooLong};
pub use regressor::{LinkRegressor, PARAMS_PER_LINK_WITH_FRICTION};
pub use rnea::{BaseMotion, DynamicsError, GRAVITY_EARTH, InverseDynamics};
#[cfg(feature = "std")]
pub use source::{ModelSource, SourceError};
pub use spatial::{Wrench, point_wrench, wrench_to_frame};

/// Largest joint count of the host-side chain type [`HostChain`].
///
/// Firmware uses `Chain<DOF>` with its exact joint count; host tools (URDF files,
/// Python) use `Chain<MAX_DOF>` with the count known at run time.
pub const MAX_DOF: usize = 12;

/// The chain type of host tools: capacity [`MAX_DOF`], joint count chosen at run time.
pub type HostChain = Chain<MAX_DOF>;

/// Evaluates `$body` with the constant `$n` equal to the run-time joint count `$dof`, for
/// every count from 1 to [`MAX_DOF`]; `$fallback`, with `$other` bound to the count, for
/// any other. The one table from a joint count known at run time to code generic over
/// `const N` (`run::<N>()`, `Sized::<N>`): callers write no list of their own.
///
/// ```
/// use kraken_dynamics::{Chain, dispatch_dof, models};
/// fn capacity<const N: usize>(_: Chain<N>) -> usize { N }
/// let arm = models::kraken_7dof();
/// let n = dispatch_dof!(arm.dof(), N => capacity(arm.resized::<N>().unwrap()), d => d + 100);
/// assert_eq!(n, 7);
/// assert_eq!(dispatch_dof!(0usize, N => N, d => d + 100), 100);
/// ```
#[macro_export]
macro_rules! dispatch_dof {
    ($dof:expr, $n:ident => $body:expr, $other:ident => $fallback:expr) => {
        $crate::dispatch_dof!(@counts [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12] $dof, $n => $body, $other => $fallback)
    };
    (@counts [$($k:literal),*] $dof:expr, $n:ident => $body:expr, $other:ident => $fallback:expr) => {
        match $dof {
            $($k => {
                const $n: usize = $k;
                $body
            })*
            $other => $fallback,
        }
    };
}

// `dispatch_dof!` lists the counts up to `MAX_DOF`.
const _: () = assert!(MAX_DOF == 12);

/// Joint-space vector (rad or m per joint, or their rates, or N·m / N): entries past
/// [`Chain::dof`] are zero.
pub type JointVector<const N: usize> = nalgebra::SVector<f64, N>;

/// 3-vector (m, m/s, rad/s, N, N·m — each use names its unit).
pub type Vec3 = nalgebra::Vector3<f64>;

/// 3x3 matrix (rotations, inertia tensors).
pub type Mat3 = nalgebra::Matrix3<f64>;

/// Rigid transform with a rotation matrix: `pose.rotation` maps child-frame coordinates
/// to parent-frame coordinates and `pose.translation` is the child origin in the parent.
pub type Pose = nalgebra::IsometryMatrix3<f64>;

/// Geometric Jacobian of a point: 6 x N, rows `[vx, vy, vz, wx, wy, wz]` in the base
/// frame, so that `J^T [F; M]` maps a base-frame wrench at that point to joint torques.
pub type Jacobian<const N: usize> = nalgebra::SMatrix<f64, 6, N>;
