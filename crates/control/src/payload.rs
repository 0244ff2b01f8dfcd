//! What the gripper holds, in the model the estimator subtracts.
//!
//! The base sensor feels everything the arm carries. An object picked up adds its weight
//! (and, moving, its inertia) to the base wrench; unless the model carries it too, the
//! estimator reads it as an external force and the admittance yields to it (a 1 kg object
//! under a 500 N/m admittance drops the tool 2 cm). A payload is a solid sphere (a point
//! mass at radius 0) of `mass_kg` whose centre sits at `com_tool_m` in the tool frame; set it
//! when the object is lifted (`Command::SetPayload`), back to [`Payload::NONE`] when it is
//! put down. The model's last link carries it from the next cycle on.

use kraken_dynamics::{Mat3, Pose, RigidInertia, Vec3};

/// An object held at the tool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Payload {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Its centre of mass in the tool frame (m).
    pub com_tool_m: [f64; 3],
    /// Radius of the solid sphere it is taken for (m): its own rotational inertia
    /// `2/5 m r²` about its centre (0: a point mass).
    pub radius_m: f64,
}

/// Farthest a payload's centre of mass may be from the tool point (m): past that it is
/// not held by the gripper.
pub const MAX_PAYLOAD_REACH_M: f64 = 0.5;

/// Largest radius of a payload's sphere (m).
pub const MAX_PAYLOAD_RADIUS_M: f64 = 0.3;

/// Why a payload was refused, with its likely cause.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PayloadError {
    /// A number is NaN or infinite.
    NotFinite,
    /// A negative mass: nothing held weighs less than nothing.
    NegativeMass(f64),
    /// Heavier than the arm is rated for (the mass, the rating).
    TooHeavy(f64, f64),
    /// The centre of mass this far from the tool point (m).
    TooFar(f64),
    /// A negative radius or one past [`MAX_PAYLOAD_RADIUS_M`].
    Radius(f64),
}

impl core::error::Error for PayloadError {}

impl core::fmt::Display for PayloadError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "payload: not a finite number"),
            Self::NegativeMass(m) => write!(
                f,
                "payload mass {m} kg is negative: a payload is what the gripper holds, 0 for nothing (a model heavier than the arm wants identifying, not a negative payload)"
            ),
            Self::TooHeavy(m, max) => {
                write!(f, "payload mass {m} kg is more than the arm is rated for ({max} kg)")
            }
            Self::TooFar(d) => write!(
                f,
                "payload centre {d} m from the tool point, past {MAX_PAYLOAD_REACH_M} m: not held by the gripper (is it in the tool frame, in metres?)"
            ),
            Self::Radius(r) => write!(f, "payload radius {r} m: must be in 0..={MAX_PAYLOAD_RADIUS_M} m"),
        }
    }
}

impl Payload {
    /// Nothing held.
    pub const NONE: Payload = Payload { mass_kg: 0.0, com_tool_m: [0.0; 3], radius_m: 0.0 };

    /// A payload the arm can hold: finite, a mass in `0..=max_kg`, its centre within
    /// [`MAX_PAYLOAD_REACH_M`] of the tool point, a radius in `0..=`[`MAX_PAYLOAD_RADIUS_M`].
    ///
    /// # Errors
    /// The first [`PayloadError`] that applies.
    pub fn check(&self, max_kg: f64) -> Result<(), PayloadError> {
        let c = Vec3::from(self.com_tool_m);
        if !(self.mass_kg.is_finite() && c.iter().all(|v| v.is_finite()) && self.radius_m.is_finite()) {
            return Err(PayloadError::NotFinite);
        }
        if self.mass_kg < 0.0 {
            return Err(PayloadError::NegativeMass(self.mass_kg));
        }
        if self.mass_kg > max_kg {
            return Err(PayloadError::TooHeavy(self.mass_kg, max_kg));
        }
        if c.norm() > MAX_PAYLOAD_REACH_M {
            return Err(PayloadError::TooFar(c.norm()));
        }
        if !(0.0..=MAX_PAYLOAD_RADIUS_M).contains(&self.radius_m) {
            return Err(PayloadError::Radius(self.radius_m));
        }
        Ok(())
    }

    /// Its inertia in the frame of the link that carries the tool, `tool` being the tool's
    /// pose in that frame.
    pub fn inertia_in_link(&self, tool: &Pose) -> RigidInertia {
        let com = tool.transform_point(&Vec3::from(self.com_tool_m).into()).coords;
        let i = 0.4 * self.mass_kg * self.radius_m * self.radius_m;
        // A sphere's inertia is the same in every orientation.
        RigidInertia::new(self.mass_kg, com, Mat3::identity() * i)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::format;

    /// Each refusal, with its cause in words; the limits themselves are accepted.
    #[test]
    fn impossible_payloads_are_refused_with_their_cause() {
        let p = Payload { mass_kg: 1.0, com_tool_m: [0.0, 0.0, 0.05], radius_m: 0.04 };
        assert_eq!(p.check(5.0), Ok(()));
        assert_eq!(Payload { mass_kg: 5.0, com_tool_m: [0.5, 0.0, 0.0], radius_m: 0.3 }.check(5.0), Ok(()));
        assert_eq!(Payload::NONE.check(5.0), Ok(()));
        let neg = Payload { mass_kg: -0.2, ..p }.check(5.0).unwrap_err();
        assert_eq!(neg, PayloadError::NegativeMass(-0.2));
        let text = format!("{neg}");
        assert!(text.contains("negative") && text.contains("identifying"), "{text}");
        assert_eq!(Payload { mass_kg: 6.0, ..p }.check(5.0), Err(PayloadError::TooHeavy(6.0, 5.0)));
        assert_eq!(Payload { mass_kg: f64::NAN, ..p }.check(5.0), Err(PayloadError::NotFinite));
        assert_eq!(
            Payload { com_tool_m: [0.0, f64::INFINITY, 0.0], ..p }.check(5.0),
            Err(PayloadError::NotFinite)
        );
        let far = Payload { com_tool_m: [0.0, 0.0, 50.0], ..p }.check(5.0).unwrap_err();
        assert!(format!("{far}").contains("in metres"), "{far}");
        assert_eq!(Payload { radius_m: -0.01, ..p }.check(5.0), Err(PayloadError::Radius(-0.01)));
    }

    /// In the link's frame: the centre moved by the tool's pose, the sphere's inertia
    /// `2/5 m r²` about it (a second formulation: the parallel-axis inertia about the link
    /// origin).
    #[test]
    fn the_inertia_is_a_sphere_at_the_centre_in_the_link_frame() {
        let p = Payload { mass_kg: 2.0, com_tool_m: [0.0, 0.0, 0.1], radius_m: 0.05 };
        let tool = Pose::translation(0.0, 0.0, 0.15);
        let i = p.inertia_in_link(&tool);
        assert!((i.com - Vec3::new(0.0, 0.0, 0.25)).norm() < 1e-15);
        let about_origin = i.inertia_origin();
        let sphere = 0.4 * 2.0 * 0.05 * 0.05;
        assert!((about_origin[(0, 0)] - (sphere + 2.0 * 0.25 * 0.25)).abs() < 1e-12);
        assert!((about_origin[(2, 2)] - sphere).abs() < 1e-12);
    }
}
