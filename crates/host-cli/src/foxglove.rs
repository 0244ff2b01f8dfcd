//! `host-cli foxglove`: a Foxglove WebSocket server (`foxglove.sdk.v1`) that relays the
//! live telemetry of a running kraken-ctl, so the topside operator plots it in Foxglove over
//! the tether (*Open connection* -> *Foxglove WebSocket* -> the printed `ws://` URL).
//!
//! ```text
//! kraken-ctl --iceoryx2--> host-cli foxglove --WebSocket (JSON)--> Foxglove app(s)
//! ```
//!
//! # Channels
//!
//! The topics, their message fields and their frames are those of the MCAP log
//! (docs/telemetry-format.md), so one Foxglove layout serves the live view and a recorded
//! log: `/joint_states.position[0]`, `/base_wrench.wrench.force.z`,
//! `/kraken/cycle.compute_ns` plot the same either way.
//!
//! | topic | schema name | content |
//! |---|---|---|
//! | `/joint_states` | `sensor_msgs/msg/JointState` | `name`, `position` = q, `velocity` = qd, `effort` = commanded torque |
//! | `/joint_commands` | `sensor_msgs/msg/JointState` | `name`, `position` = q_cmd, `velocity` empty, `effort` = commanded torque |
//! | `/base_wrench` | `geometry_msgs/msg/WrenchStamped` | raw sensor reading, `frame_id` = sensor frame |
//! | `/external_wrench` | `geometry_msgs/msg/WrenchStamped` | estimated external wrench, `frame_id` = base frame |
//! | `/kraken/cycle` | `kraken_msgs/msg/Cycle` | the log's cycle fields plus `phase_name`, `mode_name`, `fault_names` |
//! | `/kraken/contact` | `visualization_msgs/msg/Marker` | the located contact as the log draws it: an ADD arrow `[point - 0.01 m/N * force, point]`, frame base; a DELETE when none is located |
//!
//! Messages are JSON (`encoding: json`) described by a JSON Schema (`schemaEncoding:
//! jsonschema`): Foxglove's well-known schemas have no wrench and would give joint states
//! another shape than the log's, while JSON keeps the log's field names and adds the
//! readable names of phase, mode and faults. JSON has no NaN or infinity: a non-finite
//! value arrives as `null` (the `not finite` fault names it). The 3D panel draws
//! `/kraken/contact` by its schema name, from JSON as from the log's CDR; a contact with a
//! non-finite point or force is not drawn.
//!
//! Each message's log time and `header.stamp` are the sample's `time_ns` (the controller's
//! monotonic clock since it started, as in the log), so Foxglove shows the time near
//! 1970-01-01 plus the controller's uptime.
//!
//! # Rate
//!
//! `--rate HZ` (default 100) relays at most about `HZ` samples per second of controller
//! time: the first sample at or after each tick of a `1/HZ` grid, not an average (a spike
//! shows at its true height or not at all). `--rate 0` relays every sample (500 Hz). A
//! sample is about 2 kB of JSON for 2 joints (2.8 kB for 7; the contact marker is 0.4 to
//! 0.6 kB of it): 0.2 MB/s per connected app at 100 Hz, 1 MB/s at 500 Hz. Channels nobody
//! subscribes to are not encoded.
//!
//! # Lifetime
//!
//! No telemetry within `--timeout`: an error, exit 1, before any port is opened. When
//! kraken-ctl stops publishing while the server runs, the relay says so, keeps the server
//! and the connected apps, and goes on relaying when a kraken-ctl publishes again on the
//! instance. Ctrl-C or SIGTERM stops the server and exits 0.

use crate::common::{BASE_FRAME, Context, SENSOR_FRAME};
use ::foxglove::{PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use anyhow::{Context as _, Result, bail};
use kraken_telemetry::ipc::{fault_names, mode_name, phase_name};
use kraken_telemetry::log::{
    CYCLE_TYPE, CycleView, FrameTransform, JOINT_STATE_TYPE, MARKER_ARRAY_TYPE, MARKER_TYPE, MarkerFrame,
    RobotDescription, STRING_TYPE, TF_MESSAGE_TYPE, TOPIC_BASE_WRENCH, TOPIC_CONTACT, TOPIC_CYCLE,
    TOPIC_EXTERNAL_WRENCH, TOPIC_JOINT_COMMANDS, TOPIC_JOINT_STATES, TOPIC_MARKERS, TOPIC_ROBOT_DESCRIPTION,
    TOPIC_TF, TOPIC_TF_STATIC, ViewMarker, WRENCH_STAMPED_TYPE,
};
use kraken_telemetry::{RateLimiter, TelemetrySample};
use serde::Serialize;
use serde_json::json;
use std::io::{IsTerminal as _, Write};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// `foxglove` options.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Address to listen on (0.0.0.0: every interface, e.g. the tether's).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// TCP port to listen on (0: any free port; the URL printed names it).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Samples relayed per second of controller time, 0.1 to 10000; 0 relays every sample.
    #[arg(long, default_value_t = 100.0, value_parser = parse_rate)]
    rate: f64,
    /// Joint names, comma separated (default: the model's, else joint1, joint2, ...).
    #[arg(long, value_delimiter = ',')]
    joints: Vec<String>,
    #[command(flatten)]
    robot: crate::common::RobotArgs,
}

fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(hz) if hz == 0.0 || (0.1..=10_000.0).contains(&hz) => Ok(hz),
        _ => Err(format!("{s} is not a rate in 0.1..=10000 Hz (or 0 for every sample)")),
    }
}

/// Serve until Ctrl-C / SIGTERM.
pub(crate) fn run(ctx: &Context, args: &Args) -> Result<ExitCode> {
    let stop = crate::common::stop_on_signals()?;
    // A model that does not load is refused before anything waits for telemetry.
    let robot = args.robot.description()?;
    let mut sub = crate::link::Telemetry::open(ctx, kraken_telemetry::ipc::SUBSCRIBER_BUFFER)?;
    let Some(first) = crate::link::first_sample(ctx, &mut sub, Some(&stop))? else {
        return Ok(ExitCode::SUCCESS);
    };
    if !args.joints.is_empty() && args.joints.len() != first.joints() {
        bail!("--joints: {} names for a {}-joint arm", args.joints.len(), first.joints());
    }
    args.robot.check(robot.as_ref(), first.joints(), &format!("kraken-ctl '{}'", ctx.instance))?;
    let names = crate::common::joint_names(&args.joints, &[], robot.as_ref());
    let runtime = server_runtime()?;
    let fox = ::foxglove::Context::new();
    let (relay, latched) = Channels::new(&fox, names, robot)?;
    let server = start_server(&runtime, ctx, args, &fox, latched)?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "relaying kraken-ctl '{}' to Foxglove at {} ({})",
        ctx.instance,
        url(&args.host, server.port()),
        if args.rate > 0.0 { format!("up to {} samples/s", args.rate) } else { "every sample".to_owned() }
    )?;
    out.flush()?;

    let mut forward = Forwarder { decimate: Decimator::new(args.rate), relay, relayed: 0 };
    forward.offer(&first);
    let mut liveness = Liveness::new(ctx.timeout);
    let mut status_line = StatusLine::new(out.is_terminal());
    while !stop.load(Ordering::Relaxed) {
        let n = sub.receive_all(|s| forward.offer(s))?;
        let now = Instant::now();
        liveness.note(n, now, &ctx.instance, status_line.nl);
        if status_line.due(now) {
            status_line.print(&mut out, &status(forward.relayed, sub.lost(), server.client_count()))?;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let clients = server.client_count();
    server.stop().wait_blocking();
    runtime.shutdown_timeout(Duration::from_secs(1));
    writeln!(out, "{}{}; server stopped", status_line.nl, status(forward.relayed, sub.lost(), clients))?;
    Ok(ExitCode::SUCCESS)
}

/// The server's own runtime: one worker is plenty for a few viewers, and the relay's
/// thread stays free.
///
/// # Errors
/// The runtime cannot start.
fn server_runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("foxglove")
        .enable_all()
        .build()
        .context("cannot start the server's runtime")
}

/// The WebSocket server on `--host`/`--port` for the channels of `fox`, on `runtime`.
///
/// # Errors
/// The address cannot be served, naming the URL.
fn start_server(
    runtime: &tokio::runtime::Runtime,
    ctx: &Context,
    args: &Args,
    fox: &Arc<::foxglove::Context>,
    latched: Option<Arc<Latched>>,
) -> Result<WebSocketServerHandle> {
    let mut server = WebSocketServer::new()
        .name(format!("kraken-ctl '{}' (host-cli foxglove)", ctx.instance))
        .bind(args.host.as_str(), args.port)
        .context(fox);
    if let Some(latched) = latched {
        server = server.listener(latched);
    }
    runtime
        .block_on(server.start())
        .with_context(|| format!("cannot serve on {}", url(&args.host, args.port)))
}

/// The samples the [`Decimator`] takes, relayed and counted.
struct Forwarder {
    decimate: Decimator,
    relay: Channels,
    relayed: u64,
}

impl Forwarder {
    /// Relay `s` if its time is due.
    fn offer(&mut self, s: &TelemetrySample) {
        if self.decimate.take(s.time_ns) {
            self.relay.send(s);
            self.relayed += 1;
        }
    }
}

/// Whether kraken-ctl is publishing: it has stopped after a quiet spell of the timeout (at
/// least 0.2 s), and is back with its next sample; each change said once on stderr.
struct Liveness {
    quiet_after: Duration,
    last_sample: Instant,
    publishing: bool,
}

impl Liveness {
    fn new(timeout: Duration) -> Self {
        Self {
            quiet_after: timeout.max(Duration::from_millis(200)),
            last_sample: Instant::now(),
            publishing: true,
        }
    }

    /// `n` samples arrived at `now` from `instance`; `nl` ends a status line drawn in place.
    fn note(&mut self, n: usize, now: Instant, instance: &str, nl: &str) {
        if n > 0 {
            self.last_sample = now;
            if !self.publishing {
                self.publishing = true;
                eprintln!("{nl}host-cli: kraken-ctl '{instance}' is publishing again; relaying");
            }
        } else if self.publishing && now.duration_since(self.last_sample) > self.quiet_after {
            self.publishing = false;
            eprintln!(
                "{nl}host-cli: kraken-ctl '{instance}' stopped publishing; the server stays up and waits for it"
            );
        }
    }
}

/// The periodic status on stdout: on a terminal one line redrawn in place every 0.5 s,
/// else a line every 10 s.
struct StatusLine {
    terminal: bool,
    /// Ends the line drawn in place before other output (empty off a terminal).
    nl: &'static str,
    every: Duration,
    next: Instant,
}

impl StatusLine {
    fn new(terminal: bool) -> Self {
        let every = if terminal { Duration::from_millis(500) } else { Duration::from_secs(10) };
        Self { terminal, nl: if terminal { "\n" } else { "" }, every, next: Instant::now() + every }
    }

    /// Whether a status is due at `now` (then the next one is due a period later).
    fn due(&mut self, now: Instant) -> bool {
        if now < self.next {
            return false;
        }
        self.next = now + self.every;
        true
    }

    /// Write `line` and flush.
    ///
    /// # Errors
    /// Stdout cannot be written (a closed pipe).
    fn print(&self, out: &mut impl Write, line: &str) -> std::io::Result<()> {
        if self.terminal {
            write!(out, "\r{line}   ")?;
        } else {
            writeln!(out, "{line}")?;
        }
        out.flush()
    }
}

fn status(relayed: u64, lost: u64, clients: usize) -> String {
    format!("relayed {relayed} samples, lost {lost}, {clients} Foxglove client(s)")
}

/// The WebSocket URL of `host:port` (IPv6 addresses in brackets).
fn url(host: &str, port: u16) -> String {
    if host.contains(':') && !host.starts_with('[') {
        format!("ws://[{host}]:{port}")
    } else {
        format!("ws://{host}:{port}")
    }
}

/// Picks the first sample at or after each tick of a grid of `1/rate` of sample time (the
/// [`RateLimiter`]'s rule, as `/tf`'s); every sample at rate 0.
#[derive(Debug)]
struct Decimator(RateLimiter);

impl Decimator {
    fn new(rate_hz: f64) -> Self {
        Self(RateLimiter::new(if rate_hz > 0.0 { (1e9 / rate_hz).round() as u64 } else { 0 }))
    }

    /// Whether to relay the sample of time `t_ns`.
    fn take(&mut self, t_ns: u64) -> bool {
        self.0.due(t_ns)
    }
}

/// `builtin_interfaces/Time`.
#[derive(Debug, Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

/// `std_msgs/Header`.
#[derive(Debug, Serialize)]
struct Header<'a> {
    stamp: Time,
    frame_id: &'a str,
}

impl<'a> Header<'a> {
    fn new(t_ns: u64, frame_id: &'a str) -> Self {
        const NS: u64 = 1_000_000_000;
        // Seconds saturate in 2038 of controller uptime, as in the log.
        Self {
            stamp: Time { sec: i32::try_from(t_ns / NS).unwrap_or(i32::MAX), nanosec: (t_ns % NS) as u32 },
            frame_id,
        }
    }
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Serialize)]
struct JointState<'a> {
    header: Header<'a>,
    name: &'a [String],
    position: &'a [f64],
    velocity: &'a [f64],
    effort: &'a [f64],
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

/// `geometry_msgs/Wrench`.
#[derive(Debug, Serialize)]
struct Wrench {
    force: Vector3,
    torque: Vector3,
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Debug, Serialize)]
struct WrenchStamped<'a> {
    header: Header<'a>,
    wrench: Wrench,
}

impl<'a> WrenchStamped<'a> {
    fn new(t_ns: u64, frame_id: &'a str, w: &[f64; 6]) -> Self {
        Self {
            header: Header::new(t_ns, frame_id),
            wrench: Wrench {
                force: Vector3 { x: w[0], y: w[1], z: w[2] },
                torque: Vector3 { x: w[3], y: w[4], z: w[5] },
            },
        }
    }
}

/// The log's `kraken_msgs/msg/Cycle` plus the names of phase, mode and faults.
#[derive(Debug, Serialize)]
struct Cycle<'a> {
    header: Header<'a>,
    cycle: u64,
    phase: u8,
    phase_name: &'static str,
    mode: u8,
    mode_name: &'static str,
    stop: u8,
    faults: u32,
    fault_names: Vec<&'static str>,
    sensor_counter: u32,
    soft_limited: u32,
    warnings: u32,
    wake_late_ns: u32,
    compute_ns: u32,
    period_ns: u32,
    overruns: u32,
    spin_ns: u32,
    unexplained: f64,
    tool_force: [f64; 3],
    volts: &'a [f64],
    acceleration: &'a [f64],
    contact_state: u32,
    contact_link: i32,
    contact_point: [f64; 3],
    contact_force: [f64; 3],
    manipulability: f64,
    gripper_width: f64,
    gripper_force: f64,
    gripper_state: u8,
    base_gravity: [f64; 3],
    base_angular_velocity: [f64; 3],
    base_angular_acceleration: [f64; 3],
    base_linear_acceleration: [f64; 3],
    water_velocity: [f64; 3],
    equilibrium: [f64; 3],
    applied_force: [f64; 3],
}

impl<'a> Cycle<'a> {
    /// The cycle message of `s`, built from the log's view of it ([`CycleView::of_sample`],
    /// the one exhaustive look at the sample): a new field of the view does not compile
    /// until it has a place here.
    fn new(s: &'a TelemetrySample) -> Self {
        let CycleView {
            stamp_ns,
            frame_id,
            cycle,
            phase,
            mode,
            stop,
            faults,
            sensor_counter,
            soft_limited,
            warnings,
            wake_late_ns,
            compute_ns,
            period_ns,
            overruns,
            spin_ns,
            unexplained,
            tool_force,
            volts,
            acceleration,
            contact_state,
            contact_link,
            contact_point,
            contact_force,
            manipulability,
            gripper_width,
            gripper_force,
            gripper_state,
            base_gravity,
            base_angular_velocity,
            base_angular_acceleration,
            base_linear_acceleration,
            water_velocity,
            equilibrium,
            applied_force,
        } = CycleView::of_sample(s, BASE_FRAME);
        Self {
            header: Header::new(stamp_ns, frame_id),
            cycle,
            phase,
            phase_name: phase_name(phase),
            mode,
            mode_name: mode_name(u32::from(mode)).unwrap_or("none"),
            stop,
            faults,
            fault_names: fault_names(faults).collect(),
            sensor_counter,
            soft_limited,
            warnings,
            wake_late_ns,
            compute_ns,
            period_ns,
            overruns,
            spin_ns,
            unexplained,
            tool_force,
            volts,
            acceleration,
            contact_state,
            contact_link,
            contact_point,
            contact_force,
            manipulability,
            gripper_width,
            gripper_force,
            gripper_state,
            base_gravity,
            base_angular_velocity,
            base_angular_acceleration,
            base_linear_acceleration,
            water_velocity,
            equilibrium,
            applied_force,
        }
    }
}

/// `geometry_msgs/Point`.
#[derive(Debug, Serialize)]
struct Point {
    x: f64,
    y: f64,
    z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Serialize)]
struct Pose {
    position: Point,
    orientation: Quaternion,
}

/// `std_msgs/ColorRGBA`.
#[derive(Debug, Serialize)]
struct ColorRgba {
    r: f32,
    g: f32,
    b: f32,
    a: f32,
}

/// `builtin_interfaces/Duration`.
#[derive(Debug, Serialize)]
struct RosDuration {
    sec: i32,
    nanosec: u32,
}

/// `visualization_msgs/msg/Marker` (ROS 2 Humble's fields), the log's `/kraken/contact`.
#[derive(Debug, Serialize)]
struct Marker<'a> {
    header: Header<'a>,
    ns: &'static str,
    id: i32,
    #[serde(rename = "type")]
    kind: i32,
    action: i32,
    pose: Pose,
    scale: Vector3,
    color: ColorRgba,
    lifetime: RosDuration,
    frame_locked: bool,
    points: Vec<Point>,
    colors: &'static [ColorRgba],
    text: &'static str,
    mesh_resource: &'static str,
    mesh_use_embedded_materials: bool,
}

/// `visualization_msgs/msg/MarkerArray`, `/kraken/markers`.
#[derive(Debug, Serialize)]
struct MarkerArray<'a> {
    markers: &'a [Marker<'a>],
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Serialize)]
struct Transform {
    translation: Vector3,
    rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Serialize)]
struct TransformStamped<'a> {
    header: Header<'a>,
    child_frame_id: &'a str,
    transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`, `/tf` and `/tf_static`.
#[derive(Debug, Serialize)]
struct TfMessage<'a> {
    transforms: Vec<TransformStamped<'a>>,
}

impl<'a> TfMessage<'a> {
    fn new(t_ns: u64, transforms: impl Iterator<Item = FrameTransform<'a>>) -> Self {
        let transforms = transforms
            .map(|f| {
                let ([x, y, z], [qx, qy, qz, qw]) = (f.translation, f.rotation);
                TransformStamped {
                    header: Header::new(t_ns, f.parent),
                    child_frame_id: f.child,
                    transform: Transform {
                        translation: Vector3 { x, y, z },
                        rotation: Quaternion { x: qx, y: qy, z: qz, w: qw },
                    },
                }
            })
            .collect();
        Self { transforms }
    }
}

impl<'a> Marker<'a> {
    /// A marker of `/kraken/markers` as the log writes it ([`RobotDescription::markers`]).
    fn view(t_ns: u64, base: &'a str, sensor: &'a str, m: &ViewMarker) -> Self {
        let frame = match m.frame {
            MarkerFrame::Base => base,
            MarkerFrame::Sensor => sensor,
        };
        let [px, py, pz, qx, qy, qz, qw] = m.pose;
        let [r, g, b, a] = m.color;
        Self {
            header: Header::new(t_ns, frame),
            ns: m.ns,
            id: m.id,
            kind: m.kind,
            action: m.action,
            pose: Pose {
                position: Point { x: px, y: py, z: pz },
                orientation: Quaternion { x: qx, y: qy, z: qz, w: qw },
            },
            scale: Vector3 { x: m.scale[0], y: m.scale[1], z: m.scale[2] },
            color: ColorRgba { r, g, b, a },
            lifetime: RosDuration { sec: 0, nanosec: 0 },
            frame_locked: false,
            points: m.points().iter().map(|&[x, y, z]| Point { x, y, z }).collect(),
            colors: &[],
            text: "",
            mesh_resource: "",
            mesh_use_embedded_materials: false,
        }
    }
}

impl Marker<'_> {
    /// The contact marker of `s`, as the log writes it ([`ViewMarker::contact`]).
    fn contact(s: &TelemetrySample) -> Self {
        Marker::view(s.time_ns, BASE_FRAME, SENSOR_FRAME, &ViewMarker::contact(s))
    }
}

/// The six channels, the robot's with `--model`, and what the messages need besides the
/// sample.
struct Channels {
    joint_states: Arc<RawChannel>,
    joint_commands: Arc<RawChannel>,
    base_wrench: Arc<RawChannel>,
    external_wrench: Arc<RawChannel>,
    cycle: Arc<RawChannel>,
    contact: Arc<RawChannel>,
    robot: Option<RobotChannels>,
    /// Names given with `--joints` or the model's (empty: `joint1`...).
    given_names: Vec<String>,
    names: Vec<String>,
    buf: Vec<u8>,
}

/// `/tf` and `/kraken/markers` of the model, at the tf rate; the latched messages' newest
/// stamp.
struct RobotChannels {
    robot: RobotDescription,
    tf: Arc<RawChannel>,
    markers: Arc<RawChannel>,
    clock: RateLimiter,
    latched: Arc<Latched>,
}

/// `/robot_description` and `/tf_static`: sent to each client as it subscribes (a ROS
/// latched topic: a viewer that connects mid-run gets the model at once), stamped with the
/// newest relayed sample's time.
struct Latched {
    description: Arc<RawChannel>,
    tf_static: Arc<RawChannel>,
    description_json: Vec<u8>,
    robot: RobotDescription,
    newest_ns: std::sync::atomic::AtomicU64,
}

impl Latched {
    /// The latched message of `channel` to `sink` (all subscribers for `None`).
    fn send(&self, channel: &RawChannel, sink: Option<::foxglove::SinkId>) {
        let t = self.newest_ns.load(Ordering::Relaxed);
        let meta = PartialMetadata { log_time: Some(t) };
        if channel.id() == self.description.id() {
            self.description.log_with_meta_to_sink(&self.description_json, meta, sink);
        } else if channel.id() == self.tf_static.id() {
            let msg = TfMessage::new(t, self.robot.static_transforms());
            if let Ok(json) = serde_json::to_vec(&msg) {
                self.tf_static.log_with_meta_to_sink(&json, meta, sink);
            }
        }
    }
}

impl ::foxglove::websocket::ServerListener for Latched {
    fn on_subscribe(
        &self,
        client: ::foxglove::websocket::Client,
        channel: ::foxglove::websocket::ChannelView<'_>,
    ) {
        for latched in [&self.description, &self.tf_static] {
            if latched.id() == channel.id() {
                self.send(latched, client.sink_id());
            }
        }
    }
}

impl Channels {
    fn new(
        fox: &Arc<::foxglove::Context>,
        given_names: Vec<String>,
        robot: Option<RobotDescription>,
    ) -> Result<(Self, Option<Arc<Latched>>)> {
        let channel =
            |topic: &str, schema_name: &str, schema: serde_json::Value| -> Result<Arc<RawChannel>> {
                let schema = Schema::new(schema_name, "jsonschema", serde_json::to_vec(&schema)?);
                fox.channel_builder(topic)
                    .message_encoding("json")
                    .schema(schema)
                    .build_raw()
                    .with_context(|| format!("cannot create the channel {topic}"))
            };
        let robot = match robot {
            Some(robot) => {
                let description_json = serde_json::to_vec(&json!({ "data": robot.urdf() }))?;
                let latched = Arc::new(Latched {
                    description: channel(TOPIC_ROBOT_DESCRIPTION, STRING_TYPE, string_schema())?,
                    tf_static: channel(TOPIC_TF_STATIC, TF_MESSAGE_TYPE, tf_schema())?,
                    description_json,
                    robot: robot.clone(),
                    newest_ns: std::sync::atomic::AtomicU64::new(0),
                });
                Some(RobotChannels {
                    tf: channel(TOPIC_TF, TF_MESSAGE_TYPE, tf_schema())?,
                    markers: channel(TOPIC_MARKERS, MARKER_ARRAY_TYPE, marker_array_schema())?,
                    clock: RateLimiter::new(robot.tf_period_ns()),
                    robot,
                    latched,
                })
            }
            None => None,
        };
        let latched = robot.as_ref().map(|r| Arc::clone(&r.latched));
        let relay = Self {
            joint_states: channel(TOPIC_JOINT_STATES, JOINT_STATE_TYPE, joint_state_schema())?,
            joint_commands: channel(TOPIC_JOINT_COMMANDS, JOINT_STATE_TYPE, joint_state_schema())?,
            base_wrench: channel(TOPIC_BASE_WRENCH, WRENCH_STAMPED_TYPE, wrench_schema())?,
            external_wrench: channel(TOPIC_EXTERNAL_WRENCH, WRENCH_STAMPED_TYPE, wrench_schema())?,
            cycle: channel(TOPIC_CYCLE, CYCLE_TYPE, cycle_schema())?,
            contact: channel(TOPIC_CONTACT, MARKER_TYPE, marker_schema())?,
            robot,
            given_names,
            names: Vec::new(),
            buf: Vec::with_capacity(4096),
        };
        Ok((relay, latched))
    }

    /// Log the six messages of `s` to the channels someone subscribes to.
    fn send(&mut self, s: &TelemetrySample) {
        let n = s.joints();
        if self.names.len() != n {
            // A restarted controller may run another arm: `--joints` only fits its own.
            self.names = if self.given_names.len() == n {
                self.given_names.clone()
            } else {
                (1..=n).map(|i| format!("joint{i}")).collect()
            };
        }
        let t = s.time_ns;
        let joint_states = JointState {
            header: Header::new(t, ""),
            name: &self.names,
            position: &s.q[..n],
            velocity: &s.qd[..n],
            effort: &s.torque_cmd[..n],
        };
        log(&self.joint_states, &mut self.buf, t, &joint_states);
        let joint_commands = JointState {
            header: Header::new(t, ""),
            name: &self.names,
            position: &s.q_cmd[..n],
            velocity: &[],
            effort: &s.torque_cmd[..n],
        };
        log(&self.joint_commands, &mut self.buf, t, &joint_commands);
        log(&self.base_wrench, &mut self.buf, t, &WrenchStamped::new(t, SENSOR_FRAME, &s.wrench_raw));
        log(&self.external_wrench, &mut self.buf, t, &WrenchStamped::new(t, BASE_FRAME, &s.wrench_ext));
        log(&self.cycle, &mut self.buf, t, &Cycle::new(s));
        log(&self.contact, &mut self.buf, t, &Marker::contact(s));
        if let Some(r) = &mut self.robot {
            r.latched.newest_ns.store(t, Ordering::Relaxed);
            // Another arm after a restart: its joints are not the model's; nothing drawn.
            if n == r.robot.chain().dof() && r.clock.due(t) {
                log(&r.tf, &mut self.buf, t, &TfMessage::new(t, r.robot.moving_transforms(&s.q[..n])));
                if r.markers.has_sinks() {
                    let (base, sensor) = (r.robot.base_frame(), r.robot.sensor_frame());
                    let markers = r.robot.markers(s).map(|m| Marker::view(t, base, sensor, &m));
                    log(&r.markers, &mut self.buf, t, &MarkerArray { markers: &markers });
                }
            }
        }
    }
}

/// Encode and log `msg` if the channel has a subscriber.
fn log(channel: &RawChannel, buf: &mut Vec<u8>, t_ns: u64, msg: &impl Serialize) {
    if !channel.has_sinks() {
        return;
    }
    buf.clear();
    // The messages hold plain numbers and strings: serialising cannot fail (a non-finite
    // number becomes null).
    if serde_json::to_writer(&mut *buf, msg).is_ok() {
        channel.log_with_meta(buf, PartialMetadata { log_time: Some(t_ns) });
    }
}

fn header_schema() -> serde_json::Value {
    json!({
        "type": "object",
        "properties": {
            "stamp": {
                "type": "object",
                "description": "controller monotonic time since start",
                "properties": {
                    "sec": { "type": "integer" },
                    "nanosec": { "type": "integer" }
                }
            },
            "frame_id": { "type": "string" }
        }
    })
}

fn numbers(description: &str) -> serde_json::Value {
    json!({ "type": "array", "items": { "type": ["number", "null"] }, "description": description })
}

fn joint_state_schema() -> serde_json::Value {
    json!({
        "title": "sensor_msgs/msg/JointState",
        "type": "object",
        "properties": {
            "header": header_schema(),
            "name": { "type": "array", "items": { "type": "string" } },
            "position": numbers("rad"),
            "velocity": numbers("rad/s"),
            "effort": numbers("commanded torque, N·m"),
        }
    })
}

fn wrench_schema() -> serde_json::Value {
    let vector = |unit: &str| {
        json!({
            "type": "object",
            "description": unit,
            "properties": {
                "x": { "type": ["number", "null"] },
                "y": { "type": ["number", "null"] },
                "z": { "type": ["number", "null"] }
            }
        })
    };
    json!({
        "title": "geometry_msgs/msg/WrenchStamped",
        "type": "object",
        "properties": {
            "header": header_schema(),
            "wrench": {
                "type": "object",
                "properties": { "force": vector("N"), "torque": vector("N·m") }
            }
        }
    })
}

fn cycle_schema() -> serde_json::Value {
    let int = |description: &str| json!({ "type": "integer", "description": description });
    json!({
        "title": "kraken_msgs/msg/Cycle",
        "type": "object",
        "properties": {
            "header": header_schema(),
            "cycle": int("cycle number from 0"),
            "phase": int("0 init, 1 tare, 2 ready, 3 running, 4 fault"),
            "phase_name": { "type": "string" },
            "mode": int("0 position, 1 joint admittance, 2 Cartesian admittance, 3 impedance, 255 not running"),
            "mode_name": { "type": "string" },
            "stop": int("stop carried out in the fault phase: 0, 1, 2 (IEC 60204-1), 255 none"),
            "faults": int("latched faults, bit n = kraken_control::Fault n"),
            "fault_names": { "type": "array", "items": { "type": "string" } },
            "sensor_counter": int("force sensor sample counter"),
            "soft_limited": int("joints held at a soft limit, bit j = joint j"),
            "warnings": int("warnings that are not faults: bit 0, the log writer stopped on an error"),
            "wake_late_ns": int("ns"),
            "compute_ns": int("ns"),
            "period_ns": int("ns"),
            "overruns": int("overruns so far"),
            "spin_ns": int("ns the hybrid wake spun before the deadline (0 sleeping)"),
            "unexplained": { "type": ["number", "null"], "description": "0..1" },
            "tool_force": numbers("base frame, N"),
            "volts": numbers("drive commands, V"),
            "acceleration": numbers("rad/s²"),
            "contact_state": int("0 located, 1 no force, 2 not a point force, 3 line misses the arm, 4 no surface"),
            "contact_link": int("link touched, 0-based; -1 when not located"),
            "contact_point": numbers("base frame, m; zero when not located"),
            "contact_force": numbers("base frame, N; zero when not located"),
            "manipulability": { "type": ["number", "null"], "description": "of the tool's controlled directions; 0 at a singularity" },
            "gripper_width": { "type": ["number", "null"], "description": "the gripper's opening, m; 0 without one" },
            "gripper_force": { "type": ["number", "null"], "description": "grip force from the motor current, N" },
            "gripper_state": int("0 none, 1 released, 2 moving to an opening, 3 gripping, 4 holding, 5 unreadable"),
            "base_gravity": numbers("gravity the model used, base frame, m/s²"),
            "base_angular_velocity": numbers("the base's angular velocity the model used, base frame, rad/s"),
            "base_angular_acceleration": numbers("the base's angular acceleration, base frame, rad/s²"),
            "base_linear_acceleration": numbers("the base origin's acceleration without gravity, base frame, m/s²"),
            "water_velocity": numbers("the water's velocity relative to the base, base frame, m/s"),
            "equilibrium": numbers("the Cartesian spring's rest point, base frame, m; null without one"),
            "applied_force": numbers("the force the simulated world applies, base frame, N; null on a real arm"),
        }
    })
}

fn string_schema() -> serde_json::Value {
    json!({
        "title": "std_msgs/msg/String",
        "type": "object",
        "properties": { "data": { "type": "string", "description": "the URDF of the arm" } }
    })
}

fn tf_schema() -> serde_json::Value {
    let number = json!({ "type": "number" });
    let object = |fields: &[&str]| {
        let properties: serde_json::Map<String, serde_json::Value> =
            fields.iter().map(|f| ((*f).to_owned(), number.clone())).collect();
        json!({ "type": "object", "properties": properties })
    };
    json!({
        "title": "tf2_msgs/msg/TFMessage",
        "type": "object",
        "properties": {
            "transforms": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "header": header_schema(),
                        "child_frame_id": { "type": "string" },
                        "transform": {
                            "type": "object",
                            "description": "the child frame in header.frame_id, m and a unit quaternion",
                            "properties": {
                                "translation": object(&["x", "y", "z"]),
                                "rotation": object(&["x", "y", "z", "w"])
                            }
                        }
                    }
                }
            }
        }
    })
}

fn marker_array_schema() -> serde_json::Value {
    let mut marker = marker_schema();
    marker["description"] =
        json!("the log's /kraken/markers: forces, the rest point, the commanded tool pose");
    json!({
        "title": "visualization_msgs/msg/MarkerArray",
        "type": "object",
        "properties": { "markers": { "type": "array", "items": marker } }
    })
}

fn marker_schema() -> serde_json::Value {
    let number = json!({ "type": "number" });
    let int = |description: &str| json!({ "type": "integer", "description": description });
    let object = |description: &str, fields: &[&str]| {
        let properties: serde_json::Map<String, serde_json::Value> =
            fields.iter().map(|f| ((*f).to_owned(), number.clone())).collect();
        json!({ "type": "object", "description": description, "properties": properties })
    };
    let color = object("0..1", &["r", "g", "b", "a"]);
    json!({
        "title": "visualization_msgs/msg/Marker",
        "type": "object",
        "properties": {
            "header": header_schema(),
            "ns": { "type": "string" },
            "id": int("0: the one contact arrow"),
            "type": int("0 ARROW"),
            "action": int("0 ADD: a contact located this cycle; 2 DELETE: none"),
            "pose": {
                "type": "object",
                "description": "identity: the points are in the base frame",
                "properties": {
                    "position": object("m", &["x", "y", "z"]),
                    "orientation": object("quaternion", &["x", "y", "z", "w"])
                }
            },
            "scale": object("shaft diameter, head diameter, head length, m", &["x", "y", "z"]),
            "color": color,
            "lifetime": {
                "type": "object",
                "description": "0: until the next marker",
                "properties": { "sec": { "type": "integer" }, "nanosec": { "type": "integer" } }
            },
            "frame_locked": { "type": "boolean" },
            "points": {
                "type": "array",
                "items": object("base frame, m", &["x", "y", "z"]),
                "description": "[tail, head]: head the contact point, tail 0.01 m per N back along the force on the arm; empty for DELETE"
            },
            "colors": { "type": "array", "items": color },
            "text": { "type": "string" },
            "mesh_resource": { "type": "string" },
            "mesh_use_embedded_materials": { "type": "boolean" }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_telemetry::log::CycleVisitor;

    #[test]
    fn decimation_follows_the_sample_clock() {
        // 500 Hz samples down to 100 Hz: every fifth.
        let mut d = Decimator::new(100.0);
        let taken: Vec<u64> = (0..20).map(|i| i * 2_000_000).filter(|&t| d.take(t)).collect();
        assert_eq!(taken, [0, 10_000_000, 20_000_000, 30_000_000]);
        // A gap longer than a period: the next sample goes, and a new grid starts there.
        assert!(d.take(57_000_000));
        assert!(!d.take(66_000_000));
        assert!(d.take(67_000_000));
        // A restarted controller (time back to zero) is relayed at once.
        assert!(d.take(1_000_000));
        assert!(!d.take(3_000_000));
        // Rate 0: everything, the same time twice too.
        let mut all = Decimator::new(0.0);
        assert!(all.take(5) && all.take(5) && all.take(0));
    }

    #[test]
    fn decimation_never_exceeds_the_rate() {
        // 500 Hz down to 300 Hz: no two relayed samples closer than the input period, and
        // about 300 of them per second (the grid catches up after each skip).
        let mut d = Decimator::new(300.0);
        let n = (0..500u64).filter(|&i| d.take(i * 2_000_000)).count();
        assert!((240..=300).contains(&n), "{n}");
    }

    #[test]
    fn messages_have_the_log_layout_and_non_finite_values_are_null() {
        let mut s = TelemetrySample {
            time_ns: 3_500_000_001,
            dof: 2,
            phase: 4,
            faults: 1 << 4,
            ..Default::default()
        };
        s.wrench_raw = [1.0, f64::NAN, 3.0, 4.0, f64::INFINITY, 6.0];
        s.volts[..2].copy_from_slice(&[0.5, -0.5]);
        let v = serde_json::to_value(WrenchStamped::new(s.time_ns, "jr3", &s.wrench_raw)).unwrap();
        assert_eq!(
            v,
            json!({
                "header": { "stamp": { "sec": 3, "nanosec": 500_000_001 }, "frame_id": "jr3" },
                "wrench": { "force": { "x": 1.0, "y": null, "z": 3.0 }, "torque": { "x": 4.0, "y": null, "z": 6.0 } }
            })
        );
        let c = serde_json::to_value(Cycle::new(&s)).unwrap();
        assert_eq!(c["phase_name"], "fault");
        assert_eq!(c["mode_name"], "none");
        assert_eq!(c["fault_names"], json!(["not finite"]));
        assert_eq!(c["volts"], json!([0.5, -0.5]));
        assert_eq!(c["header"]["frame_id"], BASE_FRAME);
        // Every field the messages carry is in the schema, and the other way round.
        let keys = |v: &serde_json::Value| {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(keys(&c), keys(&cycle_schema()["properties"]));
        assert_eq!(keys(&v), keys(&wrench_schema()["properties"]));
    }

    /// Every object in `value` has exactly the properties `schema` gives it, at every depth.
    fn same_fields(value: &serde_json::Value, schema: &serde_json::Value, path: &str) {
        match value {
            serde_json::Value::Object(fields) => {
                let props =
                    schema["properties"].as_object().unwrap_or_else(|| panic!("{path}: no properties"));
                let mut have: Vec<&String> = fields.keys().collect();
                let mut want: Vec<&String> = props.keys().collect();
                have.sort();
                want.sort();
                assert_eq!(have, want, "{path}");
                for (k, v) in fields {
                    same_fields(v, &props[k], &format!("{path}.{k}"));
                }
            }
            serde_json::Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    same_fields(v, &schema["items"], &format!("{path}[{i}]"));
                }
            }
            _ => {}
        }
    }

    #[test]
    fn the_contact_marker_is_an_arrow_onto_the_located_point_or_a_delete() {
        let mut s = TelemetrySample {
            time_ns: 2_000_000_003,
            dof: 2,
            contact_state: 0,
            contact_link: 1,
            contact_point: [0.25, -0.5, 1.0],
            contact_force: [2.0, 0.0, -4.0],
            ..Default::default()
        };
        let m = serde_json::to_value(Marker::contact(&s)).unwrap();
        // 1 cm per N back from the point along the force: the arrow ends at the point.
        let tail = [0.25 - 0.01 * 2.0, -0.5, 1.0 + 0.01 * 4.0];
        assert_eq!(
            m,
            json!({
                "header": { "stamp": { "sec": 2, "nanosec": 3 }, "frame_id": BASE_FRAME },
                "ns": "kraken/contact", "id": 0, "type": 0, "action": 0,
                "pose": {
                    "position": { "x": 0.0, "y": 0.0, "z": 0.0 },
                    "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 }
                },
                "scale": { "x": 0.008, "y": 0.016, "z": 0.02 },
                "color": { "r": 1.0f32, "g": 0.15f32, "b": 0.1f32, "a": 1.0f32 },
                "lifetime": { "sec": 0, "nanosec": 0 },
                "frame_locked": false,
                "points": [
                    { "x": tail[0], "y": tail[1], "z": tail[2] },
                    { "x": 0.25, "y": -0.5, "z": 1.0 }
                ],
                "colors": [], "text": "", "mesh_resource": "", "mesh_use_embedded_materials": false
            })
        );
        same_fields(&m, &marker_schema(), "marker");
        // Not located, or located with a value JSON cannot carry: DELETE, no points.
        for (state, force_z) in [(1, -4.0), (4, -4.0), (0, f64::NAN)] {
            s.contact_state = state;
            s.contact_force[2] = force_z;
            let m = serde_json::to_value(Marker::contact(&s)).unwrap();
            assert_eq!((&m["action"], &m["points"]), (&json!(2), &json!([])), "state {state}");
            assert_eq!((&m["ns"], &m["id"]), (&json!("kraken/contact"), &json!(0)));
            same_fields(&m, &marker_schema(), "marker");
        }
    }

    #[test]
    fn urls_and_rates() {
        assert_eq!(url("127.0.0.1", 8765), "ws://127.0.0.1:8765");
        assert_eq!(url("::1", 9), "ws://[::1]:9");
        assert_eq!(parse_rate("0"), Ok(0.0));
        assert_eq!(parse_rate("250"), Ok(250.0));
        assert!(parse_rate("-1").is_err());
        assert!(parse_rate("0.01").is_err());
        assert!(parse_rate("nan").is_err());
    }
    /// A sample with every field its own value, non-finite and signed zeros among them.
    fn rich_sample() -> TelemetrySample {
        let mut s = TelemetrySample {
            time_ns: 1_234_567_890_123,
            cycle: 617_283,
            dof: 3,
            phase: 3,
            mode: 2,
            stop: 1,
            gripper_state: 4,
            faults: (1 << 4) | (1 << 1),
            sensor_counter: 99,
            soft_limited: 0b101,
            warnings: 1,
            contact_state: 0,
            contact_link: 2,
            ..Default::default()
        };
        for j in 0..s.q.len() {
            let x = j as f64;
            s.q[j] = 0.1 * x + 0.01;
            s.qd[j] = -0.2 * x;
            s.qdd[j] = 1.5 + x;
            s.q_cmd[j] = 0.3 - x;
            s.torque_cmd[j] = 2.0 * x - 0.7;
            s.volts[j] = -3.25 + x;
        }
        s.wrench_raw = [1.0, -2.0, -15.0, 0.1, 0.2, 0.3];
        s.wrench_ext = [0.5, f64::NAN, -1.5, 0.0, -0.0, 1e-9];
        s.tool_force = [1.0 / 3.0, -0.0, 1e-300];
        s.unexplained = 0.125;
        s.manipulability = f64::NAN;
        s.gripper_width = 0.0385;
        s.gripper_force = f64::INFINITY;
        s.contact_point = [0.25, -0.5, 1.0];
        s.contact_force = [2.0, 0.0, -4.0];
        s.base_gravity = [0.0, 0.0, -9.81];
        s.base_angular_velocity = [0.01, 0.02, 0.03];
        s.base_angular_acceleration = [-0.1, 0.2, -0.3];
        s.base_linear_acceleration = [1.25, -2.5, 5.0];
        s.water_velocity = [0.4, 0.0, -0.05];
        s.equilibrium = [f64::NAN; 3];
        s.applied_force = [1e10, -1e-10, 123_456.789];
        s.timing = kraken_telemetry::CycleTiming {
            wake_late_ns: 12_345,
            compute_ns: 67_890,
            period_ns: 2_000_123,
            overruns: 3,
            spin_ns: 450_000,
        };
        s
    }

    /// The JSON schema type of each cycle field as the log's writer walks them
    /// ([`CycleView::visit`]).
    #[derive(Default)]
    struct JsonLayout(Vec<(&'static str, serde_json::Value)>);

    impl CycleVisitor for JsonLayout {
        fn header(&mut self, _: u64, _: &str) {
            self.0.push(("header", header_schema()["type"].clone()));
        }
        fn u8(&mut self, name: &'static str, _: u8) {
            self.0.push((name, json!("integer")));
        }
        fn u32(&mut self, name: &'static str, _: u32) {
            self.0.push((name, json!("integer")));
        }
        fn i32(&mut self, name: &'static str, _: i32) {
            self.0.push((name, json!("integer")));
        }
        fn u64(&mut self, name: &'static str, _: u64) {
            self.0.push((name, json!("integer")));
        }
        fn f64(&mut self, name: &'static str, _: f64) {
            self.0.push((name, json!(["number", "null"])));
        }
        fn f64x3(&mut self, name: &'static str, _: &[f64; 3]) {
            self.0.push((name, json!("array")));
        }
        fn f64_seq(&mut self, name: &'static str, _: &[f64]) {
            self.0.push((name, json!("array")));
        }
    }

    /// The top-level keys of a JSON object in the order they are written.
    struct Keys(Vec<String>);

    impl<'de> serde::Deserialize<'de> for Keys {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct Visit;
            impl<'de> serde::de::Visitor<'de> for Visit {
                type Value = Keys;
                fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                    f.write_str("an object")
                }
                fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Keys, A::Error> {
                    let mut keys = Vec::new();
                    while let Some(k) = map.next_key::<String>()? {
                        map.next_value::<serde::de::IgnoredAny>()?;
                        keys.push(k);
                    }
                    Ok(Keys(keys))
                }
            }
            d.deserialize_map(Visit)
        }
    }

    /// The `/kraken/cycle` JSON carries the log's fields, walked as the CDR writer walks
    /// them, each of the type the JSON schema gives it, plus the three names; and its keys
    /// come in the wire order but for the names beside their codes and `spin_ns` with the
    /// loop timing (the JSON's order before the shared walk: JSON objects are unordered,
    /// but the bytes stay those of before).
    #[test]
    fn the_cycle_json_is_the_logs_walk_plus_the_names() {
        let mut layout = JsonLayout::default();
        CycleView::of_sample(&TelemetrySample::default(), BASE_FRAME).visit(&mut layout);
        let schema = cycle_schema();
        let props = schema["properties"].as_object().unwrap();
        for (name, ty) in &layout.0 {
            assert_eq!(&props[*name]["type"], ty, "{name}");
            if ty == "array" {
                assert_eq!(props[*name]["items"]["type"], json!(["number", "null"]), "{name}");
            }
        }
        assert_eq!(props["header"], header_schema());
        let mut extra: Vec<&str> =
            props.keys().map(String::as_str).filter(|k| !layout.0.iter().any(|(n, _)| n == k)).collect();
        extra.sort_unstable();
        assert_eq!(extra, ["fault_names", "mode_name", "phase_name"]);

        let mut want: Vec<&str> = Vec::new();
        for (name, _) in &layout.0 {
            match *name {
                "spin_ns" => continue,
                "overruns" => want.extend(["overruns", "spin_ns"]),
                "phase" => want.extend(["phase", "phase_name"]),
                "mode" => want.extend(["mode", "mode_name"]),
                "faults" => want.extend(["faults", "fault_names"]),
                _ => want.push(name),
            }
        }
        let json = serde_json::to_string(&Cycle::new(&rich_sample())).unwrap();
        let Keys(keys) = serde_json::from_str(&json).unwrap();
        assert_eq!(keys, want);
    }

    /// The `/kraken/cycle` JSON of a sample as the relay wrote it before the layout was
    /// written once (recorded from that relay): the same keys, order and numbers.
    #[test]
    fn the_cycle_json_is_the_bytes_of_before_the_shared_walk() {
        let want = concat!(
            r#"{"header":{"stamp":{"sec":1234,"nanosec":567890123},"frame_id":"base"},"cycle":617283,"#,
            r#""phase":3,"phase_name":"running","mode":2,"mode_name":"Cartesian admittance","stop":1,"#,
            r#""faults":18,"fault_names":["velocity limit","not finite"],"sensor_counter":99,"#,
            r#""soft_limited":5,"warnings":1,"wake_late_ns":12345,"compute_ns":67890,"period_ns":2000123,"#,
            r#""overruns":3,"spin_ns":450000,"unexplained":0.125,"tool_force":[0.3333333333333333,-0.0,"#,
            r#"1e-300],"volts":[-3.25,-2.25,-1.25],"acceleration":[1.5,2.5,3.5],"contact_state":0,"#,
            r#""contact_link":2,"contact_point":[0.25,-0.5,1.0],"contact_force":[2.0,0.0,-4.0],"#,
            r#""manipulability":null,"gripper_width":0.0385,"gripper_force":null,"gripper_state":4,"#,
            r#""base_gravity":[0.0,0.0,-9.81],"base_angular_velocity":[0.01,0.02,0.03],"#,
            r#""base_angular_acceleration":[-0.1,0.2,-0.3],"base_linear_acceleration":[1.25,-2.5,5.0],"#,
            r#""water_velocity":[0.4,0.0,-0.05],"equilibrium":[null,null,null],"#,
            r#""applied_force":[10000000000.0,-1e-10,123456.789]}"#,
        );
        assert_eq!(serde_json::to_string(&Cycle::new(&rich_sample())).unwrap(), want);
    }
}
