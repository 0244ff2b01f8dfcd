//! Least squares in bounded memory: per channel, the triangular factor of its stacked rows
//! `[Y1 | y]` is updated block by block (`R <- qr([R; block])`, the TSQR reduction), so an
//! hour of 500 Hz data needs a `(p + 1)²` matrix per channel, not the whole regressor.
//!
//! Keeping one factor per channel lets the channels be weighted after the data are read (by
//! the noise each one shows) and gives each channel's residual exactly:
//! `|R_c [beta; -1]|²` is the sum of squared residuals of channel `c`.
//!
//! The reductions run on a worker thread, so that reading and filtering the log (the
//! caller's thread) and the QR updates overlap: samples are gathered into one of two block
//! buffers while the worker folds the other into the factors (double buffering; the caller
//! waits only when the worker is a whole block behind). Each factor is updated in place
//! (`qr_in_place` on a preallocated `(p + 1 + BLOCK_ROWS) x (p + 1)` matrix), so nothing is
//! allocated per block.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::qr::no_pivoting::factor::{qr_in_place, qr_in_place_scratch, recommended_block_size};
use faer::linalg::solvers::SolveLstsq;
use faer::{Mat, Par};

/// Rows per channel gathered before a reduction.
pub const BLOCK_ROWS: usize = 1024;
const _: () = assert!(BLOCK_ROWS.is_multiple_of(TILE));

/// Rows interleaved in one tile of a [`Block`] (one cache line of `f64`).
const TILE: usize = 8;

/// A full or partial block of `rows` samples, `[row | y]` of every channel, in tiles of
/// [`TILE`] samples: value `j` of channel `c` of sample `r` is at
/// `((r / TILE) channels (p + 1) + c (p + 1) + j) TILE + r % TILE`. Both sides then touch
/// memory in order: the caller writes a sample into consecutive cache lines, the worker
/// copies each line into a column of a factor matrix.
struct Block {
    data: Vec<f64>,
    rows: usize,
}

/// Streaming QR of every channel's rows and right-hand side.
#[derive(Debug)]
pub struct Accumulator {
    p: usize,
    channels: usize,
    /// The block being filled.
    filling: Vec<f64>,
    fill: usize,
    /// Rows per channel so far.
    rows: u64,
    /// Per channel: mean and sum of squared deviations of the measurements (Welford).
    mean: Vec<f64>,
    m2: Vec<f64>,
    /// Full blocks to the worker; emptied buffers back.
    to_worker: Option<SyncSender<Block>>,
    free: Receiver<Vec<f64>>,
    worker: Option<JoinHandle<Vec<Mat<f64>>>>,
}

/// The worker's state: per channel the `(p + 1 + BLOCK_ROWS) x (p + 1)` matrix whose top
/// `p + 1` rows hold the factor, and the QR's scratch.
struct Factors {
    p1: usize,
    work: Vec<Mat<f64>>,
    /// Householder block size of the in-place QR.
    block: usize,
    householder: Mat<f64>,
    scratch: MemBuffer,
}

impl Factors {
    fn new(channels: usize, p1: usize) -> Self {
        let params = Default::default();
        let block = recommended_block_size::<f64>(p1 + BLOCK_ROWS, p1);
        let req = qr_in_place_scratch::<f64>(p1 + BLOCK_ROWS, p1, block, Par::Seq, params);
        Self {
            p1,
            work: vec![Mat::zeros(p1 + BLOCK_ROWS, p1); channels],
            block,
            householder: Mat::zeros(block, p1),
            scratch: MemBuffer::new(req),
        }
    }

    /// `R_c <- R of [R_c; block_c]` for every channel.
    fn reduce(&mut self, block: &Block) {
        let (p1, channels) = (self.p1, self.work.len());
        let width = channels * p1;
        for t in 0..block.rows.div_ceil(TILE) {
            let n = TILE.min(block.rows - t * TILE);
            let tile = &block.data[t * width * TILE..(t + 1) * width * TILE];
            for (work, values) in self.work.iter_mut().zip(tile.chunks_exact(p1 * TILE)) {
                for (j, line) in values.chunks_exact(TILE).enumerate() {
                    let col = work.col_mut(j).try_as_col_major_mut().expect("a Mat's columns are contiguous");
                    let dst = &mut col.as_slice_mut()[p1 + t * TILE..p1 + t * TILE + n];
                    if let (Ok(dst), Ok(src)) =
                        (<&mut [f64; TILE]>::try_from(&mut *dst), <&[f64; TILE]>::try_from(line))
                    {
                        *dst = *src; // a full tile: one fixed-size move, not a call
                    } else {
                        dst.copy_from_slice(&line[..n]);
                    }
                }
            }
        }
        for work in &mut self.work {
            let stacked = work.as_mut().subrows_mut(0, p1 + block.rows);
            qr_in_place(
                stacked,
                self.householder.as_mut().subrows_mut(0, self.block),
                Par::Seq,
                MemStack::new(&mut self.scratch),
                Default::default(),
            );
            // The Householder vectors below the diagonal are not part of R.
            for j in 0..p1 {
                for i in j + 1..p1 {
                    work[(i, j)] = 0.0;
                }
            }
        }
    }

    fn into_factors(self) -> Vec<Mat<f64>> {
        let p1 = self.p1;
        self.work.into_iter().map(|w| w.as_ref().subrows(0, p1).to_owned()).collect()
    }
}

impl Accumulator {
    /// For `channels` channels and `p` base parameters. Starts the worker thread.
    ///
    /// # Panics
    /// If the operating system cannot start a thread.
    pub fn new(channels: usize, p: usize) -> Self {
        let p1 = p + 1;
        let size = BLOCK_ROWS * channels * p1;
        let (to_worker, blocks) = sync_channel::<Block>(1);
        let (give_back, free) = sync_channel::<Vec<f64>>(2);
        give_back.send(vec![0.0; size]).expect("the receiver is here");
        let worker = std::thread::Builder::new()
            .name("identify-qr".into())
            .spawn(move || {
                let mut factors = Factors::new(channels, p1);
                for block in blocks {
                    factors.reduce(&block);
                    // The caller has stopped (finished or dropped): nothing to give back to.
                    if give_back.send(block.data).is_err() {
                        break;
                    }
                }
                factors.into_factors()
            })
            .expect("a thread for the QR updates");
        Self {
            p,
            channels,
            filling: vec![0.0; size],
            fill: 0,
            rows: 0,
            mean: vec![0.0; channels],
            m2: vec![0.0; channels],
            to_worker: Some(to_worker),
            free,
            worker: Some(worker),
        }
    }

    /// Channels.
    pub fn channels(&self) -> usize {
        self.channels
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
        let (p, p1, r) = (self.p, self.p + 1, self.fill);
        let tile = &mut self.filling[(r / TILE) * self.channels * p1 * TILE..][..self.channels * p1 * TILE];
        for (c, y) in measured.iter().enumerate() {
            let at = c * p1 * TILE + r % TILE;
            for (j, v) in rows[c * p..(c + 1) * p].iter().enumerate() {
                tile[at + j * TILE] = *v;
            }
            tile[at + p * TILE] = *y;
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
            self.hand_over();
        }
    }

    /// Send the block being filled to the worker and take an emptied one.
    fn hand_over(&mut self) {
        if self.fill == 0 {
            return;
        }
        let next = match self.free.recv() {
            Ok(buffer) => buffer,
            Err(_) => self.worker_failed(),
        };
        let data = std::mem::replace(&mut self.filling, next);
        let block = Block { data, rows: self.fill };
        self.fill = 0;
        let sent = self.to_worker.as_ref().map(|tx| tx.send(block));
        if !matches!(sent, Some(Ok(()))) {
            self.worker_failed();
        }
    }

    /// The worker ended early: it can only have panicked; pass its panic on.
    fn worker_failed(&mut self) -> ! {
        self.to_worker = None;
        match self.worker.take().map(JoinHandle::join) {
            Some(Err(panic)) => std::panic::resume_unwind(panic),
            _ => unreachable!("the QR worker stopped without panicking"),
        }
    }

    /// Finish: the per-channel factors, measurement means and standard deviations.
    pub fn finish(mut self) -> Reduced {
        self.hand_over();
        self.to_worker = None;
        let factors = match self.worker.take().map(JoinHandle::join) {
            Some(Ok(factors)) => factors,
            Some(Err(panic)) => std::panic::resume_unwind(panic),
            None => unreachable!("finish runs once"),
        };
        let n = self.rows.max(1) as f64;
        Reduced {
            p: self.p,
            rows: self.rows,
            std: self.m2.iter().map(|m| (m / n).sqrt()).collect(),
            mean: std::mem::take(&mut self.mean),
            factors,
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
        // Four full blocks and a partial one ending inside a tile.
        let (p, channels, n) = (5, 3, 4 * BLOCK_ROWS + 3 * TILE + 5);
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

    /// An accumulator given up half-way (an error while reading a log) lets its worker go.
    #[test]
    fn dropped_half_way_stops_its_worker() {
        let mut acc = Accumulator::new(2, 3);
        for s in 0..3 * BLOCK_ROWS + 5 {
            let x = s as f64;
            acc.push(&[1.0, x, x * x, 2.0, -x, 0.5], &[x, -x]);
        }
        let worker = acc.worker.take().unwrap();
        drop(acc);
        assert!(worker.join().is_ok());
    }
}
