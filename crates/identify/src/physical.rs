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
//! The estimates are not exact: each base parameter may move within [`SIGMAS`] of its
//! standard deviations. `J` is affine in the free unknowns and those moves, and its smallest
//! eigenvalue concave, so the penalty `sum over links of max(0, -lambda_min(J_l) / s_l)²`
//! (`s_l` the link's a-priori mass, for units) is convex on that box: its minimum, found
//! here by projected gradient descent from the result's own equivalent vector, is zero
//! exactly when such an arm exists. A zero gives a witness (a
//! physical parameter set with the same predictions); a positive minimum names the links
//! that no choice can make physical.

use kraken_dynamics::PARAMS_PER_LINK;
use nalgebra::{Matrix4, SymmetricEigen};

use crate::IdentificationResult;

/// Each base parameter may lie this many of its standard deviations from its estimate: the
/// data do not fix it closer, and a link near the bound (a thin link's small moment) may be
/// estimated just outside it.
pub const SIGMAS: f64 = 3.0;

/// A link counts as physical when its pseudo-inertia's smallest eigenvalue per kilogram is
/// above minus this (m²): a radius of gyration 2 cm short, less than any link's size and
/// far less than what a wrong sign makes (the lab arm's negated sensor: -4e-2 m²). The
/// descent settles near the boundary, not on it, and the standard deviations are
/// optimistic (filtered, oversampled data).
pub const TOLERANCE_M2: f64 = 4e-4;

/// A channel whose fit leaves more than this share of its spread unexplained (residual RMS
/// over the measurement's standard deviation) is a poor fit: a right model on a simulated or
/// lab log leaves 1 to 2 %, the lab arm's log fitted with the column's twist flipped 180 %.
pub const POOR_FIT: f64 = 0.05;

/// The answer of [`check`].
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalCheck {
    /// A full parameter vector with the identified base parameters whose links are all
    /// physical (pseudo-inertia positive semi-definite), when one was found.
    pub witness: Option<Vec<f64>>,
    /// At the best choice found: the smallest eigenvalue of each link's pseudo-inertia,
    /// divided by the link's a-priori mass (m²; negative: not physical).
    pub margins: Vec<f64>,
    /// The first base parameter that is a sum of link masses only, and its value (kg): a
    /// negative one is the plainest sign of a sensor read with the wrong sign.
    pub mass_sum: Option<(String, f64)>,
    /// The channel the fit explains worst and its `rms / spread`.
    pub worst_fit: Option<(String, f64)>,
}

impl PhysicalCheck {
    /// True when a physical arm has these base parameters.
    pub fn is_physical(&self) -> bool {
        self.witness.is_some()
    }

    /// Why not, with the likely causes, for a person; `None` when physical.
    pub fn explanation(&self) -> Option<String> {
        if self.is_physical() {
            return None;
        }
        let links: Vec<String> = self
            .margins
            .iter()
            .enumerate()
            .filter(|(_, m)| **m < -TOLERANCE_M2)
            .map(|(l, m)| {
                format!("link {} (best smallest pseudo-inertia eigenvalue {m:.3e} m²·kg/kg)", l + 1)
            })
            .collect();
        let mut s = format!(
            "no physical arm has the identified base parameters: whatever the unknowns the data cannot see, {} cannot have positive mass and inertia",
            links.join(", ")
        );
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

/// Whether some physical arm has `result`'s base parameters (the module docs say how).
pub fn check(result: &IdentificationResult) -> PhysicalCheck {
    let problem = Problem::new(result);
    let mut z = problem.start.clone();
    let mut f = problem.penalty(&z);
    let mut step = 1.0;
    // Convex and piecewise smooth: a few hundred descent steps with backtracking settle it.
    for _ in 0..3000 {
        if f == 0.0 {
            break;
        }
        let g = problem.gradient(&z);
        let norm2: f64 = g.iter().map(|v| v * v).sum();
        if norm2 == 0.0 || !norm2.is_finite() {
            break;
        }
        let mut improved = false;
        while step > 1e-14 {
            let trial = problem.project(z.iter().zip(&g).map(|(z, g)| z - step * g).collect());
            let ft = problem.penalty(&trial);
            if ft < f - 1e-4 * step * norm2 {
                (z, f, improved) = (trial, ft, true);
                step *= 2.0;
                break;
            }
            step *= 0.5;
        }
        if !improved {
            break;
        }
    }
    let theta = problem.theta(&z);
    let margins = problem.margins(&theta);
    let witness = margins.iter().all(|m| *m >= -TOLERANCE_M2).then_some(theta);
    let worst_fit = result
        .fit
        .channels
        .iter()
        .filter(|c| c.ratio.is_finite())
        .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
        .map(|c| (c.name.clone(), c.ratio));
    PhysicalCheck { witness, margins, mass_sum: mass_sum(result), worst_fit }
}

/// A base parameter: its estimate, its leading column, its other (column, coefficient).
struct Base {
    value: f64,
    lead: usize,
    terms: Vec<(usize, f64)>,
}

/// The base parameters as functions of the free unknowns.
struct Problem {
    /// The equivalent full vector the result holds (its free entries are the start).
    theta0: Vec<f64>,
    /// Columns free to choose (link parameters only: friction and offsets have no
    /// physical bound here).
    free: Vec<usize>,
    /// Per base parameter: what it is made of.
    bases: Vec<Base>,
    /// How far each base parameter may move from its estimate: `SIGMAS` standard deviations.
    slack: Vec<f64>,
    /// Links and their a-priori masses (the penalty's units).
    scale: Vec<f64>,
    start: Vec<f64>,
}

impl Problem {
    fn new(r: &IdentificationResult) -> Self {
        let links = r.dof;
        let col = |name: &str| r.parameter_names.iter().position(|n| n == name);
        let mut leading = vec![false; r.parameters.len()];
        let mut bases = Vec::new();
        for b in &r.base_parameters {
            let mut terms = b.terms.iter().filter_map(|(n, c)| col(n).map(|k| (k, *c)));
            let Some((lead, _)) = terms.next() else { continue };
            leading[lead] = true;
            bases.push(Base { value: b.value, lead, terms: terms.collect() });
        }
        let free: Vec<usize> = (0..links * PARAMS_PER_LINK).filter(|&k| !leading[k]).collect();
        let scale = (0..links).map(|l| r.prior[l * PARAMS_PER_LINK].abs().max(1e-3)).collect();
        let slack: Vec<f64> = r.base_parameters.iter().map(|b| SIGMAS * b.std.abs()).collect();
        // The free unknowns, then the base parameters' moves (from zero).
        let start = free.iter().map(|&k| r.parameters[k]).chain(slack.iter().map(|_| 0.0)).collect();
        Self { theta0: r.parameters.clone(), free, bases, slack, scale, start }
    }

    fn theta(&self, z: &[f64]) -> Vec<f64> {
        let mut theta = self.theta0.clone();
        let (free, moves) = z.split_at(self.free.len());
        for (&k, v) in self.free.iter().zip(free) {
            theta[k] = *v;
        }
        for (b, d) in self.bases.iter().zip(moves) {
            theta[b.lead] = b.value + d - b.terms.iter().map(|(k, c)| c * theta[*k]).sum::<f64>();
        }
        theta
    }

    /// `z` with the base parameters' moves kept within their slack (the projection of
    /// projected gradient descent onto the box).
    fn project(&self, mut z: Vec<f64>) -> Vec<f64> {
        let n = self.free.len();
        for (d, s) in z[n..].iter_mut().zip(&self.slack) {
            *d = d.clamp(-s, *s);
        }
        z
    }

    fn margins(&self, theta: &[f64]) -> Vec<f64> {
        self.scale
            .iter()
            .enumerate()
            .map(|(l, s)| {
                let p = &theta[l * PARAMS_PER_LINK..(l + 1) * PARAMS_PER_LINK];
                smallest_eigenvalue(&pseudo_inertia(p)) / s
            })
            .collect()
    }

    fn penalty(&self, z: &[f64]) -> f64 {
        self.margins(&self.theta(z)).iter().map(|m| if *m < -TOLERANCE_M2 { m * m } else { 0.0 }).sum()
    }

    /// Central differences (the penalty costs a few 4x4 eigenvalues).
    fn gradient(&self, z: &[f64]) -> Vec<f64> {
        let mut w = z.to_vec();
        (0..z.len())
            .map(|i| {
                let h = 1e-7 * z[i].abs().max(1e-3);
                w[i] = z[i] + h;
                let up = self.penalty(&w);
                w[i] = z[i] - h;
                let down = self.penalty(&w);
                w[i] = z[i];
                (up - down) / (2.0 * h)
            })
            .collect()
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
}
