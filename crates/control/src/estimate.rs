//! Joint rate and acceleration from encoder positions alone (the lab has no tachometers).
//!
//! Chosen filter: a critically damped fading-memory g-h-k (alpha-beta-gamma) tracker per
//! joint, a constant-acceleration model corrected by the position residual every period
//! (Brookner 1998, ch. 1): `g = 1 - t³`, `h = 1.5 (1 - t)² (1 + t)`, `k = 0.5 (1 - t)³` with
//! `t = exp(-w dt)`. One parameter, the bandwidth `w`, trades noise for lag; it estimates
//! the acceleration the base-sensor model needs without differentiating twice, and it is
//! exact (zero error) on any constant-acceleration motion once settled.

/// The per-joint tracker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointEstimator<const N: usize> {
    g: f64,
    h: f64,
    k: f64,
    dt: f64,
    q: [f64; N],
    qd: [f64; N],
    qdd: [f64; N],
    started: bool,
}

/// Estimated joint state (rad, rad/s, rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointState<const N: usize> {
    /// Positions.
    pub q: [f64; N],
    /// Rates.
    pub qd: [f64; N],
    /// Accelerations.
    pub qdd: [f64; N],
}

impl<const N: usize> JointEstimator<N> {
    /// A tracker for period `dt_s` and bandwidth `bandwidth_hz` (well below `1 / (2 dt)`).
    pub fn new(dt_s: f64, bandwidth_hz: f64) -> Self {
        let t = libm::exp(-core::f64::consts::TAU * bandwidth_hz * dt_s);
        let one = 1.0 - t;
        Self {
            g: 1.0 - t * t * t,
            h: 1.5 * one * one * (1.0 + t),
            k: 0.5 * one * one * one,
            dt: dt_s,
            q: [0.0; N],
            qd: [0.0; N],
            qdd: [0.0; N],
            started: false,
        }
    }

    /// Start (or restart) at rest at `q`.
    pub fn reset(&mut self, q: &[f64; N]) {
        self.reset_moving(q, &[0.0; N]);
    }

    /// Start (or restart) at `q` moving at `qd` (what is already moving when tracking
    /// starts, so the tracker does not read its own catching up as acceleration).
    pub fn reset_moving(&mut self, q: &[f64; N], qd: &[f64; N]) {
        self.q = *q;
        self.qd = *qd;
        self.qdd = [0.0; N];
        self.started = true;
    }

    /// Feed one period's measured positions; returns the new estimate.
    pub fn update(&mut self, measured: &[f64; N]) -> JointState<N> {
        if !self.started {
            self.reset(measured);
        } else {
            let dt = self.dt;
            for i in 0..N {
                // Predict with constant acceleration, then correct by the residual.
                let qp = self.q[i] + self.qd[i] * dt + 0.5 * self.qdd[i] * dt * dt;
                let qdp = self.qd[i] + self.qdd[i] * dt;
                let r = measured[i] - qp;
                self.q[i] = qp + self.g * r;
                self.qd[i] = qdp + self.h * r / dt;
                self.qdd[i] += 2.0 * self.k * r / (dt * dt);
            }
        }
        self.state()
    }

    /// The present estimate.
    pub fn state(&self) -> JointState<N> {
        JointState { q: self.q, qd: self.qd, qdd: self.qdd }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_constant_acceleration_exactly_and_sine_with_small_lag() {
        let dt = 0.002;
        let mut e = JointEstimator::<1>::new(dt, 20.0);
        let (a, v0) = (0.8, -0.3);
        let mut s = e.update(&[0.0]);
        for i in 1..2000 {
            let t = i as f64 * dt;
            s = e.update(&[v0 * t + 0.5 * a * t * t]);
        }
        let t = 1999.0 * dt;
        assert!((s.qd[0] - (v0 + a * t)).abs() < 1e-9, "{}", s.qd[0]);
        assert!((s.qdd[0] - a).abs() < 1e-9);
        // A 1 Hz sine: rate within 2 % of its amplitude.
        let mut e = JointEstimator::<1>::new(dt, 20.0);
        let w = core::f64::consts::TAU;
        let mut worst = 0.0_f64;
        for i in 0..3000 {
            let t = i as f64 * dt;
            let s = e.update(&[libm::sin(w * t)]);
            if t > 1.0 {
                worst = worst.max((s.qd[0] - w * libm::cos(w * t)).abs());
            }
        }
        assert!(worst < 0.02 * w, "{worst}");
    }
}
