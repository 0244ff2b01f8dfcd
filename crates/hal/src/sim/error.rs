//! The simulated devices' error.

use crate::error::{Error, ErrorKind};
use core::fmt;

/// Why a simulated device refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SimError {
    /// The simulated sensor dropped out.
    Dropout,
    /// The sensor counter did not advance.
    Stale,
    /// The drives are faulted.
    DriveFault,
    /// Drives commanded while disabled.
    NotEnabled,
    /// The drives' watchdog fired (no command for longer than its timeout): they disabled
    /// themselves and applied the brakes.
    WatchdogExpired,
    /// A command that is not a finite number.
    NotFinite,
    /// The simulator is borrowed elsewhere (a handle used inside another's call).
    Busy,
}

impl Error for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Dropout => ErrorKind::Disconnected,
            Self::Stale => ErrorKind::Stale,
            Self::DriveFault | Self::WatchdogExpired => ErrorKind::DeviceFault,
            Self::NotEnabled => ErrorKind::NotReady,
            Self::NotFinite => ErrorKind::OutOfRange,
            Self::Busy => ErrorKind::Busy,
        }
    }
}

impl core::error::Error for SimError {}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Dropout => "simulated sensor dropout",
            Self::Stale => "simulated sensor counter stopped",
            Self::DriveFault => "simulated drive fault",
            Self::NotEnabled => "drives are disabled",
            Self::WatchdogExpired => "drive watchdog expired: drives disabled, brakes applied",
            Self::NotFinite => "command is not a finite number",
            Self::Busy => "simulator busy",
        })
    }
}
