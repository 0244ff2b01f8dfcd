//! The union volume integration against closed forms: single shapes turned arbitrarily, two
//! spheres' lens, two crossing cylinders (Steinmetz, and a thinner one through a thicker
//! one by a 1-D integral), a sphere less another.

use core::f64::consts::PI;
use kraken_dynamics::geometry::Shape;
use kraken_dynamics::volume::{Moments, VolumeError, union_moments};
use kraken_dynamics::{Pose, Vec3};
use nalgebra::{Rotation3, Translation3};

fn at(x: f64, y: f64, z: f64, r: Rotation3<f64>) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), r)
}

/// An arbitrary turn, and a second one for the shapes' common frame.
fn turn() -> Rotation3<f64> {
    Rotation3::from_euler_angles(0.37, -1.1, 2.3)
}

/// Relative volume error and centroid error over `scale`.
fn check(m: &Moments, volume: f64, centroid: Vec3, scale: f64, what: &str) {
    let rel = (m.volume - volume).abs() / volume;
    let off = (m.centroid().unwrap() - centroid).norm() / scale;
    assert!(rel < 2e-5, "{what}: volume {} against {volume}: {rel:e}", m.volume);
    assert!(off < 2e-5, "{what}: centroid {:?} against {centroid:?}: {off:e}", m.centroid());
}

#[test]
fn single_shapes_turned_arbitrarily_have_their_closed_form_volume_and_centre() {
    let p = at(0.1, -0.2, 0.3, turn());
    let c = Vec3::new(0.1, -0.2, 0.3);
    let cases = [
        (Shape::Sphere { radius: 0.05 }, 4.0 / 3.0 * PI * 0.05_f64.powi(3)),
        (Shape::Cylinder { radius: 0.045, length: 0.4 }, PI * 0.045 * 0.045 * 0.4),
        (Shape::Cylinder { radius: 0.07, length: 0.14 }, PI * 0.07 * 0.07 * 0.14),
        (
            Shape::Capsule { radius: 0.03, length: 0.2 },
            PI * 0.03 * 0.03 * 0.2 + 4.0 / 3.0 * PI * 0.03_f64.powi(3),
        ),
        (Shape::Box { size: Vec3::new(0.3, 0.03, 0.05) }, 0.3 * 0.03 * 0.05),
    ];
    for (shape, volume) in cases {
        let m = union_moments(&[(p, shape)], &[]).unwrap();
        check(&m, volume, c, shape.bounding_radius(), &format!("{shape:?}"));
        // Axis-aligned too (faces parallel to the lines and to the planes).
        let m = union_moments(&[(Pose::translation(0.1, -0.2, 0.3), shape)], &[]).unwrap();
        check(&m, volume, c, shape.bounding_radius(), &format!("{shape:?} aligned"));
    }
}

/// The lens two balls of radii `r1`, `r2` at distance `d` share.
fn lens(r1: f64, r2: f64, d: f64) -> f64 {
    PI * (r1 + r2 - d).powi(2)
        * (d * d + 2.0 * d * r2 - 3.0 * r2 * r2 + 2.0 * d * r1 + 6.0 * r1 * r2 - 3.0 * r1 * r1)
        / (12.0 * d)
}

#[test]
fn two_spheres_count_their_lens_once() {
    let ball = |r: f64| 4.0 / 3.0 * PI * r * r * r;
    let r = turn();
    let axis = r * Vec3::x();
    for (r1, r2, d) in [(0.05, 0.05, 0.06), (0.05, 0.03, 0.04), (0.04, 0.04, 0.079)] {
        let p1 = at(0.0, 0.0, 0.0, r);
        let c2 = axis * d;
        let p2 = at(c2.x, c2.y, c2.z, r);
        let m = union_moments(&[(p1, Shape::Sphere { radius: r1 }), (p2, Shape::Sphere { radius: r2 })], &[])
            .unwrap();
        let volume = ball(r1) + ball(r2) - lens(r1, r2, d);
        // The lens' centroid along the axis, from the two caps (each cap of height h of a
        // ball of radius R: volume pi h² (3R - h)/3, centroid 3 (2R - h)² / (4 (3R - h)) from
        // the ball's centre).
        let x = (d * d - r2 * r2 + r1 * r1) / (2.0 * d);
        let cap = |rr: f64, h: f64| {
            (PI * h * h * (3.0 * rr - h) / 3.0, 3.0 * (2.0 * rr - h).powi(2) / (4.0 * (3.0 * rr - h)))
        };
        let (v1, z1) = cap(r1, r1 - x);
        let (v2, z2) = cap(r2, r2 - (d - x));
        assert!((v1 + v2 - lens(r1, r2, d)).abs() < 1e-12);
        let lens_moment = v1 * z1 + v2 * (d - z2);
        let centroid = axis * ((ball(r2) * d - lens_moment) / volume);
        check(&m, volume, centroid, d + r1 + r2, &format!("lens {r1} {r2} {d}"));
        // The same as one ball less the other: the first ball without the lens.
        let m = union_moments(&[(p1, Shape::Sphere { radius: r1 })], &[(p2, Shape::Sphere { radius: r2 })])
            .unwrap();
        check(
            &m,
            ball(r1) - lens(r1, r2, d),
            axis * (-lens_moment / (ball(r1) - lens(r1, r2, d))),
            d + r1 + r2,
            "less",
        );
    }
}

/// The volume of a cylinder of radius `r` through one of radius `big >= r`, the axes
/// crossing at right angles: `8 integral_0^r sqrt(big² - x²) sqrt(r² - x²) dx`, with
/// `x = r sin t` and Simpson's rule on the smooth integrand.
fn crossing(big: f64, r: f64) -> f64 {
    let n = 20_000;
    let f = |t: f64| (big * big - r * r * t.sin().powi(2)).sqrt() * r * r * t.cos().powi(2);
    let h = PI / 2.0 / n as f64;
    let s: f64 = (0..=n)
        .map(|k| {
            let w = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            w * f(k as f64 * h)
        })
        .sum();
    8.0 * s * h / 3.0
}

#[test]
fn a_cylinder_through_a_cylinder_counts_their_intersection_once() {
    // Steinmetz: two of radius r cross in 16 r³ / 3.
    approx::assert_relative_eq!(crossing(0.05, 0.05), 16.0 / 3.0 * 0.05_f64.powi(3), max_relative = 1e-10);
    let r = turn();
    let along = |v: Vec3| Rotation3::rotation_between(&Vec3::z(), &(r * v)).unwrap();
    for (big, small) in [(0.05, 0.05), (0.07, 0.05), (0.065, 0.045)] {
        let (l1, l2) = (0.3, 0.4);
        let a = (at(0.0, 0.0, 0.0, along(Vec3::x())), Shape::Cylinder { radius: big, length: l1 });
        // The second along y, off centre along it so its centroid is not the crossing's.
        let c2 = r * Vec3::new(0.0, 0.1, 0.0);
        let b = (at(c2.x, c2.y, c2.z, along(Vec3::y())), Shape::Cylinder { radius: small, length: l2 });
        let m = union_moments(&[a, b], &[]).unwrap();
        let (v1, v2, x) = (PI * big * big * l1, PI * small * small * l2, crossing(big, small));
        let volume = v1 + v2 - x;
        // The intersection is symmetric about the crossing point (the origin).
        let centroid = c2 * (v2 / volume);
        check(&m, volume, centroid, l2, &format!("crossing {big} {small}"));
    }
}

#[test]
fn the_model_pattern_a_tube_ending_on_a_housings_axis() {
    // As the 7-joint arm's links: a tube of radius 45 mm ending at the centre of a housing
    // of radius 60 mm (length 120 mm) across it: half the crossing volume is shared.
    let (big, small, l) = (0.06, 0.045, 0.4);
    let housing = (Pose::identity(), Shape::Cylinder { radius: big, length: 0.12 });
    let tube = (
        at(0.0, 0.0, -l / 2.0, Rotation3::identity())
            * at(0.0, 0.0, 0.0, Rotation3::from_axis_angle(&Vec3::y_axis(), 0.0)),
        Shape::Cylinder { radius: small, length: l },
    );
    // Housing along y, tube along z from -0.4 to 0.
    let housing = (at(0.0, 0.0, 0.0, Rotation3::from_axis_angle(&Vec3::x_axis(), PI / 2.0)), housing.1);
    let m = union_moments(&[housing, tube], &[]).unwrap();
    let volume = PI * big * big * 0.12 + PI * small * small * l - crossing(big, small) / 2.0;
    assert!((m.volume - volume).abs() / volume < 2e-5, "{} against {volume}", m.volume);
}

#[test]
fn bad_input_is_refused() {
    let s = (Pose::identity(), Shape::Sphere { radius: -1.0 });
    assert_eq!(union_moments(&[s], &[]), Err(VolumeError::BadShape { index: 0 }));
    let many = [(Pose::identity(), Shape::Sphere { radius: 0.1 }); 49];
    assert_eq!(union_moments(&many, &[]), Err(VolumeError::TooManyShapes { shapes: 49 }));
    let empty = union_moments(&[], &many[..3]).unwrap();
    assert_eq!(empty.volume, 0.0);
    assert!(empty.centroid().is_none());
}
