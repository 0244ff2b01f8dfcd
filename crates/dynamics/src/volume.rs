//! The volume and centroid of a union of shapes, less another union: what a link displaces
//! when its shapes overlap each other and its neighbours'.
//!
//! # The integration
//!
//! Along a line every shape's inside is one interval, exact ([`Shape::line_interval`]), so
//! along each line of a family parallel to one axis the union's length and first moment are
//! exact (merged intervals, less the merged intervals of the shapes taken away). Across the
//! lines, over the plane of the two other axes (the lines run along the longest side of the
//! shapes' bounding box):
//!
//! - **outer axis** `u` (the shortest side): Gauss-Legendre, [`GAUSS_NODES`] nodes per
//!   panel, the panels split at every shape's exact extent along `u` (where a face normal
//!   to `u` makes the cross-section's area jump) and no wider than the extent over
//!   [`OUTER_PANELS`];
//! - **inner axis** `v`: the trapezoid rule on [`INNER_SAMPLES`] uniform samples (more when
//!   a shape is thin: at least 6 per smallest dimension), and wherever the set of shapes a
//!   line meets changes between two samples the change is found by bisection to
//!   `2^-`[`BISECTIONS`] of the spacing and each side integrated up to it (a face parallel to
//!   the lines makes the length jump there).
//!
//! What is left is the error of the trapezoid and Gauss rules on the smooth pieces and at the
//! square-root edges of curved surfaces: measured against closed forms (a sphere, a box and a
//! cylinder turned arbitrarily, two spheres' lens, two crossing cylinders) it is below
//! 2e-5 of the volume and 2e-5 of the bounding box's diagonal in the centroid
//! (`crates/dynamics/tests/volume.rs`). The cost is a few tens of thousands of lines per
//! call: milliseconds at model construction, never in the loop. No allocation: the shapes
//! come in slices, the intervals go in fixed arrays of [`MAX_SHAPES`].

use crate::geometry::Shape;
use crate::{Pose, Vec3};

/// Most shapes in one call, the union and the shapes taken away together.
pub const MAX_SHAPES: usize = 48;

/// Gauss-Legendre nodes per outer panel.
pub const GAUSS_NODES: usize = 4;

/// The outer axis' panels are at most its extent over this.
pub const OUTER_PANELS: usize = 40;

/// Uniform samples along the inner axis (at least).
pub const INNER_SAMPLES: usize = 96;

/// Bisection steps to place a change of the shapes a line meets.
pub const BISECTIONS: usize = 22;

/// Why a volume was not computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum VolumeError {
    /// More shapes than [`MAX_SHAPES`].
    #[error("{shapes} shapes, more than the {MAX_SHAPES} one volume integrates")]
    TooManyShapes {
        /// Shapes given.
        shapes: usize,
    },
    /// A shape that is not valid ([`Shape::is_valid`]) or a pose that is not finite.
    #[error("shape {index} is not a valid shape at a finite pose")]
    BadShape {
        /// Its index (the union's first, then the shapes taken away).
        index: usize,
    },
}

/// The volume and first moment of a region.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Moments {
    /// Volume (m³).
    pub volume: f64,
    /// First moment `integral of x dV` about the frame's origin (m⁴).
    pub moment: Vec3,
}

impl Moments {
    /// The centroid (m), `None` for an empty region.
    pub fn centroid(&self) -> Option<Vec3> {
        (self.volume > 0.0).then(|| self.moment / self.volume)
    }
}

/// A shape's half extents along the frame's axes and its centre there (its bounding box).
pub fn bounding_box(pose: &Pose, shape: &Shape) -> (Vec3, Vec3) {
    let r = pose.rotation.matrix();
    let c = pose.translation.vector;
    let half = match *shape {
        Shape::Sphere { radius } => Vec3::repeat(radius),
        Shape::Cylinder { radius, length } => Vec3::from_fn(|k, _| {
            let a = r[(k, 2)];
            a.abs() * length / 2.0 + radius * libm::sqrt((1.0 - a * a).max(0.0))
        }),
        Shape::Capsule { radius, length } => Vec3::from_fn(|k, _| r[(k, 2)].abs() * length / 2.0 + radius),
        Shape::Box { size } => Vec3::from_fn(|k, _| (0..3).map(|j| r[(k, j)].abs() * size[j] / 2.0).sum()),
    };
    (c, half)
}

/// The smallest dimension of a shape (m): what the inner samples must resolve.
fn smallest(shape: &Shape) -> f64 {
    match *shape {
        Shape::Sphere { radius } | Shape::Capsule { radius, .. } => 2.0 * radius,
        Shape::Cylinder { radius, length } => (2.0 * radius).min(length),
        Shape::Box { size } => size.min(),
    }
}

/// One shape ready for lines along the axis `a`: its frame's inverse and the lines'
/// direction in it.
#[derive(Clone, Copy)]
struct Prepared {
    inverse: Pose,
    direction: Vec3,
    shape: Shape,
}

/// What a line gives: length and first moment along it of the region, and which shapes it
/// meets (bit `k` for shape `k`).
#[derive(Clone, Copy)]
struct LineValue {
    length: f64,
    moment: f64,
    hits: u64,
}

struct Lines<'a> {
    shapes: &'a [Prepared],
    /// The first `solid` of `shapes` make the union, the rest are taken away.
    solid: usize,
    /// The inner and outer axes.
    inner: usize,
    outer: usize,
}

impl Lines<'_> {
    /// The line through the point with `u` on the outer axis, `v` on the inner one.
    fn at(&self, u: f64, v: f64) -> LineValue {
        let mut origin = Vec3::zeros();
        origin[self.outer] = u;
        origin[self.inner] = v;
        let mut solid = [(0.0, 0.0); MAX_SHAPES];
        let mut minus = [(0.0, 0.0); MAX_SHAPES];
        let (mut ns, mut nm, mut hits) = (0, 0, 0u64);
        for (k, s) in self.shapes.iter().enumerate() {
            let o = s.inverse.transform_point(&origin.into()).coords;
            if let Some((t0, t1)) = s.shape.line_interval(&o, &s.direction)
                && t1 > t0
            {
                hits |= 1 << k;
                if k < self.solid {
                    solid[ns] = (t0, t1);
                    ns += 1;
                } else {
                    minus[nm] = (t0, t1);
                    nm += 1;
                }
            }
        }
        let ns = merge(&mut solid[..ns]);
        let nm = merge(&mut minus[..nm]);
        let (mut length, mut moment) = (0.0, 0.0);
        for &(s0, s1) in &solid[..ns] {
            // The piece less every taken-away piece: walk the sorted, disjoint minus pieces.
            let mut at = s0;
            for &(m0, m1) in &minus[..nm] {
                if m1 <= at || m0 >= s1 {
                    continue;
                }
                if m0 > at {
                    length += m0 - at;
                    moment += (m0 * m0 - at * at) / 2.0;
                }
                at = at.max(m1);
                if at >= s1 {
                    break;
                }
            }
            if s1 > at {
                length += s1 - at;
                moment += (s1 * s1 - at * at) / 2.0;
            }
        }
        LineValue { length, moment, hits }
    }
}

/// Sort intervals by start and merge the overlapping ones in place; the count left.
fn merge(iv: &mut [(f64, f64)]) -> usize {
    // Insertion sort: a handful of intervals.
    for i in 1..iv.len() {
        let mut j = i;
        while j > 0 && iv[j - 1].0 > iv[j].0 {
            iv.swap(j - 1, j);
            j -= 1;
        }
    }
    let mut n = 0;
    for i in 0..iv.len() {
        if n > 0 && iv[i].0 <= iv[n - 1].1 {
            iv[n - 1].1 = iv[n - 1].1.max(iv[i].1);
        } else {
            iv[n] = iv[i];
            n += 1;
        }
    }
    n
}

/// The integrand across the lines: length, and the first moment along the three axes
/// (`[ray, inner, outer]` order).
#[derive(Clone, Copy, Default)]
struct Sums {
    volume: f64,
    ray: f64,
    inner: f64,
    outer: f64,
}

/// The volume and first moment (in the shapes' common frame) of the union of `solid` less
/// the union of `minus`. See the [module docs](self) for the integration and its accuracy.
///
/// # Errors
/// [`VolumeError::TooManyShapes`] past [`MAX_SHAPES`] in all; [`VolumeError::BadShape`]
/// for an invalid shape or a pose that is not finite.
pub fn union_moments(solid: &[(Pose, Shape)], minus: &[(Pose, Shape)]) -> Result<Moments, VolumeError> {
    let total = solid.len() + minus.len();
    if total > MAX_SHAPES {
        return Err(VolumeError::TooManyShapes { shapes: total });
    }
    for (index, (pose, shape)) in solid.iter().chain(minus).enumerate() {
        let finite =
            pose.translation.vector.iter().chain(pose.rotation.matrix().iter()).all(|v| v.is_finite());
        if !(finite && shape.is_valid()) {
            return Err(VolumeError::BadShape { index });
        }
    }
    let zero = Moments { volume: 0.0, moment: Vec3::zeros() };
    if solid.is_empty() {
        return Ok(zero);
    }
    // The union's bounding box.
    let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
    let mut thinnest = f64::INFINITY;
    for (pose, shape) in solid {
        let (c, h) = bounding_box(pose, shape);
        lo = lo.inf(&(c - h));
        hi = hi.sup(&(c + h));
        thinnest = thinnest.min(smallest(shape));
    }
    let size = hi - lo;
    // Lines along the longest side, the outer axis the shortest.
    let a = size.imax();
    let (b, c) = {
        let (p, q) = ((a + 1) % 3, (a + 2) % 3);
        if size[p] >= size[q] { (p, q) } else { (q, p) }
    };
    // Only the taken-away shapes that reach the union's box matter.
    let mut prepared =
        [Prepared { inverse: Pose::identity(), direction: Vec3::x(), shape: solid[0].1 }; MAX_SHAPES];
    let mut n = 0;
    let mut breaks = [0.0; 2 * MAX_SHAPES + 2];
    let mut nb = 0;
    let mut ray = Vec3::zeros();
    ray[a] = 1.0;
    let reaches = |c: &Vec3, h: &Vec3| (0..3).all(|k| c[k] + h[k] > lo[k] && c[k] - h[k] < hi[k]);
    for (k, (pose, shape)) in solid.iter().chain(minus).enumerate() {
        let (centre, half) = bounding_box(pose, shape);
        if k >= solid.len() && !reaches(&centre, &half) {
            continue;
        }
        let inverse = pose.inverse();
        prepared[n] = Prepared { inverse, direction: inverse.rotation * ray, shape: *shape };
        n += 1;
        for edge in [centre[c] - half[c], centre[c] + half[c]] {
            if edge > lo[c] && edge < hi[c] {
                breaks[nb] = edge;
                nb += 1;
            }
        }
    }
    breaks[nb] = lo[c];
    breaks[nb + 1] = hi[c];
    nb += 2;
    let breaks = &mut breaks[..nb];
    breaks.sort_unstable_by(f64::total_cmp);
    let lines = Lines { shapes: &prepared[..n], solid: solid.len(), inner: b, outer: c };

    // Inner samples: INNER_SAMPLES at least, and 6 per thinnest dimension.
    let samples = INNER_SAMPLES.max(libm::ceil(6.0 * size[b] / thinnest) as usize).min(4096);
    let dv = size[b] / samples as f64;
    let total = across_lines(&lines, breaks, size[c] / OUTER_PANELS as f64, lo[b], dv, samples);
    let mut moment = Vec3::zeros();
    moment[a] = total.ray;
    moment[b] = total.inner;
    moment[c] = total.outer;
    Ok(Moments { volume: total.volume, moment })
}

/// The integral across the lines: Gauss-Legendre along the outer axis on panels of at most
/// `max_panel` between the `breaks`, each row along the inner axis from `inner_lo` by
/// [`row_integral`] (`samples` steps of `dv`).
fn across_lines(
    lines: &Lines<'_>,
    breaks: &[f64],
    max_panel: f64,
    inner_lo: f64,
    dv: f64,
    samples: usize,
) -> Sums {
    let mut total = Sums::default();
    for w in breaks.windows(2) {
        let (u0, u1) = (w[0], w[1]);
        if u1 - u0 <= 0.0 {
            continue;
        }
        let panels = libm::ceil((u1 - u0) / max_panel).max(1.0) as usize;
        let width = (u1 - u0) / panels as f64;
        for p in 0..panels {
            let start = u0 + width * p as f64;
            for (x, weight) in GAUSS {
                let (u, wgt) = mapped(start, start + width, x, weight);
                let row = row_integral(lines, u, inner_lo, dv, samples);
                total.volume += wgt * row.volume;
                total.ray += wgt * row.ray;
                total.inner += wgt * row.inner;
                total.outer += wgt * u * row.volume;
            }
        }
    }
    total
}

/// 4-point Gauss-Legendre on `[-1, 1]`: nodes and weights.
const GAUSS: [(f64, f64); GAUSS_NODES] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
];

/// A node of the rule on `[p, q]` that Gauss-Legendre gives after the smoothstep change of
/// variable `v = p + (q - p) (3 t² - 2 t³)`, `t in [0, 1]`: where the integrand behaves as
/// `sqrt(v - p)` or `sqrt(q - v)` (a line grazing a curved surface, a row grazing a
/// shape's extent) it becomes smooth in `t`, and a polynomial of degree 1 is still
/// integrated exactly. The node's position and weight.
fn mapped(p: f64, q: f64, x: f64, weight: f64) -> (f64, f64) {
    let t = 0.5 * (x + 1.0);
    (p + (q - p) * t * t * (3.0 - 2.0 * t), (q - p) * 6.0 * t * (1.0 - t) * 0.5 * weight)
}

/// The integral across one plane `u` of the lines' values over `[p, q]` (`outer` left at
/// zero), by [`mapped`] Gauss-Legendre.
fn piece(lines: &Lines<'_>, u: f64, p: f64, q: f64, sums: &mut Sums) {
    if q <= p {
        return;
    }
    for (x, weight) in GAUSS {
        let (v, w) = mapped(p, q, x, weight);
        let f = lines.at(u, v);
        sums.volume += w * f.length;
        sums.ray += w * f.moment;
        sums.inner += w * v * f.length;
    }
}

/// The integral across one plane `u` of the lines' values (`outer` left at zero): the
/// uniform samples find where the shapes a line meets change, bisection places each change,
/// and each smooth piece between is integrated by [`piece`].
fn row_integral(lines: &Lines<'_>, u: f64, v_lo: f64, dv: f64, samples: usize) -> Sums {
    let mut sums = Sums::default();
    let mut v0 = v_lo;
    let mut h0 = lines.at(u, v0).hits;
    for k in 1..=samples {
        let v1 = v_lo + dv * k as f64;
        let h1 = lines.at(u, v1).hits;
        // Walk from v0 to v1 through every change of the shapes met.
        let (mut va, mut ha) = (v0, h0);
        for _ in 0..8 {
            if ha == h1 {
                break;
            }
            // Bisect for the last point that meets what `va` meets.
            let (mut l, mut r) = (va, v1);
            for _ in 0..BISECTIONS {
                let m = 0.5 * (l + r);
                if lines.at(u, m).hits == ha {
                    l = m;
                } else {
                    r = m;
                }
            }
            // The sliver between l and r (2^-BISECTIONS of a spacing) is left out.
            piece(lines, u, va, l, &mut sums);
            (va, ha) = (r, lines.at(u, r).hits);
        }
        piece(lines, u, va, v1, &mut sums);
        (v0, h0) = (v1, h1);
    }
    sums
}
