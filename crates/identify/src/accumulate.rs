//! Least squares in bounded memory: per channel, the triangular factor of its stacked rows
//! `[Y1 | y]` is updated block by block (`R <- qr([R; block])`, the TSQR reduction), so an
//! hour of 500 Hz data needs a `(p + 1)²` matrix per channel, not the whole regressor.
//!
//! Keeping one factor per channel lets the channels be weighted after the data are read (by
//! the noise each one shows) and gives each channel's residual exactly:
//! `|R_c [beta; -1]|²` is the sum of squared residuals of channel `c`.

use faer::Mat;
use faer::linalg::solvers::SolveLstsq;

/// Rows per channel gathered before a reduction.
pub const BLOCK_ROWS: usize = 1024;

/// Streaming QR of every channel's rows and right-hand side.
#[derive(Debug, Clone)]
pub struct Accumulator {
    p: usize,
    /// Per channel: the `(p + 1) x (p + 1)` upper-triangular factor of `[Y1_c | y_c]`.
    factors: Vec<Mat<f64>>,
    /// Per channel: rows not yet reduced (`BLOCK_ROWS x (p + 1)`) and how many.
    blocks: Vec<Mat<f64>>,
    fill: usize,
    /// Rows per channel so far.
    rows: u64,
    /// Per channel: mean and sum of squared deviations of the measurements (Welford).
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Accumulator {
    /// For `channels` channels and `p` base parameters.
    pub fn new(channels: usize, p: usize) -> Self {
        Self {
            p,
            factors: vec![Mat::zeros(p + 1, p + 1); channels],
            blocks: vec![Mat::zeros(BLOCK_ROWS, p + 1); channels],
            fill: 0,
            rows: 0,
            mean: vec![0.0; channels],
            m2: vec![0.0; channels],
        }
    }

    /// Channels.
    pub fn channels(&self) -> usize {
        self.factors.len()
    }

    /// Unknowns.
    pub fn unknowns(&self) -> usize {
        self.p
    }

    /// Rows per channel added.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Add one sample: `rows` holds a row of `p` base-regressor entries per channel,
    /// `measured` one value per channel.
    pub fn push(&mut self, rows: &[f64], measured: &[f64]) {
        let p = self.p;
        for (c, y) in measured.iter().enumerate() {
            let block = &mut self.blocks[c];
            for k in 0..p {
                block[(self.fill, k)] = rows[c * p + k];
            }
            block[(self.fill, p)] = *y;
        }
        self.rows += 1;
        let n = self.rows as f64;
        for (c, y) in measured.iter().enumerate() {
            let d = y - self.mean[c];
            self.mean[c] += d / n;
            self.m2[c] += d * (y - self.mean[c]);
        }
        self.fill += 1;
        if self.fill == BLOCK_ROWS {
            self.reduce();
        }
    }

    /// Fold the pending rows into the factors.
    fn reduce(&mut self) {
        if self.fill == 0 {
            return;
        }
        let (p1, fill) = (self.p + 1, self.fill);
        for (factor, block) in self.factors.iter_mut().zip(&self.blocks) {
            let stacked =
                Mat::<f64>::from_fn(
                    p1 + fill,
                    p1,
                    |i, j| if i < p1 { factor[(i, j)] } else { block[(i - p1, j)] },
                );
            *factor = upper_factor(&stacked, p1);
        }
        self.fill = 0;
    }

    /// Fold in another accumulator of the same shape (for data read in parallel).
    pub fn merge(&mut self, mut other: Accumulator) {
        self.reduce();
        other.reduce();
        let p1 = self.p + 1;
        for (a, b) in self.factors.iter_mut().zip(&other.factors) {
            let stacked =
                Mat::<f64>::from_fn(2 * p1, p1, |i, j| if i < p1 { a[(i, j)] } else { b[(i - p1, j)] });
            *a = upper_factor(&stacked, p1);
        }
        let (n1, n2) = (self.rows as f64, other.rows as f64);
        for c in 0..self.mean.len() {
            let n = n1 + n2;
            if n == 0.0 {
                continue;
            }
            let d = other.mean[c] - self.mean[c];
            self.m2[c] += other.m2[c] + d * d * n1 * n2 / n;
            self.mean[c] += d * n2 / n;
        }
        self.rows += other.rows;
    }

    /// Finish: the per-channel factors, measurement means and standard deviations.
    pub fn finish(mut self) -> Reduced {
        self.reduce();
        let n = self.rows.max(1) as f64;
        Reduced {
            p: self.p,
            rows: self.rows,
            std: self.m2.iter().map(|m| (m / n).sqrt()).collect(),
            mean: self.mean,
            factors: self.factors,
        }
    }
}

/// The thin upper-triangular factor (`p1 x p1`, zero-padded when there are fewer rows).
fn upper_factor(m: &Mat<f64>, p1: usize) -> Mat<f64> {
    let qr = m.qr();
    let r = qr.R();
    Mat::from_fn(p1, p1, |i, j| if i < r.nrows() && j >= i { r[(i, j)] } else { 0.0 })
}

/// All channels reduced to their triangular factors.
#[derive(Debug, Clone)]
pub struct Reduced {
    /// Unknowns.
    pub p: usize,
    /// Rows per channel.
    pub rows: u64,
    /// Mean of each channel's measurements.
    pub mean: Vec<f64>,
    /// Standard deviation of each channel's measurements (its spread).
    pub std: Vec<f64>,
    /// Per channel `[R_c z_c; 0 rho_c]`.
    pub factors: Vec<Mat<f64>>,
}

/// A weighted solution.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Estimates.
    pub beta: Vec<f64>,
    /// The weighted problem's `p x p` triangular factor.
    pub r: Mat<f64>,
    /// Weighted residual norm.
    pub residual: f64,
}

impl Reduced {
    /// The combined `p x p` factor of every channel scaled by `weights[c]`, and the
    /// weighted right-hand side and residual.
    pub fn combine(&self, weights: &[f64]) -> (Mat<f64>, Vec<f64>, f64) {
        let p1 = self.p + 1;
        let c = self.factors.len();
        let stacked =
            Mat::<f64>::from_fn(c * p1, p1, |i, j| weights[i / p1] * self.factors[i / p1][(i % p1, j)]);
        let all = upper_factor(&stacked, p1);
        let r = Mat::from_fn(self.p, self.p, |i, j| all[(i, j)]);
        let z = (0..self.p).map(|i| all[(i, self.p)]).collect();
        (r, z, all[(self.p, self.p)].abs())
    }

    /// Solve the weighted problem (least squares through the triangular factor).
    pub fn solve(&self, weights: &[f64]) -> Solution {
        let (r, z, residual) = self.combine(weights);
        let rhs = Mat::<f64>::from_fn(self.p, 1, |i, _| z[i]);
        let x = r.qr().solve_lstsq(rhs);
        Solution { beta: (0..self.p).map(|i| x[(i, 0)]).collect(), r, residual }
    }

    /// Sum of squared residuals of channel `c` at `beta`.
    pub fn channel_residual(&self, c: usize, beta: &[f64]) -> f64 {
        let f = &self.factors[c];
        let p = self.p;
        (0..=p)
            .map(|i| {
                let v: f64 = (i..p).map(|j| f[(i, j)] * beta[j]).sum::<f64>() - f[(i, p)];
                v * v
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::Rng;

    /// Streaming per-channel factors give the batch least-squares answer and residuals.
    #[test]
    fn streaming_equals_batch() {
        let (p, channels, n) = (5, 3, 5000);
        let mut rng = Rng::new(3);
        let truth: Vec<f64> = (0..p).map(|_| rng.range(-2.0, 2.0)).collect();
        let mut acc = Accumulator::new(channels, p);
        let mut all = Mat::<f64>::zeros(channels * n, p);
        let mut y = Mat::<f64>::zeros(channels * n, 1);
        let mut rows = vec![0.0; channels * p];
        let mut meas = vec![0.0; channels];
        for s in 0..n {
            for c in 0..channels {
                for k in 0..p {
                    rows[c * p + k] = rng.range(-1.0, 1.0) * (k + 1) as f64;
                    all[(s * channels + c, k)] = rows[c * p + k];
                }
                let clean: f64 = (0..p).map(|k| rows[c * p + k] * truth[k]).sum();
                meas[c] = clean + 0.01 * (c + 1) as f64 * rng.range(-1.0, 1.0);
                y[(s * channels + c, 0)] = meas[c];
            }
            acc.push(&rows, &meas);
        }
        let red = acc.finish();
        let sol = red.solve(&[1.0; 3]);
        let batch = all.qr().solve_lstsq(y.clone());
        for k in 0..p {
            assert!((sol.beta[k] - batch[(k, 0)]).abs() < 1e-10, "{} vs {}", sol.beta[k], batch[(k, 0)]);
            assert!((sol.beta[k] - truth[k]).abs() < 1e-3);
        }
        // Residual of each channel equals the batch residual of its rows.
        for c in 0..channels {
            let mut ss = 0.0;
            for s in 0..n {
                let i = s * channels + c;
                let pred: f64 = (0..p).map(|k| all[(i, k)] * sol.beta[k]).sum();
                ss += (y[(i, 0)] - pred).powi(2);
            }
            let got = red.channel_residual(c, &sol.beta);
            assert!((got - ss).abs() < 1e-9 * ss.max(1e-12), "channel {c}: {got} vs {ss}");
        }
    }
}
