//! Least squares in bounded memory: per channel, the triangular factor of its stacked rows
//! `[Y1 | y]` is updated block by block (`R <- qr([R; block])`, the TSQR reduction), so an
//! hour of 500 Hz data needs a `(p + 1)²` matrix per channel, not the whole regressor.
//!
//! Keeping one factor per channel lets the channels be weighted after the data are read (by
//! the noise each one shows) and gives each channel's residual exactly:
//! `|R_c [beta; -1]|²` is the sum of squared residuals of channel `c`.
//!
//! Most reductions run on a worker thread, so that producing the rows (the caller's thread)
//! and the QR updates overlap: samples are gathered into one block buffer while the worker
//! folds earlier ones into the factors (`SPARE_BLOCKS` buffers in flight; the caller waits
//! only when the worker is that many blocks behind). The caller folds the cheapest
//! channels of each block itself before handing it over (at most `CALLER_SHARE` of the
//! work), so that neither thread sits waiting for the other. Each channel's factor holds only the
//! columns its rows can contain ([`ChannelColumns`]) and is updated in place (`qr_in_place`
//! on a preallocated `(w + BLOCK_ROWS) x w` matrix, `w` those columns and `y`), so nothing
//! is allocated per block.

use std::sync::mpsc::{Receiver, sync_channel};

use crate::feeder::Feeder;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::qr::no_pivoting::factor::{qr_in_place, qr_in_place_scratch, recommended_block_size};
use faer::linalg::solvers::SolveLstsq;
use faer::{Mat, Par};

/// Rows per channel gathered before a reduction.
pub const BLOCK_ROWS: usize = 1024;
/// Blocks beside the one being filled: the rows come in bursts (a filter block at a time),
/// so the worker is given several blocks' slack to keep busy between them.
const SPARE_BLOCKS: usize = 4;
const _: () = assert!(BLOCK_ROWS.is_multiple_of(TILE));

/// The largest share of the QR work the caller's thread takes on itself (it also makes the
/// rows). On the 7-joint base wrench 40 % gives the rows thread (rows and its QR) and the
/// worker times within a third of each other; 10 % measured the same end to end within this
/// VM's noise: the reading thread, not this split, sets the pace there.
const CALLER_SHARE: f64 = 0.4;

/// Rows interleaved in one tile of a [`Block`] (one cache line of `f64`).
const TILE: usize = 8;

/// A full or partial block of `rows` samples, `[row | y]` of every channel, in tiles of
/// [`TILE`] samples: with channel `c` holding `w_c` values (its columns and `y`) from offset
/// `o_c = w_0 + .. + w_(c-1)`, value `j` of channel `c` of sample `r` is at
/// `((r / TILE) W + o_c + j) TILE + r % TILE`, `W` the sum of the widths. Both sides then
/// touch memory in order: the caller writes a sample into consecutive cache lines, the
/// worker copies each line into a column of a factor matrix.
struct Block {
    data: Vec<f64>,
    rows: usize,
}

/// Which of the `p` unknowns each channel's rows can hold: the others are zero in every
/// row of that channel (structurally: a force channel of the base wrench has no inertia
/// column, a joint torque none of the links before it), so its factor leaves them out and
/// its QR works on fewer columns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelColumns {
    p: usize,
    columns: Vec<Vec<usize>>,
}

impl ChannelColumns {
    /// Every channel sees every unknown.
    pub fn all(channels: usize, p: usize) -> Self {
        Self { p, columns: vec![(0..p).collect(); channels] }
    }

    /// `columns[c]`: the unknowns channel `c` sees, each below `p`; sorted and deduplicated.
    pub fn new(p: usize, mut columns: Vec<Vec<usize>>) -> Self {
        for cols in &mut columns {
            cols.retain(|&j| j < p);
            cols.sort_unstable();
            cols.dedup();
        }
        Self { p, columns }
    }

    /// The columns channel `c` sees.
    pub fn of(&self, c: usize) -> &[usize] {
        &self.columns[c]
    }

    /// Values one sample of channel `c` puts in a block: its columns and `y`.
    fn width(&self, c: usize) -> usize {
        self.columns[c].len() + 1
    }

    /// Where each channel's values start in a tile line, and the line's width.
    fn offsets(&self) -> (Vec<usize>, usize) {
        let mut at = 0;
        let offsets = (0..self.columns.len())
            .map(|c| {
                let o = at;
                at += self.width(c);
                o
            })
            .collect();
        (offsets, at)
    }
}

/// Streaming QR of every channel's rows and right-hand side.
#[derive(Debug)]
pub struct Accumulator {
    p: usize,
    columns: ChannelColumns,
    /// Where each channel's values start in a sample's tile line, and the line's width.
    offsets: Vec<usize>,
    line: usize,
    /// The block being filled.
    filling: Vec<f64>,
    fill: usize,
    /// Rows per channel so far.
    rows: u64,
    /// Per channel: mean and sum of squared deviations of the measurements (Welford).
    mean: Vec<f64>,
    m2: Vec<f64>,
    /// The channels the caller's thread reduces itself ([`callers_channels`]), before each
    /// block goes to the worker.
    local: Factors,
    /// Full blocks to the worker; emptied buffers back.
    worker: Feeder<Block, Done>,
    free: Receiver<Vec<f64>>,
}

/// The QR state of some of the channels (the worker's, or the caller's share): per channel
/// the `(w_c + BLOCK_ROWS) x w_c` matrix whose top `w_c` rows hold the factor, and the QR's
/// scratch.
struct Factors {
    columns: ChannelColumns,
    /// The channels reduced here, and where each one's values start in a tile line.
    mine: Vec<usize>,
    offsets: Vec<usize>,
    line: usize,
    work: Vec<Mat<f64>>,
    /// Householder block size of each channel's in-place QR.
    blocks: Vec<usize>,
    householder: Mat<f64>,
    scratch: MemBuffer,
    /// Time spent reducing.
    busy: std::time::Duration,
}

impl std::fmt::Debug for Factors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Factors").field("channels", &self.mine).finish_non_exhaustive()
    }
}

impl Factors {
    fn new(columns: ChannelColumns, mine: Vec<usize>) -> Self {
        let params = Default::default();
        let widths: Vec<usize> = mine.iter().map(|&c| columns.width(c)).collect();
        let blocks: Vec<usize> =
            widths.iter().map(|&w| recommended_block_size::<f64>(w + BLOCK_ROWS, w)).collect();
        let req = widths
            .iter()
            .zip(&blocks)
            .map(|(&w, &b)| qr_in_place_scratch::<f64>(w + BLOCK_ROWS, w, b, Par::Seq, params))
            .reduce(|a, b| a.or(b))
            .unwrap_or_else(faer::dyn_stack::StackReq::empty);
        let (all_offsets, line) = columns.offsets();
        let widest = widths.iter().copied().max().unwrap_or(1);
        let block = blocks.iter().copied().max().unwrap_or(1);
        Self {
            work: widths.iter().map(|&w| Mat::zeros(w + BLOCK_ROWS, w)).collect(),
            columns,
            offsets: mine.iter().map(|&c| all_offsets[c]).collect(),
            mine,
            line,
            blocks,
            householder: Mat::zeros(block, widest),
            scratch: MemBuffer::new(req),
            busy: std::time::Duration::ZERO,
        }
    }

    /// `R_c <- R of [R_c; block_c]` for every channel.
    fn reduce(&mut self, block: &Block) {
        let started = std::time::Instant::now();
        let line = self.line;
        for t in 0..block.rows.div_ceil(TILE) {
            let n = TILE.min(block.rows - t * TILE);
            let tile = &block.data[t * line * TILE..(t + 1) * line * TILE];
            for (work, &o) in self.work.iter_mut().zip(&self.offsets) {
                let w = work.ncols();
                for (j, line) in tile[o * TILE..(o + w) * TILE].chunks_exact(TILE).enumerate() {
                    let col = work.col_mut(j).try_as_col_major_mut().expect("a Mat's columns are contiguous");
                    let dst = &mut col.as_slice_mut()[w + t * TILE..w + t * TILE + n];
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
        for (work, &hb) in self.work.iter_mut().zip(&self.blocks) {
            let w = work.ncols();
            let stacked = work.as_mut().subrows_mut(0, w + block.rows);
            qr_in_place(
                stacked,
                self.householder.as_mut().submatrix_mut(0, 0, hb, w),
                Par::Seq,
                MemStack::new(&mut self.scratch),
                Default::default(),
            );
            // The Householder vectors below the diagonal are not part of R.
            for j in 0..w {
                for i in j + 1..w {
                    work[(i, j)] = 0.0;
                }
            }
        }
        self.busy += started.elapsed();
    }

    /// Each of its channels' factor in the columns of all `p` unknowns and `y` (`(p + 1)²`,
    /// upper triangular: a channel's `j`-th column lands at its unknown's index, never left
    /// of `j`), with the channel's index; and the time spent reducing.
    fn into_factors(self) -> Done {
        let p = self.columns.p;
        let factors = self
            .work
            .iter()
            .zip(&self.mine)
            .map(|(work, &c)| {
                let cols = self.columns.of(c);
                let w = cols.len() + 1;
                let mut full = Mat::<f64>::zeros(p + 1, p + 1);
                for i in 0..w {
                    for (j, &to) in cols.iter().chain(std::iter::once(&p)).enumerate() {
                        full[(i, to)] = work[(i, j)];
                    }
                }
                (c, full)
            })
            .collect();
        (factors, self.busy)
    }
}

/// What a [`Factors`] ends with: `(channel, factor)` pairs and the time spent reducing.
type Done = (Vec<(usize, Mat<f64>)>, std::time::Duration);

/// Which channels the caller's thread reduces itself, so that it and the worker are both
/// busy: the cheapest (a QR update costs about `w²` per row, `w` the channel's columns),
/// while their share stays at most [`CALLER_SHARE`] of the work. None when there is one
/// channel.
fn callers_channels(columns: &ChannelColumns) -> Vec<usize> {
    let channels = columns.columns.len();
    let cost = |c: usize| (columns.width(c) as f64).powi(2);
    let total: f64 = (0..channels).map(cost).sum();
    let mut by_cost: Vec<usize> = (0..channels).collect();
    by_cost.sort_by(|&a, &b| cost(a).total_cmp(&cost(b)));
    let mut share = 0.0;
    let mut mine = Vec::new();
    for c in by_cost.into_iter().take(channels.saturating_sub(1)) {
        share += cost(c);
        if share > CALLER_SHARE * total {
            break;
        }
        mine.push(c);
    }
    mine.sort_unstable();
    mine
}

impl Accumulator {
    /// For `channels` channels and `p` base parameters, every channel seeing every one.
    /// Starts the worker thread.
    ///
    /// # Panics
    /// If the operating system cannot start a thread.
    pub fn new(channels: usize, p: usize) -> Self {
        Self::with_columns(ChannelColumns::all(channels, p))
    }

    /// For channels that each see only `columns.of(c)` of the unknowns: [`Accumulator::push`]
    /// still takes full rows, and the others' entries must be zero (they are left out).
    ///
    /// # Panics
    /// If the operating system cannot start a thread.
    pub fn with_columns(columns: ChannelColumns) -> Self {
        let channels = columns.columns.len();
        let (offsets, line) = columns.offsets();
        let size = BLOCK_ROWS * line;
        let (give_back, free) = sync_channel::<Vec<f64>>(SPARE_BLOCKS + 1);
        for _ in 0..SPARE_BLOCKS {
            give_back.send(vec![0.0; size]).expect("the receiver is here");
        }
        let local = callers_channels(&columns);
        let theirs: Vec<usize> = (0..channels).filter(|c| !local.contains(c)).collect();
        let worker_columns = columns.clone();
        let worker = Feeder::spawn("identify-qr", SPARE_BLOCKS, move |blocks| {
            let mut factors = Factors::new(worker_columns, theirs);
            for block in blocks {
                factors.reduce(&block);
                // The caller has stopped (finished or dropped): nothing to give back to.
                if give_back.send(block.data).is_err() {
                    break;
                }
            }
            factors.into_factors()
        });
        Self {
            p: columns.p,
            local: Factors::new(columns.clone(), local),
            columns,
            offsets,
            line,
            filling: vec![0.0; size],
            fill: 0,
            rows: 0,
            mean: vec![0.0; channels],
            m2: vec![0.0; channels],
            worker,
            free,
        }
    }

    /// Channels.
    pub fn channels(&self) -> usize {
        self.mean.len()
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
        let (p, r) = (self.p, self.fill);
        let tile = &mut self.filling[(r / TILE) * self.line * TILE..][..self.line * TILE];
        for (c, y) in measured.iter().enumerate() {
            let at = self.offsets[c] * TILE + r % TILE;
            let row = &rows[c * p..(c + 1) * p];
            let cols = self.columns.of(c);
            if cols.len() == p {
                for (j, v) in row.iter().enumerate() {
                    tile[at + j * TILE] = *v;
                }
            } else {
                for (j, &k) in cols.iter().enumerate() {
                    tile[at + j * TILE] = row[k];
                }
            }
            tile[at + cols.len() * TILE] = *y;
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
            Err(_) => self.worker.failed(),
        };
        let data = std::mem::replace(&mut self.filling, next);
        let block = Block { data, rows: self.fill };
        self.fill = 0;
        self.local.reduce(&block);
        self.worker.send(block);
    }

    /// Finish: the per-channel factors, measurement means and standard deviations.
    pub fn finish(mut self) -> Reduced {
        self.hand_over();
        let (mut factors, qr_time) = self.worker.finish();
        let (mine, local_qr_time) = self.local.into_factors();
        factors.extend(mine);
        factors.sort_by_key(|(c, _)| *c);
        let n = self.rows.max(1) as f64;
        Reduced {
            p: self.p,
            rows: self.rows,
            std: self.m2.iter().map(|m| (m / n).sqrt()).collect(),
            mean: std::mem::take(&mut self.mean),
            factors: factors.into_iter().map(|(_, f)| f).collect(),
            qr_time,
            local_qr_time,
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
    /// Time the worker thread spent in the QR updates.
    pub qr_time: std::time::Duration,
    /// Time the caller's thread spent in the QR updates of its own channels (inside
    /// [`Accumulator::push`] and [`Accumulator::finish`]).
    pub local_qr_time: std::time::Duration,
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

    /// Channels that see only some unknowns (zeros elsewhere in their rows): their factors
    /// on those columns alone give the same solution, residuals and combined factor as the
    /// factors on every column.
    #[test]
    fn channels_on_their_own_columns_equal_all_columns() {
        let (p, n) = (7, 2 * BLOCK_ROWS + TILE + 3);
        let columns = vec![vec![0, 2, 3], (0..p).collect(), vec![1, 4, 5, 6], vec![6]];
        let channels = columns.len();
        let mut rng = Rng::new(11);
        let truth: Vec<f64> = (0..p).map(|_| rng.range(-2.0, 2.0)).collect();
        let mut sparse = Accumulator::with_columns(ChannelColumns::new(p, columns.clone()));
        let mut dense = Accumulator::new(channels, p);
        let mut rows = vec![0.0; channels * p];
        let mut meas = vec![0.0; channels];
        for _ in 0..n {
            rows.fill(0.0);
            for (c, cols) in columns.iter().enumerate() {
                for &k in cols {
                    rows[c * p + k] = rng.range(-1.0, 1.0) * (k + 1) as f64;
                }
                let clean: f64 = (0..p).map(|k| rows[c * p + k] * truth[k]).sum();
                meas[c] = clean + 0.01 * rng.range(-1.0, 1.0);
            }
            sparse.push(&rows, &meas);
            dense.push(&rows, &meas);
        }
        let (sparse, dense) = (sparse.finish(), dense.finish());
        let weights = [1.0, 0.5, 2.0, 3.0];
        let (a, b) = (sparse.solve(&weights), dense.solve(&weights));
        for k in 0..p {
            assert!((a.beta[k] - b.beta[k]).abs() < 1e-12 * b.beta[k].abs().max(1.0), "{k}: {a:?} vs {b:?}");
        }
        assert!((a.residual - b.residual).abs() < 1e-9 * b.residual);
        for c in 0..channels {
            let (x, y) = (sparse.channel_residual(c, &b.beta), dense.channel_residual(c, &b.beta));
            assert!((x - y).abs() < 1e-9 * y, "channel {c}: {x} vs {y}");
        }
        // The same combined factor up to the signs of its rows.
        for i in 0..p {
            for j in 0..p {
                let (x, y) = (a.r[(i, j)].abs(), b.r[(i, j)].abs());
                assert!((x - y).abs() < 1e-9 * (1.0 + y), "R[{i}][{j}]: {x} vs {y}");
            }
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
        let worker = acc.worker.detach();
        drop(acc.free);
        assert!(worker.join().is_ok());
    }
}
