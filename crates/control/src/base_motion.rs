//! The moving base from its IMU: the ROV's motion at the arm's base as the dynamics'
//! [`BaseMotion`], so the model the cycle subtracts from the base sensor holds the base's
//! own acceleration and rotation (and the tilted gravity) as well as the arm's.
//!
//! Filtering matches the joints': the angular rate is integrated to an angle and tracked by
//! the same g-h-k tracker ([`JointEstimator`]) at the model's bandwidth, which gives the
//! rate and the angular acceleration with the lag the joints' model terms have; the
//! specific force and the gravity direction pass a two-pole low-pass at that bandwidth.
//! The water's velocity relative to the base is the vehicle navigation's (an INS aided by
//! a DVL) when the sample has it, else taken as zero: the drag and added-mass forces of the
//! base's own motion through the water are then not in the model (an IMU alone cannot
//! give a drift-free velocity). Every sample is checked: finite, the counter advancing,
//! gravity of plausible magnitude (an attitude filter that lost itself), accelerations and
//! rates an ROV can have.

use crate::estimate::JointEstimator;
use kraken_dynamics::{BaseMotion, GRAVITY_EARTH, Vec3};
use kraken_hal::ErrorKind;
use kraken_hal::imu::ImuSample;
use kraken_hal::lowpass::TwoPole;

/// Limits of a plausible IMU sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseMotionConfig {
    /// Reads in a row that may find the counter unchanged before the IMU is stale.
    pub stale_reads: u32,
    /// Largest departure of the gravity's magnitude from 9.81 m/s² (m/s²).
    pub gravity_tolerance: f64,
    /// Largest specific force (m/s²) a sample may read (an ROV's motions are under 1 g).
    pub max_specific_force: f64,
    /// Largest angular rate (rad/s).
    pub max_angular_rate: f64,
}

impl BaseMotionConfig {
    /// An ROV: 2 stale reads, gravity within 1 m/s², specific force under 30 m/s², rates
    /// under 3 rad/s.
    pub const ROV: BaseMotionConfig = BaseMotionConfig {
        stale_reads: 2,
        gravity_tolerance: 1.0,
        max_specific_force: 30.0,
        max_angular_rate: 3.0,
    };
}

impl Default for BaseMotionConfig {
    fn default() -> Self {
        Self::ROV
    }
}

/// Why an IMU sample was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseMotionError {
    /// The device failed with this kind.
    Device(ErrorKind),
    /// A NaN or infinite value.
    NotFinite,
    /// The counter did not advance.
    Stale,
    /// Gravity of an impossible magnitude, or an acceleration or rate beyond the limits.
    Implausible,
}

impl BaseMotionError {
    /// The error kind it is recorded with.
    pub fn kind(self) -> ErrorKind {
        match self {
            Self::Device(k) => k,
            Self::NotFinite | Self::Implausible => ErrorKind::OutOfRange,
            Self::Stale => ErrorKind::Stale,
        }
    }
}

/// The filter from IMU samples to the base's motion.
#[derive(Clone, Copy, Debug)]
pub struct BaseMotionFilter {
    cfg: BaseMotionConfig,
    dt: f64,
    tracker: JointEstimator<3>,
    lowpass: TwoPole,
    angle: [f64; 3],
    last_rate: Vec3,
    specific_force: [[f64; 2]; 3],
    gravity: [[f64; 2]; 3],
    last_counter: Option<u32>,
    unchanged: u32,
    started: bool,
    motion: BaseMotion,
}

impl BaseMotionFilter {
    /// A filter at period `dt_s` with the model's bandwidth `bandwidth_hz`, starting from a
    /// base at rest under standard gravity.
    pub fn new(cfg: BaseMotionConfig, dt_s: f64, bandwidth_hz: f64) -> Self {
        Self {
            cfg,
            dt: dt_s,
            tracker: JointEstimator::new(dt_s, bandwidth_hz),
            lowpass: TwoPole::new(bandwidth_hz, dt_s),
            angle: [0.0; 3],
            last_rate: Vec3::zeros(),
            specific_force: [[0.0; 2]; 3],
            gravity: [[0.0; 2]; 3],
            last_counter: None,
            unchanged: 0,
            started: false,
            motion: BaseMotion::EARTH,
        }
    }

    /// The last good estimate (a base at rest before the first sample).
    pub fn motion(&self) -> BaseMotion {
        self.motion
    }

    /// Feed one read; returns the new estimate, or why the sample was refused (the
    /// estimate then keeps its last good value, [`BaseMotionFilter::motion`]).
    ///
    /// # Errors
    /// [`BaseMotionError`].
    pub fn update(&mut self, read: Result<ImuSample, ErrorKind>) -> Result<BaseMotion, BaseMotionError> {
        let s = read.map_err(BaseMotionError::Device)?;
        let water = s.water_velocity.unwrap_or([0.0; 3]);
        let all = s.specific_force.iter().chain(&s.angular_rate).chain(&s.gravity).chain(&water);
        if !all.clone().all(|v| v.is_finite()) {
            return Err(BaseMotionError::NotFinite);
        }
        if self.last_counter == Some(s.counter) {
            self.unchanged += 1;
            if self.unchanged > self.cfg.stale_reads {
                return Err(BaseMotionError::Stale);
            }
            return Ok(self.motion);
        }
        self.last_counter = Some(s.counter);
        self.unchanged = 0;
        let (sf, w, g) = (Vec3::from(s.specific_force), Vec3::from(s.angular_rate), Vec3::from(s.gravity));
        if (g.norm() - GRAVITY_EARTH).abs() > self.cfg.gravity_tolerance
            || sf.norm() > self.cfg.max_specific_force
            || w.norm() > self.cfg.max_angular_rate
        {
            return Err(BaseMotionError::Implausible);
        }
        if !self.started {
            // Start settled at the first sample: no filter rise read as motion.
            self.started = true;
            for k in 0..3 {
                self.specific_force[k] = [sf[k]; 2];
                self.gravity[k] = [g[k]; 2];
            }
            // The base may already turn: the tracker starts at its rate, not at rest.
            self.tracker.reset_moving(&self.angle, &[w.x, w.y, w.z]);
            self.last_rate = w;
        }
        // The trapezoid: exact on a rate that changes linearly, so the tracker is too.
        for k in 0..3 {
            self.angle[k] += 0.5 * (self.last_rate[k] + w[k]) * self.dt;
        }
        self.last_rate = w;
        let st = self.tracker.update(&self.angle);
        let lp = |state: &mut [[f64; 2]; 3], x: &Vec3, f: &TwoPole| {
            Vec3::new(
                f.update(&mut state[0], x[0]),
                f.update(&mut state[1], x[1]),
                f.update(&mut state[2], x[2]),
            )
        };
        let sf = lp(&mut self.specific_force, &sf, &self.lowpass);
        let g = lp(&mut self.gravity, &g, &self.lowpass);
        self.motion = BaseMotion {
            gravity: g,
            angular_velocity: Vec3::from(st.qd),
            angular_acceleration: Vec3::from(st.qdd),
            linear_acceleration: sf + g,
            water_velocity: Vec3::from(water),
        };
        Ok(self.motion)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(counter: u32, sf: [f64; 3], w: [f64; 3], g: [f64; 3]) -> ImuSample {
        ImuSample { specific_force: sf, angular_rate: w, gravity: g, water_velocity: None, counter }
    }

    /// A base at rest reads its gravity; a constant acceleration and a rate ramp come out
    /// exact once settled (the tracker is exact on constant angular acceleration).
    #[test]
    fn settles_on_exact_motion() {
        let mut f = BaseMotionFilter::new(BaseMotionConfig::ROV, 0.002, 20.0);
        let g = [0.0, 0.0, -GRAVITY_EARTH];
        let m = f.update(Ok(sample(1, [0.0, 0.0, GRAVITY_EARTH], [0.0; 3], g))).unwrap();
        assert!((m.linear_acceleration).norm() < 1e-12 && (m.gravity - Vec3::from(g)).norm() < 1e-12);
        let mut last = m;
        for k in 2..2000u32 {
            let t = f64::from(k) * 0.002;
            // 0.5 m/s² along x, angular acceleration 0.2 rad/s² about z.
            let s = sample(k, [0.5, 0.0, GRAVITY_EARTH], [0.0, 0.0, 0.2 * t], g);
            last = f.update(Ok(s)).unwrap();
        }
        assert!((last.linear_acceleration - Vec3::new(0.5, 0.0, 0.0)).norm() < 1e-9, "{last:?}");
        assert!((last.angular_acceleration.z - 0.2).abs() < 1e-6, "{last:?}");
        assert!((last.angular_velocity.z - 0.2 * 1999.0 * 0.002).abs() < 1e-6, "{last:?}");
    }

    /// A base that already rolls when the filter starts (an ROV under way): no start-up
    /// transient (it read 200 times the roll's peak), the angular acceleration within 3 % of
    /// the peak from the first sample (the tracker's lag on the changing acceleration).
    #[test]
    fn starts_on_a_base_already_rolling() {
        let mut f = BaseMotionFilter::new(BaseMotionConfig::ROV, 0.002, 20.0);
        let (amp, w) = (5f64.to_radians(), core::f64::consts::TAU * 0.1);
        let g = [0.0, 0.0, -GRAVITY_EARTH];
        let up = [0.0, 0.0, GRAVITY_EARTH];
        let peak = amp * w * w;
        for k in 0..500u32 {
            // phi = amp sin(w t) from t = 0: the rate is largest, the acceleration zero.
            let t = f64::from(k) * 0.002;
            let m = f.update(Ok(sample(k + 1, up, [amp * w * libm::cos(w * t), 0.0, 0.0], g))).unwrap();
            let want = -amp * w * w * libm::sin(w * t);
            assert!((m.angular_acceleration.x - want).abs() < 0.03 * peak, "{k}: {m:?} vs {want}");
        }
    }

    /// NaN, a stopped counter, lost attitude and an impossible rate are refused, and the
    /// estimate keeps its last good value.
    #[test]
    fn refuses_bad_samples() {
        let mut f = BaseMotionFilter::new(BaseMotionConfig::ROV, 0.002, 20.0);
        let g = [0.0, 0.0, -GRAVITY_EARTH];
        let up = [0.0, 0.0, GRAVITY_EARTH];
        let good = f.update(Ok(sample(1, up, [0.0; 3], g))).unwrap();
        assert_eq!(
            f.update(Ok(sample(2, [f64::NAN, 0.0, 0.0], [0.0; 3], g))),
            Err(BaseMotionError::NotFinite)
        );
        assert_eq!(
            f.update(Ok(sample(3, up, [0.0; 3], [0.0, 0.0, -3.0]))),
            Err(BaseMotionError::Implausible)
        );
        assert_eq!(f.update(Ok(sample(4, up, [9.0, 0.0, 0.0], g))), Err(BaseMotionError::Implausible));
        assert_eq!(
            f.update(Err(ErrorKind::Disconnected)),
            Err(BaseMotionError::Device(ErrorKind::Disconnected))
        );
        assert_eq!(f.motion(), good);
        assert!(f.update(Ok(sample(5, up, [0.0; 3], g))).is_ok());
        assert!(f.update(Ok(sample(5, up, [0.0; 3], g))).is_ok());
        assert!(f.update(Ok(sample(5, up, [0.0; 3], g))).is_ok());
        assert_eq!(f.update(Ok(sample(5, up, [0.0; 3], g))), Err(BaseMotionError::Stale));
        assert_eq!(BaseMotionError::Stale.kind(), ErrorKind::Stale);
    }
}
