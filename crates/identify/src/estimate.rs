//! The identification itself: logs -> aligned samples -> filtered states -> base-regressor
//! rows -> streaming QR -> weighted least squares with standard deviations.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use faer::Mat;
use kraken_dynamics::{BaseMotion, HostChain};
use kraken_formats::identification::SensorMounting;

use crate::IdentifyError;
use crate::accumulate::{Reduced, Solution};
use crate::layout::{Channels, Layout};
use crate::result::{
    BaseParameter, ChannelFit, FilterSettings, FitStatistics, IdentificationResult, OffsetReport,
};
use crate::rows::row_model;
use crate::rowstage::{RowStage, RowsDone};
use crate::signal::{BlockFilter, Filtered, ZeroPhaseLowPass, choose_cutoff};
use crate::source::{
    BASE_MOTION_LEN, SampleSink, SourceStats, Topics, median_spacing, read_samples, sample_row,
};
use crate::structure::BaseStructure;

/// Settings of a fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOptions {
    /// Topics to read.
    pub topics: Topics,
    /// Low-pass cut-off (Hz); `None`: chosen from the first 30 s of data
    /// ([`choose_cutoff`]).
    pub cutoff_hz: Option<f64>,
    /// Joint-torque rows: `Some(true)` required, `Some(false)` never, `None` when logged.
    pub use_efforts: Option<bool>,
    /// Estimate the sensor offset (six unknowns).
    pub offset: bool,
    /// Largest condition number (of the weighted base regressor with unit-norm columns)
    /// accepted; above it the logs do not excite the model enough.
    pub max_condition: f64,
    /// Gravity in the base (sensor) frame.
    pub gravity: [f64; 3],
    /// Velocity band of the Coulomb friction term in the joint-torque rows (rad/s): the
    /// sign becomes `tanh(qd / band)` ([`kraken_dynamics::Friction::coulomb_sign`]); 0 is
    /// the ideal sign. A rate estimated at rest is noise around zero, and the ideal sign
    /// turns it into `+-fc` of chatter. Stored in the result, whose predictions use it.
    pub coulomb_band_rad_s: f64,
    /// The sensor's mounting in the base frame: each reading is taken through it into the
    /// base frame before the fit (`host-cli calibrate` finds the rotation); `None`: the
    /// sensor frame is the base frame. Stored in the result.
    pub sensor_mounting: Option<SensorMounting>,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            topics: Topics::default(),
            cutoff_hz: None,
            use_efforts: None,
            offset: true,
            max_condition: 1e5,
            gravity: [0.0, 0.0, -kraken_dynamics::GRAVITY_EARTH],
            coulomb_band_rad_s: DEFAULT_COULOMB_BAND_RAD_S,
            sensor_mounting: None,
        }
    }
}

/// The default [`FitOptions::coulomb_band_rad_s`] (see docs/identification.md for how it
/// was chosen).
pub const DEFAULT_COULOMB_BAND_RAD_S: f64 = 0.01;

/// Where an identification's time went ([`identify_logs_timed`]). Three threads overlap:
/// the caller's reads, aligns, filters and queues the samples; the rows thread computes
/// their regressor rows and hands them to the QR thread. The total is the wall time, less
/// than the sum when the threads run side by side.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Reading the MCAP files: chunks decompressed, messages decoded from CDR and checked.
    pub read: Duration,
    /// Joint states and wrenches interpolated onto one uniform grid.
    pub align: Duration,
    /// The zero-phase low-pass and the differences (and choosing the cut-off).
    pub filter: Duration,
    /// Filtered samples handed to the rows thread (copies, and waiting for it when it is
    /// behind).
    pub queue: Duration,
    /// The base-regressor rows of every sample (and, with joint torques, their second
    /// filter pass), on the rows thread.
    pub regress: Duration,
    /// Rows copied into the QR thread's blocks, and waiting for it when it is behind, on
    /// the rows thread.
    pub hand_off: Duration,
    /// The QR updates of the channels the QR thread reduces.
    pub qr: Duration,
    /// The QR updates of the cheapest channels, which the rows thread reduces itself so
    /// that both threads are busy.
    pub qr_rows: Duration,
    /// Weighting, solving and the statistics after the last sample.
    pub solve: Duration,
    /// Wall time of the whole identification.
    pub total: Duration,
}

/// The stage clocks of a timed run.
#[derive(Debug, Default)]
struct Clocks {
    on: bool,
    /// In the sink's `sample` (filter and everything after it), in `consume` (the hand-over
    /// to the rows thread).
    sink: Duration,
    consume: Duration,
    read: Duration,
    /// Aligning including the time in the sink.
    align_and_sink: Duration,
}

impl Clocks {
    fn start(&self) -> Option<Instant> {
        self.on.then(Instant::now)
    }
}

/// Add the time since `started` (a timed run's) to `to`.
fn lap(to: &mut Duration, started: Option<Instant>) {
    if let Some(t) = started {
        *to += t.elapsed();
    }
}

/// Seconds of data the automatic cut-off looks at.
const CUTOFF_WINDOW_S: f64 = 30.0;

struct Pipeline<'a> {
    dof: usize,
    structure: BaseStructure,
    layout: Layout,
    channels: Channels,
    cutoff_hz: Option<f64>,
    filter: Option<BlockFilter>,
    /// The rows thread (and behind it the QR thread).
    rows: RowStage,
    /// Samples of the first segment kept until the cut-off is chosen.
    held: Vec<(f64, Vec<f64>)>,
    rate_hz: f64,
    rates: Vec<f64>,
    progress: &'a mut dyn FnMut(u64),
    /// Filtered samples handed to the rows thread.
    consumed: u64,
    unused_edges: u64,
    clocks: Clocks,
}

impl Pipeline<'_> {
    fn width(&self) -> usize {
        let n = self.dof;
        n + 6 + if self.channels.torques { n } else { 0 }
    }

    fn start_filter(&mut self) -> Result<(), IdentifyError> {
        let cutoff = self.cutoff_hz.expect("chosen before the filter starts");
        let f = ZeroPhaseLowPass::new(cutoff, self.rate_hz).map_err(IdentifyError::Setting)?;
        let n = self.dof;
        // With joint torques, the rows and measurements through the filter once more
        // (parallel filtering). The Coulomb column is a sign of the filtered rate, sharp at
        // a reversal, while the measured torque was filtered after the arm's friction
        // switched; filtering the rows too puts both in the same band (see
        // docs/identification.md).
        let post = self.channels.torques.then(|| {
            let count = self.channels.count(n);
            BlockFilter::new(f.clone(), 0, count * self.structure.rank() + count)
        });
        self.rows.start_segment(post);
        self.filter = Some(BlockFilter::new(f, n, self.width() - n));
        Ok(())
    }

    /// A filtered sample to the rows thread.
    fn consume(&mut self, s: Filtered<'_>) {
        let started = self.clocks.start();
        self.rows.push(&s);
        lap(&mut self.clocks.consume, started);
        self.consumed += 1;
        if self.consumed.is_multiple_of(4096) {
            (self.progress)(self.consumed);
        }
    }

    fn feed(&mut self, t: f64, values: &[f64]) {
        let mut filter = self.filter.take().expect("filter running");
        filter.push(t, values, &mut |s| self.consume(s));
        self.filter = Some(filter);
    }

    fn release_held(&mut self) -> Result<(), IdentifyError> {
        if self.cutoff_hz.is_none() {
            let n = self.dof;
            let q: Vec<Vec<f64>> = (0..n).map(|j| self.held.iter().map(|(_, v)| v[j]).collect()).collect();
            self.cutoff_hz = Some(choose_cutoff(&q, self.rate_hz));
        }
        self.start_filter()?;
        for (t, v) in std::mem::take(&mut self.held) {
            self.feed(t, &v);
        }
        Ok(())
    }
}

/// A [`SampleSink`] over the pipeline that remembers the first error (the sink cannot
/// return one).
struct Sink<'a, 'b> {
    p: &'a mut Pipeline<'b>,
    error: Option<IdentifyError>,
    row: Vec<f64>,
    /// The largest departure from a fixed base the log's base motion shows: gravity off the
    /// fit's (m/s²), angular velocity (rad/s), angular acceleration (rad/s²), linear
    /// acceleration (m/s²).
    moved: [f64; 4],
    /// The fit's gravity (base frame).
    gravity: [f64; 3],
}

/// A log whose base departs from a fixed one by more than these (gravity off by 0.3°,
/// 0.3°/s, 1 % of g) was recorded on a moving base.
const FIXED_BASE_TOLERANCE: [f64; 4] = [0.05, 0.005, 0.05, 0.1];

impl<'a, 'b> Sink<'a, 'b> {
    fn new(p: &'a mut Pipeline<'b>, gravity: [f64; 3]) -> Self {
        Self { p, error: None, row: Vec::new(), moved: [0.0; 4], gravity }
    }

    /// The first error the pipeline met, if any; a log on a moving base is refused (the
    /// rows assume a fixed base).
    fn result(self, path: &std::path::Path) -> Result<(), IdentifyError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let [g, w, a, l] = self.moved;
        if self.moved.iter().zip(FIXED_BASE_TOLERANCE).any(|(m, t)| *m > t) {
            let what = format!(
                "gravity up to {g:.3} m/s² off the fit's, angular velocity up to {w:.4} rad/s, angular \
                 acceleration up to {a:.4} rad/s², linear acceleration up to {l:.3} m/s²"
            );
            return Err(IdentifyError::MovingBase { path: path.to_owned(), what });
        }
        Ok(())
    }
}

impl Sink<'_, '_> {
    /// One sample into the filter (held until the cut-off is chosen).
    fn filtered_sample(&mut self, t: f64, q: &[f64], wrench: &[f64; 6], effort: &[f64]) {
        sample_row(&mut self.row, q, wrench, if self.p.channels.torques { effort } else { &[] });
        if self.p.filter.is_none() {
            self.p.held.push((t, self.row.clone()));
            if self.p.held.len() as f64 >= CUTOFF_WINDOW_S * self.p.rate_hz
                && let Err(e) = self.p.release_held()
            {
                self.error.get_or_insert(e);
            }
            return;
        }
        let row = std::mem::take(&mut self.row);
        self.p.feed(t, &row);
        self.row = row;
    }
}

impl SampleSink for Sink<'_, '_> {
    fn begin_segment(&mut self, rate_hz: f64) {
        self.p.rate_hz = rate_hz;
        self.p.rates.push(rate_hz);
        if self.p.cutoff_hz.is_some()
            && let Err(e) = self.p.start_filter()
        {
            self.error.get_or_insert(e);
        }
    }

    fn sample(&mut self, t: f64, q: &[f64], wrench: &[f64; 6], effort: &[f64]) {
        if self.error.is_some() {
            return;
        }
        let started = self.p.clocks.start();
        self.filtered_sample(t, q, wrench, effort);
        lap(&mut self.p.clocks.sink, started);
    }

    fn timed(&self) -> bool {
        self.p.clocks.on
    }

    fn source_time(&mut self, read: Duration, align_and_sink: Duration) {
        self.p.clocks.read += read;
        self.p.clocks.align_and_sink += align_and_sink;
    }

    fn wants_base_motion(&self) -> bool {
        true
    }

    fn base_motion(&mut self, base: &[f64; BASE_MOTION_LEN]) {
        let g = self.gravity;
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let off = [base[0] - g[0], base[1] - g[1], base[2] - g[2]];
        let now = [norm(&off), norm(&base[3..6]), norm(&base[6..9]), norm(&base[9..12])];
        for (m, v) in self.moved.iter_mut().zip(now) {
            *m = m.max(v);
        }
    }

    fn end_segment(&mut self) {
        if self.error.is_some() {
            return;
        }
        let started = self.p.clocks.start();
        self.flush_segment();
        lap(&mut self.p.clocks.sink, started);
    }
}

impl Sink<'_, '_> {
    /// The rest of the segment through the filters.
    fn flush_segment(&mut self) {
        if self.p.filter.is_none()
            && !self.p.held.is_empty()
            && let Err(e) = self.p.release_held()
        {
            self.error.get_or_insert(e);
            return;
        }
        if let Some(mut filter) = self.p.filter.take() {
            filter.finish(&mut |s| self.p.consume(s));
            self.p.unused_edges += 2 * filter.margin() as u64;
        }
        self.p.rows.end_segment();
    }
}

/// Identify `chain`'s base parameters from MCAP logs.
///
/// `model_name` is recorded in the result (a built-in name or the URDF path).
/// `progress` is called with the number of samples used so far.
///
/// # Errors
/// Every way the input can be unusable ([`IdentifyError`]); nothing is returned half done.
pub fn identify_logs(
    chain: &HostChain,
    model_name: &str,
    logs: &[PathBuf],
    options: &FitOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<IdentificationResult, IdentifyError> {
    identify(chain, model_name, logs, options, progress, false).map(|(result, _)| result)
}

/// [`identify_logs`], timing each stage ([`StageTimes`]; the clocks add about two reads
/// of the clock per message and three per sample).
///
/// # Errors
/// As [`identify_logs`].
pub fn identify_logs_timed(
    chain: &HostChain,
    model_name: &str,
    logs: &[PathBuf],
    options: &FitOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<(IdentificationResult, StageTimes), IdentifyError> {
    identify(chain, model_name, logs, options, progress, true)
}

fn identify(
    chain: &HostChain,
    model_name: &str,
    logs: &[PathBuf],
    options: &FitOptions,
    progress: &mut dyn FnMut(u64),
    timed: bool,
) -> Result<(IdentificationResult, StageTimes), IdentifyError> {
    let started = Instant::now();
    if logs.is_empty() {
        return Err(IdentifyError::Setting("no log given".into()));
    }
    let joint_names = crate::joint_names(chain);
    // Whether torques are used is settled by the first log, then required of the others.
    let use_efforts = match options.use_efforts {
        Some(u) => u,
        None => crate::source::probe_efforts(&logs[0], &options.topics)?,
    };
    let channels = Channels { wrench: true, torques: use_efforts };
    let mut pipeline = Pipeline::new(chain, channels, options, progress, timed)?;
    let mut stats = Vec::new();
    for path in logs {
        let mut sink = Sink::new(&mut pipeline, options.gravity);
        let mounting = options.sensor_mounting.as_ref();
        let s = read_samples(path, &options.topics, &joint_names, Some(use_efforts), mounting, &mut sink)?;
        sink.result(path)?;
        stats.push(s);
    }
    let c = std::mem::take(&mut pipeline.clocks);
    let mut times = StageTimes {
        read: c.read,
        align: c.align_and_sink.saturating_sub(c.sink),
        filter: c.sink.saturating_sub(c.consume),
        queue: c.consume,
        ..StageTimes::default()
    };
    let result = finish(chain, model_name, pipeline, options, stats, &mut times)?;
    times.total = started.elapsed();
    Ok((result, times))
}

/// Arrays of one recording for [`identify_samples`]: uniform or not, one row per sample.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Sample times (s), increasing.
    pub t: Vec<f64>,
    /// Joint positions per sample (model joint order).
    pub q: Vec<Vec<f64>>,
    /// Sensor readings per sample (load on the sensor, sensor frame).
    pub wrench: Vec<[f64; 6]>,
    /// Joint torques per sample, or empty.
    pub effort: Vec<Vec<f64>>,
}

/// Identify from arrays already in memory (Python's `kraken.identify`): the same pipeline
/// as [`identify_logs`] from the uniform-sampling step on (the rate is the median spacing of
/// `t`; the samples are resampled onto a uniform grid).
///
/// # Errors
/// As [`identify_logs`]; shapes that do not agree are [`IdentifyError::Setting`].
pub fn identify_samples(
    chain: &HostChain,
    model_name: &str,
    recording: &Recording,
    options: &FitOptions,
) -> Result<IdentificationResult, IdentifyError> {
    let torques = options.use_efforts.unwrap_or(!recording.effort.is_empty());
    recording.check_shapes(torques)?;
    let channels = Channels { wrench: true, torques };
    let mut progress = |_| {};
    let mut pipeline = Pipeline::new(chain, channels, options, &mut progress, false)?;
    let h = recording.step()?;
    recording.check_values(chain.dof(), torques)?;
    let mut sink = Sink::new(&mut pipeline, options.gravity);
    sink.begin_segment(1.0 / h);
    recording.resample(h, chain.dof(), torques, &mut sink);
    sink.end_segment();
    sink.result(std::path::Path::new(ARRAYS))?;
    let len = recording.t.len();
    let stats = SourceStats {
        path: PathBuf::from(ARRAYS),
        joint_states: len,
        wrenches: len,
        joint_state_rate_hz: 1.0 / h,
        wrench_rate_hz: 1.0 / h,
        samples: len,
        segments: 1,
        out_of_order: 0,
        efforts: torques,
    };
    finish(chain, model_name, pipeline, options, vec![stats], &mut StageTimes::default())
}

/// What errors and stats name a [`Recording`] by.
const ARRAYS: &str = "<arrays>";

impl Recording {
    /// As many positions, wrenches (and efforts, with `torques`) as times, and at least 3.
    fn check_shapes(&self, torques: bool) -> Result<(), IdentifyError> {
        let len = self.t.len();
        if self.q.len() != len || self.wrench.len() != len || (torques && self.effort.len() != len) {
            return Err(IdentifyError::Setting(format!(
                "{len} times but {} positions, {} wrenches, {} efforts",
                self.q.len(),
                self.wrench.len(),
                self.effort.len()
            )));
        }
        if len < 3 {
            return Err(IdentifyError::TooShort { samples: len, unknowns: 0, needed: 3 });
        }
        Ok(())
    }

    /// The uniform step: the median spacing of the times, which must be finite and strictly
    /// increasing.
    fn step(&self) -> Result<f64, IdentifyError> {
        let h = median_spacing(&self.t);
        if !(h > 0.0 && h.is_finite())
            || self.t.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(IdentifyError::Setting("times must be finite and strictly increasing".into()));
        }
        Ok(h)
    }

    /// Every sample of `dof` finite entries (efforts only with `torques`).
    fn check_values(&self, dof: usize, torques: bool) -> Result<(), IdentifyError> {
        let good = |v: &[f64]| v.len() == dof && v.iter().all(|x| x.is_finite());
        for k in 0..self.t.len() {
            let what = if !good(&self.q[k]) {
                "q"
            } else if !self.wrench[k].iter().all(|v| v.is_finite()) {
                "wrench"
            } else if torques && !good(&self.effort[k]) {
                "effort"
            } else {
                continue;
            };
            return Err(IdentifyError::BadSample {
                path: PathBuf::from(ARRAYS),
                topic: what.into(),
                index: k,
                time_s: self.t[k],
                reason: "wrong length or not finite".into(),
            });
        }
        Ok(())
    }

    /// The samples interpolated linearly onto the grid `t[0] + k h`, to `sink`.
    fn resample(&self, h: f64, dof: usize, torques: bool, sink: &mut dyn SampleSink) {
        let (t, len) = (&self.t, self.t.len());
        let (mut q, mut e, mut w) = (vec![0.0; dof], vec![0.0; dof], [0.0; 6]);
        let mut i = 0;
        let mut tk = t[0];
        while tk <= t[len - 1] {
            while i + 2 < len && t[i + 1] <= tk {
                i += 1;
            }
            let s = ((tk - t[i]) / (t[i + 1] - t[i])).clamp(0.0, 1.0);
            for j in 0..dof {
                q[j] = self.q[i][j] + s * (self.q[i + 1][j] - self.q[i][j]);
                if torques {
                    e[j] = self.effort[i][j] + s * (self.effort[i + 1][j] - self.effort[i][j]);
                }
            }
            for c in 0..6 {
                w[c] = self.wrench[i][c] + s * (self.wrench[i + 1][c] - self.wrench[i][c]);
            }
            sink.sample(tk, &q, &w, if torques { &e } else { &[] });
            tk += h;
        }
    }
}

impl<'a> Pipeline<'a> {
    fn new(
        chain: &HostChain,
        channels: Channels,
        options: &FitOptions,
        progress: &'a mut dyn FnMut(u64),
        timed: bool,
    ) -> Result<Self, IdentifyError> {
        let g = options.gravity;
        if !g.iter().all(|v| v.is_finite()) {
            return Err(IdentifyError::Setting("gravity must be finite".into()));
        }
        if !(options.max_condition.is_finite() && options.max_condition > 1.0) {
            return Err(IdentifyError::Setting(
                "the largest condition number must be finite and above 1".into(),
            ));
        }
        if let Some(fc) = options.cutoff_hz
            && !(fc.is_finite() && fc > 0.0)
        {
            return Err(IdentifyError::Setting(format!("cut-off {fc} Hz must be positive")));
        }
        let band = options.coulomb_band_rad_s;
        if !(band.is_finite() && band >= 0.0) {
            return Err(IdentifyError::Setting(format!(
                "Coulomb velocity band {band} rad/s must be 0 or positive"
            )));
        }
        let base = BaseMotion::fixed(kraken_dynamics::Vec3::new(g[0], g[1], g[2]));
        let model = row_model(&crate::result::with_coulomb_band(chain, band), base);
        let n = chain.dof();
        let layout = Layout { dof: n, motor: channels.torques, offset: options.offset };
        let limits: Vec<(f64, f64)> =
            chain.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect();
        let structure = BaseStructure::analyse(&*model, layout, channels, &limits, 1)?;
        // Each channel's QR on the base parameters it can hold (a force channel none of the
        // inertias): the same factors, about half the work on the base wrench.
        let columns = structure.channel_columns(&*model, &limits, 2);
        let rows = RowStage::start(model, layout, channels, structure.clone(), columns, timed);
        Ok(Self {
            dof: n,
            layout,
            channels,
            cutoff_hz: options.cutoff_hz,
            rows,
            filter: None,
            held: Vec::new(),
            rate_hz: 0.0,
            rates: Vec::new(),
            structure,
            progress,
            consumed: 0,
            unused_edges: 0,
            clocks: Clocks { on: timed, ..Clocks::default() },
        })
    }
}

/// Singular values of a small square matrix, largest first.
fn singular_values(m: &Mat<f64>) -> Vec<f64> {
    let mut s = m.singular_values().unwrap_or_default();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

/// The result of the accumulated rows: the weighted fit, checked for excitation, with the
/// parameters' standard deviations and the per-channel statistics; the QR worker's time and
/// the solve's into `times`.
fn finish(
    chain: &HostChain,
    model_name: &str,
    pipeline: Pipeline<'_>,
    options: &FitOptions,
    logs: Vec<SourceStats>,
    times: &mut StageTimes,
) -> Result<IdentificationResult, IdentifyError> {
    let Pipeline { structure, layout, channels, cutoff_hz, rows, unused_edges, rates, .. } = pipeline;
    let RowsDone { acc, emitted, unused_edges: post_edges, regress, hand_off } = rows.finish();
    (times.regress, times.hand_off) = (regress, hand_off);
    let unused_edges = unused_edges + post_edges;
    let p = structure.rank();
    let count = acc.channels();
    check_enough_samples(emitted, p, count)?;
    let reduced: Reduced = acc.finish();
    times.qr = reduced.qr_time;
    times.qr_rows = reduced.local_qr_time;
    // The rows thread's own QR ran inside its hand-overs.
    times.hand_off = times.hand_off.saturating_sub(reduced.local_qr_time);
    let solving = Instant::now();
    let (weights, solution) = weighted_solution(&reduced, count);
    let excitation = Excitation::of(&solution.r, reduced.rows as f64, count);
    excitation.check(&solution.beta, options.max_condition, &structure)?;
    let std = standard_deviations(&solution, reduced.rows as f64, count);

    let names = layout.names();
    let prior = layout.prior(chain);
    let theta = structure.full_from_base(&solution.beta, &prior);
    let mut result = IdentificationResult {
        format: crate::result::FORMAT.into(),
        model: model_name.to_owned(),
        dof: chain.dof(),
        joint_names: crate::joint_names(chain),
        layout,
        channels,
        gravity: options.gravity,
        sensor_mounting: options.sensor_mounting,
        coulomb_band_rad_s: options.coulomb_band_rad_s,
        parameter_names: names.clone(),
        base_parameters: base_parameters(&structure, &names, &solution.beta, &std),
        offset: options.offset.then(|| offset_report(&structure, layout, &theta, &names)),
        unidentifiable: structure.unidentifiable().into_iter().map(|c| names[c].clone()).collect(),
        prior,
        parameters: theta,
        filter: FilterSettings {
            kind: "butterworth, forward-backward (zero phase)".into(),
            order: crate::signal::FILTER_ORDER,
            cutoff_hz: cutoff_hz.unwrap_or(0.0),
            differentiation: "5-point central differences of the filtered positions".into(),
            rates_hz: rates,
        },
        fit: FitStatistics {
            samples: emitted,
            edge_samples_unused: unused_edges,
            rank: excitation.rank,
            condition_number: excitation.condition,
            condition_number_scaled: excitation.condition_scaled,
            channels: channel_fits(&reduced, &solution.beta, &weights, &channels.names(chain.dof())),
            logs,
        },
    };
    // The same predictions from links that are each physical, where the a-priori values
    // of what the data cannot see leave one that is not.
    if let Some(physical) = crate::physical::physical_equivalent(&result) {
        result.offset = options.offset.then(|| offset_report(&structure, layout, &physical, &names));
        result.parameters = physical;
    }
    times.solve = solving.elapsed();
    Ok(result)
}

/// Enough samples for `p` unknowns over `count` channels: ten rows per unknown, and at
/// least 1000 samples.
fn check_enough_samples(emitted: u64, p: usize, count: usize) -> Result<(), IdentifyError> {
    let needed = (10 * p).div_ceil(count).max(1000);
    if (emitted as usize) < needed {
        return Err(IdentifyError::TooShort { samples: emitted as usize, unknowns: p, needed });
    }
    Ok(())
}

/// RMS of channel `c`'s residual at `beta`.
fn channel_rms(reduced: &Reduced, c: usize, beta: &[f64]) -> f64 {
    (reduced.channel_residual(c, beta) / reduced.rows as f64).sqrt()
}

/// The weighted least squares and its weights per channel: first by each channel's spread
/// (unit free), then twice by the noise each channel shows around the fit.
fn weighted_solution(reduced: &Reduced, count: usize) -> (Vec<f64>, Solution) {
    let mut weights: Vec<f64> = reduced.std.iter().map(|s| 1.0 / s.max(1e-12)).collect();
    let mut solution = reduced.solve(&weights);
    for _ in 0..2 {
        weights = (0..count)
            .map(|c| 1.0 / channel_rms(reduced, c, &solution.beta).max(1e-9 * reduced.std[c].max(1e-12)))
            .collect();
        solution = reduced.solve(&weights);
    }
    (weights, solution)
}

/// How well the data excite the base parameters: from the singular values of the weighted
/// base regressor (= of its factor R), raw and with unit-norm columns.
struct Excitation {
    /// R with unit-norm columns.
    scaled: Mat<f64>,
    /// Numerical rank of `scaled`.
    rank: usize,
    /// Condition number of R.
    condition: f64,
    /// Condition number of `scaled`.
    condition_scaled: f64,
}

impl Excitation {
    /// `r`: the weighted `p x p` factor of `rows` samples of `count` channels each.
    fn of(r: &Mat<f64>, rows: f64, count: usize) -> Self {
        let p = r.ncols();
        let s_raw = singular_values(r);
        let norms: Vec<f64> = (0..p).map(|j| r.col(j).norm_l2()).collect();
        let scaled = Mat::<f64>::from_fn(p, p, |i, j| r[(i, j)] / norms[j].max(1e-300));
        let s_scaled = singular_values(&scaled);
        let cond =
            |s: &[f64]| s.first().copied().unwrap_or(0.0) / s.last().copied().unwrap_or(0.0).max(1e-300);
        let tol =
            (rows * count as f64).max(p as f64) * f64::EPSILON * s_scaled.first().copied().unwrap_or(0.0);
        let rank = s_scaled.iter().filter(|s| **s > tol).count();
        Self { rank, condition: cond(&s_raw), condition_scaled: cond(&s_scaled), scaled }
    }

    /// The fit `beta` is usable: full rank, conditioned within `max_condition`, finite.
    ///
    /// # Errors
    /// [`IdentifyError::NotExciting`] naming the base parameters worst determined.
    fn check(
        &self,
        beta: &[f64],
        max_condition: f64,
        structure: &BaseStructure,
    ) -> Result<(), IdentifyError> {
        let p = structure.rank();
        if self.rank < p || self.condition_scaled > max_condition || !beta.iter().all(|b| b.is_finite()) {
            return Err(IdentifyError::NotExciting {
                rank: self.rank,
                expected: p,
                condition: self.condition_scaled,
                poorly_excited: self.poorly_excited(structure),
            });
        }
        Ok(())
    }

    /// The base parameters that the weakest direction is made of (its three largest parts).
    fn poorly_excited(&self, structure: &BaseStructure) -> String {
        let Ok(svd) = self.scaled.thin_svd() else { return String::new() };
        let (p, v) = (self.scaled.ncols(), svd.V());
        let (mut k, mut smallest) = (0, f64::INFINITY);
        for i in 0..p {
            if svd.S()[i] < smallest {
                smallest = svd.S()[i];
                k = i;
            }
        }
        let mut parts: Vec<(usize, f64)> = (0..p).map(|i| (i, v[(i, k)].abs())).collect();
        parts.sort_by(|a, b| b.1.total_cmp(&a.1));
        parts.iter().take(3).map(|(i, _)| structure.definition(*i)).collect::<Vec<_>>().join("; ")
    }
}

/// Standard deviations of the base parameters from the covariance s² (R^T R)^-1, with s²
/// the weighted residual per degree of freedom (`rows` samples of `count` channels).
fn standard_deviations(solution: &Solution, rows: f64, count: usize) -> Vec<f64> {
    let (r, p) = (&solution.r, solution.r.ncols());
    let dof_resid = (rows * count as f64 - p as f64).max(1.0);
    let s2 = solution.residual * solution.residual / dof_resid;
    let mut rinv = Mat::<f64>::identity(p, p);
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(
        r.as_ref(),
        rinv.as_mut(),
        faer::Par::Seq,
    );
    (0..p).map(|i| (s2 * (0..p).map(|j| rinv[(i, j)].powi(2)).sum::<f64>()).sqrt()).collect()
}

/// The base parameters' definitions, values and standard deviations (`names`: the
/// unknowns').
fn base_parameters(
    structure: &BaseStructure,
    names: &[String],
    beta: &[f64],
    std: &[f64],
) -> Vec<BaseParameter> {
    (0..structure.rank())
        .map(|i| BaseParameter {
            name: format!("beta_{}", i + 1),
            definition: structure.definition(i),
            terms: structure.terms(i).into_iter().map(|(c, k)| (names[c].clone(), k)).collect(),
            value: beta[i],
            std: std[i],
            relative_std_percent: 100.0 * std[i] / beta[i].abs().max(1e-300),
        })
        .collect()
}

/// Each channel's residual against its spread and the weight it had.
fn channel_fits(reduced: &Reduced, beta: &[f64], weights: &[f64], names: &[String]) -> Vec<ChannelFit> {
    (0..weights.len())
        .map(|c| {
            let rms = channel_rms(reduced, c, beta);
            ChannelFit {
                name: names[c].clone(),
                rms,
                spread: reduced.std[c],
                ratio: rms / reduced.std[c].max(1e-300),
                weight: weights[c],
            }
        })
        .collect()
}

/// The sensor offset's six values (of the full parameters `theta`) and what each is
/// confounded with.
fn offset_report(structure: &BaseStructure, layout: Layout, theta: &[f64], names: &[String]) -> OffsetReport {
    let start = layout.offset_start();
    OffsetReport {
        values: std::array::from_fn(|k| theta[start + k]),
        confounded_with: (0..6)
            .map(|k| structure.confounded_with(start + k).into_iter().map(|c| names[c].clone()).collect())
            .collect(),
    }
}
