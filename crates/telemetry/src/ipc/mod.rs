//! Telemetry and operator commands over iceoryx2 shared memory.
//!
//! ```text
//! kraken-ctl relay thread                          host-cli, recorder, tests
//!   TelemetryPublisher::publish ---- "kraken/{instance}/telemetry" ----> TelemetrySubscriber
//!   CommandServer::poll        <---- "kraken/{instance}/command"   ----- CommandClient::send
//!   CommandServer::poll (stop) <---- "kraken/{instance}/stop"      ----- CommandClient::send (stop)
//! ```
//!
//! A command crosses as a [`CommandRequest`]: the [`OperatorCommand`], the client's name
//! and its deadline on `CLOCK_MONOTONIC` (the client's timeout); a request taken after its
//! deadline is answered "expired" and never executed, so a command its client reported as
//! timed out does not happen later. `stop` has a service of its own with its own clients
//! and queues, served first, so clients that fill the command service (at most
//! [`MAX_CLIENTS`], each with two requests in flight) cannot keep a stop out.
//!
//! NOTE: any local process may connect to either service; the stop path holds out against
//! a flood of the command service, not against a process that takes all
//! [`MAX_STOP_CLIENTS`] stop clients on purpose (the signals, `kill -TERM`, stop the arm
//! too).
//!
//! The 500 Hz loop itself talks to the relay thread only, through lock-free rings
//! ([`Relay`], [`LoopLink`]), because iceoryx2 allocates (next note).
//!
//! The telemetry service overflows safely: a subscriber that does not keep up loses its
//! oldest samples and the publisher never waits for it. Every process shares one iceoryx2
//! node among all its endpoints; the node goes away with the last endpoint.
//!
//! A process killed with SIGKILL leaves its node and ports registered. Every process
//! removes dead nodes when it creates its own, and the relay thread sweeps them every
//! [`DEAD_NODE_SWEEP`] ([`RelayStats::dead_nodes_cleaned`]), so a killed monitor or
//! recorder frees its subscriber slot even when no new process starts.
//!
//! NOTE: iceoryx2 0.10 allocates one small block per published sample and two per
//! answered command (per-sample shared state inside its loan path); receiving allocates
//! nothing. See [`TelemetryPublisher::publish`]. This is why a real-time loop uses a
//! [`Relay`] instead of the publisher and server directly.
//!
//! NOTE: a slow subscriber's overwritten samples are released inside iceoryx2 0.10 without
//! any signal to the publisher, so [`TelemetryPublisher::lost`] counts only what the
//! publisher can see (failed loans and sends, corrupted connections); the subscriber counts
//! its own losses exactly from the gaps in the cycle numbers ([`TelemetrySubscriber::lost`]).

mod command;
mod names;
mod relay;
mod service;
mod telemetry;

pub use command::{
    CLIENT_NAME_CAPACITY, CommandKind, CommandReply, CommandRequest, GRIPPER_GRIP, GRIPPER_OPEN,
    GRIPPER_RELEASE, InvalidCommand, OperatorCommand, REASON_CAPACITY, monotonic_ns,
};
/// The interaction point a [`CommandKind::SetInteraction`] carries (the controller's type).
pub use kraken_control::InteractionPoint;
/// The axes a parameter change applies to (the controller's type).
pub use kraken_control::cartesian::AxisSelection;
pub use names::{
    MODE_CARTESIAN_ADMITTANCE, MODE_IMPEDANCE, MODE_JOINT_ADMITTANCE, MODE_POSITION, fault_names, mode_name,
    mode_of, parse_mode, phase_name,
};
pub use relay::{DEAD_NODE_SWEEP, LoopLink, OnVerdict, REPLY_TIMEOUT, Relay, RelayStats, SAMPLE_RING};
pub use service::{CommandClient, CommandServer, REPLY_GRACE};
pub use telemetry::{Cleanup, TelemetryPublisher, TelemetrySubscriber};

use iceoryx2::port::client::RequestSendError;
use iceoryx2::port::{ReceiveError, SendError};
use iceoryx2::prelude::*;
use std::sync::{Arc, Mutex, Once, PoisonError, Weak};
use std::time::Duration;

/// The instance name a single arm uses.
pub const DEFAULT_INSTANCE: &str = "default";

/// Longest instance name accepted.
pub const MAX_INSTANCE_LEN: usize = 64;

/// Most subscribers of one instance's telemetry (monitor, recorder, tests...).
pub const MAX_SUBSCRIBERS: usize = 8;

/// Samples a subscriber's queue holds at most (about 1 s at 500 Hz); older ones are
/// overwritten.
pub const SUBSCRIBER_BUFFER: usize = 512;

/// Most command clients connected at once.
pub const MAX_CLIENTS: usize = 8;

/// Most clients of the stop path connected at once (`host-cli stop` holds one for the
/// moment it sends).
pub const MAX_STOP_CLIENTS: usize = 8;

/// The iceoryx2 service type: thread-safe ports, so endpoints can move between threads.
pub(crate) type Ipc = iceoryx2::service::ipc_threadsafe::Service;

/// Why an iceoryx2 endpoint could not be set up or used.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The instance name is empty, too long or has characters a service name cannot hold.
    #[error(
        "invalid instance name {0:?}: use 1 to {MAX_INSTANCE_LEN} characters from A-Z, a-z, 0-9, '-', '_' and '.'"
    )]
    InvalidInstance(String),
    /// The process' iceoryx2 node could not be created.
    #[error("could not create the iceoryx2 node: {0}")]
    Node(String),
    /// The service could not be opened or created (e.g. another version of the payload type).
    #[error("could not open or create the iceoryx2 service '{service}': {detail}")]
    Service {
        /// Service name.
        service: String,
        /// What iceoryx2 said.
        detail: String,
    },
    /// A port could not be created.
    #[error("could not create the {port} of '{service}': {detail}")]
    Port {
        /// Service name.
        service: String,
        /// Which port: "publisher", "subscriber", "server" or "client".
        port: &'static str,
        /// What iceoryx2 said.
        detail: String,
    },
    /// The one publisher or server an instance allows already exists.
    #[error(
        "another process already owns the {port} of '{service}': is a kraken-ctl already running on this instance?"
    )]
    AlreadyOwned {
        /// Service name.
        service: String,
        /// "publisher" or "server".
        port: &'static str,
    },
    /// A telemetry sample could not be published (counted in [`TelemetryPublisher::lost`]).
    #[error("could not publish the telemetry sample: {0}")]
    Publish(SendError),
    /// Receiving samples, requests or replies failed.
    #[error("could not receive: {0}")]
    Receive(ReceiveError),
    /// A command could not be sent.
    #[error("could not send the command: {0}")]
    Request(RequestSendError),
    /// A reply could not be sent.
    #[error("could not send the reply: {0}")]
    Reply(SendError),
    /// A command failed the client-side check and was not sent.
    #[error("invalid command: {0}")]
    InvalidCommand(InvalidCommand),
    /// No reply within the timeout.
    #[error(
        "no reply on '{service}' within {} ms: is kraken-ctl running with instance '{instance}'?",
        timeout.as_millis()
    )]
    Timeout {
        /// Service name.
        service: String,
        /// Instance name.
        instance: String,
        /// How long the client waited.
        timeout: Duration,
    },
}

/// The telemetry service's name of `instance`.
pub fn telemetry_service_name(instance: &str) -> String {
    format!("kraken/{instance}/telemetry")
}

/// The command service's name of `instance`.
pub fn command_service_name(instance: &str) -> String {
    format!("kraken/{instance}/command")
}

/// The stop path's service name of `instance`.
pub fn stop_service_name(instance: &str) -> String {
    format!("kraken/{instance}/stop")
}

/// Check an instance name.
///
/// # Errors
/// [`IpcError::InvalidInstance`] for an empty or too long name or a character outside
/// `A-Z a-z 0-9 - _ .`.
pub fn validate_instance(instance: &str) -> Result<(), IpcError> {
    let ok = !instance.is_empty()
        && instance.len() <= MAX_INSTANCE_LEN
        && instance.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'));
    if ok { Ok(()) } else { Err(IpcError::InvalidInstance(instance.to_owned())) }
}

/// The process' node, shared by every endpoint and dropped with the last one.
pub(crate) struct SharedNode(Mutex<Node<Ipc>>);

impl core::fmt::Debug for SharedNode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("SharedNode")
    }
}

impl SharedNode {
    /// Run `f` with the node (service and port creation only, never in a hot path).
    pub(crate) fn with<R>(&self, f: impl FnOnce(&Node<Ipc>) -> R) -> R {
        let node = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        f(&node)
    }
}

static NODE: Mutex<Weak<SharedNode>> = Mutex::new(Weak::new());

/// The process' node, created on first use.
pub(crate) fn process_node() -> Result<Arc<SharedNode>, IpcError> {
    static LOG_LEVEL: Once = Once::new();
    LOG_LEVEL.call_once(|| set_log_level_from_env_or(LogLevel::Error));

    let mut slot = NODE.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(node) = slot.upgrade() {
        return Ok(node);
    }
    let name = NodeName::new("kraken").map_err(|e| IpcError::Node(format!("{e:?}")))?;
    let node = NodeBuilder::new()
        .name(&name)
        // The controller and the CLI handle their own signals.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| IpcError::Node(e.to_string()))?;
    // A crashed kraken-ctl leaves its ports registered; the instance allows one publisher
    // and one server, so clear dead nodes before taking them.
    node.try_cleanup_dead_nodes();
    let node = Arc::new(SharedNode(Mutex::new(node)));
    *slot = Arc::downgrade(&node);
    Ok(node)
}

/// An iceoryx2 service name from a string built by this module.
pub(crate) fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name)
        .map_err(|e| IpcError::Service { service: name.to_owned(), detail: format!("{e:?}") })
}
