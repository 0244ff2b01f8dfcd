//! The simulated arm's devices: [`SimSensor`], [`SimEncoders`] and [`SimDrives`] share one
//! `RefCell<SimArm<N>>` and borrow it only inside a call, as the Q8's encoders and DACs share
//! one card.

use super::error::SimError;
use super::plant::SimArm;
use crate::drive::{JointMask, MotorDrives, StopInput};
use crate::encoder::{EncoderScale, Encoders};
use crate::error::ErrorType;
use crate::ft::{FilterStage, ForceTorqueSensor, WrenchSample};
use core::cell::RefCell;

impl<const N: usize> SimArm<N> {
    /// The three device handles of a simulator kept in a `RefCell`.
    pub fn handles(cell: &RefCell<SimArm<N>>) -> (SimSensor<'_, N>, SimEncoders<'_, N>, SimDrives<'_, N>) {
        let (scales, filter) = {
            let arm = cell.borrow();
            (arm.config().encoders, arm.sensor_filter())
        };
        (SimSensor { arm: cell, filter }, SimEncoders { arm: cell, scales }, SimDrives { arm: cell })
    }
}

/// The simulated JR3.
#[derive(Debug)]
pub struct SimSensor<'a, const N: usize> {
    arm: &'a RefCell<SimArm<N>>,
    filter: FilterStage,
}

/// The simulated encoders.
#[derive(Debug)]
pub struct SimEncoders<'a, const N: usize> {
    arm: &'a RefCell<SimArm<N>>,
    scales: [EncoderScale; N],
}

/// The simulated drives.
#[derive(Debug)]
pub struct SimDrives<'a, const N: usize> {
    arm: &'a RefCell<SimArm<N>>,
}

impl<'a, const N: usize> SimEncoders<'a, N> {
    /// The same encoders read with other scales: what the software believes about sign,
    /// zero and resolution (the runtime's calibration), while the simulated hardware keeps
    /// counting with [`SimConfig::encoders`](super::SimConfig::encoders). A calibration that differs from the hardware
    /// then shows as wrong joint angles, as it would on the real arm.
    #[must_use]
    pub fn with_scales(self, scales: [EncoderScale; N]) -> Self {
        Self { scales, ..self }
    }
}

impl<const N: usize> ErrorType for SimSensor<'_, N> {
    type Error = SimError;
}
impl<const N: usize> ErrorType for SimEncoders<'_, N> {
    type Error = SimError;
}
impl<const N: usize> ErrorType for SimDrives<'_, N> {
    type Error = SimError;
}

impl<const N: usize> ForceTorqueSensor for SimSensor<'_, N> {
    fn read_wrench(&mut self) -> Result<WrenchSample, SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.read_sensor()
    }

    fn tare(&mut self) -> Result<(), SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.tare_sensor()
    }

    fn set_filter(&mut self, stage: FilterStage) -> Result<(), SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.set_sensor_filter(stage);
        self.filter = stage;
        Ok(())
    }

    fn filter(&self) -> FilterStage {
        self.filter
    }
}

impl<const N: usize> Encoders<N> for SimEncoders<'_, N> {
    fn read_counts(&mut self) -> Result<[i64; N], SimError> {
        Ok(self.arm.try_borrow().map_err(|_| SimError::Busy)?.encoder_counts())
    }

    fn scales(&self) -> &[EncoderScale; N] {
        &self.scales
    }
}

impl<const N: usize> MotorDrives<N> for SimDrives<'_, N> {
    fn enable(&mut self) -> Result<(), SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.enable_drives()
    }

    fn disable(&mut self) -> Result<(), SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.disable_drives();
        Ok(())
    }

    fn safe_stop(&mut self) {
        if let Ok(mut arm) = self.arm.try_borrow_mut() {
            arm.disable_drives();
        }
    }

    fn is_enabled(&self) -> bool {
        self.arm.try_borrow().map(|a| a.drives_enabled()).unwrap_or(false)
    }

    fn brakes_engaged(&self) -> bool {
        // A simulator borrowed elsewhere: "engaged", as the Q8's handle says (fail-safe).
        self.arm.try_borrow().map_or(true, |a| a.brakes_engaged())
    }

    fn stop_input(&mut self) -> Result<StopInput, SimError> {
        let pressed = self.arm.try_borrow().map_err(|_| SimError::Busy)?.estop_pressed();
        Ok(if pressed { StopInput::Pressed } else { StopInput::Released })
    }

    fn command_volts(&mut self, volts: &[f64; N]) -> Result<JointMask, SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.command(volts)
    }
}
