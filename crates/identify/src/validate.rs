//! Prediction of other logs with an identification result: per channel RMS error and its
//! ratio to the channel's spread (thesis Fig. 4.2-4.7), and the series to plot.
//!
//! The measured signals go through the same zero-phase filter as in the fit, so the
//! comparison is between the model and the signal it was fitted to, not the sensor noise.
//! The predictions, evaluated at the filtered states, then pass through that filter too,
//! with the measurements (parallel filtering): a nonlinear column such as the Coulomb
//! term's sign switches sharply at a reversal of the filtered rate, and filtering the
//! measured torque after the arm's friction did its switching is not the same as switching
//! on a filtered rate. Both sides of the comparison are then in the band the fit used.

use std::path::PathBuf;

use kraken_dynamics::HostChain;
use serde::{Deserialize, Serialize};

use crate::IdentifyError;
use crate::layout::Channels;
use crate::result::{IdentificationResult, Predictor};
use crate::signal::{BlockFilter, Filtered, ZeroPhaseLowPass};
use crate::source::{SampleSink, SourceStats, Topics, read_samples, sample_row};

/// Settings of a validation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ValidateOptions {
    /// Topics to read.
    pub topics: Topics,
    /// Points kept per channel for plotting (0: 4000).
    pub plot_points: usize,
}

/// Prediction quality of one channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelError {
    /// `Fx` .. `Mz`, `tau_1` ...
    pub name: String,
    /// RMS of measured (filtered) minus predicted.
    pub rms: f64,
    /// Standard deviation of the measured signal.
    pub spread: f64,
    /// `rms / spread`.
    pub ratio: f64,
    /// Largest absolute error.
    pub max: f64,
}

/// A validation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValidationReport {
    /// Per channel.
    pub channels: Vec<ChannelError>,
    /// Samples compared.
    pub samples: u64,
    /// Per log.
    pub logs: Vec<SourceStats>,
    /// Decimated series for plots: times (s).
    pub t: Vec<f64>,
    /// Per channel, measured (filtered) values at `t`.
    pub measured: Vec<Vec<f64>>,
    /// Per channel, predicted values at `t`.
    pub predicted: Vec<Vec<f64>>,
}

/// Running error statistics per channel: squared and largest error, and the measured
/// signal's mean and spread (Welford).
struct ErrorStats {
    n: u64,
    sq: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl ErrorStats {
    fn new(count: usize) -> Self {
        Self {
            n: 0,
            sq: vec![0.0; count],
            max: vec![0.0; count],
            mean: vec![0.0; count],
            m2: vec![0.0; count],
        }
    }

    fn push(&mut self, measured: &[f64], predicted: &[f64]) {
        self.n += 1;
        let n = self.n as f64;
        for c in 0..self.sq.len() {
            let y = measured[c];
            let e = y - predicted[c];
            self.sq[c] += e * e;
            self.max[c] = self.max[c].max(e.abs());
            let d = y - self.mean[c];
            self.mean[c] += d / n;
            self.m2[c] += d * (y - self.mean[c]);
        }
    }

    /// The channels' errors, `names` theirs.
    fn channels(&self, names: &[String]) -> Vec<ChannelError> {
        let n = self.n as f64;
        (0..self.sq.len())
            .map(|c| {
                let rms = (self.sq[c] / n).sqrt();
                let spread = (self.m2[c] / n).sqrt();
                ChannelError {
                    name: names[c].clone(),
                    rms,
                    spread,
                    ratio: rms / spread.max(1e-300),
                    max: self.max[c],
                }
            })
            .collect()
    }
}

/// The decimated series for the plots: every `stride`-th comparison, at most `2 keep`
/// points per channel.
struct PlotSeries {
    stride: usize,
    keep: usize,
    t: Vec<f64>,
    measured: Vec<Vec<f64>>,
    predicted: Vec<Vec<f64>>,
    /// Where the current log starts on the plot's time axis.
    t_offset: f64,
    /// The current log's last time.
    t_last: f64,
}

impl PlotSeries {
    fn new(count: usize, keep: usize) -> Self {
        Self {
            stride: 1,
            keep,
            t: Vec::new(),
            measured: vec![Vec::new(); count],
            predicted: vec![Vec::new(); count],
            t_offset: 0.0,
            t_last: 0.0,
        }
    }

    /// Comparison `index` (from 0, over all logs) at `t` of the current log.
    fn push(&mut self, index: u64, t: f64, measured: &[f64], predicted: &[f64]) {
        if (index as usize).is_multiple_of(self.stride) {
            self.t.push(self.t_offset + t);
            for c in 0..self.measured.len() {
                self.measured[c].push(measured[c]);
                self.predicted[c].push(predicted[c]);
            }
            if self.t.len() >= 2 * self.keep {
                // Halve the kept points: every other one, and keep every second from now on.
                let halve = |v: &mut Vec<f64>| *v = v.iter().step_by(2).copied().collect();
                halve(&mut self.t);
                self.measured.iter_mut().for_each(halve);
                self.predicted.iter_mut().for_each(halve);
                self.stride *= 2;
            }
        }
        self.t_last = self.t_last.max(t);
    }

    /// The next log: logs follow one another on the plot's time axis.
    fn next_log(&mut self) {
        self.t_offset += self.t_last + 1.0;
        self.t_last = 0.0;
    }
}

struct Sink<'a> {
    predictor: &'a mut Predictor,
    channels: Channels,
    cutoff_hz: f64,
    dof: usize,
    filter: Option<BlockFilter>,
    /// The second pass: measured (filtered) and predicted channels through the same filter.
    post: Option<BlockFilter>,
    pair: Vec<f64>,
    error: Option<IdentifyError>,
    row: Vec<f64>,
    pred: Vec<f64>,
    errors: ErrorStats,
    plot: PlotSeries,
}

impl<'a> Sink<'a> {
    fn new(
        predictor: &'a mut Predictor,
        channels: Channels,
        cutoff_hz: f64,
        dof: usize,
        keep: usize,
    ) -> Self {
        let count = channels.count(dof);
        Self {
            predictor,
            channels,
            cutoff_hz,
            dof,
            filter: None,
            post: None,
            pair: Vec::new(),
            error: None,
            row: Vec::new(),
            pred: vec![0.0; count],
            errors: ErrorStats::new(count),
            plot: PlotSeries::new(count, keep),
        }
    }

    /// A filtered sample: predict, and hand measured and predicted to the second pass.
    fn consume(&mut self, s: Filtered<'_>) {
        let count = self.channels.count(self.dof);
        self.predictor.predict(self.channels, s.q, s.qd, s.qdd, &mut self.pred);
        let Some(mut post) = self.post.take() else { return };
        let mut pair = std::mem::take(&mut self.pair);
        pair.clear();
        pair.extend_from_slice(&s.other[..count]);
        pair.extend_from_slice(&self.pred[..count]);
        post.push(s.t, &pair, &mut |p| self.compare(p.t, p.other));
        self.pair = pair;
        self.post = Some(post);
    }

    fn finish_segment(&mut self) {
        if let Some(mut filter) = self.filter.take() {
            filter.finish(&mut |s| self.consume(s));
        }
        if let Some(mut post) = self.post.take() {
            post.finish(&mut |p| self.compare(p.t, p.other));
        }
    }

    /// `both`: the measured channels, then the predicted ones, both filtered.
    fn compare(&mut self, t: f64, both: &[f64]) {
        let (measured, predicted) = both.split_at(self.channels.count(self.dof));
        self.errors.push(measured, predicted);
        self.plot.push(self.errors.n - 1, t, measured, predicted);
    }
}

impl SampleSink for Sink<'_> {
    fn begin_segment(&mut self, rate_hz: f64) {
        match ZeroPhaseLowPass::new(self.cutoff_hz, rate_hz) {
            Ok(f) => {
                let (n, count) = (self.dof, self.channels.count(self.dof));
                self.post = Some(BlockFilter::new(f.clone(), 0, 2 * count));
                self.filter = Some(BlockFilter::new(f, n, count));
            }
            Err(e) => {
                self.error.get_or_insert(IdentifyError::Setting(e));
            }
        }
    }

    fn sample(&mut self, t: f64, q: &[f64], wrench: &[f64; 6], effort: &[f64]) {
        let Some(mut filter) = self.filter.take() else { return };
        sample_row(&mut self.row, q, wrench, if self.channels.torques { effort } else { &[] });
        let row = std::mem::take(&mut self.row);
        filter.push(t, &row, &mut |s| self.consume(s));
        self.row = row;
        self.filter = Some(filter);
    }

    fn end_segment(&mut self) {
        self.finish_segment();
    }
}

/// Predict the logs' base wrench (and joint torques, when the result fitted them and the
/// logs have efforts) and compare.
///
/// # Errors
/// The logs unusable ([`IdentifyError`]), the result not for this `chain`, or no sample
/// long enough to filter.
pub fn validate_logs(
    result: &IdentificationResult,
    chain: &HostChain,
    logs: &[PathBuf],
    options: &ValidateOptions,
) -> Result<ValidationReport, IdentifyError> {
    // Errors name the result by its model (its file path is the caller's).
    let mut predictor =
        Predictor::new(result, chain, std::path::Path::new(&format!("(result for {})", result.model)))?;
    let dof = chain.dof();
    let joint_names = crate::joint_names(chain);
    let torques = result.channels.torques
        && match logs.first() {
            Some(p) => crate::source::probe_efforts(p, &options.topics)?,
            None => false,
        };
    let channels = Channels { wrench: true, torques };
    let keep = if options.plot_points == 0 { 4000 } else { options.plot_points };
    let mut sink = Sink::new(&mut predictor, channels, result.filter.cutoff_hz, dof, keep);
    let mut stats = Vec::new();
    for path in logs {
        let mounting = result.sensor_mounting.as_ref();
        let s = read_samples(path, &options.topics, &joint_names, Some(torques), mounting, &mut sink)?;
        if let Some(e) = sink.error.take() {
            return Err(e);
        }
        stats.push(s);
        sink.plot.next_log();
    }
    if sink.errors.n == 0 {
        return Err(IdentifyError::TooShort { samples: 0, unknowns: 0, needed: 1 });
    }
    let Sink { errors, plot, .. } = sink;
    Ok(ValidationReport {
        channels: errors.channels(&channels.names(dof)),
        samples: errors.n,
        logs: stats,
        t: plot.t,
        measured: plot.measured,
        predicted: plot.predicted,
    })
}
