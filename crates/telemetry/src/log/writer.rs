//! The writer thread and the real-time side of the hand-off.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::{self, JoinHandle};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use kraken_dynamics::MAX_DOF;
use mcap::records::{MessageHeader, Metadata};

use super::messages::{Frames, encode_sample_into};
use super::robot::RobotDescription;
use super::schemas::{
    GAPS_METADATA_NAME, MESSAGE_ENCODING, MESSAGES_PER_SAMPLE, METADATA_NAME, OFFERED_QOS_PROFILES, PROFILE,
    QOS_KEY, ROBOT_TOPICS, SCHEMA_ENCODING, TOPICS, VIEW_TOPICS, schema_text,
};
use super::{Gap, LogError, LogMeta, LogOptions, LogStats};
use crate::{RateLimiter, TelemetrySample};

/// Counters shared by the producer, the writer thread and the [`LogWriter`] handle.
#[derive(Default)]
struct Shared {
    stop: AtomicBool,
    /// The writer thread stopped on an error: nothing more reaches the file.
    failed: AtomicBool,
    dropped: AtomicU64,
    samples: AtomicU64,
    messages: AtomicU64,
    bytes: AtomicU64,
}

/// Owns the thread that writes the log file; [`LogWriter::finish`] closes the file.
///
/// Dropping it without `finish` also drains the ring and closes the file, ignoring errors.
pub struct LogWriter {
    thread: Option<JoinHandle<Result<LogStats, LogError>>>,
    shared: Arc<Shared>,
    path: PathBuf,
}

/// The real-time side of the log: moves samples into the ring for the writer thread.
///
/// `Send`, so it can move into the 500 Hz thread; [`push`](Self::push) never blocks or
/// allocates.
pub struct LogProducer {
    ring: rtrb::Producer<TelemetrySample>,
    dropped: u64,
    shared: Arc<Shared>,
}

impl LogProducer {
    /// Never blocks, never allocates: a full ring drops the sample and counts it. Returns
    /// whether it was queued.
    pub fn push(&mut self, sample: &TelemetrySample) -> bool {
        if self.ring.push(*sample).is_ok() {
            return true;
        }
        self.dropped += 1;
        self.shared.dropped.store(self.dropped, Ordering::Relaxed);
        false
    }

    /// Samples dropped so far because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Free slots in the ring now.
    pub fn free_slots(&self) -> usize {
        self.ring.slots()
    }

    /// The writer thread stopped on an error (disk full, an I/O error): samples pushed now
    /// are dropped. One relaxed atomic load: the 500 Hz loop may ask every cycle, to warn
    /// in its telemetry; [`LogWriter::finish`] returns the error.
    pub fn writer_failed(&self) -> bool {
        self.shared.failed.load(Ordering::Relaxed)
    }
}

impl LogWriter {
    /// Creates the file, writes header/schemas/channels, spawns the writer thread; `capacity` = samples the hand-off ring holds.
    ///
    /// Uses [`LogOptions::default`]: chunks of 0.5 s at 500 Hz, synced to disk.
    ///
    /// # Errors
    /// [`LogError::BadConfig`] for a zero capacity, more than `MAX_DOF` joint names or a
    /// comma in one; [`LogError::Io`] / [`LogError::Mcap`] if the file cannot be created or
    /// written, or the thread not spawned.
    pub fn create(path: &Path, meta: LogMeta, capacity: usize) -> Result<(LogWriter, LogProducer), LogError> {
        Self::create_with_options(path, meta, capacity, LogOptions::default())
    }

    /// [`LogWriter::create`] with chunking and flushing chosen by `options`.
    ///
    /// # Errors
    /// As [`LogWriter::create`], and [`LogError::BadConfig`] for `chunk_samples == 0`.
    pub fn create_with_options(
        path: &Path,
        meta: LogMeta,
        capacity: usize,
        options: LogOptions,
    ) -> Result<(LogWriter, LogProducer), LogError> {
        let bad = |reason: String| Err(LogError::BadConfig { reason });
        if capacity == 0 {
            return bad("the ring needs a capacity of at least one sample".into());
        }
        if options.chunk_samples == 0 {
            return bad("chunk_samples must be at least 1".into());
        }
        if meta.joint_names.len() > MAX_DOF {
            return bad(format!("{} joint names, at most {MAX_DOF}", meta.joint_names.len()));
        }
        if let Some(name) = meta.joint_names.iter().find(|n| n.contains(',')) {
            return bad(format!("joint name {name:?} contains a comma"));
        }
        if let Some(robot) = &meta.robot {
            let dof = robot.chain().dof();
            if !meta.joint_names.is_empty() && meta.joint_names.len() != dof {
                return bad(format!(
                    "the robot description has {dof} joints, the log names {}",
                    meta.joint_names.len()
                ));
            }
        }

        let sink = Sink::create(path, meta, options)?;
        let shared = Arc::new(Shared::default());
        shared.bytes.store(sink.file_len(), Ordering::Relaxed);
        let (mut producer, mut consumer) = rtrb::RingBuffer::new(capacity);
        // Touch every slot once now, so the 500 Hz thread's first pass round the ring takes
        // no page faults.
        let blank = TelemetrySample::default();
        while producer.push(blank).is_ok() {}
        while consumer.pop().is_ok() {}
        let thread_shared = Arc::clone(&shared);
        let thread = thread::Builder::new()
            .name("kraken-log".into())
            .spawn(move || {
                let result = sink.run(consumer, &thread_shared, options);
                thread_shared.failed.store(result.is_err(), Ordering::Relaxed);
                result
            })
            .map_err(|source| LogError::Io { path: path.to_owned(), source })?;
        let writer = LogWriter { thread: Some(thread), shared: Arc::clone(&shared), path: path.to_owned() };
        Ok((writer, LogProducer { ring: producer, dropped: 0, shared }))
    }

    /// Drains the ring, writes the last chunk, summary, statistics, index; joins the thread.
    ///
    /// Samples pushed before this call are in the file; later ones are lost.
    ///
    /// # Errors
    /// The first error of the writer thread ([`LogError::Io`], [`LogError::Mcap`]), or
    /// [`LogError::WriterPanicked`]. The file then holds the chunks closed before it.
    pub fn finish(mut self) -> Result<LogStats, LogError> {
        let mut stats = self.stop_and_join()?;
        stats.dropped = self.shared.dropped.load(Ordering::Relaxed);
        Ok(stats)
    }

    /// The counts so far (`bytes`: closed chunks only).
    pub fn stats(&self) -> LogStats {
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LogStats {
            samples: load(&self.shared.samples),
            messages: load(&self.shared.messages),
            dropped: load(&self.shared.dropped),
            bytes: load(&self.shared.bytes),
        }
    }

    /// Whether the writer thread still runs (false after an I/O error stopped it; `finish`
    /// then returns the error).
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn stop_and_join(&mut self) -> Result<LogStats, LogError> {
        let Some(thread) = self.thread.take() else {
            return Err(LogError::WriterPanicked);
        };
        self.shared.stop.store(true, Ordering::Release);
        thread.thread().unpark();
        thread.join().map_err(|_| LogError::WriterPanicked)?
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        if self.thread.is_some() {
            // NOTE: errors cannot be reported from drop; `finish` is the way to see them.
            let _ = self.stop_and_join();
        }
    }
}

/// `fsync` the directory that holds `path`, so a file just created (or renamed into place)
/// is there after a crash.
///
/// # Errors
/// The directory cannot be opened or synced.
pub fn sync_parent_dir(path: &Path) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    File::open(dir)?.sync_all()
}

/// The `kraken` metadata record's entries for `meta`, with the stamps' `time_base`.
pub(super) fn metadata_record(meta: &LogMeta, time_base: &str) -> BTreeMap<String, String> {
    let start_unix_ns = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    BTreeMap::from([
        ("format_version".to_string(), "1".to_string()),
        ("model".to_string(), meta.model.clone()),
        ("base_frame".to_string(), meta.base_frame.clone()),
        ("sensor_frame".to_string(), meta.sensor_frame.clone()),
        ("joint_names".to_string(), meta.joint_names.join(",")),
        ("time_base".to_string(), time_base.to_string()),
        ("created_unix_ns".to_string(), start_unix_ns.to_string()),
    ])
}

/// What a writer given a robot description writes besides the samples.
struct RobotChannels {
    robot: std::sync::Arc<RobotDescription>,
    /// Channel ids of [`ROBOT_TOPICS`].
    channels: [u16; ROBOT_TOPICS.len()],
    clock: RateLimiter,
    /// `/robot_description` and `/tf_static` are written (before the first sample).
    latched: bool,
}

/// The writer thread's state: the MCAP writer and the reusable encode buffer.
struct Sink {
    mcap: mcap::Writer<BufWriter<File>>,
    /// A second handle of the file, for `fdatasync` and its length.
    file: File,
    /// The cycle number and stamp of the last sample written: a jump in the numbers is
    /// samples dropped before they reached the writer (the ring, or the IPC of a recorder).
    last: Option<(u64, u64)>,
    /// Holes seen since the last chunk closed, written with it (a `kraken_gaps` record).
    gaps: Vec<Gap>,
    /// Samples missing in all holes so far.
    missing: u64,
    path: PathBuf,
    /// Channel ids of [`TOPICS`] then [`VIEW_TOPICS`].
    channels: [u16; MESSAGES_PER_SAMPLE],
    sequence: u32,
    names: Vec<String>,
    meta: LogMeta,
    /// The robot topics' channels and clock, with a robot description.
    robot: Option<RobotChannels>,
    buf: Vec<u8>,
    chunk_samples: usize,
    chunk_started: Instant,
    samples: u64,
    messages: u64,
    sync: bool,
}

impl Sink {
    fn create(path: &Path, meta: LogMeta, options: LogOptions) -> Result<Self, LogError> {
        let io = |source| LogError::Io { path: path.to_owned(), source };
        let mc = |source| LogError::Mcap { path: path.to_owned(), source };
        let file = match File::create_new(path) {
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                return Err(LogError::Exists { path: path.to_owned() });
            }
            other => other.map_err(io)?,
        };
        let handle = file.try_clone().map_err(io)?;
        let write_options = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("kraken-telemetry/{} {}", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            // One thread: the writer must not take cores from the 500 Hz loop.
            .compression_threads(0)
            // Chunks are closed here, at sample boundaries, and flushed when closed.
            .chunk_size(None);
        let mut mcap = write_options.create(BufWriter::with_capacity(256 * 1024, file)).map_err(mc)?;

        let qos = BTreeMap::from([(QOS_KEY.to_string(), OFFERED_QOS_PROFILES.to_string())]);
        let mut channels = [0; MESSAGES_PER_SAMPLE];
        for (channel, (topic, ty)) in channels.iter_mut().zip(TOPICS.into_iter().chain(VIEW_TOPICS)) {
            let text = schema_text(ty).expect("every topic's type has a schema");
            let schema = mcap.add_schema(ty, SCHEMA_ENCODING, text.as_bytes()).map_err(mc)?;
            *channel = mcap.add_channel(schema, topic, MESSAGE_ENCODING, &qos).map_err(mc)?;
        }
        let robot = match &meta.robot {
            Some(robot) => {
                let mut ids = [0; ROBOT_TOPICS.len()];
                for (channel, (topic, ty)) in ids.iter_mut().zip(ROBOT_TOPICS) {
                    let text = schema_text(ty).expect("every topic's type has a schema");
                    let schema = mcap.add_schema(ty, SCHEMA_ENCODING, text.as_bytes()).map_err(mc)?;
                    *channel = mcap.add_channel(schema, topic, MESSAGE_ENCODING, &qos).map_err(mc)?;
                }
                let clock = RateLimiter::new(robot.tf_period_ns());
                Some(RobotChannels {
                    robot: std::sync::Arc::clone(robot),
                    channels: ids,
                    clock,
                    latched: false,
                })
            }
            None => None,
        };
        let metadata = metadata_record(&meta, "controller monotonic clock since start, ns");
        mcap.write_metadata(&Metadata { name: METADATA_NAME.into(), metadata }).map_err(mc)?;
        // Schemas, channels and metadata on disk before the first sample.
        mcap.flush().map_err(mc)?;
        if options.sync_chunks {
            handle.sync_data().map_err(io)?;
            // The file's directory entry too: a crash must not lose the whole file.
            sync_parent_dir(path).map_err(io)?;
        }

        let names = (0..MAX_DOF)
            .map(|i| meta.joint_names.get(i).cloned().unwrap_or_else(|| format!("joint{}", i + 1)))
            .collect();
        Ok(Self {
            mcap,
            file: handle,
            last: None,
            gaps: Vec::new(),
            missing: 0,
            path: path.to_owned(),
            channels,
            sequence: 0,
            names,
            meta,
            robot,
            buf: Vec::with_capacity(4096),
            chunk_samples: 0,
            chunk_started: Instant::now(),
            samples: 0,
            messages: 0,
            sync: options.sync_chunks,
        })
    }

    fn run(
        mut self,
        mut ring: rtrb::Consumer<TelemetrySample>,
        shared: &Shared,
        options: LogOptions,
    ) -> Result<LogStats, LogError> {
        loop {
            // Read the flag before draining: whatever was pushed before `finish` set it is
            // then drained below.
            let stopping = shared.stop.load(Ordering::Acquire);
            let mut drained = false;
            while let Ok(sample) = ring.pop() {
                drained = true;
                self.write_sample(&sample)?;
                if self.chunk_samples >= options.chunk_samples {
                    self.close_chunk(shared)?;
                }
            }
            if stopping {
                break;
            }
            if !drained {
                if self.chunk_samples > 0 && self.chunk_started.elapsed() >= options.chunk_age {
                    self.close_chunk(shared)?;
                }
                thread::park_timeout(options.poll);
            }
        }
        self.finish()
    }

    fn write_sample(&mut self, s: &TelemetrySample) -> Result<(), LogError> {
        if self.chunk_samples == 0 {
            self.chunk_started = Instant::now();
        }
        if let Some((cycle, stamp)) = self.last
            && s.cycle > cycle + 1
        {
            let gap = Gap {
                first_cycle: cycle + 1,
                missing: s.cycle - cycle - 1,
                after_ns: stamp,
                before_ns: s.time_ns,
            };
            self.missing += gap.missing;
            self.gaps.push(gap);
        }
        self.last = Some((s.cycle, s.time_ns));
        let n = s.joints();
        let t = s.time_ns;
        let Self { mcap, buf, names, meta, channels, sequence, path, .. } = self;
        let frames = Frames {
            joint_names: &names[..n],
            base_frame: &meta.base_frame,
            sensor_frame: &meta.sensor_frame,
        };
        encode_sample_into(s, &frames, buf, |topic, bytes| {
            let header = MessageHeader {
                channel_id: channels[topic],
                sequence: *sequence,
                log_time: t,
                publish_time: t,
            };
            mcap.write_to_known_channel(&header, bytes)
                .map_err(|source| LogError::Mcap { path: path.clone(), source })
        })?;
        self.messages += MESSAGES_PER_SAMPLE as u64;
        self.messages += self.write_robot(s)?;
        self.sequence = self.sequence.wrapping_add(1);
        self.samples += 1;
        self.chunk_samples += 1;
        Ok(())
    }

    /// The robot topics of sample `s`, with a robot description: the description and the
    /// fixed frames before the first sample, the moving frames and markers when the tf clock
    /// is due. How many messages.
    fn write_robot(&mut self, s: &TelemetrySample) -> Result<u64, LogError> {
        let Self { mcap, buf, sequence, path, robot, .. } = self;
        let Some(rc) = robot else { return Ok(0) };
        let t = s.time_ns;
        let mut put = |channel: u16, bytes: &[u8]| {
            let header =
                MessageHeader { channel_id: channel, sequence: *sequence, log_time: t, publish_time: t };
            mcap.write_to_known_channel(&header, bytes)
                .map_err(|source| LogError::Mcap { path: path.clone(), source })
        };
        let [description, tf_static, tf, markers] = rc.channels;
        let r = &*rc.robot;
        let mut written = 0;
        if !rc.latched {
            r.description_cdr(buf);
            put(description, buf)?;
            r.tf_static_cdr(t, buf);
            put(tf_static, buf)?;
            rc.latched = true;
            written += 2;
        }
        let n = s.joints();
        if n == r.chain().dof() && rc.clock.due(t) {
            r.tf_cdr(t, &s.q[..n], buf);
            put(tf, buf)?;
            r.markers_cdr(s, buf);
            put(markers, buf)?;
            written += 2;
        }
        Ok(written)
    }

    /// Ends the chunk and pushes it to the file, so a crash after this loses none of it;
    /// the holes among its samples follow it as a `kraken_gaps` metadata record.
    fn close_chunk(&mut self, shared: &Shared) -> Result<(), LogError> {
        self.mcap.flush().map_err(|source| LogError::Mcap { path: self.path.clone(), source })?;
        self.write_gaps()?;
        if self.sync {
            self.file.sync_data().map_err(|source| LogError::Io { path: self.path.clone(), source })?;
        }
        self.chunk_samples = 0;
        shared.samples.store(self.samples, Ordering::Relaxed);
        shared.messages.store(self.messages, Ordering::Relaxed);
        shared.bytes.store(self.file_len(), Ordering::Relaxed);
        Ok(())
    }

    fn file_len(&self) -> u64 {
        self.file.metadata().map_or(0, |m| m.len())
    }

    /// The holes since the last record, if any, as one `kraken_gaps` metadata record:
    /// `gaps` (how many), `missing` (samples in them), `missing_total` (in the log so far),
    /// and per hole `gap<i>` = `first_cycle,missing,after_ns,before_ns` (the stamps of the
    /// samples either side).
    fn write_gaps(&mut self) -> Result<(), LogError> {
        if self.gaps.is_empty() {
            return Ok(());
        }
        let mut m = BTreeMap::from([
            ("gaps".to_string(), self.gaps.len().to_string()),
            ("missing".to_string(), self.gaps.iter().map(|g| g.missing).sum::<u64>().to_string()),
            ("missing_total".to_string(), self.missing.to_string()),
        ]);
        for (i, g) in self.gaps.drain(..).enumerate() {
            m.insert(
                format!("gap{i}"),
                format!("{},{},{},{}", g.first_cycle, g.missing, g.after_ns, g.before_ns),
            );
        }
        self.mcap
            .write_metadata(&Metadata { name: GAPS_METADATA_NAME.into(), metadata: m })
            .map_err(|source| LogError::Mcap { path: self.path.clone(), source })?;
        self.mcap.flush().map_err(|source| LogError::Mcap { path: self.path.clone(), source })
    }

    fn finish(mut self) -> Result<LogStats, LogError> {
        let path = self.path.clone();
        self.write_gaps()?;
        self.mcap.finish().map_err(|source| LogError::Mcap { path: path.clone(), source })?;
        let io = |source| LogError::Io { path: path.clone(), source };
        let file = self.mcap.into_inner().into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        let bytes = file.metadata().map_err(io)?.len();
        Ok(LogStats { samples: self.samples, messages: self.messages, dropped: 0, bytes })
    }
}
