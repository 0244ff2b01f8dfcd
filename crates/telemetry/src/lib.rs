//! What the operator and the logs see of the 500 Hz cycle: the fixed-size
//! [`TelemetrySample`], published over iceoryx2 shared memory without blocking or
//! allocating in the loop, operator commands answered over iceoryx2, and MCAP logs in the
//! ros2 profile (CDR) that Foxglove, ROS 2 tools and `host-cli identify` read; and the
//! excitation trajectory file (`excitation`) that `host-cli excite` writes and `kraken-ctl` runs.

pub mod sample;

pub use sample::{CycleTiming, TelemetrySample};

pub mod log;

pub mod ipc;

pub mod excitation;

pub use ipc::{
    CommandClient, CommandKind, CommandReply, CommandServer, IpcError, OperatorCommand, TelemetryPublisher,
    TelemetrySubscriber,
};
