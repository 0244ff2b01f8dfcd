//! The tether (docs/tether.md): the Zenoh session and its credentials ([`session`]), the
//! operator commands a bridge serves and a topside client sends ([`command`]), and a
//! bridge's telemetry received topside ([`telemetry`]). It knows nothing of the
//! subcommands: `bridge` and `link` use it.

pub(crate) mod command;
pub(crate) mod session;
pub(crate) mod telemetry;

/// Now on the system clock, ns since the UNIX epoch (what rmw_zenoh stamps a sample with).
pub(crate) fn unix_time_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}
