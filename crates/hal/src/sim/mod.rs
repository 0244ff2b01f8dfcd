//! The simulated arm: the same traits as the JR3 and Q8, backed by the real dynamics, so the
//! control cycle cannot tell them apart. The embedded default.
//!
//! One [`SimArm`] holds the plant, the motors and drives, the JR3 model and the world (in
//! water when its chain is: the plant integrates the model's own hydrodynamics). The
//! cycle sees it through three handles ([`SimSensor`], [`SimEncoders`], [`SimDrives`]), and
//! on a moving base a fourth ([`SimImu`], [`SimArm::imu`]), that
//! share it through a `RefCell` (no allocation), exactly as the Q8's encoders and DACs share
//! one card. Time moves only when the runtime calls [`SimArm::advance`]: in real time after
//! each deadline, or as fast as possible.
//!
//! Each internal step is one JR3 sample (8 kHz): the world's forces are evaluated, the motor
//! torques follow the drives' current loops, friction acts, and the state advances by one
//! classic Runge-Kutta step of the forward dynamics (with the rotor inertias reflected
//! through the gear added to the mass matrix). The sensor then samples the true base wrench
//! at that step, adds bias, noise and saturation, and feeds the F0-F6 cascade.
//!
//! Power and stop 0 as on the real arm: fail-safe brakes lock the joints while the drives
//! are not enabled (an ideal brake: at once, no slip); a disabled amplifier delivers no
//! torque; the E-stop input ([`SimArm::set_estop`], [`Fault::EStop`]); and the drives'
//! watchdog, which drops enable and applies the brakes when commands stop for
//! [`SimConfig::watchdog_timeout_s`] (the hardware's answer to a killed loop).

mod error;
mod faults;
pub mod filter;
pub mod gripper;
mod handles;
mod imu;
mod models;
mod plant;
mod truth;
pub mod world;

pub use error::SimError;
pub use faults::{Fault, FaultEvent, MAX_FAULTS};
pub use gripper::{GripObject, SimGripper, SimGripperConfig};
pub use handles::{SimDrives, SimEncoders, SimSensor};
pub use imu::{ImuModel, SimImu};
pub use models::{JointEffects, MotorModel, SensorModel, SimConfig};
pub use plant::SimArm;
pub use truth::{
    COGGING_CYCLES_PER_REV, STRIBECK_VELOCITY_RAD_S, Truth, TruthRanges, TruthTerms, UnknownTerm,
};
