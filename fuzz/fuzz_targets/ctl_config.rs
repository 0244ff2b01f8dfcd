//! kraken-ctl's TOML configuration on any text: never a panic; a configuration that is
//! accepted passes its own validation again (parse checks everything, once).
#![no_main]

use kraken_ctl::config::Config;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let Ok(cfg) = Config::parse(text) else { return };
    cfg.validate().expect("an accepted configuration validates");
    assert!(cfg.run_loop.rate_hz.is_finite() && (10.0..=4000.0).contains(&cfg.run_loop.rate_hz));
    let _ = cfg.sensor.filter_stage();
});
