//! The least-squares core of `host-cli identify`: the streaming per-channel TSQR
//! ([`Accumulator`]) against the textbook batch approach on the same rows (stack the whole
//! weighted regressor, one column-pivoted QR, solve), for the 7-joint arm's base wrench
//! (53 base parameters, 6 channels). Also the regressor rows of one sample.
//!
//! Run: `cargo bench -p kraken-identify --bench identify`. Compare the two `lstsq` lines of
//! the same run (same rows, same machine state).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use kraken_dynamics::{BaseMotion, models};
use kraken_identify::accumulate::Accumulator;
use kraken_identify::layout::{Channels, Layout};
use kraken_identify::rows::row_model;
use kraken_identify::structure::BaseStructure;
use std::hint::black_box;

/// Base-regressor rows of the 7-joint arm on a smooth multi-sine, and the measured wrench
/// they predict (plus a little deterministic noise).
struct Data {
    p: usize,
    rows: Vec<f64>,
    measured: Vec<f64>,
}

fn data(samples: usize) -> Data {
    let chain = models::builtin("kraken_7dof").expect("built-in");
    let model = row_model(&chain, BaseMotion::EARTH);
    let layout = Layout { dof: 7, motor: false, offset: true };
    let channels = Channels { wrench: true, torques: false };
    let limits: Vec<(f64, f64)> = chain.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect();
    let structure = BaseStructure::analyse(&*model, layout, channels, &limits, 1).expect("analysable");
    let (p, cols) = (structure.rank(), layout.len());
    let theta = layout.prior(&chain);
    let beta = structure.base_values(&theta);
    let mut full = vec![0.0; 6 * cols];
    let (mut rows, mut measured) = (Vec::with_capacity(samples * 6 * p), Vec::with_capacity(samples * 6));
    let mut sel = vec![0.0; p];
    for k in 0..samples {
        let t = k as f64 * 0.002;
        let mut q = [0.0; 7];
        let mut qd = [0.0; 7];
        let mut qdd = [0.0; 7];
        for j in 0..7 {
            let w = 2.0 * std::f64::consts::PI * (0.1 + 0.037 * j as f64);
            q[j] = 0.8 * (w * t + j as f64).sin();
            qd[j] = 0.8 * w * (w * t + j as f64).cos();
            qdd[j] = -0.8 * w * w * (w * t + j as f64).sin();
        }
        model.rows(&layout, channels, &q, &qd, &qdd, &mut full);
        for c in 0..6 {
            structure.select(&full[c * cols..(c + 1) * cols], &mut sel);
            let y: f64 = sel.iter().zip(&beta).map(|(a, b)| a * b).sum();
            rows.extend_from_slice(&sel);
            measured.push(y + 1e-3 * ((k * 7 + c * 13) % 17) as f64 / 17.0);
        }
    }
    Data { p, rows, measured }
}

fn streaming(d: &Data) -> Vec<f64> {
    let mut acc = Accumulator::new(6, d.p);
    for (rows, y) in d.rows.chunks_exact(6 * d.p).zip(d.measured.chunks_exact(6)) {
        acc.push(rows, y);
    }
    acc.finish().solve(&[1.0; 6]).beta
}

fn batch(d: &Data) -> Vec<f64> {
    let n = d.measured.len();
    let a = Mat::<f64>::from_fn(n, d.p, |i, j| d.rows[i * d.p + j]);
    let y = Mat::<f64>::from_fn(n, 1, |i, _| d.measured[i]);
    let x = a.col_piv_qr().solve_lstsq(y);
    (0..d.p).map(|i| x[(i, 0)]).collect()
}

fn bench(c: &mut Criterion) {
    let samples = 30_000; // 60 s at 500 Hz
    let d = data(samples);
    // Both answer the same problem.
    let (s, b) = (streaming(&d), batch(&d));
    let worst = s.iter().zip(&b).map(|(x, y)| (x - y).abs() / (1.0 + y.abs())).fold(0.0, f64::max);
    assert!(worst < 1e-8, "streaming and batch differ by {worst}");

    let mut group = c.benchmark_group("identify");
    group.sample_size(10);
    group.throughput(Throughput::Elements(samples as u64));
    group.bench_function(BenchmarkId::new("lstsq", "streaming_tsqr"), |bch| {
        bch.iter(|| streaming(black_box(&d)))
    });
    group.bench_function(BenchmarkId::new("lstsq", "batch_col_piv_qr"), |bch| {
        bch.iter(|| batch(black_box(&d)))
    });
    group.finish();

    let chain = models::builtin("kraken_7dof").expect("built-in");
    let model = row_model(&chain, BaseMotion::EARTH);
    let layout = Layout { dof: 7, motor: false, offset: true };
    let channels = Channels { wrench: true, torques: false };
    let mut full = vec![0.0; 6 * layout.len()];
    let (q, qd, qdd) = ([0.3; 7], [0.5; 7], [-1.0; 7]);
    c.bench_function("identify/rows/kraken_7dof", |bch| {
        bch.iter(|| model.rows(&layout, channels, black_box(&q), black_box(&qd), black_box(&qdd), &mut full))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
