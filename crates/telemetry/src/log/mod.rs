//! MCAP logs of the cycle that Foxglove and the ROS 2 tools open as they are: profile
//! `ros2`, `ros2msg` schemas in the rosbag2 layout, CDR messages, zstd chunks, summary,
//! statistics and indexes (the format: `docs/telemetry-format.md`).
//!
//! The 500 Hz thread only [`LogProducer::push`]es the [`TelemetrySample`](crate::TelemetrySample)
//! into a lock-free ring: no blocking, no allocation, a full ring drops and counts. A
//! [`LogWriter`] thread drains the ring, encodes the five sample topics and the contact
//! marker ([`TOPIC_CONTACT`], a drawing of the cycle's contact fields) and closes a chunk
//! every half second, flushed (and by default synced) to the file, so a crash loses at most
//! the chunk being written. [`read_log`] reads a log back, and every intact message of a
//! log cut short; it reads the five sample topics and ignores the marker.
//!
//! Both readers ([`read_log`], [`LogStream`]) stay within fixed limits on any input, and
//! refuse a file that exceeds one with [`LogError::TooLarge`] naming it: a record at most
//! [`MAX_RECORD_BYTES`] (and no longer than the file, above 1 MiB), at most
//! [`MAX_CHANNELS`] schemas and channels with names of at most [`MAX_NAME_BYTES`], CDR
//! sequences of at most [`MAX_SEQUENCE_LEN`] elements and strings of at most
//! [`MAX_STRING_BYTES`]; [`read_log`], which holds the whole log, also at most
//! [`MAX_LOG_BYTES`] of file, [`MAX_LOG_MESSAGES`] messages and [`MAX_LOG_MESSAGE_BYTES`] of
//! message payload.
//!
//! ```no_run
//! use kraken_telemetry::TelemetrySample;
//! use kraken_telemetry::log::{LogMeta, LogWriter};
//!
//! let meta = LogMeta {
//!     joint_names: vec!["joint1".into(), "joint2".into()],
//!     base_frame: "base_link".into(),
//!     sensor_frame: "jr3".into(),
//!     model: "lab_2dof".into(),
//!     robot: None, // or Some(Arc::new(RobotDescription::from_chain(..)?)): /tf and the URDF too
//! };
//! let (writer, mut producer) = LogWriter::create("run.mcap".as_ref(), meta, 1024)?;
//! producer.push(&TelemetrySample::default()); // from the 500 Hz thread
//! let stats = writer.finish()?;
//! println!("{} samples, {} dropped", stats.samples, stats.dropped);
//! # Ok::<(), kraken_telemetry::log::LogError>(())
//! ```

mod cdr;
mod cycle;
mod marker;
mod messages;
mod reader;
mod records;
mod robot;
pub(crate) mod schemas;
mod stream;
mod writer;

use std::path::PathBuf;
use std::time::Duration;

pub use cdr::{CdrError, MAX_SEQUENCE_LEN, MAX_STRING_BYTES};
pub use cycle::{CycleMsg, CycleView, CycleVisitor};
pub use marker::{
    CONTACT_ARROW_HEAD_DIAMETER_M, CONTACT_ARROW_HEAD_LENGTH_M, CONTACT_ARROW_M_PER_N, CONTACT_ARROW_RGBA,
    CONTACT_ARROW_SHAFT_DIAMETER_M, CONTACT_MARKER_ID, CONTACT_MARKER_NS, ContactMarker, MARKER_ADD,
    MARKER_ARROW, MARKER_DELETE, MarkerFrame, ViewMarker,
};
pub use messages::{JointStateMsg, WrenchMsg, encode_sample};
pub use reader::{
    LogContents, MAX_LOG_BYTES, MAX_LOG_MESSAGE_BYTES, MAX_LOG_MESSAGES, read_log, sample_from,
};
pub use records::{MAX_CHANNELS, MAX_NAME_BYTES, MAX_RECORD_BYTES};
pub use robot::{
    BASE_WRENCH_ARROW_M_PER_N, DEFAULT_TF_RATE_HZ, DescriptionError, EQUILIBRIUM_RADIUS_M,
    FORCE_ARROW_M_PER_N, FrameTransform, MARKER_NS_APPLIED_FORCE, MARKER_NS_BASE_WRENCH, MARKER_NS_COMMAND,
    MARKER_NS_EQUILIBRIUM, MARKER_NS_EXTERNAL_FORCE, MARKERS, MAX_DESCRIPTION_BYTES, MAX_TF_RATE_HZ,
    RobotDescription, TRIAD_AXIS_M,
};
pub use schemas::{
    CYCLE_MSG, CYCLE_TYPE, GAPS_METADATA_NAME, JOINT_STATE_TYPE, MARKER_ARRAY_TYPE, MARKER_TYPE,
    MESSAGE_ENCODING, METADATA_NAME, OFFERED_QOS_PROFILES, PROFILE, QOS_KEY, ROBOT_TOPICS, SAMPLE_TOPICS,
    SCHEMA_ENCODING, STRING_TYPE, TF_MESSAGE_TYPE, TOPIC_BASE_WRENCH, TOPIC_CONTACT, TOPIC_CYCLE,
    TOPIC_EXTERNAL_WRENCH, TOPIC_JOINT_COMMANDS, TOPIC_JOINT_STATES, TOPIC_MARKERS, TOPIC_ROBOT_DESCRIPTION,
    TOPIC_TF, TOPIC_TF_STATIC, WRENCH_STAMPED_TYPE,
};
pub use stream::{LogStream, StreamMessage, StreamRef, TopicWriter};
pub use writer::{LogProducer, LogWriter, sync_parent_dir};

/// What a log says about the arm besides the samples (stored in the `kraken` metadata
/// record and in the messages' names and frames), and what draws it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogMeta {
    /// Joint names, in joint order (at most `MAX_DOF`; no commas).
    pub joint_names: Vec<String>,
    /// Frame of the external wrench and the tool force (e.g. `base_link`).
    pub base_frame: String,
    /// Frame of the force/torque sensor, the frame of the raw reading.
    pub sensor_frame: String,
    /// Name of the arm model the controller ran.
    pub model: String,
    /// The arm to draw: with one, the log also holds [`ROBOT_TOPICS`] (`/robot_description`
    /// and `/tf_static` once before the first sample, `/tf` and `/kraken/markers` at its tf
    /// rate, computed on the writer's thread); its chain's joints must be the samples'.
    /// `None` (a reader's, or a recorder that does not know the arm): the sample topics only.
    pub robot: Option<std::sync::Arc<RobotDescription>>,
}

/// A hole in a log's samples: cycles that never reached the writer (dropped by a full ring,
/// lost on the way to a recorder). The samples either side are intact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Gap {
    /// The first missing cycle number.
    pub first_cycle: u64,
    /// How many cycles are missing.
    pub missing: u64,
    /// Stamp of the last sample before the hole (ns).
    pub after_ns: u64,
    /// Stamp of the first sample after it (ns).
    pub before_ns: u64,
}

/// Counts of a log writer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LogStats {
    /// Samples written to the file.
    pub samples: u64,
    /// MCAP messages written (six per sample: the five sample topics and the contact
    /// marker; with a robot description also its two once and two per tf tick).
    pub messages: u64,
    /// Samples the producer dropped because the ring was full (or the writer had stopped).
    pub dropped: u64,
    /// Bytes in the file (at `finish`: the whole file; while running: the closed chunks).
    pub bytes: u64,
}

/// How a [`LogWriter`] chunks and flushes; [`LogOptions::default`] suits 500 Hz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogOptions {
    /// Samples per chunk: a chunk closes after this many (default 250, 0.5 s at 500 Hz).
    pub chunk_samples: usize,
    /// A chunk also closes when its first sample is this old (default 0.5 s), so a slow
    /// or idle producer still reaches the disk.
    pub chunk_age: Duration,
    /// `fdatasync` the file after every chunk, so a power loss too loses at most one
    /// chunk (default true; off only for scratch files).
    pub sync_chunks: bool,
    /// How long the writer thread parks when the ring is empty (default 2 ms).
    pub poll: Duration,
    /// zstd level, 0 for zstd's default (3).
    pub zstd_level: u32,
}

impl Default for LogOptions {
    fn default() -> Self {
        Self {
            chunk_samples: 250,
            chunk_age: Duration::from_millis(500),
            sync_chunks: true,
            poll: Duration::from_millis(2),
            zstd_level: 0,
        }
    }
}

/// Why a log could not be written or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// The file could not be created, written, synced or read.
    #[error("log file {path}: I/O error")]
    Io {
        /// The log file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library refused to write or read a record.
    #[error("log file {path}: MCAP error")]
    Mcap {
        /// The log file.
        path: PathBuf,
        /// The MCAP error.
        #[source]
        source: mcap::McapError,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error("{path} is not an MCAP file (it does not start with the MCAP magic)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file is MCAP but lacks one of the log's topics: not a Kraken log.
    #[error("{path} has no channel `{topic}`: not a Kraken telemetry log")]
    MissingTopic {
        /// The file.
        path: PathBuf,
        /// The missing topic.
        topic: String,
    },
    /// A topic of the log has another schema or encoding than the Kraken log's.
    #[error("{path}: topic `{topic}` is `{found}`, expected `{expected}`")]
    WrongSchema {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Schema name and encodings found.
        found: String,
        /// Schema name and encodings expected.
        expected: String,
    },
    /// A message inside an intact chunk does not decode: a writer bug or a foreign file.
    #[error("{path}: message {index} on `{topic}` does not decode: {reason}")]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Index of the message on its topic, from 0.
        index: usize,
        /// What was wrong.
        reason: String,
    },
    /// The file exceeds one of the readers' limits (see the [module docs](self)).
    #[error("{path}: {what} {value} is above the reader's limit {limit}")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What is too large: "record length", "file size", "message count", ...
        what: &'static str,
        /// The value the file has (for a count, the first one past the limit).
        value: u64,
        /// The limit.
        limit: u64,
    },
    /// The file exists: a log is never overwritten (the last run's may be the one that
    /// shows what went wrong).
    #[error("{path} exists: a log is never overwritten (choose another name, or move the old log away)")]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// The writer was set up with a value it cannot use.
    #[error("invalid log setup: {reason}")]
    BadConfig {
        /// What was wrong.
        reason: String,
    },
    /// The writer thread panicked; the file is cut short where it stopped.
    #[error("the log writer thread panicked")]
    WriterPanicked,
}
