//! Hand-written CDR (XCDR1, the encoding ROS 2 puts on the wire and rosbag2 stores): the
//! 4-byte encapsulation header, then the fields in declaration order, each primitive
//! aligned to its own size counted from the end of that header.
//!
//! Strings are a `u32` length that counts the terminating NUL, the bytes, then the NUL.
//! Sequences are a `u32` element count, then the elements; fixed arrays are the elements
//! alone. An empty sequence has no padding after its count (Fast-CDR and the Python
//! readers align per element).
//!
//! The `std_msgs/msg/Header` (a `builtin_interfaces/Time` stamp, then the frame id) that
//! every stamped message starts with is written and read here too ([`write_header`],
//! [`read_header`], [`read_stamp`]).

/// Encapsulation header of little-endian plain CDR (`CDR_LE`).
pub(crate) const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Encapsulation header of big-endian plain CDR (`CDR_BE`), accepted when reading.
const CDR_BE: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Appends one CDR message to a reusable buffer.
pub(crate) struct CdrWriter<'a> {
    buf: &'a mut Vec<u8>,
}

impl<'a> CdrWriter<'a> {
    /// Clears `buf` and writes the little-endian encapsulation header.
    pub(crate) fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&CDR_LE);
        Self { buf }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - CDR_LE.len();
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub(crate) fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool`: one byte, 0 or 1.
    pub(crate) fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A sequence or string length; saturates (a log never holds 4 G elements). Before
    /// the elements of a sequence of structs, which the caller writes.
    pub(crate) fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }

    pub(crate) fn string(&mut self, s: &str) {
        self.len(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    pub(crate) fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }

    pub(crate) fn f64_seq(&mut self, v: &[f64]) {
        self.len(v.len());
        self.f64_array(v);
    }

    pub(crate) fn string_seq<S: AsRef<str>>(&mut self, v: &[S]) {
        self.len(v.len());
        for s in v {
            self.string(s.as_ref());
        }
    }
}

/// Most elements a decoded sequence may have (joint names, positions, volts, ...).
pub const MAX_SEQUENCE_LEN: usize = 1024;
/// Longest decoded string (bytes, the NUL included): a frame id, a joint name.
pub const MAX_STRING_BYTES: usize = 4096;

/// Why a CDR message did not decode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// Fewer than 4 bytes, or an encapsulation other than plain CDR.
    #[error("not plain CDR (bad encapsulation header)")]
    BadEncapsulation,
    /// The message ended inside the named field.
    #[error("message ends inside `{0}`")]
    Eof(&'static str),
    /// A string that is not NUL-terminated UTF-8.
    #[error("`{0}` is not a NUL-terminated UTF-8 string")]
    BadString(&'static str),
    /// A sequence or string longer than the decoder's limit
    /// ([`MAX_SEQUENCE_LEN`], [`MAX_STRING_BYTES`]).
    #[error("`{field}` has length {len}, above the limit {limit}")]
    TooLong {
        /// The field.
        field: &'static str,
        /// The length the message gives.
        len: u32,
        /// The limit.
        limit: u32,
    },
}

/// Reads one CDR message field by field.
pub(crate) struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    little_endian: bool,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header.
    pub(crate) fn new(data: &'a [u8]) -> Result<Self, CdrError> {
        let (head, body) = data.split_at_checked(4).ok_or(CdrError::BadEncapsulation)?;
        let little_endian = match [head[0], head[1], head[2], head[3]] {
            CDR_LE => true,
            CDR_BE => false,
            _ => return Err(CdrError::BadEncapsulation),
        };
        Ok(Self { body, pos: 0, little_endian })
    }

    /// True when every byte has been read: a message of an older layout ends before the
    /// fields added since.
    pub(crate) fn at_end(&self) -> bool {
        self.pos >= self.body.len()
    }

    fn take<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        let pad = (N - self.pos % N) % N;
        let start = self.pos + pad;
        let bytes = self.body.get(start..start + N).ok_or(CdrError::Eof(field))?;
        self.pos = start + N;
        let mut out = [0; N];
        out.copy_from_slice(bytes);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    pub(crate) fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take::<1>(field)?[0])
    }

    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.take(field)?))
    }

    pub(crate) fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.take(field)?))
    }

    pub(crate) fn u64(&mut self, field: &'static str) -> Result<u64, CdrError> {
        Ok(u64::from_le_bytes(self.take(field)?))
    }

    pub(crate) fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.take(field)?))
    }

    /// A count of at most `limit`, checked against the bytes left so corrupt data cannot
    /// ask for a huge allocation.
    fn count(&mut self, field: &'static str, min_elem_size: usize, limit: usize) -> Result<usize, CdrError> {
        let len = self.u32(field)?;
        let n = len as usize;
        if n > limit {
            return Err(CdrError::TooLong { field, len, limit: limit as u32 });
        }
        if n.saturating_mul(min_elem_size) > self.body.len() - self.pos {
            return Err(CdrError::Eof(field));
        }
        Ok(n)
    }

    pub(crate) fn string(&mut self, field: &'static str) -> Result<String, CdrError> {
        self.str(field).map(str::to_owned)
    }

    /// A string borrowed from the message.
    pub(crate) fn str(&mut self, field: &'static str) -> Result<&'a str, CdrError> {
        let text = self.str_bytes(field)?;
        std::str::from_utf8(text).map_err(|_| CdrError::BadString(field))
    }

    /// A string's bytes (without its NUL), not yet checked to be UTF-8.
    fn str_bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let n = self.count(field, 1, MAX_STRING_BYTES)?;
        let bytes = &self.body[self.pos..self.pos + n];
        self.pos += n;
        // Some writers encode the empty string as length 0, without the NUL.
        match bytes.split_last() {
            None => Ok(&[][..]),
            Some((0, text)) => Ok(text),
            Some(_) => Err(CdrError::BadString(field)),
        }
    }

    /// A string into `out`, reusing its allocation; whether it changed. The same bytes as
    /// `out` holds are valid UTF-8 without being checked again.
    pub(crate) fn string_into(&mut self, field: &'static str, out: &mut String) -> Result<bool, CdrError> {
        let bytes = self.str_bytes(field)?;
        if out.as_bytes() == bytes {
            return Ok(false);
        }
        let s = std::str::from_utf8(bytes).map_err(|_| CdrError::BadString(field))?;
        out.clear();
        out.push_str(s);
        Ok(true)
    }

    pub(crate) fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for x in &mut out {
            *x = self.f64(field)?;
        }
        Ok(out)
    }

    pub(crate) fn f64_seq(&mut self, field: &'static str) -> Result<Vec<f64>, CdrError> {
        let mut out = Vec::new();
        self.f64_seq_into(field, &mut out)?;
        Ok(out)
    }

    /// A sequence of `float64` into `out` (cleared first), reusing its allocation.
    pub(crate) fn f64_seq_into(&mut self, field: &'static str, out: &mut Vec<f64>) -> Result<(), CdrError> {
        let n = self.count(field, 8, MAX_SEQUENCE_LEN)?;
        out.clear();
        if n == 0 {
            return Ok(());
        }
        // The elements are 8-aligned after the count; `count` checked `8 n` bytes are left
        // but not the padding before them.
        let start = self.pos + (8 - self.pos % 8) % 8;
        let bytes = self.body.get(start..start + 8 * n).ok_or(CdrError::Eof(field))?;
        let le = self.little_endian;
        out.extend(bytes.chunks_exact(8).map(|b| {
            let mut v: [u8; 8] = b.try_into().expect("8 bytes");
            if !le {
                v.reverse();
            }
            f64::from_le_bytes(v)
        }));
        self.pos = start + 8 * n;
        Ok(())
    }

    /// A sequence of strings into `out`, reusing its strings; whether any changed (in value
    /// or count).
    pub(crate) fn string_seq_into(
        &mut self,
        field: &'static str,
        out: &mut Vec<String>,
    ) -> Result<bool, CdrError> {
        let n = self.count(field, 4, MAX_SEQUENCE_LEN)?;
        let mut changed = n != out.len();
        out.truncate(n);
        for i in 0..n {
            match out.get_mut(i) {
                Some(old) => changed |= self.string_into(field, old)?,
                None => out.push(self.string(field)?),
            }
        }
        Ok(changed)
    }
}

/// Nanoseconds per second.
const NS: u64 = 1_000_000_000;

/// `builtin_interfaces/Time` of a time in ns (seconds saturate at `i32::MAX`, year 2038 of
/// a controller that never restarts).
fn split_ns(t: u64) -> (i32, u32) {
    (i32::try_from(t / NS).unwrap_or(i32::MAX), (t % NS) as u32)
}

/// Time in ns of a `builtin_interfaces/Time`; times before zero read as zero.
fn join_ns(sec: i32, nanosec: u32) -> u64 {
    u64::try_from(sec).map_or(0, |s| s * NS + u64::from(nanosec))
}

/// A `std_msgs/msg/Header`: the stamp (`builtin_interfaces/Time`), then the frame id.
pub(crate) fn write_header(w: &mut CdrWriter<'_>, stamp_ns: u64, frame_id: &str) {
    let (sec, nanosec) = split_ns(stamp_ns);
    w.i32(sec);
    w.u32(nanosec);
    w.string(frame_id);
}

/// [`write_header`] read back: the stamp (ns) and the frame id.
pub(crate) fn read_header(r: &mut CdrReader<'_>) -> Result<(u64, String), CdrError> {
    let stamp = read_stamp(r)?;
    Ok((stamp, r.string("header.frame_id")?))
}

/// A header's `builtin_interfaces/Time` stamp, in ns.
pub(crate) fn read_stamp(r: &mut CdrReader<'_>) -> Result<u64, CdrError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    Ok(join_ns(sec, nanosec))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.f64_seq(&[]);
        w.f64_seq(&[2.0]);
        assert_eq!(&buf[..4], &CDR_LE);
        // u8 at 0, f64 padded to 8, string length at 16, "ab\0" at 20..23, empty seq count
        // at 24 (no padding after it), count 1 at 28, f64 at 32.
        let body = &buf[4..];
        assert_eq!(body[0], 7);
        assert_eq!(&body[1..8], &[0; 7]);
        assert_eq!(f64::from_le_bytes(body[8..16].try_into().unwrap()), 1.5);
        assert_eq!(u32::from_le_bytes(body[16..20].try_into().unwrap()), 3);
        assert_eq!(&body[20..23], b"ab\0");
        assert_eq!(u32::from_le_bytes(body[24..28].try_into().unwrap()), 0);
        assert_eq!(u32::from_le_bytes(body[28..32].try_into().unwrap()), 1);
        assert_eq!(f64::from_le_bytes(body[32..40].try_into().unwrap()), 2.0);
        assert_eq!(body.len(), 40);

        let mut r = CdrReader::new(&buf).unwrap();
        assert_eq!(r.u8("a"), Ok(7));
        assert_eq!(r.f64("b"), Ok(1.5));
        assert_eq!(r.string("c").as_deref(), Ok("ab"));
        assert_eq!(r.f64_seq("d"), Ok(vec![]));
        assert_eq!(r.f64_seq("e"), Ok(vec![2.0]));
        assert_eq!(r.u32("f"), Err(CdrError::Eof("f")));
    }

    #[test]
    fn corrupt_counts_and_headers_are_errors() {
        assert!(CdrReader::new(&[0, 1]).is_err());
        assert!(CdrReader::new(&[0, 7, 0, 0]).is_err());
        let mut r = CdrReader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff]).unwrap();
        assert_eq!(r.f64_seq("x"), Err(CdrError::TooLong { field: "x", len: u32::MAX, limit: 1024 }));
        let mut r = CdrReader::new(&[0, 1, 0, 0, 8, 0, 0, 0]).unwrap();
        assert_eq!(r.f64_seq("x"), Err(CdrError::Eof("x")));
        let mut r = CdrReader::new(&[0, 1, 0, 0, 2, 0, 0, 0, b'a', b'b']).unwrap();
        assert_eq!(r.string("s"), Err(CdrError::BadString("s")));
    }

    #[test]
    fn lengths_above_the_limits_are_named() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.f64_seq(&[0.0; MAX_SEQUENCE_LEN + 1]);
        w.string(&"x".repeat(MAX_STRING_BYTES));
        let mut r = CdrReader::new(&buf).unwrap();
        let e = r.f64_seq("position").unwrap_err();
        assert_eq!(e, CdrError::TooLong { field: "position", len: 1025, limit: 1024 });
        assert_eq!(e.to_string(), "`position` has length 1025, above the limit 1024");
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.string(&"x".repeat(MAX_STRING_BYTES));
        let mut r = CdrReader::new(&buf).unwrap();
        assert!(matches!(r.string("frame_id"), Err(CdrError::TooLong { field: "frame_id", .. })));
        let mut buf = Vec::new();
        CdrWriter::new(&mut buf).string(&"x".repeat(MAX_STRING_BYTES - 1));
        assert_eq!(CdrReader::new(&buf).unwrap().string("s").unwrap().len(), MAX_STRING_BYTES - 1);
    }

    #[test]
    fn stamps_split_into_sec_and_nanosec() {
        assert_eq!(split_ns(1_500_000_007), (1, 500_000_007));
        assert_eq!(join_ns(1, 500_000_007), 1_500_000_007);
        assert_eq!(join_ns(-1, 5), 0);
        assert_eq!(split_ns(u64::MAX).0, i32::MAX);
    }
}
