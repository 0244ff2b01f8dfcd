//! The arm's surface: simple convex shapes fixed to the links (URDF `<collision>`
//! elements, or the built-in models' geometry), for locating a contact from the base
//! wrench.
//!
//! Every shape sits centred at the origin of its own frame, which a [`Collider`] places in
//! its link's frame; cylinders and capsules lie along their frame's z axis (the URDF
//! convention), a box's size is its full edge lengths. Per shape: the signed distance
//! (negative inside), its gradient (the outward normal on the surface), the closest
//! surface point, the interval of a line inside the shape, and an area-uniform map from
//! the unit cube to the surface (for tests and for sampling contacts).
//!
//! [`Geometry`] holds up to [`MAX_COLLIDERS`] colliders in a fixed array: built once at
//! start-up, read without allocation in the loop.

use crate::{Pose, Vec3};
use core::f64::consts::PI;
use nalgebra::{Rotation3, Translation3};

/// Most colliders a [`Geometry`] holds (about four per link of a 7-joint arm).
pub const MAX_COLLIDERS: usize = 32;

/// Below this a direction component is treated as zero (a line parallel to a face).
const PARALLEL: f64 = 1e-12;

/// A convex shape centred at the origin of its frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A ball.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// A cylinder along z, its faces at `z = +-length/2`.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Length along z (m).
        length: f64,
    },
    /// A cylinder along z with a hemisphere on each face: every point within `radius` of
    /// the segment `z in [-length/2, length/2]` (total length `length + 2 radius`).
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Length of the segment between the hemispheres' centres (m).
        length: f64,
    },
    /// A box with its edges along the frame's axes.
    Box {
        /// Full edge lengths along x, y, z (m).
        size: Vec3,
    },
}

/// Why a shape or collider was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// A dimension that is not a positive finite number (a capsule's or cylinder's length
    /// may be zero only for a capsule: a sphere).
    #[error("collider {index}: a shape dimension is not a positive finite number")]
    BadShape {
        /// Index the collider would have had.
        index: usize,
    },
    /// A placement that is not finite.
    #[error("collider {index}: its origin is not finite")]
    NotFinite {
        /// Index the collider would have had.
        index: usize,
    },
    /// More colliders than [`MAX_COLLIDERS`].
    #[error("at most {MAX_COLLIDERS} colliders")]
    TooMany,
    /// A collider on a link the chain does not have.
    #[error("collider {index} is on link {link} of a {dof}-joint chain")]
    NoSuchLink {
        /// Collider index.
        index: usize,
        /// Its link.
        link: usize,
        /// The chain's joint count.
        dof: usize,
    },
}

fn sqrt(x: f64) -> f64 {
    libm::sqrt(x)
}

/// `+1` for zero and positive values, `-1` for negative ones.
fn sign(x: f64) -> f64 {
    if x < 0.0 { -1.0 } else { 1.0 }
}

/// A unit vector along `v`, or `fallback` when `v` is (nearly) zero.
fn unit_or(v: Vec3, fallback: Vec3) -> Vec3 {
    let n = v.norm();
    if n > 1e-300 { v / n } else { fallback }
}

/// The interval of `t` where `lo <= o + t d <= hi` along one axis, `None` if empty.
fn slab(o: f64, d: f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    if d.abs() < PARALLEL {
        return (o >= lo && o <= hi).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let (a, b) = ((lo - o) / d, (hi - o) / d);
    Some(if a <= b { (a, b) } else { (b, a) })
}

fn intersect(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    let ((a0, a1), (b0, b1)) = (a?, b?);
    let (t0, t1) = (a0.max(b0), a1.min(b1));
    (t0 <= t1).then_some((t0, t1))
}

fn union(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some((a0, a1)), Some((b0, b1))) => Some((a0.min(b0), a1.max(b1))),
        (one, None) | (None, one) => one,
    }
}

/// The interval where `|o + t d - c| <= r` (`d` a unit vector).
fn ball_interval(o: &Vec3, d: &Vec3, c: &Vec3, r: f64) -> Option<(f64, f64)> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.norm_squared() - r * r);
    if disc < 0.0 {
        return None;
    }
    let s = sqrt(disc);
    Some((-b - s, -b + s))
}

impl Shape {
    /// True when every dimension is a positive finite number (a capsule's length may be
    /// zero).
    pub fn is_valid(&self) -> bool {
        let pos = |x: f64| x.is_finite() && x > 0.0;
        match *self {
            Shape::Sphere { radius } => pos(radius),
            Shape::Cylinder { radius, length } => pos(radius) && pos(length),
            Shape::Capsule { radius, length } => pos(radius) && length.is_finite() && length >= 0.0,
            Shape::Box { size } => size.iter().all(|&s| pos(s)),
        }
    }

    /// Signed distance from `p` (shape frame, m) to the surface: negative inside.
    pub fn signed_distance(&self, p: &Vec3) -> f64 {
        match *self {
            Shape::Sphere { radius } => p.norm() - radius,
            Shape::Cylinder { radius, length } => {
                let dr = sqrt(p.x * p.x + p.y * p.y) - radius;
                let dz = p.z.abs() - length / 2.0;
                let (or, oz) = (dr.max(0.0), dz.max(0.0));
                let outside = sqrt(or * or + oz * oz);
                outside + dr.max(dz).min(0.0)
            }
            Shape::Capsule { radius, length } => {
                let h = length / 2.0;
                (p - Vec3::new(0.0, 0.0, p.z.clamp(-h, h))).norm() - radius
            }
            Shape::Box { size } => {
                let q = p.abs() - size / 2.0;
                let outside = q.map(|v| v.max(0.0)).norm();
                outside + q.max().min(0.0)
            }
        }
    }

    /// The gradient of [`Self::signed_distance`] at `p`: a unit vector, the outward
    /// normal of the surface point closest to `p` (on an edge or at the centre, one of the
    /// normals that meet there).
    pub fn gradient(&self, p: &Vec3) -> Vec3 {
        let radial = || unit_or(Vec3::new(p.x, p.y, 0.0), Vec3::x());
        match *self {
            Shape::Sphere { .. } => unit_or(*p, Vec3::z()),
            Shape::Capsule { length, .. } => {
                let h = length / 2.0;
                unit_or(p - Vec3::new(0.0, 0.0, p.z.clamp(-h, h)), radial())
            }
            Shape::Cylinder { radius, length } => {
                let u = radial();
                let dr = sqrt(p.x * p.x + p.y * p.y) - radius;
                let dz = p.z.abs() - length / 2.0;
                let axial = Vec3::new(0.0, 0.0, sign(p.z));
                match (dr > 0.0, dz > 0.0) {
                    (true, true) => unit_or(u * dr + axial * dz, u),
                    (true, false) => u,
                    (false, true) => axial,
                    (false, false) if dr > dz => u,
                    (false, false) => axial,
                }
            }
            Shape::Box { size } => {
                let q = p.abs() - size / 2.0;
                if q.iter().any(|&v| v > 0.0) {
                    let out = Vec3::new(
                        sign(p.x) * q.x.max(0.0),
                        sign(p.y) * q.y.max(0.0),
                        sign(p.z) * q.z.max(0.0),
                    );
                    unit_or(out, Vec3::z())
                } else {
                    let k = q.imax();
                    let mut n = Vec3::zeros();
                    n[k] = sign(p[k]);
                    n
                }
            }
        }
    }

    /// The surface point closest to `p` (shape frame).
    pub fn closest_surface_point(&self, p: &Vec3) -> Vec3 {
        p - self.gradient(p) * self.signed_distance(p)
    }

    /// The interval `[t0, t1]` of the line `o + t d` (`d` a unit vector, shape frame) that
    /// lies in the shape, `None` if the line misses it; `t0` is where the line enters the
    /// shape moving along `d`, `t1` where it leaves.
    pub fn line_interval(&self, o: &Vec3, d: &Vec3) -> Option<(f64, f64)> {
        match *self {
            Shape::Sphere { radius } => ball_interval(o, d, &Vec3::zeros(), radius),
            Shape::Box { size } => {
                let h = size / 2.0;
                let x = slab(o.x, d.x, -h.x, h.x);
                let y = slab(o.y, d.y, -h.y, h.y);
                intersect(intersect(x, y), slab(o.z, d.z, -h.z, h.z))
            }
            Shape::Cylinder { radius, length } => {
                let h = length / 2.0;
                intersect(Self::infinite_cylinder(o, d, radius), slab(o.z, d.z, -h, h))
            }
            Shape::Capsule { radius, length } => {
                let h = length / 2.0;
                let body = intersect(Self::infinite_cylinder(o, d, radius), slab(o.z, d.z, -h, h));
                let top = ball_interval(o, d, &Vec3::new(0.0, 0.0, h), radius);
                let bottom = ball_interval(o, d, &Vec3::new(0.0, 0.0, -h), radius);
                union(union(body, top), bottom)
            }
        }
    }

    /// The interval where the line is within `radius` of the z axis.
    fn infinite_cylinder(o: &Vec3, d: &Vec3, radius: f64) -> Option<(f64, f64)> {
        let a = d.x * d.x + d.y * d.y;
        let c = o.x * o.x + o.y * o.y - radius * radius;
        if a < PARALLEL {
            return (c <= 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY));
        }
        let b = o.x * d.x + o.y * d.y;
        let disc = b * b - a * c;
        if disc < 0.0 {
            return None;
        }
        let s = sqrt(disc);
        Some(((-b - s) / a, (-b + s) / a))
    }

    /// Surface area (m²).
    pub fn area(&self) -> f64 {
        match *self {
            Shape::Sphere { radius } => 4.0 * PI * radius * radius,
            Shape::Cylinder { radius, length } => 2.0 * PI * radius * (radius + length),
            Shape::Capsule { radius, length } => 2.0 * PI * radius * (2.0 * radius + length),
            Shape::Box { size } => 2.0 * (size.x * size.y + size.y * size.z + size.x * size.z),
        }
    }

    /// A surface point and its outward normal from `(u, v, w)` in the unit cube, uniform
    /// in area when `u, v, w` are uniform (`w` picks the face or part).
    pub fn surface_point(&self, u: f64, v: f64, w: f64) -> (Vec3, Vec3) {
        let sphere = |r: f64, c: Vec3| {
            let z = 1.0 - 2.0 * u;
            let (s, co) = libm::sincos(2.0 * PI * v);
            let rho = sqrt((1.0 - z * z).max(0.0));
            let n = Vec3::new(rho * co, rho * s, z);
            (c + n * r, n)
        };
        match *self {
            Shape::Sphere { radius } => sphere(radius, Vec3::zeros()),
            Shape::Capsule { radius, length } => {
                let side = length / (length + 2.0 * radius);
                if w < side {
                    let (s, c) = libm::sincos(2.0 * PI * u);
                    let n = Vec3::new(c, s, 0.0);
                    (n * radius + Vec3::new(0.0, 0.0, (v - 0.5) * length), n)
                } else {
                    let (p, n) = sphere(radius, Vec3::zeros());
                    (p + Vec3::new(0.0, 0.0, sign(n.z) * length / 2.0), n)
                }
            }
            Shape::Cylinder { radius, length } => {
                let side = length / (length + radius);
                if w < side {
                    let (s, c) = libm::sincos(2.0 * PI * u);
                    let n = Vec3::new(c, s, 0.0);
                    (n * radius + Vec3::new(0.0, 0.0, (v - 0.5) * length), n)
                } else {
                    // The two caps, by the rest of w.
                    let top = (w - side) / (1.0 - side) < 0.5;
                    let (s, c) = libm::sincos(2.0 * PI * v);
                    let rho = radius * sqrt(u);
                    let n = Vec3::new(0.0, 0.0, if top { 1.0 } else { -1.0 });
                    (Vec3::new(rho * c, rho * s, n.z * length / 2.0), n)
                }
            }
            Shape::Box { size } => {
                let faces = [size.y * size.z, size.x * size.z, size.x * size.y];
                let total = 2.0 * (faces[0] + faces[1] + faces[2]);
                let mut pick = w * total;
                let mut axis = 2;
                let mut positive = true;
                for (k, &a) in faces.iter().enumerate() {
                    if pick < 2.0 * a {
                        axis = k;
                        positive = pick < a;
                        break;
                    }
                    pick -= 2.0 * a;
                }
                let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut p = Vec3::zeros();
                p[axis] = if positive { size[axis] / 2.0 } else { -size[axis] / 2.0 };
                p[i] = (u - 0.5) * size[i];
                p[j] = (v - 0.5) * size[j];
                let mut n = Vec3::zeros();
                n[axis] = if positive { 1.0 } else { -1.0 };
                (p, n)
            }
        }
    }

    /// Radius of the smallest ball about the shape's origin that holds it (m).
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Sphere { radius } => radius,
            Shape::Cylinder { radius, length } => sqrt(radius * radius + length * length / 4.0),
            Shape::Capsule { radius, length } => radius + length / 2.0,
            Shape::Box { size } => size.norm() / 2.0,
        }
    }
}

/// The smallest capsule along the longest side of the points' axis-aligned bounding box,
/// through its centre, that holds every point: its pose (z along that side) and shape.
/// `None` without points. How meshes are approximated.
pub fn bounding_capsule(points: &[Vec3]) -> Option<(Pose, Shape)> {
    let first = points.first()?;
    let (mut lo, mut hi) = (*first, *first);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let centre = (lo + hi) / 2.0;
    let axis = (hi - lo).imax();
    let rotation = match axis {
        0 => Rotation3::from_axis_angle(&Vec3::y_axis(), PI / 2.0),
        1 => Rotation3::from_axis_angle(&Vec3::x_axis(), -PI / 2.0),
        _ => Rotation3::identity(),
    };
    let pose = Pose::from_parts(Translation3::from(centre), rotation);
    let local = |p: &Vec3| rotation.inverse() * (p - centre);
    let radius = points
        .iter()
        .map(|p| {
            let l = local(p);
            sqrt(l.x * l.x + l.y * l.y)
        })
        .fold(1e-6_f64, f64::max);
    let half = points
        .iter()
        .map(|p| {
            let l = local(p);
            l.z.abs() - sqrt((radius * radius - l.x * l.x - l.y * l.y).max(0.0))
        })
        .fold(0.0_f64, f64::max);
    Some((pose, Shape::Capsule { radius, length: 2.0 * half }))
}

/// A shape fixed to a link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Collider {
    /// The link (0-based: link `i` moves with joint `i`).
    pub link: usize,
    /// The shape's frame in the link's frame.
    pub origin: Pose,
    /// The shape.
    pub shape: Shape,
}

impl Collider {
    /// A collider placed at `origin` in `link`'s frame.
    pub fn new(link: usize, origin: Pose, shape: Shape) -> Self {
        Self { link, origin, shape }
    }

    /// The shape's frame in the base frame, given its link's pose in the base frame.
    pub fn pose_in_base(&self, link_pose: &Pose) -> Pose {
        link_pose * self.origin
    }
}

/// What fills the unused slots.
fn empty() -> Collider {
    Collider { link: 0, origin: Pose::identity(), shape: Shape::Sphere { radius: 1.0 } }
}

/// The arm's colliders, in a fixed array.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    colliders: [Collider; MAX_COLLIDERS],
    len: usize,
}

impl Default for Geometry {
    fn default() -> Self {
        Self::new()
    }
}

impl Geometry {
    /// No colliders.
    pub fn new() -> Self {
        Self { colliders: [empty(); MAX_COLLIDERS], len: 0 }
    }

    /// Add a collider.
    ///
    /// # Errors
    /// [`GeometryError::BadShape`], [`GeometryError::NotFinite`],
    /// [`GeometryError::TooMany`].
    pub fn push(&mut self, collider: Collider) -> Result<(), GeometryError> {
        let index = self.len;
        if !collider.shape.is_valid() {
            return Err(GeometryError::BadShape { index });
        }
        let o = &collider.origin;
        if !(o.translation.vector.iter().all(|v| v.is_finite())
            && o.rotation.matrix().iter().all(|v| v.is_finite()))
        {
            return Err(GeometryError::NotFinite { index });
        }
        if index == MAX_COLLIDERS {
            return Err(GeometryError::TooMany);
        }
        self.colliders[index] = collider;
        self.len += 1;
        Ok(())
    }

    /// The colliders, in the order pushed.
    pub fn colliders(&self) -> &[Collider] {
        &self.colliders[..self.len]
    }

    /// True when there are no colliders.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Check that every collider is on a link of a `dof`-joint chain.
    ///
    /// # Errors
    /// [`GeometryError::NoSuchLink`] for the first that is not.
    pub fn check(&self, dof: usize) -> Result<(), GeometryError> {
        match self.colliders().iter().position(|c| c.link >= dof) {
            Some(index) => Err(GeometryError::NoSuchLink { index, link: self.colliders[index].link, dof }),
            None => Ok(()),
        }
    }

    /// True when `link` has at least one collider.
    pub fn covers(&self, link: usize) -> bool {
        self.colliders().iter().any(|c| c.link == link)
    }

    /// Total surface area of `link`'s colliders (m²; overlaps counted twice).
    pub fn link_area(&self, link: usize) -> f64 {
        self.colliders().iter().filter(|c| c.link == link).map(|c| c.shape.area()).sum()
    }

    /// The smallest signed distance from base point `p` to any collider, given the link
    /// poses in the base frame (`link_poses[i]` of link `i`), and that collider's index;
    /// `(inf, None)` without colliders.
    pub fn signed_distance(&self, link_poses: &[Pose], p: &Vec3) -> (f64, Option<usize>) {
        let mut best = (f64::INFINITY, None);
        for (k, c) in self.colliders().iter().enumerate() {
            let Some(link) = link_poses.get(c.link) else { continue };
            let local = c.pose_in_base(link).inverse_transform_point(&(*p).into()).coords;
            let d = c.shape.signed_distance(&local);
            if d < best.0 {
                best = (d, Some(k));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn shapes() -> [Shape; 5] {
        [
            Shape::Sphere { radius: 0.05 },
            Shape::Cylinder { radius: 0.04, length: 0.1 },
            Shape::Capsule { radius: 0.03, length: 0.2 },
            Shape::Capsule { radius: 0.03, length: 0.0 },
            Shape::Box { size: Vec3::new(0.3, 0.03, 0.05) },
        ]
    }

    /// A small deterministic generator for the tests.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn vec(&mut self, scale: f64) -> Vec3 {
            Vec3::new(self.next() - 0.5, self.next() - 0.5, self.next() - 0.5) * (2.0 * scale)
        }
    }

    #[test]
    fn surface_samples_are_on_the_surface_with_the_gradient_as_normal() {
        let mut rng = Lcg(7);
        for shape in shapes() {
            for _ in 0..2000 {
                let (p, n) = shape.surface_point(rng.next(), rng.next(), rng.next());
                assert!(shape.signed_distance(&p).abs() < 1e-12, "{shape:?} {p:?}");
                assert!((n.norm() - 1.0).abs() < 1e-12);
                // A step out along the normal is that far outside, a small step in inside.
                let out = shape.signed_distance(&(p + n * 1e-3));
                assert!((out - 1e-3).abs() < 1e-9, "{shape:?} {p:?}: {out}");
                assert!(shape.signed_distance(&(p - n * 1e-4)) < 0.0);
                // Away from edges the gradient is the normal.
                if (shape.gradient(&(p + n * 1e-3)) - n).norm() > 1e-6 {
                    // On an edge of a box or cylinder: the gradient is a mix of the faces'.
                    assert!(matches!(shape, Shape::Box { .. } | Shape::Cylinder { .. }));
                }
            }
        }
    }

    #[test]
    fn signed_distance_against_brute_force_sampling() {
        // Outside: the distance to the surface equals the nearest of many surface samples.
        let mut rng = Lcg(11);
        for shape in shapes() {
            let samples: [(Vec3, Vec3); 4000] =
                core::array::from_fn(|_| shape.surface_point(rng.next(), rng.next(), rng.next()));
            for _ in 0..50 {
                let p = rng.vec(0.3);
                let d = shape.signed_distance(&p);
                let brute = samples.iter().map(|(s, _)| (p - s).norm()).fold(f64::INFINITY, f64::min);
                if d > 0.0 {
                    assert!(d <= brute + 1e-12, "{shape:?}: {d} > {brute}");
                    assert!(brute - d < 0.02, "{shape:?}: {d} vs {brute}");
                    let c = shape.closest_surface_point(&p);
                    assert!(shape.signed_distance(&c).abs() < 1e-12);
                    assert!(((p - c).norm() - d).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn the_surface_sampling_is_uniform_in_area() {
        // The share of samples on a capsule's body equals its share of the area.
        let shape = Shape::Capsule { radius: 0.03, length: 0.2 };
        let mut rng = Lcg(3);
        let n = 20_000;
        let body = (0..n)
            .filter(|_| shape.surface_point(rng.next(), rng.next(), rng.next()).0.z.abs() < 0.1 - 1e-12)
            .count();
        let expect = 2.0 * PI * 0.03 * 0.2 / shape.area();
        assert!((body as f64 / n as f64 - expect).abs() < 0.01, "{body} of {n}, expected {expect}");
    }

    #[test]
    fn line_intervals_agree_with_the_signed_distance() {
        let mut rng = Lcg(5);
        for shape in shapes() {
            let mut hits = 0;
            for _ in 0..3000 {
                let o = rng.vec(0.25);
                let d = unit_or(rng.vec(1.0), Vec3::x());
                let interval = shape.line_interval(&o, &d);
                // Along the line, inside exactly within the interval.
                for k in 0..200 {
                    let t = -0.6 + 1.2 * f64::from(k) / 199.0;
                    let sd = shape.signed_distance(&(o + d * t));
                    let inside = interval.is_some_and(|(t0, t1)| t > t0 + 1e-9 && t < t1 - 1e-9);
                    let outside = interval.is_none_or(|(t0, t1)| t < t0 - 1e-9 || t > t1 + 1e-9);
                    if inside {
                        assert!(sd < 1e-12, "{shape:?}: inside at {t} but sd {sd}");
                    } else if outside {
                        assert!(sd > -1e-12, "{shape:?}: outside at {t} but sd {sd}");
                    }
                }
                if let Some((t0, t1)) = interval {
                    hits += 1;
                    assert!(shape.signed_distance(&(o + d * t0)).abs() < 1e-9);
                    assert!(shape.signed_distance(&(o + d * t1)).abs() < 1e-9);
                }
            }
            assert!(hits > 20, "{shape:?}: {hits}");
        }
    }

    #[test]
    fn the_bounding_capsule_holds_every_point_and_touches_the_extremes() {
        let mut rng = Lcg(9);
        // Points in a box 0.4 long in y, 0.1 x 0.06 across, off the origin.
        let points: [Vec3; 500] = core::array::from_fn(|_| {
            Vec3::new(0.1 * (rng.next() - 0.5), 0.4 * (rng.next() - 0.5), 0.06 * (rng.next() - 0.5))
                + Vec3::new(0.3, -0.2, 0.1)
        });
        let (pose, capsule) = bounding_capsule(&points).unwrap();
        let sd: [f64; 500] = core::array::from_fn(|k| {
            capsule.signed_distance(&pose.inverse_transform_point(&points[k].into()).coords)
        });
        assert!(sd.iter().all(|d| *d <= 1e-12), "a point outside");
        // Tight: the farthest point from the axis and the farthest along it are on it.
        assert!(sd.iter().any(|d| d.abs() < 1e-12));
        // Along y, as the box's longest side.
        assert!((pose.rotation * Vec3::z()).y.abs() > 1.0 - 1e-12);
        assert!(bounding_capsule(&[]).is_none());
    }

    #[test]
    fn geometry_refuses_bad_colliders_and_places_shapes_on_links() {
        let mut g = Geometry::new();
        let bad = Collider::new(0, Pose::identity(), Shape::Sphere { radius: -1.0 });
        assert_eq!(g.push(bad), Err(GeometryError::BadShape { index: 0 }));
        let nan = Collider::new(
            0,
            Pose::from_parts(Translation3::new(f64::NAN, 0.0, 0.0), UnitQuaternion::identity().into()),
            Shape::Sphere { radius: 0.1 },
        );
        assert_eq!(g.push(nan), Err(GeometryError::NotFinite { index: 0 }));
        let at = Pose::from_parts(Translation3::new(0.5, 0.0, 0.0), UnitQuaternion::identity().into());
        g.push(Collider::new(1, at, Shape::Sphere { radius: 0.1 })).unwrap();
        assert_eq!(g.check(1), Err(GeometryError::NoSuchLink { index: 0, link: 1, dof: 1 }));
        g.check(2).unwrap();
        // Link 1 turned a quarter about z in the base: the sphere's centre at (0, 0.5, 0).
        let turn = Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vec3::z_axis(), PI / 2.0).into(),
        );
        let (d, k) = g.signed_distance(&[Pose::identity(), turn], &Vec3::new(0.0, 0.5, 0.0));
        assert!((d + 0.1).abs() < 1e-12 && k == Some(0));
        for _ in 1..MAX_COLLIDERS {
            g.push(Collider::new(0, Pose::identity(), Shape::Sphere { radius: 0.1 })).unwrap();
        }
        assert_eq!(
            g.push(Collider::new(0, Pose::identity(), Shape::Sphere { radius: 0.1 })),
            Err(GeometryError::TooMany)
        );
    }
}
