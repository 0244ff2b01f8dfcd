//! Operator commands over two iceoryx2 request-response services, every command on one and
//! `stop` alone on the other: the controller serves, `host-cli` and tests are clients.

use super::{
    CommandKind, CommandReply, CommandRequest, Ipc, IpcError, MAX_CLIENTS, MAX_STOP_CLIENTS, OperatorCommand,
    SharedNode, command_service_name, monotonic_ns, process_node, service_name, stop_service_name,
    validate_instance,
};
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::request_response::PortFactory as ReqResFactory;
use iceoryx2::service::port_factory::server::ServerCreateError;
use std::sync::Arc;
use std::time::{Duration, Instant};

type Factory = ReqResFactory<Ipc, CommandRequest, (), CommandReply, ()>;

/// While no server has the request, send it again this often (kraken-ctl starting up).
const RESEND: Duration = Duration::from_millis(20);

/// How long the client sleeps between looks for the reply.
const POLL: Duration = Duration::from_micros(200);

/// How long past its deadline a client that reached a server still listens for the verdict:
/// a request taken just before the deadline is executed, and its verdict must get back.
pub const REPLY_GRACE: Duration = Duration::from_millis(500);

/// Which of an instance's two command services.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Path {
    /// Every command (`kraken/{instance}/command`).
    Commands,
    /// `stop` only, with its own clients and queue (`kraken/{instance}/stop`), so that
    /// clients flooding the other one cannot keep a stop out.
    Stop,
}

impl Path {
    fn service(self, instance: &str) -> String {
        match self {
            Self::Commands => command_service_name(instance),
            Self::Stop => stop_service_name(instance),
        }
    }

    fn max_clients(self) -> usize {
        match self {
            Self::Commands => MAX_CLIENTS,
            Self::Stop => MAX_STOP_CLIENTS,
        }
    }
}

fn open_service(node: &SharedNode, name: &str, path: Path) -> Result<Factory, IpcError> {
    let service = service_name(name)?;
    node.with(|node| {
        node.service_builder(&service)
            .request_response::<CommandRequest, CommandReply>()
            // One controller answers; two would give two verdicts.
            .max_servers(1)
            .max_clients(path.max_clients())
            .max_active_requests_per_client(2)
            .max_response_buffer_size(2)
            .max_borrowed_responses_per_pending_response(1)
            // Neither side ever waits for the other.
            .enable_safe_overflow_for_requests(true)
            .enable_safe_overflow_for_responses(true)
            // A request whose client dropped it (exited) is not executed later; one whose
            // client timed out is refused by its deadline (`CommandRequest::deadline_ns`).
            .enable_fire_and_forget_requests(false)
            .open_or_create()
            .map_err(|e| IpcError::Service { service: name.to_owned(), detail: format!("{e:?}") })
    })
}

/// The controller's end: answers every command with a verdict, never blocking.
#[derive(Debug)]
pub struct CommandServer {
    server: Server<Ipc, CommandRequest, (), CommandReply, ()>,
    path: Path,
    expired: u64,
    _service: Factory,
    _node: Arc<SharedNode>,
}

impl CommandServer {
    /// Serve the commands of `instance` (`"kraken/{instance}/command"`).
    ///
    /// # Errors
    /// [`IpcError::InvalidInstance`], [`IpcError::AlreadyOwned`] if the instance has a
    /// server, or the node, service or port could not be created.
    pub fn create(instance: &str) -> Result<Self, IpcError> {
        Self::create_on(instance, Path::Commands)
    }

    /// Serve the stop path of `instance` (`"kraken/{instance}/stop"`): `stop` only.
    ///
    /// # Errors
    /// As [`CommandServer::create`].
    pub fn create_stop(instance: &str) -> Result<Self, IpcError> {
        Self::create_on(instance, Path::Stop)
    }

    fn create_on(instance: &str, path: Path) -> Result<Self, IpcError> {
        validate_instance(instance)?;
        let name = path.service(instance);
        let node = process_node()?;
        let service = open_service(&node, &name, path)?;
        let server = service
            .server_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_responses_per_request(1)
            .create()
            .map_err(|e| match e {
                ServerCreateError::ExceedsMaxSupportedServers => {
                    IpcError::AlreadyOwned { service: name.clone(), port: "server" }
                }
                e => IpcError::Port { service: name.clone(), port: "server", detail: e.to_string() },
            })?;
        Ok(Self { server, path, expired: 0, _service: service, _node: node })
    }

    /// Non-blocking: answer every pending request with `handle`'s verdict; returns how many.
    /// A request past its deadline ([`CommandRequest::late_ns`]) is answered
    /// [`CommandReply::expired`] without `handle` seeing it; on the stop path anything but
    /// `stop` is refused the same way.
    ///
    /// NOTE: iceoryx2 0.10 allocates two small blocks per request (the `ActiveRequest`'s
    /// `Arc` loan counter and the reply sample's shared state); nothing else here allocates
    /// while the clients stay the same, and an empty poll allocates nothing.
    ///
    /// # Errors
    /// [`IpcError::Receive`] or [`IpcError::Reply`]; requests not yet answered stay queued
    /// for the next call.
    pub fn poll(
        &mut self,
        mut handle: impl FnMut(&CommandRequest) -> CommandReply,
    ) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(request) = self.server.receive().map_err(IpcError::Receive)? {
            let req = request.payload();
            let reply = if let Some(late) = req.late_ns(monotonic_ns()) {
                self.expired += 1;
                CommandReply::expired(late)
            } else if self.path == Path::Stop && req.command.kind() != Some(CommandKind::Stop) {
                CommandReply::refused(
                    "the stop path takes stop only; send other commands on the command service",
                )
            } else {
                handle(req)
            };
            request.send_copy(reply).map_err(IpcError::Reply)?;
            n += 1;
        }
        Ok(n)
    }

    /// Requests answered "expired" so far, unseen by the handler.
    pub fn expired(&self) -> u64 {
        self.expired
    }
}

/// The operator's end: sends a command and waits for the verdict.
#[derive(Debug)]
pub struct CommandClient {
    client: Client<Ipc, CommandRequest, (), CommandReply, ()>,
    instance: String,
    service_name: String,
    name: String,
    _service: Factory,
    _node: Arc<SharedNode>,
}

impl CommandClient {
    /// A client of `instance`'s commands; works before the controller runs. Its name is
    /// `<program>:<pid>` until [`CommandClient::named`] gives another.
    ///
    /// # Errors
    /// [`IpcError::InvalidInstance`], or the node, service or port could not be created
    /// (also when [`MAX_CLIENTS`] clients are connected).
    pub fn create(instance: &str) -> Result<Self, IpcError> {
        Self::create_on(instance, Path::Commands)
    }

    /// A client of `instance`'s stop path, which only takes [`OperatorCommand::stop`] and
    /// has its own [`MAX_STOP_CLIENTS`] clients and queues: a stop gets through however
    /// busy the command service is.
    ///
    /// # Errors
    /// As [`CommandClient::create`].
    pub fn create_stop(instance: &str) -> Result<Self, IpcError> {
        Self::create_on(instance, Path::Stop)
    }

    /// The client for `cmd`: the stop path for a stop, the command service otherwise.
    ///
    /// # Errors
    /// As [`CommandClient::create`].
    pub fn create_for(instance: &str, cmd: &OperatorCommand) -> Result<Self, IpcError> {
        let path = if cmd.kind() == Some(CommandKind::Stop) { Path::Stop } else { Path::Commands };
        Self::create_on(instance, path)
    }

    fn create_on(instance: &str, path: Path) -> Result<Self, IpcError> {
        validate_instance(instance)?;
        let name = path.service(instance);
        let node = process_node()?;
        let service = open_service(&node, &name, path)?;
        let client = service
            .client_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| IpcError::Port { service: name.clone(), port: "client", detail: e.to_string() })?;
        Ok(Self {
            client,
            instance: instance.to_owned(),
            service_name: name,
            name: default_client_name(),
            _service: service,
            _node: node,
        })
    }

    /// The name the controller reports as the sender (at most
    /// [`super::CLIENT_NAME_CAPACITY`] bytes are carried).
    pub fn named(mut self, name: &str) -> Self {
        self.set_name(name);
        self
    }

    /// Name the sender of the next requests (a relay sends for many clients).
    pub fn set_name(&mut self, name: &str) {
        name.clone_into(&mut self.name);
    }

    /// Check `cmd` ([`OperatorCommand::check`]), send it and wait up to `timeout` for the
    /// reply.
    ///
    /// The request carries `now + timeout` as its deadline: the controller executes it only
    /// if it takes it before then, and answers "expired" otherwise. A client whose request
    /// reached a server listens [`REPLY_GRACE`] longer for the verdict on one taken just in
    /// time, so a [`IpcError::Timeout`] means the command was not executed unless its verdict
    /// needed more than that to come back.
    ///
    /// # Errors
    /// [`IpcError::InvalidCommand`] (not sent), [`IpcError::Timeout`] if no controller
    /// answered (none running on the instance), [`IpcError::Request`] or
    /// [`IpcError::Receive`].
    pub fn send(&mut self, cmd: &OperatorCommand, timeout: Duration) -> Result<CommandReply, IpcError> {
        cmd.check().map_err(IpcError::InvalidCommand)?;
        self.send_unchecked(cmd, timeout)
    }

    /// As [`CommandClient::send`] without the client-side check, to test the controller's.
    ///
    /// # Errors
    /// As [`CommandClient::send`], but never [`IpcError::InvalidCommand`].
    pub fn send_unchecked(
        &mut self,
        cmd: &OperatorCommand,
        timeout: Duration,
    ) -> Result<CommandReply, IpcError> {
        let start = Instant::now();
        let deadline_ns =
            monotonic_ns().saturating_add(u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX));
        let request = CommandRequest::new(*cmd, deadline_ns, &self.name);
        let mut pending = self.client.send_copy(request).map_err(IpcError::Request)?;
        let mut sent_at = start;
        let mut delivered = false;
        loop {
            if let Some(reply) = pending.receive().map_err(IpcError::Receive)? {
                return Ok(*reply.payload());
            }
            let now = Instant::now();
            let connected = pending.number_of_server_connections() > 0;
            delivered |= connected;
            let wait = if delivered { timeout + REPLY_GRACE } else { timeout };
            if now.duration_since(start) >= wait {
                return Err(IpcError::Timeout {
                    service: self.service_name.clone(),
                    instance: self.instance.clone(),
                    timeout,
                });
            }
            // Delivered to nobody: the server is not up (yet). Sending again cannot
            // execute the command twice.
            if !connected && now.duration_since(sent_at) >= RESEND {
                drop(pending);
                pending = self.client.send_copy(request).map_err(IpcError::Request)?;
                sent_at = now;
            }
            std::thread::sleep(POLL.min(wait.saturating_sub(now.duration_since(start))));
        }
    }
}

/// `<program>:<pid>`: who a client is until it says otherwise.
fn default_client_name() -> String {
    let program = std::env::current_exe()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "unknown".into());
    format!("{program}:{}", std::process::id())
}
