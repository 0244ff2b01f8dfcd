//! The sensor mounting file `host-cli identify --sensor` reads (a `[sensor]` table, what
//! `host-cli calibrate --out` writes) on any text: never a panic; an accepted mounting is
//! finite and its pose a proper rotation.
#![no_main]

use kraken_formats::identification::SensorMounting;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let Ok(m) = SensorMounting::parse_toml(text) else { return };
    assert!(m.is_finite());
    let r = m.pose().rotation;
    assert!((r.matrix().determinant() - 1.0).abs() < 1e-9, "{m:?}");
});
