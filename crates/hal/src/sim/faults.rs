//! Fault injection: the scripted schedule of what goes wrong when, deterministic in time.

/// Largest number of scripted faults.
pub const MAX_FAULTS: usize = 8;

/// A fault the simulator injects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// The sensor gives no data: reads fail as disconnected.
    SensorDropout,
    /// The sensor reports NaN on every axis.
    SensorNan,
    /// Every axis off by this much (N, N·m) while active: give it a window of a cycle or
    /// two for a spike.
    SensorSpike {
        /// Added to each axis.
        magnitude: f64,
    },
    /// The sensor's value and counter freeze.
    SensorStuck,
    /// Axis `axis` is driven past full scale.
    SensorSaturation {
        /// Axis 0..6.
        axis: usize,
    },
    /// Joint `joint`'s encoder is off by `counts`.
    EncoderGlitch {
        /// Joint index.
        joint: usize,
        /// Count error.
        counts: i64,
    },
    /// The drives refuse commands and output nothing.
    DriveFault,
    /// The E-stop is pressed: the drives' stop input reads
    /// [`StopInput::Pressed`](crate::StopInput::Pressed). Only the input: acting on it is the
    /// cycle's part.
    EStop,
    /// The runtime should see its cycle this late (us); see
    /// [`SimArm::injected_lateness_us`](super::SimArm::injected_lateness_us).
    LateCycle {
        /// Lateness (us).
        late_us: u32,
    },
}

/// A fault over a time window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultEvent {
    /// What.
    pub fault: Fault,
    /// From (s).
    pub start_s: f64,
    /// For (s).
    pub duration_s: f64,
}

impl FaultEvent {
    fn active(&self, t: f64) -> bool {
        t >= self.start_s && t < self.start_s + self.duration_s
    }
}

/// The faults of `schedule` active at time `t_s`.
pub(super) fn active_at(
    schedule: &[Option<FaultEvent>; MAX_FAULTS],
    t_s: f64,
) -> impl Iterator<Item = Fault> + '_ {
    schedule.iter().flatten().filter(move |e| e.active(t_s)).map(|e| e.fault)
}
