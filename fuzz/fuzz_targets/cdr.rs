//! The CDR decoders on any bytes: never a panic; a message that decodes encodes to bytes
//! that decode to the same message (compared through a second encoding, NaN-safe); decoding
//! into a message that held another one (buffers reused) gives the fresh decoding, and says
//! whether the names changed.
#![no_main]

use kraken_telemetry::log::{CycleMsg, JointStateMsg, MAX_SEQUENCE_LEN, WrenchMsg};
use libfuzzer_sys::fuzz_target;

fn round_trip<M>(
    data: &[u8],
    from: fn(&[u8]) -> Result<M, kraken_telemetry::log::CdrError>,
    to: fn(&M, &mut Vec<u8>),
) {
    let Ok(m) = from(data) else { return };
    let mut once = Vec::new();
    to(&m, &mut once);
    let back = from(&once).expect("what the encoder writes decodes");
    let mut twice = Vec::new();
    to(&back, &mut twice);
    assert_eq!(once, twice);
}

fuzz_target!(|data: &[u8]| {
    round_trip(data, JointStateMsg::from_cdr, JointStateMsg::to_cdr);
    round_trip(data, WrenchMsg::from_cdr, WrenchMsg::to_cdr);
    round_trip(data, CycleMsg::from_cdr, CycleMsg::to_cdr);
    if let Ok(m) = JointStateMsg::from_cdr(data) {
        assert!(m.names.len() <= MAX_SEQUENCE_LEN && m.position.len() <= MAX_SEQUENCE_LEN);
        // Into a message that holds whatever the first half decodes to.
        let mut reused = JointStateMsg::from_cdr(&data[..data.len() / 2]).unwrap_or_default();
        let held = reused.names.clone();
        let changed = reused.read_cdr(data).expect("decodes fresh, so decodes into");
        assert_eq!(changed, held != m.names);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        m.to_cdr(&mut a);
        reused.to_cdr(&mut b);
        assert_eq!(a, b);
    }
});
