//! The water around a submerged arm: buoyancy, added mass and drag per link.
//!
//! A [`Chain`] in water ([`Chain::set_water`]) carries
//! one [`LinkHydro`] per link, and every algorithm includes it: the RNEA and with it the
//! base wrench, bias and gravity torques, the mass matrix (added mass), forward dynamics,
//! kinetic and potential energy, and the regressors (buoyancy and added mass are linear in
//! their parameters: [`Chain::hydro_base_regressor`]).
//!
//! The model, per link `i` in its own frame, with `v_r = v - u` the link's spatial velocity
//! relative to the water (`u` the water's velocity, [`BaseMotion::water_velocity`](crate::BaseMotion)):
//!
//! - **Buoyancy** `-rho V g` at the centre of buoyancy `c_b`: linear in `(rho V, rho V c_b)`.
//!   From a surface ([`LinkHydro::from_geometry`]) `V` and `c_b` are those of the water the
//!   link displaces, every point once: the union of its shapes (a tube reaching into its
//!   own housing counts once), less what the links nearer the base already displace (see
//!   [`LinkHydro::from_geometry`] for how shared volume is attributed).
//! - **Added mass** (Kirchhoff's equations of a body in ideal fluid, as in Fossen 2011,
//!   ch. 6): a symmetric 6 x 6 matrix `M_A` about the link origin, rows and columns
//!   `[v; w]`, taking the force `M_A dv_r/dt + v_r x* M_A v_r`. It is a full 6 x 6 because
//!   even the diagonal strip-theory matrix of a cylinder at its centre couples translation
//!   and rotation once moved to the link origin, and the regressor is linear in its 21
//!   entries. [`LinkHydro::from_shapes`] builds it by strip theory from the link's surface.
//! - **Drag** (Morison's quadratic term, per unit length of a strip along a link's member):
//!   `-1/2 rho Cd D |v_n| v_n` on the velocity normal to the strip, and `-1/2 rho Cd_ax
//!   (pi D²/4) |v_a| v_a` on the axial one (the ends' pressure drag), integrated by 3-point
//!   Gauss-Legendre. Drag is not linear in any parameter set worth fitting (it is
//!   quadratic in the velocity and its coefficients are Reynolds-dependent), so it stays
//!   out of the regressors: identification fits the rest on slow motion and the drag
//!   residual is left to the noise model.
//!
//! Still water or a constant current (uniform, irrotational): the water's velocity relative
//! to the base is a state ([`BaseMotion`](crate::BaseMotion)), the density a property of
//! the model ([`Water`]).

use crate::geometry::{Geometry, MAX_COLLIDERS, Shape};
use crate::spatial::{Force, Motion, skew};
use crate::volume::{self, VolumeError};
use crate::{Chain, JointVector, Name, Pose, Vec3};
use core::f64::consts::PI;
use nalgebra::{SMatrix, SVector};

/// Sea water at 10 °C, 35 psu (kg/m³).
pub const SEA_WATER_DENSITY: f64 = 1025.0;

/// Fresh water, a lab tank (kg/m³).
pub const FRESH_WATER_DENSITY: f64 = 1000.0;

/// Drag strips per link: a link made of more shapes than this is refused
/// ([`SurfaceError::TooManyShapes`]), never given the drag of only some of them.
pub const MAX_DRAG_STRIPS: usize = 8;

/// Hydrodynamic parameters per link in the regressor ([`Chain::hydro_base_regressor`]):
/// `[rho V, rho V c_bx, rho V c_by, rho V c_bz]` then the 21 entries of the added-mass
/// matrix's upper triangle, row by row (`[v; w]` order: `m11, m12, .., m16, m22, .., m66`).
pub const HYDRO_PARAMS_PER_LINK: usize = 4 + ADDED_MASS_PARAMS;

/// Entries of a symmetric 6 x 6 added-mass matrix.
pub const ADDED_MASS_PARAMS: usize = 21;

/// A symmetric 6 x 6 added-mass matrix about a link's origin in its coordinates; rows and
/// columns `[vx, vy, vz, wx, wy, wz]` (kg, kg·m, kg·m²): the fluid momentum `[p; L]` of the
/// relative twist `[v; w]`.
pub type AddedMass = SMatrix<f64, 6, 6>;

/// The water the arm is in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Water {
    /// Density (kg/m³): [`SEA_WATER_DENSITY`], [`FRESH_WATER_DENSITY`].
    pub density: f64,
}

impl Water {
    /// Sea water.
    pub const SEA: Water = Water { density: SEA_WATER_DENSITY };
    /// Fresh water.
    pub const FRESH: Water = Water { density: FRESH_WATER_DENSITY };
}

/// A Morison drag strip: a straight member of diameter `diameter` from `from` to `to` in
/// the link frame (a point when they coincide: a sphere-like body, drag on its frontal
/// area `pi D²/4` with `cd_normal`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DragStrip {
    /// One end (link frame, m).
    pub from: Vec3,
    /// The other end (link frame, m).
    pub to: Vec3,
    /// Diameter (m), the width facing the flow.
    pub diameter: f64,
    /// Drag coefficient normal to the strip (1.0 to 1.2 for a circular cylinder at
    /// Re 1e4 to 2e5; 2.0 for a square section).
    pub cd_normal: f64,
    /// Drag coefficient of the ends' frontal area along the strip (about 0.8 for a blunt
    /// end).
    pub cd_axial: f64,
}

/// What water does to one link, in its frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkHydro {
    /// Displaced volume (m³).
    pub volume: f64,
    /// Centre of buoyancy (link frame, m).
    pub centre: Vec3,
    /// Added mass about the link origin (see [`AddedMass`]).
    pub added_mass: AddedMass,
    /// Drag strips; `None` slots are unused.
    pub drag: [Option<DragStrip>; MAX_DRAG_STRIPS],
}

impl LinkHydro {
    /// No water effect (a link in air, or one the water does not reach).
    pub const NONE: LinkHydro = LinkHydro {
        volume: 0.0,
        centre: Vec3::new(0.0, 0.0, 0.0),
        added_mass: SMatrix::from_array_storage(nalgebra::ArrayStorage([[0.0; 6]; 6])),
        drag: [None; MAX_DRAG_STRIPS],
    };

    /// A link's hydrodynamics from its surface: `shapes` are `(pose in the link frame,
    /// shape)`, `taken` shapes (same frame) whose water is counted elsewhere (the links
    /// nearer the base, see [`LinkHydro::from_geometry`]).
    ///
    /// Volume and centre of buoyancy are those of the union of `shapes` less the union of
    /// `taken`: each point of water once, however the shapes overlap, by the integration of
    /// [`volume::union_moments`] (relative error below 2e-5). Added mass is strip theory per
    /// shape at `density` (see [`shape_added_mass`]), moved to the link origin and summed
    /// (NOTE: overlaps count twice there: strip theory has no union); each shape is a drag
    /// strip (see [`shape_drag`]). Assumptions, documented in `docs/underwater.md`.
    ///
    /// # Errors
    /// [`SurfaceError::TooManyShapes`] past [`MAX_DRAG_STRIPS`] shapes (no shape's drag is
    /// dropped); [`SurfaceError::Volume`] when the volume cannot be integrated (an invalid
    /// shape, more than [`volume::MAX_SHAPES`] in all).
    pub fn from_shapes(
        shapes: &[(Pose, Shape)],
        taken: &[(Pose, Shape)],
        density: f64,
    ) -> Result<Self, SurfaceError> {
        if shapes.len() > MAX_DRAG_STRIPS {
            return Err(SurfaceError::TooManyShapes { shapes: shapes.len() });
        }
        let displaced = volume::union_moments(shapes, taken).map_err(SurfaceError::Volume)?;
        let mut out = LinkHydro::NONE;
        out.volume = displaced.volume;
        out.centre = displaced.centroid().unwrap_or_else(Vec3::zeros);
        for (slot, (pose, shape)) in out.drag.iter_mut().zip(shapes) {
            out.added_mass += move_added_mass(&shape_added_mass(shape, density), pose);
            *slot = Some(shape_drag(shape, pose));
        }
        Ok(out)
    }

    /// Every link's hydrodynamics from a surface ([`Geometry`]) on `chain` (links past its
    /// joints left at [`LinkHydro::NONE`], colliders on them ignored).
    ///
    /// Shared volume is attributed to the link nearer the base: link `k` displaces the union
    /// of its shapes less the union of links `0..k`'s, all placed at the reference pose
    /// `q = 0`. The links' volumes then sum to the union of the whole arm's shapes there,
    /// each point of water displaced once. NOTE: constant per-link values cannot follow an
    /// overlap the joints change; they are exact wherever the shared part is the same in
    /// every pose, as when a link's tube starts inside its parent's housing on the joint's
    /// axis, or two housings cross at one centre on it (the built-in arms: then a
    /// shared part's buoyancy acts on that joint's axis and no attribution changes a
    /// torque). The 7-joint arm's union changes by under 1 % over poses that do not
    /// collide with themselves (`crates/dynamics/tests/buoyancy.rs`).
    ///
    /// # Errors
    /// [`HydroError::Surface`] naming the first link refused ([`LinkHydro::from_shapes`]).
    pub fn from_geometry<const N: usize>(
        geometry: &Geometry,
        chain: &Chain<N>,
        density: f64,
    ) -> Result<[LinkHydro; N], HydroError> {
        let poses = chain.link_poses(&JointVector::<N>::zeros());
        let mut out = [LinkHydro::NONE; N];
        for (k, link) in chain.links().iter().enumerate() {
            let to_link = poses[k].inverse();
            let mut own = [(Pose::identity(), Shape::Sphere { radius: 1.0 }); MAX_COLLIDERS];
            let mut taken = own;
            let (mut n, mut m) = (0, 0);
            for c in geometry.colliders() {
                if c.link == k {
                    own[n] = (c.origin, c.shape);
                    n += 1;
                } else if c.link < k {
                    taken[m] = (to_link * poses[c.link] * c.origin, c.shape);
                    m += 1;
                }
            }
            out[k] = LinkHydro::from_shapes(&own[..n], &taken[..m], density)
                .map_err(|error| HydroError::Surface { link: link.name, error })?;
        }
        Ok(out)
    }

    /// Check the parameters: finite, volume not negative, the added-mass matrix symmetric
    /// and positive semi-definite, drag strips with positive diameter and non-negative
    /// coefficients.
    ///
    /// # Errors
    /// The first [`HydroError`] found.
    pub fn check(&self) -> Result<(), HydroError> {
        let finite = self.volume.is_finite()
            && self.centre.iter().all(|v| v.is_finite())
            && self.added_mass.iter().all(|v| v.is_finite());
        if !finite {
            return Err(HydroError::NotFinite);
        }
        if self.volume < 0.0 {
            return Err(HydroError::NegativeVolume);
        }
        let scale = self.added_mass.abs().max().max(1e-300);
        if (self.added_mass - self.added_mass.transpose()).abs().max() > 1e-9 * scale {
            return Err(HydroError::AddedMassNotSymmetric);
        }
        // Positive semi-definite: a Cholesky of the matrix plus a tolerance exists.
        let shifted = self.added_mass + AddedMass::identity() * (1e-9 * scale);
        if nalgebra::Cholesky::new(shifted).is_none() {
            return Err(HydroError::AddedMassNotPositive);
        }
        for s in self.drag.iter().flatten() {
            let ok = s.from.iter().chain(s.to.iter()).all(|v| v.is_finite())
                && s.diameter.is_finite()
                && s.diameter > 0.0
                && s.cd_normal.is_finite()
                && s.cd_normal >= 0.0
                && s.cd_axial.is_finite()
                && s.cd_axial >= 0.0;
            if !ok {
                return Err(HydroError::BadDrag);
            }
        }
        Ok(())
    }

    /// The link's regressor parameters `[rho V, rho V c_b (3), M_A upper triangle (21)]`
    /// at `density` (see [`HYDRO_PARAMS_PER_LINK`]).
    pub fn parameters(&self, density: f64) -> SVector<f64, HYDRO_PARAMS_PER_LINK> {
        let mut out = SVector::<f64, HYDRO_PARAMS_PER_LINK>::zeros();
        let m = density * self.volume;
        out[0] = m;
        out.fixed_rows_mut::<3>(1).copy_from(&(self.centre * m));
        let mut k = 4;
        for r in 0..6 {
            for c in r..6 {
                out[k] = self.added_mass[(r, c)];
                k += 1;
            }
        }
        out
    }

    /// The force the link needs from its joint for the water's sake (its parent must supply
    /// it, as the rigid body's `I a + v x* I v`), in link coordinates about its origin:
    /// added mass, minus buoyancy, minus drag. `v` is the link's spatial velocity (relative
    /// to the base's rest frame), `a` its spatial acceleration with gravity folded in
    /// (`a - g`), `g` gravity and `u` the water's velocity, both in link coordinates.
    #[inline]
    pub(crate) fn force(&self, density: f64, v: &Motion, a: &Motion, g: &Vec3, u: &Vec3) -> Force {
        let vr = Motion { ang: v.ang, lin: v.lin - u };
        // The relative acceleration: undo the gravity folding, and the current's apparent
        // change in the rotating link frame (d/dt of u in link coordinates is -w x u).
        let ar = Motion { ang: a.ang, lin: a.lin + g + v.ang.cross(u) };
        let added = apply(&self.added_mass, &ar).add(&vr.cross_force(&apply(&self.added_mass, &vr)));
        let lift = g * (density * self.volume);
        let buoyancy_needed = Force { lin: lift, ang: self.centre.cross(&lift) };
        added.add(&buoyancy_needed).sub(&self.drag_force(density, &vr))
    }

    /// The drag force on the link (link coordinates, about its origin) at the relative
    /// twist `vr`.
    #[inline]
    pub(crate) fn drag_force(&self, density: f64, vr: &Motion) -> Force {
        let mut total = Force::ZERO;
        for s in self.drag.iter().flatten() {
            total = total.add(&s.force(density, vr));
        }
        total
    }

    /// Kinetic energy of the water the link drags along, `1/2 v_rᵀ M_A v_r` (J).
    #[inline]
    pub(crate) fn kinetic_energy(&self, vr: &Motion) -> f64 {
        0.5 * vr.dot(&apply(&self.added_mass, vr))
    }
}

impl Default for LinkHydro {
    fn default() -> Self {
        Self::NONE
    }
}

impl DragStrip {
    /// Drag on the strip at the relative twist `vr` of its link (link coordinates about the
    /// link origin).
    #[inline]
    fn force(&self, density: f64, vr: &Motion) -> Force {
        let span = self.to - self.from;
        let length = span.norm();
        let velocity = |p: &Vec3| vr.lin + vr.ang.cross(p);
        let frontal = PI * self.diameter * self.diameter / 4.0;
        let mut total = Force::ZERO;
        if length < 1e-12 {
            let v = velocity(&self.from);
            let f = v * (-0.5 * density * self.cd_normal * frontal * v.norm());
            return Force { lin: f, ang: self.from.cross(&f) };
        }
        let axis = span / length;
        // 3-point Gauss-Legendre on [-1, 1]: nodes 0, +-sqrt(3/5), weights 8/9, 5/9.
        const NODES: [(f64, f64); 3] =
            [(-0.774_596_669_241_483_4, 5.0 / 9.0), (0.0, 8.0 / 9.0), (0.774_596_669_241_483_4, 5.0 / 9.0)];
        let mid = (self.from + self.to) * 0.5;
        for (x, w) in NODES {
            let p = mid + span * (0.5 * x);
            let v = velocity(&p);
            let vn = v - axis * axis.dot(&v);
            let f = vn * (-0.5 * density * self.cd_normal * self.diameter * vn.norm() * 0.5 * length * w);
            total = total.add(&Force { lin: f, ang: p.cross(&f) });
        }
        // The ends' pressure drag along the axis, at the strip's middle.
        let va = axis.dot(&velocity(&mid));
        let f = axis * (-0.5 * density * self.cd_axial * frontal * va * va.abs());
        total.add(&Force { lin: f, ang: mid.cross(&f) })
    }
}

/// Why a link's hydrodynamics were not made from its shapes ([`LinkHydro::from_shapes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SurfaceError {
    /// More shapes than drag strips a link holds.
    #[error(
        "{shapes} shapes, more than the {MAX_DRAG_STRIPS} drag strips a link holds (none is \
         dropped: merge shapes, or give the link's hydrodynamics in a sidecar file)"
    )]
    TooManyShapes {
        /// Shapes given.
        shapes: usize,
    },
    /// The displaced volume could not be integrated.
    #[error("its displaced volume: {0}")]
    Volume(VolumeError),
}

/// Why hydrodynamic parameters were refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum HydroError {
    /// A NaN or infinite number.
    #[error("a hydrodynamic parameter is not finite")]
    NotFinite,
    /// A negative displaced volume.
    #[error("the displaced volume is negative (volume in m³, not litres?)")]
    NegativeVolume,
    /// An added-mass matrix that is not symmetric (Kirchhoff's matrix always is).
    #[error("the added-mass matrix is not symmetric (an entry given in one triangle only?)")]
    AddedMassNotSymmetric,
    /// An added-mass matrix with a negative eigenvalue: the water would give energy.
    #[error("the added-mass matrix is not positive semi-definite (a sign or a frame wrong?)")]
    AddedMassNotPositive,
    /// A drag strip with a non-positive diameter or a negative coefficient.
    #[error("a drag strip has a diameter that is not positive or a negative coefficient")]
    BadDrag,
    /// A water density that is not a positive finite number.
    #[error("the water density is not a positive finite number (kg/m³)")]
    BadDensity,
    /// A link's surface that gives no hydrodynamics ([`LinkHydro::from_geometry`]).
    #[error("link '{link}': {error}")]
    Surface {
        /// The link.
        link: Name,
        /// Why.
        error: SurfaceError,
    },
    /// A link index past the chain's joints.
    #[error("link {link} does not exist in a chain of {dof} joints")]
    NoSuchLink {
        /// Link asked for.
        link: usize,
        /// Joint count.
        dof: usize,
    },
}

/// `M_A m` as a spatial force: momentum of the twist `m` (`[v; w]` order inside `M_A`).
#[inline]
pub(crate) fn apply(m_a: &AddedMass, m: &Motion) -> Force {
    let t = SVector::<f64, 6>::new(m.lin.x, m.lin.y, m.lin.z, m.ang.x, m.ang.y, m.ang.z);
    let h = m_a * t;
    Force { lin: Vec3::new(h[0], h[1], h[2]), ang: Vec3::new(h[3], h[4], h[5]) }
}

/// The added-mass basis matrix of regressor entry `k` (0..21, upper triangle row by row).
pub(crate) fn added_mass_basis(k: usize) -> AddedMass {
    let mut n = 0;
    let mut out = AddedMass::zeros();
    for r in 0..6 {
        for c in r..6 {
            if n == k {
                out[(r, c)] = 1.0;
                out[(c, r)] = 1.0;
            }
            n += 1;
        }
    }
    out
}

#[inline]
fn sq(x: f64) -> f64 {
    x * x
}

#[inline]
fn cube(x: f64) -> f64 {
    x * x * x
}

/// A shape's volume (m³), by itself (a link's is the union of its shapes:
/// [`LinkHydro::from_shapes`]).
pub fn shape_volume(shape: &Shape) -> f64 {
    match *shape {
        Shape::Sphere { radius } => 4.0 / 3.0 * PI * cube(radius),
        Shape::Cylinder { radius, length } => PI * radius * radius * length,
        Shape::Capsule { radius, length } => PI * radius * radius * length + 4.0 / 3.0 * PI * cube(radius),
        Shape::Box { size } => size.x * size.y * size.z,
    }
}

/// A shape's added mass at its centre in its own frame, diagonal, by strip theory (each
/// cross-section's 2-D potential-flow added mass, summed along the length):
///
/// - cylinder of radius `r`, length `L` (axis z): `rho pi r² L` across, and the end
///   effect of a sphere of radius `r` along (`rho 2/3 pi r³`, strip theory has none);
///   `rho pi r² L³/12` for rotation across, none about the axis (a circle turning in
///   ideal fluid moves no water);
/// - capsule: the cylinder over its segment plus the half-sphere ends' `rho 2/3 pi r³`
///   in every direction;
/// - sphere: `rho 2/3 pi r³` (half the displaced mass) in every direction, no rotation;
/// - box: a strip along its longest edge, each section a flat plate facing the motion
///   (`rho pi (w/2)²` per length, `w` the width facing the flow: 1/1.51 of a square
///   section's exact value), its rotations as the cylinder's.
pub fn shape_added_mass(shape: &Shape, density: f64) -> AddedMass {
    let rho = density;
    let diag =
        |t: Vec3, r: Vec3| AddedMass::from_diagonal(&SVector::<f64, 6>::new(t.x, t.y, t.z, r.x, r.y, r.z));
    match *shape {
        Shape::Sphere { radius } => {
            let m = rho * 2.0 / 3.0 * PI * cube(radius);
            diag(Vec3::repeat(m), Vec3::zeros())
        }
        Shape::Cylinder { radius, length } | Shape::Capsule { radius, length } => {
            let across = rho * PI * radius * radius * length;
            let end = rho * 2.0 / 3.0 * PI * cube(radius);
            let caps = if matches!(shape, Shape::Capsule { .. }) { end } else { 0.0 };
            let turn = across * length * length / 12.0;
            diag(Vec3::new(across + caps, across + caps, end), Vec3::new(turn, turn, 0.0))
        }
        Shape::Box { size } => {
            // The longest edge is the strip's axis.
            let axis = size.imax();
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let length = size[axis];
            let mut t = Vec3::zeros();
            let mut r = Vec3::zeros();
            // Moving along a, the plate facing the flow is b wide; and the reverse.
            t[a] = rho * PI * sq(size[b] / 2.0) * length;
            t[b] = rho * PI * sq(size[a] / 2.0) * length;
            t[axis] = rho * 2.0 / 3.0 * PI * cube(size[a].max(size[b]) / 2.0);
            r[a] = t[b] * length * length / 12.0;
            r[b] = t[a] * length * length / 12.0;
            diag(t, r)
        }
    }
}

/// A shape's drag strip in its link's frame, `pose` the shape's frame there: along the
/// axis of a cylinder or capsule (diameter `2 r`, `Cd` 1.0 across, 0.8 on the ends), along
/// a box's longest edge (the larger other edge as its width, `Cd` 2.0 across, 1.0 on the
/// ends), a point for a sphere (`Cd` 0.5).
pub fn shape_drag(shape: &Shape, pose: &Pose) -> DragStrip {
    let at = |half: Vec3, diameter: f64, cd_normal: f64, cd_axial: f64| {
        let c = pose.translation.vector;
        let d = pose.rotation * half;
        DragStrip { from: c - d, to: c + d, diameter, cd_normal, cd_axial }
    };
    match *shape {
        Shape::Sphere { radius } => at(Vec3::zeros(), 2.0 * radius, 0.5, 0.0),
        Shape::Cylinder { radius, length } => at(Vec3::new(0.0, 0.0, length / 2.0), 2.0 * radius, 1.0, 0.8),
        Shape::Capsule { radius, length } => {
            at(Vec3::new(0.0, 0.0, length / 2.0 + radius), 2.0 * radius, 1.0, 0.3)
        }
        Shape::Box { size } => {
            let axis = size.imax();
            let mut half = Vec3::zeros();
            half[axis] = size[axis] / 2.0;
            let width = size[(axis + 1) % 3].max(size[(axis + 2) % 3]);
            at(half, width, 2.0, 1.0)
        }
    }
}

/// An added-mass matrix given at a frame with pose `pose` in the link frame, moved to the
/// link origin in link coordinates: `Xᵀ M X` with `X` the twist transform link to shape,
/// `[v_s; w_s] = [Rᵀ (v - p x w); Rᵀ w]`.
pub fn move_added_mass(m: &AddedMass, pose: &Pose) -> AddedMass {
    let rt = pose.rotation.matrix().transpose();
    let p = pose.translation.vector;
    let mut x = AddedMass::zeros();
    x.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
    x.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rt * skew(&p)));
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(&rt);
    let out = x.transpose() * m * x;
    // Exactly symmetric, whatever the rounding.
    (out + out.transpose()) * 0.5
}

/// Added mass of a point-like body (isotropic translation `mass`, no rotation) at `c`
/// (link frame), moved to the link origin: the form a rigid point mass has.
pub fn point_added_mass(mass: f64, c: &Vec3) -> AddedMass {
    let m = AddedMass::from_diagonal(&SVector::<f64, 6>::new(mass, mass, mass, 0.0, 0.0, 0.0));
    move_added_mass(&m, &Pose::translation(c.x, c.y, c.z))
}
