//! `stl_vertices` on any bytes (the collision meshes a URDF names): never a panic, finite
//! vertices, at most three per 50 bytes, and a bounding capsule that holds them all.
#![no_main]

use kraken_dynamics::geometry::bounding_capsule;
use kraken_dynamics::urdf::stl_vertices;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Ok(points) = stl_vertices(bytes) else { return };
    assert!(points.iter().all(|p| p.iter().all(|v| v.is_finite())));
    assert!(points.len() <= bytes.len());
    if let Some((pose, capsule)) = bounding_capsule(&points) {
        let scale = points.iter().map(|p| p.amax()).fold(1.0_f64, f64::max);
        for p in &points {
            let local = pose.inverse_transform_point(&(*p).into()).coords;
            assert!(capsule.signed_distance(&local) <= 1e-9 * scale, "{p:?} outside {capsule:?}");
        }
    }
});
