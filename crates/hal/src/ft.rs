//! Six-axis force/torque sensors.

use crate::error::{ErrorKind, ErrorType};

/// A set of the six axes `[Fx, Fy, Fz, Mx, My, Mz]`, bit `i` for axis `i` (the JR3 bit
/// order: fx 0x01 ... mz 0x20).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct AxisMask(pub u8);

impl AxisMask {
    /// No axis.
    pub const NONE: AxisMask = AxisMask(0);
    /// All six axes.
    pub const ALL: AxisMask = AxisMask(0x3f);

    /// True if no axis is set.
    pub fn is_empty(self) -> bool {
        self.0 & 0x3f == 0
    }

    /// True if axis `i` (0..6) is set.
    pub fn contains(self, i: usize) -> bool {
        i < 6 && self.0 & (1 << i) != 0
    }

    /// This set with axis `i` added.
    #[must_use]
    pub fn with(self, i: usize) -> Self {
        if i < 6 { Self(self.0 | (1 << i)) } else { self }
    }
}

/// Status flags of a sensor reading beyond per-axis saturation (the JR3 `errors` word bits
/// above the axes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct StatusFlags(pub u16);

impl StatusFlags {
    /// DSP memory error.
    pub const MEMORY_ERROR: u16 = 0x0400;
    /// The sensor head was changed since the last reset.
    pub const SENSOR_CHANGE: u16 = 0x0800;
    /// The DSP is busy (about 4 ms) and the data are not current.
    pub const SYSTEM_BUSY: u16 = 0x1000;
    /// The sensor's calibration checksum is bad.
    pub const CAL_CRC_BAD: u16 = 0x2000;
    /// Second watchdog: the sensor data link failed.
    pub const WATCHDOG2: u16 = 0x4000;
    /// Watchdog: the sensor stopped sending data.
    pub const WATCHDOG: u16 = 0x8000;

    /// True if `flag` is set.
    pub fn contains(self, flag: u16) -> bool {
        self.0 & flag == flag
    }
}

/// What the sensor says about one reading.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct SensorStatus {
    /// Axes at or past full scale: their value is not a measurement.
    pub saturated: AxisMask,
    /// Axes near full scale (a warning).
    pub near_saturation: AxisMask,
    /// Other flags.
    pub flags: StatusFlags,
}

impl SensorStatus {
    /// The fault this status amounts to, if any: a device fault (watchdogs, memory,
    /// checksum), busy, or saturation. Near-saturation and a sensor change are warnings.
    pub fn fault(&self) -> Option<ErrorKind> {
        let f = self.flags;
        if f.contains(StatusFlags::WATCHDOG)
            || f.contains(StatusFlags::WATCHDOG2)
            || f.contains(StatusFlags::MEMORY_ERROR)
            || f.contains(StatusFlags::CAL_CRC_BAD)
        {
            Some(ErrorKind::DeviceFault)
        } else if f.contains(StatusFlags::SYSTEM_BUSY) {
            Some(ErrorKind::Busy)
        } else if !self.saturated.is_empty() {
            Some(ErrorKind::Saturated)
        } else {
            None
        }
    }
}

/// One reading of a six-axis sensor.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WrenchSample {
    /// `[Fx, Fy, Fz, Mx, My, Mz]` (N, N·m) in the sensor frame, about its origin: the
    /// wrench the **load exerts on the sensor** (the JR3 convention). For a sensor under
    /// the arm this is minus the wrench the base exerts on the arm.
    pub wrench_sensor: [f64; 6],
    /// The sensor's sample counter for the selected filter (wraps at 2^16 on a JR3).
    pub counter: u16,
    /// Saturation and fault flags.
    pub status: SensorStatus,
}

/// Counts consecutive reads that found a sensor's sample counter unchanged: the one stale
/// check of the JR3 driver and the simulated sensor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StaleWatch {
    last: Option<u16>,
    unchanged: u32,
}

/// The sample counter stopped: more reads found it unchanged than [`StaleWatch::note`] allows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StaleCounter {
    /// Consecutive reads that found the counter unchanged (the first read of a value is not
    /// one of them).
    pub reads: u32,
}

impl StaleWatch {
    /// A watch that has seen no counter yet.
    pub const fn new() -> Self {
        Self { last: None, unchanged: 0 }
    }

    /// Note a read that found `counter`: up to `stale_reads` consecutive reads may find it
    /// unchanged, one more is stale (and so is every further one until it moves).
    ///
    /// # Errors
    /// [`StaleCounter`] with the number of consecutive unchanged reads.
    pub fn note(&mut self, counter: u16, stale_reads: u32) -> Result<(), StaleCounter> {
        if self.last == Some(counter) {
            self.unchanged = self.unchanged.saturating_add(1);
        } else {
            self.last = Some(counter);
            self.unchanged = 0;
        }
        if self.unchanged > stale_reads { Err(StaleCounter { reads: self.unchanged }) } else { Ok(()) }
    }
}

/// The JR3 filter cascade: F0 is unfiltered (8 kHz), each next stage a low pass at a
/// quarter of the previous cut-off, with a delay of about one over its cut-off
/// (thesis Table 3.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum FilterStage {
    /// Unfiltered, 8 kHz.
    F0 = 0,
    /// 500 Hz.
    F1 = 1,
    /// 125 Hz.
    #[default]
    F2 = 2,
    /// 31.25 Hz.
    F3 = 3,
    /// 7.81 Hz.
    F4 = 4,
    /// 1.95 Hz.
    F5 = 5,
    /// 0.49 Hz.
    F6 = 6,
}

impl FilterStage {
    /// All stages, F0 first.
    pub const ALL: [FilterStage; 7] = [Self::F0, Self::F1, Self::F2, Self::F3, Self::F4, Self::F5, Self::F6];

    /// Stage from its index 0..=6.
    pub fn from_index(i: u8) -> Option<Self> {
        Self::ALL.get(i as usize).copied()
    }

    /// Index 0..=6.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The stage's name, `"F0"` to `"F6"`.
    pub fn name(self) -> &'static str {
        ["F0", "F1", "F2", "F3", "F4", "F5", "F6"][self.index()]
    }

    /// The stage named `"F0"` to `"F6"` (also lower case), as configuration files spell it.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name().eq_ignore_ascii_case(name))
    }

    /// Nominal cut-off frequency (Hz): 8000 for F0, then 500 / 4^(k-1).
    pub fn cutoff_hz(self) -> f64 {
        match self {
            Self::F0 => 8000.0,
            s => 500.0 / libm::pow(4.0, f64::from(s as u8 - 1)),
        }
    }

    /// Nominal delay (s): about one over the cut-off (thesis eq. 3.1), none for F0.
    pub fn delay_s(self) -> f64 {
        match self {
            Self::F0 => 0.0,
            s => 1.0 / s.cutoff_hz(),
        }
    }
}

/// A six-axis force/torque sensor.
///
/// Reads do not block: they return the newest sample. Saturation and device flags come
/// back in [`WrenchSample::status`] with the data, for the cycle's supervisor to judge; an
/// `Err` means no usable sample at all (disconnected, stale, not started).
pub trait ForceTorqueSensor: ErrorType {
    /// The newest sample.
    ///
    /// # Errors
    /// The driver's error, of kind [`ErrorKind::Stale`] when the sample counter has not
    /// advanced for longer than the driver allows, [`ErrorKind::Disconnected`],
    /// [`ErrorKind::NotReady`], ...
    fn read_wrench(&mut self) -> Result<WrenchSample, Self::Error>;

    /// Zero the sensor at its present load (hardware offsets, if the device has them).
    ///
    /// # Errors
    /// [`ErrorKind::Timeout`] if the device does not confirm within its bound.
    fn tare(&mut self) -> Result<(), Self::Error>;

    /// Choose the filter stage that [`ForceTorqueSensor::read_wrench`] reports.
    ///
    /// # Errors
    /// The driver's error.
    fn set_filter(&mut self, stage: FilterStage) -> Result<(), Self::Error>;

    /// The filter stage in use.
    fn filter(&self) -> FilterStage;
}

impl<T: ForceTorqueSensor + ?Sized> ForceTorqueSensor for &mut T {
    fn read_wrench(&mut self) -> Result<WrenchSample, Self::Error> {
        (**self).read_wrench()
    }
    fn tare(&mut self) -> Result<(), Self::Error> {
        (**self).tare()
    }
    fn set_filter(&mut self, stage: FilterStage) -> Result<(), Self::Error> {
        (**self).set_filter(stage)
    }
    fn filter(&self) -> FilterStage {
        (**self).filter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_watch_allows_stale_reads_repeats_then_reports_each_further_one() {
        let mut w = StaleWatch::new();
        // The first read of a value and two repeats pass; the third and fourth repeat do not.
        let got: [Result<(), StaleCounter>; 5] = core::array::from_fn(|_| w.note(7, 2));
        assert_eq!(
            got,
            [Ok(()), Ok(()), Ok(()), Err(StaleCounter { reads: 3 }), Err(StaleCounter { reads: 4 })]
        );
        // A new value starts the count again, whatever the old one was.
        assert_eq!(w.note(8, 2), Ok(()));
        assert_eq!(
            (w.note(8, 2), w.note(8, 2), w.note(8, 2)),
            (Ok(()), Ok(()), Err(StaleCounter { reads: 3 }))
        );
    }

    #[test]
    fn stale_watch_with_no_repeats_allowed_and_across_the_counter_wrap() {
        let mut w = StaleWatch::default();
        assert_eq!(w.note(u16::MAX, 0), Ok(()));
        assert_eq!(w.note(u16::MAX, 0), Err(StaleCounter { reads: 1 }));
        // Wrapping to 0 is a new sample.
        assert_eq!(w.note(0, 0), Ok(()));
        assert_eq!(w.note(1, 0), Ok(()));
        // A fresh watch takes any first value, 0 included.
        w = StaleWatch::new();
        assert_eq!(w.note(1, 0), Ok(()));
    }
}
