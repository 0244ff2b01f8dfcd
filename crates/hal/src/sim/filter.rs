//! The JR3 low-pass cascade F0-F6 as the simulator models it.
//!
//! The JR3 DSP samples at 8 kHz (F0) and feeds cascaded low-pass stages, each cutting at a
//! quarter of the previous one: 500, 125, 31.25, 7.81, 1.95, 0.49 Hz, with a delay of about
//! one over the cut-off (thesis Table 3.1, eq. 3.1). The DSP's exact filter design is not
//! public; **modelled** here as two critically damped poles per stage, exact (pole-matched)
//! at 8 kHz, placed so that the stage's own -3 dB frequency is its nominal cut-off
//! (`w_p = w_c / sqrt(sqrt(2) - 1)`). Its step response then settles to 99.9 % in about
//! `0.95 / f_c`, the table's delay.

use crate::ft::FilterStage;
use crate::lowpass::TwoPole;

/// JR3 sample rate (Hz).
pub const JR3_RATE_HZ: f64 = 8000.0;

/// Six axes through six cascaded stages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jr3Cascade {
    /// The two poles of stages F1..F6.
    stages: [TwoPole; 6],
    /// Two pole states per stage per axis.
    state: [[[f64; 2]; 6]; 6],
    /// Latest F0 input.
    raw: [f64; 6],
}

impl Jr3Cascade {
    /// A cascade at rest at `initial` on every stage.
    pub fn new(initial: [f64; 6]) -> Self {
        let dt = 1.0 / JR3_RATE_HZ;
        let stages = core::array::from_fn(|k| TwoPole::new(FilterStage::ALL[k + 1].cutoff_hz(), dt));
        let state = core::array::from_fn(|_| core::array::from_fn(|axis| [initial[axis]; 2]));
        Self { stages, state, raw: initial }
    }

    /// The delay of a stage's output on a slow signal (s): the group delay at low
    /// frequency of the stages up to it, what an identification shifts the wrench by
    /// (`host-cli identify --sensor-delay`); zero for F0. F2: 1.81 ms.
    pub fn group_delay_s(stage: FilterStage) -> f64 {
        let dt = 1.0 / JR3_RATE_HZ;
        FilterStage::ALL[1..=stage.index()]
            .iter()
            .map(|s| TwoPole::new(s.cutoff_hz(), dt).delay_samples() * dt)
            .sum()
    }

    /// Feed one 8 kHz sample.
    pub fn push(&mut self, x: &[f64; 6]) {
        self.raw = *x;
        for axis in 0..6 {
            let mut input = x[axis];
            for (k, stage) in self.stages.iter().enumerate() {
                input = stage.update(&mut self.state[k][axis], input);
            }
        }
    }

    /// The output of a stage.
    pub fn output(&self, stage: FilterStage) -> [f64; 6] {
        match stage.index() {
            0 => self.raw,
            k => core::array::from_fn(|axis| self.state[k - 1][axis][1]),
        }
    }
}
