//! Structure-aware: a log built from arbitrary samples with the `mcap` crate's writer (the
//! five topics of a controller log, zstd or plain chunks of any size), then optionally
//! damaged (a bit flipped, a 64-bit length overwritten, the file cut). An intact file reads
//! back exactly, through `read_log` and `LogStream`; a damaged one never panics, hangs or
//! allocates without bound.
#![no_main]

use std::collections::BTreeMap;
use std::io::Cursor;

use arbitrary::Arbitrary;
use kraken_telemetry::log::{
    CYCLE_MSG, CYCLE_TYPE, CycleMsg, JOINT_STATE_TYPE, JointStateMsg, LogStream, MESSAGE_ENCODING, PROFILE,
    SCHEMA_ENCODING, StreamMessage, TOPIC_BASE_WRENCH, TOPIC_CYCLE, TOPIC_EXTERNAL_WRENCH,
    TOPIC_JOINT_COMMANDS, TOPIC_JOINT_STATES, WRENCH_STAMPED_TYPE, WrenchMsg, read_log,
};
use libfuzzer_sys::fuzz_target;
use mcap::records::MessageHeader;

#[derive(Arbitrary, Debug)]
struct Sample {
    step_ns: u16,
    q: [f64; 2],
    qd: [f64; 2],
    wrench: [f64; 6],
    cycle: u64,
    faults: u32,
}

#[derive(Arbitrary, Debug)]
enum Damage {
    None,
    Flip { at: u32, bit: u8 },
    Length { at: u32, value: u64 },
    Cut { at: u32 },
}

#[derive(Arbitrary, Debug)]
struct Input {
    samples: Vec<Sample>,
    chunk_bytes: u16,
    zstd: bool,
    damage: Damage,
}

fn build(input: &Input) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .profile(PROFILE)
        .compression(input.zstd.then_some(mcap::Compression::Zstd))
        .chunk_size(Some(u64::from(input.chunk_bytes) + 64))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let qos = BTreeMap::new();
    let js = w.add_schema(JOINT_STATE_TYPE, SCHEMA_ENCODING, b"").unwrap();
    let ws = w.add_schema(WRENCH_STAMPED_TYPE, SCHEMA_ENCODING, b"").unwrap();
    let cs = w.add_schema(CYCLE_TYPE, SCHEMA_ENCODING, CYCLE_MSG.as_bytes()).unwrap();
    let ch = [
        w.add_channel(js, TOPIC_JOINT_STATES, MESSAGE_ENCODING, &qos).unwrap(),
        w.add_channel(js, TOPIC_JOINT_COMMANDS, MESSAGE_ENCODING, &qos).unwrap(),
        w.add_channel(ws, TOPIC_BASE_WRENCH, MESSAGE_ENCODING, &qos).unwrap(),
        w.add_channel(ws, TOPIC_EXTERNAL_WRENCH, MESSAGE_ENCODING, &qos).unwrap(),
        w.add_channel(cs, TOPIC_CYCLE, MESSAGE_ENCODING, &qos).unwrap(),
    ];
    let mut buf = Vec::new();
    let mut t = 0u64;
    for (i, s) in input.samples.iter().enumerate() {
        t += u64::from(s.step_ns);
        let (state, command, raw, ext, cycle) = messages(s, t);
        let payloads: [&dyn Fn(&mut Vec<u8>); 5] =
            [&|b| state.to_cdr(b), &|b| command.to_cdr(b), &|b| raw.to_cdr(b), &|b| ext.to_cdr(b), &|b| {
                cycle.to_cdr(b)
            }];
        for (channel_id, payload) in ch.iter().zip(payloads) {
            payload(&mut buf);
            let header =
                MessageHeader { channel_id: *channel_id, sequence: i as u32, log_time: t, publish_time: t };
            w.write_to_known_channel(&header, &buf).unwrap();
        }
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

fn messages(s: &Sample, t: u64) -> (JointStateMsg, JointStateMsg, WrenchMsg, WrenchMsg, CycleMsg) {
    let names = vec!["joint1".to_string(), "joint2".to_string()];
    let state = JointStateMsg {
        stamp_ns: t,
        names: names.clone(),
        position: s.q.to_vec(),
        velocity: s.qd.to_vec(),
        effort: s.qd.to_vec(),
    };
    let command = JointStateMsg {
        stamp_ns: t,
        names,
        position: s.q.to_vec(),
        velocity: Vec::new(),
        effort: s.qd.to_vec(),
    };
    let w = s.wrench;
    let raw = WrenchMsg {
        stamp_ns: t,
        frame_id: "jr3".into(),
        force: [w[0], w[1], w[2]],
        torque: [w[3], w[4], w[5]],
    };
    let ext = WrenchMsg { frame_id: "base".into(), ..raw.clone() };
    let cycle = CycleMsg {
        stamp_ns: t,
        frame_id: "base".into(),
        cycle: s.cycle,
        faults: s.faults,
        volts: s.q.to_vec(),
        acceleration: s.qd.to_vec(),
        ..Default::default()
    };
    (state, command, raw, ext, cycle)
}

fn encoded<M>(v: &[M], to: fn(&M, &mut Vec<u8>)) -> Vec<Vec<u8>> {
    v.iter()
        .map(|m| {
            let mut b = Vec::new();
            to(m, &mut b);
            b
        })
        .collect()
}

fuzz_target!(|input: Input| {
    if input.samples.len() > 2000 {
        return;
    }
    let mut bytes = build(&input);
    let intact = match input.damage {
        Damage::None => true,
        Damage::Flip { at, bit } => {
            let n = bytes.len();
            bytes[at as usize % n] ^= 1 << (bit % 8);
            false
        }
        Damage::Length { at, value } => {
            let at = at as usize % bytes.len().saturating_sub(8).max(1);
            bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
            false
        }
        Damage::Cut { at } => {
            bytes.truncate(at as usize % bytes.len());
            false
        }
    };
    let path = std::env::temp_dir().join(format!("kraken-fuzz-rt-{}.mcap", std::process::id()));
    std::fs::write(&path, &bytes).unwrap();
    let log = read_log(&path);
    let stream =
        LogStream::open(&path, &[TOPIC_JOINT_STATES, TOPIC_BASE_WRENCH]).map(|s| s.collect::<Vec<_>>());
    let _ = std::fs::remove_file(&path);
    if !intact {
        return;
    }
    let log = log.expect("an intact log reads");
    assert!(!log.truncated, "{:?}", log.truncation);
    let mut t = 0u64;
    let mut want_states = Vec::new();
    let mut want_raw = Vec::new();
    let mut want_cycles = Vec::new();
    for s in &input.samples {
        t += u64::from(s.step_ns);
        let (state, _, raw, _, cycle) = messages(s, t);
        want_states.push(state);
        want_raw.push(raw);
        want_cycles.push(cycle);
    }
    assert_eq!(
        encoded(&log.joint_states, JointStateMsg::to_cdr),
        encoded(&want_states, JointStateMsg::to_cdr)
    );
    assert_eq!(encoded(&log.base_wrench, WrenchMsg::to_cdr), encoded(&want_raw, WrenchMsg::to_cdr));
    assert_eq!(encoded(&log.cycles, CycleMsg::to_cdr), encoded(&want_cycles, CycleMsg::to_cdr));
    assert_eq!(log.samples().len(), input.samples.len());
    let stream = stream.expect("an intact log opens");
    let (mut states, mut raw) = (Vec::new(), Vec::new());
    for m in stream {
        match m.expect("an intact log streams") {
            StreamMessage::JointState { msg, .. } => states.push(msg),
            StreamMessage::Wrench { msg, .. } => raw.push(msg),
            StreamMessage::Cycle { .. } => unreachable!("no cycle topic was asked for"),
        }
    }
    assert_eq!(encoded(&states, JointStateMsg::to_cdr), encoded(&want_states, JointStateMsg::to_cdr));
    assert_eq!(encoded(&raw, WrenchMsg::to_cdr), encoded(&want_raw, WrenchMsg::to_cdr));
});
