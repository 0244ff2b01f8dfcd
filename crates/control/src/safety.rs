//! The safety supervisor: named faults, each with its stop category (IEC 60204-1 9.2.2,
//! ISO 10218-1 5.4), latched until cleared, and whether each cause is still present.

use core::fmt;

/// A named fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Fault {
    /// A joint left its position limits.
    PositionLimit = 0,
    /// A joint moved faster than its limit.
    VelocityLimit = 1,
    /// A torque command beyond the joint's limit was asked for.
    TorqueLimit = 2,
    /// A drive command was clamped at the drive's voltage range.
    VoltageLimit = 3,
    /// NaN or infinity in the joint positions or a computed command (a NaN from the force
    /// sensor is a [`Fault::SensorFault`]: the position loop still holds).
    NotFinite = 4,
    /// The force sensor's counter stopped.
    SensorStale = 5,
    /// A force sensor axis is at full scale.
    SensorSaturated = 6,
    /// The force sensor reports a device fault, is busy, gives no data, or NaN.
    SensorFault = 7,
    /// An encoder count jumped further than the joint can move in one period.
    EncoderJump = 8,
    /// The encoders could not be read.
    EncoderFault = 9,
    /// The drives refused a command or reported a fault.
    DriveFault = 10,
    /// The external force exceeded the collision threshold (the reflex).
    Collision = 11,
    /// Cycles finished too late, too often, or one stall of several periods.
    Overrun = 12,
    /// A joint is further from its command than the following-error bound (the arm does
    /// not go where the position loop sends it: blocked, a weak drive, a wrong encoder).
    FollowingError = 13,
    /// A finite force/torque reading no arm can produce: beyond the sensor's full scale, or
    /// a jump between two samples larger than the configured step.
    SensorImplausible = 14,
    /// The emergency stop (or the enable switch) is pressed.
    EStop = 15,
    /// The operator station's heartbeat stopped while a mode ran (only when a heartbeat is
    /// required: [`Heartbeat`]).
    OperatorLost = 16,
    /// The IMU on a moving base failed, stopped, or read a motion no ROV makes (NaN,
    /// gravity of the wrong magnitude): the model no longer knows the base's motion.
    BaseMotionLost = 17,
}

impl Fault {
    /// Every fault, in bit order.
    pub const ALL: [Fault; 18] = [
        Self::PositionLimit,
        Self::VelocityLimit,
        Self::TorqueLimit,
        Self::VoltageLimit,
        Self::NotFinite,
        Self::SensorStale,
        Self::SensorSaturated,
        Self::SensorFault,
        Self::EncoderJump,
        Self::EncoderFault,
        Self::DriveFault,
        Self::Collision,
        Self::Overrun,
        Self::FollowingError,
        Self::SensorImplausible,
        Self::EStop,
        Self::OperatorLost,
        Self::BaseMotionLost,
    ];

    /// The stop this fault calls for.
    pub fn stop_category(self) -> StopCategory {
        match self {
            // Without a trustworthy position, a finite command or a drive that obeys, no
            // controlled motion is possible: remove power now.
            Self::NotFinite | Self::EncoderJump | Self::EncoderFault | Self::DriveFault => {
                StopCategory::Stop0
            }
            // The operator's emergency stop: power off now (a cell may configure a stop 1,
            // `ControllerConfig::estop_category`).
            Self::EStop => StopCategory::Stop0,
            // Nobody watches the arm any more, but it is sound: hold where it is, power on
            // (an ROV arm must not drop its load or sag onto the vehicle; a cell may
            // configure a stop 1 or 0, `Heartbeat::category`).
            Self::OperatorLost => StopCategory::Stop2,
            // The arm does not follow its position loop, which a controlled stop relies on.
            Self::FollowingError => StopCategory::Stop0,
            // Position and drives are sound but the motion must end: decelerate under
            // control (a stop 0 at speed lets a heavy link coast until the brakes bite),
            // then remove power. Too fast, past a limit, pushing at the drive's limit, or a
            // loop that runs late (the stop-1 timeout ends it if the loop cannot).
            Self::PositionLimit
            | Self::VelocityLimit
            | Self::TorqueLimit
            | Self::VoltageLimit
            | Self::Overrun => StopCategory::Stop1,
            // Force sensing is lost or the arm hit something; the position loop is sound:
            // hold where it is with power on, force control off.
            Self::SensorStale
            | Self::SensorSaturated
            | Self::SensorFault
            | Self::SensorImplausible
            | Self::BaseMotionLost
            | Self::Collision => StopCategory::Stop2,
        }
    }

    /// The check that trips it (every phase after init unless said).
    pub fn trigger(self) -> &'static str {
        match self {
            Self::PositionLimit => "a joint is outside `[lower, upper]` of its limits",
            Self::VelocityLimit => "a joint's estimated speed is above its limit",
            Self::TorqueLimit => {
                "a torque command is at the joint's or drive's limit for more than `max_saturated_cycles` cycles in a row"
            }
            Self::VoltageLimit => "the drives clamp a command",
            Self::NotFinite => "a joint position or a computed torque is NaN or infinite",
            Self::SensorStale => "the sensor's sample counter stops",
            Self::SensorSaturated => "the sensor flags an axis at full scale",
            Self::SensorFault => "the sensor reads NaN, flags a device fault, is busy or gives no data",
            Self::SensorImplausible => {
                "a finite reading beyond `sensor_full_scale`, or a step above `max_wrench_step` between samples"
            }
            Self::EncoderJump => "an encoder steps more than `max_encoder_step_rad` in one period",
            Self::EncoderFault => "the encoders cannot be read (in init too)",
            Self::DriveFault => "the drives refuse to enable or to take a command",
            Self::Collision => {
                "the tool force of the tared estimate is above `collision_force_n` (ready, running)"
            }
            Self::Overrun => {
                "more than `max_late_cycles` wake-ups in a row are half a period late, or one is `max_stall_periods` late (in init too)"
            }
            Self::EStop => "the drives' E-stop / enable-switch input reads pressed (in init too)",
            Self::OperatorLost => {
                "no operator heartbeat for `heartbeat_timeout_s` while a mode runs (`heartbeat = \"required\"` only)"
            }
            Self::BaseMotionLost => {
                "on a moving base, the IMU fails, its counter stops, or it reads NaN, gravity off 9.81 m/s² by more than `gravity_tolerance` or a motion beyond the limits of `ControllerConfig::imu` (kraken-ctl `[base]`; in init too)"
            }
            Self::FollowingError => {
                "a joint is more than `max_following_error_rad` from its command while the position loop runs (not in impedance, not at stop 0)"
            }
        }
    }

    /// How the supervisor knows the cause is gone (a clear is refused until it is): the
    /// check that trips the fault runs in every phase, and the fault is present while it
    /// failed in the last cycle.
    pub fn cleared_when(self) -> &'static str {
        match self {
            Self::PositionLimit => "every joint is inside its position limits",
            Self::VelocityLimit => "every joint is below its speed limit",
            Self::TorqueLimit => "no torque command is at its limit",
            Self::VoltageLimit => "no drive command is clamped",
            Self::NotFinite => "the joint positions and commands are finite",
            Self::SensorStale => "the sensor's counter advances",
            Self::SensorSaturated => "no sensor axis is at full scale",
            Self::SensorFault => "the sensor gives finite readings without a fault flag",
            Self::SensorImplausible => "the reading is within full scale and steps plausibly",
            Self::EncoderJump => "the encoders step plausibly",
            Self::EncoderFault => "the encoders read",
            Self::DriveFault => "the drives accept commands",
            Self::Collision => "an event: the external force is below the threshold once held",
            Self::Overrun => "the last cycle was on time",
            Self::FollowingError => "every joint is within the following-error bound of its command",
            Self::EStop => "the E-stop is released",
            Self::OperatorLost => "a heartbeat arrived within the timeout",
            Self::BaseMotionLost => "the IMU gives a plausible sample",
        }
    }

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Self::PositionLimit => "position limit",
            Self::VelocityLimit => "velocity limit",
            Self::TorqueLimit => "torque limit",
            Self::VoltageLimit => "voltage limit",
            Self::NotFinite => "not finite",
            Self::SensorStale => "sensor stale",
            Self::SensorSaturated => "sensor saturated",
            Self::SensorFault => "sensor fault",
            Self::EncoderJump => "encoder jump",
            Self::EncoderFault => "encoder fault",
            Self::DriveFault => "drive fault",
            Self::Collision => "collision",
            Self::Overrun => "overrun",
            Self::FollowingError => "following error",
            Self::SensorImplausible => "sensor implausible",
            Self::EStop => "emergency stop",
            Self::OperatorLost => "operator lost",
            Self::BaseMotionLost => "base motion lost",
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The operator station's heartbeat, when the arm may only run while someone watches it
/// (an ROV's topside pilot): a running mode needs a heartbeat younger than `timeout_s`, and
/// its loss trips [`Fault::OperatorLost`] with `category` as its stop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heartbeat {
    /// Age of the last heartbeat beyond which the operator counts as lost (s).
    pub timeout_s: f64,
    /// The stop the loss calls for.
    pub category: StopCategory,
}

/// A stop category of IEC 60204-1 (9.2.2), ordered from the mildest: the strictest of the
/// latched faults is the one carried out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StopCategory {
    /// Stop 2: a controlled stop with power left on: the PD loop holds the position where
    /// the fault tripped (gravity compensated), force control off.
    Stop2,
    /// Stop 1: a controlled, rate-limited deceleration to rest along the path (gravity
    /// compensated), then stop 0.
    Stop1,
    /// Stop 0: power removed at once: 0 V, drives disabled, brakes applied.
    Stop0,
}

impl StopCategory {
    /// Every category, mildest first.
    pub const ALL: [StopCategory; 3] = [Self::Stop2, Self::Stop1, Self::Stop0];

    /// The standard's name: "stop 0", "stop 1", "stop 2".
    pub fn name(self) -> &'static str {
        match self {
            Self::Stop0 => "stop 0",
            Self::Stop1 => "stop 1",
            Self::Stop2 => "stop 2",
        }
    }

    /// The category's number (0, 1 or 2).
    pub fn number(self) -> u8 {
        match self {
            Self::Stop0 => 0,
            Self::Stop1 => 1,
            Self::Stop2 => 2,
        }
    }
}

impl fmt::Display for StopCategory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of faults, bit `f as u8` for fault `f`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct FaultSet(pub u32);

impl FaultSet {
    /// No fault.
    pub const EMPTY: FaultSet = FaultSet(0);

    /// True if `f` is in the set.
    pub fn contains(self, f: Fault) -> bool {
        self.0 & (1 << f as u8) != 0
    }

    /// True if empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The faults in the set.
    pub fn iter(self) -> impl Iterator<Item = Fault> {
        Fault::ALL.into_iter().filter(move |f| self.contains(*f))
    }

    /// The strictest stop category of the set, if any fault.
    pub fn stop_category(self) -> Option<StopCategory> {
        self.iter().map(Fault::stop_category).max()
    }

    /// The faults of both sets.
    pub fn intersection(self, other: FaultSet) -> FaultSet {
        FaultSet(self.0 & other.0)
    }

    /// The set with `f` added.
    pub fn with(self, f: Fault) -> FaultSet {
        FaultSet(self.0 | 1 << f as u8)
    }
}

/// The first fault of a latch, with where and when.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultRecord {
    /// The fault.
    pub fault: Fault,
    /// Joint or axis it concerns, if one; for a collision, the link hit (0-based) when the
    /// contact was located.
    pub index: Option<u8>,
    /// Controller time (s).
    pub time_s: f64,
    /// What the device driver said, when a device's error tripped it (stale, saturated,
    /// disconnected...): the cause is kept, not only the fault it became.
    pub cause: Option<kraken_hal::ErrorKind>,
}

/// Latched faults, and the faults whose check failed in the present cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Supervisor {
    latched: FaultSet,
    first: Option<FaultRecord>,
    /// Tripped in the cycle now running.
    present: FaultSet,
    /// Tripped in the last complete cycle: the causes still present.
    last_cycle: FaultSet,
}

impl Supervisor {
    /// Latch a fault (the first one is remembered with its details).
    pub fn trip(&mut self, fault: Fault, index: Option<u8>, time_s: f64) {
        self.trip_caused(fault, index, time_s, None);
    }

    /// Latch a fault that a device's error caused, keeping the driver's [`kraken_hal::ErrorKind`].
    pub fn trip_caused(
        &mut self,
        fault: Fault,
        index: Option<u8>,
        time_s: f64,
        cause: Option<kraken_hal::ErrorKind>,
    ) {
        if self.first.is_none() {
            self.first = Some(FaultRecord { fault, index, time_s, cause });
        }
        self.latched = self.latched.with(fault);
        self.present = self.present.with(fault);
    }

    /// A new cycle begins: what tripped in the one before is the set of causes present.
    pub fn begin_cycle(&mut self) {
        self.last_cycle = self.present;
        self.present = FaultSet::EMPTY;
    }

    /// The latched faults whose check failed in the last complete cycle: their cause is
    /// still there.
    pub fn present(&self) -> FaultSet {
        self.latched.intersection(self.last_cycle.union(self.present))
    }

    /// The latched faults.
    pub fn latched(&self) -> FaultSet {
        self.latched
    }

    /// The first fault since the last clear.
    pub fn first(&self) -> Option<FaultRecord> {
        self.first
    }

    /// Clear every latched fault, unless a cause is still present.
    ///
    /// # Errors
    /// [`ClearRefused`] naming the first fault whose cause is present; nothing changes.
    pub fn clear(&mut self) -> Result<(), ClearRefused> {
        if let Some(fault) = self.present().iter().next() {
            return Err(ClearRefused { fault });
        }
        self.latched = FaultSet::EMPTY;
        self.first = None;
        Ok(())
    }
}

/// A clear refused: the cause of `fault` is still present.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClearRefused {
    /// The fault whose cause is present.
    pub fault: Fault,
}

impl fmt::Display for ClearRefused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} is still present (cleared when {})", self.fault, self.fault.cleared_when())
    }
}

impl core::error::Error for ClearRefused {}

impl FaultSet {
    /// The faults of either set.
    pub fn union(self, other: FaultSet) -> FaultSet {
        FaultSet(self.0 | other.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_latch_and_the_strictest_safe_state_wins() {
        let mut s = Supervisor::default();
        s.trip(Fault::Collision, None, 1.0);
        assert_eq!(s.latched().stop_category(), Some(StopCategory::Stop2));
        s.trip(Fault::Overrun, None, 1.5);
        assert_eq!(s.latched().stop_category(), Some(StopCategory::Stop1));
        s.trip(Fault::EncoderJump, Some(1), 2.0);
        assert_eq!(s.latched().stop_category(), Some(StopCategory::Stop0));
        assert_eq!(s.first().unwrap().fault, Fault::Collision);
        assert_eq!(s.first().unwrap().cause, None);
        assert_eq!(s.latched().iter().count(), 3);
        // Tripped in this cycle: present, so a clear is refused, naming it.
        assert_eq!(s.clear(), Err(ClearRefused { fault: Fault::EncoderJump }));
        s.begin_cycle();
        assert_eq!(s.present().iter().count(), 3, "the last cycle's trips stay present");
        s.trip(Fault::EncoderJump, Some(1), 2.002);
        s.begin_cycle();
        assert_eq!(s.present(), FaultSet::EMPTY.with(Fault::EncoderJump));
        assert_eq!(s.clear(), Err(ClearRefused { fault: Fault::EncoderJump }));
        // A cycle without the trip: the cause is gone, the clear goes through.
        s.begin_cycle();
        assert_eq!(s.clear(), Ok(()));
        assert!(s.latched().is_empty() && s.first().is_none());
    }
}
