//! Excitation design (thesis eq. 2.27-2.29): Fourier coefficients per joint that make the
//! base regressor well conditioned, within the arm's limits, starting and ending at rest.
//!
//! - **Trajectory.** `q_j(t) = q0_j + sum_p a_p cos(w p t) + b_p sin(w p t)`, `p = 1..H`,
//!   run for whole periods, so it ends where it started. At rest at `t = 0`:
//!   `qd_j(0) = w sum_p p b_p = 0` and `qdd_j(0) = -w² sum_p p² a_p = 0`, two linear
//!   constraints per joint. Every candidate is projected onto their null space, so they
//!   hold exactly (to rounding) and `H >= 2` is needed for any motion.
//! - **Limits.** Position (the model's, shrunk by a margin), speed, acceleration and
//!   torque (RNEA with gravity plus the model's friction), checked on a grid of `128 H`
//!   points per period. Position, speed and acceleration are trigonometric polynomials of
//!   degree `H w`; by Bernstein's inequality they cannot exceed their grid maximum by more
//!   than `(2 pi / 128)² / 8 < 3.1e-4` of it, so the grid is held to 0.999 of each limit.
//!   The torque (not such a polynomial) is held to 0.99 of its limit on the grid.
//! - **Feasibility by scaling.** The motion of joint `j` is linear in its coefficients, so a
//!   candidate is made feasible by scaling each joint's coefficients down to its binding
//!   position, speed or acceleration limit; if a torque limit is then exceeded, all joints
//!   are scaled down together (bisection) until it is not. Every candidate the optimiser
//!   compares is feasible: no penalty weights to tune.
//! - **Objective.** The condition number of the stacked base regressor (base columns from
//!   [`BaseStructure::analyse`], the rows of the chosen channels, the sensor offset columns
//!   as `identify` fits them) at `samples` points over one period, with unit-norm columns:
//!   the "scaled" condition number `host-cli identify` tests against `--max-condition`
//!   (there with the channels also weighted by their noise, so the two agree only roughly).
//! - **Optimiser.** A (1+1) evolution strategy with the 1/5 success rule (Rechenberg;
//!   step factor `e^(1/3)` on success, `e^(-1/12)` on failure): one parent, Gaussian steps
//!   in coefficients normalised by each joint's half range, accept if the (log) condition
//!   number improves. It needs no gradient of a singular value, is not thrown by the
//!   objective's kinks where the scaling switches limits, and is deterministic for a seed.
//! - **Start.** Random coefficients `a_p, b_p` uniform in `±1/p`, projected onto the at-rest
//!   constraints, each joint scaled to swing over its half range, then made feasible as
//!   above. Its condition number is the "before" of the report.

use faer::Mat;
pub use kraken_control::trajectory::MAX_HARMONICS;
use kraken_dynamics::{BaseMotion, HostChain, JointVector};
use kraken_formats::excitation::{ExcitationFile, FORMAT, FileCondition, FileDesign, FileLimits};

use crate::IdentifyError;
use crate::layout::{Channels, Layout};
use crate::rows::{RowModel, row_model};
use crate::structure::{BaseStructure, Rng};

/// Fewest harmonics: with one, starting at rest leaves no motion (`a_1 = b_1 = 0`).
pub const MIN_HARMONICS: usize = 2;

/// Share of the model's speed limit a design may use (the controller trips at the limit;
/// the rest is room for the tracking error).
pub const VELOCITY_SHARE: f64 = 0.9;

/// Share of the model's torque limit a design may use (room for the position loop's
/// corrections and the rotor inertia, which the model does not have).
pub const EFFORT_SHARE: f64 = 0.8;

/// Default acceleration limit (rad/s²).
pub const DEFAULT_ACCELERATION: f64 = 10.0;

/// Default position margin inside the model's limits (rad).
pub const DEFAULT_MARGIN_RAD: f64 = 0.1;

/// Grid points per period per harmonic on which the limits are checked.
const CHECK_POINTS_PER_HARMONIC: usize = 128;
/// Share of the position, speed and acceleration limits the check grid may reach.
const KINEMATIC_SAFETY: f64 = 0.999;
/// Share of the torque limit the check grid may reach.
const TORQUE_SAFETY: f64 = 0.99;

/// The limits of one joint a design must respect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointBounds {
    /// Lowest position (rad).
    pub lower: f64,
    /// Highest position (rad).
    pub upper: f64,
    /// Largest speed (rad/s).
    pub velocity: f64,
    /// Largest acceleration (rad/s²).
    pub acceleration: f64,
    /// Largest torque, RNEA plus friction (N·m); infinite: not checked.
    pub effort: f64,
}

impl JointBounds {
    /// The bounds of every joint of `chain`: its position limits shrunk by `margin_rad`
    /// (infinite limits taken as `±pi`), [`VELOCITY_SHARE`] of its speed limit,
    /// `acceleration`, [`EFFORT_SHARE`] of its torque limit.
    pub fn from_model(chain: &HostChain, margin_rad: f64, acceleration: f64) -> Vec<Self> {
        chain
            .joints()
            .iter()
            .map(|j| {
                let l = j.limits;
                let lower = if l.lower.is_finite() { l.lower } else { -core::f64::consts::PI };
                let upper = if l.upper.is_finite() { l.upper } else { core::f64::consts::PI };
                Self {
                    lower: lower + margin_rad,
                    upper: upper - margin_rad,
                    velocity: VELOCITY_SHARE * l.velocity,
                    acceleration,
                    effort: EFFORT_SHARE * l.effort,
                }
            })
            .collect()
    }
}

/// What to design.
#[derive(Clone, Debug, PartialEq)]
pub struct ExcitationSpec {
    /// Harmonics `H` ([`MIN_HARMONICS`]..=8).
    pub harmonics: usize,
    /// Fundamental frequency (Hz).
    pub fundamental_hz: f64,
    /// Whole periods to run.
    pub periods: u32,
    /// Offsets `q0`; `None`: the middle of each joint's position bounds.
    pub q0: Option<Vec<f64>>,
    /// Limits, one per joint.
    pub bounds: Vec<JointBounds>,
    /// The regressor whose condition is optimised: the base wrench, or with the torques.
    pub channels: Channels,
    /// Points over one period at which the regressor is evaluated.
    pub samples: usize,
    /// Seed of the start and of the steps.
    pub seed: u64,
    /// Candidates to try.
    pub iterations: usize,
}

impl ExcitationSpec {
    /// A spec with the model's limits ([`JointBounds::from_model`] with
    /// [`DEFAULT_MARGIN_RAD`] and `acceleration`), `duration_s` rounded up to whole periods,
    /// 150 samples, seed 1, 1500 iterations.
    pub fn new(
        chain: &HostChain,
        harmonics: usize,
        fundamental_hz: f64,
        duration_s: f64,
        acceleration: f64,
        torques: bool,
    ) -> Self {
        let periods = (duration_s * fundamental_hz - 1e-9).ceil();
        let periods = if periods.is_finite() && periods >= 1.0 { periods.min(1e6) as u32 } else { 1 };
        Self {
            harmonics,
            fundamental_hz,
            periods,
            q0: None,
            bounds: JointBounds::from_model(chain, DEFAULT_MARGIN_RAD, acceleration),
            channels: Channels { wrench: true, torques },
            samples: 150,
            seed: 1,
            iterations: 1500,
        }
    }

    /// `periods / fundamental_hz` (s).
    pub fn duration_s(&self) -> f64 {
        f64::from(self.periods) / self.fundamental_hz
    }

    /// The offsets in use.
    pub fn offsets(&self) -> Vec<f64> {
        self.q0.clone().unwrap_or_else(|| self.bounds.iter().map(|b| 0.5 * (b.lower + b.upper)).collect())
    }

    fn check(&self, chain: &HostChain) -> Result<(), IdentifyError> {
        let bad = |s: String| Err(IdentifyError::Setting(s));
        if !(MIN_HARMONICS..=MAX_HARMONICS).contains(&self.harmonics) {
            return bad(format!(
                "harmonics = {}: must be in {MIN_HARMONICS}..={MAX_HARMONICS} (with one harmonic, \
                 starting at rest leaves no motion)",
                self.harmonics
            ));
        }
        if !(self.fundamental_hz.is_finite() && self.fundamental_hz > 0.0) {
            return bad(format!("fundamental = {} Hz: must be a positive number", self.fundamental_hz));
        }
        if self.periods == 0 {
            return bad("periods: at least one".into());
        }
        if !(8..=100_000).contains(&self.samples) {
            return bad(format!("samples = {}: must be in 8..=100000", self.samples));
        }
        let n = chain.dof();
        if self.bounds.len() != n {
            return bad(format!("bounds: {} for a {n}-joint arm", self.bounds.len()));
        }
        for (j, b) in self.bounds.iter().enumerate() {
            let name = chain.joints()[j].name.as_str();
            if !(b.lower.is_finite() && b.upper.is_finite() && b.lower < b.upper) {
                return bad(format!(
                    "joint {name}: position bounds [{}, {}] are empty (margin too large?)",
                    b.lower, b.upper
                ));
            }
            for (what, v) in
                [("velocity", b.velocity), ("acceleration", b.acceleration), ("effort", b.effort)]
            {
                if v.is_nan() || v <= 0.0 {
                    return bad(format!("joint {name}: {what} limit {v} must be positive"));
                }
            }
        }
        if let Some(q0) = &self.q0 {
            if q0.len() != n {
                return bad(format!("q0: {} values for a {n}-joint arm", q0.len()));
            }
            for (j, (q, b)) in q0.iter().zip(&self.bounds).enumerate() {
                if !(q.is_finite() && *q > b.lower && *q < b.upper) {
                    return bad(format!(
                        "q0 of joint {}: {q} is not inside its bounds ({}, {})",
                        chain.joints()[j].name.as_str(),
                        b.lower,
                        b.upper
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Fourier coefficients of every joint (the excitation itself).
#[derive(Clone, Debug, PartialEq)]
pub struct Excitation {
    /// Fundamental angular frequency (rad/s).
    pub omega_f: f64,
    /// Offsets (rad).
    pub q0: Vec<f64>,
    /// Cosine coefficients `a[j][p - 1]` (rad).
    pub a: Vec<Vec<f64>>,
    /// Sine coefficients `b[j][p - 1]` (rad).
    pub b: Vec<Vec<f64>>,
}

impl Excitation {
    /// Positions, rates and accelerations at `t` (s).
    pub fn state(&self, t: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = self.q0.len();
        let (mut q, mut qd, mut qdd) = (self.q0.clone(), vec![0.0; n], vec![0.0; n]);
        for j in 0..n {
            let (dq, v, acc) =
                kraken_control::trajectory::fourier_series(self.omega_f, &self.a[j], &self.b[j], t);
            q[j] += dq;
            qd[j] = v;
            qdd[j] = acc;
        }
        (q, qd, qdd)
    }
}

/// Condition numbers of the stacked base regressor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Condition {
    /// Unit-norm columns.
    pub scaled: f64,
    /// Raw columns (SI units of the parameters).
    pub raw: f64,
}

/// A finished design.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    /// The random feasible start.
    pub start: Excitation,
    /// Its condition numbers.
    pub start_condition: Condition,
    /// The best excitation found.
    pub excitation: Excitation,
    /// Its condition numbers.
    pub condition: Condition,
    /// Base parameters of the regressor (its columns).
    pub base_parameters: usize,
    /// Candidates tried.
    pub iterations: usize,
    /// Candidates accepted.
    pub accepted: usize,
}

/// Times `k T / count`, `k = 0..count`, and per harmonic `cos`, `sin` there.
struct Grid {
    times: Vec<f64>,
    cos: Vec<f64>,
    sin: Vec<f64>,
}

impl Grid {
    fn new(omega: f64, harmonics: usize, count: usize) -> Self {
        let period = 2.0 * core::f64::consts::PI / omega;
        let times: Vec<f64> = (0..count).map(|k| period * k as f64 / count as f64).collect();
        let (mut cos, mut sin) =
            (Vec::with_capacity(count * harmonics), Vec::with_capacity(count * harmonics));
        for &t in &times {
            for p in 1..=harmonics {
                let (s, c) = (omega * p as f64 * t).sin_cos();
                cos.push(c);
                sin.push(s);
            }
        }
        Self { times, cos, sin }
    }
}

/// The design problem, set up once: the row model, the base columns, the grids.
struct Problem<'a> {
    chain: &'a HostChain,
    model: Box<dyn RowModel>,
    structure: BaseStructure,
    layout: Layout,
    channels: Channels,
    bounds: Vec<JointBounds>,
    q0: Vec<f64>,
    harmonics: usize,
    omega: f64,
    samples: Grid,
    check: Grid,
}

/// Motion of joint `j` at grid point `k` for coefficients `x` (`[a_1..a_H, b_1..b_H]`).
fn joint_at(x: &[f64], grid: &Grid, k: usize, omega: f64) -> (f64, f64, f64) {
    let h = x.len() / 2;
    let (mut d, mut v, mut acc) = (0.0, 0.0, 0.0);
    for p in 0..h {
        let (c, s) = (grid.cos[k * h + p], grid.sin[k * h + p]);
        let w = omega * (p + 1) as f64;
        let (a, b) = (x[p], x[h + p]);
        d += a * c + b * s;
        v += w * (b * c - a * s);
        acc -= w * w * (a * c + b * s);
    }
    (d, v, acc)
}

/// Remove from one joint's coefficients their components along the at-rest constraints
/// (`sum p b_p = 0`, `sum p² a_p = 0`; the two involve disjoint halves, so each is one
/// projection).
fn project(x: &mut [f64]) {
    let h = x.len() / 2;
    let (a, b) = x.split_at_mut(h);
    for (part, power) in [(a, 2), (b, 1)] {
        let c: Vec<f64> = (1..=h).map(|p| (p as f64).powi(power)).collect();
        let dot: f64 = part.iter().zip(&c).map(|(x, c)| x * c).sum();
        let cc: f64 = c.iter().map(|c| c * c).sum();
        for (x, c) in part.iter_mut().zip(&c) {
            *x -= dot / cc * c;
        }
    }
}

fn log_condition(c: f64) -> f64 {
    if c.is_finite() { c.ln() } else { f64::MAX }
}

impl<'a> Problem<'a> {
    fn new(chain: &'a HostChain, spec: &ExcitationSpec) -> Result<Self, IdentifyError> {
        spec.check(chain)?;
        let model = row_model(chain, BaseMotion::EARTH);
        let layout = Layout { dof: chain.dof(), motor: spec.channels.torques, offset: true };
        let limits: Vec<(f64, f64)> =
            chain.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect();
        let structure = BaseStructure::analyse(&*model, layout, spec.channels, &limits, 1)?;
        let omega = 2.0 * core::f64::consts::PI * spec.fundamental_hz;
        let q0 = spec.offsets();
        let problem = Self {
            chain,
            model,
            structure,
            layout,
            channels: spec.channels,
            bounds: spec.bounds.clone(),
            q0,
            harmonics: spec.harmonics,
            omega,
            samples: Grid::new(omega, spec.harmonics, spec.samples),
            check: Grid::new(omega, spec.harmonics, CHECK_POINTS_PER_HARMONIC * spec.harmonics),
        };
        // Holding still at q0 must be within the torque limits, or no motion is.
        let zero = vec![0.0; problem.chain.dof() * 2 * spec.harmonics];
        if let Some((j, tau)) = problem.torque_excess(&zero) {
            return Err(IdentifyError::Setting(format!(
                "joint {} needs {tau:.2} N·m to hold q0 against gravity, above its torque limit {:.2} N·m",
                chain.joints()[j].name.as_str(),
                problem.bounds[j].effort
            )));
        }
        Ok(problem)
    }

    fn width(&self) -> usize {
        2 * self.harmonics
    }

    fn joint<'x>(&self, x: &'x [f64], j: usize) -> &'x [f64] {
        &x[j * self.width()..(j + 1) * self.width()]
    }

    fn excitation(&self, x: &[f64]) -> Excitation {
        let h = self.harmonics;
        let n = self.chain.dof();
        Excitation {
            omega_f: self.omega,
            q0: self.q0.clone(),
            a: (0..n).map(|j| self.joint(x, j)[..h].to_vec()).collect(),
            b: (0..n).map(|j| self.joint(x, j)[h..].to_vec()).collect(),
        }
    }

    fn state(&self, x: &[f64], grid: &Grid, k: usize, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        for j in 0..self.chain.dof() {
            let (d, v, a) = joint_at(self.joint(x, j), grid, k, self.omega);
            (q[j], qd[j], qdd[j]) = (self.q0[j] + d, v, a);
        }
    }

    /// The largest factor (at most 1) by which joint `j`'s coefficients may be multiplied
    /// so that its position, speed and acceleration stay within bounds on the check grid.
    fn kinematic_scale(&self, x: &[f64], j: usize) -> f64 {
        let b = &self.bounds[j];
        let (up, down) = (b.upper - self.q0[j], self.q0[j] - b.lower);
        let mut s: f64 = 1.0 / KINEMATIC_SAFETY;
        for k in 0..self.check.times.len() {
            let (d, v, a) = joint_at(self.joint(x, j), &self.check, k, self.omega);
            if d > 0.0 {
                s = s.min(up / d);
            } else if d < 0.0 {
                s = s.min(down / -d);
            }
            if v != 0.0 {
                s = s.min(b.velocity / v.abs());
            }
            if a != 0.0 {
                s = s.min(b.acceleration / a.abs());
            }
        }
        (KINEMATIC_SAFETY * s).min(1.0)
    }

    /// The first joint whose torque on the check grid exceeds its share of the limit, and
    /// that torque.
    fn torque_excess(&self, x: &[f64]) -> Option<(usize, f64)> {
        let n = self.chain.dof();
        if self.bounds.iter().all(|b| b.effort.is_infinite()) {
            return None;
        }
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for k in 0..self.check.times.len() {
            self.state(x, &self.check, k, &mut q, &mut qd, &mut qdd);
            let v = |s: &[f64]| JointVector::<12>::from_fn(|i, _| s.get(i).copied().unwrap_or(0.0));
            let (qv, qdv, qddv) = (v(&q), v(&qd), v(&qdd));
            let tau =
                self.chain.rnea(&qv, &qdv, &qddv, &BaseMotion::EARTH) + self.chain.friction_torques(&qdv);
            for j in 0..n {
                if tau[j].abs() > TORQUE_SAFETY * self.bounds[j].effort {
                    return Some((j, tau[j].abs()));
                }
            }
        }
        None
    }

    /// Make `x` feasible: project onto the at-rest constraints, scale each joint down to
    /// its binding kinematic limit, then all joints together until the torques fit.
    fn make_feasible(&self, x: &mut [f64]) {
        let w = self.width();
        for j in 0..self.chain.dof() {
            project(&mut x[j * w..(j + 1) * w]);
            let s = self.kinematic_scale(x, j);
            for v in &mut x[j * w..(j + 1) * w] {
                *v *= s;
            }
        }
        if self.torque_excess(x).is_none() {
            return;
        }
        // Zero motion fits (checked at set-up); bisect on a common factor.
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut trial = x.to_vec();
        for _ in 0..14 {
            let mid = 0.5 * (lo + hi);
            for (t, v) in trial.iter_mut().zip(x.iter()) {
                *t = v * mid;
            }
            if self.torque_excess(&trial).is_none() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        for v in x.iter_mut() {
            *v *= lo;
        }
    }

    /// The stacked base regressor at the sample points.
    fn regressor(&self, x: &[f64]) -> Mat<f64> {
        let n = self.chain.dof();
        let (cols, p) = (self.layout.len(), self.structure.rank());
        let per = self.channels.count(n);
        let count = self.samples.times.len();
        let mut y = Mat::<f64>::zeros(count * per, p);
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut full = vec![0.0; per * cols];
        let mut sel = vec![0.0; p];
        for k in 0..count {
            self.state(x, &self.samples, k, &mut q, &mut qd, &mut qdd);
            self.model.rows(&self.layout, self.channels, &q, &qd, &qdd, &mut full);
            for r in 0..per {
                self.structure.select(&full[r * cols..(r + 1) * cols], &mut sel);
                for (c, v) in sel.iter().enumerate() {
                    y[(k * per + r, c)] = *v;
                }
            }
        }
        y
    }

    fn condition_of(y: &Mat<f64>) -> f64 {
        match y.singular_values() {
            Ok(s) => {
                let max = s.iter().copied().fold(0.0, f64::max);
                let min = s.iter().copied().fold(f64::INFINITY, f64::min);
                if min > 0.0 && max.is_finite() { max / min } else { f64::INFINITY }
            }
            Err(_) => f64::INFINITY,
        }
    }

    fn scaled(y: &Mat<f64>) -> Mat<f64> {
        let norms: Vec<f64> = (0..y.ncols()).map(|c| y.col(c).norm_l2()).collect();
        Mat::from_fn(y.nrows(), y.ncols(), |i, j| if norms[j] > 0.0 { y[(i, j)] / norms[j] } else { 0.0 })
    }

    fn scaled_condition(&self, x: &[f64]) -> f64 {
        Self::condition_of(&Self::scaled(&self.regressor(x)))
    }

    fn condition(&self, x: &[f64]) -> Condition {
        let y = self.regressor(x);
        Condition { scaled: Self::condition_of(&Self::scaled(&y)), raw: Self::condition_of(&y) }
    }

    fn flatten(&self, e: &Excitation) -> Result<Vec<f64>, IdentifyError> {
        let (n, h) = (self.chain.dof(), self.harmonics);
        if e.a.len() != n || e.b.len() != n || e.a.iter().chain(&e.b).any(|r| r.len() != h) {
            return Err(IdentifyError::Setting(format!(
                "excitation: coefficients for {n} joints of {h} harmonics needed"
            )));
        }
        Ok((0..n).flat_map(|j| e.a[j].iter().chain(&e.b[j]).copied()).collect())
    }
}

/// Standard normal numbers (Box-Muller) from the crate's uniform generator.
fn gaussian(rng: &mut Rng) -> f64 {
    let u = 1.0 - rng.uniform(); // (0, 1]
    let v = rng.uniform();
    (-2.0 * u.ln()).sqrt() * (2.0 * core::f64::consts::PI * v).cos()
}

/// The condition numbers an excitation gives under `spec` (its channels, samples and
/// offsets; `excitation.q0` and `omega_f` are taken from it, not from `spec`).
///
/// # Errors
/// A bad spec, or coefficients of the wrong shape.
pub fn condition_number(
    chain: &HostChain,
    spec: &ExcitationSpec,
    excitation: &Excitation,
) -> Result<Condition, IdentifyError> {
    let spec = ExcitationSpec {
        fundamental_hz: excitation.omega_f / (2.0 * core::f64::consts::PI),
        q0: None,
        ..spec.clone()
    };
    let mut problem = Problem::new(chain, &spec)?;
    problem.q0 = excitation.q0.clone();
    let x = problem.flatten(excitation)?;
    Ok(problem.condition(&x))
}

/// Design an excitation: a random feasible start, then `spec.iterations` steps of the
/// (1+1) evolution strategy (see the module documentation).
///
/// # Errors
/// [`IdentifyError::Setting`] for a bad spec (naming the field) or limits that allow no
/// motion; [`IdentifyError::NothingToIdentify`] if the channels see no parameter.
pub fn design(chain: &HostChain, spec: &ExcitationSpec) -> Result<Design, IdentifyError> {
    let problem = Problem::new(chain, spec)?;
    let (n, h, w) = (chain.dof(), spec.harmonics, problem.width());
    let half: Vec<f64> = (0..n)
        .map(|j| {
            let b = &problem.bounds[j];
            (b.upper - problem.q0[j]).min(problem.q0[j] - b.lower)
        })
        .collect();
    let mut rng = Rng::new(spec.seed);

    let mut x = vec![0.0; n * w];
    for j in 0..n {
        let part = &mut x[j * w..(j + 1) * w];
        for p in 0..h {
            part[p] = rng.range(-1.0, 1.0) / (p + 1) as f64;
            part[h + p] = rng.range(-1.0, 1.0) / (p + 1) as f64;
        }
        project(part);
        let swing = (0..problem.check.times.len())
            .map(|k| joint_at(part, &problem.check, k, problem.omega).0.abs())
            .fold(0.0, f64::max);
        if swing > 0.0 {
            for v in part.iter_mut() {
                *v *= half[j] / swing;
            }
        }
    }
    problem.make_feasible(&mut x);
    let start = x.clone();
    let mut f = log_condition(problem.scaled_condition(&x));

    let (mut sigma, mut accepted) = (0.2, 0usize);
    let mut y = vec![0.0; x.len()];
    for _ in 0..spec.iterations {
        for j in 0..n {
            for i in 0..w {
                y[j * w + i] = x[j * w + i] + sigma * half[j] * gaussian(&mut rng);
            }
        }
        problem.make_feasible(&mut y);
        let fy = log_condition(problem.scaled_condition(&y));
        if fy < f {
            x.copy_from_slice(&y);
            f = fy;
            accepted += 1;
            sigma *= (1.0f64 / 3.0).exp();
        } else {
            sigma *= (-1.0f64 / 12.0).exp();
        }
        sigma = sigma.clamp(1e-4, 1.0);
    }
    Ok(Design {
        start_condition: problem.condition(&start),
        start: problem.excitation(&start),
        condition: problem.condition(&x),
        excitation: problem.excitation(&x),
        base_parameters: problem.structure.rank(),
        iterations: spec.iterations,
        accepted,
    })
}

impl Design {
    /// The trajectory file `kraken-ctl` runs.
    pub fn to_file(&self, spec: &ExcitationSpec, model_name: &str, chain: &HostChain) -> ExcitationFile {
        let e = &self.excitation;
        let b = &spec.bounds;
        ExcitationFile {
            format: FORMAT.into(),
            model: model_name.to_owned(),
            joint_names: crate::joint_names(chain),
            fundamental_hz: spec.fundamental_hz,
            harmonics: spec.harmonics,
            periods: spec.periods,
            duration_s: spec.duration_s(),
            q0: e.q0.clone(),
            a: e.a.clone(),
            b: e.b.clone(),
            start_q: e.state(0.0).0,
            limits: FileLimits {
                lower: b.iter().map(|b| b.lower).collect(),
                upper: b.iter().map(|b| b.upper).collect(),
                velocity: b.iter().map(|b| b.velocity).collect(),
                acceleration: b.iter().map(|b| b.acceleration).collect(),
                effort: b.iter().map(|b| b.effort).collect(),
            },
            condition: FileCondition {
                channels: if spec.channels.torques { "wrench+torques" } else { "wrench" }.into(),
                samples: spec.samples,
                start_scaled: self.start_condition.scaled,
                start_raw: self.start_condition.raw,
                scaled: self.condition.scaled,
                raw: self.condition.raw,
            },
            design: FileDesign {
                optimiser: "(1+1) evolution strategy, 1/5 success rule, feasibility by scaling".into(),
                seed: spec.seed,
                iterations: self.iterations,
                accepted: self.accepted,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_dynamics::models;

    /// Every limit at 1 ms steps over the whole run, evaluated by the controller's own
    /// `Fourier::at` (not this module's grids), torques by RNEA plus friction.
    fn check_limits<const N: usize>(chain: &HostChain, file: &ExcitationFile) {
        let f = file.fourier::<N>().unwrap();
        let l = &file.limits;
        let steps = (file.duration_s * 1000.0) as usize;
        let mut worst = [0.0f64; 4];
        for k in 0..=steps {
            let t = k as f64 * 1e-3;
            let s = f.at(t);
            let v = |a: &[f64; N]| JointVector::<12>::from_fn(|i, _| a.get(i).copied().unwrap_or(0.0));
            let (q, qd, qdd) = (v(&s.q), v(&s.qd), v(&s.qdd));
            let tau = chain.rnea(&q, &qd, &qdd, &BaseMotion::EARTH) + chain.friction_torques(&qd);
            for j in 0..N {
                assert!(s.q[j] >= l.lower[j] && s.q[j] <= l.upper[j], "t {t}: q{j} = {}", s.q[j]);
                assert!(s.qd[j].abs() <= l.velocity[j], "t {t}: qd{j} = {}", s.qd[j]);
                assert!(s.qdd[j].abs() <= l.acceleration[j], "t {t}: qdd{j} = {}", s.qdd[j]);
                assert!(tau[j].abs() <= l.effort[j], "t {t}: tau{j} = {}", tau[j]);
                let room =
                    (s.q[j] - 0.5 * (l.lower[j] + l.upper[j])).abs() / (0.5 * (l.upper[j] - l.lower[j]));
                worst[0] = worst[0].max(room);
                worst[1] = worst[1].max(s.qd[j].abs() / l.velocity[j]);
                worst[2] = worst[2].max(s.qdd[j].abs() / l.acceleration[j]);
                worst[3] = worst[3].max(tau[j].abs() / l.effort[j]);
            }
        }
        // Feasibility by scaling leaves some limit binding: not a timid design.
        assert!(worst.iter().any(|w| *w > 0.95), "no limit is nearly reached: {worst:?}");
        // At rest at both ends, back where it started.
        for t in [0.0, file.duration_s] {
            let s = f.at(t);
            for j in 0..N {
                assert!(s.qd[j].abs() < 1e-9 && s.qdd[j].abs() < 1e-9, "t {t}: {s:?}");
                assert!((s.q[j] - file.start_q[j]).abs() < 1e-9, "t {t}: {s:?}");
            }
        }
    }

    #[test]
    fn lab_arm_design_respects_its_limits_and_improves_the_condition() {
        let chain = models::builtin("lab_2dof").unwrap();
        let mut spec = ExcitationSpec::new(&chain, 5, 0.1, 30.0, 10.0, false);
        spec.iterations = 300;
        let d = design(&chain, &spec).unwrap();
        assert_eq!(spec.periods, 3);
        assert!(
            d.condition.scaled < 0.7 * d.start_condition.scaled,
            "{:?} -> {:?}",
            d.start_condition,
            d.condition
        );
        assert!(d.accepted > 0 && d.accepted < d.iterations);
        let file = d.to_file(&spec, "lab_2dof", &chain);
        check_limits::<2>(&chain, &file);
        // The reported number is what the condition of the written coefficients is.
        let again = condition_number(&chain, &spec, &d.excitation).unwrap();
        assert!((again.scaled / d.condition.scaled - 1.0).abs() < 1e-9);
    }

    #[test]
    fn seven_joint_design_with_torques_respects_the_torque_limits() {
        let chain = models::builtin("kraken_7dof").unwrap();
        // Fast and wide: the shoulder's torque limit binds, not only the kinematics.
        let mut spec = ExcitationSpec::new(&chain, 4, 0.2, 10.0, 20.0, true);
        for b in &mut spec.bounds {
            b.effort = b.effort.min(45.0);
        }
        spec.iterations = 40;
        spec.samples = 80;
        let d = design(&chain, &spec).unwrap();
        assert!(d.condition.scaled <= d.start_condition.scaled);
        assert!(d.condition.scaled.is_finite());
        check_limits::<7>(&chain, &d.to_file(&spec, "kraken_7dof", &chain));
    }

    #[test]
    fn one_joint_still_is_a_bad_excitation() {
        let chain = models::builtin("lab_2dof").unwrap();
        let spec = ExcitationSpec::new(&chain, 3, 0.2, 10.0, 10.0, false);
        let omega_f = 2.0 * core::f64::consts::PI * 0.2;
        // Both joints move (at rest at t = 0: sum p b_p = 0, sum p² a_p = 0).
        let moving = Excitation {
            omega_f,
            q0: vec![0.0, 0.3],
            a: vec![vec![0.4, -0.2, 0.4 / 9.0], vec![-0.3, 0.1, 0.2 / 9.0]],
            b: vec![vec![0.3, 0.0, -0.1], vec![-0.2, 0.25, -0.1]],
        };
        let good = condition_number(&chain, &spec, &moving).unwrap();
        let mut still = moving.clone();
        still.a[0] = vec![0.0; 3];
        still.b[0] = vec![0.0; 3];
        let bad = condition_number(&chain, &spec, &still).unwrap();
        assert!(good.scaled < 1e4, "{good:?}");
        assert!(bad.scaled > 1e8, "joint 1 still: {bad:?}");
    }

    #[test]
    fn same_seed_same_design_and_bad_specs_are_refused() {
        let chain = models::builtin("lab_2dof").unwrap();
        let mut spec = ExcitationSpec::new(&chain, 3, 0.2, 5.0, 10.0, false);
        spec.iterations = 15;
        assert_eq!(design(&chain, &spec).unwrap(), design(&chain, &spec).unwrap());
        spec.seed = 2;
        let other = design(&chain, &spec).unwrap();
        spec.seed = 1;
        assert_ne!(other.start, design(&chain, &spec).unwrap().start);
        for (h, f, what) in [
            (1, 0.1, "harmonics"),
            (9, 0.1, "harmonics"),
            (3, 0.0, "fundamental"),
            (3, f64::NAN, "fundamental"),
        ] {
            let s = ExcitationSpec { harmonics: h, fundamental_hz: f, ..spec.clone() };
            let e = design(&chain, &s).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        }
        let s = ExcitationSpec { q0: Some(vec![0.0, 5.0]), ..spec.clone() };
        assert!(design(&chain, &s).unwrap_err().to_string().contains("q0"));
        let mut s = ExcitationSpec { q0: Some(vec![0.0, 1.0]), ..spec.clone() };
        s.bounds[1].effort = 0.5;
        let e = design(&chain, &s).unwrap_err().to_string();
        assert!(e.contains("to hold q0"), "{e}");
    }
}
