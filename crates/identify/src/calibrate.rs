//! The force/torque sensor's mounting rotation and bias from static poses of the arm.
//!
//! At rest the base exerts `W_b(q) = [f_b; m_b]` on the arm (base frame, about its origin;
//! the model's gravity reaction, `Chain::base_wrench(q, 0, 0)`), and the sensor, mounted at
//! `(R, p)` in the base frame (sensor axes to base axes, origin), reads the load on itself
//! in its own frame plus a bias `b = [b_f; b_m]`:
//!
//! ```text
//! r_f = Rᵀ (-f_b)            + b_f
//! r_m = Rᵀ (-m_b + p x f_b)  + b_m        (the moment taken about the sensor origin p)
//! ```
//!
//! With `Q = Rᵀ` and `L = [-f_b; -m_b + p x f_b]` (the model's load at `p`, base axes) every
//! pose gives two 3-vector pairs `r = Q L + b`: an orthogonal Procrustes problem with a
//! translation. Centred on their means the bias drops out, `Q` is the rotation that best maps
//! the centred model loads onto the centred readings (Kabsch: `H = Σ ΔL Δrᵀ = U S Vᵀ`,
//! `Q = V diag(1, 1, det(V Uᵀ)) Uᵀ`, least squares over forces in N and moments in N·m), and
//! then `b = mean(r) - Q mean(L)`.
//!
//! What static poses can tell, and what not:
//! - On a fixed base the resting base force is the arm's weight whatever the pose, so the
//!   forces carry no information on `R` (they only fix `b_f`); the moments `m_b = c(q) x m g`
//!   turn with the centre of mass `c(q)` in the horizontal plane. Poses whose centres of
//!   mass differ in two horizontal directions (e.g. different joint-1 angles of the lab arm)
//!   give `R` in full; poses that differ along one direction only leave a rotation about it
//!   unknown and are refused ([`CalibrationError::RankDeficient`]).
//! - `p` is not observable at rest: `p x f_b` is the same in every pose, so an error in `p`
//!   moves only `b_m` (by `Rᵀ (δp x f_b)`), never `R`. `p` comes from the drawing
//!   (`sensor.mounting_xyz`) and the bias found is that for the `p` given.
//! - The resting moments lie in the horizontal plane, so their plane fixes the sensor's
//!   tilt (which way the base's vertical points in the sensor frame: roll and pitch) whatever
//!   the model's centres of mass; the turn within the plane (yaw, about the vertical) is only
//!   as good as the model's horizontal centres of mass: the lab arm's second link's 12 mm to
//!   the side turns it by 14 mrad, and an arm drawn from the simulator's default ranges
//!   (`kraken_hal::sim::TruthRanges`) by up to 0.1 rad. [`Yaw::Fixed`] keeps the yaw given (from
//!   the drawing) and takes only the tilt from the fit: for a model not yet identified.
//!   [`Yaw::Fit`] estimates it too: for a model whose masses are known (an identified one).

use std::path::Path;

use kraken_dynamics::{BaseMotion, HostChain, JointVector, MAX_DOF, Pose, Vec3, Wrench, wrench_to_frame};
use nalgebra::{Matrix3, Rotation3, Translation3};
use serde::{Deserialize, Serialize};

use crate::IdentifyError;
use crate::source::{SampleSink, Topics, read_samples};

/// Why a calibration was refused. Nothing is written when one is returned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// The log could not be read (unreadable, truncated, NaN in a message, joint names).
    #[error(transparent)]
    Log(#[from] IdentifyError),
    /// The log has no (long enough) stretch with the arm at rest.
    #[error(
        "the arm is not at rest long enough anywhere in the log: the longest stretch below {max_speed_rad_s} rad/s \
         is {longest_s:.2} s, {needed_s:.2} s are needed (settling {settle_s} s + {min_rest_s} s averaged). \
         Log a static-poses run (kraken-ctl [scenario] kind = \"poses\")"
    )]
    NotAtRest {
        /// Longest stretch at rest found (s).
        longest_s: f64,
        /// Needed (s).
        needed_s: f64,
        /// Speed threshold (rad/s).
        max_speed_rad_s: f64,
        /// Settling time dropped at the start of each stretch (s).
        settle_s: f64,
        /// Time averaged (s).
        min_rest_s: f64,
    },
    /// Too few poses for a rotation.
    #[error(
        "{found} static pose(s), at least {needed} are needed: hold the arm still in poses that \
         differ in joint 1 (kraken-ctl [scenario] kind = \"poses\")"
    )]
    TooFewPoses {
        /// Poses found.
        found: usize,
        /// Poses needed.
        needed: usize,
    },
    /// The poses do not load the sensor in enough directions to fix the rotation.
    #[error(
        "the poses are too similar to fix the sensor's rotation: the model loads they give span \
         {rank} direction(s) (spread {spread:.4?}, N or N·m rms; the second must be at least {min_spread} \
         and {min_ratio} of the first). Add poses that move the arm's centre of mass in another \
         horizontal direction (another joint-1 angle)"
    )]
    RankDeficient {
        /// Directions well spanned (0 to 3).
        rank: usize,
        /// The three singular values of the centred model loads, rms per pose.
        spread: [f64; 3],
        /// Smallest second singular value accepted.
        min_spread: f64,
        /// Smallest ratio of the second to the first accepted.
        min_ratio: f64,
    },
    /// A pose has a NaN or infinite joint angle or reading, or the wrong number of angles.
    #[error("pose {index}: {reason}")]
    BadPose {
        /// Pose index.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Setting(String),
}

/// One pose at rest: the mean joint angles and the mean reading over its window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StaticPose {
    /// Joint angles (rad), model order.
    pub q: Vec<f64>,
    /// The mean sensor reading (load on the sensor, sensor frame), `[F (N); M (N·m)]`.
    pub wrench_sensor: [f64; 6],
    /// Standard deviation of the reading over the window, per axis.
    pub wrench_std: [f64; 6],
    /// Window start and end (s from the log's first message).
    pub window_s: [f64; 2],
    /// Samples averaged.
    pub samples: usize,
}

/// How rest is recognised in a log.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RestOptions {
    /// Every joint slower than this (rad/s, from the angles over +-50 ms) is at rest.
    pub max_speed_rad_s: f64,
    /// Dropped at the start of each stretch at rest (s): the arm's and the sensor filter's
    /// settling (make it longer than the JR3 stage's delay: F4 0.13 s, F5 0.5 s, F6 2 s).
    pub settle_s: f64,
    /// Time at rest averaged, at least, for a pose (s).
    pub min_rest_s: f64,
}

impl Default for RestOptions {
    fn default() -> Self {
        Self { max_speed_rad_s: 0.005, settle_s: 1.0, min_rest_s: 1.0 }
    }
}

/// The estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorCalibration {
    /// Sensor axes to base axes, row-major.
    pub rotation: [[f64; 3]; 3],
    /// The same rotation as URDF roll-pitch-yaw (rad): `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub mounting_rpy: [f64; 3],
    /// The sensor origin in the base frame assumed (m): not observable at rest.
    pub mounting_xyz: [f64; 3],
    /// The bias, sensor frame, `[F (N); M (N·m)]`, for that origin.
    pub bias: [f64; 6],
    /// Rms residual over the poses, forces (N) and moments (N·m).
    pub residual_rms: [f64; 2],
    /// Singular values of the centred model loads, rms per pose (N or N·m): how well the
    /// poses fix the rotation (the second must not be small).
    pub spread: [f64; 3],
    /// Poses used.
    pub poses: usize,
}

/// What to do with the sensor's turn about the base's vertical (see the [module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Yaw {
    /// Estimate it from the moments: trusts the model's horizontal centres of mass.
    Fit,
    /// Keep this yaw (rad, from the drawing) and take only the tilt (roll, pitch) from the
    /// fit: `R = Rz(yaw) Ry(pitch) Rx(roll)` leaves the vertical's direction in the sensor
    /// frame to roll and pitch alone.
    Fixed(f64),
}

/// Smallest second singular value of the centred loads accepted (N·m rms per pose).
pub const MIN_SPREAD: f64 = 0.05;
/// Smallest ratio of the second singular value to the first accepted.
pub const MIN_RATIO: f64 = 0.05;

/// Estimate the mounting rotation and the bias from `poses` at rest (see the
/// [module docs](self)), with the sensor origin at `mounting_xyz` (base frame, m) and its
/// `yaw` fitted or kept.
///
/// # Errors
/// Fewer than three poses, a pose with the wrong number of joints or not finite, or poses
/// too similar to fix the rotation.
#[allow(non_snake_case)]
pub fn calibrate_sensor(
    chain: &HostChain,
    poses: &[StaticPose],
    mounting_xyz: [f64; 3],
    yaw: Yaw,
    base: &BaseMotion,
) -> Result<SensorCalibration, CalibrationError> {
    if let Yaw::Fixed(y) = yaw
        && !y.is_finite()
    {
        return Err(CalibrationError::Setting(format!("yaw {y} is not finite")));
    }
    if !mounting_xyz.iter().all(|v| v.is_finite()) {
        return Err(CalibrationError::Setting(format!("mounting xyz {mounting_xyz:?} is not finite")));
    }
    if poses.len() < 3 {
        return Err(CalibrationError::TooFewPoses { found: poses.len(), needed: 3 });
    }
    let (loads, reads) = loads_and_readings(chain, poses, mounting_xyz, base)?;
    let mean = |v: &[[Vec3; 2]]| -> [Vec3; 2] {
        let k = v.len() as f64;
        [v.iter().map(|p| p[0]).sum::<Vec3>() / k, v.iter().map(|p| p[1]).sum::<Vec3>() / k]
    };
    let (L0, r0) = (mean(&loads), mean(&reads));
    // How well the poses span directions: the centred model loads' scatter S, and their
    // cross-covariance H with the readings.
    let mut S = Matrix3::zeros();
    let mut H = Matrix3::zeros();
    for (l, r) in loads.iter().zip(&reads) {
        for a in 0..2 {
            let dl = l[a] - L0[a];
            S += dl * dl.transpose();
            H += dl * (r[a] - r0[a]).transpose();
        }
    }
    let k = poses.len() as f64;
    let spread = check_spread(&S, k)?;
    let fitted = Rotation3::from_matrix_unchecked(best_rotation(&H)?.transpose());
    let R = match yaw {
        Yaw::Fit => fitted,
        Yaw::Fixed(y) => {
            let (roll, pitch, _) = fitted.euler_angles();
            Rotation3::from_euler_angles(roll, pitch, y)
        }
    };
    let Q = R.matrix().transpose();
    let (b_f, b_m) = (r0[0] - Q * L0[0], r0[1] - Q * L0[1]);
    let (mut ef, mut em) = (0.0, 0.0);
    for (l, r) in loads.iter().zip(&reads) {
        ef += (r[0] - Q * l[0] - b_f).norm_squared();
        em += (r[1] - Q * l[1] - b_m).norm_squared();
    }
    let (roll, pitch, yaw) = R.euler_angles();
    let m = R.matrix();
    Ok(SensorCalibration {
        rotation: core::array::from_fn(|i| core::array::from_fn(|j| m[(i, j)])),
        mounting_rpy: [roll, pitch, yaw],
        mounting_xyz,
        bias: [b_f.x, b_f.y, b_f.z, b_m.x, b_m.y, b_m.z],
        residual_rms: [(ef / k).sqrt(), (em / k).sqrt()],
        spread,
        poses: poses.len(),
    })
}

/// A force and a moment (N, N·m).
type Pair = [Vec3; 2];

/// The model loads `L` (base axes, about the sensor origin `mounting_xyz`) and the readings
/// `r` of every pose, as (force, moment) pairs.
///
/// # Errors
/// A pose with the wrong number of joints or a value that is not finite, naming it.
fn loads_and_readings(
    chain: &HostChain,
    poses: &[StaticPose],
    mounting_xyz: [f64; 3],
    base: &BaseMotion,
) -> Result<(Vec<Pair>, Vec<Pair>), CalibrationError> {
    let n = chain.dof();
    let at_p = Pose::from_parts(
        Translation3::new(mounting_xyz[0], mounting_xyz[1], mounting_xyz[2]),
        Rotation3::identity(),
    );
    let zero = JointVector::<MAX_DOF>::zeros();
    let mut loads = Vec::with_capacity(poses.len());
    let mut reads = Vec::with_capacity(poses.len());
    for (index, pose) in poses.iter().enumerate() {
        if pose.q.len() != n {
            return Err(CalibrationError::BadPose {
                index,
                reason: format!("{} joint angles for a {n}-joint model", pose.q.len()),
            });
        }
        if !pose.q.iter().chain(&pose.wrench_sensor).all(|v| v.is_finite()) {
            return Err(CalibrationError::BadPose { index, reason: "a NaN or infinite value".into() });
        }
        let mut q = zero;
        for (j, v) in pose.q.iter().enumerate() {
            q[j] = *v;
        }
        let w_b = chain.base_wrench(&q, &zero, &zero, base);
        let load = wrench_to_frame(&(-w_b), &at_p);
        loads.push(pair(&load));
        reads.push(pair(&Wrench::from_column_slice(&pose.wrench_sensor)));
    }
    Ok((loads, reads))
}

/// The singular values of the centred loads, rms per pose, when the second is large
/// enough to fix a rotation ([`MIN_SPREAD`], [`MIN_RATIO`]).
///
/// # Errors
/// [`CalibrationError::RankDeficient`] with the spread found.
#[allow(non_snake_case)]
fn check_spread(S: &Matrix3<f64>, poses: f64) -> Result<[f64; 3], CalibrationError> {
    let mut eig: Vec<f64> = S.symmetric_eigenvalues().iter().map(|v| (v.max(0.0) / poses).sqrt()).collect();
    eig.sort_by(|a, b| b.total_cmp(a));
    let spread = [eig[0], eig[1], eig[2]];
    let ok = |s: f64| s >= MIN_SPREAD && s >= MIN_RATIO * spread[0];
    if !ok(spread[1]) {
        let rank = spread.iter().filter(|s| ok(**s)).count();
        return Err(CalibrationError::RankDeficient {
            rank,
            spread,
            min_spread: MIN_SPREAD,
            min_ratio: MIN_RATIO,
        });
    }
    Ok(spread)
}

/// The rotation `Q` (base to sensor axes) that best maps the centred loads onto the
/// centred readings, from their cross-covariance `H` (Kabsch: `V diag(1, 1, d) Uᵀ`).
///
/// # Errors
/// An SVD that does not converge.
#[allow(non_snake_case)]
fn best_rotation(H: &Matrix3<f64>) -> Result<Matrix3<f64>, CalibrationError> {
    let svd = H.svd(true, true);
    let (Some(U), Some(Vt)) = (svd.u, svd.v_t) else {
        return Err(CalibrationError::Setting("the SVD did not converge".into()));
    };
    let V = Vt.transpose();
    let d = (V * U.transpose()).determinant().signum();
    Ok(V * Matrix3::from_diagonal(&Vec3::new(1.0, 1.0, d)) * U.transpose())
}

fn pair(w: &Wrench) -> [Vec3; 2] {
    [Vec3::new(w[0], w[1], w[2]), Vec3::new(w[3], w[4], w[5])]
}

/// One uniform sample: time (s), joint angles, reading.
type Sample = (f64, Vec<f64>, [f64; 6]);

/// A stretch at rest being averaged (Welford's running mean and variance).
struct Stretch {
    /// First and latest time at rest (s).
    t0: f64,
    t_last: f64,
    /// First time averaged (after the settling), samples averaged, means, sums of squares.
    first: Option<f64>,
    n: usize,
    q: Vec<f64>,
    w: [f64; 6],
    m2: [f64; 6],
}

/// Finds the poses at rest while the log streams by: memory is a window of `2 h + 1`
/// samples (+-50 ms) and the running sums of one stretch, whatever the log's length.
struct RestFinder<'o> {
    opts: &'o RestOptions,
    rate: f64,
    h: usize,
    window: std::collections::VecDeque<Sample>,
    stretch: Option<Stretch>,
    poses: Vec<StaticPose>,
    longest: f64,
}

impl RestFinder<'_> {
    /// The centre of a full window: at rest when every joint is slower than the threshold
    /// between the window's ends (speed over +-50 ms: encoder counts and the position
    /// loop's hunting stay well below it, a move does not).
    fn centre(&mut self) {
        let (first, last) = (&self.window[0], &self.window[2 * self.h]);
        let dt = 2.0 * self.h as f64 / self.rate;
        let still =
            first.1.iter().zip(&last.1).all(|(x, y)| ((y - x) / dt).abs() < self.opts.max_speed_rad_s);
        if !still {
            self.close();
            return;
        }
        let (t, q, w) = &self.window[self.h];
        let st = self.stretch.get_or_insert_with(|| Stretch {
            t0: *t,
            t_last: *t,
            first: None,
            n: 0,
            q: vec![0.0; q.len()],
            w: [0.0; 6],
            m2: [0.0; 6],
        });
        st.t_last = *t;
        if *t < st.t0 + self.opts.settle_s {
            return;
        }
        st.first.get_or_insert(*t);
        st.n += 1;
        let k = st.n as f64;
        for (m, v) in st.q.iter_mut().zip(q) {
            *m += (v - *m) / k;
        }
        for c in 0..6 {
            let d = w[c] - st.w[c];
            st.w[c] += d / k;
            st.m2[c] += d * (w[c] - st.w[c]);
        }
    }

    /// The stretch at rest ends: a pose if enough of it was averaged.
    fn close(&mut self) {
        let Some(st) = self.stretch.take() else { return };
        self.longest = self.longest.max(st.t_last - st.t0);
        if let Some(first) = st.first
            && st.t_last - first >= self.opts.min_rest_s
        {
            self.poses.push(StaticPose {
                q: st.q,
                wrench_sensor: st.w,
                wrench_std: core::array::from_fn(|c| (st.m2[c] / st.n as f64).sqrt()),
                window_s: [first, st.t_last],
                samples: st.n,
            });
        }
    }
}

impl SampleSink for RestFinder<'_> {
    fn begin_segment(&mut self, rate_hz: f64) {
        self.rate = rate_hz;
        self.h = ((0.05 * rate_hz).round() as usize).max(1);
        self.window.clear();
        self.stretch = None;
    }

    fn sample(&mut self, t: f64, q: &[f64], wrench: &[f64; 6], _effort: &[f64]) {
        // Reuse the oldest sample's buffer once the window is full: nothing allocated per sample.
        let mut entry = if self.window.len() > 2 * self.h {
            self.window.pop_front().unwrap_or_default()
        } else {
            (0.0, Vec::with_capacity(q.len()), [0.0; 6])
        };
        entry.0 = t;
        entry.1.clear();
        entry.1.extend_from_slice(q);
        entry.2 = *wrench;
        self.window.push_back(entry);
        if self.window.len() == 2 * self.h + 1 {
            self.centre();
        }
    }

    fn end_segment(&mut self) {
        // The last h samples of a segment have no full window: the stretch ends there.
        self.close();
        self.window.clear();
    }
}

/// The poses at rest in a log of `kraken-ctl` (`/joint_states` and `/base_wrench`, aligned
/// as for identification): every stretch where each joint is slower than
/// [`RestOptions::max_speed_rad_s`], less its first [`RestOptions::settle_s`], averaged when
/// at least [`RestOptions::min_rest_s`] remain. The log streams through (bounded memory).
///
/// # Errors
/// The log unreadable or damaged, joint names that do not match (a NaN in a message is
/// refused with its index), no stretch at rest long enough ([`CalibrationError::NotAtRest`]).
pub fn static_poses_from_log(
    path: &Path,
    joint_names: &[String],
    opts: &RestOptions,
) -> Result<Vec<StaticPose>, CalibrationError> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let settle_ok = opts.settle_s.is_finite() && opts.settle_s >= 0.0;
    if !(positive(opts.max_speed_rad_s) && settle_ok && positive(opts.min_rest_s)) {
        return Err(CalibrationError::Setting(format!("rest options {opts:?}: must be positive")));
    }
    let mut finder = RestFinder {
        opts,
        rate: 1.0,
        h: 1,
        window: std::collections::VecDeque::new(),
        stretch: None,
        poses: Vec::new(),
        longest: 0.0,
    };
    read_samples(path, &Topics::default(), joint_names, Some(false), None, &mut finder)?;
    if finder.poses.is_empty() {
        return Err(CalibrationError::NotAtRest {
            longest_s: finder.longest,
            needed_s: opts.settle_s + opts.min_rest_s,
            max_speed_rad_s: opts.max_speed_rad_s,
            settle_s: opts.settle_s,
            min_rest_s: opts.min_rest_s,
        });
    }
    Ok(finder.poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_dynamics::models;

    /// Readings made the other way round: the sensor frame's pose applied to the load
    /// directly by `wrench_to_frame` (not the pairwise Kabsch form), plus a bias.
    fn reading(chain: &HostChain, q: &[f64], mount: &Pose, bias: &[f64; 6]) -> [f64; 6] {
        let mut qv = JointVector::<MAX_DOF>::zeros();
        for (j, v) in q.iter().enumerate() {
            qv[j] = *v;
        }
        let z = JointVector::<MAX_DOF>::zeros();
        let w = wrench_to_frame(&(-chain.base_wrench(&qv, &z, &z, &BaseMotion::EARTH)), mount);
        core::array::from_fn(|c| w[c] + bias[c])
    }

    fn pose(q: &[f64], w: [f64; 6]) -> StaticPose {
        StaticPose { q: q.to_vec(), wrench_sensor: w, wrench_std: [0.0; 6], window_s: [0.0; 2], samples: 1 }
    }

    const BIAS: [f64; 6] = [1.5, -0.8, 3.0, 0.12, -0.05, 0.02];

    /// Readings of an arm whose second link's centre of mass is 12 mm to the side of the
    /// model's: fitted, the yaw turns by the lever's angle; kept, the tilt is still exact
    /// (the vertical's direction in the sensor frame, which the centres of mass cannot turn).
    #[test]
    fn a_model_off_sideways_turns_the_fitted_yaw_but_not_the_tilt() {
        let model = models::builtin("lab_2dof").unwrap();
        let mut arm = model.clone();
        let mut link = arm.links()[1].inertia;
        link.com += Vec3::new(0.0, 0.012, 0.0);
        arm.set_link_inertia(1, link).unwrap();
        let rot = Rotation3::from_euler_angles(0.02, -0.015, 0.01);
        let mount = Pose::from_parts(Translation3::identity(), rot);
        let qs = [[0.0, 1.57], [0.8, 1.2], [-0.8, 1.0], [0.0, 0.5], [1.5, 1.9]];
        let poses: Vec<_> = qs.iter().map(|q| pose(q, reading(&arm, q, &mount, &BIAS))).collect();
        let vertical = |r: &Rotation3<f64>| r.inverse() * Vec3::z();
        let fit = calibrate_sensor(&model, &poses, [0.0; 3], Yaw::Fit, &BaseMotion::EARTH).unwrap();
        let kept = calibrate_sensor(&model, &poses, [0.0; 3], Yaw::Fixed(0.01), &BaseMotion::EARTH).unwrap();
        let rpy = |c: &SensorCalibration| {
            Rotation3::from_euler_angles(c.mounting_rpy[0], c.mounting_rpy[1], c.mounting_rpy[2])
        };
        let yaw_error = (fit.mounting_rpy[2] - 0.01).abs();
        assert!(yaw_error > 0.005, "the fitted yaw is off by {yaw_error} rad");
        assert_eq!(kept.mounting_rpy[2], 0.01);
        assert!(rpy(&kept).angle_to(&rot) < 1e-9, "{:?}", kept.mounting_rpy);
        assert!((vertical(&rpy(&fit)) - vertical(&rot)).norm() < 1e-9, "the fitted tilt holds too");
        assert!(
            calibrate_sensor(&model, &poses, [0.0; 3], Yaw::Fixed(f64::NAN), &BaseMotion::EARTH).is_err()
        );
    }

    #[test]
    fn a_rotated_offset_sensor_is_recovered_from_four_poses() {
        let chain = models::builtin("lab_2dof").unwrap();
        let rot = Rotation3::from_euler_angles(0.3, -0.2, 2.1);
        let xyz = [0.02, -0.01, -0.04];
        let mount = Pose::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rot);
        let qs = [[0.0, 1.57], [1.2, 1.0], [-1.0, -0.8], [2.5, 0.4]];
        let poses: Vec<_> = qs.iter().map(|q| pose(q, reading(&chain, q, &mount, &BIAS))).collect();
        let c = calibrate_sensor(&chain, &poses, xyz, Yaw::Fit, &BaseMotion::EARTH).unwrap();
        let got = Rotation3::from_euler_angles(c.mounting_rpy[0], c.mounting_rpy[1], c.mounting_rpy[2]);
        assert!(got.angle_to(&rot) < 1e-9, "{:?}", c.mounting_rpy);
        for k in 0..6 {
            assert!((c.bias[k] - BIAS[k]).abs() < 1e-9, "{:?}", c.bias);
        }
        assert!(c.residual_rms[0] < 1e-9 && c.residual_rms[1] < 1e-9);
        // A wrong origin moves the moment bias only, never the rotation.
        let c2 = calibrate_sensor(&chain, &poses, [0.0; 3], Yaw::Fit, &BaseMotion::EARTH).unwrap();
        let got2 = Rotation3::from_euler_angles(c2.mounting_rpy[0], c2.mounting_rpy[1], c2.mounting_rpy[2]);
        assert!(got2.angle_to(&rot) < 1e-9);
        assert!((0..3).all(|k| (c2.bias[k] - BIAS[k]).abs() < 1e-9));
        assert!((3..6).any(|k| (c2.bias[k] - BIAS[k]).abs() > 1e-3));
    }

    #[test]
    fn poses_in_one_vertical_plane_are_refused_as_rank_deficient() {
        let chain = models::builtin("lab_2dof").unwrap();
        // Joint 1 fixed: the centre of mass moves in one plane through the z axis, so the
        // moments change along one horizontal direction only.
        let qs = [[0.3, 1.57], [0.3, 1.0], [0.3, -0.8], [0.3, 0.2]];
        let poses: Vec<_> =
            qs.iter().map(|q| pose(q, reading(&chain, q, &Pose::identity(), &BIAS))).collect();
        let e = calibrate_sensor(&chain, &poses, [0.0; 3], Yaw::Fit, &BaseMotion::EARTH).unwrap_err();
        assert!(matches!(e, CalibrationError::RankDeficient { rank: 1, .. }), "{e}");
        assert!(e.to_string().contains("too similar"), "{e}");
        // Two poses: too few, whatever they are.
        let e = calibrate_sensor(&chain, &poses[..2], [0.0; 3], Yaw::Fit, &BaseMotion::EARTH).unwrap_err();
        assert!(matches!(e, CalibrationError::TooFewPoses { found: 2, .. }), "{e}");
        // A NaN reading is named by its pose.
        let mut bad = poses.clone();
        bad[2].wrench_sensor[4] = f64::NAN;
        let e = calibrate_sensor(&chain, &bad, [0.0; 3], Yaw::Fit, &BaseMotion::EARTH).unwrap_err();
        assert!(e.to_string().starts_with("pose 2:"), "{e}");
    }
}
