//! The numbers the experiments share: time, RMS and mean, windows of a run, step metrics, a fit.

use kraken_telemetry::TelemetrySample;

/// A sample's time (s).
pub(super) fn secs(s: &TelemetrySample) -> f64 {
    s.time_ns as f64 * 1e-9
}

/// The root mean square of `v` (NaN if empty).
pub(super) fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for x in v {
        sum += x * x;
        n += 1;
    }
    if n == 0 { f64::NAN } else { (sum / n as f64).sqrt() }
}

/// The mean of `v` (NaN if empty).
pub(super) fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for x in v {
        sum += x;
        n += 1;
    }
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// Every `k`-th point, so a figure stays light (500 Hz logs of tens of seconds).
pub(super) fn thin(points: Vec<(f64, f64)>, most: usize) -> Vec<(f64, f64)> {
    let k = points.len().div_ceil(most.max(1)).max(1);
    points.into_iter().step_by(k).collect()
}

/// The indices of the times `t` (s) in the last half second of a push at `t_push` held
/// `hold` s: where the response has settled.
pub(super) fn end_of_hold(t: &[f64], t_push: f64, hold: f64) -> impl Iterator<Item = usize> + '_ {
    (0..t.len()).filter(move |&i| t[i] > t_push + hold - 0.5 && t[i] < t_push + hold)
}

/// The indices of the times `t` (s) within a second of 15 s: the bell move's flat top (flat
/// within 1e-3 of its top for a few seconds around its centre).
pub(super) fn bell_top(t: &[f64]) -> impl Iterator<Item = usize> + '_ {
    (0..t.len()).filter(|&i| (t[i] - 15.0).abs() < 1.0)
}

/// Step metrics of `x` (after `from`) against its settled value `target`: overshoot
/// (share of the target) and the 2 % settling time from `from`.
pub(super) fn step_metrics(t: &[f64], x: &[f64], from: f64, until: f64, target: f64) -> (f64, f64) {
    let idx: Vec<usize> = (0..t.len()).filter(|&i| t[i] >= from && t[i] <= until).collect();
    let peak = idx.iter().map(|&i| x[i] * target.signum()).fold(f64::NEG_INFINITY, f64::max);
    let overshoot = (peak / target.abs() - 1.0).max(0.0);
    let band = 0.02 * target.abs();
    let last_out = idx.iter().rev().find(|&&i| (x[i] - target).abs() > band).map_or(from, |&i| t[i]);
    (overshoot, last_out - from)
}

/// The largest distance of the points from their least-squares parabola: what is left of
/// a slow approach (a heavy arm coming back to the obstacle) is oscillation.
pub(super) fn oscillation(points: &[(f64, f64)]) -> f64 {
    let t0 = points.first().map_or(0.0, |p| p.0);
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut aty = nalgebra::Vector3::<f64>::zeros();
    for &(t, y) in points {
        let x = t - t0;
        let a = nalgebra::Vector3::new(1.0, x, x * x);
        ata += a * a.transpose();
        aty += a * y;
    }
    let Some(c) = ata.cholesky().map(|c| c.solve(&aty)) else { return f64::INFINITY };
    points
        .iter()
        .map(|&(t, y)| (y - c[0] - c[1] * (t - t0) - c[2] * (t - t0).powi(2)).abs())
        .fold(0.0, f64::max)
}
