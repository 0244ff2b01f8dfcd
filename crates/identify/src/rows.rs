//! Rows of the full regressor for one sample: what each measured channel is, linearly in
//! the unknowns of a [`Layout`].
//!
//! Wrench rows model the raw sensor reading, the load **on** the sensor in the sensor frame
//! (= the base frame of the model): `w = -Y_b(q, qd, qdd) phi + offset` (thesis eq. 2.17;
//! the base pushes on the arm with `Y_b phi`, the arm on the sensor with its opposite).
//! Torque rows model the motor torques: `tau = Y phi + fv qd + fc sign(qd) + Ia qdd`
//! (eq. 2.22-2.25 with the rotor inertia), the sign that of each joint's friction model
//! ([`kraken_dynamics::Friction::coulomb_sign`]: smoothed in the fit's velocity band).

use kraken_dynamics::{
    BaseMotion, Chain, HostChain, JointVector, PARAMS_PER_LINK, PARAMS_PER_LINK_WITH_FRICTION,
};

use crate::layout::{Channels, Layout, MOTOR_PARAMS_PER_JOINT};

/// Evaluates regressor rows of one arm, sized for its joint count (no padding work).
pub trait RowModel: Send + Sync {
    /// Joints.
    fn dof(&self) -> usize;
    /// Write the rows of `channels` at one state into `out` (row-major, one row of
    /// `layout.len()` per channel, wrench rows first). `q`, `qd`, `qdd` have `dof` entries.
    ///
    /// # Panics
    /// If `out` is shorter than `channels.count(dof) * layout.len()` or a state slice is
    /// shorter than `dof`.
    fn rows(&self, layout: &Layout, channels: Channels, q: &[f64], qd: &[f64], qdd: &[f64], out: &mut [f64]);
    /// The base wrench's six rows at one state, only the columns `columns` of `layout`
    /// (the base parameters' leading columns, [`crate::structure::BaseStructure::select`]):
    /// row `c` of `columns.len()` values at `out[c * columns.len()..]`, what [`RowModel::rows`]
    /// and the selection give, without the full rows in between.
    ///
    /// # Panics
    /// As [`RowModel::rows`]; if `layout` has motor columns (no wrench row has them) or a
    /// column is past `layout`.
    fn wrench_base_rows(
        &self,
        layout: &Layout,
        columns: &Picked,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        out: &mut [f64],
    );
}

/// Columns to pick out of the full rows, in the caller's order (a base structure's
/// leading columns come in pivot order), prepared once so that the rows of every sample are
/// written in column order ([`RowModel::wrench_base_rows`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Picked {
    /// `(column, position in the caller's order)`, sorted by column.
    by_column: Vec<(usize, usize)>,
}

impl Picked {
    /// Pick `columns` (each at most once), in this order.
    pub fn new(columns: &[usize]) -> Self {
        let mut by_column: Vec<(usize, usize)> = columns.iter().copied().zip(0..).collect();
        by_column.sort_unstable();
        Self { by_column }
    }

    /// Columns picked.
    pub fn len(&self) -> usize {
        self.by_column.len()
    }

    /// No column picked.
    pub fn is_empty(&self) -> bool {
        self.by_column.is_empty()
    }
}

struct Sized<const N: usize> {
    chain: Chain<N>,
    base: BaseMotion,
}

fn vector<const N: usize>(v: &[f64]) -> JointVector<N> {
    JointVector::<N>::from_fn(|i, _| v[i])
}

macro_rules! sized_rows {
    ($($n:literal => $p:literal, $r:literal, $q:literal);* $(;)?) => {$(
        impl RowModel for Sized<$n> {
            fn dof(&self) -> usize {
                $n
            }

            fn rows(&self, layout: &Layout, channels: Channels, q: &[f64], qd: &[f64], qdd: &[f64], out: &mut [f64]) {
                let cols = layout.len();
                let rows = channels.count($n);
                out[..rows * cols].fill(0.0);
                let (q, qd, qdd) = (vector::<$n>(q), vector::<$n>(qd), vector::<$n>(qdd));
                let mut row = 0;
                if channels.torques {
                    // One pass gives both: rows [W_b; tau], columns per link [phi_i, fv_i, fc_i].
                    let y = self.chain.combined_regressor::<$r, $q>(&q, &qd, &qdd, &self.base);
                    let links = |r: usize, out: &mut [f64], sign: f64| {
                        for i in 0..$n {
                            for k in 0..PARAMS_PER_LINK {
                                out[PARAMS_PER_LINK * i + k] = sign * y[(r, PARAMS_PER_LINK_WITH_FRICTION * i + k)];
                            }
                        }
                    };
                    if channels.wrench {
                        for c in 0..6 {
                            let o = &mut out[row * cols..(row + 1) * cols];
                            links(c, o, -1.0);
                            if layout.offset {
                                o[layout.offset_start() + c] = 1.0;
                            }
                            row += 1;
                        }
                    }
                    for j in 0..$n {
                        let o = &mut out[row * cols..(row + 1) * cols];
                        links(6 + j, o, 1.0);
                        if layout.motor {
                            let m = layout.motor_start() + MOTOR_PARAMS_PER_JOINT * j;
                            o[m] = qd[j];
                            o[m + 1] = self.chain.joints()[j].friction.coulomb_sign(qd[j]);
                            o[m + 2] = qdd[j];
                        }
                        row += 1;
                    }
                } else if channels.wrench {
                    let y = self.chain.base_regressor::<$p>(&q, &qd, &qdd, &self.base);
                    for c in 0..6 {
                        let o = &mut out[row * cols..(row + 1) * cols];
                        for k in 0..$p {
                            o[k] = -y[(c, k)];
                        }
                        if layout.offset {
                            o[layout.offset_start() + c] = 1.0;
                        }
                        row += 1;
                    }
                }
            }

            fn wrench_base_rows(
                &self,
                layout: &Layout,
                columns: &Picked,
                q: &[f64],
                qd: &[f64],
                qdd: &[f64],
                out: &mut [f64],
            ) {
                assert!(!layout.motor, "the wrench rows have no motor columns");
                let (q, qd, qdd) = (vector::<$n>(q), vector::<$n>(qd), vector::<$n>(qdd));
                let (p, links) = (columns.len(), PARAMS_PER_LINK * $n);
                // In column order, each link's columns are the next run of them.
                let mut at = 0;
                self.chain.base_regressor_each(&q, &qd, &qdd, &self.base, |i, b| {
                    let end = (PARAMS_PER_LINK * (i + 1)).min(links);
                    while let Some(&(k, j)) = columns.by_column.get(at).filter(|(k, _)| *k < end) {
                        for c in 0..6 {
                            out[c * p + j] = -b[(c, k - PARAMS_PER_LINK * i)];
                        }
                        at += 1;
                    }
                });
                // Past the links' columns: the sensor offsets, one per channel.
                for &(k, j) in &columns.by_column[at..] {
                    let start = layout.offset_start();
                    assert!(layout.offset && k >= start && k < layout.len(), "column {k} is neither a link's nor an offset");
                    for c in 0..6 {
                        out[c * p + j] = f64::from(u8::from(k - start == c));
                    }
                }
            }
        }
    )*};
}

sized_rows! {
    1 => 10, 7, 12; 2 => 20, 8, 24; 3 => 30, 9, 36; 4 => 40, 10, 48; 5 => 50, 11, 60; 6 => 60, 12, 72;
    7 => 70, 13, 84; 8 => 80, 14, 96; 9 => 90, 15, 108; 10 => 100, 16, 120; 11 => 110, 17, 132;
    12 => 120, 18, 144;
}

/// The row model of `chain` under `base` motion (gravity; for a fixed base in the lab,
/// [`BaseMotion::EARTH`]).
///
/// # Panics
/// Never for a [`HostChain`] (its dof is at most 12); a zero-joint chain has no rows.
pub fn row_model(chain: &HostChain, base: BaseMotion) -> Box<dyn RowModel> {
    kraken_dynamics::dispatch_dof!(chain.dof(),
        N => Box::new(Sized::<N> { chain: chain.resized::<N>().expect("dof fits"), base }),
        _d => Box::new(Sized::<1> { chain: Chain::<1>::new(), base })
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_dynamics::models;

    /// Rows times the model's own parameters reproduce the dynamics crate's base wrench
    /// (negated: load on the sensor) and RNEA torques plus friction, computed independently.
    #[test]
    fn rows_times_prior_reproduce_the_model() {
        let chain = models::builtin("kraken_7dof").unwrap();
        let layout = Layout { dof: 7, motor: true, offset: true };
        let channels = Channels { wrench: true, torques: true };
        let model = row_model(&chain, BaseMotion::EARTH);
        let mut theta = layout.prior(&chain);
        for (k, v) in theta[layout.offset_start()..].iter_mut().enumerate() {
            *v = 0.1 * (k as f64 + 1.0);
        }
        let (q, qd, qdd) = (
            [0.3, -0.5, 0.7, 1.1, -0.2, 0.4, 0.9],
            [0.5, -0.3, 0.2, 0.8, -1.0, 0.1, 0.4],
            [1.0, 2.0, -1.5, 0.3, 0.7, -0.9, 0.2],
        );
        let mut out = vec![0.0; 13 * layout.len()];
        model.rows(&layout, channels, &q, &qd, &qdd, &mut out);
        let pred: Vec<f64> =
            out.chunks(layout.len()).map(|r| r.iter().zip(&theta).map(|(a, b)| a * b).sum()).collect();
        let (qv, qdv, qddv) = (
            JointVector::<12>::from_fn(|i, _| q.get(i).copied().unwrap_or(0.0)),
            JointVector::<12>::from_fn(|i, _| qd.get(i).copied().unwrap_or(0.0)),
            JointVector::<12>::from_fn(|i, _| qdd.get(i).copied().unwrap_or(0.0)),
        );
        let w = chain.base_wrench(&qv, &qdv, &qddv, &BaseMotion::EARTH);
        let tau = chain.rnea(&qv, &qdv, &qddv, &BaseMotion::EARTH) + chain.friction_torques(&qdv);
        for c in 0..6 {
            let expect = -w[c] + 0.1 * (c as f64 + 1.0);
            assert!((pred[c] - expect).abs() < 1e-9, "channel {c}: {} vs {expect}", pred[c]);
        }
        for j in 0..7 {
            assert!((pred[6 + j] - tau[j]).abs() < 1e-9, "joint {j}: {} vs {}", pred[6 + j], tau[j]);
        }
        // Wrench-only rows equal the wrench part of the combined rows.
        let mut only = vec![0.0; 6 * layout.len()];
        model.rows(&layout, Channels { wrench: true, torques: false }, &q, &qd, &qdd, &mut only);
        for (a, b) in only.iter().zip(&out[..6 * layout.len()]) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    /// The wrench rows of some columns are those columns of the full rows, bit for bit.
    #[test]
    fn wrench_base_rows_are_the_selected_full_rows() {
        let chain = models::builtin("kraken_7dof").unwrap();
        let layout = Layout { dof: 7, motor: false, offset: true };
        let model = row_model(&chain, BaseMotion::EARTH);
        // Not in column order, as a base structure's pivots are not: offsets, then links.
        let mut columns: Vec<usize> = (0..layout.len()).filter(|k| k % 3 != 1).collect();
        columns.rotate_right(4);
        columns.swap(7, 20);
        let (q, qd, qdd) =
            ([0.3, -0.5, 0.7, 1.1, -0.2, 0.4, 0.9], [0.5, -0.3, 0.2, 0.8, -1.0, 0.1, 0.4], [1.0; 7]);
        let mut full = vec![0.0; 6 * layout.len()];
        model.rows(&layout, Channels { wrench: true, torques: false }, &q, &qd, &qdd, &mut full);
        let mut some = vec![f64::NAN; 6 * columns.len()];
        model.wrench_base_rows(&layout, &Picked::new(&columns), &q, &qd, &qdd, &mut some);
        for c in 0..6 {
            for (i, &k) in columns.iter().enumerate() {
                assert_eq!(
                    some[c * columns.len() + i].to_bits(),
                    full[c * layout.len() + k].to_bits(),
                    "row {c} col {k}"
                );
            }
        }
    }
}
