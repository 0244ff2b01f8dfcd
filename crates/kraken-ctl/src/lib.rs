//! `kraken-ctl` as a library: its configuration, for the binary and for the fuzzer.
//!
//! The fuzzer (`fuzz/`) feeds arbitrary TOML to [`config::Config::parse`].

pub mod config;
