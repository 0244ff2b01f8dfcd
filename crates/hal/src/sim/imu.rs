//! The simulated IMU on the ROV: the world's base motion ([`BaseProfile`](super::world::BaseProfile))
//! as an accelerometer, a gyroscope and an attitude filter see it, with white noise and a
//! constant bias per axis.

use super::error::SimError;
use super::plant::SimArm;
use crate::error::ErrorType;
use crate::imu::{BaseMotionSensor, ImuSample};
use core::cell::RefCell;
use kraken_dynamics::Vec3;
use kraken_rng::Rng;

/// The simulated IMU's errors, per axis (base frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuModel {
    /// Accelerometer white noise (m/s², standard deviation per sample).
    pub accel_noise: f64,
    /// Accelerometer bias (m/s²).
    pub accel_bias: [f64; 3],
    /// Gyroscope white noise (rad/s).
    pub gyro_noise: f64,
    /// Gyroscope bias (rad/s).
    pub gyro_bias: [f64; 3],
    /// Attitude error (rad, standard deviation of the roll and pitch the gravity direction
    /// is given with).
    pub attitude_noise: f64,
    /// The water's velocity relative to the base from the vehicle's navigation (an INS
    /// aided by a DVL): `Some(noise)` with white noise of that standard deviation per axis
    /// (m/s), `None` when the vehicle has no such estimate.
    pub water_velocity_noise: Option<f64>,
    /// Output rate (Hz): a new sample (and counter value) this often in simulated time.
    pub rate_hz: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl ImuModel {
    /// A MEMS AHRS at 1 kHz (Xsens MTi-class): 0.01 m/s² and 0.002 rad/s noise per
    /// sample, 0.02 m/s² and 0.001 rad/s bias, 0.2° attitude; no velocity.
    pub const MEMS: ImuModel = ImuModel {
        accel_noise: 0.01,
        accel_bias: [0.02, -0.015, 0.01],
        gyro_noise: 0.002,
        gyro_bias: [0.001, -0.0008, 0.0005],
        attitude_noise: 0.0035,
        water_velocity_noise: None,
        rate_hz: 1000.0,
        seed: 7,
    };

    /// The same MEMS IMU inside the ROV's INS aided by a DVL, which gives the base's
    /// velocity through the water with 0.01 m/s noise.
    pub const MEMS_DVL: ImuModel = ImuModel { water_velocity_noise: Some(0.01), ..ImuModel::MEMS };

    /// A perfect IMU with the water's velocity (tests of the model alone).
    pub const IDEAL: ImuModel = ImuModel {
        accel_noise: 0.0,
        accel_bias: [0.0; 3],
        gyro_noise: 0.0,
        gyro_bias: [0.0; 3],
        attitude_noise: 0.0,
        water_velocity_noise: Some(0.0),
        rate_hz: 1000.0,
        seed: 0,
    };
}

/// The simulated IMU, a handle on the simulator like [`SimSensor`](super::SimSensor). Its
/// samples are a function of simulated time: the counter is the sample index at
/// [`ImuModel::rate_hz`], and each sample's noise is drawn from a generator seeded by it,
/// so two reads of one sample agree (as a real IMU's register does) and any number of
/// handles read the same IMU.
#[derive(Debug)]
pub struct SimImu<'a, const N: usize> {
    arm: &'a RefCell<SimArm<N>>,
    model: ImuModel,
}

impl<const N: usize> SimArm<N> {
    /// An IMU on the simulated base with the errors of `model`.
    pub fn imu(cell: &RefCell<SimArm<N>>, model: ImuModel) -> SimImu<'_, N> {
        SimImu { arm: cell, model }
    }
}

impl<const N: usize> ErrorType for SimImu<'_, N> {
    type Error = SimError;
}

impl<const N: usize> BaseMotionSensor for SimImu<'_, N> {
    fn read_motion(&mut self) -> Result<ImuSample, SimError> {
        let m = self.model;
        let (truth, counter) = {
            let arm = self.arm.try_borrow().map_err(|_| SimError::Busy)?;
            let index = libm::floor(arm.time_s() * m.rate_hz);
            let t = index / m.rate_hz;
            (arm.config().world.base_motion(t), index as u64)
        };
        let mut rng = Rng::new(m.seed ^ counter.wrapping_mul(0xD1B5_4A32_D192_ED03));
        let mut noisy = |v: Vec3, std: f64, bias: [f64; 3]| -> [f64; 3] {
            core::array::from_fn(|k| v[k] + bias[k] + std * rng.normal())
        };
        let specific_force = noisy(truth.linear_acceleration - truth.gravity, m.accel_noise, m.accel_bias);
        let angular_rate = noisy(truth.angular_velocity, m.gyro_noise, m.gyro_bias);
        let water = m.water_velocity_noise.map(|std| noisy(truth.water_velocity, std, [0.0; 3]));
        // The attitude filter's gravity: the true direction tilted by a small error.
        let [tx, ty, _] = noisy(Vec3::zeros(), m.attitude_noise, [0.0; 3]);
        let gravity = truth.gravity + Vec3::new(tx, ty, 0.0).cross(&truth.gravity);
        Ok(ImuSample {
            specific_force,
            angular_rate,
            gravity: [gravity.x, gravity.y, gravity.z],
            water_velocity: water,
            // The sample index, wrapping as a 32-bit device counter does.
            counter: counter as u32,
        })
    }
}
