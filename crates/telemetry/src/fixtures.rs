//! Samples for tests, here and in the crates that encode them (`feature = "fixtures"`).

use crate::{CycleTiming, TelemetrySample};

/// A sample with every field its own value, non-finite and signed zeros among them.
pub fn rich_sample() -> TelemetrySample {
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
    s.timing = CycleTiming {
        wake_late_ns: 12_345,
        compute_ns: 67_890,
        period_ns: 2_000_123,
        overruns: 3,
        spin_ns: 450_000,
    };
    s
}
