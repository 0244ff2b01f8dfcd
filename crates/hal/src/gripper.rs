//! The gripper: one axis outside the arm chain, its fingers' opening (the width) read by an
//! encoder and driven by a current-commanded motor, so the grip force is the current's
//! (`kraken_control::gripper` closes the position loop and limits that current).

use crate::error::ErrorType;

/// A gripper's motor and encoder. Positive current opens the fingers; closing on an object
/// they squeeze it with `newton_per_amp * |current|`.
pub trait GripperMotor: ErrorType {
    /// The fingers' opening (m), 0 closed.
    ///
    /// # Errors
    /// The device's error; the width is then unknown.
    fn read_width_m(&mut self) -> Result<f64, Self::Error>;

    /// Command the motor current (A), held until the next command.
    ///
    /// # Errors
    /// The device's error (a non-finite current is refused as out of range).
    fn set_current_a(&mut self, amps: f64) -> Result<(), Self::Error>;
}
