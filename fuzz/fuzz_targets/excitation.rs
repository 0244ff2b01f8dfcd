//! The excitation file on any text: never a panic or a hang; an accepted file round-trips
//! through TOML, its highest harmonic is below Nyquist of the 500 Hz loop, and checking it
//! against the lab arm's limits ends within its sample bound.
#![no_main]

use kraken_formats::excitation::{ExcitationFile, LOOP_RATE_HZ};
use kraken_formats::limits::check_fourier;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let Ok(file) = toml::from_str::<ExcitationFile>(text) else { return };
    if file.check().is_err() {
        return;
    }
    assert!(file.highest_frequency_hz() < LOOP_RATE_HZ / 2.0);
    let again: ExcitationFile =
        toml::from_str(&toml::to_string(&file).unwrap()).expect("its own TOML parses");
    again.check().expect("its own TOML checks");
    if let Ok(fourier) = file.fourier::<2>() {
        let _ = check_fourier(&fourier, file.duration_s, &kraken_dynamics::models::lab_2dof());
    }
});
