//! The gripper's law: one axis outside the arm chain ([`kraken_hal::GripperMotor`]).
//!
//! Open or close by position: a PD on the fingers' opening through the motor current,
//! within the amplifier's limit. Grip by force: the same PD on a set-point that closes at
//! `close_speed_m_s`, the current limited to `force / newton_per_amp`; the object stops the
//! fingers, the set-point goes on closing, and the current saturates at the limit: they
//! squeeze it with that force (the current is the force: no force sensor in the fingers).
//! The grip is *holding* once the fingers have stopped on something, not on each other, at
//! the current limit. Stepped beside the arm's cycle (its own device, its own period), no
//! allocation.

use kraken_hal::GripperMotor;

/// The gripper's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperConfig {
    /// Position gain (A per m of opening error).
    pub kp_a_per_m: f64,
    /// Rate gain (A per m/s).
    pub kd_a_s_per_m: f64,
    /// Force on the opening per ampere (N/A).
    pub newton_per_amp: f64,
    /// The amplifier's current limit (A): also the strongest grip.
    pub max_current_a: f64,
    /// Widest opening a command may ask (m).
    pub max_width_m: f64,
    /// Below this opening the fingers have met each other, not an object (m).
    pub closed_width_m: f64,
    /// Below this speed the fingers count as stopped (m/s).
    pub rest_speed_m_s: f64,
    /// The speed a grip closes at until the fingers meet the object (m/s).
    pub close_speed_m_s: f64,
}

impl GripperConfig {
    /// For [`kraken_hal::sim::SimGripperConfig::ROV`]: 100 mm stroke, 20 N/A, 5 A (100 N),
    /// a position loop of 16 Hz on its 0.5 kg carriage, critically damped with its friction.
    pub const ROV: GripperConfig = GripperConfig {
        kp_a_per_m: 250.0,
        kd_a_s_per_m: 4.0,
        newton_per_amp: 20.0,
        max_current_a: 5.0,
        max_width_m: 0.1,
        closed_width_m: 0.002,
        rest_speed_m_s: 0.002,
        close_speed_m_s: 0.05,
    };
}

/// What the gripper is asked to do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GripperGoal {
    /// Move the fingers to this opening (m): open, or close on nothing.
    Width(f64),
    /// Close on what is between the fingers and squeeze it with this force (N).
    Grip(f64),
    /// No current (the fingers free).
    Release,
}

/// Why a gripper command or reading was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GripperError {
    /// An opening outside `0..=max_width_m` or not finite (m).
    Width(f64),
    /// A grip force not above zero, past the current limit's, or not finite (N).
    Force(f64),
    /// The settings are not physical (a gain or limit negative, zero or not finite).
    Config,
    /// The width could not be read, or is not a number: no current is commanded.
    Reading,
    /// The device refused the current commanded (its error's kind).
    Device(kraken_hal::ErrorKind),
}

impl core::error::Error for GripperError {}

impl core::fmt::Display for GripperError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Width(w) => write!(f, "gripper opening {w} m is outside its stroke"),
            Self::Force(n) => {
                write!(f, "grip force {n} N: must be above 0 and within the motor's current limit")
            }
            Self::Config => f.write_str("gripper settings: every gain and limit must be a positive number"),
            Self::Reading => {
                f.write_str("gripper: its opening could not be read; the motor is left without current")
            }
            Self::Device(kind) => write!(f, "gripper: the motor refused its current ({kind})"),
        }
    }
}

/// The gripper's state after a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperStatus {
    /// The opening (m).
    pub width_m: f64,
    /// Its rate (m/s), from the last two readings.
    pub speed_m_s: f64,
    /// The current commanded (A).
    pub current_a: f64,
    /// The grip force the current makes (N), positive squeezing.
    pub grip_force_n: f64,
    /// Gripping something: stopped on it, not on the other finger, at the force asked.
    pub holding: bool,
}

/// The gripper's law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperLaw {
    cfg: GripperConfig,
    goal: GripperGoal,
    /// A grip's closing set-point (m).
    grip_target: f64,
    last_width: Option<f64>,
    status: GripperStatus,
}

impl GripperLaw {
    /// A law released (no current) until its first goal.
    ///
    /// # Errors
    /// [`GripperError::Config`] for settings that are not positive numbers.
    pub fn new(cfg: GripperConfig) -> Result<Self, GripperError> {
        let positive = [
            cfg.kp_a_per_m,
            cfg.newton_per_amp,
            cfg.max_current_a,
            cfg.max_width_m,
            cfg.rest_speed_m_s,
            cfg.close_speed_m_s,
        ];
        let ok = positive.iter().all(|v| v.is_finite() && *v > 0.0)
            && cfg.kd_a_s_per_m.is_finite()
            && cfg.kd_a_s_per_m >= 0.0
            && (0.0..cfg.max_width_m).contains(&cfg.closed_width_m);
        if !ok {
            return Err(GripperError::Config);
        }
        let status =
            GripperStatus { width_m: 0.0, speed_m_s: 0.0, current_a: 0.0, grip_force_n: 0.0, holding: false };
        Ok(Self { cfg, goal: GripperGoal::Release, grip_target: 0.0, last_width: None, status })
    }

    /// The strongest grip (N): the current limit's force.
    pub fn max_force_n(&self) -> f64 {
        self.cfg.newton_per_amp * self.cfg.max_current_a
    }

    /// A new goal, checked first (nothing changes on an error).
    ///
    /// # Errors
    /// [`GripperError::Width`], [`GripperError::Force`].
    pub fn command(&mut self, goal: GripperGoal) -> Result<(), GripperError> {
        match goal {
            GripperGoal::Width(w) if !(w.is_finite() && (0.0..=self.cfg.max_width_m).contains(&w)) => {
                return Err(GripperError::Width(w));
            }
            GripperGoal::Grip(f) if !(f.is_finite() && f > 0.0 && f <= self.max_force_n()) => {
                return Err(GripperError::Force(f));
            }
            _ => {}
        }
        if matches!(goal, GripperGoal::Grip(_)) && !matches!(self.goal, GripperGoal::Grip(_)) {
            // The closing starts from where the fingers are (at the next reading if none
            // was read yet).
            self.grip_target = self.last_width.unwrap_or(f64::NAN);
        }
        self.goal = goal;
        Ok(())
    }

    /// The goal in force.
    pub fn goal(&self) -> GripperGoal {
        self.goal
    }

    /// The state after the last step.
    pub fn status(&self) -> GripperStatus {
        self.status
    }

    /// One step of `dt_s`: read the opening, command the current.
    ///
    /// # Errors
    /// [`GripperError::Reading`] when the opening cannot be read or is not finite (the
    /// motor is then told zero current); [`GripperError::Device`] when the device refuses
    /// the current.
    pub fn step<G: GripperMotor>(
        &mut self,
        gripper: &mut G,
        dt_s: f64,
    ) -> Result<GripperStatus, GripperError> {
        let width = match gripper.read_width_m() {
            Ok(w) if w.is_finite() => w,
            _ => {
                let _ = gripper.set_current_a(0.0);
                self.last_width = None;
                self.status.current_a = 0.0;
                self.status.grip_force_n = 0.0;
                self.status.holding = false;
                return Err(GripperError::Reading);
            }
        };
        let speed = self.last_width.map_or(0.0, |w| (width - w) / dt_s);
        self.last_width = Some(width);
        let c = &self.cfg;
        let pd = |target: f64| c.kp_a_per_m * (target - width) - c.kd_a_s_per_m * speed;
        let (current, limit) = match self.goal {
            GripperGoal::Width(w) => (pd(w), c.max_current_a),
            // The set-point closes at the closing speed, the current limited to the grip's.
            GripperGoal::Grip(f) => {
                let from = if self.grip_target.is_nan() { width } else { self.grip_target };
                self.grip_target = (from - c.close_speed_m_s * dt_s).max(0.0);
                let target = self.grip_target;
                let pd = |target: f64| c.kp_a_per_m * (target - width) - c.kd_a_s_per_m * speed;
                (pd(target), f / c.newton_per_amp)
            }
            GripperGoal::Release => (0.0, 0.0),
        };
        let current = current.clamp(-limit, limit);
        if let Err(e) = gripper.set_current_a(current) {
            // What the motor does now is unknown: no grip is reported.
            self.status.holding = false;
            return Err(GripperError::Device(kraken_hal::Error::kind(&e)));
        }
        let holding = matches!(self.goal, GripperGoal::Grip(_))
            && speed.abs() < c.rest_speed_m_s
            && width > c.closed_width_m
            && current <= -0.95 * limit;
        self.status = GripperStatus {
            width_m: width,
            speed_m_s: speed,
            current_a: current,
            grip_force_n: -current * c.newton_per_amp,
            holding,
        };
        Ok(self.status)
    }
}
