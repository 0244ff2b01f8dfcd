//! Zero-phase low-pass filtering and differentiation of uniformly sampled signals, in
//! bounded memory.
//!
//! The filter is a Butterworth low-pass (order 4, two biquads from the bilinear transform
//! with pre-warping) run forwards and backwards: zero phase, magnitude `|H|²`. A forward and
//! backward pass needs the whole signal; [`BlockFilter`] instead filters overlapping
//! windows: each emitted block of `block` samples is computed from a window reaching
//! `margin` samples beyond it on both sides, long enough (10 time constants of the slowest
//! pole) that the truncation changes the output by less than 1e-9 of the signal. The first
//! and last `margin` samples of a segment are not emitted: there the filter has no data
//! on one side. Rates and accelerations are 5-point central differences of the filtered
//! positions.

use std::f64::consts::PI;

/// One second-order section, transposed direct form II.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

impl Biquad {
    /// Run over `x` in place, forwards or backwards, starting at steady state for the first
    /// value (the filter's DC gain is one).
    fn run(&self, x: &mut [f64], backwards: bool) {
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        let n = x.len();
        if n == 0 {
            return;
        }
        let first = if backwards { x[n - 1] } else { x[0] };
        let mut s2 = (b2 - a2) * first;
        let mut s1 = (b1 - a1) * first + s2;
        let mut step = |v: &mut f64| {
            let input = *v;
            let y = b0 * input + s1;
            s1 = b1 * input - a1 * y + s2;
            s2 = b2 * input - a2 * y;
            *v = y;
        };
        if backwards {
            x.iter_mut().rev().for_each(&mut step);
        } else {
            x.iter_mut().for_each(&mut step);
        }
    }
}

/// A Butterworth low-pass run forwards and backwards.
#[derive(Clone, Debug, PartialEq)]
pub struct ZeroPhaseLowPass {
    sections: [Biquad; 2],
    /// Cut-off of one pass (Hz), where its gain is `1/sqrt(2)` (the zero-phase gain `1/2`).
    pub cutoff_hz: f64,
    /// Sample rate (Hz).
    pub rate_hz: f64,
}

/// Order of the Butterworth filter.
pub const FILTER_ORDER: usize = 4;

impl ZeroPhaseLowPass {
    /// Design for `cutoff_hz` at `rate_hz`.
    ///
    /// # Errors
    /// A reason when the cut-off is not in `(0, rate / 2)` or not finite.
    pub fn new(cutoff_hz: f64, rate_hz: f64) -> Result<Self, String> {
        if !(cutoff_hz.is_finite() && rate_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < 0.5 * rate_hz) {
            return Err(format!(
                "filter cut-off {cutoff_hz} Hz must be in (0, {}) Hz (half the rate)",
                0.5 * rate_hz
            ));
        }
        let k = (PI * cutoff_hz / rate_hz).tan();
        let section = |m: usize| {
            // Damping of the m-th conjugate pole pair of the analog prototype.
            let zeta = (PI * (2 * m + 1) as f64 / (2 * FILTER_ORDER) as f64).sin();
            let d = 1.0 + 2.0 * zeta * k + k * k;
            let b0 = k * k / d;
            Biquad { b: [b0, 2.0 * b0, b0], a: [2.0 * (k * k - 1.0) / d, (1.0 - 2.0 * zeta * k + k * k) / d] }
        };
        Ok(Self { sections: [section(0), section(1)], cutoff_hz, rate_hz })
    }

    /// Filter `x` in place, zero phase.
    pub fn apply(&self, x: &mut [f64]) {
        for s in &self.sections {
            s.run(x, false);
        }
        for s in &self.sections {
            s.run(x, true);
        }
    }

    /// Samples of data a window needs beyond the samples it emits: 20 time constants of the
    /// slowest pole (damping `sin(pi/8)`), where its response has decayed below `e^-20`.
    pub fn margin(&self) -> usize {
        let zeta = (PI / (2 * FILTER_ORDER) as f64).sin();
        let tau_s = 1.0 / (zeta * 2.0 * PI * self.cutoff_hz);
        (20.0 * tau_s * self.rate_hz).ceil() as usize + 4
    }

    /// Zero-phase gain at `f_hz` (`|H(f)|²`).
    pub fn gain(&self, f_hz: f64) -> f64 {
        // The bilinear transform maps f to the analog frequency tan(pi f / fs).
        let w = (PI * f_hz / self.rate_hz).tan() / (PI * self.cutoff_hz / self.rate_hz).tan();
        1.0 / (1.0 + w.powi(2 * FILTER_ORDER as i32))
    }
}

/// The cut-off to use for a signal: eight times the frequency `f_sig` below which 99 % of
/// the power of its rate lies. The wrench holds products of the motion's harmonics, up to
/// about `2 f_sig`, which then sits at `fc / 4` where the zero-phase gain is 0.99998 (the
/// fit needs the filter flat over the wrench's band, not just the motion's). The spectrum
/// is (from the Hann-windowed spectrum of `x` weighted by `f²`, every 1/T up to 0.2
/// `rate`), kept within `[1 Hz, 0.2 rate]`.
pub fn choose_cutoff(channels: &[Vec<f64>], rate_hz: f64) -> f64 {
    let mut f_sig: f64 = 0.0;
    for x in channels {
        let n = x.len();
        if n < 16 {
            continue;
        }
        let mean = x.iter().sum::<f64>() / n as f64;
        let w: Vec<f64> = (0..n)
            .map(|i| (x[i] - mean) * (0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos()))
            .collect();
        let df = rate_hz / n as f64;
        let bins = ((0.2 * rate_hz / df) as usize).min(n / 2).min(4000);
        // Goertzel per bin: the power of the DFT at k df.
        let power: Vec<f64> = (1..=bins)
            .map(|k| {
                let c = 2.0 * (2.0 * PI * k as f64 / n as f64).cos();
                let (mut s1, mut s2) = (0.0, 0.0);
                for v in &w {
                    let s = v + c * s1 - s2;
                    s2 = s1;
                    s1 = s;
                }
                let p = s1 * s1 + s2 * s2 - c * s1 * s2;
                p * (k as f64 * df).powi(2)
            })
            .collect();
        let total: f64 = power.iter().sum();
        if total <= 0.0 {
            continue;
        }
        let mut acc = 0.0;
        for (k, p) in power.iter().enumerate() {
            acc += p;
            if acc >= 0.99 * total {
                f_sig = f_sig.max((k + 1) as f64 * df);
                break;
            }
        }
    }
    (8.0 * f_sig).clamp(1.0, 0.2 * rate_hz)
}

/// One output sample of a [`BlockFilter`].
#[derive(Clone, Debug, PartialEq)]
pub struct Filtered<'a> {
    /// Time (s).
    pub t: f64,
    /// Filtered positions.
    pub q: &'a [f64],
    /// Rates from the filtered positions.
    pub qd: &'a [f64],
    /// Accelerations from the filtered positions.
    pub qdd: &'a [f64],
    /// The other channels, filtered (wrench, efforts).
    pub other: &'a [f64],
}

/// Zero-phase filtering and differentiation of one segment of uniform samples, block by
/// block: memory is `block + 2 margin` samples whatever the segment's length.
#[derive(Debug)]
pub struct BlockFilter {
    filter: ZeroPhaseLowPass,
    positions: usize,
    others: usize,
    margin: usize,
    block: usize,
    /// Per channel, the samples from absolute index `start` on.
    data: Vec<Vec<f64>>,
    times: Vec<f64>,
    start: usize,
    /// Next absolute index to emit.
    next: usize,
    /// Samples pushed.
    len: usize,
    h: f64,
    // Scratch of the window being emitted.
    window: Vec<Vec<f64>>,
}

impl BlockFilter {
    /// A filter for `positions` position channels (differentiated) and `others` channels
    /// (filtered only).
    pub fn new(filter: ZeroPhaseLowPass, positions: usize, others: usize) -> Self {
        let margin = filter.margin().max(2);
        let block = (8 * margin).max(4096);
        let channels = positions + others;
        Self {
            h: 1.0 / filter.rate_hz,
            filter,
            positions,
            others,
            margin,
            block,
            data: vec![Vec::with_capacity(block + 2 * margin); channels],
            times: Vec::with_capacity(block + 2 * margin),
            start: 0,
            next: margin,
            len: 0,
            window: vec![Vec::new(); channels],
        }
    }

    /// Samples at each end of a segment that are never emitted.
    pub fn margin(&self) -> usize {
        self.margin
    }

    /// Add a sample: positions then other channels. Calls `emit` for each finished sample.
    pub fn push(&mut self, t: f64, values: &[f64], emit: &mut dyn FnMut(Filtered<'_>)) {
        debug_assert_eq!(values.len(), self.positions + self.others);
        for (c, v) in values.iter().enumerate() {
            self.data[c].push(*v);
        }
        self.times.push(t);
        self.len += 1;
        if self.len >= self.next + self.block + self.margin {
            self.process(self.next + self.block, emit);
        }
    }

    /// End of the segment: emit what remains (all but the last `margin` samples).
    pub fn finish(&mut self, emit: &mut dyn FnMut(Filtered<'_>)) {
        if self.len >= self.next + self.margin {
            self.process(self.len - self.margin, emit);
        }
    }

    /// Emit absolute samples `next .. end` from the window `next - margin .. end + margin`.
    fn process(&mut self, end: usize, emit: &mut dyn FnMut(Filtered<'_>)) {
        let (from, to) = (self.next - self.margin, end + self.margin);
        let (lo, hi) = (from - self.start, to - self.start);
        for (w, d) in self.window.iter_mut().zip(&self.data) {
            w.clear();
            w.extend_from_slice(&d[lo..hi]);
            self.filter.apply(w);
        }
        let (p, h) = (self.positions, self.h);
        let mut q = vec![0.0; p];
        let mut qd = vec![0.0; p];
        let mut qdd = vec![0.0; p];
        let mut other = vec![0.0; self.others];
        for i in (self.next - from)..(end - from) {
            for j in 0..p {
                let x = &self.window[j];
                q[j] = x[i];
                qd[j] = (-x[i + 2] + 8.0 * x[i + 1] - 8.0 * x[i - 1] + x[i - 2]) / (12.0 * h);
                qdd[j] =
                    (-x[i + 2] + 16.0 * x[i + 1] - 30.0 * x[i] + 16.0 * x[i - 1] - x[i - 2]) / (12.0 * h * h);
            }
            for k in 0..self.others {
                other[k] = self.window[p + k][i];
            }
            emit(Filtered { t: self.times[from - self.start + i], q: &q, qd: &qd, qdd: &qdd, other: &other });
        }
        self.next = end;
        // Keep `margin` samples before the next one to emit.
        let keep_from = self.next - self.margin;
        let drop = keep_from - self.start;
        for d in &mut self.data {
            d.drain(..drop);
        }
        self.times.drain(..drop);
        self.start = keep_from;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(f: f64, fs: f64, n: usize) -> Vec<f64> {
        (0..n).map(|i| (2.0 * PI * f * i as f64 / fs).sin()).collect()
    }

    /// The designed filter has the Butterworth magnitude (checked on a long sine, away from
    /// the ends) and no phase shift.
    #[test]
    fn zero_phase_gain_matches_the_design() {
        let (fs, fc) = (500.0, 10.0);
        let f = ZeroPhaseLowPass::new(fc, fs).unwrap();
        for (freq, expect) in [(1.0, f.gain(1.0)), (10.0, 0.5), (20.0, f.gain(20.0))] {
            let mut x = sine(freq, fs, 20_000);
            let clean = x.clone();
            f.apply(&mut x);
            let mid = 5000..15000;
            let num: f64 = mid.clone().map(|i| x[i] * clean[i]).sum();
            let den: f64 = mid.clone().map(|i| clean[i] * clean[i]).sum();
            let gain = num / den;
            assert!((gain - expect).abs() < 1e-3, "{freq} Hz: gain {gain}, expected {expect}");
            // Zero phase: the residual is in phase (no quadrature part).
            let quad: Vec<f64> = (0..20_000).map(|i| (2.0 * PI * freq * i as f64 / fs).cos()).collect();
            let q: f64 = mid.map(|i| x[i] * quad[i]).sum::<f64>() / den;
            assert!(q.abs() < 1e-3, "{freq} Hz: quadrature {q}");
        }
        assert!((f.gain(10.0) - 0.5).abs() < 1e-12);
    }

    /// Block by block gives the filter over the whole segment, and the derivatives of a slow
    /// sine are its closed-form derivatives.
    #[test]
    fn blocks_equal_the_whole_and_derivatives_are_exact() {
        let (fs, fc, n) = (500.0, 8.0, 30_000);
        let f = ZeroPhaseLowPass::new(fc, fs).unwrap();
        let w = 2.0 * PI * 0.7;
        let x: Vec<f64> = (0..n).map(|i| (w * i as f64 / fs).sin() + 0.3).collect();
        let other: Vec<f64> = (0..n).map(|i| (2.0 * PI * 1.3 * i as f64 / fs).cos()).collect();
        let mut whole = other.clone();
        f.apply(&mut whole);
        let mut bf = BlockFilter::new(f.clone(), 1, 1);
        let margin = bf.margin();
        let mut got = Vec::new();
        let mut check = |s: Filtered<'_>| got.push((s.t, s.q[0], s.qd[0], s.qdd[0], s.other[0]));
        for i in 0..n {
            bf.push(i as f64 / fs, &[x[i], other[i]], &mut check);
        }
        bf.finish(&mut check);
        assert_eq!(got.len(), n - 2 * margin);
        let g = f.gain(0.7);
        for (k, (t, q, qd, qdd, o)) in got.iter().enumerate() {
            let i = margin + k;
            assert!((t - i as f64 / fs).abs() < 1e-12);
            assert!((o - whole[i]).abs() < 1e-8, "sample {i}: block {o} vs whole {}", whole[i]);
            let wt = w * t;
            assert!((q - (g * wt.sin() + 0.3)).abs() < 1e-6, "q at {i}");
            assert!((qd - g * w * wt.cos()).abs() < 1e-5, "qd at {i}");
            assert!((qdd + g * w * w * wt.sin()).abs() < 1e-4, "qdd at {i}");
        }
    }

    #[test]
    fn cutoff_follows_the_signal_band() {
        let fs = 500.0;
        let x: Vec<f64> = (0..20_000)
            .map(|i| {
                let t = i as f64 / fs;
                (2.0 * PI * 0.5 * t).sin() + 0.2 * (2.0 * PI * 2.5 * t).sin()
            })
            .collect();
        let fc = choose_cutoff(&[x], fs);
        // Highest content 2.5 Hz: eight times it.
        assert!((19.5..=21.5).contains(&fc), "{fc}");
        assert!(ZeroPhaseLowPass::new(300.0, fs).is_err());
    }
}
