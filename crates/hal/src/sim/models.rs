//! What the simulated arm is made of: motors with their drives, the JR3, and the whole
//! configuration.

use super::faults::{FaultEvent, MAX_FAULTS};
use super::world::World;
use crate::drive::DriveModel;
use crate::encoder::EncoderScale;
use kraken_dynamics::{Chain, Pose};

/// A motor with its drive (thesis Table 3.2 for the defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorModel {
    /// Volts to torque.
    pub drive: DriveModel,
    /// Rotor inertia reflected to the output through the gear (kg·m²): 0.029 for the FHA-8C-100.
    pub rotor_inertia: f64,
    /// Output speed at which the drive runs out of voltage (rad/s): 60 rpm for the FHA-8C-100.
    pub max_speed_rad_s: f64,
    /// Current-loop time constant (s), `L / R` = 0.22 mH / 0.54 Ohm for the FHA-8C.
    pub time_constant_s: f64,
}

impl MotorModel {
    /// FHA-8C-100 with an SC-610 drive.
    pub const FHA8C_100: MotorModel = MotorModel {
        drive: DriveModel::SC610_FHA8C,
        rotor_inertia: 0.029,
        max_speed_rad_s: core::f64::consts::TAU,
        time_constant_s: 0.22e-3 / 0.54,
    };

    /// Torque the motor can give towards `tau` at speed `qd`: full torque up to 80 % of the
    /// top speed, then falling linearly to zero at the top speed when driving with the motion
    /// (the back-EMF eats the drive's voltage); braking is not limited. **Modelled**.
    pub fn available(&self, tau: f64, qd: f64) -> f64 {
        if tau * qd <= 0.0 {
            return tau;
        }
        let knee = 0.8 * self.max_speed_rad_s;
        let scale = ((self.max_speed_rad_s - qd.abs()) / (self.max_speed_rad_s - knee)).clamp(0.0, 1.0);
        tau * scale
    }
}

/// The JR3 as the simulator sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// Pose of the sensor frame in the base frame (the thesis: identical).
    pub sensor_in_base: Pose,
    /// Constant offset added to every axis (N, N·m): no JR3 is ever perfectly tared.
    pub bias: [f64; 6],
    /// Standard deviation of white noise per axis at 8 kHz (N, N·m).
    pub noise_std: [f64; 6],
    /// Full scale per axis (N, N·m): readings clip there and report saturation.
    pub full_scale: [f64; 6],
}

impl SensorModel {
    /// A JR3 of 400 N / 800 N (z) and 60 N·m full scale at the base of the lab arm (the
    /// joint-1 motor's 44.8 N·m reaction must fit), with a few newtons of bias and noise of a
    /// few hundredths. **Assumed** values.
    pub const LAB: SensorModel = SensorModel {
        sensor_in_base: Pose::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.0),
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
                1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
            )),
        ),
        bias: [1.5, -0.8, 3.0, 0.12, -0.05, 0.02],
        noise_std: [0.05, 0.05, 0.08, 0.004, 0.004, 0.003],
        full_scale: [400.0, 400.0, 800.0, 60.0, 60.0, 60.0],
    };
}

/// What a joint does that the model has no term for (a simulated arm's truth,
/// [`super::Truth`]); [`JointEffects::NONE`] for the model's own joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointEffects {
    /// Stribeck rise (N·m): the breakaway torque at rest exceeds the Coulomb level by this,
    /// fading as `exp(-(qd / v_s)²)`.
    pub stribeck_rise_nm: f64,
    /// Stribeck velocity `v_s` (rad/s); positive where the rise is.
    pub stribeck_velocity_rad_s: f64,
    /// Position ripple amplitude (N·m): the joint feels `A sin(n q + phase)` whatever it
    /// does (the harmonic drive's torque ripple).
    pub cogging_nm: f64,
    /// Ripple cycles per output turn `n`.
    pub cogging_cycles_per_rev: f64,
    /// Ripple phase (rad).
    pub cogging_phase_rad: f64,
}

impl JointEffects {
    /// None: the model's joint.
    pub const NONE: JointEffects = JointEffects {
        stribeck_rise_nm: 0.0,
        stribeck_velocity_rad_s: 0.0,
        cogging_nm: 0.0,
        cogging_cycles_per_rev: 0.0,
        cogging_phase_rad: 0.0,
    };

    /// The Stribeck rise's torque against the motion at `qd` (N·m), with the plant's
    /// Coulomb smoothing `eps`: friction, so off with [`SimConfig::friction`].
    pub fn stribeck(&self, qd: f64, eps: f64) -> f64 {
        if self.stribeck_rise_nm == 0.0 || self.stribeck_velocity_rad_s <= 0.0 {
            return 0.0;
        }
        let x = qd / self.stribeck_velocity_rad_s;
        self.stribeck_rise_nm * libm::exp(-x * x) * libm::tanh(qd / eps)
    }

    /// The ripple's torque taken from the joint at `q` (N·m): conservative, the slope of
    /// [`JointEffects::ripple_energy`].
    pub fn ripple(&self, q: f64) -> f64 {
        if self.cogging_nm == 0.0 {
            return 0.0;
        }
        self.cogging_nm * libm::sin(self.cogging_cycles_per_rev * q + self.cogging_phase_rad)
    }

    /// The ripple's potential energy at `q` (J): `-(A / n) cos(n q + phase)`.
    pub fn ripple_energy(&self, q: f64) -> f64 {
        if self.cogging_nm == 0.0 || self.cogging_cycles_per_rev == 0.0 {
            return 0.0;
        }
        -self.cogging_nm / self.cogging_cycles_per_rev
            * libm::cos(self.cogging_cycles_per_rev * q + self.cogging_phase_rad)
    }
}

/// Everything the simulated arm is made of.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig<const N: usize> {
    /// The rigid-body plant.
    pub chain: Chain<N>,
    /// Motors and drives.
    pub motors: [MotorModel; N],
    /// Joint friction from the chain's [`kraken_dynamics::Friction`] (off: frictionless).
    pub friction: bool,
    /// Velocity (rad/s) below which Coulomb friction is smoothed (`tanh(qd / v)`).
    pub coulomb_smoothing_rad_s: f64,
    /// What each joint does beyond the chain's friction (none for the model's arm).
    pub joint_effects: [JointEffects; N],
    /// Encoder scales.
    pub encoders: [EncoderScale; N],
    /// The JR3.
    pub sensor: SensorModel,
    /// Reads without a new sample before the sensor reports stale.
    pub stale_reads: u32,
    /// The world.
    pub world: World,
    /// Scripted faults.
    pub faults: [Option<FaultEvent>; MAX_FAULTS],
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Joint positions at time 0 (rad); the arm starts at rest.
    pub initial_q: [f64; N],
    /// The joints have fail-safe brakes: applied whenever the drives are not enabled (the
    /// joints locked), released by enabling. Off: the joints are free when unpowered.
    pub brakes: bool,
    /// The drives' watchdog (s): enabled drives that get no command for this long disable
    /// themselves and apply the brakes, as the Q8's does when the loop dies. Positive;
    /// `f64::INFINITY` turns it off.
    pub watchdog_timeout_s: f64,
}

impl<const N: usize> SimConfig<N> {
    /// A chain with FHA-8C-100 motors, SC-610 drives, its own friction, 800 000
    /// counts/rev encoders and the lab JR3, at rest at `q = 0`, in air; brakes on the joints
    /// and the Q8's watchdog (three periods at 500 Hz, 6 ms).
    pub fn new(chain: Chain<N>) -> Self {
        Self {
            chain,
            motors: [MotorModel::FHA8C_100; N],
            friction: true,
            coulomb_smoothing_rad_s: 0.01,
            joint_effects: [JointEffects::NONE; N],
            encoders: [EncoderScale::FHA8C_100; N],
            sensor: SensorModel::LAB,
            stale_reads: 4,
            world: World::EMPTY,
            faults: [None; MAX_FAULTS],
            seed: 1,
            initial_q: [0.0; N],
            brakes: true,
            watchdog_timeout_s: 0.006,
        }
    }
}
