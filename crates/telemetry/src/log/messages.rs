//! The decoded messages of a log and their CDR encoding.

use super::cdr::{CdrError, CdrReader, CdrWriter, read_header, read_stamp, write_header};
use super::marker::encode_contact_marker;
use crate::CycleTiming;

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

/// One `kraken_msgs/msg/Cycle`: what the cycle did besides joints and wrenches.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CycleMsg {
    /// Header stamp: controller monotonic time (ns).
    pub stamp_ns: u64,
    /// Header frame id: the base frame, the frame of `tool_force`.
    pub frame_id: String,
    /// Cycle number from 0.
    pub cycle: u64,
    /// Phase: 0 init, 1 tare, 2 ready, 3 running, 4 fault.
    pub phase: u8,
    /// Mode while running (0 position, 1 joint admittance, 2 Cartesian admittance, 3
    /// impedance), 255 otherwise.
    pub mode: u8,
    /// The stop carried out in the fault phase (0, 1, 2), 255 otherwise.
    pub stop: u8,
    /// Latched faults, bit `kraken_control::Fault as u8`.
    pub faults: u32,
    /// Force sensor sample counter.
    pub sensor_counter: u32,
    /// Joints whose reference is held at a soft limit, bit `j` for joint `j`.
    pub soft_limited: u32,
    /// Warnings that are not faults: bit 0, the log writer stopped on an error.
    pub warnings: u32,
    /// How late the loop woke after its deadline (ns).
    pub wake_late_ns: u32,
    /// Compute time of the cycle (ns).
    pub compute_ns: u32,
    /// Period since the previous wake-up (ns).
    pub period_ns: u32,
    /// Overruns so far.
    pub overruns: u32,
    /// CPU time the hybrid wake spun before this cycle's deadline (ns; 0 sleeping, or a log
    /// written before the field).
    pub spin_ns: u32,
    /// Share of the external wrench a tool force cannot explain (0..1).
    pub unexplained: f64,
    /// Estimated tool force, base frame (N).
    pub tool_force: [f64; 3],
    /// Drive commands (V), one per joint.
    pub volts: Vec<f64>,
    /// Estimated joint accelerations (rad/s²), one per joint.
    pub acceleration: Vec<f64>,
    /// Where the arm is touched: 0 located, 1 no force, 2 not a point force, 3 the line
    /// misses the arm, 4 no surface (also for logs written before the field).
    pub contact_state: u32,
    /// The link touched, 0-based; -1 when not located.
    pub contact_link: i32,
    /// The contact point, base frame (m); zero when not located.
    pub contact_point: [f64; 3],
    /// The force at the contact point, base frame (N); zero when not located.
    pub contact_force: [f64; 3],
    /// The manipulability of the tool's controlled directions; NaN for logs written before
    /// the field.
    pub manipulability: f64,
    /// The gripper's opening (m); NaN for logs written before the gripper fields.
    pub gripper_width: f64,
    /// The gripper's grip force (N); NaN for logs written before the gripper fields.
    pub gripper_force: f64,
    /// The gripper's state (0 none .. 5 unreadable); 0 for logs written before.
    pub gripper_state: u8,
    /// Gravity in the base frame the model used (m/s²); NaN for logs written before the
    /// base motion fields, as the four below.
    pub base_gravity: [f64; 3],
    /// The base's angular velocity, base frame (rad/s).
    pub base_angular_velocity: [f64; 3],
    /// The base's angular acceleration, base frame (rad/s²).
    pub base_angular_acceleration: [f64; 3],
    /// The base origin's acceleration without gravity, base frame (m/s²).
    pub base_linear_acceleration: [f64; 3],
    /// The water's velocity relative to the base origin, base frame (m/s).
    pub water_velocity: [f64; 3],
    /// The Cartesian spring's rest point, base frame (m); NaN without one, and for logs
    /// written before the field, as `applied_force`.
    pub equilibrium: [f64; 3],
    /// The force the simulated world applies, base frame (N); NaN on a real arm.
    pub applied_force: [f64; 3],
}

impl CycleMsg {
    /// The loop timing of the cycle.
    pub fn timing(&self) -> CycleTiming {
        CycleTiming {
            wake_late_ns: self.wake_late_ns,
            compute_ns: self.compute_ns,
            period_ns: self.period_ns,
            overruns: self.overruns,
            spin_ns: self.spin_ns,
        }
    }
}

/// The cycle message of `s`. The log's one exhaustive look at the sample: a new field does
/// not compile until it has a place here or in another topic (`writer::write_sample`).
pub(crate) fn encode_cycle(buf: &mut Vec<u8>, s: &crate::TelemetrySample, frame_id: &str) {
    let n = s.joints();
    let crate::TelemetrySample {
        time_ns,
        cycle,
        dof: _, // the length of the joint arrays
        gripper_state,
        phase,
        mode,
        stop,
        faults,
        sensor_counter,
        soft_limited,
        warnings,
        q: _,          // joint states
        qd: _,         // joint states
        q_cmd: _,      // joint commands
        torque_cmd: _, // joint states and commands
        wrench_raw: _, // base wrench
        wrench_ext: _, // external wrench
        qdd,
        volts,
        tool_force,
        unexplained,
        manipulability,
        gripper_width,
        gripper_force,
        contact_state,
        contact_link,
        contact_point,
        contact_force,
        base_gravity,
        base_angular_velocity,
        base_angular_acceleration,
        base_linear_acceleration,
        water_velocity,
        equilibrium,
        applied_force,
        timing: CycleTiming { wake_late_ns, compute_ns, period_ns, overruns, spin_ns },
    } = s;
    let mut w = CdrWriter::new(buf);
    write_header(&mut w, *time_ns, frame_id);
    w.u64(*cycle);
    w.u8(*phase);
    w.u8(*mode);
    w.u8(*stop);
    w.u32(*faults);
    w.u32(*sensor_counter);
    w.u32(*soft_limited);
    w.u32(*warnings);
    w.u32(*wake_late_ns);
    w.u32(*compute_ns);
    w.u32(*period_ns);
    w.u32(*overruns);
    w.f64(*unexplained);
    w.f64_array(tool_force);
    w.f64_seq(&volts[..n]);
    w.f64_seq(&qdd[..n]);
    w.u32(*contact_state);
    w.i32(*contact_link);
    w.f64_array(contact_point);
    w.f64_array(contact_force);
    w.f64(*manipulability);
    w.f64(*gripper_width);
    w.f64(*gripper_force);
    w.u8(*gripper_state);
    for v in [
        base_gravity,
        base_angular_velocity,
        base_angular_acceleration,
        base_linear_acceleration,
        water_velocity,
    ] {
        w.f64_array(v);
    }
    w.u32(*spin_ns);
    w.f64_array(equilibrium);
    w.f64_array(applied_force);
}

impl CycleMsg {
    /// Decode a CDR `kraken_msgs/msg/Cycle`.
    ///
    /// # Errors
    /// As [`JointStateMsg::from_cdr`].
    pub fn from_cdr(data: &[u8]) -> Result<Self, CdrError> {
        decode_cycle(data)
    }

    /// Encode as CDR into `buf` (cleared first), field for field as the log's writer does.
    pub fn to_cdr(&self, buf: &mut Vec<u8>) {
        // Exhaustive: a new field does not compile until it is written.
        let CycleMsg {
            stamp_ns,
            frame_id,
            cycle,
            phase,
            mode,
            stop,
            faults,
            sensor_counter,
            soft_limited,
            warnings,
            wake_late_ns,
            compute_ns,
            period_ns,
            overruns,
            unexplained,
            tool_force,
            volts,
            acceleration,
            contact_state,
            contact_link,
            contact_point,
            contact_force,
            manipulability,
            gripper_width,
            gripper_force,
            gripper_state,
            base_gravity,
            base_angular_velocity,
            base_angular_acceleration,
            base_linear_acceleration,
            water_velocity,
            spin_ns,
            equilibrium,
            applied_force,
        } = self;
        let mut w = CdrWriter::new(buf);
        write_header(&mut w, *stamp_ns, frame_id);
        w.u64(*cycle);
        w.u8(*phase);
        w.u8(*mode);
        w.u8(*stop);
        for v in
            [faults, sensor_counter, soft_limited, warnings, wake_late_ns, compute_ns, period_ns, overruns]
        {
            w.u32(*v);
        }
        w.f64(*unexplained);
        w.f64_array(tool_force);
        w.f64_seq(volts);
        w.f64_seq(acceleration);
        w.u32(*contact_state);
        w.i32(*contact_link);
        w.f64_array(contact_point);
        w.f64_array(contact_force);
        w.f64(*manipulability);
        w.f64(*gripper_width);
        w.f64(*gripper_force);
        w.u8(*gripper_state);
        for v in [
            base_gravity,
            base_angular_velocity,
            base_angular_acceleration,
            base_linear_acceleration,
            water_velocity,
        ] {
            w.f64_array(v);
        }
        w.u32(*spin_ns);
        w.f64_array(equilibrium);
        w.f64_array(applied_force);
    }
}

pub(crate) fn decode_cycle(data: &[u8]) -> Result<CycleMsg, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = read_header(&mut r)?;
    let mut msg = CycleMsg {
        stamp_ns,
        frame_id,
        cycle: r.u64("cycle")?,
        phase: r.u8("phase")?,
        mode: r.u8("mode")?,
        stop: r.u8("stop")?,
        faults: r.u32("faults")?,
        sensor_counter: r.u32("sensor_counter")?,
        soft_limited: r.u32("soft_limited")?,
        warnings: r.u32("warnings")?,
        wake_late_ns: r.u32("wake_late_ns")?,
        compute_ns: r.u32("compute_ns")?,
        period_ns: r.u32("period_ns")?,
        overruns: r.u32("overruns")?,
        unexplained: r.f64("unexplained")?,
        tool_force: r.f64_array("tool_force")?,
        volts: r.f64_seq("volts")?,
        acceleration: r.f64_seq("acceleration")?,
        contact_state: 4,
        contact_link: -1,
        contact_point: [0.0; 3],
        contact_force: [0.0; 3],
        manipulability: f64::NAN,
        gripper_width: f64::NAN,
        gripper_force: f64::NAN,
        gripper_state: 0,
        base_gravity: [f64::NAN; 3],
        base_angular_velocity: [f64::NAN; 3],
        base_angular_acceleration: [f64::NAN; 3],
        base_linear_acceleration: [f64::NAN; 3],
        water_velocity: [f64::NAN; 3],
        spin_ns: 0,
        equilibrium: [f64::NAN; 3],
        applied_force: [f64::NAN; 3],
    };
    // The contact fields came later, the manipulability after them: a log written before
    // them ends here.
    if !r.at_end() {
        msg.contact_state = r.u32("contact_state")?;
        msg.contact_link = r.i32("contact_link")?;
        msg.contact_point = r.f64_array("contact_point")?;
        msg.contact_force = r.f64_array("contact_force")?;
    }
    if !r.at_end() {
        msg.manipulability = r.f64("manipulability")?;
    }
    if !r.at_end() {
        msg.gripper_width = r.f64("gripper_width")?;
        msg.gripper_force = r.f64("gripper_force")?;
        msg.gripper_state = r.u8("gripper_state")?;
    }
    if !r.at_end() {
        msg.base_gravity = r.f64_array("base_gravity")?;
        msg.base_angular_velocity = r.f64_array("base_angular_velocity")?;
        msg.base_angular_acceleration = r.f64_array("base_angular_acceleration")?;
        msg.base_linear_acceleration = r.f64_array("base_linear_acceleration")?;
        msg.water_velocity = r.f64_array("water_velocity")?;
    }
    if !r.at_end() {
        msg.spin_ns = r.u32("spin_ns")?;
    }
    if !r.at_end() {
        msg.equilibrium = r.f64_array("equilibrium")?;
        msg.applied_force = r.f64_array("applied_force")?;
    }
    Ok(msg)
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

    #[test]
    fn cycle_to_cdr_is_what_the_writer_writes() {
        let mut s = crate::TelemetrySample {
            time_ns: 3_000_000_005,
            cycle: 9,
            dof: 2,
            phase: 3,
            ..Default::default()
        };
        s.volts[..2].copy_from_slice(&[1.5, -2.0]);
        s.qdd[..2].copy_from_slice(&[0.25, 4.0]);
        s.tool_force = [1.0, 2.0, 3.0];
        s.timing.overruns = 7;
        let mut written = Vec::new();
        encode_cycle(&mut written, &s, "base");
        let m = CycleMsg::from_cdr(&written).unwrap();
        assert_eq!(
            (m.stamp_ns, m.cycle, m.volts.as_slice(), m.overruns),
            (s.time_ns, 9, &[1.5, -2.0][..], 7)
        );
        let mut again = Vec::new();
        m.to_cdr(&mut again);
        assert_eq!(again, written);
    }
}
