//! `kraken-ctl` as a library: its configuration, for the binary and for the fuzzer
//! (`fuzz/`), which feeds arbitrary TOML to [`config::Config::parse`].

pub mod config;
