//! Which combinations of the unknowns the data can determine: the base parameters, by QR with
//! column pivoting of the regressor at random states and regrouping (thesis eq. 2.32-2.37).
//!
//! The dependencies between regressor columns are structural (they hold at every state), so
//! they are found once per model from noise-free rows at random states, not from the noisy
//! data. With the column permutation `P` of `Y P = Q [R1 R2]` and numerical rank `r` (eq.
//! 2.33: `|R_ii| > gamma = max(m, n) eps max|R_ii|`), the dependent columns are `Y2 = Y1 K`,
//! `K = R1^-1 R2` (eq. 2.34-2.36), so `Y theta = Y1 beta` with the base parameters
//! `beta = theta_1 + K theta_2` (eq. 2.37).

use faer::Mat;
use faer::Par;
use serde::{Deserialize, Serialize};

use crate::IdentifyError;
use crate::accumulate::ChannelColumns;
use crate::layout::{Channels, Layout};
use crate::rows::RowModel;

/// Coefficients below this (after undoing the column scaling, relative to the largest of its
/// base parameter) are round-off, not structure.
const COEFFICIENT_TOLERANCE: f64 = 1e-9;

/// How much larger than the other (unit-norm) columns the offset columns are made for the
/// pivoting.
const OFFSET_PIVOT_WEIGHT: f64 = 10.0;

/// How much larger each column is made than the next one for the pivoting (relative), so
/// that columns the data cannot tell apart (equal up to sign: a ± pair such as
/// `mcz_3 - mcy_4`) have the earlier one lead whatever the round-off of the rows. Far above
/// round-off (1e-16), far below anything the rank or the coefficients notice.
const TIE_BREAK: f64 = 1e-10;

/// The base parameters of a model for a choice of channels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseStructure {
    /// Unknowns.
    pub layout: Layout,
    /// Channels measured.
    pub channels: Channels,
    /// Column of the full parameter vector each base parameter is led by (its `theta_1`
    /// entry), in pivot order.
    pub independent: Vec<usize>,
    /// Columns that only enter through the base parameters (`theta_2`).
    pub dependent: Vec<usize>,
    /// `K`: `beta_k = theta[independent[k]] + sum_j k[k][j] theta[dependent[j]]`.
    pub k: Vec<Vec<f64>>,
}

/// Uniform random numbers from a seed (xorshift64*; reproducible, no dependency). Not the
/// test kit's SplitMix64: the excitation design draws from it, so `host-cli excite --seed S`
/// designs the same trajectory in every version.
pub(crate) struct Rng(u64);

impl Rng {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    /// In `[0, 1)`.
    pub(crate) fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// In `[lo, hi)`.
    pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// A random state: positions within `limits` (and +-pi), rates up to 2 rad/s,
/// accelerations up to 10 rad/s².
fn random_state(rng: &mut Rng, dof: usize, limits: &[(f64, f64)]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut q = vec![0.0; dof];
    let mut qd = vec![0.0; dof];
    let mut qdd = vec![0.0; dof];
    for j in 0..dof {
        let (lo, hi) = limits.get(j).copied().unwrap_or((-3.0, 3.0));
        let (lo, hi) = (lo.max(-std::f64::consts::PI), hi.min(std::f64::consts::PI));
        q[j] = rng.range(lo, hi);
        qd[j] = rng.range(-2.0, 2.0);
        qdd[j] = rng.range(-10.0, 10.0);
    }
    (q, qd, qdd)
}

impl BaseStructure {
    /// Find the base parameters of `model` from rows at `samples` random states (positions
    /// within `limits`, rates up to 2 rad/s, accelerations up to 10 rad/s²).
    ///
    /// # Errors
    /// [`IdentifyError::NothingToIdentify`] if no column is seen by the channels.
    pub fn analyse(
        model: &dyn RowModel,
        layout: Layout,
        channels: Channels,
        limits: &[(f64, f64)],
        seed: u64,
    ) -> Result<Self, IdentifyError> {
        let (dof, cols) = (model.dof(), layout.len());
        let per = channels.count(dof);
        let samples = (3 * cols / per.max(1)).max(40);
        let mut rng = Rng::new(seed);
        let mut y = Mat::<f64>::zeros(samples * per, cols);
        let mut buf = vec![0.0; per * cols];
        for s in 0..samples {
            let (q, qd, qdd) = random_state(&mut rng, dof, limits);
            model.rows(&layout, channels, &q, &qd, &qdd, &mut buf);
            for r in 0..per {
                for c in 0..cols {
                    y[(s * per + r, c)] = buf[r * cols + c];
                }
            }
        }
        Self::from_rows(y.as_ref(), layout, channels)
    }

    /// Which base parameters each channel's rows hold (the others are exactly zero at every
    /// state: structure, like a force channel's inertia columns), from rows at `samples`
    /// random states drawn as [`BaseStructure::analyse`] draws them.
    pub fn channel_columns(&self, model: &dyn RowModel, limits: &[(f64, f64)], seed: u64) -> ChannelColumns {
        let (dof, cols) = (model.dof(), self.layout.len());
        let per = self.channels.count(dof);
        let mut seen = vec![vec![false; self.rank()]; per];
        let mut rng = Rng::new(seed);
        let mut buf = vec![0.0; per * cols];
        for _ in 0..(3 * cols / per.max(1)).max(40) {
            let (q, qd, qdd) = random_state(&mut rng, dof, limits);
            model.rows(&self.layout, self.channels, &q, &qd, &qdd, &mut buf);
            for (c, row) in buf.chunks_exact(cols).enumerate() {
                for (k, &col) in self.independent.iter().enumerate() {
                    seen[c][k] |= row[col] != 0.0;
                }
            }
        }
        let columns = seen.iter().map(|s| (0..s.len()).filter(|&k| s[k]).collect()).collect();
        ChannelColumns::new(self.rank(), columns)
    }

    /// The structure of an explicit stacked regressor (rows = samples x channels).
    ///
    /// # Errors
    /// As [`BaseStructure::analyse`].
    pub fn from_rows(
        y: faer::MatRef<'_, f64>,
        layout: Layout,
        channels: Channels,
    ) -> Result<Self, IdentifyError> {
        let cols = y.ncols();
        // Scale every column to unit norm so the pivoting and the rank test do not depend on
        // the units of the parameters; columns that are zero at every state are left out.
        let mut norms: Vec<f64> = (0..cols).map(|c| y.col(c).norm_l2()).collect();
        // Offsets first: where the data cannot tell an offset from a mass, the offset leads
        // the base parameter, so a full vector rebuilt from the estimates keeps the mass's
        // a-priori value (and the joint torques the controller computes from it) and the
        // offset takes the difference. Pivoting takes the largest column first.
        if layout.offset {
            for n in &mut norms[layout.offset_start()..] {
                *n /= OFFSET_PIVOT_WEIGHT;
            }
        }
        // Ties to the earlier column (the weights are undone with the scaling below).
        for (c, n) in norms.iter_mut().enumerate() {
            *n /= 1.0 + (cols - c) as f64 * TIE_BREAK;
        }
        let largest = norms.iter().copied().fold(0.0, f64::max);
        let seen: Vec<usize> = (0..cols).filter(|&c| norms[c] > 1e-12 * largest.max(1e-300)).collect();
        if seen.is_empty() {
            return Err(IdentifyError::NothingToIdentify);
        }
        let ys = Mat::<f64>::from_fn(y.nrows(), seen.len(), |i, j| y[(i, seen[j])] / norms[seen[j]]);
        let qr = ys.col_piv_qr();
        let r = qr.R();
        let perm: Vec<usize> = qr.P().arrays().0.to_vec();
        let diag: Vec<f64> = (0..r.nrows().min(r.ncols())).map(|i| r[(i, i)].abs()).collect();
        let max_diag = diag.iter().copied().fold(0.0, f64::max);
        let gamma = (y.nrows().max(cols) as f64) * f64::EPSILON * max_diag;
        let rank = diag.iter().take_while(|&&d| d > gamma).count();

        let n_dep = seen.len() - rank;
        // K_s = R1^-1 R2 in scaled columns.
        let r1 = r.get(0..rank, 0..rank);
        let mut ks = Mat::<f64>::from_fn(rank, n_dep, |i, j| r[(i, rank + j)]);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(r1, ks.as_mut(), Par::Seq);

        let independent: Vec<usize> = (0..rank).map(|k| seen[perm[k]]).collect();
        let mut dependent: Vec<usize> = (0..n_dep).map(|j| seen[perm[rank + j]]).collect();
        let mut k: Vec<Vec<f64>> = (0..rank)
            .map(|i| {
                (0..n_dep)
                    .map(|j| {
                        let v = ks[(i, j)];
                        if v.abs() < COEFFICIENT_TOLERANCE {
                            0.0
                        } else {
                            v * norms[dependent[j]] / norms[independent[i]]
                        }
                    })
                    .collect()
            })
            .collect();
        // Columns no channel sees are dependent with zero coefficients: they do not enter.
        for c in 0..cols {
            if !seen.contains(&c) {
                dependent.push(c);
                for row in &mut k {
                    row.push(0.0);
                }
            }
        }
        Ok(Self { layout, channels, independent, dependent, k })
    }

    /// Number of base parameters.
    pub fn rank(&self) -> usize {
        self.independent.len()
    }

    /// The base parameters of a full parameter vector: `beta = theta_1 + K theta_2`.
    pub fn base_values(&self, theta: &[f64]) -> Vec<f64> {
        (0..self.rank())
            .map(|i| {
                theta[self.independent[i]]
                    + self.k[i].iter().zip(&self.dependent).map(|(k, &d)| k * theta[d]).sum::<f64>()
            })
            .collect()
    }

    /// A full parameter vector with base parameters `beta` that agrees with `prior` on every
    /// dependent column: `theta_2 = prior_2`, `theta_1 = beta - K prior_2`. It predicts every
    /// channel exactly as `beta` does.
    pub fn full_from_base(&self, beta: &[f64], prior: &[f64]) -> Vec<f64> {
        let mut theta = prior.to_vec();
        for i in 0..self.rank() {
            let folded: f64 = self.k[i].iter().zip(&self.dependent).map(|(k, &d)| k * prior[d]).sum();
            theta[self.independent[i]] = beta[i] - folded;
        }
        theta
    }

    /// Copy the base columns of a full row: `Y1` of eq. 2.37.
    pub fn select(&self, full_row: &[f64], out: &mut [f64]) {
        for (o, &c) in out.iter_mut().zip(&self.independent) {
            *o = full_row[c];
        }
    }

    /// Base parameter `i` written as its combination of the unknowns, e.g.
    /// `Izz_1 + 0.0625 m_2 + Iyy_2`.
    pub fn definition(&self, i: usize) -> String {
        let names = self.layout.names();
        let mut s = names[self.independent[i]].clone();
        for (d, k) in self.terms(i).into_iter().skip(1) {
            let (sign, mag) = if k < 0.0 { ('-', -k) } else { ('+', k) };
            if (mag - 1.0).abs() < 1e-9 {
                s.push_str(&format!(" {sign} {}", names[d]));
            } else {
                s.push_str(&format!(" {sign} {} {}", fmt_coefficient(mag), names[d]));
            }
        }
        s
    }

    /// The terms (column, coefficient) of base parameter `i`, the leading column first, the
    /// others in column order.
    pub fn terms(&self, i: usize) -> Vec<(usize, f64)> {
        let mut others: Vec<(usize, f64)> = self.k[i]
            .iter()
            .zip(&self.dependent)
            .filter(|(k, _)| **k != 0.0)
            .map(|(k, &d)| (d, *k))
            .collect();
        others.sort_by_key(|&(d, _)| d);
        let mut out = vec![(self.independent[i], 1.0)];
        out.extend(others);
        out
    }

    /// Columns that no channel can see at all (no base parameter contains them).
    pub fn unidentifiable(&self) -> Vec<usize> {
        (0..self.dependent.len())
            .filter(|&j| self.k.iter().all(|row| row[j] == 0.0))
            .map(|j| self.dependent[j])
            .collect()
    }

    /// The base parameter that contains column `col`, if any.
    pub fn base_of(&self, col: usize) -> Option<usize> {
        if let Some(i) = self.independent.iter().position(|&c| c == col) {
            return Some(i);
        }
        let j = self.dependent.iter().position(|&c| c == col)?;
        self.k.iter().position(|row| row[j] != 0.0)
    }

    /// The other columns column `col` shares base parameters with: what the data cannot tell
    /// it from (e.g. the Fz sensor offset and the first link's mass).
    pub fn confounded_with(&self, col: usize) -> Vec<usize> {
        let mut out = Vec::new();
        for i in 0..self.rank() {
            let terms = self.terms(i);
            if terms.iter().any(|(c, _)| *c == col) {
                for (c, _) in terms {
                    if c != col && !out.contains(&c) {
                        out.push(c);
                    }
                }
            }
        }
        out
    }
}

fn fmt_coefficient(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rows::row_model;
    use kraken_dynamics::{BaseMotion, models};

    fn limits(chain: &kraken_dynamics::HostChain) -> Vec<(f64, f64)> {
        chain.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect()
    }

    /// `Y theta == Y1 beta` for random theta at fresh random states: the regrouping is exact.
    #[test]
    fn base_parameters_predict_what_the_full_vector_predicts() {
        for name in ["lab_2dof", "kraken_7dof"] {
            let chain = models::builtin(name).unwrap();
            let model = row_model(&chain, BaseMotion::EARTH);
            for channels in
                [Channels { wrench: true, torques: false }, Channels { wrench: true, torques: true }]
            {
                let layout = Layout { dof: chain.dof(), motor: channels.torques, offset: true };
                let s = BaseStructure::analyse(&*model, layout, channels, &limits(&chain), 7).unwrap();
                let mut rng = Rng::new(99);
                let theta: Vec<f64> = (0..layout.len()).map(|_| rng.range(-1.0, 1.0)).collect();
                let beta = s.base_values(&theta);
                let per = channels.count(chain.dof());
                let mut rows = vec![0.0; per * layout.len()];
                let mut sel = vec![0.0; s.rank()];
                for _ in 0..20 {
                    let st: Vec<f64> = (0..3 * chain.dof()).map(|_| rng.range(-1.5, 1.5)).collect();
                    let (q, rest) = st.split_at(chain.dof());
                    let (qd, qdd) = rest.split_at(chain.dof());
                    model.rows(&layout, channels, q, qd, qdd, &mut rows);
                    for r in rows.chunks(layout.len()) {
                        let full: f64 = r.iter().zip(&theta).map(|(a, b)| a * b).sum();
                        s.select(r, &mut sel);
                        let base: f64 = sel.iter().zip(&beta).map(|(a, b)| a * b).sum();
                        assert!((full - base).abs() < 1e-8 * (1.0 + full.abs()), "{name}: {full} vs {base}");
                    }
                }
                // And a full vector rebuilt from beta and any prior predicts the same.
                let prior: Vec<f64> = (0..layout.len()).map(|_| rng.range(-1.0, 1.0)).collect();
                let rebuilt = s.full_from_base(&beta, &prior);
                let again = s.base_values(&rebuilt);
                for (a, b) in again.iter().zip(&beta) {
                    assert!((a - b).abs() < 1e-9);
                }
            }
        }
    }

    /// Round-off does not choose the base parameters: rows perturbed by a few ulps (as
    /// another build of the regressor gives them) have the same leading columns and the same
    /// definitions, a column the data cannot tell from another (`mcz_3` and `mcy_4` of the
    /// 7-joint arm, equal up to sign) led by the earlier one, and the other terms written in
    /// column order.
    #[test]
    fn ties_go_to_the_earlier_column_whatever_the_round_off() {
        let chain = models::builtin("kraken_7dof").unwrap();
        let model = row_model(&chain, BaseMotion::EARTH);
        let channels = Channels { wrench: true, torques: false };
        let layout = Layout { dof: 7, motor: false, offset: true };
        let mut rng = Rng::new(11);
        let samples = 40;
        let mut y = Mat::<f64>::zeros(6 * samples, layout.len());
        let mut buf = vec![0.0; 6 * layout.len()];
        for s in 0..samples {
            let (q, qd, qdd) = random_state(&mut rng, 7, &limits(&chain));
            model.rows(&layout, channels, &q, &qd, &qdd, &mut buf);
            for (k, v) in buf.iter().enumerate() {
                y[(6 * s + k / layout.len(), k % layout.len())] = *v;
            }
        }
        let reference = BaseStructure::from_rows(y.as_ref(), layout, channels).unwrap();
        let names = layout.names();
        let lead = |s: &BaseStructure, col: &str| s.base_of(names.iter().position(|n| n == col).unwrap());
        let pair = lead(&reference, "mcz_3").expect("identifiable");
        assert_eq!(reference.definition(pair), "mcz_3 - mcy_4");
        for seed in 0..8 {
            let mut noise = Rng::new(100 + seed);
            let perturbed = Mat::<f64>::from_fn(y.nrows(), y.ncols(), |i, j| {
                y[(i, j)] * (1.0 + 4.0 * f64::EPSILON * noise.range(-1.0, 1.0))
            });
            let s = BaseStructure::from_rows(perturbed.as_ref(), layout, channels).unwrap();
            assert_eq!(s.independent, reference.independent, "seed {seed}");
            for i in 0..s.rank() {
                assert_eq!(s.definition(i), reference.definition(i), "seed {seed}, base parameter {i}");
            }
        }
    }

    /// A force channel of the base wrench sees at most the base parameters led by a mass or
    /// a first moment (`m, mcx, mcy, mcz`: 4 of every 10 per link) and its own offset, a
    /// moment channel at most every base parameter but the other offsets; and each channel's
    /// rows are zero outside its columns at fresh random states too.
    #[test]
    fn force_channels_hold_no_inertia() {
        let chain = models::builtin("kraken_7dof").unwrap();
        let model = row_model(&chain, BaseMotion::EARTH);
        let channels = Channels { wrench: true, torques: false };
        let layout = Layout { dof: 7, motor: false, offset: true };
        let s = BaseStructure::analyse(&*model, layout, channels, &limits(&chain), 1).unwrap();
        let cols = s.channel_columns(&*model, &limits(&chain), 2);
        let offset = layout.offset_start();
        for c in 0..6 {
            let expected: Vec<usize> = (0..s.rank())
                .filter(|&k| match s.independent[k].checked_sub(offset) {
                    Some(o) => o == c,
                    None => c >= 3 || s.independent[k] % kraken_dynamics::PARAMS_PER_LINK < 4,
                })
                .collect();
            // At most those: a first moment can miss a channel too (link 1's horizontal one
            // never reaches Fz).
            assert!(cols.of(c).iter().all(|k| expected.contains(k)), "channel {c}: {:?}", cols.of(c));
            assert!(cols.of(c).len() + 2 >= expected.len(), "channel {c}: {:?}", cols.of(c));
        }
        assert!(cols.of(0).len() * 2 < s.rank(), "{} of {}", cols.of(0).len(), s.rank());
        let mut rng = Rng::new(5);
        let mut rows = vec![0.0; 6 * layout.len()];
        let mut sel = vec![0.0; s.rank()];
        for _ in 0..50 {
            let (q, qd, qdd) = random_state(&mut rng, 7, &limits(&chain));
            model.rows(&layout, channels, &q, &qd, &qdd, &mut rows);
            for (c, r) in rows.chunks(layout.len()).enumerate() {
                s.select(r, &mut sel);
                for (k, v) in sel.iter().enumerate() {
                    assert!(cols.of(c).contains(&k) || *v == 0.0, "channel {c} column {k}: {v}");
                }
            }
        }
    }
}

#[cfg(test)]
mod rank_theory {
    use super::*;
    use crate::rows::row_model;
    use kraken_dynamics::{BaseMotion, models};

    /// The lab arm's base sensor sees 13 of its 20 standard parameters (18 of 26 with the
    /// offsets). Link 1 turns about the fixed vertical axis through the sensor origin
    /// (`y_1` in its DH frame): only its angular momentum about that axis, `Ixy_1, Iyy_1,
    /// Iyz_1`, and the horizontal moment of its mass, `mcx_1` (and `mcz_1`, along joint 2's
    /// axis, shared with link 2), reach the sensor: `mcy_1, Ixx_1, Ixz_1, Izz_1` are not
    /// seen (4). Three regroupings pair link 1 with link 2 (`m_1 + m_2`, `mcz_1 + mcz_2`,
    /// `Iyy_1 + Ixx_2`) and link 2's joint being revolute folds three of its parameters into
    /// others (`Izz_2, Ixz_2, mcx_2` take `m_2` and `mcz_2` terms; `Iyy_2 - Ixx_2`):
    /// 20 - 4 - 3 = 13. The Fz offset enters only with the total weight (`m_1 + m_2 -
    /// offset_Fz / g`, written `offset_Fz - g m_1 - g m_2`): 26 - 4 - 4 = 18.
    #[test]
    fn lab_arm_base_parameter_count() {
        let chain = models::builtin("lab_2dof").unwrap();
        let model = row_model(&chain, BaseMotion::EARTH);
        let limits: Vec<(f64, f64)> =
            chain.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect();
        let wrench = Channels { wrench: true, torques: false };
        for (offset, rank) in [(false, 13), (true, 18)] {
            let layout = Layout { dof: 2, motor: false, offset };
            let s = BaseStructure::analyse(&*model, layout, wrench, &limits, 5).unwrap();
            assert_eq!(s.rank(), rank, "offset {offset}");
            let names = layout.names();
            let mut unseen: Vec<&str> = s.unidentifiable().iter().map(|&c| names[c].as_str()).collect();
            unseen.sort_unstable();
            assert_eq!(unseen, ["Ixx_1", "Ixz_1", "Izz_1", "mcy_1"]);
            if offset {
                let fz = layout.offset_start() + 2;
                let with: Vec<&str> = s.confounded_with(fz).iter().map(|&c| names[c].as_str()).collect();
                assert!(with.contains(&"m_1") && with.contains(&"m_2"), "{with:?}");
            }
        }
        // The joint torques alone see fewer (no base reaction): joint 1's torque cannot see
        // link 1's mass at all.
        let torques = Channels { wrench: false, torques: true };
        let s = BaseStructure::analyse(
            &*model,
            Layout { dof: 2, motor: false, offset: false },
            torques,
            &limits,
            5,
        )
        .unwrap();
        assert!(s.rank() < 13, "{}", s.rank());
        assert_eq!(s.base_of(0), None, "m_1 is not in any base parameter of the torques");
    }
}
