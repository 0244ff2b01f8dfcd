//! RESULT.json on any text: never a panic (no size overflows); an accepted result has the
//! sizes its layout promises, round-trips through JSON, and applies to the lab arm when it
//! names the lab arm's joints.
#![no_main]

use std::path::Path;

use kraken_formats::identification::IdentificationResult;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let path = Path::new("RESULT.json");
    let Ok(r) = IdentificationResult::from_json(text, path) else { return };
    assert_eq!(r.layout.checked_len(), Some(r.parameters.len()));
    assert_eq!(r.joint_names.len(), r.dof);
    let back = IdentificationResult::from_json(&serde_json::to_string(&r).unwrap(), path)
        .expect("its own JSON loads");
    assert_eq!(back.parameters, r.parameters);
    let lab: kraken_dynamics::HostChain = kraken_dynamics::models::lab_2dof().resized().unwrap();
    if let Ok(chain) = r.apply_to(&lab, path) {
        assert_eq!(chain.dof(), r.dof);
    }
});
