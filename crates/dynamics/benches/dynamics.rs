//! Benchmarks of the dynamics kernels at 2 and 7 joints (firmware-sized chains), and the
//! 7-joint model in the host chain (capacity 12) to show the cost of padding.
//!
//! Run: `cargo bench -p kraken-dynamics --bench dynamics`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use kraken_dynamics::{BaseMotion, Chain, HostChain, JointVector, Vec3, models};
use std::hint::black_box;

/// A fixed set of states so that every iteration does real work on varied inputs.
fn states<const N: usize>(dof: usize) -> Vec<[JointVector<N>; 3]> {
    let mut s = 0x2545_F491_4F6C_DD1D_u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    (0..64)
        .map(|_| {
            let mut v = [JointVector::<N>::zeros(); 3];
            for x in &mut v {
                for i in 0..dof {
                    x[i] = next() * 2.0;
                }
            }
            v
        })
        .collect()
}

fn bench_chain<const N: usize, const P: usize, const R: usize, const Q: usize>(
    c: &mut Criterion,
    label: &str,
    chain: &Chain<N>,
) {
    let st = states::<N>(chain.dof());
    let base = BaseMotion {
        gravity: Vec3::new(0.0, 0.0, -9.80665),
        angular_velocity: Vec3::new(0.01, -0.02, 0.03),
        angular_acceleration: Vec3::new(0.1, 0.0, -0.1),
        linear_acceleration: Vec3::new(0.2, 0.1, 0.0),
        water_velocity: Vec3::zeros(),
    };
    let mut group = c.benchmark_group("dynamics");
    let mut k = 0usize;
    let mut pick = move || {
        k = (k + 1) % 64;
        k
    };
    group.bench_function(BenchmarkId::new("forward_kinematics", label), |b| {
        b.iter(|| chain.tool_pose(black_box(&st[pick()][0])))
    });
    group.bench_function(BenchmarkId::new("tool_jacobian", label), |b| {
        b.iter(|| chain.tool_jacobian(black_box(&st[pick()][0])))
    });
    // The controller's per-cycle workspace: one pass for both, against the two calls it
    // replaces (the ratio is the saving).
    group.bench_function(BenchmarkId::new("tool_pose_then_jacobian", label), |b| {
        b.iter(|| {
            let q = black_box(&st[pick()][0]);
            (chain.tool_pose(q), chain.tool_jacobian(q))
        })
    });
    group.bench_function(BenchmarkId::new("tool_kinematics", label), |b| {
        b.iter(|| chain.tool_kinematics(black_box(&st[pick()][0])))
    });
    group.bench_function(BenchmarkId::new("rnea", label), |b| {
        b.iter(|| {
            let s = &st[pick()];
            chain.rnea(black_box(&s[0]), black_box(&s[1]), black_box(&s[2]), black_box(&base))
        })
    });
    group.bench_function(BenchmarkId::new("base_wrench", label), |b| {
        b.iter(|| {
            let s = &st[pick()];
            chain.base_wrench(black_box(&s[0]), black_box(&s[1]), black_box(&s[2]), black_box(&base))
        })
    });
    group.bench_function(BenchmarkId::new("joint_regressor", label), |b| {
        b.iter(|| {
            let s = &st[pick()];
            chain.joint_regressor::<P>(black_box(&s[0]), black_box(&s[1]), black_box(&s[2]), black_box(&base))
        })
    });
    group.bench_function(BenchmarkId::new("base_regressor", label), |b| {
        b.iter(|| {
            let s = &st[pick()];
            chain.base_regressor::<P>(black_box(&s[0]), black_box(&s[1]), black_box(&s[2]), black_box(&base))
        })
    });
    // One pass for both (what identification with torques computes per sample), friction
    // columns included.
    group.bench_function(BenchmarkId::new("joint_and_base_regressor", label), |b| {
        b.iter(|| {
            let s = &st[pick()];
            chain.combined_regressor::<R, Q>(
                black_box(&s[0]),
                black_box(&s[1]),
                black_box(&s[2]),
                black_box(&base),
            )
        })
    });
    group.bench_function(BenchmarkId::new("mass_matrix", label), |b| {
        b.iter(|| chain.mass_matrix(black_box(&st[pick()][0])))
    });
    group.bench_function(BenchmarkId::new("forward_dynamics", label), |b| {
        b.iter(|| {
            let s = &st[pick()];
            chain.forward_dynamics(
                black_box(&s[0]),
                black_box(&s[1]),
                black_box(&s[2]),
                black_box(&base),
                None,
            )
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_chain::<2, 20, 8, 24>(c, "lab_2dof", &models::lab_2dof());
    bench_chain::<7, 70, 13, 84>(c, "kraken_7dof", &models::kraken_7dof());
    let host: HostChain = models::kraken_7dof().resized().expect("7 <= MAX_DOF");
    bench_chain::<12, 120, 18, 144>(c, "kraken_7dof_host", &host);
}

criterion_group! {
    name = dynamics;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(dynamics);
