//! The safety supervisor: named faults, each with its safe state, latched until cleared.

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
    /// Cycles finished too late, too often.
    Overrun = 12,
}

impl Fault {
    /// Every fault, in bit order.
    pub const ALL: [Fault; 13] = [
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
    ];

    /// What the arm does on this fault.
    pub fn safe_state(self) -> SafeState {
        match self {
            // Without a trustworthy position or drive, holding is impossible: drives off.
            Self::NotFinite
            | Self::EncoderJump
            | Self::EncoderFault
            | Self::DriveFault
            | Self::VelocityLimit => SafeState::DrivesOff,
            // Force sensing is lost or the arm hit something: stop where it is and hold.
            _ => SafeState::Hold,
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
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a fault takes the arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SafeState {
    /// Hold the present position with the PD loop, no force control.
    Hold,
    /// 0 V on every drive, drives disabled.
    DrivesOff,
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

    /// The strictest safe state of the set, if any fault.
    pub fn safe_state(self) -> Option<SafeState> {
        self.iter().map(Fault::safe_state).max()
    }
}

/// The first fault of a latch, with where and when.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultRecord {
    /// The fault.
    pub fault: Fault,
    /// Joint or axis it concerns, if one.
    pub index: Option<u8>,
    /// Controller time (s).
    pub time_s: f64,
    /// What the device driver said, when a device's error tripped it (stale, saturated,
    /// disconnected...): the cause is kept, not only the fault it became.
    pub cause: Option<kraken_hal::ErrorKind>,
}

/// Latched faults.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Supervisor {
    latched: FaultSet,
    first: Option<FaultRecord>,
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
        self.latched.0 |= 1 << fault as u8;
    }

    /// The latched faults.
    pub fn latched(&self) -> FaultSet {
        self.latched
    }

    /// The first fault since the last clear.
    pub fn first(&self) -> Option<FaultRecord> {
        self.first
    }

    /// Clear every latched fault (the caller checks that their causes are gone).
    pub fn clear(&mut self) {
        self.latched = FaultSet::EMPTY;
        self.first = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_latch_and_the_strictest_safe_state_wins() {
        let mut s = Supervisor::default();
        s.trip(Fault::Collision, None, 1.0);
        assert_eq!(s.latched().safe_state(), Some(SafeState::Hold));
        s.trip(Fault::EncoderJump, Some(1), 2.0);
        assert_eq!(s.latched().safe_state(), Some(SafeState::DrivesOff));
        assert_eq!(s.first().unwrap().fault, Fault::Collision);
        assert_eq!(s.first().unwrap().cause, None);
        assert_eq!(s.latched().iter().count(), 2);
        s.clear();
        assert!(s.latched().is_empty() && s.first().is_none());
    }
}
