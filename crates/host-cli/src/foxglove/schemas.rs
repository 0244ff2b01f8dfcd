//! The channels' JSON Schemas (`jsonschema`): the log's field names, with units.

use serde_json::json;

pub(super) fn header_schema() -> serde_json::Value {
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

pub(super) fn joint_state_schema() -> serde_json::Value {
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

pub(super) fn wrench_schema() -> serde_json::Value {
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

pub(super) fn cycle_schema() -> serde_json::Value {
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

pub(super) fn string_schema() -> serde_json::Value {
    json!({
        "title": "std_msgs/msg/String",
        "type": "object",
        "properties": { "data": { "type": "string", "description": "the URDF of the arm" } }
    })
}

pub(super) fn tf_schema() -> serde_json::Value {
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

pub(super) fn marker_array_schema() -> serde_json::Value {
    let mut marker = marker_schema();
    marker["description"] =
        json!("the log's /kraken/markers: forces, the rest point, the commanded tool pose");
    json!({
        "title": "visualization_msgs/msg/MarkerArray",
        "type": "object",
        "properties": { "markers": { "type": "array", "items": marker } }
    })
}

pub(super) fn marker_schema() -> serde_json::Value {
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
