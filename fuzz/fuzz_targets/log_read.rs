//! Both log readers on any bytes: `read_log` and the streaming `LogStream` (what
//! `host-cli identify` uses) never panic or allocate without bound, and agree on the joint
//! states and wrenches of a file both accept; of a truncated one, `read_log` keeps whole
//! samples only, a prefix of what the stream gives.
#![no_main]

use kraken_telemetry::log::{LogStream, StreamMessage, TOPIC_BASE_WRENCH, TOPIC_JOINT_STATES, read_log};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("kraken-fuzz-log-{}.mcap", std::process::id()));
    std::fs::write(&path, data).unwrap();
    let whole = read_log(&path);
    if let Ok(log) = &whole {
        assert_eq!(log.truncated, log.truncation.is_some());
        let n = log.samples().len();
        assert!(n <= log.cycles.len() && n <= log.joint_states.len());
    }
    let mut states = Vec::new();
    let mut wrenches = Vec::new();
    let mut stream_ok = true;
    if let Ok(stream) = LogStream::open(&path, &[TOPIC_JOINT_STATES, TOPIC_BASE_WRENCH]) {
        for m in stream {
            match m {
                Ok(StreamMessage::JointState { msg, .. }) => states.push(msg),
                Ok(StreamMessage::Wrench { msg, .. }) => wrenches.push(msg),
                // Not asked for.
                Ok(StreamMessage::Cycle { .. }) => unreachable!("no cycle topic was asked for"),
                Err(_) => {
                    stream_ok = false;
                    break;
                }
            }
        }
    } else {
        stream_ok = false;
    }
    if let (Ok(log), true) = (&whole, stream_ok) {
        // NaN != NaN: compare the encodings.
        let bits = |v: &[kraken_telemetry::log::JointStateMsg]| -> Vec<Vec<u8>> {
            v.iter()
                .map(|m| {
                    let mut b = Vec::new();
                    m.to_cdr(&mut b);
                    b
                })
                .collect()
        };
        if log.truncated {
            assert!(states.len() >= log.joint_states.len() && wrenches.len() >= log.base_wrench.len());
            assert_eq!(bits(&states[..log.joint_states.len()]), bits(&log.joint_states));
        } else {
            assert_eq!(bits(&states), bits(&log.joint_states));
            assert_eq!(wrenches.len(), log.base_wrench.len());
        }
    }
    let _ = std::fs::remove_file(&path);
});
