//! Reading a log message by message in bounded memory, and writing one topic by topic.
//!
//! [`read_log`](super::read_log) holds a whole log in memory; an hour at 500 Hz is too much
//! for that. [`LogStream`] pulls the file through a buffer (memory bounded by the largest
//! chunk) and decodes the `sensor_msgs/msg/JointState` and `geometry_msgs/msg/WrenchStamped`
//! topics it is asked for, whatever their names. [`TopicWriter`] writes such topics at any
//! rate each, for logs that do not come from the controller's cycle (a JR3 faster than the
//! encoders, converted recordings, tests).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};

use super::cycle::{CycleMsg, decode_cycle};
use super::messages::{decode_joint_state_into, decode_wrench_into, encode_joint_state, encode_wrench};
use super::records::{ChannelInfo, Event, MAX_CHANNELS, Stop, Walk, lengths_fit, op, top_level};
use super::schemas::{
    CYCLE_TYPE, JOINT_STATE_TYPE, MESSAGE_ENCODING, METADATA_NAME, OFFERED_QOS_PROFILES, PROFILE, QOS_KEY,
    SCHEMA_ENCODING, WRENCH_STAMPED_TYPE, schema_text,
};
use super::{JointStateMsg, LogError, LogMeta, WrenchMsg};

/// A decoded message of a [`LogStream`].
#[derive(Clone, Debug, PartialEq)]
pub enum StreamMessage {
    /// A `sensor_msgs/msg/JointState` on topic `topic` (index into the topics asked for).
    JointState {
        /// Index of the topic in [`LogStream::open`]'s list.
        topic: usize,
        /// The message.
        msg: JointStateMsg,
    },
    /// A `geometry_msgs/msg/WrenchStamped` on topic `topic`.
    Wrench {
        /// Index of the topic in [`LogStream::open`]'s list.
        topic: usize,
        /// The message.
        msg: WrenchMsg,
    },
    /// A `kraken_msgs/msg/Cycle` on topic `topic`.
    Cycle {
        /// Index of the topic in [`LogStream::open`]'s list.
        topic: usize,
        /// The message.
        msg: Box<CycleMsg>,
    },
}

/// A decoded message of a [`LogStream`], borrowed from the stream until the next one
/// ([`LogStream::next_ref`]): reading this way allocates nothing per message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StreamRef<'a> {
    /// A `sensor_msgs/msg/JointState` on topic `topic` (index into the topics asked for).
    JointState {
        /// Index of the topic in [`LogStream::open`]'s list.
        topic: usize,
        /// The message.
        msg: &'a JointStateMsg,
        /// Its names differ from those of the topic's previous message (true for the
        /// first).
        names_changed: bool,
    },
    /// A `geometry_msgs/msg/WrenchStamped` on topic `topic`.
    Wrench {
        /// Index of the topic in [`LogStream::open`]'s list.
        topic: usize,
        /// The message.
        msg: &'a WrenchMsg,
    },
    /// A `kraken_msgs/msg/Cycle` on topic `topic`.
    Cycle {
        /// Index of the topic in [`LogStream::open`]'s list.
        topic: usize,
        /// The message.
        msg: &'a CycleMsg,
    },
}

impl StreamRef<'_> {
    /// The message as an owned [`StreamMessage`].
    pub fn to_owned(&self) -> StreamMessage {
        match *self {
            Self::JointState { topic, msg, .. } => StreamMessage::JointState { topic, msg: msg.clone() },
            Self::Wrench { topic, msg } => StreamMessage::Wrench { topic, msg: msg.clone() },
            Self::Cycle { topic, msg } => StreamMessage::Cycle { topic, msg: Box::new(msg.clone()) },
        }
    }
}

/// Each topic's last decoded message, whose buffers the next one reuses.
#[derive(Default)]
struct Decoded {
    joint_state: JointStateMsg,
    wrench: WrenchMsg,
    cycle: CycleMsg,
}

/// Streams the messages of chosen topics of an MCAP log in file order, in bounded memory.
///
/// Chunk CRCs are checked. A file cut short yields its intact messages and then
/// [`LogStream::truncation`] says why it stopped. A file past one of the reader's limits
/// (the [module docs](super)) yields [`LogError::TooLarge`] where it is met.
pub struct LogStream {
    path: PathBuf,
    reader: Walk<BufReader<File>>,
    topics: Vec<String>,
    /// Per channel id: the index of its topic and whether it is a joint state, or `None` for
    /// a channel not asked for.
    channels: HashMap<u16, Option<(usize, Kind)>>,
    counts: Vec<usize>,
    /// Per topic.
    decoded: Vec<Decoded>,
    truncation: Option<String>,
    metadata: BTreeMap<String, String>,
    done: bool,
}

impl std::fmt::Debug for LogStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogStream").field("path", &self.path).field("topics", &self.topics).finish()
    }
}

impl LogStream {
    /// Open `path` and stream the messages of `topics`.
    ///
    /// When the file has its summary, the topics and their schemas are checked now; a file
    /// cut short is checked as its channels appear.
    ///
    /// # Errors
    /// [`LogError::Io`], [`LogError::NotMcap`], [`LogError::MissingTopic`] (summary says the
    /// topic is absent), [`LogError::WrongSchema`] (a topic is neither `JointState` nor
    /// `WrenchStamped` or `kraken_msgs/msg/Cycle` in `ros2msg`/`cdr`).
    pub fn open(path: &Path, topics: &[&str]) -> Result<Self, LogError> {
        let io = |source| LogError::Io { path: path.to_owned(), source };
        let file = File::open(path).map_err(io)?;
        let mut magic = [0u8; 8];
        {
            use std::io::Read;
            let mut f = &file;
            let n = f.read(&mut magic).map_err(io)?;
            if n < mcap::MAGIC.len() || magic[..mcap::MAGIC.len()] != *mcap::MAGIC {
                return Err(LogError::NotMcap { path: path.to_owned() });
            }
        }
        let (summary_channels, metadata) = read_summary(&file);
        if let Some(channels) = &summary_channels {
            for topic in topics {
                match channels.iter().find(|(t, ..)| t == topic) {
                    None => return Err(missing(path, topic)),
                    Some((_, schema, encoding, message_encoding)) => {
                        check_type(path, topic, schema, encoding, message_encoding)?;
                    }
                }
            }
        }
        let file = File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        let reader = Walk::new(BufReader::with_capacity(1 << 20, file), len);
        Ok(Self {
            path: path.to_owned(),
            reader,
            topics: topics.iter().map(|t| (*t).to_owned()).collect(),
            channels: HashMap::new(),
            counts: vec![0; topics.len()],
            decoded: topics.iter().map(|_| Decoded::default()).collect(),
            truncation: None,
            metadata: metadata.unwrap_or_default(),
            done: false,
        })
    }

    /// Why reading stopped before the end of the file (after the last message was yielded),
    /// or `None` for a complete file.
    pub fn truncation(&self) -> Option<&str> {
        self.truncation.as_deref()
    }

    /// Messages yielded so far per topic.
    pub fn counts(&self) -> &[usize] {
        &self.counts
    }

    /// The `kraken` metadata record (model, joint names, frames), when the summary has it.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// Topics asked for that have not had a channel in the file read so far.
    pub fn unseen_topics(&self) -> Vec<&str> {
        let seen: Vec<&str> = self.reader.channels().map(|(_, c)| c.topic.as_str()).collect();
        self.topics.iter().map(String::as_str).filter(|t| !seen.contains(t)).collect()
    }
}

/// The message types the stream decodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    JointState,
    Wrench,
    Cycle,
}

/// The topic index (into `topics`) of `channel` and its type, `None` for a channel not
/// asked for.
fn classify(
    path: &Path,
    topics: &[String],
    channel: &ChannelInfo,
) -> Result<Option<(usize, Kind)>, LogError> {
    let Some(topic) = topics.iter().position(|t| *t == channel.topic) else {
        return Ok(None);
    };
    let name = channel.schema_name.as_str();
    check_type(path, &channel.topic, name, &channel.schema_encoding, &channel.message_encoding)?;
    let kind = match name {
        JOINT_STATE_TYPE => Kind::JointState,
        CYCLE_TYPE => Kind::Cycle,
        _ => Kind::Wrench,
    };
    Ok(Some((topic, kind)))
}

impl LogStream {
    /// The next message, borrowed until the next call: what [`Iterator::next`] yields, but
    /// decoded into buffers the stream keeps (nothing allocated per message), and for a
    /// joint state whether its names changed. `None` at the end (or after an error).
    pub fn next_ref(&mut self) -> Option<Result<StreamRef<'_>, LogError>> {
        let Self { path, reader, topics, channels, counts, decoded, truncation, done, .. } = self;
        while !*done {
            let step = reader.next_with(|table, event| -> Result<Option<(usize, Kind, bool)>, LogError> {
                let Event::Message { channel, data } = event else { return Ok(None) };
                let kind = match channels.get(&channel) {
                    Some(k) => *k,
                    None => {
                        let k = classify(path, topics, &table[&channel])?;
                        channels.insert(channel, k);
                        k
                    }
                };
                let Some((topic, kind)) = kind else { return Ok(None) };
                let index = counts[topic];
                counts[topic] += 1;
                let d = &mut decoded[topic];
                // The first message's names count as changed (from none).
                let first = index == 0;
                let result = match kind {
                    Kind::JointState => decode_joint_state_into(data, &mut d.joint_state).map(|c| c || first),
                    Kind::Wrench => decode_wrench_into(data, &mut d.wrench).map(|()| false),
                    Kind::Cycle => decode_cycle(data).map(|m| {
                        d.cycle = m;
                        false
                    }),
                };
                match result {
                    Ok(changed) => Ok(Some((topic, kind, changed))),
                    Err(e) => Err(LogError::BadMessage {
                        path: path.clone(),
                        topic: topics[topic].clone(),
                        index,
                        reason: e.to_string(),
                    }),
                }
            });
            match step {
                None => *done = true,
                Some(Ok(Ok(None))) => {}
                Some(Ok(Ok(Some((topic, kind, names_changed))))) => {
                    let d = &decoded[topic];
                    return Some(Ok(match kind {
                        Kind::JointState => {
                            StreamRef::JointState { topic, msg: &d.joint_state, names_changed }
                        }
                        Kind::Wrench => StreamRef::Wrench { topic, msg: &d.wrench },
                        Kind::Cycle => StreamRef::Cycle { topic, msg: &d.cycle },
                    }));
                }
                Some(Ok(Err(e))) => {
                    *done = true;
                    return Some(Err(e));
                }
                Some(Err(Stop::Damaged(e))) => {
                    // Everything intact has been yielded; say where the file stopped.
                    *done = true;
                    *truncation = Some(e.to_string());
                }
                Some(Err(Stop::Limit { what, value, limit })) => {
                    *done = true;
                    return Some(Err(LogError::TooLarge { path: path.clone(), what, value, limit }));
                }
            }
        }
        None
    }
}

impl Iterator for LogStream {
    type Item = Result<StreamMessage, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_ref().map(|m| m.map(|m| m.to_owned()))
    }
}

fn missing(path: &Path, topic: &str) -> LogError {
    LogError::MissingTopic { path: path.to_owned(), topic: topic.to_owned() }
}

fn check_type(
    path: &Path,
    topic: &str,
    schema: &str,
    encoding: &str,
    message_encoding: &str,
) -> Result<(), LogError> {
    let known = schema == JOINT_STATE_TYPE || schema == WRENCH_STAMPED_TYPE || schema == CYCLE_TYPE;
    if known && encoding == SCHEMA_ENCODING && message_encoding == MESSAGE_ENCODING {
        return Ok(());
    }
    Err(LogError::WrongSchema {
        path: path.to_owned(),
        topic: topic.to_owned(),
        found: format!("{schema} ({encoding}), {message_encoding}"),
        expected: format!(
            "{JOINT_STATE_TYPE}, {WRENCH_STAMPED_TYPE} or {CYCLE_TYPE} ({SCHEMA_ENCODING}), {MESSAGE_ENCODING}"
        ),
    })
}

/// Channels (topic, schema name, schema encoding, message encoding) and the `kraken`
/// metadata from the summary section, read through a memory map (only the summary's pages
/// are touched). `None` when the file has no usable summary (cut short). Each record is
/// parsed only when its lengths fit in it (see `records::lengths_fit`).
type SummaryChannels = Vec<(String, String, String, String)>;
fn read_summary(file: &File) -> (Option<SummaryChannels>, Option<BTreeMap<String, String>>) {
    let Some(map) = map_read_only(file) else { return (None, None) };
    summary_of(&map)
}

/// [`read_summary`] of the bytes of a whole file.
fn summary_of(data: &[u8]) -> (Option<SummaryChannels>, Option<BTreeMap<String, String>>) {
    use mcap::records::Record;
    // The file ends with the footer record (opcode, length 20, two offsets, a CRC) and the
    // magic.
    const FOOTER_LEN: usize = 9 + 20;
    let Some(footer_at) = data.len().checked_sub(FOOTER_LEN + mcap::MAGIC.len()) else { return (None, None) };
    if !data.ends_with(mcap::MAGIC) || data[footer_at] != op::FOOTER {
        return (None, None);
    }
    let summary_start = u64::from_le_bytes(data[footer_at + 9..footer_at + 17].try_into().expect("8 bytes"));
    let Ok(summary_start) = usize::try_from(summary_start) else { return (None, None) };
    if summary_start == 0 || summary_start > footer_at {
        return (None, None);
    }
    let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
    let mut channels = Vec::new();
    let mut metadata = None;
    for (opcode, body, _) in top_level(data, summary_start, footer_at) {
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::METADATA_INDEX) {
            continue;
        }
        if !lengths_fit(opcode, body) {
            return (None, None);
        }
        match mcap::parse_record(opcode, body) {
            Ok(Record::Schema { header, .. }) => {
                schemas.insert(header.id, (header.name, header.encoding));
            }
            Ok(Record::Channel(c)) => {
                let (name, enc) = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                channels.push((c.topic, name, enc, c.message_encoding));
            }
            Ok(Record::MetadataIndex(index)) if index.name == METADATA_NAME => {
                metadata = metadata_at(data, index.offset, index.length);
            }
            Ok(_) => {}
            Err(_) => return (None, None),
        }
        if channels.len() > MAX_CHANNELS {
            return (None, None);
        }
    }
    (Some(channels), metadata)
}

/// The metadata record at `offset` (`length` bytes with its opcode and length), if it is one.
fn metadata_at(data: &[u8], offset: u64, length: u64) -> Option<BTreeMap<String, String>> {
    let start = usize::try_from(offset).ok()?;
    let end = start.checked_add(usize::try_from(length).ok()?)?;
    let (opcode, body, _) = top_level(data, start, end).next()?;
    if opcode != op::METADATA || !lengths_fit(opcode, body) {
        return None;
    }
    match mcap::parse_record(opcode, body) {
        Ok(mcap::records::Record::Metadata(m)) => Some(m.metadata),
        _ => None,
    }
}

#[allow(unsafe_code)]
fn map_read_only(file: &File) -> Option<memmap2::Mmap> {
    // SAFETY: the map is read only and lives only while the summary is parsed. A log still
    // being appended to changes bytes past those read here (the summary is written last, so
    // a file with a valid footer is complete); a file truncated under us could fault, which
    // is the memmap2 caveat accepted for host tools.
    unsafe { memmap2::Mmap::map(file) }.ok()
}

/// Writes `JointState` and `WrenchStamped` messages on topics of the caller's choosing, each
/// at its own rate, in the same format as the controller's log (profile `ros2`, `ros2msg`
/// schemas, CDR, zstd chunks, summary). Synchronous: for host tools and tests, not the loop.
pub struct TopicWriter {
    path: PathBuf,
    mcap: mcap::Writer<BufWriter<File>>,
    channels: HashMap<String, u16>,
    schemas: HashMap<&'static str, u16>,
    buf: Vec<u8>,
    sequence: u32,
}

impl std::fmt::Debug for TopicWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TopicWriter").field("path", &self.path).finish()
    }
}

impl TopicWriter {
    /// Create `path` with the `kraken` metadata record of `meta`.
    ///
    /// # Errors
    /// [`LogError::Io`] / [`LogError::Mcap`].
    pub fn create(path: &Path, meta: &LogMeta) -> Result<Self, LogError> {
        let io = |source| LogError::Io { path: path.to_owned(), source };
        let mc = |source| LogError::Mcap { path: path.to_owned(), source };
        let file = File::create(path).map_err(io)?;
        let mut mcap = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("kraken-telemetry/{} {}", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(mc)?;
        let metadata = super::writer::metadata_record(meta, "ns, the caller's clock");
        mcap.write_metadata(&Metadata { name: METADATA_NAME.into(), metadata }).map_err(mc)?;
        Ok(Self {
            path: path.to_owned(),
            mcap,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            buf: Vec::with_capacity(512),
            sequence: 0,
        })
    }

    fn channel(&mut self, topic: &str, ty: &'static str) -> Result<u16, LogError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let mc = |source| LogError::Mcap { path: self.path.clone(), source };
        let schema = match self.schemas.get(ty) {
            Some(&s) => s,
            None => {
                let text = schema_text(ty).expect("JointState and WrenchStamped have schemas");
                let s = self.mcap.add_schema(ty, SCHEMA_ENCODING, text.as_bytes()).map_err(mc)?;
                self.schemas.insert(ty, s);
                s
            }
        };
        let qos = BTreeMap::from([(QOS_KEY.to_string(), OFFERED_QOS_PROFILES.to_string())]);
        let id = self.mcap.add_channel(schema, topic, MESSAGE_ENCODING, &qos).map_err(mc)?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    fn put(&mut self, channel_id: u16, stamp_ns: u64) -> Result<(), LogError> {
        let header =
            MessageHeader { channel_id, sequence: self.sequence, log_time: stamp_ns, publish_time: stamp_ns };
        self.sequence = self.sequence.wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| LogError::Mcap { path: self.path.clone(), source })
    }

    /// Write a joint state on `topic` (log time = its stamp).
    ///
    /// # Errors
    /// [`LogError::Mcap`].
    pub fn joint_state(&mut self, topic: &str, msg: &JointStateMsg) -> Result<(), LogError> {
        let id = self.channel(topic, JOINT_STATE_TYPE)?;
        encode_joint_state(
            &mut self.buf,
            msg.stamp_ns,
            &msg.names,
            &msg.position,
            &msg.velocity,
            &msg.effort,
        );
        self.put(id, msg.stamp_ns)
    }

    /// Write a wrench on `topic` (log time = its stamp).
    ///
    /// # Errors
    /// [`LogError::Mcap`].
    pub fn wrench(&mut self, topic: &str, msg: &WrenchMsg) -> Result<(), LogError> {
        let id = self.channel(topic, WRENCH_STAMPED_TYPE)?;
        encode_wrench(&mut self.buf, msg.stamp_ns, &msg.frame_id, &msg.as_array());
        self.put(id, msg.stamp_ns)
    }

    /// Write the summary, statistics and index and close the file.
    ///
    /// # Errors
    /// [`LogError::Mcap`].
    pub fn finish(mut self) -> Result<(), LogError> {
        self.mcap.finish().map(|_| ()).map_err(|source| LogError::Mcap { path: self.path.clone(), source })
    }
}
