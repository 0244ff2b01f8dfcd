//! The one walk through an MCAP file that both readers use, in bounded memory whatever the
//! file says: every record length is checked against [`MAX_RECORD_BYTES`] (or the file's
//! size) before anything is allocated for it, chunks are decompressed as they are read (a
//! chunk's declared uncompressed size allocates nothing), chunk CRCs are checked, and of
//! the schemas and channels only their names are kept, at most [`MAX_CHANNELS`] of each
//! with names of at most [`MAX_NAME_BYTES`].
//!
//! The `mcap` crate's own readers are not used for this: its `ChunkFlattener` (behind
//! `MessageStream`) and its `io::MessageReader` set no record length limit, so a corrupt
//! length inside a chunk made them reserve whatever it said (2.3e18 bytes, an abort).

use std::collections::HashMap;
use std::io::Read;

use mcap::McapError;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Largest record the readers accept (bytes): a schema, a channel, a message, a chunk's
/// compressed data, and each record inside a chunk. The controller's chunks are about 0.2 MB.
pub const MAX_RECORD_BYTES: u64 = 64 << 20;
/// Records of up to this size are accepted whatever the file's size (a record inside a
/// compressed chunk may be larger than the file); above it, a record larger than the file
/// is refused before it is read.
const MIN_RECORD_LIMIT: u64 = 1 << 20;
/// Most schemas, and most channels, a file may declare.
pub const MAX_CHANNELS: usize = 4096;
/// Longest topic, schema name or encoding name kept (bytes).
pub const MAX_NAME_BYTES: usize = 1024;

/// MCAP opcodes the readers parse.
pub(crate) mod op {
    /// Footer.
    pub(crate) const FOOTER: u8 = 0x02;
    /// Schema.
    pub(crate) const SCHEMA: u8 = 0x03;
    /// Channel.
    pub(crate) const CHANNEL: u8 = 0x04;
    /// Message.
    pub(crate) const MESSAGE: u8 = 0x05;
    /// Metadata.
    pub(crate) const METADATA: u8 = 0x0C;
    /// Metadata index.
    pub(crate) const METADATA_INDEX: u8 = 0x0D;
    /// Data end.
    pub(crate) const DATA_END: u8 = 0x0F;
}

/// A cursor over a record's fields that only checks lengths.
struct Fields<'a>(&'a [u8]);

impl Fields<'_> {
    fn skip(&mut self, n: usize) -> Option<()> {
        self.0 = self.0.get(n..)?;
        Some(())
    }

    fn len(&mut self) -> Option<usize> {
        let (head, rest) = self.0.split_first_chunk::<4>()?;
        self.0 = rest;
        Some(u32::from_le_bytes(*head) as usize)
    }

    /// A string or byte array: `u32` length, then that many bytes within the record.
    fn bytes(&mut self) -> Option<()> {
        let n = self.len()?;
        self.skip(n)
    }

    /// A string map: `u32` byte length, then key and value strings filling it exactly.
    fn map(&mut self) -> Option<()> {
        let n = self.len()?;
        let mut inner = Fields(self.0.get(..n)?);
        while !inner.0.is_empty() {
            inner.bytes()?;
            inner.bytes()?;
        }
        self.skip(n)
    }
}

/// Whether every length inside a record of `opcode` stays within the record, checked before
/// the `mcap` crate parses it: its parser reserves a string's stated length first (a 4 GB
/// `u32` length in a 100-byte record was a 4 GB allocation). Opcodes not listed: `true`.
pub(crate) fn lengths_fit(opcode: u8, data: &[u8]) -> bool {
    let mut f = Fields(data);
    let fits = match opcode {
        op::SCHEMA => f.skip(2).and_then(|_| f.bytes()).and_then(|_| f.bytes()).and_then(|_| f.bytes()),
        op::CHANNEL => f.skip(4).and_then(|_| f.bytes()).and_then(|_| f.bytes()).and_then(|_| f.map()),
        op::METADATA => f.bytes().and_then(|_| f.map()),
        op::METADATA_INDEX => f.skip(16).and_then(|_| f.bytes()),
        _ => Some(()),
    };
    fits.is_some()
}

/// The top-level records of `data` from `start` to `end` (opcode, body, offset), stopping
/// at the first that does not fit.
pub(crate) fn top_level(data: &[u8], start: usize, end: usize) -> impl Iterator<Item = (u8, &[u8], usize)> {
    let end = end.min(data.len());
    let mut pos = start;
    std::iter::from_fn(move || {
        let head = data.get(pos..pos.checked_add(9)?)?;
        let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
        let body_end = pos.checked_add(9)?.checked_add(len)?;
        if body_end > end {
            return None;
        }
        let out = (head[0], &data[pos + 9..body_end], pos);
        pos = body_end;
        Some(out)
    })
}

/// Why the walk stopped before the end of the file.
#[derive(Debug)]
pub(crate) enum Stop {
    /// Damaged, cut short or not MCAP: what the `mcap` crate said.
    Damaged(McapError),
    /// A limit of the reader was exceeded.
    Limit {
        /// What was too large ("record length", "channel count", ...).
        what: &'static str,
        /// The value found.
        value: u64,
        /// The limit.
        limit: u64,
    },
}

impl Stop {
    fn from_mcap(e: McapError, record_limit: u64) -> Self {
        match e {
            McapError::RecordTooLarge { len, .. } => {
                Self::Limit { what: "record length", value: len, limit: record_limit }
            }
            McapError::ChunkTooLarge(len) | McapError::ChunkBufferTooLarge(len) => {
                Self::Limit { what: "chunk record length", value: len, limit: record_limit }
            }
            e => Self::Damaged(e),
        }
    }
}

/// A channel as the walk keeps it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct ChannelInfo {
    /// Topic.
    pub(crate) topic: String,
    /// Schema name, empty without a schema.
    pub(crate) schema_name: String,
    /// Schema encoding, empty without a schema.
    pub(crate) schema_encoding: String,
    /// Message encoding.
    pub(crate) message_encoding: String,
}

/// What the walk met.
pub(crate) enum Event<'a> {
    /// A channel record (its info is in the walk's channel table).
    Channel(u16),
    /// A message on a known channel.
    Message {
        /// The channel's id.
        channel: u16,
        /// The message payload.
        data: &'a [u8],
    },
    /// Any other record.
    Other,
}

/// Walks the records of an MCAP stream, chunks opened.
pub(crate) struct Walk<R> {
    source: R,
    reader: LinearReader,
    record_limit: u64,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, ChannelInfo>,
    done: bool,
}

fn name(s: &str, what: &'static str) -> Result<String, Stop> {
    if s.len() > MAX_NAME_BYTES {
        return Err(Stop::Limit { what, value: s.len() as u64, limit: MAX_NAME_BYTES as u64 });
    }
    Ok(s.to_owned())
}

impl<R: Read> Walk<R> {
    /// A walk over `source`, a whole MCAP file (magic at both ends) of `file_len` bytes.
    pub(crate) fn new(source: R, file_len: u64) -> Self {
        let record_limit = MAX_RECORD_BYTES.min(file_len.max(MIN_RECORD_LIMIT));
        let options = LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(record_limit as usize);
        Self {
            source,
            reader: LinearReader::new_with_options(options),
            record_limit,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            done: false,
        }
    }

    /// Every channel met so far.
    pub(crate) fn channels(&self) -> impl Iterator<Item = (&u16, &ChannelInfo)> {
        self.channels.iter()
    }

    /// The next event, handed to `f` with the channel table; `None` at the end of a whole
    /// file, `Some(Err)` once where it stops early (then `None`).
    pub(crate) fn next_with<T>(
        &mut self,
        mut f: impl FnMut(&HashMap<u16, ChannelInfo>, Event<'_>) -> T,
    ) -> Option<Result<T, Stop>> {
        if self.done {
            return None;
        }
        let out = self.step(&mut f);
        if !matches!(out, Some(Ok(_))) {
            self.done = true;
        }
        out
    }

    fn step<T>(
        &mut self,
        f: &mut impl FnMut(&HashMap<u16, ChannelInfo>, Event<'_>) -> T,
    ) -> Option<Result<T, Stop>> {
        loop {
            let event = match self.reader.next_event()? {
                Err(e) => return Some(Err(Stop::from_mcap(e, self.record_limit))),
                Ok(event) => event,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(n) => {
                    let buf = self.reader.insert(n);
                    let read = loop {
                        match self.source.read(buf) {
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                            other => break other,
                        }
                    };
                    match read {
                        Ok(got) => self.reader.notify_read(got),
                        Err(e) => return Some(Err(Stop::Damaged(McapError::Io(e)))),
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            // Only the records the readers use are parsed, each checked first.
            if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                return Some(Ok(f(&self.channels, Event::Other)));
            }
            if !lengths_fit(opcode, data) {
                return Some(Err(Stop::Damaged(McapError::UnexpectedEoc)));
            }
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(e) => return Some(Err(Stop::Damaged(e))),
            };
            let event = match record {
                Record::Schema { header, .. } => {
                    if !self.schemas.contains_key(&header.id) && self.schemas.len() >= MAX_CHANNELS {
                        return Some(Err(too_many("schema count")));
                    }
                    let kept = name(&header.name, "schema name length")
                        .and_then(|n| Ok((n, name(&header.encoding, "schema encoding length")?)));
                    match kept {
                        Ok(kept) => self.schemas.insert(header.id, kept),
                        Err(e) => return Some(Err(e)),
                    };
                    Event::Other
                }
                Record::Channel(c) => {
                    if !self.channels.contains_key(&c.id) && self.channels.len() >= MAX_CHANNELS {
                        return Some(Err(too_many("channel count")));
                    }
                    let (schema_name, schema_encoding) = match (c.schema_id, self.schemas.get(&c.schema_id)) {
                        (0, _) => (String::new(), String::new()),
                        (_, Some(s)) => s.clone(),
                        (id, None) => return Some(Err(Stop::Damaged(McapError::UnknownSchema(c.topic, id)))),
                    };
                    let info = name(&c.topic, "topic length").and_then(|topic| {
                        Ok(ChannelInfo {
                            topic,
                            schema_name,
                            schema_encoding,
                            message_encoding: name(&c.message_encoding, "message encoding length")?,
                        })
                    });
                    match info {
                        Ok(info) => self.channels.insert(c.id, info),
                        Err(e) => return Some(Err(e)),
                    };
                    Event::Channel(c.id)
                }
                Record::Message { header, data } => {
                    if !self.channels.contains_key(&header.channel_id) {
                        return Some(Err(Stop::Damaged(McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        ))));
                    }
                    return Some(Ok(f(
                        &self.channels,
                        Event::Message { channel: header.channel_id, data: &data },
                    )));
                }
                _ => Event::Other,
            };
            return Some(Ok(f(&self.channels, event)));
        }
    }
}

fn too_many(what: &'static str) -> Stop {
    Stop::Limit { what, value: MAX_CHANNELS as u64 + 1, limit: MAX_CHANNELS as u64 }
}
