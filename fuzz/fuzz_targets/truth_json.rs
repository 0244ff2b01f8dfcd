//! The simulated arm's truth sidecar (`kraken-truth/1`) on any text: never a panic; an
//! accepted file passes its own check again after a JSON round trip, and as the truth of
//! a 7-joint arm it either is refused for too many links or applies to the arm's simulator
//! configuration without a panic.
#![no_main]

use kraken_dynamics::models;
use kraken_formats::truth::TruthFile;
use kraken_hal::sim::{SimConfig, Truth};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let Ok(file) = TruthFile::parse(text) else { return };
    let again = serde_json::to_string(&file).expect("an accepted file serializes");
    TruthFile::parse(&again).expect("its own JSON parses");
    let Ok(truth) = file.to_truth::<7>() else { return };
    let _: Truth<7> = truth;
    let mut cfg = SimConfig::new(models::kraken_7dof());
    let _ = truth.apply(&mut cfg);
});
