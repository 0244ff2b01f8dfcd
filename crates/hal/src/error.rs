//! The error triple of embedded-hal: a shared [`ErrorKind`], the [`Error`] trait that maps a
//! driver's own error onto it, and [`ErrorType`] that names a device's error type.

use core::fmt;

/// What went wrong, in terms the control cycle can act on, whatever the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// Data did not change when it should have (a sample counter stopped).
    Stale,
    /// The measurement is at or past full scale.
    Saturated,
    /// The device does not answer or is not there.
    Disconnected,
    /// A command or reading outside the allowed range (or not finite).
    OutOfRange,
    /// The device reports an internal fault (watchdog, memory, checksum, drive fault).
    DeviceFault,
    /// The device is busy and gave no data this period.
    Busy,
    /// An operation did not complete in its time bound.
    Timeout,
    /// The device is not in a state that allows the request (not enabled, not started).
    NotReady,
    /// Anything else.
    Other,
}

impl core::error::Error for ErrorKind {}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Stale => "stale data",
            Self::Saturated => "saturated",
            Self::Disconnected => "disconnected",
            Self::OutOfRange => "out of range",
            Self::DeviceFault => "device fault",
            Self::Busy => "busy",
            Self::Timeout => "timeout",
            Self::NotReady => "not ready",
            Self::Other => "other error",
        })
    }
}

/// A driver error that says which [`ErrorKind`] it is.
pub trait Error: fmt::Debug + Copy {
    /// The generic kind of this error.
    fn kind(&self) -> ErrorKind;
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

/// Names the error type of a device.
pub trait ErrorType {
    /// The device's error.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}
