//! Contact location at 2 and 7 joints: the locator on a push at a random surface point, the
//! same state's Cartesian-admittance cycle as the baseline it is compared with (both in one
//! run).
//!
//! Run: `cargo bench -p kraken-control --bench contact`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use kraken_control::contact::{ContactLocator, LocatorConfig};
use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::{Chain, JointVector, Vec3, Wrench, models, point_wrench};
use std::hint::black_box;

/// Pushes at surface points of every link (the middle of each link's first collider's
/// side, pushed along its inward normal), with their joint torques.
fn pushes<const N: usize>(
    chain: &Chain<N>,
    geometry: &Geometry,
    q: &JointVector<N>,
) -> Vec<(Wrench, JointVector<N>)> {
    let poses = chain.link_poses(q);
    geometry
        .colliders()
        .iter()
        .map(|c| {
            let (p, n) = c.shape.surface_point(0.3, 0.5, 0.01);
            let x = c.pose_in_base(&poses[c.link]);
            let p = x.transform_point(&p.into()).coords;
            let f: Vec3 = -(x.rotation * n) * 10.0;
            let in_link = poses[c.link].inverse_transform_point(&p.into()).coords;
            let j = chain.point_jacobian(q, c.link, &in_link).unwrap();
            (point_wrench(&p, &f), j.fixed_rows::<3>(0).tr_mul(&f))
        })
        .collect()
}

fn bench_arm<const N: usize>(
    c: &mut Criterion,
    name: &str,
    chain: Chain<N>,
    geometry: Geometry,
    q: [f64; N],
) {
    let q = JointVector::<N>::from(q);
    let locator = ContactLocator::new(geometry, LocatorConfig::DEFAULT);
    let cases = pushes(&chain, &geometry, &q);
    let mut group = c.benchmark_group("contact");
    group.bench_function(BenchmarkId::new("base sensor alone", name), |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % cases.len();
            black_box(locator.locate(&chain, black_box(&q), black_box(&cases[k].0), None))
        })
    });
    group.bench_function(BenchmarkId::new("with joint torques", name), |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % cases.len();
            black_box(locator.locate(&chain, black_box(&q), black_box(&cases[k].0), Some(&cases[k].1)))
        })
    });
    // The baseline: the forward kinematics and tool Jacobian every cycle computes.
    group.bench_function(BenchmarkId::new("tool kinematics (baseline)", name), |b| {
        b.iter(|| black_box(chain.tool_kinematics(black_box(&q))))
    });
    group.finish();
}

fn contact(c: &mut Criterion) {
    bench_arm(c, "2-dof", models::lab_2dof(), models::lab_2dof_geometry(), [0.3, 0.9]);
    bench_arm(
        c,
        "7-dof",
        models::kraken_7dof(),
        models::kraken_7dof_geometry(),
        [0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2],
    );
}

criterion_group!(benches, contact);
criterion_main!(benches);
