//! Where the arm is touched: one point contact with a pure force, located from the
//! external wrench at the base and the arm's surface ([`Geometry`]), and told apart by the
//! external joint torques when there are any.
//!
//! A pure force `F` at a point `p` gives the base the wrench `[F; p x F]`, so every point
//! of the line of action `r(l) = F x M / |F|² + l F/|F|` explains `(F, M)`. The contact is
//! where that line enters the surface moving along `F` (a push acts inward). Candidates:
//!
//! - the entry point of the line into each collider, kept when it is on the outer surface
//!   (not inside another collider);
//! - when the line misses every collider (noise, an approximate surface), the point of the
//!   line nearest each collider's outer surface within [`LocatorConfig::max_miss_m`].
//!
//! A near miss is reported on the line, not on the surface: a pure force at a point of its
//! line of action gives the base exactly the measured wrench, and on a rigid link the
//! joints exactly the same torques wherever along the line it acts, so the point, the
//! torque residual and the controller's `J_cᵀ F` at it stay those of the measurement. The
//! surface point nearest the line does neither: it is `miss` off the line, and a force
//! there makes a moment `miss·|F|` the sensor did not see (0.15 N·m for 5 N at 3 cm). The
//! surface point is still at hand: `point - miss_m · normal`.
//!
//! The choice:
//!
//! - **with external joint torques** (`tau_ext`, measured or commanded motor torque minus
//!   the model): the candidate whose point force explains them best, the least
//!   `|tau_ext - J_cᵀ F|` (a force on link `k` moves no joint after `k`);
//! - **with the base sensor alone**: the first entry along `F`. The pushing body comes
//!   along the line of its force, so it meets that surface first; a contact further along
//!   the line, behind another link, gives the same wrench and cannot be told apart. Such a
//!   line through two links is reported as [`Contact::ambiguous`].
//!
//! No location (an explicit [`ContactState`], not a guess) for a force below
//! [`LocatorConfig::min_force_n`] (the sensor's noise after the estimator's filter), for a
//! wrench that is mostly a moment, and for a line that passes no link.
//!
//! Allocation-free and `no_std`: fixed arrays of [`MAX_COLLIDERS`] candidates.

use kraken_dynamics::geometry::{Geometry, MAX_COLLIDERS};
use kraken_dynamics::{Chain, JointVector, Pose, Vec3, Wrench};

/// What the locator found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContactState {
    /// A contact on a link: the point where the line of action enters its outer surface,
    /// or, when the line passes within [`LocatorConfig::max_miss_m`] of the arm without
    /// entering it, the line's point nearest the surface ([`Contact::miss_m`] from it). The
    /// point is on the measured line of action either way.
    Located,
    /// The force is below [`LocatorConfig::min_force_n`] and so is the moment: nothing
    /// touches the arm, as far as the sensor can tell.
    NoForce,
    /// The wrench is a moment with too small a force to place (below
    /// [`LocatorConfig::min_force_n`]), or more moment about the force's own direction than
    /// [`LocatorConfig::max_line_moment_nm`]: no single point force makes it.
    NotPointForce,
    /// The line of action passes no link within [`LocatorConfig::max_miss_m`].
    Missed,
    /// The controller has no surface to locate on ([`crate::Controller::set_surface`]).
    NoSurface,
}

impl ContactState {
    /// A short name for logs and telemetry.
    pub const fn name(self) -> &'static str {
        match self {
            ContactState::Located => "located",
            ContactState::NoForce => "no force",
            ContactState::NotPointForce => "not a point force",
            ContactState::Missed => "line misses the arm",
            ContactState::NoSurface => "no surface",
        }
    }

    /// The code the telemetry carries: 0 located, 1 no force, 2 not a point force, 3 the
    /// line misses the arm, 4 no surface.
    pub const fn code(self) -> u8 {
        match self {
            ContactState::Located => 0,
            ContactState::NoForce => 1,
            ContactState::NotPointForce => 2,
            ContactState::Missed => 3,
            ContactState::NoSurface => 4,
        }
    }
}

/// The locator's thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocatorConfig {
    /// Smallest force located (N): several times the force noise after the estimator's
    /// filter.
    pub min_force_n: f64,
    /// Moment below which a too small force is "no force" rather than "not a point force"
    /// (N·m).
    pub min_moment_nm: f64,
    /// Largest moment about the force's direction a point force is allowed (N·m): a point
    /// force makes none, noise makes a little.
    pub max_line_moment_nm: f64,
    /// A line that misses every collider by at most this much (m) still locates, at its
    /// point nearest the surface.
    pub max_miss_m: f64,
    /// The external joint torques' noise (N·m): two candidates whose torque residuals
    /// differ by less are ambiguous.
    pub torque_noise_nm: f64,
}

impl LocatorConfig {
    /// Defaults for the JR3 at the base after the estimator's filter.
    pub const DEFAULT: LocatorConfig = LocatorConfig {
        min_force_n: 1.0,
        min_moment_nm: 0.1,
        max_line_moment_nm: 0.5,
        max_miss_m: 0.03,
        torque_noise_nm: 0.1,
    };
}

impl Default for LocatorConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A located (or not) contact; the fields past `state` are meaningful when
/// [`ContactState::Located`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// What was found.
    pub state: ContactState,
    /// The link touched (0-based: link `i` moves with joint `i`).
    pub link: usize,
    /// The contact point, base frame (m): on the line of action, where it enters the surface
    /// or, for a near miss, where it passes nearest (the surface point is
    /// `point - miss_m * normal`).
    pub point: Vec3,
    /// The surface's outward normal there (for a near miss at the surface point nearest the
    /// line, pointing to the line), base frame.
    pub normal: Vec3,
    /// The force on the arm, base frame (N).
    pub force: Vec3,
    /// Moment about the force's direction, `|F·M| / |F|` (N·m): zero for a point force.
    pub line_moment_nm: f64,
    /// How far the line, and so `point`, passes from the surface (m): 0 when it enters it,
    /// at most [`LocatorConfig::max_miss_m`].
    pub miss_m: f64,
    /// `|tau_ext - J_cᵀ F|` of the chosen point (N·m); NaN without joint torques.
    pub torque_residual_nm: f64,
    /// Distance from the chosen point to the next candidate (m); infinite when alone.
    pub next_candidate_m: f64,
    /// Candidates considered (entry points and near misses on the outer surface).
    pub candidates: usize,
    /// Another link's candidate explains the data as well (the base sensor alone, or joint
    /// torques within [`LocatorConfig::torque_noise_nm`]).
    pub ambiguous: bool,
}

impl Contact {
    /// No contact, in state `state`.
    pub const fn none(state: ContactState, force: Vec3, line_moment_nm: f64) -> Self {
        Contact {
            state,
            link: 0,
            point: Vec3::new(f64::NAN, f64::NAN, f64::NAN),
            normal: Vec3::new(f64::NAN, f64::NAN, f64::NAN),
            force,
            line_moment_nm,
            miss_m: f64::NAN,
            torque_residual_nm: f64::NAN,
            next_candidate_m: f64::INFINITY,
            candidates: 0,
            ambiguous: false,
        }
    }

    /// True when a point was found ([`ContactState::Located`]): `link`, `point` and `normal`
    /// hold it, on the line of action, on the surface or `miss_m` beside it.
    pub fn is_located(&self) -> bool {
        self.state == ContactState::Located
    }
}

#[derive(Clone, Copy, Debug)]
struct Candidate {
    link: usize,
    point: Vec3,
    normal: Vec3,
    /// Position along the line of action (m).
    along: f64,
    /// The point of the collider's surface nearest `point` (`point` itself for an entry):
    /// what must be on the arm's outer surface.
    surface: Vec3,
    miss: f64,
    residual: f64,
}

const NO_CANDIDATE: Candidate = Candidate {
    link: 0,
    point: Vec3::new(0.0, 0.0, 0.0),
    normal: Vec3::new(0.0, 0.0, 0.0),
    along: 0.0,
    surface: Vec3::new(0.0, 0.0, 0.0),
    miss: 0.0,
    residual: f64::NAN,
};

/// A point this far inside another collider is not on the arm's outer surface (m).
const INSIDE: f64 = 1e-9;

/// Golden-section steps of the near-miss search: the bracket shrinks to 0.618^60 of its
/// width (far below a micrometre for any arm).
const SEARCH_STEPS: usize = 60;

/// Locates contacts on one arm's surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLocator {
    geometry: Geometry,
    config: LocatorConfig,
}

impl ContactLocator {
    /// A locator for an arm with `geometry` (checked against the chain by the caller with
    /// [`Geometry::check`]).
    pub fn new(geometry: Geometry, config: LocatorConfig) -> Self {
        Self { geometry, config }
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The thresholds.
    pub fn config(&self) -> &LocatorConfig {
        &self.config
    }

    /// Locate the contact of the external wrench `wrench` (on the arm, base frame about the
    /// base origin, `[F; M]`) at joint positions `q`, with the external joint torques
    /// `tau_ext` when known.
    pub fn locate<const N: usize>(
        &self,
        chain: &Chain<N>,
        q: &JointVector<N>,
        wrench: &Wrench,
        tau_ext: Option<&JointVector<N>>,
    ) -> Contact {
        let f = Vec3::new(wrench[0], wrench[1], wrench[2]);
        let m = Vec3::new(wrench[3], wrench[4], wrench[5]);
        let fn_ = f.norm();
        if !(fn_.is_finite() && m.iter().all(|v| v.is_finite())) {
            return Contact::none(ContactState::NotPointForce, f, f64::NAN);
        }
        if fn_ < self.config.min_force_n {
            let state = if m.norm() < self.config.min_moment_nm {
                ContactState::NoForce
            } else {
                ContactState::NotPointForce
            };
            return Contact::none(state, f, f64::NAN);
        }
        let d = f / fn_;
        let line_moment = f.dot(&m).abs() / fn_;
        if line_moment > self.config.max_line_moment_nm {
            return Contact::none(ContactState::NotPointForce, f, line_moment);
        }
        let p0 = f.cross(&m) / (fn_ * fn_);
        let poses = chain.link_poses(q);
        let poses = &poses[..chain.dof()];
        let mut found = [NO_CANDIDATE; MAX_COLLIDERS];
        let mut n = 0;
        // Entry points first; near misses only when the line enters no collider.
        for near in [false, true] {
            for (k, c) in self.geometry.colliders().iter().enumerate() {
                let Some(link_pose) = poses.get(c.link) else { continue };
                if let Some(cand) = self.candidate(k, &c.pose_in_base(link_pose), &p0, &d, near)
                    && self.on_outer_surface(poses, k, &cand.surface)
                {
                    found[n] = Candidate { link: c.link, ..cand };
                    n += 1;
                }
            }
            if n > 0 {
                break;
            }
        }
        let found = &mut found[..n];
        if found.is_empty() {
            return Contact::none(ContactState::Missed, f, line_moment);
        }
        if let Some(tau) = tau_ext {
            for cand in found.iter_mut() {
                cand.residual = torque_residual(chain, q, poses, cand, &f, tau);
            }
        }
        let best = choose(found, tau_ext.is_some(), self.config.torque_noise_nm);
        let chosen = found[best];
        let mut next = f64::INFINITY;
        let mut ambiguous = false;
        for (k, other) in found.iter().enumerate() {
            if k == best {
                continue;
            }
            next = next.min((other.point - chosen.point).norm());
            if other.link != chosen.link {
                ambiguous |= match tau_ext {
                    None => other.miss == 0.0 || chosen.miss > 0.0,
                    Some(_) => other.residual < chosen.residual + self.config.torque_noise_nm,
                };
            }
        }
        Contact {
            state: ContactState::Located,
            link: chosen.link,
            point: chosen.point,
            normal: chosen.normal,
            force: f,
            line_moment_nm: line_moment,
            miss_m: chosen.miss,
            torque_residual_nm: chosen.residual,
            next_candidate_m: next,
            candidates: found.len(),
            ambiguous,
        }
    }

    /// The entry point of the line `p0 + l d` into collider `k` (its frame `x` in the
    /// base), or with `near` the line's point nearest the collider when it passes within
    /// `max_miss_m`.
    fn candidate(&self, k: usize, x: &Pose, p0: &Vec3, d: &Vec3, near: bool) -> Option<Candidate> {
        let shape = &self.geometry.colliders()[k].shape;
        let r = x.rotation.matrix();
        let o = r.tr_mul(&(p0 - x.translation.vector));
        let dl = r.tr_mul(d);
        if !near {
            let (t0, _) = shape.line_interval(&o, &dl)?;
            let local = o + dl * t0;
            return Some(Candidate {
                point: p0 + d * t0,
                normal: r * shape.gradient(&local),
                along: t0,
                surface: p0 + d * t0,
                miss: 0.0,
                ..NO_CANDIDATE
            });
        }
        // Missed: the signed distance along the line is convex (the shape is), so a
        // golden-section search about the point nearest the shape's centre finds its least.
        let centre = -o.dot(&dl);
        let reach = shape.bounding_radius() + self.config.max_miss_m;
        // Too far to be a near miss, or entered (where another collider hides the entry).
        if (o + dl * centre).norm() > reach || shape.line_interval(&o, &dl).is_some() {
            return None;
        }
        let (mut a, mut b) = (centre - reach, centre + reach);
        let g = 0.5 * (libm::sqrt(5.0) - 1.0);
        let sd = |t: f64| shape.signed_distance(&(o + dl * t));
        let (mut c1, mut c2) = (b - g * (b - a), a + g * (b - a));
        let (mut f1, mut f2) = (sd(c1), sd(c2));
        for _ in 0..SEARCH_STEPS {
            if f1 < f2 {
                b = c2;
                (c2, f2) = (c1, f1);
                c1 = b - g * (b - a);
                f1 = sd(c1);
            } else {
                a = c1;
                (c1, f1) = (c2, f2);
                c2 = a + g * (b - a);
                f2 = sd(c2);
            }
        }
        let t = 0.5 * (a + b);
        let miss = sd(t);
        if miss.is_nan() || miss > self.config.max_miss_m {
            return None;
        }
        // The line's point (it reproduces the wrench), not the surface point beside it.
        let local = shape.closest_surface_point(&(o + dl * t));
        Some(Candidate {
            point: p0 + d * t,
            normal: r * shape.gradient(&(o + dl * t)),
            along: t,
            surface: x.transform_point(&local.into()).coords,
            miss: miss.max(0.0),
            ..NO_CANDIDATE
        })
    }

    /// True when `p` is inside no collider but `k`.
    fn on_outer_surface(&self, poses: &[Pose], k: usize, p: &Vec3) -> bool {
        self.geometry.colliders().iter().enumerate().all(|(j, c)| {
            j == k
                || poses.get(c.link).is_none_or(|link| {
                    let local = c.pose_in_base(link).inverse_transform_point(&(*p).into()).coords;
                    c.shape.signed_distance(&local) > -INSIDE
                })
        })
    }
}

/// `|tau_ext - J_cᵀ F|` of a force `f` at the candidate's point.
fn torque_residual<const N: usize>(
    chain: &Chain<N>,
    q: &JointVector<N>,
    poses: &[Pose],
    cand: &Candidate,
    f: &Vec3,
    tau: &JointVector<N>,
) -> f64 {
    let in_link = poses[cand.link].inverse_transform_point(&cand.point.into()).coords;
    match chain.point_jacobian(q, cand.link, &in_link) {
        Ok(j) => {
            let predicted = j.fixed_rows::<3>(0).tr_mul(f);
            (tau - predicted).rows(0, chain.dof()).norm()
        }
        Err(_) => f64::INFINITY,
    }
}

/// The index of the chosen candidate (`found` is not empty): with torques, among those
/// whose residual is within `tolerance` of the least (points on one line and one link
/// give the same torques), the first by the base-only rule: entries before near misses,
/// then the first along the force.
fn choose(found: &[Candidate], by_torque: bool, tolerance: f64) -> usize {
    let least = found.iter().map(|c| c.residual).fold(f64::INFINITY, f64::min);
    let eligible = |c: &Candidate| !by_torque || c.residual <= least + tolerance;
    let key = |c: &Candidate| (if c.miss > 0.0 { 1.0 } else { 0.0 }, c.miss, c.along);
    let mut best: Option<usize> = None;
    for (k, c) in found.iter().enumerate() {
        if !eligible(c) {
            continue;
        }
        if best.is_none_or(|b| key(c).partial_cmp(&key(&found[b])) == Some(core::cmp::Ordering::Less)) {
            best = Some(k);
        }
    }
    best.unwrap_or(0)
}
