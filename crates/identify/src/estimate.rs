//! The identification itself: logs -> aligned samples -> filtered states -> base-regressor
//! rows -> streaming QR -> weighted least squares with standard deviations.

use std::path::PathBuf;

use faer::Mat;
use kraken_dynamics::{BaseMotion, HostChain};

use crate::IdentifyError;
use crate::accumulate::{Accumulator, Reduced};
use crate::layout::{Channels, Layout};
use crate::result::{
    BaseParameter, ChannelFit, FilterSettings, FitStatistics, IdentificationResult, OffsetReport,
};
use crate::rows::{RowModel, row_model};
use crate::signal::{BlockFilter, Filtered, ZeroPhaseLowPass, choose_cutoff};
use crate::source::{SampleSink, SourceStats, Topics, read_samples};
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
        }
    }
}

/// The default [`FitOptions::coulomb_band_rad_s`] (see docs/identification.md for how it
/// was chosen).
pub const DEFAULT_COULOMB_BAND_RAD_S: f64 = 0.01;

/// Seconds of data the automatic cut-off looks at.
const CUTOFF_WINDOW_S: f64 = 30.0;

struct Pipeline<'a> {
    model: Box<dyn RowModel>,
    structure: BaseStructure,
    layout: Layout,
    channels: Channels,
    cutoff_hz: Option<f64>,
    acc: Accumulator,
    filter: Option<BlockFilter>,
    /// With joint-torque rows: the rows and measurements through the filter once more
    /// (parallel filtering). The Coulomb column is a sign of the filtered rate, sharp at a
    /// reversal, while the measured torque was filtered after the arm's friction switched;
    /// filtering the rows too puts both in the same band (see docs/identification.md).
    post: Option<BlockFilter>,
    pair: Vec<f64>,
    /// Samples of the first segment kept until the cut-off is chosen.
    held: Vec<(f64, Vec<f64>)>,
    rate_hz: f64,
    rates: Vec<f64>,
    full: Vec<f64>,
    base: Vec<f64>,
    measured: Vec<f64>,
    progress: &'a mut dyn FnMut(u64),
    emitted: u64,
    unused_edges: u64,
}

impl Pipeline<'_> {
    fn width(&self) -> usize {
        let n = self.model.dof();
        n + 6 + if self.channels.torques { n } else { 0 }
    }

    fn start_filter(&mut self) -> Result<(), IdentifyError> {
        let cutoff = self.cutoff_hz.expect("chosen before the filter starts");
        let f = ZeroPhaseLowPass::new(cutoff, self.rate_hz).map_err(IdentifyError::Setting)?;
        let n = self.model.dof();
        if self.channels.torques {
            let count = self.channels.count(n);
            self.post = Some(BlockFilter::new(f.clone(), 0, count * self.structure.rank() + count));
        }
        self.filter = Some(BlockFilter::new(f, n, self.width() - n));
        Ok(())
    }

    fn consume(&mut self, s: Filtered<'_>) {
        let (layout, channels) = (self.layout, self.channels);
        self.model.rows(&layout, channels, s.q, s.qd, s.qdd, &mut self.full);
        let (cols, p) = (layout.len(), self.structure.rank());
        let count = channels.count(self.model.dof());
        for c in 0..count {
            self.structure.select(&self.full[c * cols..(c + 1) * cols], &mut self.base[c * p..(c + 1) * p]);
        }
        let Some(mut post) = self.post.take() else {
            self.measured[..count].copy_from_slice(&s.other[..count]);
            let (base, measured) = (std::mem::take(&mut self.base), std::mem::take(&mut self.measured));
            self.accumulate(&base, &measured);
            (self.base, self.measured) = (base, measured);
            return;
        };
        let mut pair = std::mem::take(&mut self.pair);
        pair.clear();
        pair.extend_from_slice(&self.base[..count * p]);
        pair.extend_from_slice(&s.other[..count]);
        post.push(s.t, &pair, &mut |f| {
            let (rows, measured) = f.other.split_at(count * p);
            self.accumulate(rows, measured);
        });
        self.pair = pair;
        self.post = Some(post);
    }

    /// One sample's base rows and measurements into the least squares.
    fn accumulate(&mut self, rows: &[f64], measured: &[f64]) {
        self.acc.push(rows, measured);
        self.emitted += 1;
        if self.emitted.is_multiple_of(4096) {
            (self.progress)(self.emitted);
        }
    }

    fn feed(&mut self, t: f64, values: &[f64]) {
        let mut filter = self.filter.take().expect("filter running");
        filter.push(t, values, &mut |s| self.consume(s));
        self.filter = Some(filter);
    }

    fn release_held(&mut self) -> Result<(), IdentifyError> {
        if self.cutoff_hz.is_none() {
            let n = self.model.dof();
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
        self.row.clear();
        self.row.extend_from_slice(q);
        self.row.extend_from_slice(wrench);
        if self.p.channels.torques {
            self.row.extend_from_slice(effort);
        }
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

    fn end_segment(&mut self) {
        if self.error.is_some() {
            return;
        }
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
        if let Some(mut post) = self.p.post.take() {
            let count = self.p.channels.count(self.p.model.dof());
            let p = self.p.structure.rank();
            post.finish(&mut |f| {
                let (rows, measured) = f.other.split_at(count * p);
                self.p.accumulate(rows, measured);
            });
            self.p.unused_edges += 2 * post.margin() as u64;
        }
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
    if logs.is_empty() {
        return Err(IdentifyError::Setting("no log given".into()));
    }
    let joint_names: Vec<String> = chain.joints().iter().map(|j| j.name.as_str().to_owned()).collect();
    // Whether torques are used is settled by the first log, then required of the others.
    let use_efforts = match options.use_efforts {
        Some(u) => u,
        None => crate::source::probe_efforts(&logs[0], &options.topics)?,
    };
    let channels = Channels { wrench: true, torques: use_efforts };
    let mut pipeline = Pipeline::new(chain, channels, options, progress)?;
    let mut stats = Vec::new();
    for path in logs {
        let mut sink = Sink { p: &mut pipeline, error: None, row: Vec::new() };
        let s = read_samples(path, &options.topics, &joint_names, Some(use_efforts), &mut sink)?;
        if let Some(e) = sink.error {
            return Err(e);
        }
        stats.push(s);
    }
    finish(chain, model_name, pipeline, options, stats)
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
    let n = chain.dof();
    let r = recording;
    let len = r.t.len();
    let torques = options.use_efforts.unwrap_or(!r.effort.is_empty());
    if r.q.len() != len || r.wrench.len() != len || (torques && r.effort.len() != len) {
        return Err(IdentifyError::Setting(format!(
            "{len} times but {} positions, {} wrenches, {} efforts",
            r.q.len(),
            r.wrench.len(),
            r.effort.len()
        )));
    }
    if len < 3 {
        return Err(IdentifyError::TooShort { samples: len, unknowns: 0, needed: 3 });
    }
    let channels = Channels { wrench: true, torques };
    let mut progress = |_| {};
    let mut pipeline = Pipeline::new(chain, channels, options, &mut progress)?;
    let mut spacing: Vec<f64> = r.t.windows(2).map(|w| w[1] - w[0]).collect();
    spacing.sort_by(f64::total_cmp);
    let h = spacing[spacing.len() / 2];
    if !(h > 0.0 && h.is_finite())
        || r.t.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(IdentifyError::Setting("times must be finite and strictly increasing".into()));
    }
    let mut sink = Sink { p: &mut pipeline, error: None, row: Vec::new() };
    sink.begin_segment(1.0 / h);
    let mut i = 0;
    let mut t = r.t[0];
    let mut q = vec![0.0; n];
    let mut e = vec![0.0; n];
    let mut w = [0.0; 6];
    for k in 0..len {
        let bad = |what: &str| IdentifyError::BadSample {
            path: PathBuf::from("<arrays>"),
            topic: what.into(),
            index: k,
            time_s: r.t[k],
            reason: "wrong length or not finite".into(),
        };
        if r.q[k].len() != n || !r.q[k].iter().all(|v| v.is_finite()) {
            return Err(bad("q"));
        }
        if !r.wrench[k].iter().all(|v| v.is_finite()) {
            return Err(bad("wrench"));
        }
        if torques && (r.effort[k].len() != n || !r.effort[k].iter().all(|v| v.is_finite())) {
            return Err(bad("effort"));
        }
    }
    while t <= r.t[len - 1] {
        while i + 2 < len && r.t[i + 1] <= t {
            i += 1;
        }
        let s = ((t - r.t[i]) / (r.t[i + 1] - r.t[i])).clamp(0.0, 1.0);
        for j in 0..n {
            q[j] = r.q[i][j] + s * (r.q[i + 1][j] - r.q[i][j]);
            if torques {
                e[j] = r.effort[i][j] + s * (r.effort[i + 1][j] - r.effort[i][j]);
            }
        }
        for c in 0..6 {
            w[c] = r.wrench[i][c] + s * (r.wrench[i + 1][c] - r.wrench[i][c]);
        }
        sink.sample(t, &q, &w, if torques { &e } else { &[] });
        t += h;
    }
    sink.end_segment();
    if let Some(e) = sink.error {
        return Err(e);
    }
    let stats = SourceStats {
        path: PathBuf::from("<arrays>"),
        joint_states: len,
        wrenches: len,
        joint_state_rate_hz: 1.0 / h,
        wrench_rate_hz: 1.0 / h,
        samples: len,
        segments: 1,
        out_of_order: 0,
        efforts: torques,
    };
    finish(chain, model_name, pipeline, options, vec![stats])
}

impl<'a> Pipeline<'a> {
    fn new(
        chain: &HostChain,
        channels: Channels,
        options: &FitOptions,
        progress: &'a mut dyn FnMut(u64),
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
        let p = structure.rank();
        let count = channels.count(n);
        Ok(Self {
            model,
            layout,
            channels,
            cutoff_hz: options.cutoff_hz,
            acc: Accumulator::new(count, p),
            filter: None,
            post: None,
            pair: Vec::new(),
            held: Vec::new(),
            rate_hz: 0.0,
            rates: Vec::new(),
            full: vec![0.0; count * layout.len()],
            base: vec![0.0; count * p],
            measured: vec![0.0; count],
            structure,
            progress,
            emitted: 0,
            unused_edges: 0,
        })
    }
}

/// Singular values of a small square matrix, largest first.
fn singular_values(m: &Mat<f64>) -> Vec<f64> {
    let mut s = m.singular_values().unwrap_or_default();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

fn finish(
    chain: &HostChain,
    model_name: &str,
    pipeline: Pipeline<'_>,
    options: &FitOptions,
    logs: Vec<SourceStats>,
) -> Result<IdentificationResult, IdentifyError> {
    let Pipeline { structure, layout, channels, cutoff_hz, acc, emitted, unused_edges, rates, .. } = pipeline;
    let p = structure.rank();
    let count = acc.channels();
    let needed = (10 * p).div_ceil(count).max(1000);
    if (emitted as usize) < needed {
        return Err(IdentifyError::TooShort { samples: emitted as usize, unknowns: p, needed });
    }
    let reduced: Reduced = acc.finish();
    let rows = reduced.rows as f64;
    // Weights: first by each channel's spread (unit free), then twice by the noise each
    // channel shows around the fit.
    let mut weights: Vec<f64> = reduced.std.iter().map(|s| 1.0 / s.max(1e-12)).collect();
    let mut solution = reduced.solve(&weights);
    for _ in 0..2 {
        weights = (0..count)
            .map(|c| {
                let rms = (reduced.channel_residual(c, &solution.beta) / rows).sqrt();
                1.0 / rms.max(1e-9 * reduced.std[c].max(1e-12))
            })
            .collect();
        solution = reduced.solve(&weights);
    }

    // Excitation: singular values of the weighted base regressor (= of its factor R), raw
    // and with unit-norm columns.
    let r = &solution.r;
    let s_raw = singular_values(r);
    let norms: Vec<f64> = (0..p).map(|j| r.col(j).norm_l2()).collect();
    let scaled = Mat::<f64>::from_fn(p, p, |i, j| r[(i, j)] / norms[j].max(1e-300));
    let s_scaled = singular_values(&scaled);
    let cond = |s: &[f64]| s.first().copied().unwrap_or(0.0) / s.last().copied().unwrap_or(0.0).max(1e-300);
    let (condition, condition_scaled) = (cond(&s_raw), cond(&s_scaled));
    let tol = (rows * count as f64).max(p as f64) * f64::EPSILON * s_scaled.first().copied().unwrap_or(0.0);
    let rank = s_scaled.iter().filter(|s| **s > tol).count();
    let names = layout.names();
    if rank < p || condition_scaled > options.max_condition || !solution.beta.iter().all(|b| b.is_finite()) {
        // The base parameters that the weakest direction is made of.
        let svd = scaled.thin_svd().ok();
        let poorly = svd
            .map(|svd| {
                let v = svd.V();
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
            })
            .unwrap_or_default();
        return Err(IdentifyError::NotExciting {
            rank,
            expected: p,
            condition: condition_scaled,
            poorly_excited: poorly,
        });
    }

    // Covariance: s² (R^T R)^-1 with s² the weighted residual per degree of freedom.
    let dof_resid = (rows * count as f64 - p as f64).max(1.0);
    let s2 = solution.residual * solution.residual / dof_resid;
    let mut rinv = Mat::<f64>::identity(p, p);
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(
        r.as_ref(),
        rinv.as_mut(),
        faer::Par::Seq,
    );
    let std: Vec<f64> =
        (0..p).map(|i| (s2 * (0..p).map(|j| rinv[(i, j)].powi(2)).sum::<f64>()).sqrt()).collect();

    let prior = layout.prior(chain);
    let theta = structure.full_from_base(&solution.beta, &prior);
    let base_parameters = (0..p)
        .map(|i| BaseParameter {
            name: format!("beta_{}", i + 1),
            definition: structure.definition(i),
            terms: structure.terms(i).into_iter().map(|(c, k)| (names[c].clone(), k)).collect(),
            value: solution.beta[i],
            std: std[i],
            relative_std_percent: 100.0 * std[i] / solution.beta[i].abs().max(1e-300),
        })
        .collect();
    let channel_names = channels.names(chain.dof());
    let channel_fits = (0..count)
        .map(|c| {
            let rms = (reduced.channel_residual(c, &solution.beta) / rows).sqrt();
            ChannelFit {
                name: channel_names[c].clone(),
                rms,
                spread: reduced.std[c],
                ratio: rms / reduced.std[c].max(1e-300),
                weight: weights[c],
            }
        })
        .collect();
    let offset = options.offset.then(|| {
        let start = layout.offset_start();
        OffsetReport {
            values: std::array::from_fn(|k| theta[start + k]),
            confounded_with: (0..6)
                .map(|k| structure.confounded_with(start + k).into_iter().map(|c| names[c].clone()).collect())
                .collect(),
        }
    });
    let joint_names: Vec<String> = chain.joints().iter().map(|j| j.name.as_str().to_owned()).collect();
    Ok(IdentificationResult {
        format: crate::result::FORMAT.into(),
        model: model_name.to_owned(),
        dof: chain.dof(),
        joint_names,
        layout,
        channels,
        gravity: options.gravity,
        coulomb_band_rad_s: options.coulomb_band_rad_s,
        parameter_names: names.clone(),
        prior,
        parameters: theta,
        base_parameters,
        offset,
        unidentifiable: structure.unidentifiable().into_iter().map(|c| names[c].clone()).collect(),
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
            rank,
            condition_number: condition,
            condition_number_scaled: condition_scaled,
            channels: channel_fits,
            logs,
        },
    })
}
