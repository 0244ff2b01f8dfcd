//! Denavit-Hartenberg rows, standard (thesis Table 4.1) and modified (Craig).

use crate::chain::{Chain, Joint, Link, ModelError};
use crate::name::Name;
use crate::{Pose, RigidInertia, Vec3};
use core::fmt::Write;
use nalgebra::{Rotation3, Translation3};

/// The variable of a DH row and the constant it replaces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DhJoint {
    /// `theta = q + offset`; the row's constant `d` (m).
    Revolute {
        /// Link offset along z (m).
        d: f64,
    },
    /// `d = q + offset`; the row's constant `theta` (rad).
    Prismatic {
        /// Joint angle about z (rad).
        theta: f64,
    },
}

/// One DH row: `(d, theta, a, alpha, offset)`, one of `d` / `theta` being the variable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhRow {
    /// Which of `d` and `theta` moves, and the value of the other.
    pub joint: DhJoint,
    /// Link length along x (m): `a_i` (standard) or `a_{i-1}` (modified).
    pub a: f64,
    /// Link twist about x (rad): `alpha_i` (standard) or `alpha_{i-1}` (modified).
    pub alpha: f64,
    /// Added to the joint variable (rad or m).
    pub offset: f64,
}

impl DhRow {
    /// A revolute row.
    pub const fn revolute(d: f64, a: f64, alpha: f64, offset: f64) -> Self {
        Self { joint: DhJoint::Revolute { d }, a, alpha, offset }
    }

    /// A prismatic row.
    pub const fn prismatic(theta: f64, a: f64, alpha: f64, offset: f64) -> Self {
        Self { joint: DhJoint::Prismatic { theta }, a, alpha, offset }
    }
}

fn rz(t: f64) -> Pose {
    Pose::from_parts(Translation3::identity(), Rotation3::from_axis_angle(&Vec3::z_axis(), t))
}

fn rx(t: f64) -> Pose {
    Pose::from_parts(Translation3::identity(), Rotation3::from_axis_angle(&Vec3::x_axis(), t))
}

fn tz(d: f64) -> Pose {
    Pose::from_parts(Translation3::new(0.0, 0.0, d), Rotation3::identity())
}

fn tx(a: f64) -> Pose {
    Pose::from_parts(Translation3::new(a, 0.0, 0.0), Rotation3::identity())
}

fn indexed(prefix: &str, i: usize) -> Name {
    let mut s = heapless::String::<{ Name::CAPACITY }>::new();
    // "joint" / "link" and a joint index always fit.
    let _ = write!(s, "{prefix}{}", i + 1);
    Name::new(&s).unwrap_or_default()
}

impl DhRow {
    /// The joint of a standard DH row: `A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)`, link frame
    /// `i` at the far end of link `i`, joint axis the parent's z.
    pub fn standard_joint(&self, index: usize) -> Joint {
        let name = indexed("joint", index);
        let post = tx(self.a) * rx(self.alpha);
        match self.joint {
            DhJoint::Revolute { d } => {
                Joint::revolute(name, Pose::identity(), Vec3::z()).with_joint_to_link(tz(d) * post)
            }
            DhJoint::Prismatic { theta } => {
                Joint::prismatic(name, rz(theta), Vec3::z()).with_joint_to_link(post)
            }
        }
        .with_offset(self.offset)
    }

    /// The joint of a modified DH row: `A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta) Tz(d)`,
    /// link frame `i` on joint axis `i`.
    pub fn modified_joint(&self, index: usize) -> Joint {
        let name = indexed("joint", index);
        let pre = rx(self.alpha) * tx(self.a);
        match self.joint {
            DhJoint::Revolute { d } => Joint::revolute(name, pre * tz(d), Vec3::z()),
            DhJoint::Prismatic { theta } => Joint::prismatic(name, pre * rz(theta), Vec3::z()),
        }
        .with_offset(self.offset)
    }
}

impl<const N: usize> Chain<N> {
    /// A chain from standard DH rows and each link's inertia in its DH frame.
    ///
    /// Joints are named `joint1..`, links `link1..`; the tool is link frame `n`.
    ///
    /// # Errors
    /// As [`Chain::push`]; rows and inertias of different lengths give
    /// [`ModelError::ParameterCount`].
    pub fn from_standard_dh(rows: &[DhRow], links: &[RigidInertia]) -> Result<Self, ModelError> {
        Self::from_rows(rows, links, DhRow::standard_joint)
    }

    /// A chain from modified (Craig) DH rows and each link's inertia in its DH frame.
    ///
    /// # Errors
    /// As [`Chain::from_standard_dh`].
    pub fn from_modified_dh(rows: &[DhRow], links: &[RigidInertia]) -> Result<Self, ModelError> {
        Self::from_rows(rows, links, DhRow::modified_joint)
    }

    fn from_rows(
        rows: &[DhRow],
        links: &[RigidInertia],
        joint: fn(&DhRow, usize) -> Joint,
    ) -> Result<Self, ModelError> {
        if rows.len() != links.len() {
            return Err(ModelError::ParameterCount { expected: rows.len(), got: links.len() });
        }
        let mut chain = Self::new();
        for (i, (row, inertia)) in rows.iter().zip(links).enumerate() {
            chain.push(joint(row, i), Link { name: indexed("link", i), inertia: *inertia })?;
        }
        chain.set_frame_names(Name::new(crate::frames::BASE)?, Name::new(crate::frames::TOOL)?);
        Ok(chain)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use core::f64::consts::FRAC_PI_2;

    /// Textbook standard DH matrix, written out element by element.
    fn standard_matrix(theta: f64, d: f64, a: f64, alpha: f64) -> nalgebra::Matrix4<f64> {
        let (st, ct) = theta.sin_cos();
        let (sa, ca) = alpha.sin_cos();
        nalgebra::Matrix4::new(
            ct,
            -st * ca,
            st * sa,
            a * ct,
            st,
            ct * ca,
            -ct * sa,
            a * st,
            0.0,
            sa,
            ca,
            d,
            0.0,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Textbook modified DH matrix (Craig 2005, eq. 3.6).
    fn modified_matrix(theta: f64, d: f64, a: f64, alpha: f64) -> nalgebra::Matrix4<f64> {
        let (st, ct) = theta.sin_cos();
        let (sa, ca) = alpha.sin_cos();
        nalgebra::Matrix4::new(
            ct,
            -st,
            0.0,
            a,
            st * ca,
            ct * ca,
            -sa,
            -sa * d,
            st * sa,
            ct * sa,
            ca,
            ca * d,
            0.0,
            0.0,
            0.0,
            1.0,
        )
    }

    #[test]
    fn dh_joints_match_textbook_matrices() {
        let row = DhRow::revolute(0.25, 0.3, -FRAC_PI_2 * 0.7, 0.2);
        for q in [-1.0, 0.0, 0.9] {
            let t = row.standard_joint(0).transform(q).to_homogeneous();
            assert_relative_eq!(t, standard_matrix(q + 0.2, 0.25, 0.3, -FRAC_PI_2 * 0.7), epsilon = 1e-12);
            let t = row.modified_joint(0).transform(q).to_homogeneous();
            assert_relative_eq!(t, modified_matrix(q + 0.2, 0.25, 0.3, -FRAC_PI_2 * 0.7), epsilon = 1e-12);
        }
        let row = DhRow::prismatic(0.4, 0.1, 0.5, 0.05);
        let t = row.standard_joint(0).transform(0.2).to_homogeneous();
        assert_relative_eq!(t, standard_matrix(0.4, 0.25, 0.1, 0.5), epsilon = 1e-12);
        let t = row.modified_joint(0).transform(0.2).to_homogeneous();
        assert_relative_eq!(t, modified_matrix(0.4, 0.25, 0.1, 0.5), epsilon = 1e-12);
    }
}
