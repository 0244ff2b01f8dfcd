//! The moving base: an IMU on the ROV at the arm's base, so the cycle can subtract the
//! base's own motion from the force sensor's reading (`kraken_control::base_motion` turns
//! its samples into the dynamics' `BaseMotion`).

use crate::error::ErrorType;

/// One IMU reading in the base (sensor) frame, at the base origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Specific force (m/s²): the acceleration of the base origin less gravity, what an
    /// accelerometer reads (at rest with z up, `(0, 0, +9.81)`).
    pub specific_force: [f64; 3],
    /// Angular rate of the base (rad/s).
    pub angular_rate: [f64; 3],
    /// Gravity in the base frame (m/s²) from the IMU's attitude estimate (an AHRS's roll
    /// and pitch); at rest with z up, `(0, 0, -9.81)`.
    pub gravity: [f64; 3],
    /// Velocity of the water relative to the base (m/s), when the vehicle's navigation
    /// knows it (an INS aided by a DVL: minus the base's velocity through the water);
    /// `None` when it does not: the model then takes the water as moving with the base,
    /// and the drag and added-mass forces of the base's own motion stay unexplained.
    pub water_velocity: Option<[f64; 3]>,
    /// Advances with every new sample (a repeated value is a stale IMU).
    pub counter: u32,
}

/// An IMU that measures the base's motion.
pub trait BaseMotionSensor: ErrorType {
    /// The latest sample; never blocks for longer than one period.
    ///
    /// # Errors
    /// The device's error (disconnected, stale, a device fault).
    fn read_motion(&mut self) -> Result<ImuSample, Self::Error>;
}
