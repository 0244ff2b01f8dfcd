//! What the operator and the logs see of the 500 Hz cycle: the fixed-size
//! [`TelemetrySample`], published over iceoryx2 shared memory without blocking or
//! allocating in the loop, operator commands answered over iceoryx2, and MCAP logs in the
//! ros2 profile (CDR) that Foxglove, ROS 2 tools and `host-cli identify` read. (The files
//! the programs exchange are `kraken-formats`'.)

pub mod sample;

#[cfg(any(test, feature = "fixtures"))]
pub mod fixtures;

pub use sample::{CycleTiming, LogPlace, SAMPLE_FIELDS, SampleField, TelemetrySample, WARN_LOG_FAILED};

pub mod log;

pub mod rate;

pub use rate::{RateLimiter, Rewind};

pub mod ros2;

pub mod ipc;

pub use ipc::{
    CommandClient, CommandKind, CommandReply, CommandServer, IpcError, OperatorCommand, TelemetryPublisher,
    TelemetrySubscriber,
};
