//! Logged messages to uniform samples: the encoders' joint states and the force/torque
//! sensor's wrenches arrive at their own rates with their own stamps (the JR3 may run faster
//! than the encoders); both are interpolated linearly onto one uniform grid at the joint
//! states' rate. A gap in either stream ends a segment; the next one starts after it.

use std::collections::VecDeque;
use std::path::Path;

use kraken_telemetry::log::{LogStream, StreamMessage, TOPIC_BASE_WRENCH, TOPIC_JOINT_STATES};
use serde::{Deserialize, Serialize};

use crate::IdentifyError;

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
}

#[derive(Clone, Debug)]
struct Stamped<T> {
    t: f64,
    v: T,
}

/// Linear interpolation between the two entries of `buf` that bracket `t`.
fn interpolate<const K: usize>(buf: &VecDeque<Stamped<[f64; K]>>, t: f64, out: &mut [f64]) {
    let i = buf.iter().rposition(|s| s.t <= t).unwrap_or(0);
    let (a, b) = (&buf[i], &buf[(i + 1).min(buf.len() - 1)]);
    let s = if b.t > a.t { (t - a.t) / (b.t - a.t) } else { 0.0 };
    for (k, o) in out.iter_mut().enumerate() {
        *o = a.v[k] + s * (b.v[k] - a.v[k]);
    }
}

/// Joint vectors up to 2 x 12 entries (positions, efforts) stored inline.
const JV: usize = 24;

fn median_spacing(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Read one log and feed its uniform samples to `sink`.
///
/// `joint_names` is the model's joint order; the log's joint states may list them in any
/// order. `use_efforts`: `Some(true)` requires efforts, `Some(false)` ignores them, `None`
/// uses them when the first joint state has them (the returned stats say which).
///
/// # Errors
/// The log unreadable, truncated, without messages on a topic, joint names that do not match,
/// a NaN or a wrong-length message ([`IdentifyError`]).
pub fn read_samples(
    path: &Path,
    topics: &Topics,
    joint_names: &[String],
    use_efforts: Option<bool>,
    sink: &mut dyn SampleSink,
) -> Result<SourceStats, IdentifyError> {
    let mut stream = LogStream::open(path, &[&topics.joint_states, &topics.base_wrench])?;
    let n = joint_names.len();
    let mut stats = SourceStats { path: path.to_owned(), ..SourceStats::default() };
    let mut map: Option<Vec<usize>> = None;
    let mut efforts = false;
    let mut t0_ns: Option<u64> = None;
    let time = |t0: u64, ns: u64| (ns as f64 - t0 as f64) * 1e-9;

    // The first joint states and wrenches set the rates and the gap thresholds.
    const WARMUP: usize = 64;
    let mut js: VecDeque<Stamped<[f64; JV]>> = VecDeque::new();
    let mut ws: VecDeque<Stamped<[f64; 6]>> = VecDeque::new();
    let mut js_times: Vec<f64> = Vec::new();
    let mut ws_times: Vec<f64> = Vec::new();
    let mut rate: Option<(f64, f64)> = None; // (joint-state period, wrench period)
    let mut next_t: Option<f64> = None; // next grid time of the open segment
    let mut in_segment = false;
    let (mut q, mut e) = (vec![0.0; n], vec![0.0; n]);
    let mut w = [0.0; 6];

    let bad = |topic: &str, index: usize, t: f64, reason: String| IdentifyError::BadSample {
        path: path.to_owned(),
        topic: topic.to_owned(),
        index,
        time_s: t,
        reason,
    };

    loop {
        let Some(message) = stream.next().transpose()? else { break };
        match message {
            StreamMessage::JointState { msg, .. } => {
                let index = stats.joint_states;
                stats.joint_states += 1;
                let t0 = *t0_ns.get_or_insert(msg.stamp_ns);
                let t = time(t0, msg.stamp_ns);
                let m = match &map {
                    Some(m) => m,
                    None => {
                        let mut m = Vec::with_capacity(n);
                        for name in joint_names {
                            match msg.names.iter().position(|x| x == name) {
                                Some(i) => m.push(i),
                                None => {
                                    return Err(IdentifyError::JointNames {
                                        path: path.to_owned(),
                                        missing: name.clone(),
                                        found: msg.names.clone(),
                                    });
                                }
                            }
                        }
                        efforts = match use_efforts {
                            Some(true) if msg.effort.len() != msg.names.len() => {
                                return Err(bad(
                                    &topics.joint_states,
                                    index,
                                    t,
                                    "joint torques were asked for but the joint states carry no efforts"
                                        .into(),
                                ));
                            }
                            Some(u) => u,
                            None => msg.effort.len() == msg.names.len() && !msg.effort.is_empty(),
                        };
                        stats.efforts = efforts;
                        map = Some(m);
                        map.as_ref().expect("just set")
                    }
                };
                if msg.position.len() != msg.names.len() || (efforts && msg.effort.len() != msg.names.len()) {
                    return Err(bad(
                        &topics.joint_states,
                        index,
                        t,
                        format!(
                            "{} names, {} positions, {} efforts",
                            msg.names.len(),
                            msg.position.len(),
                            msg.effort.len()
                        ),
                    ));
                }
                let mut v = [0.0; JV];
                for (j, &i) in m.iter().enumerate() {
                    v[j] = msg.position[i];
                    if efforts {
                        v[n + j] = msg.effort[i];
                    }
                }
                if let Some(k) = v[..if efforts { 2 * n } else { n }].iter().position(|x| !x.is_finite()) {
                    let what = if k < n { "position" } else { "effort" };
                    return Err(bad(
                        &topics.joint_states,
                        index,
                        t,
                        format!("{what} of {} is {}", joint_names[k % n], v[k]),
                    ));
                }
                if js.back().is_some_and(|s| s.t >= t) {
                    stats.out_of_order += 1;
                    continue;
                }
                js.push_back(Stamped { t, v });
                if js_times.len() < WARMUP {
                    js_times.push(t);
                }
            }
            StreamMessage::Wrench { msg, .. } => {
                let index = stats.wrenches;
                stats.wrenches += 1;
                let t0 = *t0_ns.get_or_insert(msg.stamp_ns);
                let t = time(t0, msg.stamp_ns);
                let v = msg.as_array();
                if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                    let axis = crate::layout::WRENCH_CHANNEL_NAMES[k];
                    return Err(bad(&topics.base_wrench, index, t, format!("{axis} is {}", v[k])));
                }
                if ws.back().is_some_and(|s| s.t >= t) {
                    stats.out_of_order += 1;
                    continue;
                }
                ws.push_back(Stamped { t, v });
                if ws_times.len() < WARMUP {
                    ws_times.push(t);
                }
            }
        }

        if rate.is_none() {
            if js_times.len() < WARMUP || ws_times.len() < WARMUP.min(16) {
                continue;
            }
            let (pj, pw) = (median_spacing(&js_times), median_spacing(&ws_times));
            if pj <= 0.0 || pw <= 0.0 {
                continue;
            }
            rate = Some((pj, pw));
            stats.joint_state_rate_hz = 1.0 / pj;
            stats.wrench_rate_hz = 1.0 / pw;
        }
        let (pj, pw) = rate.expect("set above");
        // Emit every grid time both streams now bracket.
        while let (Some(jl), Some(wl)) = (js.back(), ws.back()) {
            let start = js.front().expect("non-empty").t.max(ws.front().expect("non-empty").t);
            let t = match next_t {
                Some(t) => t,
                None => {
                    // A segment starts at the first joint state both streams cover.
                    match js.iter().find(|s| s.t >= start) {
                        Some(s) => s.t,
                        None => break,
                    }
                }
            };
            if t > jl.t || t > wl.t {
                break;
            }
            // Gap check on the brackets of t.
            let gap = |times: &mut dyn Iterator<Item = f64>, limit: f64| {
                let mut prev: Option<f64> = None;
                for x in times {
                    if let Some(p) = prev
                        && p <= t
                        && x >= t
                    {
                        return x - p > limit;
                    }
                    prev = Some(x);
                }
                false
            };
            let gap_j = gap(&mut js.iter().map(|s| s.t), 3.5 * pj);
            let gap_w = gap(&mut ws.iter().map(|s| s.t), 3.5 * pw.max(pj));
            if gap_j || gap_w {
                if in_segment {
                    sink.end_segment();
                    in_segment = false;
                }
                // Drop everything before the gap and restart after it.
                while js.len() > 1 && js[1].t <= t {
                    js.pop_front();
                }
                while ws.len() > 1 && ws[1].t <= t {
                    ws.pop_front();
                }
                js.pop_front();
                ws.pop_front();
                next_t = None;
                if js.is_empty() || ws.is_empty() {
                    break;
                }
                continue;
            }
            if !in_segment {
                sink.begin_segment(1.0 / pj);
                stats.segments += 1;
                in_segment = true;
            }
            let mut jv = [0.0; JV];
            interpolate(&js, t, &mut jv[..if efforts { 2 * n } else { n }]);
            q.copy_from_slice(&jv[..n]);
            if efforts {
                e.copy_from_slice(&jv[n..2 * n]);
            }
            interpolate(&ws, t, &mut w);
            sink.sample(t, &q, &w, if efforts { &e } else { &[] });
            stats.samples += 1;
            next_t = Some(t + pj);
            // Keep only what brackets the next grid time.
            let tn = t + pj;
            while js.len() > 2 && js[1].t <= tn {
                js.pop_front();
            }
            while ws.len() > 2 && ws[1].t <= tn {
                ws.pop_front();
            }
        }
    }
    if in_segment {
        sink.end_segment();
    }
    if let Some(reason) = stream.truncation() {
        return Err(IdentifyError::Truncated { path: path.to_owned(), reason: reason.to_owned() });
    }
    if stats.joint_states == 0 {
        return Err(IdentifyError::EmptyTopic { path: path.to_owned(), topic: topics.joint_states.clone() });
    }
    if stats.wrenches == 0 {
        return Err(IdentifyError::EmptyTopic { path: path.to_owned(), topic: topics.base_wrench.clone() });
    }
    Ok(stats)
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
