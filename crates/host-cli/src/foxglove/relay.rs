//! The relay from telemetry to the WebSocket: the samples due, as the log's messages.

use super::messages::{Cycle, Header, JointState, Marker, MarkerArray, TfMessage, WrenchStamped};
use super::schemas::{
    cycle_schema, joint_state_schema, marker_array_schema, marker_schema, string_schema, tf_schema,
    wrench_schema,
};
use crate::common::{BASE_FRAME, SENSOR_FRAME};
use ::foxglove::{PartialMetadata, RawChannel, Schema};
use anyhow::{Context as _, Result};
use kraken_telemetry::log::{
    CYCLE_TYPE, JOINT_STATE_TYPE, MARKER_ARRAY_TYPE, MARKER_TYPE, RobotDescription, STRING_TYPE,
    TF_MESSAGE_TYPE, TOPIC_BASE_WRENCH, TOPIC_CONTACT, TOPIC_CYCLE, TOPIC_EXTERNAL_WRENCH,
    TOPIC_JOINT_COMMANDS, TOPIC_JOINT_STATES, TOPIC_MARKERS, TOPIC_ROBOT_DESCRIPTION, TOPIC_TF,
    TOPIC_TF_STATIC, WRENCH_STAMPED_TYPE,
};
use kraken_telemetry::{RateLimiter, TelemetrySample};
use serde::Serialize;
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// The samples the [`Decimator`] takes, relayed and counted.
pub(super) struct Forwarder {
    pub(super) decimate: Decimator,
    pub(super) relay: Channels,
    pub(super) relayed: u64,
}

impl Forwarder {
    /// Relay `s` if its time is due.
    pub(super) fn offer(&mut self, s: &TelemetrySample) {
        if self.decimate.take(s.time_ns) {
            self.relay.send(s);
            self.relayed += 1;
        }
    }
}

/// Picks the first sample at or after each tick of a grid of `1/rate` of sample time (the
/// [`RateLimiter`]'s rule, as `/tf`'s); every sample at rate 0.
#[derive(Debug)]
pub(super) struct Decimator(RateLimiter);

impl Decimator {
    pub(super) fn new(rate_hz: f64) -> Self {
        Self(RateLimiter::new(if rate_hz > 0.0 { (1e9 / rate_hz).round() as u64 } else { 0 }))
    }

    /// Whether to relay the sample of time `t_ns`.
    pub(super) fn take(&mut self, t_ns: u64) -> bool {
        self.0.due(t_ns)
    }
}

/// The six channels, the robot's with `--model`, and what the messages need besides the
/// sample.
pub(super) struct Channels {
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
pub(super) struct Latched {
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
    pub(super) fn new(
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
