//! Logged messages to uniform samples: the encoders' joint states and the force/torque
//! sensor's wrenches arrive at their own rates with their own stamps (the JR3 may run faster
//! than the encoders); both are interpolated linearly onto one uniform grid at the joint
//! states' rate. A gap in either stream ends a segment; the next one starts after it.

use std::collections::VecDeque;
use std::path::Path;
use std::time::{Duration, Instant};

use kraken_telemetry::log::{
    CycleMsg, JointStateMsg, LogError, LogStream, StreamMessage, StreamRef, TOPIC_BASE_WRENCH, TOPIC_CYCLE,
    TOPIC_JOINT_STATES, WrenchMsg,
};
use serde::{Deserialize, Serialize};

use crate::IdentifyError;
use kraken_formats::identification::SensorMounting;

/// The topics to read.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Topics {
    /// `sensor_msgs/msg/JointState`: positions (velocities and efforts when present).
    pub joint_states: String,
    /// `geometry_msgs/msg/WrenchStamped`: the raw base sensor reading, sensor frame.
    pub base_wrench: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self { joint_states: TOPIC_JOINT_STATES.into(), base_wrench: TOPIC_BASE_WRENCH.into() }
    }
}

/// Counts of what a log gave (part of RESULT.json, so `kraken-formats`').
pub use kraken_formats::identification::SourceStats;

/// What the consumer of uniform samples is told.
pub trait SampleSink {
    /// A new segment begins with samples at `rate_hz`.
    fn begin_segment(&mut self, rate_hz: f64);
    /// One uniform sample at `t` (s from the log's first message): `q` (model joint order), `wrench` (6, sensor frame, load on the
    /// sensor), `effort` (model order; empty when not used).
    fn sample(&mut self, t: f64, q: &[f64], wrench: &[f64; 6], effort: &[f64]);
    /// The current segment ends.
    fn end_segment(&mut self);
    /// Whether the sink uses the base's motion (a log of an arm on a moving base, an ROV):
    /// then a log whose `/kraken/cycle` carries it gives [`SampleSink::base_motion`] before
    /// every [`SampleSink::sample`]; a log without it (a fixed base, an older log) does not.
    fn wants_base_motion(&self) -> bool {
        false
    }
    /// The base's motion the controller's model used at the next sample's time,
    /// [`BASE_MOTION_LEN`] values in the base frame: gravity, angular velocity, angular
    /// acceleration, linear acceleration (without gravity), the water's velocity.
    fn base_motion(&mut self, _base: &[f64; BASE_MOTION_LEN]) {}
    /// How late the sensor's wrench is against the joint states (s): the group delay of the
    /// sensor's own low-pass filter (the JR3's stage). Each wrench is taken as of its stamp
    /// minus this.
    fn sensor_delay_s(&self) -> f64 {
        0.0
    }
    /// Whether to time the reading ([`SampleSink::source_time`]): two clock reads per
    /// message, so only when asked.
    fn timed(&self) -> bool {
        false
    }
    /// With [`SampleSink::timed`], at the end of each log: the time spent reading and
    /// decoding its messages, and the time aligning them including the time in the sink.
    fn source_time(&mut self, _read: Duration, _align_and_sink: Duration) {}
}

/// Values of the base's motion per sample ([`SampleSink::base_motion`]).
pub const BASE_MOTION_LEN: usize = 15;

/// The base motion of a cycle message, `None` when it has none (a log written before the
/// fields).
fn base_of(msg: &CycleMsg) -> Option<[f64; BASE_MOTION_LEN]> {
    let parts = [
        msg.base_gravity,
        msg.base_angular_velocity,
        msg.base_angular_acceleration,
        msg.base_linear_acceleration,
        msg.water_velocity,
    ];
    if parts.iter().flatten().all(|v| v.is_nan()) {
        return None;
    }
    Some(core::array::from_fn(|k| parts[k / 3][k % 3]))
}

/// One sample as the filters take it: `q`, then the wrench, then `effort` (empty when not
/// used), into `row`.
pub(crate) fn sample_row(row: &mut Vec<f64>, q: &[f64], wrench: &[f64; 6], effort: &[f64]) {
    row.clear();
    row.extend_from_slice(q);
    row.extend_from_slice(wrench);
    row.extend_from_slice(effort);
}

#[derive(Clone, Debug)]
struct Stamped<T> {
    t: f64,
    v: T,
}

/// Joint vectors up to 2 x 12 entries (positions, efforts) stored inline.
const JV: usize = 24;

/// Messages of each stream whose spacing sets the rates and the gap thresholds.
const WARMUP: usize = 64;

/// A gap is a spacing of more than this many periods.
const GAP_PERIODS: f64 = 3.5;

/// The median of the positive spacings of `times` (0 when there is none).
pub(crate) fn median_spacing(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// One stream's stamped values, oldest first, and its first stamps (for its rate).
#[derive(Debug)]
struct Series<const K: usize> {
    buf: VecDeque<Stamped<[f64; K]>>,
    first_times: Vec<f64>,
}

impl<const K: usize> Series<K> {
    fn new() -> Self {
        Self { buf: VecDeque::new(), first_times: Vec::new() }
    }

    /// Append a value; `false` (and nothing kept) when its stamp does not come after the last.
    fn push(&mut self, t: f64, v: [f64; K]) -> bool {
        if self.buf.back().is_some_and(|s| s.t >= t) {
            return false;
        }
        self.buf.push_back(Stamped { t, v });
        if self.first_times.len() < WARMUP {
            self.first_times.push(t);
        }
        true
    }

    fn first_t(&self) -> Option<f64> {
        self.buf.front().map(|s| s.t)
    }

    fn last_t(&self) -> Option<f64> {
        self.buf.back().map(|s| s.t)
    }

    /// Whether the two entries that bracket `t` are more than `limit` apart.
    fn gap_around(&self, t: f64, limit: f64) -> bool {
        let mut prev: Option<f64> = None;
        for x in self.buf.iter().map(|s| s.t) {
            if let Some(p) = prev
                && p <= t
                && x >= t
            {
                return x - p > limit;
            }
            prev = Some(x);
        }
        false
    }

    /// Drop entries from the front while more than `keep` are left and the second is not
    /// after `t` (the first then still brackets `t` from below).
    fn drop_before(&mut self, t: f64, keep: usize) {
        while self.buf.len() > keep && self.buf[1].t <= t {
            self.buf.pop_front();
        }
    }

    /// Linear interpolation between the two entries that bracket `t`, into `out` (at most
    /// `K` entries).
    fn interpolate(&self, t: f64, out: &mut [f64]) {
        let buf = &self.buf;
        let i = buf.iter().rposition(|s| s.t <= t).unwrap_or(0);
        let (a, b) = (&buf[i], &buf[(i + 1).min(buf.len() - 1)]);
        let s = if b.t > a.t { (t - a.t) / (b.t - a.t) } else { 0.0 };
        for (k, o) in out.iter_mut().enumerate() {
            *o = a.v[k] + s * (b.v[k] - a.v[k]);
        }
    }
}

/// Aligns the two streams onto one uniform grid at the joint states' rate.
///
/// It takes checked, stamped joint vectors and wrenches in file order and hands every grid
/// time that both streams bracket to a [`SampleSink`], keeping only the entries that
/// bracket the next grid time. A gap in either stream ends the open segment.
#[derive(Debug)]
struct Aligner {
    /// Joints in the model.
    dof: usize,
    /// Entries of each joint vector: `dof` positions, then `dof` efforts when used.
    width: usize,
    joints: Series<JV>,
    wrenches: Series<6>,
    /// The base's motion, when the log has it and the sink wants it: a third stream that
    /// must bracket every grid time too.
    bases: Option<Series<BASE_MOTION_LEN>>,
    /// (joint-state period, wrench period), once the first messages have set them.
    periods: Option<(f64, f64)>,
    /// Next grid time of the open segment.
    next_t: Option<f64>,
    in_segment: bool,
    segments: usize,
    samples: usize,
}

impl Aligner {
    fn new(dof: usize, with_base: bool) -> Self {
        Self {
            dof,
            width: dof,
            joints: Series::new(),
            wrenches: Series::new(),
            bases: with_base.then(Series::new),
            periods: None,
            next_t: None,
            in_segment: false,
            segments: 0,
            samples: 0,
        }
    }

    /// A joint state: `v` the positions in model order, then the efforts when they are used
    /// (the same length at every call). `false` when it is out of order (and dropped).
    fn push_joint_state(&mut self, t: f64, v: &[f64]) -> bool {
        self.width = v.len();
        let mut inline = [0.0; JV];
        inline[..v.len()].copy_from_slice(v);
        self.joints.push(t, inline)
    }

    /// A wrench; `false` when it is out of order (and dropped).
    fn push_wrench(&mut self, t: f64, v: [f64; 6]) -> bool {
        self.wrenches.push(t, v)
    }

    /// A base motion; `false` when it is out of order (and dropped).
    fn push_base(&mut self, t: f64, v: [f64; BASE_MOTION_LEN]) -> bool {
        self.bases.as_mut().is_some_and(|b| b.push(t, v))
    }

    /// The periods, once enough of both streams has arrived to tell them.
    fn periods(&mut self) -> Option<(f64, f64)> {
        if self.periods.is_none() {
            let (js, ws) = (&self.joints.first_times, &self.wrenches.first_times);
            if js.len() < WARMUP || ws.len() < WARMUP.min(16) {
                return None;
            }
            let (pj, pw) = (median_spacing(js), median_spacing(ws));
            if pj <= 0.0 || pw <= 0.0 {
                return None;
            }
            self.periods = Some((pj, pw));
        }
        self.periods
    }

    /// Hand `sink` every grid time both streams now bracket.
    fn emit(&mut self, sink: &mut dyn SampleSink) {
        let Some((pj, pw)) = self.periods() else { return };
        while let Some(t) = self.next_bracketed_time() {
            // The base motion comes with the cycle, at the joint states' rate.
            let gap = self.joints.gap_around(t, GAP_PERIODS * pj)
                || self.wrenches.gap_around(t, GAP_PERIODS * pw.max(pj))
                || self.bases.as_ref().is_some_and(|b| b.gap_around(t, GAP_PERIODS * pj));
            if gap {
                self.end_segment(sink);
                if !self.restart_after(t) {
                    break;
                }
                continue;
            }
            self.sample(t, pj, sink);
        }
    }

    /// The next grid time, when both streams reach it.
    fn next_bracketed_time(&self) -> Option<f64> {
        let (j_last, w_last) = (self.joints.last_t()?, self.wrenches.last_t()?);
        let (b_first, b_last) = match &self.bases {
            Some(b) => (b.first_t()?, b.last_t()?),
            None => (f64::NEG_INFINITY, f64::INFINITY),
        };
        let t = match self.next_t {
            Some(t) => t,
            None => {
                // A segment starts at the first joint state all streams cover.
                let start = self.joints.first_t()?.max(self.wrenches.first_t()?).max(b_first);
                self.joints.buf.iter().find(|s| s.t >= start)?.t
            }
        };
        (t <= j_last && t <= w_last && t <= b_last).then_some(t)
    }

    /// Drop everything before the gap at `t` and restart after it; `false` when a stream has
    /// nothing left.
    fn restart_after(&mut self, t: f64) -> bool {
        self.joints.drop_before(t, 1);
        self.wrenches.drop_before(t, 1);
        self.joints.buf.pop_front();
        self.wrenches.buf.pop_front();
        if let Some(b) = self.bases.as_mut() {
            b.drop_before(t, 1);
            b.buf.pop_front();
        }
        self.next_t = None;
        !self.joints.buf.is_empty()
            && !self.wrenches.buf.is_empty()
            && self.bases.as_ref().is_none_or(|b| !b.buf.is_empty())
    }

    /// The sample at grid time `t` (opening a segment if none is open), then step the grid.
    fn sample(&mut self, t: f64, pj: f64, sink: &mut dyn SampleSink) {
        if !self.in_segment {
            sink.begin_segment(1.0 / pj);
            self.segments += 1;
            self.in_segment = true;
        }
        let (mut jv, mut w) = ([0.0; JV], [0.0; 6]);
        self.joints.interpolate(t, &mut jv[..self.width]);
        self.wrenches.interpolate(t, &mut w);
        if let Some(b) = &self.bases {
            let mut base = [0.0; BASE_MOTION_LEN];
            b.interpolate(t, &mut base);
            sink.base_motion(&base);
        }
        sink.sample(t, &jv[..self.dof], &w, &jv[self.dof..self.width]);
        self.samples += 1;
        // Keep only what brackets the next grid time.
        let next = t + pj;
        self.next_t = Some(next);
        self.joints.drop_before(next, 2);
        self.wrenches.drop_before(next, 2);
        if let Some(b) = self.bases.as_mut() {
            b.drop_before(next, 2);
        }
    }

    fn end_segment(&mut self, sink: &mut dyn SampleSink) {
        if self.in_segment {
            sink.end_segment();
            self.in_segment = false;
        }
    }

    /// The rates, segments and samples into `stats`.
    fn report(&self, stats: &mut SourceStats) {
        if let Some((pj, pw)) = self.periods {
            stats.joint_state_rate_hz = 1.0 / pj;
            stats.wrench_rate_hz = 1.0 / pw;
        }
        stats.segments = self.segments;
        stats.samples = self.samples;
    }
}

/// Checks a log's messages and turns them into stamped vectors in the model's joint order.
struct Decoder<'a> {
    path: &'a Path,
    topics: &'a Topics,
    joint_names: &'a [String],
    use_efforts: Option<bool>,
    /// The first message's stamp: times count from it.
    t0_ns: Option<u64>,
    /// Per model joint, its index in the log's joint states (set by the first one).
    map: Option<Vec<usize>>,
    efforts: bool,
    /// The base's pose in the sensor frame, to take the readings into the base frame.
    base_in_sensor: Option<kraken_dynamics::Pose>,
}

impl<'a> Decoder<'a> {
    fn new(path: &'a Path, topics: &'a Topics, joint_names: &'a [String], use_efforts: Option<bool>) -> Self {
        Self {
            path,
            topics,
            joint_names,
            use_efforts,
            t0_ns: None,
            map: None,
            efforts: false,
            base_in_sensor: None,
        }
    }

    /// Seconds from the log's first message.
    fn time(&mut self, stamp_ns: u64) -> f64 {
        let t0 = *self.t0_ns.get_or_insert(stamp_ns);
        (stamp_ns as f64 - t0 as f64) * 1e-9
    }

    fn bad(&self, topic: &str, index: usize, t: f64, reason: String) -> IdentifyError {
        IdentifyError::BadSample {
            path: self.path.to_owned(),
            topic: topic.to_owned(),
            index,
            time_s: t,
            reason,
        }
    }

    /// Joint state `index` at `t`: positions in model order, then efforts when used
    /// ([`Self::width`] entries of the returned vector).
    /// `names_changed`: the message's names differ from the previous one's (a log may list
    /// the joints in another order part-way, or drop one: the order is found again, or it is
    /// an error).
    fn joint_state(
        &mut self,
        msg: &JointStateMsg,
        names_changed: bool,
        index: usize,
        t: f64,
    ) -> Result<[f64; JV], IdentifyError> {
        if self.map.is_none() {
            self.map = Some(self.first_joint_state(msg, index, t)?);
        } else if names_changed {
            self.map = Some(self.joint_order(msg)?);
        }
        let m = self.map.as_ref().expect("just set");
        let (n, efforts, topic) = (self.joint_names.len(), self.efforts, &self.topics.joint_states);
        if msg.position.len() != msg.names.len() || (efforts && msg.effort.len() != msg.names.len()) {
            let reason = format!(
                "{} names, {} positions, {} efforts",
                msg.names.len(),
                msg.position.len(),
                msg.effort.len()
            );
            return Err(self.bad(topic, index, t, reason));
        }
        let mut v = [0.0; JV];
        for (j, &i) in m.iter().enumerate() {
            v[j] = msg.position[i];
            if efforts {
                v[n + j] = msg.effort[i];
            }
        }
        if let Some(k) = v[..self.width()].iter().position(|x| !x.is_finite()) {
            let what = if k < n { "position" } else { "effort" };
            return Err(self.bad(
                topic,
                index,
                t,
                format!("{what} of {} is {}", self.joint_names[k % n], v[k]),
            ));
        }
        Ok(v)
    }

    /// The first joint state settles the joint order and whether efforts are used.
    fn first_joint_state(
        &mut self,
        msg: &JointStateMsg,
        index: usize,
        t: f64,
    ) -> Result<Vec<usize>, IdentifyError> {
        let m = self.joint_order(msg)?;
        self.efforts = match self.use_efforts {
            Some(true) if msg.effort.len() != msg.names.len() => {
                let reason = "joint torques were asked for but the joint states carry no efforts";
                return Err(self.bad(&self.topics.joint_states, index, t, reason.into()));
            }
            Some(u) => u,
            None => msg.effort.len() == msg.names.len() && !msg.effort.is_empty(),
        };
        Ok(m)
    }

    /// Where each of the model's joints is in `msg`'s names.
    fn joint_order(&self, msg: &JointStateMsg) -> Result<Vec<usize>, IdentifyError> {
        let mut m = Vec::with_capacity(self.joint_names.len());
        for name in self.joint_names {
            match msg.names.iter().position(|x| x == name) {
                Some(i) => m.push(i),
                None => {
                    return Err(IdentifyError::JointNames {
                        path: self.path.to_owned(),
                        missing: name.clone(),
                        found: msg.names.clone(),
                    });
                }
            }
        }
        Ok(m)
    }

    /// Entries of each joint vector: the positions, and the efforts when used.
    fn width(&self) -> usize {
        if self.efforts { 2 * self.joint_names.len() } else { self.joint_names.len() }
    }

    /// The base motion of cycle message `index` at `t`: finite, or an error naming the value.
    fn base(&self, msg: &CycleMsg, index: usize, t: f64) -> Result<[f64; BASE_MOTION_LEN], IdentifyError> {
        const NAMES: [&str; 5] = [
            "base_gravity",
            "base_angular_velocity",
            "base_angular_acceleration",
            "base_linear_acceleration",
            "water_velocity",
        ];
        let bad = |k: usize, v: f64| {
            let what = format!("{}[{}] is {v}", NAMES[k / 3], k % 3);
            self.bad(TOPIC_CYCLE, index, t, what)
        };
        let Some(v) = base_of(msg) else {
            return Err(bad(0, f64::NAN));
        };
        match v.iter().position(|x| !x.is_finite()) {
            Some(k) => Err(bad(k, v[k])),
            None => Ok(v),
        }
    }

    /// Wrench `index` at `t`, checked finite.
    fn wrench(&self, msg: &WrenchMsg, index: usize, t: f64) -> Result<[f64; 6], IdentifyError> {
        let v = msg.as_array();
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            let axis = crate::layout::WRENCH_CHANNEL_NAMES[k];
            return Err(self.bad(&self.topics.base_wrench, index, t, format!("{axis} is {}", v[k])));
        }
        Ok(match &self.base_in_sensor {
            Some(pose) => kraken_dynamics::wrench_to_frame(&kraken_dynamics::Wrench::from(v), pose).into(),
            None => v,
        })
    }
}

/// Read one log and feed its uniform samples to `sink`.
///
/// `joint_names` is the model's joint order; the log's joint states may list them in any
/// order. `use_efforts`: `Some(true)` requires efforts, `Some(false)` ignores them, `None`
/// uses them when the first joint state has them (the returned stats say which).
/// `sensor`: the sensor's mounting in the base frame, each wrench taken through it into the
/// base frame (about the base's origin); `None` gives the readings as logged.
///
/// # Errors
/// The log unreadable, truncated, without messages on a topic, joint names that do not match,
/// a NaN or a wrong-length message ([`IdentifyError`]).
pub fn read_samples(
    path: &Path,
    topics: &Topics,
    joint_names: &[String],
    use_efforts: Option<bool>,
    sensor: Option<&SensorMounting>,
    sink: &mut dyn SampleSink,
) -> Result<SourceStats, IdentifyError> {
    let with_base = sink.wants_base_motion() && probe_base_motion(path)?;
    let delay = sink.sensor_delay_s();
    let mut wanted = vec![topics.joint_states.as_str(), topics.base_wrench.as_str()];
    if with_base {
        wanted.push(TOPIC_CYCLE);
    }
    let mut stream = LogStream::open(path, &wanted)?;
    let mut stats = SourceStats { path: path.to_owned(), ..SourceStats::default() };
    let mut decoder = Decoder::new(path, topics, joint_names, use_efforts);
    decoder.base_in_sensor = sensor.map(|m| m.pose().inverse());
    let mut aligner = Aligner::new(joint_names.len(), with_base);
    let mut cycles = 0;
    let timed = sink.timed();
    let (mut read, mut align) = (Duration::ZERO, Duration::ZERO);
    loop {
        let started = timed.then(Instant::now);
        // Borrowed messages: nothing is allocated per message.
        let Some(message) = stream.next_ref().transpose()? else { break };
        let in_order = match message {
            StreamRef::JointState { msg, names_changed, .. } => {
                let index = stats.joint_states;
                stats.joint_states += 1;
                let t = decoder.time(msg.stamp_ns);
                let v = decoder.joint_state(msg, names_changed, index, t)?;
                aligner.push_joint_state(t, &v[..decoder.width()])
            }
            StreamRef::Wrench { msg, .. } => {
                let index = stats.wrenches;
                stats.wrenches += 1;
                let t = decoder.time(msg.stamp_ns);
                aligner.push_wrench(t - delay, decoder.wrench(msg, index, t)?)
            }
            StreamRef::Cycle { msg, .. } => {
                let index = cycles;
                cycles += 1;
                let t = decoder.time(msg.stamp_ns);
                aligner.push_base(t, decoder.base(msg, index, t)?)
            }
        };
        let decoded = timed.then(Instant::now);
        if in_order {
            aligner.emit(sink);
        } else {
            stats.out_of_order += 1;
        }
        if let (Some(started), Some(decoded)) = (started, decoded) {
            read += decoded - started;
            align += decoded.elapsed();
        }
    }
    let ending = timed.then(Instant::now);
    aligner.end_segment(sink);
    if let Some(ending) = ending {
        align += ending.elapsed();
        sink.source_time(read, align);
    }
    aligner.report(&mut stats);
    stats.efforts = decoder.efforts;
    check_complete(&stream, &stats, topics)?;
    Ok(stats)
}

/// A log read to its end: not cut short, and messages on both topics.
fn check_complete(stream: &LogStream, stats: &SourceStats, topics: &Topics) -> Result<(), IdentifyError> {
    let path = &stats.path;
    if let Some(reason) = stream.truncation() {
        return Err(IdentifyError::Truncated { path: path.clone(), reason: reason.to_owned() });
    }
    if stats.joint_states == 0 {
        return Err(IdentifyError::EmptyTopic { path: path.clone(), topic: topics.joint_states.clone() });
    }
    if stats.wrenches == 0 {
        return Err(IdentifyError::EmptyTopic { path: path.clone(), topic: topics.base_wrench.clone() });
    }
    Ok(())
}

/// Whether a log carries the base's motion: its first `/kraken/cycle` message has the base
/// motion fields (a log written before them, or without the topic, does not).
///
/// # Errors
/// The log unreadable.
pub fn probe_base_motion(path: &Path) -> Result<bool, IdentifyError> {
    let stream = match LogStream::open(path, &[TOPIC_CYCLE]) {
        Err(LogError::MissingTopic { .. }) => return Ok(false),
        s => s?,
    };
    for m in stream {
        if let StreamMessage::Cycle { msg, .. } = m? {
            return Ok(base_of(&msg).is_some());
        }
    }
    Ok(false)
}

/// Whether the first joint state of a log carries efforts.
///
/// # Errors
/// The log unreadable or without joint states.
pub fn probe_efforts(path: &Path, topics: &Topics) -> Result<bool, IdentifyError> {
    let stream = LogStream::open(path, &[&topics.joint_states])?;
    for m in stream {
        if let StreamMessage::JointState { msg, .. } = m? {
            return Ok(!msg.effort.is_empty() && msg.effort.len() == msg.names.len());
        }
    }
    Err(IdentifyError::EmptyTopic { path: path.to_owned(), topic: topics.joint_states.clone() })
}
