//! Can a physical arm produce the identified base parameters?
//!
//! The data fix the base parameters `beta`; every full parameter vector with those base
//! parameters predicts the data equally well. The free unknowns are those the data cannot
//! see separately (the dependent columns `theta_2` of [`crate::structure`], and the columns
//! no channel sees); the led ones follow, `theta_1 = beta - K theta_2`. Some physical arm
//! has the data's base parameters exactly when some choice of the free unknowns makes every
//! link's pseudo-inertia `J = [[½ tr(I_O) 1 - I_O, h], [hᵀ, m]]` positive semi-definite
//! (Wensing, Kim & Slotine 2017: positive mass, positive inertia, triangle inequalities).
//!
//! # Within the uncertainty
//!
//! The estimates are not exact: each base parameter may move within [`SIGMAS`] of its
//! standard deviation, the result's taken times [`correlation_factor`] (the result counts
//! every filtered sample as independent, which they are not: on simulated logs of the
//! 7-joint arm, the estimates lie 5 to 25 of its deviations from the truth, 1 to 5 of the
//! corrected ones). A light distal link's inertia is at the noise level (a wrist link of
//! 0.17 kg has moments of 1e-4 kg·m², its base parameters' deviations 1e-5), so the
//! question is whether any arm within that box is physical, not whether the estimate
//! itself is. `J` is affine in the free unknowns and the moves, so the question is a linear
//! matrix inequality: is there `x` in the box with every `J_l(x) ⪰ 0`?
//!
//! # How it is answered
//!
//! Each link's `J` is first scaled by its a-priori size, `Ĵ_l = D J_l D / m_l` with
//! `D = diag(1/r_l, 1/r_l, 1/r_l, 1)` (`m_l` its a-priori mass, `r_l` its a-priori radius
//! of gyration about its frame's origin): a congruence, so `Ĵ ⪰ 0` exactly when `J ⪰ 0`,
//! and a 0.17 kg wrist and a 5 kg shoulder weigh alike. Then the largest margin `t` with
//! `Ĵ_l(x) ⪰ t 1` for every link, `x` in the box, is found by the barrier method (Boyd &
//! Vandenberghe, *Convex Optimization*, §11.3-11.4): Newton steps on
//! `-kappa t - sum log det(Ĵ_l - t 1) - sum log(box)`, `kappa` growing 20-fold per round.
//! The problem is convex, so the answer is exact up to [`TOLERANCE`]: a `t >= 0` met on the
//! way is a witness (a physical parameter set with the same predictions); a centred point
//! with `t + m / kappa < 0` (`m` the barrier's degree) proves that no `x` in the box makes
//! every link physical. The free unknowns are kept within [`FREE_RANGE`] times their
//! link's a-priori scale (mass, mass times radius, mass times radius squared): far beyond
//! any arm, it only keeps the problem bounded.
//!
//! When no arm is physical, each link is solved alone as well: a link that cannot be
//! physical by itself is named as such; otherwise the links cannot be physical together
//! (the regrouped parameters they share pull against each other).

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use kraken_dynamics::PARAMS_PER_LINK;
use nalgebra::{Matrix4, SymmetricEigen};

use crate::IdentificationResult;

/// Each base parameter may lie this many of its standard deviations from its estimate: the
/// data do not fix it closer, and a link near the bound (a thin link's small moment) may be
/// estimated just outside it.
pub const SIGMAS: f64 = 3.0;

/// A link counts as physical when its scaled pseudo-inertia's smallest eigenvalue `Ĵ` (see
/// the module docs) is above minus this: its radius of gyration short by a part in 1e8 of
/// its size, the solver's precision, nothing physical.
pub const TOLERANCE: f64 = 1e-8;

/// The free unknowns stay within this many times their link's a-priori scale of the
/// estimate's equivalent vector.
pub const FREE_RANGE: f64 = 100.0;

/// A channel whose fit leaves more than this share of its spread unexplained (residual RMS
/// over the measurement's standard deviation) is a poor fit: a right model on a simulated or
/// lab log leaves 1 to 2 %, the lab arm's log fitted with the column's twist flipped 180 %.
pub const POOR_FIT: f64 = 0.05;

/// The answer of [`check`].
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalCheck {
    /// A full parameter vector with base parameters within [`SIGMAS`] of the identified
    /// ones whose links are all physical (pseudo-inertia positive semi-definite), when one
    /// exists.
    pub witness: Option<Vec<f64>>,
    /// At the best choice found: the smallest eigenvalue of each link's scaled
    /// pseudo-inertia `Ĵ` (dimensionless; negative: not physical).
    pub margins: Vec<f64>,
    /// When no arm is physical: the best margin each link reaches alone (the other links
    /// left free); empty when physical. A negative one cannot be physical by itself.
    pub margins_alone: Vec<f64>,
    /// The first base parameter that is a sum of link masses only, and its value (kg): a
    /// negative one is the plainest sign of a sensor read with the wrong sign.
    pub mass_sum: Option<(String, f64)>,
    /// The channel the fit explains worst and its `rms / spread`.
    pub worst_fit: Option<(String, f64)>,
    /// The result's standard deviations were multiplied by this before the [`SIGMAS`] box
    /// ([`correlation_factor`]).
    pub std_factor: f64,
}

impl PhysicalCheck {
    /// True when a physical arm has these base parameters (within their uncertainty).
    pub fn is_physical(&self) -> bool {
        self.witness.is_some()
    }

    /// Why not, with the likely causes, for a person; `None` when physical.
    pub fn explanation(&self) -> Option<String> {
        if self.is_physical() {
            return None;
        }
        let describe = |l: usize, m: f64| format!("link {} (best pseudo-inertia margin {m:.3e})", l + 1);
        let alone: Vec<String> = self
            .margins_alone
            .iter()
            .enumerate()
            .filter(|(_, m)| **m < -TOLERANCE)
            .map(|(l, m)| describe(l, *m))
            .collect();
        let mut s = if alone.is_empty() {
            let together: Vec<String> = self
                .margins
                .iter()
                .enumerate()
                .filter(|(_, m)| **m < -TOLERANCE)
                .map(|(l, m)| describe(l, *m))
                .collect();
            format!(
                "no physical arm has the identified base parameters (each allowed {SIGMAS} standard deviations, \
                 the fit's times {:.1} for the filtered samples' correlation): whatever the unknowns the data cannot \
                 see, {} cannot all have positive mass and inertia together \
                 (each can alone)",
                self.std_factor,
                together.join(", ")
            )
        } else {
            format!(
                "no physical arm has the identified base parameters (each allowed {SIGMAS} standard deviations, \
                 the fit's times {:.1} for the filtered samples' correlation): whatever the unknowns the data cannot \
                 see, {} cannot have positive mass and inertia",
                self.std_factor,
                alone.join(", ")
            )
        };
        if let Some((name, m)) = &self.mass_sum
            && *m <= 0.0
        {
            s.push_str(&format!("; {name}, a sum of link masses, is {m:.3} kg"));
        }
        s.push_str(
            ". Likely causes: the force/torque sensor's sign convention or its mounting the other way \
             round (a reading of the load the arm exerts on the sensor is expected; check [sensor] \
             mounting_rpy), a wrong model (another arm's geometry or joint order), or an external load \
             during the run, such as a tensioned cable pulling on the arm",
        );
        match &self.worst_fit {
            Some((name, ratio)) if *ratio > POOR_FIT => s.push_str(&format!(
                ". The fit is poor ({name} keeps {:.0} % of its spread unexplained, a right model keeps \
                 about 1 %): a wrong model, or a load that changed during the run, is the likelier cause",
                ratio * 100.0
            )),
            Some((name, ratio)) => s.push_str(&format!(
                ". The fit is good (at worst {name}, {:.1} % of its spread unexplained): the data are \
                 consistent, so a sign convention, a mounting or a steady external load is likelier \
                 than a wrong model",
                ratio * 100.0
            )),
            None => {}
        }
        Some(s)
    }
}

/// Whether some physical arm has `result`'s base parameters within their uncertainty (the
/// module docs say how).
pub fn check(result: &IdentificationResult) -> PhysicalCheck {
    let problem = Problem::new(result, true);
    let all: Vec<usize> = (0..problem.links.len()).collect();
    let (y, _) = problem.solve(&all, 0.0);
    let theta = problem.theta(&y);
    let margins = problem.margins(&y);
    let physical = margins.iter().all(|m| *m >= -TOLERANCE);
    let margins_alone =
        if physical { Vec::new() } else { all.iter().map(|&l| problem.solve(&[l], 0.0).1).collect() };
    let worst_fit = result
        .fit
        .channels
        .iter()
        .filter(|c| c.ratio.is_finite())
        .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
        .map(|c| (c.name.clone(), c.ratio));
    PhysicalCheck {
        witness: physical.then_some(theta),
        margins,
        margins_alone,
        mass_sum: mass_sum(result),
        worst_fit,
        std_factor: correlation_factor(result),
    }
}

/// The margin of each link's scaled pseudo-inertia `Ĵ` (see the module docs)
/// [`physical_equivalent`] keeps: every principal moment a millionth of the link's
/// a-priori `m r²` clear of zero, so that no rounding makes a link unphysical again.
pub const EQUIVALENT_MARGIN: f64 = 1e-6;

/// A full parameter vector with `result`'s base parameters exactly (so with its predictions)
/// whose links are all physical: the unknowns the data cannot see moved from the result's
/// values as little as will do, in units of their link's a-priori scale (the smallest box
/// about them, found by bisection, in which every link's margin reaches
/// [`EQUIVALENT_MARGIN`]). `None` when the result's own vector is physical already, or when
/// no choice of those unknowns makes every link physical with these base parameters exactly
/// (then [`check`] may still find an arm within their uncertainty).
///
/// The result's vector fills the unknowns the data cannot see with their a-priori values,
/// which with identified base parameters can leave a link unphysical (a negative principal
/// moment) although the predictions are a physical arm's: a controller or a robot
/// description that needs each link's inertia takes this one instead.
pub fn physical_equivalent(result: &IdentificationResult) -> Option<Vec<f64>> {
    let problem = Problem::new(result, false);
    let all: Vec<usize> = (0..problem.links.len()).collect();
    let zero = vec![0.0; problem.variables.len()];
    if problem.margins(&zero).iter().all(|m| *m > 0.0) {
        return None;
    }
    let within = |scale: f64| {
        let shrunk = problem.shrunk(scale);
        let (y, margin) = shrunk.solve(&all, EQUIVALENT_MARGIN);
        (margin >= EQUIVALENT_MARGIN).then(|| shrunk.theta(&y))
    };
    let mut best = within(1.0)?;
    let (mut lo, mut hi) = (0.0, 1.0);
    // Feasible in a box, feasible in any larger one: bisect the box to a part in 1e4.
    while hi - lo > 1e-4 * hi {
        let mid = 0.5 * (lo + hi);
        match within(mid) {
            Some(theta) => (best, hi) = (theta, mid),
            None => lo = mid,
        }
    }
    Some(best)
}

/// A base parameter: its estimate, its leading column, its other (column, coefficient).
#[derive(Clone)]
struct Base {
    value: f64,
    lead: usize,
    terms: Vec<(usize, f64)>,
}

/// One link's `Ĵ` as an affine function of the variables: `constant + sum y_i slopes_i`.
#[derive(Clone)]
struct LinkLmi {
    constant: Matrix4<f64>,
    slopes: Vec<(usize, Matrix4<f64>)>,
}

/// The LMI: variables `y` in `[-1, 1]` (each a free unknown over its range, or a base
/// parameter's move over its slack), each link's `Ĵ` affine in them.
#[derive(Clone)]
struct Problem {
    /// The estimate's equivalent full vector.
    theta0: Vec<f64>,
    /// Per variable: the column it sets (a free unknown) or the base parameter it moves,
    /// and its half range.
    variables: Vec<(Variable, f64)>,
    bases: Vec<Base>,
    /// Per link: `D / sqrt(m)` of the scaling `Ĵ = D J D / m`, as the two factors `1/r`, 1
    /// over `sqrt(m)`.
    scales: Vec<(f64, f64)>,
    links: Vec<LinkLmi>,
}

#[derive(Clone, Copy)]
enum Variable {
    Free(usize),
    Move(usize),
}

impl Problem {
    /// The problem of `r`; `moves`: the base parameters may move within their uncertainty
    /// (else they stay at their estimates, and only the unknowns the data cannot see vary).
    fn new(r: &IdentificationResult, moves: bool) -> Self {
        let links = r.dof.min(r.parameters.len() / PARAMS_PER_LINK).min(r.prior.len() / PARAMS_PER_LINK);
        let link_columns = links * PARAMS_PER_LINK;
        let col = |name: &str| r.parameter_names.iter().position(|n| n == name);
        let mut leading = vec![false; r.parameters.len()];
        let mut bases = Vec::new();
        let mut variables = Vec::new();
        let correlation = correlation_factor(r);
        for b in &r.base_parameters {
            let mut terms = b.terms.iter().filter_map(|(n, c)| col(n).map(|k| (k, *c)));
            let Some((lead, _)) = terms.next() else { continue };
            leading[lead] = true;
            let slack = SIGMAS * b.std.abs() * correlation;
            // A move of a base parameter whose lead is not a link's (friction, an offset)
            // changes no pseudo-inertia.
            if moves && lead < link_columns && slack.is_finite() && slack > 0.0 {
                variables.push((Variable::Move(bases.len()), slack));
            }
            bases.push(Base { value: b.value, lead, terms: terms.collect() });
        }
        // Each link's a-priori mass and radius of gyration about its frame's origin.
        let scales: Vec<(f64, f64)> = (0..links)
            .map(|l| {
                let p = &r.prior[l * PARAMS_PER_LINK..(l + 1) * PARAMS_PER_LINK];
                let mass = if p[0].is_finite() { p[0].abs().max(1e-3) } else { 1.0 };
                // tr(Σ) = ½ tr(I_O) = m r².
                let radius = (0.5 * (p[4] + p[7] + p[9]) / mass).abs().sqrt();
                let radius = if radius.is_finite() { radius.max(1e-2) } else { 0.1 };
                (mass, radius)
            })
            .collect();
        for k in (0..link_columns).filter(|&k| !leading[k]) {
            let (mass, radius) = scales[k / PARAMS_PER_LINK];
            let unit = match k % PARAMS_PER_LINK {
                0 => mass,
                1..=3 => mass * radius,
                _ => mass * radius * radius,
            };
            variables.push((Variable::Free(k), FREE_RANGE * unit));
        }
        let mut problem = Self { theta0: r.parameters.clone(), variables, bases, scales, links: Vec::new() };
        // `Ĵ` is affine in `y`: its constant at 0, each slope from a unit step.
        let zero = vec![0.0; problem.variables.len()];
        let at_zero = problem.scaled(&problem.theta(&zero));
        problem.links = at_zero.iter().map(|&constant| LinkLmi { constant, slopes: Vec::new() }).collect();
        let mut y = zero;
        for i in 0..problem.variables.len() {
            y[i] = 1.0;
            let moved = problem.scaled(&problem.theta(&y));
            y[i] = 0.0;
            for (l, j) in moved.iter().enumerate() {
                let slope = j - at_zero[l];
                if slope.iter().any(|v| *v != 0.0) {
                    problem.links[l].slopes.push((i, slope));
                }
            }
        }
        problem
    }

    /// The same problem with every variable's range times `scale`.
    fn shrunk(&self, scale: f64) -> Self {
        let mut p = self.clone();
        for (_, range) in &mut p.variables {
            *range *= scale;
        }
        for link in &mut p.links {
            for (_, slope) in &mut link.slopes {
                *slope *= scale;
            }
        }
        p
    }

    /// The full vector at `y`.
    fn theta(&self, y: &[f64]) -> Vec<f64> {
        let mut theta = self.theta0.clone();
        let mut moves = vec![0.0; self.bases.len()];
        for ((v, range), y) in self.variables.iter().zip(y) {
            match *v {
                Variable::Free(k) => theta[k] += range * y,
                Variable::Move(b) => moves[b] = range * y,
            }
        }
        for (b, d) in self.bases.iter().zip(&moves) {
            theta[b.lead] = b.value + d - b.terms.iter().map(|(k, c)| c * theta[*k]).sum::<f64>();
        }
        theta
    }

    /// Each link's `Ĵ` of a full vector.
    fn scaled(&self, theta: &[f64]) -> Vec<Matrix4<f64>> {
        self.scales
            .iter()
            .enumerate()
            .map(|(l, &(mass, radius))| {
                let d = Matrix4::from_diagonal(&nalgebra::Vector4::new(
                    1.0 / radius,
                    1.0 / radius,
                    1.0 / radius,
                    1.0,
                ));
                d * pseudo_inertia(&theta[l * PARAMS_PER_LINK..(l + 1) * PARAMS_PER_LINK]) * d / mass
            })
            .collect()
    }

    fn lmi(&self, l: usize, y: &[f64]) -> Matrix4<f64> {
        let link = &self.links[l];
        link.slopes.iter().fold(link.constant, |j, (i, s)| j + s * y[*i])
    }

    /// Each link's smallest eigenvalue of `Ĵ` at `y`.
    fn margins(&self, y: &[f64]) -> Vec<f64> {
        (0..self.links.len()).map(|l| smallest_eigenvalue(&self.lmi(l, y))).collect()
    }

    /// The largest margin over the links `of` (the others left out): the point reached and
    /// its margin. Stops as soon as the margin reaches `target` (below 1, the cap).
    fn solve(&self, of: &[usize], target: f64) -> (Vec<f64>, f64) {
        let n = self.variables.len();
        let mut y = vec![0.0; n];
        let start = of.iter().map(|&l| smallest_eigenvalue(&self.lmi(l, &y))).fold(f64::INFINITY, f64::min);
        if start >= target || !start.is_finite() {
            return (y, start);
        }
        let barrier = Barrier { problem: self, of, cap: 1.0, target };
        let mut t = start - 0.5 * start.abs().max(1e-2);
        // Degree of the barrier: 4 per link, 2 per boxed variable, 1 for the cap.
        let degree = (4 * of.len() + 2 * n + 1) as f64;
        let mut kappa = degree / start.abs().max(1e-6);
        for _round in 0..40 {
            let centred = barrier.centre(&mut y, &mut t, kappa);
            if t >= target {
                break;
            }
            let gap = degree / kappa;
            if (centred && t + gap < -TOLERANCE) || gap < 0.1 * TOLERANCE {
                break;
            }
            kappa *= 20.0;
        }
        let reached = of.iter().map(|&l| smallest_eigenvalue(&self.lmi(l, &y))).fold(f64::INFINITY, f64::min);
        (y, reached)
    }
}

/// `-kappa t - sum over links of log det(Ĵ_l(y) - t 1) - sum log(1 - y_i²) - log(cap - t)`.
struct Barrier<'a> {
    problem: &'a Problem,
    of: &'a [usize],
    cap: f64,
    /// The margin at which to stop.
    target: f64,
}

impl Barrier<'_> {
    /// The barrier's value at `(y, t)`, `None` outside its domain.
    fn value(&self, y: &[f64], t: f64, kappa: f64) -> Option<f64> {
        if t >= self.cap || y.iter().any(|v| v.abs() >= 1.0) {
            return None;
        }
        let mut f = -kappa * t - (self.cap - t).ln();
        for v in y {
            f -= (1.0 - v * v).ln();
        }
        for &l in self.of {
            let a = self.problem.lmi(l, y) - Matrix4::identity() * t;
            let chol = a.cholesky()?;
            f -= 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        }
        f.is_finite().then_some(f)
    }

    /// Newton steps towards the centre for `kappa` from the strictly feasible `(y, t)`;
    /// true when centred (stops early, not centred, when `t` reaches the target).
    fn centre(&self, y: &mut [f64], t: &mut f64, kappa: f64) -> bool {
        for _ in 0..100 {
            let Some(f) = self.value(y, *t, kappa) else { return false };
            let Some((g, h)) = self.derivatives(y, *t, kappa) else { return false };
            let Some(dx) = newton_step(&h, &g) else { return false };
            let decrement: f64 = -g.iter().zip(&dx).map(|(g, d)| g * d).sum::<f64>();
            if !decrement.is_finite() {
                return false;
            }
            if decrement / 2.0 < 1e-10 {
                return true;
            }
            if !self.line_search(y, t, kappa, f, &dx, decrement) {
                return false;
            }
            if *t >= self.target {
                return false;
            }
        }
        false
    }

    /// The barrier's gradient and Hessian in `(y, t)`, `None` outside its domain.
    fn derivatives(&self, y: &[f64], t: f64, kappa: f64) -> Option<(Vec<f64>, Mat<f64>)> {
        let n = y.len();
        // Gradient and Hessian in (y, t).
        let mut g = vec![0.0; n + 1];
        let mut h = Mat::<f64>::zeros(n + 1, n + 1);
        for (i, v) in y.iter().enumerate() {
            let (a, b) = (1.0 - v, 1.0 + v);
            g[i] += 1.0 / a - 1.0 / b;
            h[(i, i)] += 1.0 / (a * a) + 1.0 / (b * b);
        }
        let c = self.cap - t;
        g[n] += -kappa + 1.0 / c;
        h[(n, n)] += 1.0 / (c * c);
        for &l in self.of {
            let link = &self.problem.links[l];
            let a = self.problem.lmi(l, y) - Matrix4::identity() * t;
            let w = a.cholesky().map(|c| c.inverse())?;
            let ww = w * w;
            g[n] += w.trace();
            h[(n, n)] += ww.trace();
            let wbw: Vec<Matrix4<f64>> = link.slopes.iter().map(|(_, s)| w * s * w).collect();
            for (p, (i, s)) in link.slopes.iter().enumerate() {
                g[*i] -= (w * s).trace();
                h[(*i, n)] -= (ww * s).trace();
                for (j, sj) in &link.slopes[..=p] {
                    // tr(W B_i W B_j): both symmetric, an elementwise product's sum.
                    let v = wbw[p].component_mul(sj).sum();
                    h[(*i, *j)] += v;
                }
            }
        }
        // Symmetric: fill the upper triangle and the t column's mirror.
        for i in 0..=n {
            for j in (i + 1)..=n {
                let v = if j == n { h[(i, n)] } else { h[(j, i)] };
                h[(i, j)] = v;
                h[(j, i)] = v;
            }
        }
        Some((g, h))
    }

    /// Backtracking from `(y, t)` along `dx` (Armijo 0.25, halving), staying strictly
    /// inside; false when no step decreases the barrier.
    fn line_search(
        &self,
        y: &mut [f64],
        t: &mut f64,
        kappa: f64,
        f: f64,
        dx: &[f64],
        decrement: f64,
    ) -> bool {
        let n = y.len();
        let mut s = 1.0;
        let mut trial = y.to_vec();
        loop {
            for i in 0..n {
                trial[i] = y[i] + s * dx[i];
            }
            let tt = *t + s * dx[n];
            if let Some(ft) = self.value(&trial, tt, kappa)
                && ft <= f - 0.25 * s * decrement
            {
                y.copy_from_slice(&trial);
                *t = tt;
                return true;
            }
            s *= 0.5;
            if s < 1e-12 {
                return false;
            }
        }
    }
}

/// The Newton step `-H⁻¹ g`, solved with Jacobi scaling (a tiny ridge if `H` is singular
/// to rounding); `None` if it cannot be.
fn newton_step(h: &Mat<f64>, g: &[f64]) -> Option<Vec<f64>> {
    let n = g.len() - 1;
    let d: Vec<f64> = (0..=n).map(|i| 1.0 / h[(i, i)].max(1e-300).sqrt()).collect();
    let scaled = Mat::<f64>::from_fn(n + 1, n + 1, |i, j| h[(i, j)] * d[i] * d[j]);
    let rhs = Mat::<f64>::from_fn(n + 1, 1, |i, _| -g[i] * d[i]);
    let step = match scaled.as_ref().llt(Side::Lower) {
        Ok(llt) => llt.solve(rhs.as_ref()),
        Err(_) => {
            let ridged =
                Mat::<f64>::from_fn(n + 1, n + 1, |i, j| scaled[(i, j)] + if i == j { 1e-10 } else { 0.0 });
            match ridged.as_ref().llt(Side::Lower) {
                Ok(llt) => llt.solve(rhs.as_ref()),
                Err(_) => return None,
            }
        }
    };
    Some((0..=n).map(|i| step[(i, 0)] * d[i]).collect())
}

/// How much larger a base parameter's standard deviation is than the result's, which takes
/// every sample as independent: the residual passed the low-pass filter of cut-off `f_c`,
/// so samples at rate `f_s` are correlated over about `f_s / (2 f_c)` of them and the
/// independent ones are fewer by that factor (its square root on the deviation; 5 at
/// 500 Hz and 10 Hz). 1 without filter settings.
pub fn correlation_factor(r: &IdentificationResult) -> f64 {
    let rate = r.filter.rates_hz.iter().copied().filter(|v| v.is_finite()).fold(0.0_f64, f64::max);
    let cutoff = r.filter.cutoff_hz;
    if rate > 0.0 && cutoff.is_finite() && cutoff > 0.0 {
        (rate / (2.0 * cutoff)).max(1.0).sqrt()
    } else {
        1.0
    }
}

/// `J = [[½ tr(I_O) 1 - I_O, h], [hᵀ, m]]` of a link's `[m, h, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`.
fn pseudo_inertia(p: &[f64]) -> Matrix4<f64> {
    let [m, hx, hy, hz, ixx, ixy, ixz, iyy, iyz, izz] =
        [p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9]];
    let t = 0.5 * (ixx + iyy + izz);
    #[rustfmt::skip]
    let j = Matrix4::new(
        t - ixx, -ixy, -ixz, hx,
        -ixy, t - iyy, -iyz, hy,
        -ixz, -iyz, t - izz, hz,
        hx, hy, hz, m,
    );
    j
}

fn smallest_eigenvalue(j: &Matrix4<f64>) -> f64 {
    if !j.iter().all(|v| v.is_finite()) {
        return f64::NEG_INFINITY;
    }
    SymmetricEigen::new(*j).eigenvalues.min()
}

/// The first base parameter whose terms are link masses only, all with coefficient 1.
fn mass_sum(r: &IdentificationResult) -> Option<(String, f64)> {
    r.base_parameters
        .iter()
        .find(|b| b.terms.iter().all(|(n, c)| n.starts_with("m_") && (*c - 1.0).abs() < 1e-9))
        .map(|b| (b.definition.clone(), b.value))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pseudo_inertia_of_a_real_body_is_positive_and_of_a_negated_one_not() {
        use kraken_dynamics::{RigidInertia, Vec3};
        let params = |b: RigidInertia| -> Vec<f64> { b.to_parameters().iter().copied().collect() };
        // A 2 kg box 0.3 x 0.1 x 0.1 m centred on the origin: J = diag(m a²/12, m b²/12,
        // m c²/12, m), the smallest m (0.1 m)² / 12.
        let centred = params(RigidInertia::solid_box(2.0, Vec3::new(0.3, 0.1, 0.1), Vec3::zeros()));
        let lambda = smallest_eigenvalue(&pseudo_inertia(&centred));
        assert!((lambda - 2.0 * 0.01 / 12.0).abs() < 1e-12, "{lambda}");
        // Moved 0.15 m along x: still a body, still positive; negated, no body.
        let moved = params(RigidInertia::solid_box(2.0, Vec3::new(0.3, 0.1, 0.1), Vec3::new(0.15, 0.0, 0.0)));
        assert!(smallest_eigenvalue(&pseudo_inertia(&moved)) > 0.0);
        let neg: Vec<f64> = moved.iter().map(|v| -v).collect();
        assert!(smallest_eigenvalue(&pseudo_inertia(&neg)) < 0.0);
    }

    /// One link, one variable `y` in (-1, 1): `Ĵ(y) = C + y B`, its best margin by hand.
    fn one_variable(constant: Matrix4<f64>, slope: Matrix4<f64>) -> (Vec<f64>, f64) {
        let problem = Problem {
            theta0: Vec::new(),
            variables: vec![(Variable::Free(0), 1.0)],
            bases: Vec::new(),
            scales: Vec::new(),
            links: vec![LinkLmi { constant, slopes: vec![(0, slope)] }],
        };
        problem.solve(&[0], 0.0)
    }

    #[test]
    fn the_barrier_finds_what_the_closed_form_says() {
        let diag = |a: f64| Matrix4::from_diagonal(&nalgebra::Vector4::new(a, 1.0, 1.0, 1.0));
        let e00 = diag(1.0) - diag(0.0);
        // diag(-0.5 + y, 1, 1, 1): physical from y = 0.5 on.
        let (y, margin) = one_variable(diag(-0.5), e00);
        assert!(margin >= 0.0 && y[0] >= 0.5 - 1e-12 && y[0] < 1.0, "{y:?} {margin}");
        // diag(-1.5 + y, 1, 1, 1): at best -0.5 (y -> 1), never physical.
        let (_, margin) = one_variable(diag(-1.5), e00);
        assert!(margin <= -0.5 + 1e-12, "{margin}");
        // [[1, 3 + y], [3 + y, 1]] and 1, 1: eigenvalues 1 -+ (3 + y), at best -1 (y -> -1).
        let mut c = Matrix4::identity();
        c[(0, 1)] = 3.0;
        c[(1, 0)] = 3.0;
        let mut b = Matrix4::zeros();
        b[(0, 1)] = 1.0;
        b[(1, 0)] = 1.0;
        let (_, margin) = one_variable(c, b);
        assert!(margin <= -1.0 + 1e-12, "{margin}");
        // ... and with 1.5 instead of 3: physical (margin up to 0.5 at y = -1).
        c[(0, 1)] = 1.5;
        c[(1, 0)] = 1.5;
        let (y, margin) = one_variable(c, b);
        assert!(margin >= 0.0 && y[0] <= -0.5 + 1e-12, "{y:?} {margin}");
    }
}
