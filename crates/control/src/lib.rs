//! The Kraken arm's 500 Hz cycle, `no_std` without allocation: joint state from encoders,
//! the external wrench from the base sensor, admittance, impedance, the inner PD loop,
//! trajectories and the safety supervisor, over the HAL traits.
#![no_std]

pub mod admittance;
pub mod cycle;
pub mod estimate;
pub mod external;
pub mod impedance;
pub mod safety;
pub mod trajectory;

pub use cycle::{Command, CommandError, Controller, ControllerConfig, CycleSample, Mode, Phase, UnknownMode};
pub use safety::{Fault, FaultSet, SafeState, Supervisor};
