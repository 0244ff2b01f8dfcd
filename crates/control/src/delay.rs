//! Delay-consistent estimation: the model's predicted base wrench through the same low
//! passes as the JR3 reading it is subtracted from.
//!
//! The JR3 reading of stage `Fk` is the load filtered by the card's cascade F1..Fk at
//! 8 kHz, so it lags the arm's motion (1.8 ms at F2, 34 ms at F4, 0.56 s at F6); the model
//! predicts the base wrench of the motion now. Subtracting the one from the other leaves
//! the lag times the wrench's rate as a force that does not exist. The replica runs the
//! cascade as the simulator models it ([`kraken_hal::lowpass::TwoPole`], two poles per
//! stage at 8 kHz, `kraken_hal::sim::filter`) on the model's wrench, interpolated linearly
//! across each loop period (16 substeps at 500 Hz), so both sides carry the same lag and
//! the estimator compares like with like. On the JR3 itself the replica is as exact as the
//! cascade model is (the DSP's design is not public): `docs/sensor.md` measures both.

use kraken_dynamics::Wrench;
use kraken_hal::FilterStage;
use kraken_hal::lowpass::TwoPole;

/// The JR3's sample rate (Hz), the rate of its cascade.
pub const JR3_RATE_HZ: f64 = 8000.0;

/// Most substeps per loop period (a loop slower than 125 Hz runs the cascade coarser).
const MAX_SUBSTEPS: usize = 64;

/// The JR3 cascade up to one stage, on six channels (no allocation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorFilterReplica {
    stage: FilterStage,
    filters: [TwoPole; 6],
    state: [[[f64; 2]; 6]; 6],
    substeps: usize,
    last: [f64; 6],
    primed: bool,
}

impl SensorFilterReplica {
    /// The cascade through `stage` for a loop of period `dt_s`.
    pub fn new(stage: FilterStage, dt_s: f64) -> Self {
        let substeps = libm::round(dt_s * JR3_RATE_HZ).clamp(1.0, MAX_SUBSTEPS as f64) as usize;
        let h = dt_s / substeps as f64;
        let filters = core::array::from_fn(|k| TwoPole::new(FilterStage::ALL[k + 1].cutoff_hz(), h));
        Self { stage, filters, state: [[[0.0; 2]; 6]; 6], substeps, last: [0.0; 6], primed: false }
    }

    /// The stage it replicates.
    pub fn stage(&self) -> FilterStage {
        self.stage
    }

    /// Forget the past: the next [`filter`](Self::filter) starts the cascade at rest at its
    /// input (the estimate starts after a tare, with the arm at rest).
    pub fn unprime(&mut self) {
        self.primed = false;
    }

    /// This cycle's model wrench `w` as the sensor would read it through the cascade.
    pub fn filter(&mut self, w: &Wrench) -> Wrench {
        let x: [f64; 6] = core::array::from_fn(|i| w[i]);
        let stages = self.stage.index();
        if stages == 0 {
            return *w;
        }
        if !self.primed {
            self.state = core::array::from_fn(|_| core::array::from_fn(|axis| [x[axis]; 2]));
            self.last = x;
            self.primed = true;
        }
        let mut out = [0.0; 6];
        for step in 1..=self.substeps {
            let s = step as f64 / self.substeps as f64;
            for axis in 0..6 {
                let mut v = self.last[axis] + s * (x[axis] - self.last[axis]);
                for k in 0..stages {
                    v = self.filters[k].update(&mut self.state[k][axis], v);
                }
                out[axis] = v;
            }
        }
        self.last = x;
        Wrench::from(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a ramp every stage delays by its group delay (two poles of `a / (1 - a)`
    /// samples each at 8 kHz, as the simulated JR3's cascade), and a constant passes.
    #[test]
    fn a_ramp_comes_out_late_by_the_cascades_group_delay() {
        let dt = 0.002;
        for stage in [FilterStage::F2, FilterStage::F3, FilterStage::F4] {
            let mut r = SensorFilterReplica::new(stage, dt);
            let rate = 3.0; // N/s
            let mut out = Wrench::zeros();
            let n = (20.0 * stage.delay_s() / dt).max(500.0) as usize;
            for k in 0..=n {
                out = r.filter(&Wrench::from_element(rate * k as f64 * dt));
            }
            let h = 1.0 / JR3_RATE_HZ;
            let delay: f64 = FilterStage::ALL[1..=stage.index()]
                .iter()
                .map(|s| TwoPole::new(s.cutoff_hz(), h).delay_samples() * h)
                .sum();
            let lag = (rate * n as f64 * dt - out[0]) / rate;
            assert!((lag - delay).abs() < 1e-3 * delay + 1e-9, "{stage:?}: lag {lag} s vs {delay} s");
        }
        let mut r = SensorFilterReplica::new(FilterStage::F6, dt);
        let c = Wrench::new(1.0, -2.0, 3.0, 0.1, 0.2, -0.3);
        for _ in 0..10 {
            assert!((r.filter(&c) - c).norm() < 1e-12);
        }
        // F0 is the reading itself.
        let mut raw = SensorFilterReplica::new(FilterStage::F0, dt);
        assert_eq!(raw.filter(&c), c);
    }
}
