//! The cycle message, `kraken_msgs/msg/Cycle`: its wire layout written once ([`CycleView::visit`]).
//!
//! A [`CycleView`] borrows the message from a [`TelemetrySample`] (the log writer, the
//! bridge) or from a decoded [`CycleMsg`], and walks its fields in wire order through a
//! [`CycleVisitor`]: the CDR writer is one visitor (the log and [`CycleMsg::to_cdr`] write
//! the same bytes through it), the tests' is another, which checks the walk against the
//! schema text ([`CYCLE_MSG`](super::CYCLE_MSG)) and host-cli's JSON schema. The reader,
//! [`decode_cycle`], is its own function, tested against the writer.

use super::cdr::{CdrError, CdrReader, CdrWriter, read_header, write_header};
use crate::{CycleTiming, TelemetrySample};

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

/// Receives the fields of a `kraken_msgs/msg/Cycle` in wire order ([`CycleView::visit`]),
/// each by its name in the schema text ([`CYCLE_MSG`](super::CYCLE_MSG)) and its type.
pub trait CycleVisitor {
    /// `std_msgs/Header header`: the stamp (ns) and the frame id.
    fn header(&mut self, stamp_ns: u64, frame_id: &str);
    /// A `uint8`.
    fn u8(&mut self, name: &'static str, v: u8);
    /// A `uint32`.
    fn u32(&mut self, name: &'static str, v: u32);
    /// An `int32`.
    fn i32(&mut self, name: &'static str, v: i32);
    /// A `uint64`.
    fn u64(&mut self, name: &'static str, v: u64);
    /// A `float64`.
    fn f64(&mut self, name: &'static str, v: f64);
    /// A `float64[3]`.
    fn f64x3(&mut self, name: &'static str, v: &[f64; 3]);
    /// A `float64[]`.
    fn f64_seq(&mut self, name: &'static str, v: &[f64]);
}

/// A `kraken_msgs/msg/Cycle` borrowed from a [`TelemetrySample`] ([`CycleView::of_sample`])
/// or a [`CycleMsg`] ([`CycleMsg::view`]): the fields of [`CycleMsg`], the frame id and the
/// per-joint sequences borrowed. Building one copies a few hundred bytes, allocates nothing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleView<'a> {
    /// [`CycleMsg::stamp_ns`].
    pub stamp_ns: u64,
    /// [`CycleMsg::frame_id`].
    pub frame_id: &'a str,
    /// [`CycleMsg::cycle`].
    pub cycle: u64,
    /// [`CycleMsg::phase`].
    pub phase: u8,
    /// [`CycleMsg::mode`].
    pub mode: u8,
    /// [`CycleMsg::stop`].
    pub stop: u8,
    /// [`CycleMsg::faults`].
    pub faults: u32,
    /// [`CycleMsg::sensor_counter`].
    pub sensor_counter: u32,
    /// [`CycleMsg::soft_limited`].
    pub soft_limited: u32,
    /// [`CycleMsg::warnings`].
    pub warnings: u32,
    /// [`CycleMsg::wake_late_ns`].
    pub wake_late_ns: u32,
    /// [`CycleMsg::compute_ns`].
    pub compute_ns: u32,
    /// [`CycleMsg::period_ns`].
    pub period_ns: u32,
    /// [`CycleMsg::overruns`].
    pub overruns: u32,
    /// [`CycleMsg::spin_ns`].
    pub spin_ns: u32,
    /// [`CycleMsg::unexplained`].
    pub unexplained: f64,
    /// [`CycleMsg::tool_force`].
    pub tool_force: [f64; 3],
    /// [`CycleMsg::volts`].
    pub volts: &'a [f64],
    /// [`CycleMsg::acceleration`].
    pub acceleration: &'a [f64],
    /// [`CycleMsg::contact_state`].
    pub contact_state: u32,
    /// [`CycleMsg::contact_link`].
    pub contact_link: i32,
    /// [`CycleMsg::contact_point`].
    pub contact_point: [f64; 3],
    /// [`CycleMsg::contact_force`].
    pub contact_force: [f64; 3],
    /// [`CycleMsg::manipulability`].
    pub manipulability: f64,
    /// [`CycleMsg::gripper_width`].
    pub gripper_width: f64,
    /// [`CycleMsg::gripper_force`].
    pub gripper_force: f64,
    /// [`CycleMsg::gripper_state`].
    pub gripper_state: u8,
    /// [`CycleMsg::base_gravity`].
    pub base_gravity: [f64; 3],
    /// [`CycleMsg::base_angular_velocity`].
    pub base_angular_velocity: [f64; 3],
    /// [`CycleMsg::base_angular_acceleration`].
    pub base_angular_acceleration: [f64; 3],
    /// [`CycleMsg::base_linear_acceleration`].
    pub base_linear_acceleration: [f64; 3],
    /// [`CycleMsg::water_velocity`].
    pub water_velocity: [f64; 3],
    /// [`CycleMsg::equilibrium`].
    pub equilibrium: [f64; 3],
    /// [`CycleMsg::applied_force`].
    pub applied_force: [f64; 3],
}

impl<'a> CycleView<'a> {
    /// The cycle message of `s` in the frame `frame_id` (the base frame). The log's one
    /// exhaustive look at the sample: a new field does not compile until it has a place
    /// here or in another topic (`writer::write_sample`).
    pub fn of_sample(s: &'a TelemetrySample, frame_id: &'a str) -> Self {
        let n = s.joints();
        let TelemetrySample {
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
        Self {
            stamp_ns: *time_ns,
            frame_id,
            cycle: *cycle,
            phase: *phase,
            mode: *mode,
            stop: *stop,
            faults: *faults,
            sensor_counter: *sensor_counter,
            soft_limited: *soft_limited,
            warnings: *warnings,
            wake_late_ns: *wake_late_ns,
            compute_ns: *compute_ns,
            period_ns: *period_ns,
            overruns: *overruns,
            spin_ns: *spin_ns,
            unexplained: *unexplained,
            tool_force: *tool_force,
            volts: &volts[..n],
            acceleration: &qdd[..n],
            contact_state: *contact_state,
            contact_link: *contact_link,
            contact_point: *contact_point,
            contact_force: *contact_force,
            manipulability: *manipulability,
            gripper_width: *gripper_width,
            gripper_force: *gripper_force,
            gripper_state: *gripper_state,
            base_gravity: *base_gravity,
            base_angular_velocity: *base_angular_velocity,
            base_angular_acceleration: *base_angular_acceleration,
            base_linear_acceleration: *base_linear_acceleration,
            water_velocity: *water_velocity,
            equilibrium: *equilibrium,
            applied_force: *applied_force,
        }
    }

    /// Hand every field to `v` in wire order: the one place the layout is written. Fields
    /// added to the message go at the end (readers of older logs stop where those end).
    pub fn visit<V: CycleVisitor + ?Sized>(&self, v: &mut V) {
        // Exhaustive: a new field does not compile until it is visited.
        let CycleView {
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
            spin_ns,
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
            equilibrium,
            applied_force,
        } = self;
        v.header(*stamp_ns, frame_id);
        v.u64("cycle", *cycle);
        v.u8("phase", *phase);
        v.u8("mode", *mode);
        v.u8("stop", *stop);
        v.u32("faults", *faults);
        v.u32("sensor_counter", *sensor_counter);
        v.u32("soft_limited", *soft_limited);
        v.u32("warnings", *warnings);
        v.u32("wake_late_ns", *wake_late_ns);
        v.u32("compute_ns", *compute_ns);
        v.u32("period_ns", *period_ns);
        v.u32("overruns", *overruns);
        v.f64("unexplained", *unexplained);
        v.f64x3("tool_force", tool_force);
        v.f64_seq("volts", volts);
        v.f64_seq("acceleration", acceleration);
        v.u32("contact_state", *contact_state);
        v.i32("contact_link", *contact_link);
        v.f64x3("contact_point", contact_point);
        v.f64x3("contact_force", contact_force);
        v.f64("manipulability", *manipulability);
        v.f64("gripper_width", *gripper_width);
        v.f64("gripper_force", *gripper_force);
        v.u8("gripper_state", *gripper_state);
        v.f64x3("base_gravity", base_gravity);
        v.f64x3("base_angular_velocity", base_angular_velocity);
        v.f64x3("base_angular_acceleration", base_angular_acceleration);
        v.f64x3("base_linear_acceleration", base_linear_acceleration);
        v.f64x3("water_velocity", water_velocity);
        v.u32("spin_ns", *spin_ns);
        v.f64x3("equilibrium", equilibrium);
        v.f64x3("applied_force", applied_force);
    }

    /// Encode as CDR into `buf` (cleared first).
    pub(crate) fn write_cdr(&self, buf: &mut Vec<u8>) {
        self.visit(&mut CdrWriter::new(buf));
    }
}

/// The CDR writer: each field at its alignment, names unused.
impl CycleVisitor for CdrWriter<'_> {
    fn header(&mut self, stamp_ns: u64, frame_id: &str) {
        write_header(self, stamp_ns, frame_id);
    }

    fn u8(&mut self, _: &'static str, v: u8) {
        CdrWriter::u8(self, v);
    }

    fn u32(&mut self, _: &'static str, v: u32) {
        CdrWriter::u32(self, v);
    }

    fn i32(&mut self, _: &'static str, v: i32) {
        CdrWriter::i32(self, v);
    }

    fn u64(&mut self, _: &'static str, v: u64) {
        CdrWriter::u64(self, v);
    }

    fn f64(&mut self, _: &'static str, v: f64) {
        CdrWriter::f64(self, v);
    }

    fn f64x3(&mut self, _: &'static str, v: &[f64; 3]) {
        self.f64_array(v);
    }

    fn f64_seq(&mut self, _: &'static str, v: &[f64]) {
        CdrWriter::f64_seq(self, v);
    }
}

/// The cycle message of `s`, CDR-encoded into `buf` (cleared first): what the log's writer
/// calls per sample.
pub(crate) fn encode_cycle(buf: &mut Vec<u8>, s: &TelemetrySample, frame_id: &str) {
    CycleView::of_sample(s, frame_id).write_cdr(buf);
}

impl CycleMsg {
    /// The message as a [`CycleView`], borrowing its frame id and sequences.
    pub fn view(&self) -> CycleView<'_> {
        // Exhaustive: a new field does not compile until it is in the view.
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
        CycleView {
            stamp_ns: *stamp_ns,
            frame_id,
            cycle: *cycle,
            phase: *phase,
            mode: *mode,
            stop: *stop,
            faults: *faults,
            sensor_counter: *sensor_counter,
            soft_limited: *soft_limited,
            warnings: *warnings,
            wake_late_ns: *wake_late_ns,
            compute_ns: *compute_ns,
            period_ns: *period_ns,
            overruns: *overruns,
            spin_ns: *spin_ns,
            unexplained: *unexplained,
            tool_force: *tool_force,
            volts,
            acceleration,
            contact_state: *contact_state,
            contact_link: *contact_link,
            contact_point: *contact_point,
            contact_force: *contact_force,
            manipulability: *manipulability,
            gripper_width: *gripper_width,
            gripper_force: *gripper_force,
            gripper_state: *gripper_state,
            base_gravity: *base_gravity,
            base_angular_velocity: *base_angular_velocity,
            base_angular_acceleration: *base_angular_acceleration,
            base_linear_acceleration: *base_linear_acceleration,
            water_velocity: *water_velocity,
            equilibrium: *equilibrium,
            applied_force: *applied_force,
        }
    }

    /// Decode a CDR `kraken_msgs/msg/Cycle`.
    ///
    /// # Errors
    /// As [`JointStateMsg::from_cdr`](super::JointStateMsg::from_cdr).
    pub fn from_cdr(data: &[u8]) -> Result<Self, CdrError> {
        decode_cycle(data)
    }

    /// Encode as CDR into `buf` (cleared first), field for field as the log's writer does
    /// (both walk [`CycleView::visit`]).
    pub fn to_cdr(&self, buf: &mut Vec<u8>) {
        self.view().write_cdr(buf);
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
    use crate::fixtures::rich_sample;
    use crate::log::CYCLE_MSG;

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

    /// Each field's name and type in wire order, spelled as in the schema text.
    #[derive(Default)]
    struct Layout(Vec<(&'static str, &'static str)>);

    impl CycleVisitor for Layout {
        fn header(&mut self, _: u64, _: &str) {
            self.0.push(("header", "std_msgs/Header"));
        }
        fn u8(&mut self, name: &'static str, _: u8) {
            self.0.push((name, "uint8"));
        }
        fn u32(&mut self, name: &'static str, _: u32) {
            self.0.push((name, "uint32"));
        }
        fn i32(&mut self, name: &'static str, _: i32) {
            self.0.push((name, "int32"));
        }
        fn u64(&mut self, name: &'static str, _: u64) {
            self.0.push((name, "uint64"));
        }
        fn f64(&mut self, name: &'static str, _: f64) {
            self.0.push((name, "float64"));
        }
        fn f64x3(&mut self, name: &'static str, _: &[f64; 3]) {
            self.0.push((name, "float64[3]"));
        }
        fn f64_seq(&mut self, name: &'static str, _: &[f64]) {
            self.0.push((name, "float64[]"));
        }
    }

    /// The walk the writer takes is the schema text's field list, line for line: the layout
    /// cannot drift from what the log declares.
    #[test]
    fn the_writers_walk_is_the_schema_text() {
        let mut layout = Layout::default();
        CycleView::of_sample(&TelemetrySample::default(), "base").visit(&mut layout);
        let declared: Vec<(&str, &str)> = CYCLE_MSG
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(|l| {
                let (ty, name) = l.split_once(' ').unwrap();
                (name, ty)
            })
            .collect();
        assert_eq!(layout.0, declared);
        let mut again = Layout::default();
        CycleMsg::default().view().visit(&mut again);
        assert_eq!(again.0, layout.0);
    }

    /// Every field set to its own value survives the writer and the reader, and the view of
    /// the sample is the view of the message decoded from it.
    #[test]
    fn the_reader_reads_every_field_the_writer_writes() {
        let a = |k: f64| [k, k + 0.25, k + 0.5];
        let msg = CycleMsg {
            stamp_ns: 4_000_000_007,
            frame_id: "base_link".into(),
            cycle: 11,
            phase: 3,
            mode: 2,
            stop: 255,
            faults: 12,
            sensor_counter: 13,
            soft_limited: 14,
            warnings: 15,
            wake_late_ns: 16,
            compute_ns: 17,
            period_ns: 18,
            overruns: 19,
            unexplained: 0.2,
            tool_force: a(21.0),
            volts: vec![2.2, -2.3],
            acceleration: vec![2.4, 2.5],
            contact_state: 0,
            contact_link: 1,
            contact_point: a(26.0),
            contact_force: a(27.0),
            manipulability: 0.28,
            gripper_width: 0.029,
            gripper_force: 30.0,
            gripper_state: 4,
            base_gravity: a(32.0),
            base_angular_velocity: a(33.0),
            base_angular_acceleration: a(34.0),
            base_linear_acceleration: a(35.0),
            water_velocity: a(36.0),
            spin_ns: 37,
            equilibrium: a(38.0),
            applied_force: a(39.0),
        };
        let mut buf = Vec::new();
        msg.to_cdr(&mut buf);
        let back = decode_cycle(&buf).unwrap();
        assert_eq!(back, msg);
        // The sample the reader rebuilds views as the message does: the two builders agree.
        use crate::log::{JointStateMsg, WrenchMsg, sample_from};
        let t = msg.stamp_ns;
        let joints = JointStateMsg { stamp_ns: t, position: vec![0.0; 2], ..Default::default() };
        let wrench = WrenchMsg { stamp_ns: t, ..Default::default() };
        let s = sample_from(&joints, &joints, &wrench, &wrench, &back).unwrap();
        assert_eq!(CycleView::of_sample(&s, "base_link"), msg.view());
    }

    /// The bytes the log's writer wrote for a sample before the layout was written once
    /// (recorded from that writer): the shared walk changed no byte.
    #[test]
    fn the_writer_writes_the_bytes_of_before_the_shared_walk() {
        let want = concat!(
            "00010000d2040000cb50d9210a000000626173655f6c696e6b000000436b090000000000030201001200000063000000",
            "05000000010000003930000032090100fb841e000300000000000000000000000000c03f555555555555d53f00000000",
            "0000008059f3f8c21f6ea50103000000000000000000000000000ac000000000000002c0000000000000f4bf03000000",
            "00000000000000000000f83f00000000000004400000000000000c400000000002000000000000000000d03f00000000",
            "0000e0bf000000000000f03f0000000000000040000000000000000000000000000010c0000000000000f87f83c0caa1",
            "45b6a33f000000000000f07f0400000000000000000000000000000000000000000000001f85eb51b89e23c07b14ae47",
            "e17a843f7b14ae47e17a943fb81e85eb51b89e3f9a9999999999b9bf9a9999999999c93f333333333333d3bf00000000",
            "0000f43f00000000000004c000000000000014409a9999999999d93f00000000000000009a9999999999a9bfd0dd0600",
            "00000000000000000000f87f000000000000f87f000000000000f87f000000205fa00242bbbdd7d9df7cdbbdc976be9f",
            "0c24fe40",
        );
        let mut buf = Vec::new();
        encode_cycle(&mut buf, &rich_sample(), "base_link");
        let hex: String = buf.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, want);
        let mut again = Vec::new();
        CycleMsg::from_cdr(&buf).unwrap().to_cdr(&mut again);
        assert_eq!(again, buf);
    }
}
