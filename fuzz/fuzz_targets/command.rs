//! Operator commands as they cross shared memory, any bit pattern (an `OperatorCommand`,
//! `CommandRequest` and `CommandReply` are plain `#[repr(C)]` data a foreign writer fills):
//! never a panic; what `check` accepts means what it says, names and reasons are UTF-8
//! prefixes within their capacity.
#![no_main]

use arbitrary::Arbitrary;
use kraken_telemetry::ipc::{
    CLIENT_NAME_CAPACITY, CommandKind, CommandReply, CommandRequest, OperatorCommand, REASON_CAPACITY,
};
use libfuzzer_sys::fuzz_target;

#[derive(Arbitrary, Debug)]
struct Input {
    kind: u32,
    mode: u32,
    values: [u64; 12],
    deadline_ns: u64,
    now_ns: u64,
    client_len: u8,
    client: [u8; CLIENT_NAME_CAPACITY],
    accepted: u8,
    reason_len: u8,
    reason: Vec<u8>,
    text: String,
}

fuzz_target!(|input: Input| {
    let command =
        OperatorCommand { kind: input.kind, mode: input.mode, values: input.values.map(f64::from_bits) };
    let values = command.values();
    assert!(values.len() <= command.values.len());
    if command.check().is_ok() {
        let kind = command.kind().expect("a checked command has a known kind");
        assert!(values.iter().all(|v| v.is_finite()));
        match kind {
            CommandKind::SetMass => assert!(values[0] > 0.0),
            CommandKind::SetStiffness | CommandKind::SetDampingRatio => assert!(values[0] >= 0.0),
            CommandKind::SetPoint => assert!(!values.is_empty() && values.len() == input.mode as usize),
            CommandKind::Start | CommandKind::SetMode => assert!(input.mode <= 3),
            _ => {}
        }
    }
    let request = CommandRequest {
        command,
        deadline_ns: input.deadline_ns,
        client_len: input.client_len,
        client: input.client,
    };
    let client = request.client();
    assert!(client.len() <= CLIENT_NAME_CAPACITY && input.client.starts_with(client.as_bytes()));
    if let Some(late) = request.late_ns(input.now_ns) {
        assert_eq!(late, input.now_ns - input.deadline_ns);
    }
    let made = CommandRequest::new(command, input.deadline_ns, &input.text);
    assert!(input.text.starts_with(made.client()));
    let mut reason = [0u8; REASON_CAPACITY];
    let n = input.reason.len().min(REASON_CAPACITY);
    reason[..n].copy_from_slice(&input.reason[..n]);
    let reply = CommandReply { accepted: input.accepted, reason_len: input.reason_len, reason };
    assert!(reply.reason().len() <= REASON_CAPACITY && reason.starts_with(reply.reason().as_bytes()));
    let _ = reply.to_string();
    let refused = CommandReply::refused(&input.text);
    assert!(input.text.starts_with(refused.reason()) && !refused.is_accepted());
});
