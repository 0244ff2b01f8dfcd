//! The channels' JSON messages: the log's message types, field for field.

use crate::common::{BASE_FRAME, SENSOR_FRAME};
use kraken_telemetry::TelemetrySample;
use kraken_telemetry::ipc::{fault_names, mode_name, phase_name};
use kraken_telemetry::log::{CycleView, FrameTransform, MarkerFrame, ViewMarker};
use serde::Serialize;

/// `builtin_interfaces/Time`.
#[derive(Debug, Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

/// `std_msgs/Header`.
#[derive(Debug, Serialize)]
pub(super) struct Header<'a> {
    stamp: Time,
    frame_id: &'a str,
}

impl<'a> Header<'a> {
    pub(super) fn new(t_ns: u64, frame_id: &'a str) -> Self {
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
pub(super) struct JointState<'a> {
    pub(super) header: Header<'a>,
    pub(super) name: &'a [String],
    pub(super) position: &'a [f64],
    pub(super) velocity: &'a [f64],
    pub(super) effort: &'a [f64],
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
pub(super) struct WrenchStamped<'a> {
    header: Header<'a>,
    wrench: Wrench,
}

impl<'a> WrenchStamped<'a> {
    pub(super) fn new(t_ns: u64, frame_id: &'a str, w: &[f64; 6]) -> Self {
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
pub(super) struct Cycle<'a> {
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
    pub(super) fn new(s: &'a TelemetrySample) -> Self {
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
pub(super) struct Marker<'a> {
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
pub(super) struct MarkerArray<'a> {
    pub(super) markers: &'a [Marker<'a>],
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
pub(super) struct TfMessage<'a> {
    transforms: Vec<TransformStamped<'a>>,
}

impl<'a> TfMessage<'a> {
    pub(super) fn new(t_ns: u64, transforms: impl Iterator<Item = FrameTransform<'a>>) -> Self {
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
    /// A marker of `/kraken/markers` as the log writes it ([`RobotDescription::markers`](kraken_telemetry::log::RobotDescription::markers)).
    pub(super) fn view(t_ns: u64, base: &'a str, sensor: &'a str, m: &ViewMarker) -> Self {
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
    pub(super) fn contact(s: &TelemetrySample) -> Self {
        Marker::view(s.time_ns, BASE_FRAME, SENSOR_FRAME, &ViewMarker::contact(s))
    }
}

#[cfg(test)]
mod tests {
    use super::super::schemas::{cycle_schema, header_schema, marker_schema, wrench_schema};
    use super::*;
    use kraken_telemetry::fixtures::rich_sample;
    use kraken_telemetry::log::CycleVisitor;
    use serde_json::json;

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
