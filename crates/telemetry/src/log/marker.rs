//! The `visualization_msgs/msg/Marker` message: its writer ([`write_marker`]), one marker
//! as the log has it ([`ViewMarker`]), the contact marker of `/kraken/contact`
//! ([`ContactMarker`]) and the constants they are drawn with.

use kraken_dynamics::Vec3;

use super::cdr::{CdrWriter, write_header};
use crate::TelemetrySample;

/// Length of the `/kraken/contact` arrow per newton of contact force (m/N): 1 cm per N.
pub const CONTACT_ARROW_M_PER_N: f64 = 0.01;
/// Shaft diameter of the contact arrow (m), the marker's `scale.x`.
pub const CONTACT_ARROW_SHAFT_DIAMETER_M: f64 = 0.008;
/// Head diameter of the contact arrow (m), the marker's `scale.y`.
pub const CONTACT_ARROW_HEAD_DIAMETER_M: f64 = 0.016;
/// Head length of the contact arrow (m), the marker's `scale.z`.
pub const CONTACT_ARROW_HEAD_LENGTH_M: f64 = 0.02;
/// Colour of the contact arrow, `[r, g, b, a]` in 0..1: red.
pub const CONTACT_ARROW_RGBA: [f32; 4] = [1.0, 0.15, 0.1, 1.0];
/// Namespace (`ns`) of the contact marker.
pub const CONTACT_MARKER_NS: &str = "kraken/contact";
/// Id of the contact marker in its namespace: one arrow, replaced each cycle.
pub const CONTACT_MARKER_ID: i32 = 0;
/// `visualization_msgs/msg/Marker` `type` ARROW.
pub const MARKER_ARROW: i32 = 0;
/// `visualization_msgs/msg/Marker` `action` ADD (also MODIFY).
pub const MARKER_ADD: i32 = 0;
/// `visualization_msgs/msg/Marker` `action` DELETE (the marker of the same `ns` and `id`).
pub const MARKER_DELETE: i32 = 2;

/// `contact_state` of a located contact (`kraken_control::contact::ContactState::code`).
const CONTACT_LOCATED: u32 = kraken_control::contact::ContactState::Located.code() as u32;

/// What `/kraken/contact` shows of a sample: an arrow onto the located contact point, or
/// the removal of the last one. The log and the live relay draw the same from it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ContactMarker {
    /// ADD an ARROW through `points = [tail, head]` (base frame, m): `head` is the contact
    /// point, `tail = point - force * CONTACT_ARROW_M_PER_N`, so the arrow points into the
    /// surface along the force on the arm and its length shows the force (1 cm per N).
    Arrow {
        /// `[tail, head]`.
        points: [[f64; 3]; 2],
    },
    /// DELETE the arrow: no contact located this cycle.
    Delete,
}

impl ContactMarker {
    /// The marker of sample `s`: an arrow when its contact is located (`contact_state` 0)
    /// with a finite point and force, otherwise a deletion.
    pub fn of(s: &TelemetrySample) -> Self {
        let (p, f) = (s.contact_point, s.contact_force);
        if s.contact_state != CONTACT_LOCATED || !p.iter().chain(&f).all(|v| v.is_finite()) {
            return Self::Delete;
        }
        let tail = core::array::from_fn(|i| p[i] - f[i] * CONTACT_ARROW_M_PER_N);
        Self::Arrow { points: [tail, p] }
    }

    /// The marker's `action`: [`MARKER_ADD`] or [`MARKER_DELETE`].
    pub fn action(&self) -> i32 {
        match self {
            Self::Arrow { .. } => MARKER_ADD,
            Self::Delete => MARKER_DELETE,
        }
    }

    /// The marker's `points`: `[tail, head]` for an arrow, none for a deletion.
    pub fn points(&self) -> &[[f64; 3]] {
        match self {
            Self::Arrow { points } => points,
            Self::Delete => &[],
        }
    }
}

/// The `visualization_msgs/msg/Marker` of `s` on `/kraken/contact`, field for field in
/// the order of the schema text (`schemas::MARKER_MSG`); allocates nothing once `buf` has
/// grown to a message.
pub(crate) fn encode_contact_marker(buf: &mut Vec<u8>, s: &TelemetrySample, frame_id: &str) {
    let mut w = CdrWriter::new(buf);
    write_marker(&mut w, s.time_ns, frame_id, &ViewMarker::contact(s));
}

/// The frame a marker is drawn in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerFrame {
    /// The base frame (the chain's root).
    Base,
    /// The force sensor's frame.
    Sensor,
}

/// One marker of `/kraken/markers`, as `visualization_msgs/msg/Marker` has it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewMarker {
    /// Namespace (`MARKER_NS_*`).
    pub ns: &'static str,
    /// Id within the namespace.
    pub id: i32,
    /// Marker type: 0 ARROW, 2 SPHERE.
    pub kind: i32,
    /// 0 ADD, 2 DELETE (nothing to draw this time: not finite, not known, not in a mode
    /// that has it).
    pub action: i32,
    /// The frame of `pose` and `points`.
    pub frame: MarkerFrame,
    /// Position `[x, y, z]` then orientation `[x, y, z, w]`.
    pub pose: [f64; 7],
    /// ARROW through points: shaft diameter, head diameter, head length; ARROW by pose:
    /// length, width, height; SPHERE: diameters.
    pub scale: [f64; 3],
    /// RGBA, 0..1.
    pub color: [f32; 4],
    /// An arrow's `[tail, head]`; empty for the others.
    pub points: [[f64; 3]; 2],
    /// How many of `points` are used (0 or 2).
    pub point_count: usize,
}

/// Marker type ARROW.
pub(crate) const ARROW: i32 = MARKER_ARROW;
/// Marker type SPHERE.
pub(crate) const SPHERE: i32 = 2;
/// The identity pose, `[x, y, z]` then `[x, y, z, w]`.
pub(crate) const IDENTITY: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
/// An arrow's scale as the contact arrow's.
const ARROW_SCALE: [f64; 3] =
    [CONTACT_ARROW_SHAFT_DIAMETER_M, CONTACT_ARROW_HEAD_DIAMETER_M, CONTACT_ARROW_HEAD_LENGTH_M];

impl ViewMarker {
    /// An ARROW from `tail` to `head`, or a DELETE when either is not finite.
    pub(crate) fn arrow(
        ns: &'static str,
        frame: MarkerFrame,
        color: [f32; 4],
        tail: Vec3,
        head: Vec3,
    ) -> Self {
        let finite = tail.iter().chain(head.iter()).all(|v| v.is_finite());
        Self {
            ns,
            id: 0,
            kind: ARROW,
            action: if finite { MARKER_ADD } else { MARKER_DELETE },
            frame,
            pose: IDENTITY,
            scale: ARROW_SCALE,
            color,
            points: if finite { [tail.into(), head.into()] } else { [[0.0; 3]; 2] },
            point_count: if finite { 2 } else { 0 },
        }
    }

    /// The marker's points in use.
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points[..self.point_count]
    }

    /// `/kraken/contact`'s marker of sample `s` ([`ContactMarker`]):
    /// an arrow onto the located contact point, in the base frame, or its deletion.
    pub fn contact(s: &TelemetrySample) -> Self {
        let marker = ContactMarker::of(s);
        let mut points = [[0.0; 3]; 2];
        let used = marker.points();
        points[..used.len()].copy_from_slice(used);
        Self {
            ns: CONTACT_MARKER_NS,
            id: CONTACT_MARKER_ID,
            kind: ARROW,
            action: marker.action(),
            frame: MarkerFrame::Base,
            pose: IDENTITY,
            scale: ARROW_SCALE,
            color: CONTACT_ARROW_RGBA,
            points,
            point_count: used.len(),
        }
    }
}

/// One `visualization_msgs/msg/Marker`, field for field in the order of the schema text
/// (`schemas::MARKER_MSG`): alone on `/kraken/contact`, or an element of a `MarkerArray`.
pub(crate) fn write_marker(w: &mut CdrWriter<'_>, stamp_ns: u64, frame_id: &str, m: &ViewMarker) {
    write_header(w, stamp_ns, frame_id);
    w.string(m.ns);
    w.i32(m.id);
    w.i32(m.kind);
    w.i32(m.action);
    w.f64_array(&m.pose);
    w.f64_array(&m.scale);
    for c in m.color {
        w.f32(c);
    }
    // lifetime 0 (until the next marker replaces or deletes it), not frame locked.
    w.i32(0);
    w.u32(0);
    w.bool(false);
    w.len(m.point_count);
    for p in m.points() {
        w.f64_array(p);
    }
    w.len(0); // colors
    w.string(""); // text
    w.string(""); // mesh_resource
    w.bool(false); // mesh_use_embedded_materials
}
