//! Operator commands across the tether (docs/tether.md): `host-cli bridge` serves kraken-ctl's
//! command service as a Zenoh queryable, and every command subcommand given `--remote
//! ENDPOINT` sends through it instead of through shared memory.
//!
//! A request is a JSON object ([`RemoteRequest`]) queried on [`command_key`]; the answer is a
//! [`RemoteReply`]. Each request carries an id the client chooses once and keeps through its
//! retries: the bridge remembers the verdict of the last [`REMEMBERED`] ids and answers a
//! repeat with it instead of sending the command again, so a command retried over a lossy
//! link is applied at most once (and exactly once when any attempt's answer gets back).
//!
//! Commands need authentication: the bridge serves them only with `--users` (Zenoh's
//! user/password dictionary; every link must then log in) and `--operator` (the one user whose
//! queries reach the command key: Zenoh's access control drops the others' at the bridge).

use super::session::{Access, zenoh_config};
use crate::common::client_name;
use anyhow::{Result, anyhow, bail};
use kraken_dynamics::MAX_DOF;
use kraken_telemetry::ipc::{
    CLIENT_NAME_CAPACITY, CommandClient, CommandKind, CommandReply, OperatorCommand,
};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, VecDeque};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// The key of kraken-ctl `instance`'s commands over Zenoh.
pub(crate) fn command_key(instance: &str) -> String {
    format!("kraken/{instance}/command")
}

/// Verdicts the bridge remembers, by request id, to answer a retry without executing twice.
pub(crate) const REMEMBERED: usize = 4096;
/// The largest request the bridge reads (a full set-point is about 400 bytes).
pub(crate) const MAX_REQUEST_BYTES: usize = 4096;
/// The longest request id.
pub(crate) const MAX_ID_BYTES: usize = 128;
/// The longest time a request may give kraken-ctl to take it.
pub(crate) const MAX_TIMEOUT_MS: u64 = 60_000;

/// A command as it crosses the tether.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RemoteRequest {
    /// Unique per command, the same on each retry of it (`<client>/<start ns>/<sequence>`).
    pub(crate) id: String,
    /// Who sends (kraken-ctl reports it, with ` via zenoh`).
    pub(crate) client: String,
    /// [`OperatorCommand::kind`].
    pub(crate) kind: u32,
    /// [`OperatorCommand::mode`].
    pub(crate) mode: u32,
    /// [`OperatorCommand::values`]; trailing zeros may be left out.
    pub(crate) values: Vec<f64>,
    /// How long kraken-ctl may take to take it, from its arrival at the bridge (ms); after
    /// that it answers "expired" and does not execute it.
    pub(crate) timeout_ms: u64,
}

/// The bridge's answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct RemoteReply {
    /// The request's id (empty when the request could not be read).
    pub(crate) id: String,
    /// kraken-ctl accepted the command.
    pub(crate) accepted: bool,
    /// Why not: kraken-ctl's reason, or the bridge's.
    pub(crate) reason: String,
    /// This id was answered before: the verdict is the first one's; nothing was sent again.
    pub(crate) repeated: bool,
}

impl RemoteRequest {
    /// `cmd` from `client` under `id`.
    fn new(id: String, client: &str, cmd: &OperatorCommand, timeout: Duration) -> Self {
        let used = cmd.values.iter().rposition(|v| *v != 0.0).map_or(0, |i| i + 1);
        Self {
            id,
            client: client.to_owned(),
            kind: cmd.kind,
            mode: cmd.mode,
            values: cmd.values[..used].to_vec(),
            timeout_ms: (timeout.as_millis() as u64).clamp(1, MAX_TIMEOUT_MS),
        }
    }

    /// Read and check a request's bytes.
    fn parse(bytes: &[u8]) -> Result<Self, String> {
        if bytes.len() > MAX_REQUEST_BYTES {
            return Err(format!("request of {} bytes, above {MAX_REQUEST_BYTES}", bytes.len()));
        }
        let r: Self = serde_json::from_slice(bytes).map_err(|e| format!("malformed request: {e}"))?;
        if r.id.is_empty() || r.id.len() > MAX_ID_BYTES {
            return Err(format!("the id must have 1 to {MAX_ID_BYTES} bytes, not {}", r.id.len()));
        }
        if r.values.len() > MAX_DOF {
            return Err(format!("{} values, at most {MAX_DOF}", r.values.len()));
        }
        if !(1..=MAX_TIMEOUT_MS).contains(&r.timeout_ms) {
            return Err(format!("timeout_ms {} outside 1..={MAX_TIMEOUT_MS}", r.timeout_ms));
        }
        Ok(r)
    }

    /// The command it carries.
    fn command(&self) -> OperatorCommand {
        let mut values = [0.0; MAX_DOF];
        values[..self.values.len()].copy_from_slice(&self.values);
        OperatorCommand { kind: self.kind, mode: self.mode, values }
    }
}

/// Verdicts by request id, the oldest forgotten first.
#[derive(Debug, Default)]
struct Answered {
    order: VecDeque<String>,
    replies: HashMap<String, RemoteReply>,
}

impl Answered {
    fn get(&self, id: &str) -> Option<&RemoteReply> {
        self.replies.get(id)
    }

    fn insert(&mut self, reply: RemoteReply) {
        if self.order.len() == REMEMBERED
            && let Some(old) = self.order.pop_front()
        {
            self.replies.remove(&old);
        }
        self.order.push_back(reply.id.clone());
        self.replies.insert(reply.id.clone(), reply);
    }
}

/// kraken-ctl's two command paths, opened when first needed.
struct CommandPaths {
    instance: String,
    commands: Option<CommandClient>,
    stop: Option<CommandClient>,
}

impl CommandPaths {
    /// Send `req` to kraken-ctl; every outcome is a verdict (a timeout too: the command was
    /// not executed, or its answer was lost; either way it is not sent again).
    fn forward(&mut self, req: &RemoteRequest) -> RemoteReply {
        let cmd = req.command();
        let verdict = |accepted: bool, reason: String| RemoteReply {
            id: req.id.clone(),
            accepted,
            reason,
            repeated: false,
        };
        let path = if cmd.kind() == Some(CommandKind::Stop) { &mut self.stop } else { &mut self.commands };
        if path.is_none() {
            match CommandClient::create_for(&self.instance, &cmd) {
                Ok(c) => *path = Some(c),
                Err(e) => return verdict(false, format!("the bridge cannot reach kraken-ctl: {e}")),
            }
        }
        let client = path.as_mut().expect("opened above");
        let mut name = format!("{} via zenoh", req.client);
        let mut n = name.len().min(CLIENT_NAME_CAPACITY);
        while !name.is_char_boundary(n) {
            n -= 1;
        }
        name.truncate(n);
        client.set_name(&name);
        match client.send(&cmd, Duration::from_millis(req.timeout_ms)) {
            Ok(reply) => verdict(reply.is_accepted(), reply.reason().to_owned()),
            Err(e) => verdict(false, format!("kraken-ctl did not take it: {e}")),
        }
    }
}

/// Serve kraken-ctl `instance`'s commands on [`command_key`] until `stop` is raised; the
/// thread returns how many requests it answered and how many of them were repeats.
///
/// # Errors
/// The queryable cannot be declared.
pub(crate) fn serve_commands(
    session: &zenoh::Session,
    instance: &str,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<(u64, u64)>> {
    let key = command_key(instance);
    let queryable = session.declare_queryable(&key).wait().map_err(|e| anyhow!("cannot serve {key}: {e}"))?;
    let instance = instance.to_owned();
    Ok(std::thread::spawn(move || {
        let mut relay = CommandPaths { instance, commands: None, stop: None };
        let mut answered = Answered::default();
        let (mut served, mut repeats) = (0u64, 0u64);
        while !stop.load(Ordering::Relaxed) {
            let query = match queryable.recv_timeout(Duration::from_millis(100)) {
                Ok(Some(q)) => q,
                Ok(None) => continue,
                Err(_) => break, // the session closed
            };
            let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let reply = match RemoteRequest::parse(&bytes) {
                Err(reason) => RemoteReply { id: String::new(), accepted: false, reason, repeated: false },
                Ok(req) => match answered.get(&req.id) {
                    Some(first) => {
                        repeats += 1;
                        RemoteReply { repeated: true, ..first.clone() }
                    }
                    None => {
                        let reply = relay.forward(&req);
                        answered.insert(reply.clone());
                        reply
                    }
                },
            };
            served += 1;
            let json = serde_json::to_vec(&reply).expect("a reply serialises");
            // A reply that cannot be sent is the client's timeout; its retry gets the verdict.
            let _ = query.reply(query.key_expr().clone(), json).wait();
        }
        (served, repeats)
    }))
}

/// A topside client of a bridge's commands.
pub(crate) struct RemoteClient {
    session: zenoh::Session,
    endpoint: String,
    key: String,
    client: String,
    start_ns: u128,
    sequence: AtomicU64,
}

impl RemoteClient {
    /// Connect to the bridge at `endpoint` for kraken-ctl `instance`, logging in with
    /// `credentials` (`user:password` file) if given.
    ///
    /// # Errors
    /// The credentials cannot be read; the bridge cannot be reached or refuses the login.
    pub(crate) fn connect(endpoint: &str, credentials: Option<&Path>, instance: &str) -> Result<Self> {
        let access = Access { credentials: credentials.map(Path::to_path_buf), ..Access::default() };
        let config = zenoh_config("client", &[], &[endpoint.to_owned()], &access)?;
        let session = zenoh::open(config).wait().map_err(|e| {
            anyhow!("cannot reach the bridge at {endpoint}: {e} (is `host-cli bridge` running there, and are the --credentials those of a user of its --users?)")
        })?;
        let start_ns =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        Ok(Self {
            session,
            endpoint: endpoint.to_owned(),
            key: command_key(instance),
            client: client_name(),
            start_ns,
            sequence: AtomicU64::new(0),
        })
    }

    /// Send `cmd` and wait up to `timeout` for the verdict, asking again (with the same id,
    /// so it is not executed twice) when an answer does not come back in a third of it.
    ///
    /// # Errors
    /// The command is invalid (not sent); no answer within `timeout`.
    pub(crate) fn send(&self, cmd: &OperatorCommand, timeout: Duration) -> Result<CommandReply> {
        cmd.check().map_err(|e| anyhow!("{e}"))?;
        let seq = self.sequence.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}/{}/{seq}", self.client, self.start_ns);
        // kraken-ctl gets half the time; the other half is for the answer's way back.
        let req = RemoteRequest::new(id, &self.client, cmd, timeout / 2);
        let payload = serde_json::to_vec(&req).expect("a request serialises");
        let deadline = Instant::now() + timeout;
        const ATTEMPTS: u32 = 3;
        let mut last = String::from("no answer");
        for attempt in 0..ATTEMPTS {
            let Some(left) = deadline.checked_duration_since(Instant::now()) else { break };
            let wait = left / (ATTEMPTS - attempt);
            let replies = self
                .session
                .get(&self.key)
                .payload(payload.clone())
                .timeout(wait)
                .wait()
                .map_err(|e| anyhow!("cannot query {}: {e}", self.key))?;
            while let Ok(reply) = replies.recv() {
                match reply.result() {
                    Ok(sample) => {
                        let bytes = sample.payload().to_bytes();
                        let r: RemoteReply = serde_json::from_slice(&bytes)
                            .map_err(|e| anyhow!("the bridge's answer is not a reply: {e}"))?;
                        if r.id != req.id {
                            last = format!("the bridge answered another request: {}", r.reason);
                            continue;
                        }
                        return Ok(if r.accepted {
                            CommandReply::accepted()
                        } else {
                            CommandReply::refused(&r.reason)
                        });
                    }
                    Err(e) => {
                        last = format!("error reply: {}", String::from_utf8_lossy(&e.payload().to_bytes()))
                    }
                }
            }
        }
        bail!(
            "no verdict from the bridge at {} within {:.1} s ({last}): the bridge may not serve commands (no --operator), these --credentials may not be its operator's, or the link is down",
            self.endpoint,
            timeout.as_secs_f64()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_round_trips_and_bad_ones_are_refused_with_the_reason() {
        let cmd = OperatorCommand::set_point(&[0.1, -0.2]);
        let req = RemoteRequest::new("a/1/0".into(), "host-cli@top:1", &cmd, Duration::from_secs(1));
        assert_eq!(req.values, [0.1, -0.2]);
        let bytes = serde_json::to_vec(&req).unwrap();
        let back = RemoteRequest::parse(&bytes).unwrap();
        assert_eq!((back.command(), back.timeout_ms), (cmd, 1000));
        assert_eq!(
            RemoteRequest::new("x".into(), "c", &OperatorCommand::stop(), Duration::ZERO).timeout_ms,
            1
        );

        let with = |f: &dyn Fn(&mut serde_json::Value)| {
            let mut v = serde_json::to_value(&req).unwrap();
            f(&mut v);
            RemoteRequest::parse(v.to_string().as_bytes()).unwrap_err()
        };
        assert!(with(&|v| v["id"] = "".into()).contains("id"));
        assert!(with(&|v| v["values"] = vec![0.0; MAX_DOF + 1].into()).contains("at most"));
        assert!(with(&|v| v["timeout_ms"] = 0.into()).contains("timeout_ms"));
        assert!(with(&|v| v["extra"] = 1.into()).contains("malformed"));
        assert!(with(&|v| v["kind"] = (-1).into()).contains("malformed"));
        assert!(RemoteRequest::parse(b"{").unwrap_err().contains("malformed"));
        assert!(RemoteRequest::parse(&vec![b' '; MAX_REQUEST_BYTES + 1]).unwrap_err().contains("bytes"));
    }

    #[test]
    fn the_oldest_verdicts_are_forgotten_first() {
        let mut a = Answered::default();
        let reply = |id: usize| RemoteReply {
            id: id.to_string(),
            accepted: true,
            reason: String::new(),
            repeated: false,
        };
        for i in 0..REMEMBERED + 10 {
            a.insert(reply(i));
        }
        assert!(a.get("9").is_none() && a.get("10").is_some());
        assert_eq!(a.get(&(REMEMBERED + 9).to_string()), Some(&reply(REMEMBERED + 9)));
        assert_eq!((a.order.len(), a.replies.len()), (REMEMBERED, REMEMBERED));
    }
}
