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

use crate::common::{Context, client_name};
use anyhow::{Context as _, Result, anyhow, bail};
use kraken_dynamics::MAX_DOF;
use kraken_telemetry::TelemetrySample;
use kraken_telemetry::ipc::{
    CLIENT_NAME_CAPACITY, CommandClient, CommandKind, CommandReply, OperatorCommand,
};
use kraken_telemetry::log::{CycleMsg, JointStateMsg, SAMPLE_TOPICS, WrenchMsg, sample_from};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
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

/// `user:password` from a file that only its owner can read.
///
/// # Errors
/// Unreadable, readable by others, or not one `user:password` line.
pub(crate) fn read_credentials(path: &Path) -> Result<(String, String)> {
    let text = read_private(path)?;
    let line = text.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or_default();
    match line.split_once(':') {
        Some((user, password)) if !user.is_empty() && !password.is_empty() => {
            Ok((user.to_owned(), password.to_owned()))
        }
        _ => bail!("{}: expected one line `user:password`", path.display()),
    }
}

/// The users of a Zenoh user/password dictionary (`user:password` per line).
///
/// # Errors
/// Unreadable, readable by others, a line without a user or a password, or no user.
pub(crate) fn dictionary_users(path: &Path) -> Result<Vec<String>> {
    let text = read_private(path)?;
    let mut users = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        match line.split_once(':') {
            Some((user, password)) if !user.is_empty() && !password.is_empty() => users.push(user.to_owned()),
            _ => bail!("{} line {}: expected `user:password`", path.display(), n + 1),
        }
    }
    if users.is_empty() {
        bail!("{}: no user", path.display());
    }
    Ok(users)
}

/// A secret file's text, refused when its group or others may read it (as ssh does).
fn read_private(path: &Path) -> Result<String> {
    use std::os::unix::fs::PermissionsExt as _;
    let meta = std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if meta.permissions().mode() & 0o077 != 0 {
        bail!(
            "{}: others may read it (mode {:o}): `chmod 600 {}`",
            path.display(),
            meta.permissions().mode() & 0o777,
            path.display()
        );
    }
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

/// Who may do what at the bridge.
#[derive(Clone, Debug, Default)]
pub(crate) struct Access {
    /// The user/password dictionary every incoming link logs in with.
    pub(crate) users: Option<PathBuf>,
    /// The one user whose commands are served.
    pub(crate) operator: Option<String>,
    /// This end's own login (`--credentials`), for links it opens.
    pub(crate) credentials: Option<PathBuf>,
}

/// A Zenoh configuration: `mode` (`peer` or `client`) listening and connecting where told,
/// no multicast scouting (a tether is a point-to-point link; peers are named), logging in
/// and checking logins as `access` says.
///
/// # Errors
/// A secret file that cannot be used; a configuration Zenoh refuses.
pub(crate) fn zenoh_config(
    mode: &str,
    listen: &[String],
    connect: &[String],
    access: &Access,
) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let json = |v: serde_json::Value| v.to_string();
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value).map_err(|e| anyhow!("zenoh configuration {key} = {value}: {e}"))
    };
    set(&mut c, "mode", json(mode.into()))?;
    set(&mut c, "listen/endpoints", json(listen.into()))?;
    set(&mut c, "connect/endpoints", json(connect.into()))?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    if let Some(path) = &access.credentials {
        let (user, password) = read_credentials(path)?;
        set(&mut c, "transport/auth/usrpwd/user", json(user.into()))?;
        set(&mut c, "transport/auth/usrpwd/password", json(password.into()))?;
    }
    if let Some(path) = &access.users {
        let users = dictionary_users(path)?;
        set(&mut c, "transport/auth/usrpwd/dictionary_file", json(path.display().to_string().into()))?;
        if let Some(operator) = &access.operator {
            if !users.contains(operator) {
                bail!("--operator {operator}: not a user of {}", path.display());
            }
            let others: Vec<&String> = users.iter().filter(|u| *u != operator).collect();
            // Everything is allowed but a query to (or a queryable on) the command keys
            // from a user other than the operator: those are dropped where they enter.
            if !others.is_empty() {
                let acl = serde_json::json!({
                    "enabled": true,
                    "default_permission": "allow",
                    "rules": [{
                        "id": "commands",
                        "messages": ["query", "declare_queryable"],
                        "flows": ["ingress"],
                        "permission": "deny",
                        "key_exprs": ["kraken/**"],
                    }],
                    "subjects": [{ "id": "not_the_operator", "usernames": others }],
                    "policies": [{ "rules": ["commands"], "subjects": ["not_the_operator"] }],
                });
                set(&mut c, "access_control", acl.to_string())?;
            }
        }
    } else if access.operator.is_some() {
        bail!("--operator needs --users: commands are served only to a user who logs in");
    }
    Ok(c)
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
struct Relay {
    instance: String,
    commands: Option<CommandClient>,
    stop: Option<CommandClient>,
}

impl Relay {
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
        let mut relay = Relay { instance, commands: None, stop: None };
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

/// Latencies in bins 1 % wide from 1 us up (about 100 s in the last bin): quantiles to 1 %
/// over any length of run, in fixed memory.
#[derive(Clone, Debug)]
pub(crate) struct LatencyHistogram {
    bins: Vec<u64>,
    count: u64,
    /// Arrived before they were sent by the sender's clock: the two clocks differ.
    pub(crate) early: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { bins: vec![0; LATENCY_BINS], count: 0, early: 0 }
    }
}

/// The width of a latency bin (a ratio).
const LATENCY_RATIO: f64 = 1.01;
/// Bins from 1 us to 1 us * 1.01^1850 (about 100 s).
const LATENCY_BINS: usize = 1851;

impl LatencyHistogram {
    /// One latency, ns (negative: sent after it arrived, by the two clocks).
    pub(crate) fn add(&mut self, ns: i64) {
        if ns < 0 {
            self.early += 1;
        }
        let us = (ns as f64 / 1e3).max(1.0);
        let bin = (us.ln() / LATENCY_RATIO.ln()).floor() as usize;
        self.bins[bin.min(LATENCY_BINS - 1)] += 1;
        self.count += 1;
    }

    /// The `q` quantile (0 to 1), ms: the middle of its bin (`None`: no latency yet).
    pub(crate) fn quantile_ms(&self, q: f64) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return Some(LATENCY_RATIO.powf(i as f64 + 0.5) / 1e3);
            }
        }
        None
    }
}

/// What one topic's messages show of the link, from their rmw_zenoh attachments.
#[derive(Clone, Debug, Default)]
pub(crate) struct TopicLink {
    /// Messages received.
    pub(crate) received: u64,
    /// Messages the publisher's sequence numbers say did not arrive.
    pub(crate) lost: u64,
    /// Messages that came again or out of order (a sequence number not above the last).
    pub(crate) reordered: u64,
    /// Messages without a readable attachment.
    pub(crate) unattached: u64,
    /// From the bridge's send to the arrival here, by the two hosts' system clocks.
    pub(crate) latency: LatencyHistogram,
    last: Option<i64>,
}

impl TopicLink {
    /// A message with `attachment` (its raw bytes, if any) arrived at `now_ns`.
    pub(crate) fn arrived(&mut self, attachment: Option<&[u8]>, now_ns: i64) {
        self.received += 1;
        let Some(a) = attachment.and_then(|a| kraken_telemetry::ros2::Attachment::decode(a).ok()) else {
            self.unattached += 1;
            return;
        };
        match self.last {
            Some(last) if a.sequence_number <= last => self.reordered += 1,
            // Saturating: the numbers come off the wire, any i64 may arrive.
            Some(last) => self.lost += a.sequence_number.saturating_sub(last).saturating_sub(1) as u64,
            None => {}
        }
        self.last = Some(self.last.map_or(a.sequence_number, |l| l.max(a.sequence_number)));
        self.latency.add(now_ns.saturating_sub(a.source_timestamp_ns));
    }

    /// One line: count, loss, latency.
    pub(crate) fn report(&self, topic: &str) -> String {
        let ms = |q: f64| self.latency.quantile_ms(q).map_or("-".to_owned(), |v| format!("{v:.2} ms"));
        let mut line = format!(
            "{topic}: {} messages, {} lost, latency median {}, p99 {}",
            self.received,
            self.lost,
            ms(0.5),
            ms(0.99)
        );
        if self.reordered > 0 {
            line += &format!(", {} out of order", self.reordered);
        }
        if self.unattached > 0 {
            line += &format!(", {} without an attachment", self.unattached);
        }
        if self.latency.early > 0 {
            line += &format!(
                " ({} arrived before they were sent: the clocks of the two hosts differ; the latency is only true with them synchronised)",
                self.latency.early
            );
        }
        line
    }
}

/// One cycle's messages as they arrive.
#[derive(Default)]
struct Partial {
    joint_states: Option<JointStateMsg>,
    joint_commands: Option<JointStateMsg>,
    base_wrench: Option<WrenchMsg>,
    external_wrench: Option<WrenchMsg>,
    cycle: Option<CycleMsg>,
}

/// How long (in controller time) a cycle's messages may stay incomplete behind the newest
/// stamp before they are given up as lost.
const REASSEMBLY_WINDOW_NS: u64 = 1_000_000_000;
/// Most cycles waiting for the rest of their messages (a flood of odd stamps cannot grow
/// the reassembly without bound); the oldest are given up first.
const MAX_PENDING: usize = 4096;

/// A bridge's telemetry, topside: the five sample topics subscribed to under their
/// rmw_zenoh keys and each cycle's messages put back together into the sample kraken-ctl
/// published ([`sample_from`], as a log's reader does), in order.
pub(crate) struct RemoteTelemetry {
    /// Open while subscribed (dropping it closes it).
    _session: zenoh::Session,
    /// Each message with the time it arrived (ns since the UNIX epoch).
    arrivals: std::sync::mpsc::Receiver<(i64, zenoh::sample::Sample)>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    keys: Vec<String>,
    pending: std::collections::BTreeMap<u64, Partial>,
    /// Cycles given up incomplete (a decimated topic, or messages lost).
    pub(crate) incomplete: u64,
    /// Messages that did not decode.
    pub(crate) undecodable: u64,
    /// Joint names the joint states carry.
    pub(crate) joint_names: Vec<String>,
    /// Per sample topic, what its messages show of the link.
    pub(crate) links: Vec<TopicLink>,
    /// Samples handed out.
    pub(crate) received: u64,
    /// Cycles missing between the samples handed out (decimated by the bridge, or lost).
    pub(crate) lost: u64,
    last_cycle: Option<u64>,
}

impl RemoteTelemetry {
    /// Subscribe to the telemetry of the bridge at `endpoint`, ROS 2 domain `domain`.
    ///
    /// # Errors
    /// The credentials cannot be read; the bridge cannot be reached or refuses the login.
    pub(crate) fn connect(endpoint: &str, credentials: Option<&Path>, domain: u32) -> Result<Self> {
        let access = Access { credentials: credentials.map(Path::to_path_buf), ..Access::default() };
        let config = zenoh_config("client", &[], &[endpoint.to_owned()], &access)?;
        let session = zenoh::open(config).wait().map_err(|e| {
            anyhow!("cannot reach the bridge at {endpoint}: {e} (is `host-cli bridge` running there, and are the --credentials those of a user of its --users?)")
        })?;
        let keys = SAMPLE_TOPICS[..5]
            .iter()
            .map(|(topic, ty)| kraken_telemetry::ros2::topic_key(domain, topic, ty))
            .collect::<Result<Vec<_>, _>>()?;
        // Deep enough for a second of every topic at 500 Hz between two drains; when full,
        // Zenoh's thread waits (as its own FIFO handler does): nothing is dropped here. Each
        // message is stamped as Zenoh hands it over, so its latency is the link's and the
        // bridge's, not this program's polling.
        let (tx, arrivals) = std::sync::mpsc::sync_channel(8192);
        let subscriber = session
            .declare_subscriber(format!("{domain}/**"))
            .callback(move |sample| {
                let _ = tx.send((crate::bridge::unix_time_ns(), sample));
            })
            .wait()
            .map_err(|e| anyhow!("cannot subscribe at {endpoint}: {e}"))?;
        Ok(Self {
            _session: session,
            arrivals,
            _subscriber: subscriber,
            keys,
            pending: std::collections::BTreeMap::new(),
            incomplete: 0,
            undecodable: 0,
            joint_names: Vec::new(),
            links: vec![TopicLink::default(); SAMPLE_TOPICS[..5].len()],
            received: 0,
            lost: 0,
            last_cycle: None,
        })
    }

    /// Hand every sample complete by now to `f`, oldest first; how many.
    pub(crate) fn receive_all(&mut self, mut f: impl FnMut(&TelemetrySample)) -> usize {
        while let Ok((arrived, sample)) = self.arrivals.try_recv() {
            let Some(topic) = self.keys.iter().position(|k| k == sample.key_expr().as_str()) else {
                continue; // the marker, or another program's topic
            };
            let attachment = sample.attachment().map(|a| a.to_bytes());
            self.links[topic].arrived(attachment.as_deref(), arrived);
            if self.file(topic, &sample.payload().to_bytes()).is_err() {
                self.undecodable += 1;
            }
        }
        let mut n = 0;
        let newest = self.pending.keys().next_back().copied().unwrap_or(0);
        loop {
            let pending = self.pending.len();
            let Some(mut entry) = self.pending.first_entry() else { break };
            let p = entry.get_mut();
            let complete =
                match (&p.joint_states, &p.joint_commands, &p.base_wrench, &p.external_wrench, &p.cycle) {
                    (Some(js), Some(jc), Some(raw), Some(ext), Some(c)) => sample_from(js, jc, raw, ext, c),
                    _ => None,
                };
            if let Some(s) = complete {
                entry.remove();
                if let Some(last) = self.last_cycle {
                    self.lost += s.cycle.saturating_sub(last + 1);
                }
                self.last_cycle = Some(s.cycle);
                self.received += 1;
                f(&s);
                n += 1;
            } else if newest.saturating_sub(*entry.key()) > REASSEMBLY_WINDOW_NS || pending > MAX_PENDING {
                entry.remove();
                self.incomplete += 1;
            } else {
                break; // the rest of its messages may still come
            }
        }
        n
    }

    /// The newest complete sample, dropping older ones (`None`: none yet).
    pub(crate) fn latest(&mut self) -> Option<TelemetrySample> {
        let mut newest = None;
        self.receive_all(|s| newest = Some(*s));
        newest
    }

    /// Put one message of topic `topic` (an index of the five) with its cycle's others.
    fn file(&mut self, topic: usize, bytes: &[u8]) -> Result<(), kraken_telemetry::log::CdrError> {
        match topic {
            0 | 1 => {
                let m = JointStateMsg::from_cdr(bytes)?;
                if topic == 0 && self.joint_names != m.names {
                    self.joint_names.clone_from(&m.names);
                }
                let p = self.pending.entry(m.stamp_ns).or_default();
                *(if topic == 0 { &mut p.joint_states } else { &mut p.joint_commands }) = Some(m);
            }
            2 | 3 => {
                let m = WrenchMsg::from_cdr(bytes)?;
                let p = self.pending.entry(m.stamp_ns).or_default();
                *(if topic == 2 { &mut p.base_wrench } else { &mut p.external_wrench }) = Some(m);
            }
            _ => {
                let m = CycleMsg::from_cdr(bytes)?;
                let p = self.pending.entry(m.stamp_ns).or_default();
                p.cycle = Some(m);
            }
        }
        Ok(())
    }

    /// Per topic, a line of what its messages show of the link.
    pub(crate) fn link_report(&self) -> Vec<String> {
        SAMPLE_TOPICS.iter().zip(&self.links).map(|((topic, _), link)| link.report(topic)).collect()
    }
}

/// Where commands go: kraken-ctl's shared memory on this host, or a bridge over Zenoh.
pub(crate) enum Commander {
    /// On the same host.
    Local(CommandClient),
    /// Across the tether.
    Remote(RemoteClient),
}

impl Commander {
    /// The way to kraken-ctl for `cmd` (a stop takes its own path on the same host).
    ///
    /// # Errors
    /// kraken-ctl's service or the bridge cannot be reached.
    pub(crate) fn for_command(ctx: &Context, cmd: &OperatorCommand) -> Result<Self> {
        Ok(match &ctx.remote {
            Some(endpoint) => {
                Self::Remote(RemoteClient::connect(endpoint, ctx.credentials.as_deref(), &ctx.instance)?)
            }
            None => Self::Local(
                CommandClient::create_for(&ctx.instance, cmd)
                    .context("cannot reach kraken-ctl")?
                    .named(&client_name()),
            ),
        })
    }

    /// Send `cmd` and wait up to `timeout` for kraken-ctl's verdict.
    ///
    /// # Errors
    /// An invalid command; no verdict in time.
    pub(crate) fn send(&mut self, cmd: &OperatorCommand, timeout: Duration) -> Result<CommandReply> {
        match self {
            Self::Local(c) => Ok(c.send(cmd, timeout)?),
            Self::Remote(c) => c.send(cmd, timeout),
        }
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
    fn latency_quantiles_are_within_a_bin_and_loss_is_counted_from_the_sequence() {
        let mut h = LatencyHistogram::default();
        for us in 1..=1000 {
            h.add(us * 1000); // 1 to 1000 us
        }
        let (median, p99) = (h.quantile_ms(0.5).unwrap(), h.quantile_ms(0.99).unwrap());
        assert!((median / 0.5 - 1.0).abs() < 0.011 && (p99 / 0.99 - 1.0).abs() < 0.011, "{median} {p99}");
        h.add(-5);
        assert_eq!((h.count, h.early), (1001, 1));
        assert_eq!(LatencyHistogram::default().quantile_ms(0.5), None);

        let mut link = TopicLink::default();
        let at = |seq: i64, sent: i64| {
            kraken_telemetry::ros2::Attachment {
                sequence_number: seq,
                source_timestamp_ns: sent,
                source_gid: [0; 16],
            }
            .encode()
        };
        for (seq, sent) in [(1, 0), (2, 0), (5, 0), (4, 0), (6, 0)] {
            link.arrived(Some(&at(seq, sent)), 2_000_000);
        }
        link.arrived(None, 0);
        link.arrived(Some(b"junk"), 0);
        // Extreme numbers off the wire count, they do not overflow.
        let mut wild = TopicLink::default();
        wild.arrived(Some(&at(i64::MIN, i64::MAX)), i64::MIN);
        wild.arrived(Some(&at(i64::MAX, i64::MIN)), i64::MAX);
        assert_eq!((wild.received, wild.lost, wild.latency.early), (2, (i64::MAX - 1) as u64, 1));
        assert_eq!((link.received, link.lost, link.reordered, link.unattached), (7, 2, 1, 2));
        assert_eq!(link.latency.quantile_ms(0.5).map(|v| (v * 10.0).round()), Some(20.0));
        let line = link.report("/joint_states");
        assert!(line.starts_with("/joint_states: 7 messages, 2 lost, latency median 1.99 ms"), "{line}");
        assert!(line.ends_with("1 out of order, 2 without an attachment"), "{line}");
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

    #[test]
    fn secrets_must_be_private_and_well_formed() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = tempfile::tempdir().unwrap();
        let file = |name: &str, text: &str, mode: u32| {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
            p
        };
        let ok = file("ok", "pilot:secret\n", 0o600);
        assert_eq!(read_credentials(&ok).unwrap(), ("pilot".into(), "secret".into()));
        let open = file("open", "pilot:secret\n", 0o644);
        assert!(read_credentials(&open).unwrap_err().to_string().contains("chmod 600"));
        assert!(read_credentials(&file("bad", "pilot\n", 0o600)).is_err());
        let dict = file("dict", "pilot:a\nviewer:b\n\n", 0o600);
        assert_eq!(dictionary_users(&dict).unwrap(), ["pilot", "viewer"]);
        assert!(
            dictionary_users(&file("d2", "pilot:a\n:b\n", 0o600)).unwrap_err().to_string().contains("line 2")
        );

        let access = |operator: Option<&str>| Access {
            users: Some(dict.clone()),
            operator: operator.map(str::to_owned),
            credentials: None,
        };
        assert!(zenoh_config("peer", &[], &[], &access(Some("pilot"))).is_ok());
        let err = zenoh_config("peer", &[], &[], &access(Some("nobody"))).unwrap_err().to_string();
        assert!(err.contains("not a user"), "{err}");
        let lone = Access { operator: Some("pilot".into()), ..Access::default() };
        assert!(zenoh_config("peer", &[], &[], &lone).unwrap_err().to_string().contains("--users"));
    }
}
