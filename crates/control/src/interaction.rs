//! Where the Cartesian admittance and the impedance act: at the tool (the thesis' case), or
//! at the point where the arm is touched, located by [`crate::contact::ContactLocator`].
//!
//! The law acts at an [`Anchor`], a point fixed to one link. At the tool it is the tool
//! frame's origin. At the contact it is the located point, held in its link's coordinates:
//! it moves with the link while the push lasts and stays where it was when the push ends,
//! so the spring brings that point back. A contact located on another link, or farther than
//! [`REANCHOR_M`] from the anchor, moves the anchor there; the admittance's offset and rate
//! then become the new point's own (its distance from where the trajectory puts it), so the
//! command does not jump. Joints past the anchor's link do not move the point: in
//! admittance they go back to their trajectory with the time constant [`DISTAL_RETURN_S`],
//! in impedance the position loop's PD holds them there.

use core::str::FromStr;
use kraken_dynamics::{Chain, Pose, Vec3};

/// Where the Cartesian admittance and the impedance act.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(u8)]
pub enum InteractionPoint {
    /// The tool frame's origin: the arm yields at the tool to the tool force that explains
    /// the external wrench best.
    #[default]
    Tool = 0,
    /// The located contact point: the arm yields there to the located force (nothing
    /// yields to a force that is not located: under `LocatorConfig::min_force_n`, a
    /// moment, a line past the arm). Needs a surface (`Controller::set_surface`).
    Contact = 1,
}

impl InteractionPoint {
    /// Both, in code order.
    pub const ALL: [InteractionPoint; 2] = [Self::Tool, Self::Contact];

    /// The name users write: `tool`, `contact`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tool => "tool",
            Self::Contact => "contact",
        }
    }

    /// The point of a code (0 tool, 1 contact).
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|p| *p as u32 == code)
    }
}

/// A name that is not `tool` or `contact`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownInteractionPoint;

impl core::fmt::Display for UnknownInteractionPoint {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("unknown interaction point (tool or contact)")
    }
}

impl core::error::Error for UnknownInteractionPoint {}

impl FromStr for InteractionPoint {
    type Err = UnknownInteractionPoint;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|p| p.name().eq_ignore_ascii_case(s.trim())).ok_or(UnknownInteractionPoint)
    }
}

/// The point the law acts at: fixed to `link`, at `point` in that link's coordinates (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchor {
    /// The link (0-based).
    pub link: usize,
    /// The point in the link's frame (m).
    pub point: Vec3,
}

impl Anchor {
    /// The tool frame's origin on the last link.
    pub fn tool<const N: usize>(chain: &Chain<N>) -> Self {
        Self { link: chain.dof().saturating_sub(1), point: chain.tool().translation.vector }
    }

    /// The point as a frame on its link (the link's orientation).
    pub fn frame(&self) -> Pose {
        Pose::translation(self.point.x, self.point.y, self.point.z)
    }
}

/// A located contact farther than this from the anchor (m), on the anchor's link, moves the
/// anchor there; nearer, the anchor stays (the located point wanders by the noise, a few
/// tenths of a millimetre at 5 N on the lab arm).
pub const REANCHOR_M: f64 = 0.01;

/// Time constant (s) with which, in admittance at a contact, the joints past the contact's
/// link (which do not move the point) go back to their trajectory.
pub const DISTAL_RETURN_S: f64 = 0.5;
