//! Reading a log back, whole or cut short.

use std::collections::BTreeMap;
use std::path::Path;

use kraken_dynamics::MAX_DOF;
use mcap::records::Record;

use super::cdr::CdrError;
use super::cycle::decode_cycle;
use super::messages::{decode_joint_state, decode_wrench};
use super::records::{ChannelInfo, Event, Stop, Walk, lengths_fit, op, top_level};
use super::schemas::{MESSAGE_ENCODING, METADATA_NAME, SCHEMA_ENCODING, TOPICS};
use super::{CycleMsg, Gap, JointStateMsg, LogError, WrenchMsg};
use crate::{CycleTiming, TelemetrySample};

/// Everything a log holds, topic by topic in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogContents {
    /// Joint names (from the `kraken` metadata record, else the first joint state).
    pub joint_names: Vec<String>,
    /// `/joint_states`: measured positions, estimated rates, commanded torques.
    pub joint_states: Vec<JointStateMsg>,
    /// `/joint_commands`: commanded positions and torques.
    pub joint_commands: Vec<JointStateMsg>,
    /// `/base_wrench`: the raw force/torque sensor reading, sensor frame.
    pub base_wrench: Vec<WrenchMsg>,
    /// `/external_wrench`: the estimated external wrench, base frame.
    pub external_wrench: Vec<WrenchMsg>,
    /// `/kraken/cycle`: phase, mode, faults, timing, drive commands.
    pub cycles: Vec<CycleMsg>,
    /// The file was cut short (a crash or a copy in progress): the messages above are those
    /// of the intact chunks.
    pub truncated: bool,
    /// Why reading stopped early, when `truncated`.
    pub truncation: Option<String>,
    /// Arm model name (metadata; empty if absent).
    pub model: String,
    /// Base frame (metadata; empty if absent).
    pub base_frame: String,
    /// Sensor frame (metadata; empty if absent).
    pub sensor_frame: String,
    /// The holes in the samples, from the cycle numbers of `/kraken/cycle`: cycles the
    /// writer never got (the writer lists the same in its `kraken_gaps` records).
    pub gaps: Vec<Gap>,
}

impl LogContents {
    /// Drop the last cycle's messages on the topics that have them when not all five
    /// survived a cut: a truncated log ends with whole samples. (The reader decompresses as
    /// it reads, so a chunk cut by a crash gives back the whole zstd blocks before the cut,
    /// and a block boundary may fall inside a sample.)
    fn trim_to_whole_samples(&mut self) {
        let n = self.shortest_topic();
        self.joint_states.truncate(n);
        self.joint_commands.truncate(n);
        self.base_wrench.truncate(n);
        self.external_wrench.truncate(n);
        self.cycles.truncate(n);
    }

    /// The message count of the topic with the fewest.
    fn shortest_topic(&self) -> usize {
        self.joint_states
            .len()
            .min(self.joint_commands.len())
            .min(self.base_wrench.len())
            .min(self.external_wrench.len())
            .min(self.cycles.len())
    }

    /// The telemetry samples the log was written from, rebuilt from its five topics.
    ///
    /// Stops at the first cycle whose five messages are not all there with the same stamp
    /// (only possible at the cut of a damaged file).
    pub fn samples(&self) -> Vec<TelemetrySample> {
        let n = self.shortest_topic();
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let Some(s) = sample_from(
                &self.joint_states[i],
                &self.joint_commands[i],
                &self.base_wrench[i],
                &self.external_wrench[i],
                &self.cycles[i],
            ) else {
                break;
            };
            out.push(s);
        }
        out
    }
}

/// The telemetry sample one cycle's five messages were encoded from (a log's, or a live
/// stream's over Zenoh); `None` when their stamps differ (they are not one cycle's).
pub fn sample_from(
    js: &JointStateMsg,
    jc: &JointStateMsg,
    raw: &WrenchMsg,
    ext: &WrenchMsg,
    c: &CycleMsg,
) -> Option<TelemetrySample> {
    let t = c.stamp_ns;
    if [js.stamp_ns, jc.stamp_ns, raw.stamp_ns, ext.stamp_ns].iter().any(|&s| s != t) {
        return None;
    }
    let dof = js.position.len().min(MAX_DOF);
    let pad = |v: &[f64]| -> [f64; MAX_DOF] {
        core::array::from_fn(|j| if j < dof { v.get(j).copied().unwrap_or(0.0) } else { 0.0 })
    };
    Some(TelemetrySample {
        time_ns: t,
        cycle: c.cycle,
        dof: dof as u32,
        phase: c.phase,
        mode: c.mode,
        stop: c.stop,
        gripper_state: c.gripper_state,
        faults: c.faults,
        sensor_counter: c.sensor_counter,
        soft_limited: c.soft_limited,
        warnings: c.warnings,
        q: pad(&js.position),
        qd: pad(&js.velocity),
        qdd: pad(&c.acceleration),
        q_cmd: pad(&jc.position),
        torque_cmd: pad(&js.effort),
        volts: pad(&c.volts),
        wrench_raw: raw.as_array(),
        wrench_ext: ext.as_array(),
        tool_force: c.tool_force,
        unexplained: c.unexplained,
        manipulability: c.manipulability,
        gripper_width: c.gripper_width,
        gripper_force: c.gripper_force,
        contact_state: c.contact_state,
        contact_link: c.contact_link,
        contact_point: c.contact_point,
        contact_force: c.contact_force,
        base_gravity: c.base_gravity,
        base_angular_velocity: c.base_angular_velocity,
        base_angular_acceleration: c.base_angular_acceleration,
        base_linear_acceleration: c.base_linear_acceleration,
        water_velocity: c.water_velocity,
        equilibrium: c.equilibrium,
        applied_force: c.applied_force,
        timing: CycleTiming {
            wake_late_ns: c.wake_late_ns,
            compute_ns: c.compute_ns,
            period_ns: c.period_ns,
            overruns: c.overruns,
            spin_ns: c.spin_ns,
        },
    })
}

/// Largest file [`read_log`] reads (bytes): it holds the whole file and every message in
/// memory (an hour at 500 Hz is about 0.3 GB of file); [`LogStream`](super::LogStream) reads
/// longer logs in bounded memory.
pub const MAX_LOG_BYTES: u64 = 1 << 30;
/// Most messages [`read_log`] reads, of every topic (an hour at 500 Hz is 10.8 million:
/// six per sample).
pub const MAX_LOG_MESSAGES: u64 = 20_000_000;
/// Most message payload [`read_log`] decodes (bytes, summed over the messages).
pub const MAX_LOG_MESSAGE_BYTES: u64 = 4 << 30;

/// Read a log back (our own reader, for host tools and Python): recovers every intact
/// message of a truncated file and says it was truncated.
///
/// Chunk CRCs are checked; reading stops at the first damaged or incomplete record. Memory
/// stays bounded whatever the file says (the limits: the [module docs](super)).
///
/// # Errors
/// [`LogError::Io`] if the file cannot be read, [`LogError::NotMcap`] if it is not MCAP,
/// [`LogError::MissingTopic`] / [`LogError::WrongSchema`] if it is not a Kraken log,
/// [`LogError::BadMessage`] if a message of an intact chunk does not decode,
/// [`LogError::TooLarge`] past a limit.
pub fn read_log(path: &Path) -> Result<LogContents, LogError> {
    let io = |source| LogError::Io { path: path.to_owned(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_LOG_BYTES {
        return Err(too_large(path, "file size", len, MAX_LOG_BYTES));
    }
    let data = std::fs::read(path).map_err(io)?;
    read_log_bytes(path, &data)
}

/// [`read_log`] of the bytes of a file (`path` only names it in errors).
///
/// # Errors
/// As [`read_log`].
pub(crate) fn read_log_bytes(path: &Path, data: &[u8]) -> Result<LogContents, LogError> {
    if data.len() as u64 > MAX_LOG_BYTES {
        return Err(too_large(path, "file size", data.len() as u64, MAX_LOG_BYTES));
    }
    if !data.starts_with(mcap::MAGIC) {
        return Err(LogError::NotMcap { path: path.to_owned() });
    }
    let mut out = LogContents::default();
    let metadata = find_metadata(data);
    let (topics, stop) = read_messages(path, data, &mut out)?;
    check_topics(path, &topics)?;
    out.truncation = stop;
    out.truncated = out.truncation.is_some();
    if out.truncated {
        out.trim_to_whole_samples();
    }
    out.set_metadata(metadata.as_ref());
    out.gaps = gaps(&out.cycles);
    Ok(out)
}

/// The jumps in the cycle numbers.
fn gaps(cycles: &[CycleMsg]) -> Vec<Gap> {
    cycles
        .windows(2)
        .filter(|w| w[1].cycle > w[0].cycle + 1)
        .map(|w| Gap {
            first_cycle: w[0].cycle + 1,
            missing: w[1].cycle - w[0].cycle - 1,
            after_ns: w[0].stamp_ns,
            before_ns: w[1].stamp_ns,
        })
        .collect()
}

impl LogContents {
    /// Samples missing in all [`LogContents::gaps`].
    pub fn missing(&self) -> u64 {
        self.gaps.iter().map(|g| g.missing).sum()
    }
}

fn too_large(path: &Path, what: &'static str, value: u64, limit: u64) -> LogError {
    LogError::TooLarge { path: path.to_owned(), what, value, limit }
}

/// The topic index of each channel id, checked once per channel.
#[derive(Default)]
struct ChannelTopics(BTreeMap<u16, Option<usize>>);

impl ChannelTopics {
    /// The index in [`TOPICS`] of `channel`'s topic, `None` for a topic not read (another
    /// tool's, or one of the writer's view topics such as `/kraken/contact`, derived from
    /// the cycle).
    ///
    /// # Errors
    /// [`LogError::WrongSchema`] the first time a channel of ours has the wrong schema.
    fn topic(&mut self, path: &Path, id: u16, channel: &ChannelInfo) -> Result<Option<usize>, LogError> {
        if let Some(&t) = self.0.get(&id) {
            return Ok(t);
        }
        let t = TOPICS.iter().position(|(topic, _)| *topic == channel.topic);
        if let Some(i) = t {
            check_schema(path, i, channel)?;
        }
        self.0.insert(id, t);
        Ok(t)
    }

    /// Indices of our topics that have a channel.
    fn seen(&self) -> Vec<usize> {
        self.0.values().flatten().copied().collect()
    }
}

/// Decode every intact message of our topics into `out`; the channels met (every channel
/// record up to where reading stopped, with or without messages), and why the file is not
/// whole, if it is not.
fn read_messages(
    path: &Path,
    data: &[u8],
    out: &mut LogContents,
) -> Result<(ChannelTopics, Option<String>), LogError> {
    let mut walk = Walk::new(data, data.len() as u64);
    let mut topics = ChannelTopics::default();
    let (mut messages, mut payload) = (0u64, 0u64);
    loop {
        let step = walk.next_with(|channels, event| -> Result<(), LogError> {
            match event {
                Event::Channel(id) => {
                    topics.topic(path, id, &channels[&id])?;
                }
                Event::Message { channel, data } => {
                    messages += 1;
                    payload += data.len() as u64;
                    if messages > MAX_LOG_MESSAGES {
                        return Err(too_large(path, "message count", messages, MAX_LOG_MESSAGES));
                    }
                    if payload > MAX_LOG_MESSAGE_BYTES {
                        return Err(too_large(path, "message payload", payload, MAX_LOG_MESSAGE_BYTES));
                    }
                    if let Some(topic) = topics.topic(path, channel, &channels[&channel])? {
                        out.decode(path, topic, data)?;
                    }
                }
                Event::Other => {}
            }
            Ok(())
        });
        match step {
            None => return Ok((topics, None)),
            Some(Ok(result)) => result?,
            Some(Err(Stop::Limit { what, value, limit })) => return Err(too_large(path, what, value, limit)),
            Some(Err(Stop::Damaged(e))) => return Ok((topics, Some(e.to_string()))),
        }
    }
}

/// Every topic has a channel.
///
/// Every channel is written (and flushed) before the first sample, so even a log cut
/// right after its creation has them all.
fn check_topics(path: &Path, topics: &ChannelTopics) -> Result<(), LogError> {
    let seen = topics.seen();
    for (i, (topic, _)) in TOPICS.iter().enumerate() {
        if !seen.contains(&i) {
            return Err(LogError::MissingTopic { path: path.to_owned(), topic: (*topic).to_owned() });
        }
    }
    Ok(())
}

impl LogContents {
    /// Message `data` of topic `topic` (index into [`TOPICS`]) appended to its list.
    fn decode(&mut self, path: &Path, topic: usize, data: &[u8]) -> Result<(), LogError> {
        let bad = |index: usize, e: CdrError| LogError::BadMessage {
            path: path.to_owned(),
            topic: TOPICS[topic].0.to_owned(),
            index,
            reason: e.to_string(),
        };
        match topic {
            0 => {
                self.joint_states.push(decode_joint_state(data).map_err(|e| bad(self.joint_states.len(), e))?)
            }
            1 => self
                .joint_commands
                .push(decode_joint_state(data).map_err(|e| bad(self.joint_commands.len(), e))?),
            2 => self.base_wrench.push(decode_wrench(data).map_err(|e| bad(self.base_wrench.len(), e))?),
            3 => self
                .external_wrench
                .push(decode_wrench(data).map_err(|e| bad(self.external_wrench.len(), e))?),
            _ => self.cycles.push(decode_cycle(data).map_err(|e| bad(self.cycles.len(), e))?),
        }
        Ok(())
    }

    /// Model, frames and joint names from the `kraken` metadata record; the joint names from
    /// the first joint state when the record has none.
    fn set_metadata(&mut self, metadata: Option<&BTreeMap<String, String>>) {
        let get = |key: &str| metadata.and_then(|m| m.get(key)).cloned().unwrap_or_default();
        self.model = get("model");
        self.base_frame = get("base_frame");
        self.sensor_frame = get("sensor_frame");
        let names = get("joint_names");
        self.joint_names = if metadata.is_some_and(|m| m.contains_key("joint_names")) {
            if names.is_empty() { Vec::new() } else { names.split(',').map(str::to_owned).collect() }
        } else {
            self.joint_states.first().map(|m| m.names.clone()).unwrap_or_default()
        };
    }
}

fn check_schema(path: &Path, topic: usize, channel: &ChannelInfo) -> Result<(), LogError> {
    let (name, ty) = TOPICS[topic];
    let has_schema = !channel.schema_name.is_empty() || !channel.schema_encoding.is_empty();
    let found = if has_schema {
        format!("{} ({}), {}", channel.schema_name, channel.schema_encoding, channel.message_encoding)
    } else {
        format!("no schema (-), {}", channel.message_encoding)
    };
    let ok = channel.schema_name == ty
        && channel.schema_encoding == SCHEMA_ENCODING
        && channel.message_encoding == MESSAGE_ENCODING;
    if ok {
        return Ok(());
    }
    Err(LogError::WrongSchema {
        path: path.to_owned(),
        topic: name.to_owned(),
        found,
        expected: format!("{ty} ({SCHEMA_ENCODING}), {MESSAGE_ENCODING}"),
    })
}

/// The `kraken` metadata record, found by a linear scan of the top-level records (it sits
/// right after the first chunk, so a cut file has it too, and one whose first chunk is
/// damaged). The scan opens no chunk, and a record is parsed only when its lengths fit.
fn find_metadata(data: &[u8]) -> Option<BTreeMap<String, String>> {
    for (opcode, body, _) in top_level(data, mcap::MAGIC.len(), data.len()) {
        match opcode {
            op::METADATA if lengths_fit(opcode, body) => {
                if let Ok(Record::Metadata(m)) = mcap::parse_record(opcode, body)
                    && m.name == METADATA_NAME
                {
                    return Some(m.metadata);
                }
            }
            op::METADATA | op::DATA_END => return None,
            _ => {}
        }
    }
    None
}
