//! The excitation trajectory file (`kraken-excitation/1`, TOML): what `host-cli excite`
//! designs and `kraken-ctl` runs (`[scenario] kind = "excitation"`).
//!
//! It lives here, in the crate both sides share, so that the writer and the reader cannot
//! drift apart. Per joint `j`: `q_j(t) = q0_j + sum_p a[j][p-1] cos(w p t) + b[j][p-1] sin(w p t)`,
//! `w = 2 pi fundamental_hz`, `p = 1..harmonics` (thesis eq. 2.27-2.29), run for `duration_s`
//! (a whole number of periods, so it ends where it starts, at rest).
//!
//! ```toml
//! format = "kraken-excitation/1"
//! model = "lab_2dof"
//! joint_names = ["joint1", "joint2"]
//! fundamental_hz = 0.1
//! harmonics = 5
//! periods = 6
//! duration_s = 60.0
//! q0 = [0.0, 0.0]
//! a = [[...], [...]]        # rad, one row of `harmonics` per joint
//! b = [[...], [...]]
//! start_q = [...]           # q(0): where the arm must be before it starts
//!
//! [limits]                  # what the design respected, per joint
//! lower = [...]; upper = [...]; velocity = [...]; acceleration = [...]; effort = [...]
//!
//! [condition]               # predicted condition numbers of the base regressor
//! channels = "wrench"       # or "wrench+torques"
//! samples = 200
//! start_scaled = ...; start_raw = ...; scaled = ...; raw = ...
//!
//! [design]
//! optimiser = "..."; seed = 1; iterations = 1500; accepted = 210
//! ```

use std::path::{Path, PathBuf};

use kraken_control::trajectory::{Fourier, MAX_HARMONICS};
use serde::{Deserialize, Serialize};

/// The value of [`ExcitationFile::format`].
pub const FORMAT: &str = "kraken-excitation/1";

/// Largest excitation file a reader accepts (bytes), checked before reading: the largest
/// design (12 joints of `MAX_HARMONICS` coefficient pairs) is a few kB.
pub const MAX_EXCITATION_FILE_BYTES: usize = 1 << 20;

/// Lowest fundamental a file may have (Hz): a period of at most 1000 s, so the check of one
/// period against the limits ([`crate::limits::check_fourier`], at 1 ms) stays within a
/// million samples and cannot stall start-up.
pub const MIN_FUNDAMENTAL_HZ: f64 = 1e-3;

/// kraken-ctl's default loop rate (Hz), the rate a file's highest harmonic is checked
/// against by [`ExcitationFile::check`]; [`ExcitationFile::check_sampling`] checks another.
pub const LOOP_RATE_HZ: f64 = 500.0;

/// The limits a design respected, one entry per joint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileLimits {
    /// Lowest position (rad).
    pub lower: Vec<f64>,
    /// Highest position (rad).
    pub upper: Vec<f64>,
    /// Largest speed (rad/s).
    pub velocity: Vec<f64>,
    /// Largest acceleration (rad/s²).
    pub acceleration: Vec<f64>,
    /// Largest torque, model (RNEA) plus friction (N·m).
    pub effort: Vec<f64>,
}

/// The predicted condition numbers of the stacked base regressor over one period.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileCondition {
    /// `"wrench"` or `"wrench+torques"`.
    pub channels: String,
    /// Sample points over one period.
    pub samples: usize,
    /// Of the starting point, unit-norm columns.
    pub start_scaled: f64,
    /// Of the starting point, raw columns.
    pub start_raw: f64,
    /// Of the design, unit-norm columns (what `host-cli identify` checks against `--max-condition`).
    pub scaled: f64,
    /// Of the design, raw columns.
    pub raw: f64,
}

/// How the design was found.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileDesign {
    /// The method.
    pub optimiser: String,
    /// Seed of the random start and steps.
    pub seed: u64,
    /// Candidates tried.
    pub iterations: usize,
    /// Candidates accepted (improvements).
    pub accepted: usize,
}

/// An excitation trajectory file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationFile {
    /// [`FORMAT`].
    pub format: String,
    /// The model it was designed for (a built-in name or a URDF path).
    pub model: String,
    /// The model's joints, in order.
    pub joint_names: Vec<String>,
    /// Fundamental frequency (Hz).
    pub fundamental_hz: f64,
    /// Harmonics (1..=8).
    pub harmonics: usize,
    /// Whole periods run.
    pub periods: u32,
    /// `periods / fundamental_hz` (s).
    pub duration_s: f64,
    /// Offsets `q0_j` (rad).
    pub q0: Vec<f64>,
    /// Cosine coefficients, `a[j][p - 1]` (rad).
    pub a: Vec<Vec<f64>>,
    /// Sine coefficients, `b[j][p - 1]` (rad).
    pub b: Vec<Vec<f64>>,
    /// `q(0)`, where the trajectory starts at rest (rad).
    pub start_q: Vec<f64>,
    /// The limits respected.
    pub limits: FileLimits,
    /// Predicted condition numbers.
    pub condition: FileCondition,
    /// How it was found.
    pub design: FileDesign,
}

/// Why an excitation file cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExcitationFileError {
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML of this format (the key and line are in the reason).
    #[error("{path}: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        reason: String,
    },
    /// Parsed, but a value is wrong.
    #[error("{0}")]
    Invalid(String),
}

impl ExcitationFile {
    /// Read and check a file.
    ///
    /// # Errors
    /// Unreadable or larger than [`MAX_EXCITATION_FILE_BYTES`], not this format, or
    /// [`ExcitationFile::check`] fails.
    pub fn load(path: &Path) -> Result<Self, ExcitationFileError> {
        let text = crate::bounded::read_text(path, MAX_EXCITATION_FILE_BYTES, "an excitation file")
            .map_err(|source| ExcitationFileError::Io { path: path.to_owned(), source })?;
        let file: Self = toml::from_str(&text)
            .map_err(|e| ExcitationFileError::Parse { path: path.to_owned(), reason: e.to_string() })?;
        file.check().map_err(|e| ExcitationFileError::Invalid(format!("{}: {e}", path.display())))?;
        Ok(file)
    }

    /// Write the file (TOML).
    ///
    /// # Errors
    /// An invalid content or a failed write.
    pub fn save(&self, path: &Path) -> Result<(), ExcitationFileError> {
        self.check()?;
        let text = toml::to_string(self)
            .map_err(|e| ExcitationFileError::Parse { path: path.to_owned(), reason: e.to_string() })?;
        crate::durable::write_atomically(path, text.as_bytes())
            .map_err(|(path, source)| ExcitationFileError::Io { path, source })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// Check the format, the sizes and that every number is finite and in range.
    ///
    /// # Errors
    /// The first problem, naming the key.
    pub fn check(&self) -> Result<(), ExcitationFileError> {
        let bad = |s: String| Err(ExcitationFileError::Invalid(s));
        if self.format != FORMAT {
            return bad(format!("format = {:?}: expected {FORMAT:?}", self.format));
        }
        let n = self.dof();
        if n == 0 {
            return bad("joint_names: no joints".into());
        }
        if !(1..=MAX_HARMONICS).contains(&self.harmonics) {
            return bad(format!("harmonics = {}: must be in 1..={MAX_HARMONICS}", self.harmonics));
        }
        if !(self.fundamental_hz.is_finite() && self.fundamental_hz > 0.0) {
            return bad(format!("fundamental_hz = {}: must be a positive number", self.fundamental_hz));
        }
        if self.fundamental_hz < MIN_FUNDAMENTAL_HZ {
            return bad(format!(
                "fundamental_hz = {}: below {MIN_FUNDAMENTAL_HZ} Hz (a period above {} s)",
                self.fundamental_hz,
                1.0 / MIN_FUNDAMENTAL_HZ
            ));
        }
        self.check_sampling(LOOP_RATE_HZ)?;
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return bad(format!("duration_s = {}: must be a positive number", self.duration_s));
        }
        let expected = f64::from(self.periods) / self.fundamental_hz;
        if self.periods == 0 || (self.duration_s - expected).abs() > 1e-6 * expected {
            return bad(format!(
                "duration_s = {} is not periods / fundamental_hz = {expected} (periods = {})",
                self.duration_s, self.periods
            ));
        }
        for (key, v) in [("q0", &self.q0), ("start_q", &self.start_q)] {
            if v.len() != n || !v.iter().all(|x| x.is_finite()) {
                return bad(format!("{key}: {} values for {n} joints, all finite", v.len()));
            }
        }
        for (key, m) in [("a", &self.a), ("b", &self.b)] {
            if m.len() != n {
                return bad(format!("{key}: {} rows for {n} joints", m.len()));
            }
            for (j, row) in m.iter().enumerate() {
                if row.len() != self.harmonics || !row.iter().all(|x| x.is_finite()) {
                    return bad(format!(
                        "{key}[{j}]: {} finite values needed (harmonics = {}), found {row:?}",
                        self.harmonics, self.harmonics
                    ));
                }
            }
        }
        let l = &self.limits;
        for (key, v) in [
            ("limits.lower", &l.lower),
            ("limits.upper", &l.upper),
            ("limits.velocity", &l.velocity),
            ("limits.acceleration", &l.acceleration),
            ("limits.effort", &l.effort),
        ] {
            if v.len() != n || v.iter().any(|x| x.is_nan()) {
                return bad(format!("{key}: {} values for {n} joints, none NaN", v.len()));
            }
        }
        Ok(())
    }

    /// Frequency of the highest harmonic (Hz): `harmonics * fundamental_hz`.
    pub fn highest_frequency_hz(&self) -> f64 {
        self.harmonics as f64 * self.fundamental_hz
    }

    /// Check that a loop at `rate_hz` samples the trajectory: its highest harmonic below the
    /// Nyquist frequency `rate_hz / 2`, else the loop would run an aliased trajectory.
    ///
    /// # Errors
    /// [`ExcitationFileError::Invalid`] naming the harmonic and the rate.
    pub fn check_sampling(&self, rate_hz: f64) -> Result<(), ExcitationFileError> {
        let f = self.highest_frequency_hz();
        if f < rate_hz / 2.0 {
            return Ok(());
        }
        Err(ExcitationFileError::Invalid(format!(
            "harmonics = {} at fundamental_hz = {}: the highest harmonic, {f} Hz, is not below the \
             Nyquist frequency {} Hz of a {rate_hz} Hz loop (it would alias)",
            self.harmonics,
            self.fundamental_hz,
            rate_hz / 2.0
        )))
    }

    /// The trajectory for an arm of `N` joints (the controller's type).
    ///
    /// # Errors
    /// `N` is not the file's joint count, or [`ExcitationFile::check`] fails.
    pub fn fourier<const N: usize>(&self) -> Result<Fourier<N>, ExcitationFileError> {
        self.check()?;
        if self.dof() != N {
            return Err(ExcitationFileError::Invalid(format!(
                "joint_names: {} joints in the file, {N} in the arm",
                self.dof()
            )));
        }
        let mut a = [[0.0; MAX_HARMONICS]; N];
        let mut b = [[0.0; MAX_HARMONICS]; N];
        for j in 0..N {
            a[j][..self.harmonics].copy_from_slice(&self.a[j]);
            b[j][..self.harmonics].copy_from_slice(&self.b[j]);
        }
        Ok(Fourier {
            omega_f: 2.0 * core::f64::consts::PI * self.fundamental_hz,
            harmonics: self.harmonics,
            a,
            b,
            q0: core::array::from_fn(|j| self.q0[j]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ExcitationFile {
        ExcitationFile {
            format: FORMAT.into(),
            model: "lab_2dof".into(),
            joint_names: vec!["joint1".into(), "joint2".into()],
            fundamental_hz: 0.2,
            harmonics: 2,
            periods: 3,
            duration_s: 15.0,
            q0: vec![0.1, -0.2],
            a: vec![vec![0.4, -0.1], vec![0.0, 0.0]],
            b: vec![vec![0.2, -0.1], vec![0.3, -0.15]],
            start_q: vec![0.4, -0.2],
            limits: FileLimits {
                lower: vec![-3.0; 2],
                upper: vec![3.0; 2],
                velocity: vec![6.0; 2],
                acceleration: vec![10.0; 2],
                effort: vec![40.0; 2],
            },
            condition: FileCondition { channels: "wrench".into(), samples: 100, ..Default::default() },
            design: FileDesign::default(),
        }
    }

    #[test]
    fn round_trip_and_the_trajectory_it_describes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.toml");
        let f = sample();
        f.save(&path).unwrap();
        let back = ExcitationFile::load(&path).unwrap();
        assert_eq!(back, f);
        let tr = back.fourier::<2>().unwrap();
        // q(t) written out by hand for joint 1 at t = 1 s.
        let (w, t) = (2.0 * core::f64::consts::PI * 0.2, 1.0);
        let q = 0.1 + 0.4 * (w * t).cos() + 0.2 * (w * t).sin()
            - 0.1 * (2.0 * w * t).cos()
            - 0.1 * (2.0 * w * t).sin();
        assert!((tr.at(t).q[0] - q).abs() < 1e-12);
        assert!(back.fourier::<3>().is_err());
    }

    /// Harmonics the loop cannot sample, and a fundamental so low that checking one period
    /// against the limits would stall start-up (1e-300 Hz: 1e303 check samples).
    #[test]
    fn aliased_and_endless_trajectories_are_refused() {
        let with = |fundamental_hz: f64, harmonics: usize, periods: u32| {
            let mut f = sample();
            f.fundamental_hz = fundamental_hz;
            f.harmonics = harmonics;
            f.periods = periods;
            f.duration_s = f64::from(periods) / fundamental_hz;
            f.a = vec![vec![0.0; harmonics]; 2];
            f.b = vec![vec![0.0; harmonics]; 2];
            f
        };
        assert!(with(30.0, 8, 3).check().is_ok());
        // 8 x 31.25 Hz = 250 Hz: at Nyquist of the 500 Hz loop.
        let e = with(31.25, 8, 3).check().unwrap_err().to_string();
        assert!(e.contains("Nyquist") && e.contains("250"), "{e}");
        let f = with(10.0, 8, 3);
        assert!(f.check().is_ok() && f.check_sampling(200.0).is_ok());
        let e = f.check_sampling(100.0).unwrap_err().to_string();
        assert!(e.contains("80 Hz") && e.contains("100 Hz loop"), "{e}");
        let e = with(1e-300, 1, 1).check().unwrap_err().to_string();
        assert!(e.contains("fundamental_hz") && e.contains("below"), "{e}");
        assert!(with(MIN_FUNDAMENTAL_HZ, 1, 1).check().is_ok());
    }

    #[test]
    fn bad_files_name_the_key() {
        let mut f = sample();
        f.a[1] = vec![0.1];
        assert!(f.check().unwrap_err().to_string().contains("a[1]"));
        let mut f = sample();
        f.fundamental_hz = f64::NAN;
        assert!(f.check().unwrap_err().to_string().contains("fundamental_hz"));
        let mut f = sample();
        f.duration_s = 14.0;
        assert!(f.check().unwrap_err().to_string().contains("duration_s"));
        let mut f = sample();
        f.harmonics = 9;
        assert!(f.check().unwrap_err().to_string().contains("harmonics"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.toml");
        std::fs::write(&path, "format = \"kraken-excitation/1\"\nmodle = 3\n").unwrap();
        let e = ExcitationFile::load(&path).unwrap_err().to_string();
        assert!(e.contains("modle"), "{e}");
    }
}
