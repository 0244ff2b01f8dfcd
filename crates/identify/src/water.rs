//! Buoyancy from a tank test: each link's displaced mass `rho V` and its first moment
//! `rho V c_b`, fitted with the sensor offset on the base wrench of an arm in water, the
//! rest of its model known (`host-cli identify --water`, docs/underwater.md).
//!
//! Why the rest must be known: in the base wrench the buoyancy columns are the gravity half
//! of the rigid body's mass and first-moment columns (`m (a - g)` against `rho V g`), and
//! the isotropic part of the added mass is their inertial half (`m_a a`): from one fit only
//! the weight in water `m - rho V` and the inertia with the water `m + m_a` separate, not
//! `rho V` from `m`. So the arm's rigid parameters come from an identification in air
//! (`host-cli identify` on dry logs, `--parameters`), the added mass and drag from the
//! model (strip theory or a sidecar file; slow excitations keep them small), and this fit
//! takes what remains: `w_meas - w_model(buoyancy off) = -Y_buoyancy psi + offset`.
//!
//! What the data can tell apart: the columns are reduced by one streaming QR per channel
//! ([`crate::accumulate`]) with the offset first, so the buoyancy block is what the
//! offset does not already explain; a pivoted QR of that block (unit-norm columns) gives
//! its numerical rank, and a column below the rank tolerance is not identifiable from
//! these logs: it keeps the model's value and is named. On the lab arm on a fixed base,
//! link 1 turns about the vertical, so its `rho V` (a constant vertical force) and its first
//! moment along the joint axis are the offset's; link 2's `rho V` and its first moment in
//! the plane normal to its (horizontal) axis are identifiable, along the axis they are not.

use std::path::PathBuf;

use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use kraken_dynamics::{BaseMotion, HostChain, JointVector, LinkHydro, MAX_DOF, Vec3, Water};

use crate::IdentifyError;
use crate::accumulate::{Accumulator, Reduced};
use crate::signal::{BlockFilter, ZeroPhaseLowPass};
use crate::source::{BASE_MOTION_LEN, SampleSink, Topics, read_samples};

/// Buoyancy unknowns per link: `[rho V, rho V c_bx, rho V c_by, rho V c_bz]`.
pub const BUOYANCY_PER_LINK: usize = 4;

/// Settings of a buoyancy fit.
#[derive(Clone, Debug, PartialEq)]
pub struct WaterOptions {
    /// Topics to read.
    pub topics: Topics,
    /// Low-pass cut-off of positions and wrench (Hz).
    pub cutoff_hz: f64,
    /// Gravity in the base (sensor) frame (m/s²).
    pub gravity: [f64; 3],
    /// Columns whose share of the largest (unit-norm columns, after the offset) is below
    /// this are not identifiable.
    pub rank_tolerance: f64,
    /// Largest condition number of the identified columns (unit norm) accepted.
    pub max_condition: f64,
    /// How late the sensor's wrench is against the joint states (s): its low-pass stage's
    /// group delay (the simulated JR3 at F2:
    /// `kraken_hal::sim::filter::Jr3Cascade::group_delay_s`, 1.81 ms). Unmodelled, it
    /// biases what the arm's motion excites by about `2 pi f delay` (2 % at 2 ms, 1.5 Hz).
    pub sensor_delay_s: f64,
}

impl Default for WaterOptions {
    fn default() -> Self {
        Self {
            topics: Topics::default(),
            cutoff_hz: 4.0,
            gravity: [0.0, 0.0, -kraken_dynamics::GRAVITY_EARTH],
            rank_tolerance: 1e-3,
            max_condition: 1e5,
            sensor_delay_s: 0.0,
        }
    }
}

/// One buoyancy unknown's answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// `rho_V_<link>` or `rho_V_c<x|y|z>_<link>` (1-based link).
    pub name: String,
    /// The fitted value (kg or kg·m), or the model's where not identifiable.
    pub value: f64,
    /// Its standard deviation from the residual, `None` where not identifiable.
    pub std: Option<f64>,
    /// The model's value before the fit.
    pub prior: f64,
    /// Where identifiable, the combination the data determine (this unknown plus the
    /// unidentifiable ones it is regrouped with, e.g. `rho_V_cx_2 + 0.3 rho_V_2`) and its
    /// value; `None` where not identifiable or for the offset.
    pub combination: Option<(String, f64)>,
}

/// The fit.
#[derive(Clone, Debug, PartialEq)]
pub struct WaterFit {
    /// Per link (`BUOYANCY_PER_LINK` each), then the sensor offset `[Fx..Mz]`.
    pub estimates: Vec<Estimate>,
    /// Numerical rank of the buoyancy block (after the offset).
    pub rank: usize,
    /// Condition number of the identified columns (unit-norm), offset included.
    pub condition: f64,
    /// Samples used.
    pub samples: u64,
    /// RMS of the residual per wrench channel (N, N·m).
    pub residual_rms: [f64; 6],
    /// The water density the volumes are given at (the model's).
    pub density: f64,
    /// Uniform samples read from the logs (before the filter's edges are dropped).
    pub samples_read: u64,
    /// Of those, the samples whose base motion came from the log (`/kraken/cycle`, an arm
    /// on a moving base); the others are on a fixed base under [`WaterOptions::gravity`].
    pub base_motion_samples: u64,
}

impl WaterFit {
    /// The link's identified hydrodynamics: the model's with the fitted volume and centre
    /// of buoyancy. A link whose `rho V` is not identifiable keeps the model's volume (the
    /// printed fit says so), its centre from the fitted first moments over that volume.
    ///
    /// # Errors
    /// [`IdentifyError::NoVolume`], naming the link, where the displaced mass it would use is
    /// not positive: a fitted `rho V <= 0` (no physical link displaces a negative volume), or
    /// a model's volume of zero under first moments the fit did identify. Nothing is kept
    /// in its place: a sidecar file from it would be wrong.
    pub fn link_hydro(&self, chain: &HostChain, link: usize) -> Result<LinkHydro, IdentifyError> {
        let mut h = chain.link_hydro()[link];
        let e = &self.estimates[BUOYANCY_PER_LINK * link..BUOYANCY_PER_LINK * (link + 1)];
        let m = e[0].value;
        let moved = e[1..].iter().any(|x| x.std.is_some());
        let positive = m > 0.0;
        if !positive && (e[0].std.is_some() || moved) {
            return Err(IdentifyError::NoVolume {
                link: chain.links()[link].name.as_str().to_owned(),
                rho_v: m,
                std: e[0].std,
            });
        }
        if positive {
            h.volume = m / self.density;
            h.centre = Vec3::new(e[1].value, e[2].value, e[3].value) / m;
        }
        Ok(h)
    }
}

/// Streams each segment through the zero-phase filter (bounded memory, as the rigid fit's
/// pipeline) and folds each filtered sample's rows into the least squares.
struct Sink<'a> {
    rows: Rows,
    options: &'a WaterOptions,
    acc: Accumulator,
    filter: Option<BlockFilter>,
    row: Vec<f64>,
    /// The base motion of the next sample: the log's ([`SampleSink::base_motion`]), or the
    /// fixed base's when the log has none.
    base: [f64; BASE_MOTION_LEN],
    /// Samples read, and those that had the log's base motion.
    read: u64,
    moving: u64,
    moving_next: bool,
    error: Option<IdentifyError>,
}

/// The base motion of a fixed base under `gravity`, as [`SampleSink::base_motion`] gives it.
fn fixed_base(gravity: [f64; 3]) -> [f64; BASE_MOTION_LEN] {
    core::array::from_fn(|k| if k < 3 { gravity[k] } else { 0.0 })
}

/// One filtered sample to its rows: the model without buoyancy explains part of the
/// reading, the buoyancy columns and the offset the rest.
struct Rows {
    known: HostChain,
    rows: Vec<f64>,
    samples: u64,
}

impl Rows {
    /// `s.other` holds the wrench, then the base motion (filtered like it).
    fn fold(&mut self, s: &crate::signal::Filtered<'_>, acc: &mut Accumulator) {
        let n = self.known.dof();
        let p = 6 + BUOYANCY_PER_LINK * n;
        let v = |x: &[f64]| JointVector::<MAX_DOF>::from_fn(|i, _| x.get(i).copied().unwrap_or(0.0));
        let (q, qd, qdd) = (v(s.q), v(s.qd), v(s.qdd));
        let b = |k: usize| Vec3::new(s.other[6 + 3 * k], s.other[7 + 3 * k], s.other[8 + 3 * k]);
        let base = BaseMotion {
            gravity: b(0),
            angular_velocity: b(1),
            angular_acceleration: b(2),
            linear_acceleration: b(3),
            water_velocity: b(4),
        };
        // The reading the model explains without buoyancy (the load on the sensor is minus
        // the base's wrench).
        let w = self.known.base_wrench(&q, &qd, &qdd, &base);
        let y = self.known.hydro_base_regressor::<H>(&q, &qd, &qdd, &base);
        let mut measured = [0.0; 6];
        self.rows.fill(0.0);
        for c in 0..6 {
            let row = &mut self.rows[c * p..(c + 1) * p];
            row[c] = 1.0;
            for i in 0..n {
                for k in 0..BUOYANCY_PER_LINK {
                    row[6 + BUOYANCY_PER_LINK * i + k] =
                        -y[(c, kraken_dynamics::HYDRO_PARAMS_PER_LINK * i + k)];
                }
            }
            measured[c] = s.other[c] + w[c];
        }
        acc.push(&self.rows, &measured);
        self.samples += 1;
    }
}

impl SampleSink for Sink<'_> {
    fn begin_segment(&mut self, rate_hz: f64) {
        // A fixed base until the log says otherwise.
        self.base = fixed_base(self.options.gravity);
        match ZeroPhaseLowPass::new(self.options.cutoff_hz, rate_hz) {
            Ok(f) => self.filter = Some(BlockFilter::new(f, self.rows.known.dof(), 6 + BASE_MOTION_LEN)),
            Err(e) => {
                self.error.get_or_insert(IdentifyError::Setting(e));
            }
        }
    }

    fn wants_base_motion(&self) -> bool {
        true
    }

    fn sensor_delay_s(&self) -> f64 {
        self.options.sensor_delay_s
    }

    fn base_motion(&mut self, base: &[f64; BASE_MOTION_LEN]) {
        self.base = *base;
        self.moving_next = true;
    }

    fn sample(&mut self, t: f64, q: &[f64], wrench: &[f64; 6], _effort: &[f64]) {
        let Some(filter) = self.filter.as_mut() else { return };
        self.read += 1;
        self.moving += u64::from(std::mem::take(&mut self.moving_next));
        self.row.clear();
        self.row.extend_from_slice(q);
        self.row.extend_from_slice(wrench);
        self.row.extend_from_slice(&self.base);
        let (rows, acc) = (&mut self.rows, &mut self.acc);
        filter.push(t, &self.row, &mut |f| rows.fold(&f, acc));
    }

    fn end_segment(&mut self) {
        if let Some(mut filter) = self.filter.take() {
            let (rows, acc) = (&mut self.rows, &mut self.acc);
            filter.finish(&mut |f| rows.fold(&f, acc));
        }
    }
}

/// Columns of the host chain's water regressor.
const H: usize = kraken_dynamics::HYDRO_PARAMS_PER_LINK * MAX_DOF;

/// Fit each link's buoyancy and the sensor offset from logs of `chain` in water (its rigid
/// parameters, added mass and drag known; see the module docs).
///
/// # Errors
/// The logs unreadable or unusable ([`IdentifyError`]); a chain not in water or without
/// joints, or settings out of range, are [`IdentifyError::Setting`]; too few samples
/// [`IdentifyError::TooShort`].
pub fn identify_water(
    chain: &HostChain,
    logs: &[PathBuf],
    options: &WaterOptions,
) -> Result<WaterFit, IdentifyError> {
    let water = check_settings(chain, logs, options)?;
    let n = chain.dof();
    let p = 6 + BUOYANCY_PER_LINK * n;
    let (reduced, samples, read, moving) = accumulate(chain, logs, options)?;
    let (r, z, _) = reduced.combine(&[1.0; 6]);
    let prior = model_values(chain, p);
    let (identified, rank) = identifiable(&r, p, options.rank_tolerance);
    let (value, a, cols) = solve(&r, &z, &identified, &prior);
    let (residual_rms, sigma2, inv, condition) = statistics(&reduced, &value, samples, &a);
    if condition > options.max_condition {
        return Err(IdentifyError::NotExciting {
            rank,
            expected: BUOYANCY_PER_LINK * n,
            condition,
            poorly_excited: "the buoyancy columns the data see".into(),
        });
    }
    let estimates = estimates(&r, p, &identified, &value, &prior, &cols, sigma2, inv.as_ref());
    Ok(WaterFit {
        estimates,
        rank,
        condition,
        samples,
        residual_rms,
        density: water.density,
        samples_read: read,
        base_motion_samples: moving,
    })
}

/// The model's water, once the settings and inputs are checked.
fn check_settings(
    chain: &HostChain,
    logs: &[PathBuf],
    options: &WaterOptions,
) -> Result<Water, IdentifyError> {
    let Some(water) = chain.water().copied() else {
        return Err(IdentifyError::Setting("the model is not in water: give the water's density".into()));
    };
    if chain.dof() == 0 || logs.is_empty() {
        return Err(IdentifyError::Setting("a model with joints and at least one log are needed".into()));
    }
    let settings_ok = options.cutoff_hz.is_finite()
        && options.cutoff_hz > 0.0
        && options.rank_tolerance > 0.0
        && options.rank_tolerance < 1.0
        && options.max_condition.is_finite()
        && options.max_condition > 1.0
        && options.gravity.iter().all(|v| v.is_finite())
        && (0.0..=0.1).contains(&options.sensor_delay_s);
    if !settings_ok {
        return Err(IdentifyError::Setting(
            "cut-off, rank tolerance, condition limit, gravity or sensor delay (0..=100 ms) out of range"
                .into(),
        ));
    }
    Ok(water)
}

/// Every log's samples folded into the least squares: the reduced system, the samples
/// used, those read and those with the log's base motion.
fn accumulate(
    chain: &HostChain,
    logs: &[PathBuf],
    options: &WaterOptions,
) -> Result<(Reduced, u64, u64, u64), IdentifyError> {
    let n = chain.dof();
    // The model without buoyancy: what the fit's columns add back.
    let mut known = chain.clone();
    for i in 0..n {
        let h = LinkHydro { volume: 0.0, ..chain.link_hydro()[i] };
        known.set_link_hydro(i, h).map_err(|e| IdentifyError::Setting(e.to_string()))?;
    }
    let p = 6 + BUOYANCY_PER_LINK * n;
    let names = crate::joint_names(chain);
    let rows = Rows { known, rows: vec![0.0; 6 * p], samples: 0 };
    let mut sink = Sink {
        rows,
        options,
        acc: Accumulator::new(6, p),
        filter: None,
        row: Vec::new(),
        base: fixed_base(options.gravity),
        read: 0,
        moving: 0,
        moving_next: false,
        error: None,
    };
    for path in logs {
        read_samples(path, &options.topics, &names, Some(false), None, &mut sink)?;
        if let Some(e) = sink.error.take() {
            return Err(e);
        }
    }
    let samples = sink.rows.samples;
    if samples < 10 * p as u64 {
        return Err(IdentifyError::TooShort { samples: samples as usize, unknowns: p, needed: 10 * p });
    }
    Ok((sink.acc.finish(), samples, sink.read, sink.moving))
}

/// The model's values of the unknowns: no offset, each link's buoyancy.
fn model_values(chain: &HostChain, p: usize) -> Vec<f64> {
    let psi = chain.hydro_parameters::<H>();
    (0..p)
        .map(|k| {
            let (link, j) =
                (k.saturating_sub(6) / BUOYANCY_PER_LINK, k.saturating_sub(6) % BUOYANCY_PER_LINK);
            if k < 6 { 0.0 } else { psi[kraken_dynamics::HYDRO_PARAMS_PER_LINK * link + j] }
        })
        .collect()
}

/// Which columns the data identify (the offset's always) and the buoyancy block's rank.
fn identifiable(r: &Mat<f64>, p: usize, rank_tolerance: f64) -> (Vec<bool>, usize) {
    // Which buoyancy columns the data see beyond the offset: a pivoted QR of the block
    // (unit-norm columns).
    let block = Mat::<f64>::from_fn(p - 6, p - 6, |i, j| r[(6 + i, 6 + j)]);
    // Each column at the norm of its data (all of R's column): what is left of it after the
    // offset is then its share not explained by the offset.
    let norms: Vec<f64> =
        (0..p - 6).map(|j| (0..p).map(|i| r[(i, 6 + j)].powi(2)).sum::<f64>().sqrt()).collect();
    // A column the data never move (a first moment along the gravity's line) is zero up to
    // rounding: left out, not scaled up into noise.
    let largest = norms.iter().fold(0.0_f64, |m, v| m.max(*v));
    let floor = 1e-9 * largest;
    let scaled =
        Mat::<f64>::from_fn(
            p - 6,
            p - 6,
            |i, j| if norms[j] > floor { block[(i, j)] / norms[j] } else { 0.0 },
        );
    let qr = scaled.col_piv_qr();
    let (perm, _) = qr.P().arrays();
    let rr = qr.R();
    // A unit column keeps at most norm 1: below the tolerance it is (nearly) the offset's or
    // the other columns'.
    let top = 1.0;
    let mut identified = vec![true; 6];
    identified.resize(p, false);
    let mut rank = 0;
    for k in 0..(p - 6) {
        if rr[(k, k)].abs() > rank_tolerance * top {
            identified[6 + perm[k]] = true;
            rank += 1;
        }
    }
    (identified, rank)
}

/// Least squares on the identified columns, the others at the model's values: every
/// unknown's value, the identified columns of `R` and their indices.
fn solve(r: &Mat<f64>, z: &[f64], identified: &[bool], prior: &[f64]) -> (Vec<f64>, Mat<f64>, Vec<usize>) {
    let p = prior.len();
    let cols: Vec<usize> = (0..p).filter(|&k| identified[k]).collect();
    let fixed: Vec<usize> = (0..p).filter(|&k| !identified[k]).collect();
    let a = Mat::<f64>::from_fn(p, cols.len(), |i, j| r[(i, cols[j])]);
    let rhs =
        Mat::<f64>::from_fn(p, 1, |i, _| z[i] - fixed.iter().map(|&k| r[(i, k)] * prior[k]).sum::<f64>());
    let x = a.qr().solve_lstsq(rhs);
    let mut value = prior.to_vec();
    for (j, &k) in cols.iter().enumerate() {
        value[k] = x[(j, 0)];
    }
    (value, a, cols)
}

/// The residual's RMS per channel, its variance, the inverse normal matrix of the
/// identified columns and their condition number (unit-norm columns).
fn statistics(
    reduced: &Reduced,
    value: &[f64],
    samples: u64,
    a: &Mat<f64>,
) -> ([f64; 6], f64, Option<Vec<Vec<f64>>>, f64) {
    let p = a.nrows();
    // Residuals, noise and standard deviations.
    let mut residual_rms = [0.0; 6];
    let mut sse = 0.0;
    for (c, out) in residual_rms.iter_mut().enumerate() {
        let s = reduced.channel_residual(c, value);
        sse += s;
        *out = (s / samples as f64).sqrt();
    }
    let dof_left = (6 * samples) as f64 - a.ncols() as f64;
    let sigma2 = sse / dof_left.max(1.0);
    let k = a.ncols();
    let ata: Vec<Vec<f64>> =
        (0..k).map(|i| (0..k).map(|j| (0..p).map(|l| a[(l, i)] * a[(l, j)]).sum()).collect()).collect();
    let inv = invert(ata);
    // Condition number of the identified columns at unit norm.
    let cn: Vec<f64> =
        (0..a.ncols()).map(|j| (0..p).map(|i| a[(i, j)].powi(2)).sum::<f64>().sqrt()).collect();
    let unit = Mat::<f64>::from_fn(p, a.ncols(), |i, j| if cn[j] > 0.0 { a[(i, j)] / cn[j] } else { 0.0 });
    let sv = unit.singular_values().unwrap_or_default();
    let (hi, lo) = sv.iter().fold((0.0_f64, f64::INFINITY), |(h, l), &v| (h.max(v), l.min(v)));
    let condition = if lo > 0.0 { hi / lo } else { f64::INFINITY };
    (residual_rms, sigma2, inv, condition)
}

/// Each unknown's estimate: buoyancy per link, then the offset.
#[allow(clippy::too_many_arguments)]
fn estimates(
    r: &Mat<f64>,
    p: usize,
    identified: &[bool],
    value: &[f64],
    prior: &[f64],
    cols: &[usize],
    sigma2: f64,
    inv: Option<&Vec<Vec<f64>>>,
) -> Vec<Estimate> {
    let axis = ["x", "y", "z"];
    let name = |k: usize| {
        if k < 6 {
            crate::layout::OFFSET_NAMES[k].to_owned()
        } else {
            let (link, j) = ((k - 6) / BUOYANCY_PER_LINK + 1, (k - 6) % BUOYANCY_PER_LINK);
            if j == 0 { format!("rho_V_{link}") } else { format!("rho_V_c{}_{link}", axis[j - 1]) }
        }
    };
    // The regrouping: each unidentifiable buoyancy column as a combination of the
    // identified ones (after the offset), `R22_D = R22_P C`.
    let pivots: Vec<usize> = (6..p).filter(|&k| identified[k]).collect();
    let dependent: Vec<usize> = (6..p).filter(|&k| !identified[k]).collect();
    let coeff = if pivots.is_empty() || dependent.is_empty() {
        None
    } else {
        let rp = Mat::<f64>::from_fn(p - 6, pivots.len(), |i, j| r[(6 + i, pivots[j])]);
        let rd = Mat::<f64>::from_fn(p - 6, dependent.len(), |i, j| r[(6 + i, dependent[j])]);
        Some(rp.qr().solve_lstsq(rd))
    };
    let combination = |k: usize| -> Option<(String, f64)> {
        let j = pivots.iter().position(|&c| c == k)?;
        let (mut text, mut v) = (name(k), value[k]);
        if let Some(c) = &coeff {
            for (d, &col) in dependent.iter().enumerate() {
                let f = c[(j, d)];
                if f.abs() > 1e-6 {
                    text += &format!(" {} {:.4} {}", if f < 0.0 { '-' } else { '+' }, f.abs(), name(col));
                    v += f * value[col];
                }
            }
        }
        Some((text, v))
    };
    (6..p)
        .chain(0..6)
        .map(|k| {
            let std = cols.iter().position(|&c| c == k).and_then(|j| inv.map(|m| (sigma2 * m[j][j]).sqrt()));
            Estimate { name: name(k), value: value[k], std, prior: prior[k], combination: combination(k) }
        })
        .collect()
}

/// The inverse of a small symmetric positive definite matrix (Gauss-Jordan with partial
/// pivoting), `None` if singular.
fn invert(mut m: Vec<Vec<f64>>) -> Option<Vec<Vec<f64>>> {
    let n = m.len();
    let mut inv: Vec<Vec<f64>> =
        (0..n).map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect()).collect();
    for c in 0..n {
        let pivot = (c..n).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))?;
        if m[pivot][c].abs() < 1e-300 {
            return None;
        }
        m.swap(c, pivot);
        inv.swap(c, pivot);
        let d = m[c][c];
        for j in 0..n {
            m[c][j] /= d;
            inv[c][j] /= d;
        }
        for r in 0..n {
            if r != c {
                let f = m[r][c];
                if f != 0.0 {
                    for j in 0..n {
                        m[r][j] -= f * m[c][j];
                        inv[r][j] -= f * inv[c][j];
                    }
                }
            }
        }
    }
    Some(inv)
}
