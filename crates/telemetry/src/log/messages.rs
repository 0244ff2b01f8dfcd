//! The decoded messages of a log and their CDR encoding.

use super::cdr::{CdrError, CdrReader, CdrWriter, read_stamp, write_header};
use super::cycle::encode_cycle;
use super::marker::encode_contact_marker;

/// The names a sample's messages carry besides its values.
pub(crate) struct Frames<'a> {
    /// The joints in use, in order.
    pub joint_names: &'a [String],
    /// Frame of the external wrench, the tool force and the cycle.
    pub base_frame: &'a str,
    /// Frame of the raw sensor reading.
    pub sensor_frame: &'a str,
}

/// A sample's six messages, CDR-encoded into `buf` one after the other and each handed to
/// `put` with its index in [`SAMPLE_TOPICS`](super::SAMPLE_TOPICS).
pub(crate) fn encode_sample_into<E>(
    s: &crate::TelemetrySample,
    f: &Frames<'_>,
    buf: &mut Vec<u8>,
    mut put: impl FnMut(usize, &[u8]) -> Result<(), E>,
) -> Result<(), E> {
    let (n, t) = (s.joints().min(f.joint_names.len()), s.time_ns);
    let names = &f.joint_names[..n];
    encode_joint_state(buf, t, names, &s.q[..n], &s.qd[..n], &s.torque_cmd[..n]);
    put(0, buf)?;
    encode_joint_state(buf, t, names, &s.q_cmd[..n], &[], &s.torque_cmd[..n]);
    put(1, buf)?;
    encode_wrench(buf, t, f.sensor_frame, &s.wrench_raw);
    put(2, buf)?;
    encode_wrench(buf, t, f.base_frame, &s.wrench_ext);
    put(3, buf)?;
    encode_cycle(buf, s, f.base_frame);
    put(4, buf)?;
    encode_contact_marker(buf, s, f.base_frame);
    put(5, buf)
}

/// A sample as the log's six messages (`SAMPLE_TOPICS` order: the five sample topics, then
/// the contact marker), CDR-encoded exactly as a log stores them, each handed to `put` with
/// its topic's index: what a bridge publishes. `meta` names the joints and frames.
///
/// # Errors
/// The first error `put` returns (the messages after it are not encoded).
pub fn encode_sample<E>(
    s: &crate::TelemetrySample,
    meta: &super::LogMeta,
    buf: &mut Vec<u8>,
    put: impl FnMut(usize, &[u8]) -> Result<(), E>,
) -> Result<(), E> {
    let frames = Frames {
        joint_names: &meta.joint_names,
        base_frame: &meta.base_frame,
        sensor_frame: &meta.sensor_frame,
    };
    encode_sample_into(s, &frames, buf, put)
}

/// One `sensor_msgs/msg/JointState` (frame id empty, as joint states have no frame).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointStateMsg {
    /// Header stamp: controller monotonic time (ns).
    pub stamp_ns: u64,
    /// Joint names.
    pub names: Vec<String>,
    /// Joint positions (rad).
    pub position: Vec<f64>,
    /// Joint rates (rad/s); empty on `/joint_commands`.
    pub velocity: Vec<f64>,
    /// Joint torques (N·m): the commanded torque (the arm has no joint torque sensors).
    pub effort: Vec<f64>,
}

pub(crate) fn encode_joint_state(
    buf: &mut Vec<u8>,
    stamp_ns: u64,
    names: &[String],
    position: &[f64],
    velocity: &[f64],
    effort: &[f64],
) {
    let mut w = CdrWriter::new(buf);
    write_header(&mut w, stamp_ns, "");
    w.string_seq(names);
    w.f64_seq(position);
    w.f64_seq(velocity);
    w.f64_seq(effort);
}

impl JointStateMsg {
    /// Decode a CDR `sensor_msgs/msg/JointState` (as a log stores it).
    ///
    /// # Errors
    /// [`CdrError`]: cut short, not plain CDR, a bad string, or a sequence or string above
    /// the decoder's limits.
    pub fn from_cdr(data: &[u8]) -> Result<Self, CdrError> {
        decode_joint_state(data)
    }

    /// [`JointStateMsg::from_cdr`] into `self`, reusing its buffers (a reader of many
    /// messages allocates nothing once they are large enough and the names repeat);
    /// whether the names differ from those `self` held. On an error `self` holds part of
    /// the message.
    ///
    /// # Errors
    /// As [`JointStateMsg::from_cdr`].
    pub fn read_cdr(&mut self, data: &[u8]) -> Result<bool, CdrError> {
        decode_joint_state_into(data, self)
    }

    /// Encode as CDR into `buf` (cleared first); the header's frame id is empty.
    pub fn to_cdr(&self, buf: &mut Vec<u8>) {
        encode_joint_state(buf, self.stamp_ns, &self.names, &self.position, &self.velocity, &self.effort);
    }
}

pub(crate) fn decode_joint_state(data: &[u8]) -> Result<JointStateMsg, CdrError> {
    let mut msg = JointStateMsg::default();
    decode_joint_state_into(data, &mut msg)?;
    Ok(msg)
}

/// [`decode_joint_state`] into `msg`, reusing its buffers (nothing allocated once they are
/// large enough and the names repeat); whether the names differ from those `msg` held.
pub(crate) fn decode_joint_state_into(data: &[u8], msg: &mut JointStateMsg) -> Result<bool, CdrError> {
    let mut r = CdrReader::new(data)?;
    msg.stamp_ns = read_stamp(&mut r)?;
    // A joint state has no frame: its frame id is read (checked) and dropped.
    r.str("header.frame_id")?;
    let changed = r.string_seq_into("name", &mut msg.names)?;
    r.f64_seq_into("position", &mut msg.position)?;
    r.f64_seq_into("velocity", &mut msg.velocity)?;
    r.f64_seq_into("effort", &mut msg.effort)?;
    Ok(changed)
}

/// One `geometry_msgs/msg/WrenchStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WrenchMsg {
    /// Header stamp: controller monotonic time (ns).
    pub stamp_ns: u64,
    /// Frame the wrench is expressed in (and taken about the origin of).
    pub frame_id: String,
    /// Force (N).
    pub force: [f64; 3],
    /// Torque (N·m).
    pub torque: [f64; 3],
}

impl WrenchMsg {
    /// The wrench as `[Fx, Fy, Fz, Mx, My, Mz]`, the layout of the telemetry sample.
    pub fn as_array(&self) -> [f64; 6] {
        let (f, t) = (self.force, self.torque);
        [f[0], f[1], f[2], t[0], t[1], t[2]]
    }
}

pub(crate) fn encode_wrench(buf: &mut Vec<u8>, stamp_ns: u64, frame_id: &str, wrench: &[f64; 6]) {
    let mut w = CdrWriter::new(buf);
    write_header(&mut w, stamp_ns, frame_id);
    w.f64_array(wrench);
}

impl WrenchMsg {
    /// Decode a CDR `geometry_msgs/msg/WrenchStamped`.
    ///
    /// # Errors
    /// As [`JointStateMsg::from_cdr`].
    pub fn from_cdr(data: &[u8]) -> Result<Self, CdrError> {
        decode_wrench(data)
    }

    /// Encode as CDR into `buf` (cleared first).
    pub fn to_cdr(&self, buf: &mut Vec<u8>) {
        encode_wrench(buf, self.stamp_ns, &self.frame_id, &self.as_array());
    }
}

pub(crate) fn decode_wrench(data: &[u8]) -> Result<WrenchMsg, CdrError> {
    let mut msg = WrenchMsg::default();
    decode_wrench_into(data, &mut msg)?;
    Ok(msg)
}

/// [`decode_wrench`] into `msg`, reusing its frame id's allocation.
pub(crate) fn decode_wrench_into(data: &[u8], msg: &mut WrenchMsg) -> Result<(), CdrError> {
    let mut r = CdrReader::new(data)?;
    msg.stamp_ns = read_stamp(&mut r)?;
    r.string_into("header.frame_id", &mut msg.frame_id)?;
    msg.force = r.f64_array("wrench.force")?;
    msg.torque = r.f64_array("wrench.torque")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrench_stamped_layout() {
        let mut buf = Vec::new();
        encode_wrench(&mut buf, 2_000_000_001, "jr3", &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // sec, nanosec, len 4, "jr3\0", then six f64 from offset 16.
        assert_eq!(buf.len(), 4 + 16 + 48);
        let m = decode_wrench(&buf).unwrap();
        assert_eq!(m.stamp_ns, 2_000_000_001);
        assert_eq!(m.frame_id, "jr3");
        assert_eq!(m.as_array(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn joint_state_round_trip_with_empty_velocity() {
        let mut buf = Vec::new();
        let names = ["a".to_string(), "bb".to_string()];
        encode_joint_state(&mut buf, 7, &names, &[1.0, 2.0], &[], &[3.0, 4.0]);
        let m = decode_joint_state(&buf).unwrap();
        assert_eq!(m.names, names);
        assert_eq!(m.position, [1.0, 2.0]);
        assert!(m.velocity.is_empty());
        assert_eq!(m.effort, [3.0, 4.0]);
        assert!(decode_joint_state(&buf[..buf.len() - 1]).is_err());
    }
}
