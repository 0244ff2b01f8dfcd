//! A simulated gripper: a finger carriage of reflected mass `mass_kg` on a current-driven
//! motor (`newton_per_amp`, a current limit), viscous friction, end stops at 0 and
//! `max_width_m`, and optionally an object between the fingers (a spring of `stiffness`
//! from its width inwards). Stepped at 8 kHz like the arm, semi-implicitly (stable for
//! the stiff contact).

use crate::error::ErrorKind;
use crate::gripper::GripperMotor;

/// Something between the fingers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripObject {
    /// Its width across the fingers (m).
    pub width_m: f64,
    /// Its stiffness when squeezed (N/m).
    pub stiffness_n_m: f64,
}

/// The simulated gripper's build.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimGripperConfig {
    /// The carriage's mass reflected to the opening (kg).
    pub mass_kg: f64,
    /// Viscous friction on the opening (N·s/m).
    pub viscous_n_s_m: f64,
    /// Force on the opening per ampere (N/A).
    pub newton_per_amp: f64,
    /// The amplifier's current limit (A).
    pub max_current_a: f64,
    /// Widest opening (m).
    pub max_width_m: f64,
}

impl SimGripperConfig {
    /// An assumed electric ROV gripper: 0.5 kg carriage, 100 mm stroke, 20 N/A, 5 A (100 N
    /// of grip at most), 20 N·s/m of friction.
    pub const ROV: SimGripperConfig = SimGripperConfig {
        mass_kg: 0.5,
        viscous_n_s_m: 20.0,
        newton_per_amp: 20.0,
        max_current_a: 5.0,
        max_width_m: 0.1,
    };
}

/// The simulated gripper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimGripper {
    cfg: SimGripperConfig,
    width_m: f64,
    speed_m_s: f64,
    current_a: f64,
    object: Option<GripObject>,
}

const STEP_S: f64 = 1.0 / 8000.0;

impl SimGripper {
    /// A gripper open to `width_m` (clamped to its stroke), at rest, nothing held.
    pub fn new(cfg: SimGripperConfig, width_m: f64) -> Self {
        Self {
            cfg,
            width_m: width_m.clamp(0.0, cfg.max_width_m),
            speed_m_s: 0.0,
            current_a: 0.0,
            object: None,
        }
    }

    /// Place `object` between the fingers (or take it away).
    pub fn place(&mut self, object: Option<GripObject>) {
        self.object = object;
    }

    /// The opening (m).
    pub fn width_m(&self) -> f64 {
        self.width_m
    }

    /// The force the fingers squeeze the object with (N), 0 without contact.
    pub fn contact_force_n(&self) -> f64 {
        match self.object {
            Some(o) if self.width_m < o.width_m => o.stiffness_n_m * (o.width_m - self.width_m),
            _ => 0.0,
        }
    }

    /// Advance by `dt_s`.
    pub fn advance(&mut self, dt_s: f64) {
        let steps = libm::round(dt_s / STEP_S).max(1.0) as usize;
        let h = dt_s / steps as f64;
        for _ in 0..steps {
            let drive = self.cfg.newton_per_amp * self.current_a;
            // Semi-implicit in the friction and the contact's stiffness.
            let (k, x0) = match self.object {
                Some(o) if self.width_m < o.width_m => (o.stiffness_n_m, o.width_m),
                _ => (0.0, self.width_m),
            };
            let m = self.cfg.mass_kg;
            // m (v' - v) = h (drive - b v' - k (x + h v' - x0)), for v'.
            let force = drive + k * (x0 - self.width_m);
            let v = (m * self.speed_m_s + h * force) / (m + h * self.cfg.viscous_n_s_m + h * h * k);
            self.speed_m_s = v;
            self.width_m += h * v;
            if self.width_m <= 0.0 || self.width_m >= self.cfg.max_width_m {
                // An end stop: the carriage stops there.
                self.width_m = self.width_m.clamp(0.0, self.cfg.max_width_m);
                self.speed_m_s = 0.0;
            }
        }
    }
}

impl crate::error::ErrorType for SimGripper {
    type Error = ErrorKind;
}

impl GripperMotor for SimGripper {
    fn read_width_m(&mut self) -> Result<f64, ErrorKind> {
        Ok(self.width_m)
    }

    fn set_current_a(&mut self, amps: f64) -> Result<(), ErrorKind> {
        if !amps.is_finite() {
            return Err(ErrorKind::OutOfRange);
        }
        self.current_a = amps.clamp(-self.cfg.max_current_a, self.cfg.max_current_a);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A constant current on the free carriage: it reaches the terminal speed `F / b` of
    /// its friction (closed form of `m v' = F - b v`, after 10 time constants), stops at the
    /// end stop, and the amplifier's limit caps the current.
    #[test]
    fn the_free_carriage_reaches_its_terminal_speed_and_stops_at_the_end() {
        let cfg = SimGripperConfig::ROV;
        let mut g = SimGripper::new(cfg, 0.01);
        g.set_current_a(0.1).unwrap();
        let tau = cfg.mass_kg / cfg.viscous_n_s_m;
        let before = g.width_m();
        g.advance(10.0 * tau);
        let terminal = 0.1 * cfg.newton_per_amp / cfg.viscous_n_s_m;
        assert!((g.speed_m_s / terminal - 1.0).abs() < 1e-3, "{} vs {terminal}", g.speed_m_s);
        // Travelled: v_t (t - tau (1 - e^-10)).
        let travelled = terminal * (10.0 * tau - tau * (1.0 - (-10.0f64).exp()));
        assert!(((g.width_m() - before) / travelled - 1.0).abs() < 1e-3);
        g.advance(1.0);
        assert_eq!((g.width_m(), g.speed_m_s), (cfg.max_width_m, 0.0));
        g.set_current_a(100.0).unwrap();
        assert_eq!(g.current_a, cfg.max_current_a);
        assert_eq!(g.set_current_a(f64::NAN), Err(ErrorKind::OutOfRange));
    }
}
