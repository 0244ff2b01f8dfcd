//! Two critically damped poles, pole-matched at the sample period (`a = exp(-w_p dt)`),
//! placed so that the pair's -3 dB frequency is the cut-off: `w_p = w_c / sqrt(sqrt(2) - 1)`.
//!
//! One definition for the simulator's model of a JR3 filter stage
//! ([`crate::sim::filter`]) and the controller's low-pass of the external force
//! ([`LowPass`]: `K` channels through the same poles).

/// The filter's coefficient; each channel keeps its own two-pole state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoPole {
    a: f64,
}

impl TwoPole {
    /// Cut-off `cutoff_hz` at sample period `dt_s`.
    pub fn new(cutoff_hz: f64, dt_s: f64) -> Self {
        let wp = core::f64::consts::TAU * cutoff_hz / libm::sqrt(core::f64::consts::SQRT_2 - 1.0);
        Self { a: libm::exp(-wp * dt_s) }
    }

    /// The filter's delay at low frequency (samples): each pole `y += (1 - a)(x - y)` delays
    /// a slow signal by `a / (1 - a)` samples, and there are two.
    pub fn delay_samples(&self) -> f64 {
        2.0 * self.a / (1.0 - self.a)
    }

    /// Feed `x` through one channel's `state`; returns the output.
    #[inline]
    pub fn update(&self, state: &mut [f64; 2], x: f64) -> f64 {
        let a = self.a;
        state[0] = a * state[0] + (1.0 - a) * x;
        state[1] = a * state[1] + (1.0 - a) * state[0];
        state[1]
    }
}

/// Two critically damped poles per channel ([`TwoPole`], the model of a JR3 stage too).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass<const K: usize> {
    poles: TwoPole,
    s: [[f64; 2]; K],
}

impl<const K: usize> LowPass<K> {
    /// `K` channels at rest, cut-off `cutoff_hz` at sample period `dt`.
    pub fn new(dt: f64, cutoff_hz: f64) -> Self {
        Self { poles: TwoPole::new(cutoff_hz, dt), s: [[0.0; 2]; K] }
    }

    /// Every channel back to rest (zero).
    pub fn reset(&mut self) {
        self.s = [[0.0; 2]; K];
    }

    /// Feed one sample `x` of each channel through; returns the outputs.
    pub fn update(&mut self, x: &[f64; K]) -> [f64; K] {
        core::array::from_fn(|k| self.poles.update(&mut self.s[k], x[k]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gain at the cut-off is 1/sqrt(2) (-3 dB), measured on a sampled sine against the
    /// closed form of two real poles: |H| = (1 - a)² / |1 - a e^{-jwT}|².
    #[test]
    fn minus_three_db_at_the_cut_off() {
        let (fc, dt) = (10.0, 1.0 / 8000.0);
        let f = TwoPole::new(fc, dt);
        let w = core::f64::consts::TAU * fc * dt;
        let closed = (1.0 - f.a).powi(2) / (1.0 - 2.0 * f.a * libm::cos(w) + f.a * f.a);
        assert!((closed - core::f64::consts::FRAC_1_SQRT_2).abs() < 1e-3, "{closed}");
        // And the recursion is that filter: steady-state amplitude of a sine.
        let mut s = [0.0; 2];
        let n = 80_000;
        let mut peak: f64 = 0.0;
        for k in 0..n {
            let y = f.update(&mut s, libm::sin(w * k as f64));
            if k > n / 2 {
                peak = peak.max(y.abs());
            }
        }
        assert!((peak - closed).abs() < 1e-3, "{peak} vs {closed}");
        // DC passes unchanged.
        let mut s = [0.0; 2];
        let y = (0..20_000).map(|_| f.update(&mut s, 2.5)).last().unwrap();
        assert!((y - 2.5).abs() < 1e-9);
    }
}
