//! The readers' limits: inputs the fuzzer (`fuzz/`, targets `log_read`, `log_roundtrip`)
//! found, as regression tests that need no nightly.

use std::path::Path;

use kraken_telemetry::log::{LogError, LogStream, TOPIC_BASE_WRENCH, TOPIC_JOINT_STATES, read_log};

fn data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// Both readers over `path`: an error or a log, never an abort.
fn read_both(path: &Path) -> (Result<usize, LogError>, Result<usize, LogError>) {
    let whole = read_log(path).map(|l| l.joint_states.len());
    let stream = LogStream::open(path, &[TOPIC_JOINT_STATES, TOPIC_BASE_WRENCH])
        .and_then(|s| s.collect::<Result<Vec<_>, _>>().map(|v| v.len()));
    (whole, stream)
}

/// A controller log whose `kraken` metadata record had one byte changed so that a string in
/// it claimed 4.2 GB (a `u32` length near its maximum): the `mcap` crate's parser reserved that
/// much before reading it (libFuzzer: out-of-memory, malloc(4211081226)). The record is now
/// parsed only when its lengths fit. (The same input also has a record length of 1.4e19
/// further on, refused by name.)
#[test]
fn metadata_string_longer_than_its_record_is_not_allocated() {
    let (whole, stream) = read_both(&data("metadata-string-4gb.mcap"));
    match whole {
        Err(LogError::TooLarge { what: "record length", limit, .. }) => assert_eq!(limit, 1 << 20),
        other => panic!("{other:?}"),
    }
    // The stream stops where the damage starts (here before the first joint state).
    assert!(stream.is_err(), "{stream:?}");
}

/// A damaged log whose last cycle kept its joint state but lost the other four messages
/// (libFuzzer, target `log_read`, once `read_log` ended truncated files with whole
/// samples): `read_log` keeps whole samples only, so its joint states are a prefix of what
/// the streaming reader returns, which passes on every message it could read.
#[test]
fn a_truncated_log_keeps_whole_samples_a_prefix_of_the_stream() {
    let path = data("cut-inside-a-sample.mcap");
    let log = read_log(&path).unwrap();
    assert!(log.truncated, "{:?}", log.truncation);
    let n = log.cycles.len();
    for m in
        [log.joint_states.len(), log.joint_commands.len(), log.base_wrench.len(), log.external_wrench.len()]
    {
        assert_eq!(m, n);
    }
    let stream: Vec<_> =
        LogStream::open(&path, &[TOPIC_JOINT_STATES]).unwrap().collect::<Result<Vec<_>, _>>().unwrap();
    assert!(stream.len() > n, "the stream gives the partial sample's joint state too");
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut out = vec![opcode];
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
    out
}

/// Hand-made records whose inner lengths point far past their end: a metadata record's
/// name, a schema's name, a channel's topic, each `u32::MAX`; and a record length of
/// `2^61`. Refused or treated as damage, never allocated.
#[test]
fn lengths_past_the_record_are_damage_not_allocations() {
    let dir = tempfile::tempdir().unwrap();
    let huge = u32::MAX.to_le_bytes();
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("metadata", record(0x0C, &[&huge[..], b"abc"].concat())),
        ("schema", record(0x03, &[&[1, 0][..], &huge[..], b"abc"].concat())),
        ("channel", record(0x04, &[&[1, 0, 0, 0][..], &huge[..], b"abc"].concat())),
        ("record length", {
            let mut r = vec![0x03];
            r.extend_from_slice(&(1u64 << 61).to_le_bytes());
            r.extend_from_slice(&[0; 32]);
            r
        }),
    ];
    for (name, rec) in cases {
        let path = dir.path().join(format!("{name}.mcap"));
        let mut file = mcap::MAGIC.to_vec();
        file.extend_from_slice(&rec);
        file.extend_from_slice(mcap::MAGIC);
        std::fs::write(&path, &file).unwrap();
        let (whole, stream) = read_both(&path);
        assert!(whole.is_err(), "{name}: {whole:?}");
        if let Ok(n) = stream {
            assert_eq!(n, 0, "{name}");
        }
    }
}
