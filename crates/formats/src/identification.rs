//! `RESULT.json` (`kraken-identification/1`): what an identification found, in a form
//! kraken-ctl loads as its model parameters and Python loads to predict (schema:
//! `docs/identification.md`). `kraken-identify` writes it; this is its one definition.

use std::path::{Path, PathBuf};

use kraken_dynamics::{Friction, HostChain, MAX_DOF, PARAMS_PER_LINK};
use serde::{Deserialize, Serialize};

use crate::layout::{Channels, Layout, MOTOR_PARAMS_PER_JOINT};

/// Why a result file could not be written, read or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ResultFileError {
    /// Unreadable, not this format, inconsistent, or for another arm.
    #[error("result file {path}: {reason}")]
    Bad {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Writing failed.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// Why a sensor mounting file could not be read ([`SensorMounting::load_toml`]).
#[derive(Debug, thiserror::Error)]
#[error("sensor mounting file {}: {reason}", .path.display())]
pub struct SensorFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub reason: String,
}

/// Counts of what a log gave.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SourceStats {
    /// The log.
    pub path: PathBuf,
    /// Joint state messages read.
    pub joint_states: usize,
    /// Wrench messages read.
    pub wrenches: usize,
    /// Rate of the joint states (Hz, median spacing).
    pub joint_state_rate_hz: f64,
    /// Rate of the wrenches (Hz, median spacing).
    pub wrench_rate_hz: f64,
    /// Uniform samples produced.
    pub samples: usize,
    /// Segments (a gap in a stream starts a new one).
    pub segments: usize,
    /// Messages skipped because their stamp did not increase on their topic.
    pub out_of_order: usize,
    /// Whether the joint states carried efforts.
    pub efforts: bool,
}

/// The `format` of the files this version writes.
pub const FORMAT: &str = "kraken-identification/1";

/// Largest result file a reader accepts (bytes), checked before reading: a 12-joint result
/// with every channel and log noted is a few hundred kB.
pub const MAX_RESULT_FILE_BYTES: usize = 16 << 20;

/// One base parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseParameter {
    /// `beta_1`, ...
    pub name: String,
    /// Its combination of the unknowns, e.g. `Izz_1 + 0.09 m_2`.
    pub definition: String,
    /// The same as (unknown, coefficient) pairs, the leading one first with coefficient 1.
    pub terms: Vec<(String, f64)>,
    /// Estimate (SI units of the leading unknown).
    pub value: f64,
    /// Standard deviation of the estimate (from the residuals; samples assumed independent,
    /// so an optimistic figure for filtered, oversampled data).
    pub std: f64,
    /// `100 std / |value|`.
    pub relative_std_percent: f64,
}

/// The sensor offset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OffsetReport {
    /// Offsets `[Fx, Fy, Fz, Mx, My, Mz]` (N, N·m, sensor frame) in the equivalent full
    /// parameter vector: where an offset is confounded, this value holds with the a-priori
    /// values of the parameters it is confounded with.
    pub values: [f64; 6],
    /// Per offset, the unknowns the data cannot tell it from (e.g. `offset_Fz` and `m_1`).
    pub confounded_with: Vec<Vec<String>>,
}

/// How the signals were filtered.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterSettings {
    /// Filter kind.
    pub kind: String,
    /// Butterworth order (per pass).
    pub order: usize,
    /// Cut-off (Hz) of one pass.
    pub cutoff_hz: f64,
    /// How rates and accelerations were obtained.
    pub differentiation: String,
    /// Uniform rate of each segment (Hz).
    pub rates_hz: Vec<f64>,
}

/// Fit of one channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelFit {
    /// `Fx` .. `Mz`, `tau_1` ...
    pub name: String,
    /// Residual RMS (N, N·m).
    pub rms: f64,
    /// Standard deviation of the measurement.
    pub spread: f64,
    /// `rms / spread`.
    pub ratio: f64,
    /// Weight of the channel in the fit (1 / its residual RMS).
    pub weight: f64,
}

/// Statistics of the fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitStatistics {
    /// Samples used.
    pub samples: u64,
    /// Samples at segment ends not used (the filter's margins).
    pub edge_samples_unused: u64,
    /// Numerical rank of the weighted base regressor.
    pub rank: usize,
    /// Condition number of the weighted base regressor.
    pub condition_number: f64,
    /// The same with unit-norm columns (unit free).
    pub condition_number_scaled: f64,
    /// Per channel.
    pub channels: Vec<ChannelFit>,
    /// Per log.
    pub logs: Vec<SourceStats>,
}

/// How the force/torque sensor sits in the arm's base frame: its origin (m) and its
/// rotation (roll, pitch, yaw about fixed x, y, z, rad: the URDF's convention and kraken-ctl's
/// `[sensor] mounting_xyz`, `mounting_rpy`; `host-cli calibrate` finds the rotation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SensorMounting {
    /// The sensor's origin in the base frame (m).
    pub xyz_m: [f64; 3],
    /// The sensor's rotation in the base frame (rad).
    pub rpy_rad: [f64; 3],
}

impl SensorMounting {
    /// The sensor's pose in the base frame.
    pub fn pose(&self) -> kraken_dynamics::Pose {
        let (x, r) = (self.xyz_m, self.rpy_rad);
        kraken_dynamics::Pose::from_parts(
            nalgebra::Translation3::new(x[0], x[1], x[2]),
            nalgebra::Rotation3::from_euler_angles(r[0], r[1], r[2]),
        )
    }

    /// Whether every value is finite.
    pub fn is_finite(&self) -> bool {
        self.xyz_m.iter().chain(&self.rpy_rad).all(|v| v.is_finite())
    }

    /// The `[sensor]` table's `mounting_xyz` and `mounting_rpy` of a TOML file (what
    /// `host-cli calibrate --out` writes; a kraken-ctl configuration has them too; a key
    /// left out is zero, other keys and tables are not this reader's).
    ///
    /// # Errors
    /// [`SensorFileError`]: unreadable, larger than [`MAX_SENSOR_FILE_BYTES`], not TOML,
    /// without a `[sensor]` table, or a value that is not a finite number.
    pub fn load_toml(path: &Path) -> Result<Self, SensorFileError> {
        let bad = |reason: String| SensorFileError { path: path.to_owned(), reason };
        let text = crate::bounded::read_text(path, MAX_SENSOR_FILE_BYTES, "a sensor file")
            .map_err(|e| bad(e.to_string()))?;
        Self::parse_toml(&text).map_err(bad)
    }

    /// [`SensorMounting::load_toml`] on text.
    ///
    /// # Errors
    /// Why the text is not a `[sensor]` mounting.
    pub fn parse_toml(text: &str) -> Result<Self, String> {
        #[derive(Deserialize)]
        struct File {
            sensor: Option<Section>,
        }
        #[derive(Deserialize)]
        struct Section {
            #[serde(default)]
            mounting_xyz: [f64; 3],
            #[serde(default)]
            mounting_rpy: [f64; 3],
        }
        let file: File = toml::from_str(text).map_err(|e| e.to_string())?;
        let s = file.sensor.ok_or("no [sensor] table (mounting_xyz, mounting_rpy)")?;
        let m = SensorMounting { xyz_m: s.mounting_xyz, rpy_rad: s.mounting_rpy };
        if !m.is_finite() {
            return Err(format!("[sensor] mounting {m:?} is not finite"));
        }
        Ok(m)
    }
}

/// The largest sensor mounting file [`SensorMounting::load_toml`] reads (1 MiB): a
/// calibration or a configuration is a few kilobytes.
pub const MAX_SENSOR_FILE_BYTES: usize = 1 << 20;

/// An identification result (`RESULT.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IdentificationResult {
    /// [`FORMAT`].
    pub format: String,
    /// The model: a built-in name or a URDF path.
    pub model: String,
    /// Joints.
    pub dof: usize,
    /// Joint names in model order.
    pub joint_names: Vec<String>,
    /// The unknowns.
    pub layout: Layout,
    /// The channels fitted.
    pub channels: Channels,
    /// Gravity in the frame the wrench was fitted in (m/s²): the sensor's, or with
    /// [`IdentificationResult::sensor_mounting`] the base's.
    pub gravity: [f64; 3],
    /// The sensor's mounting the fit took the readings through, into the base frame (the
    /// wrench channels, the offset and the gravity are then the base's); absent: the sensor
    /// frame is the base frame. A controller using this result must mount its sensor so.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_mounting: Option<SensorMounting>,
    /// Velocity band of the Coulomb term the torque rows were fitted with (rad/s,
    /// `tanh(qd / band)`; 0, also for files written before it existed: the ideal sign).
    #[serde(default)]
    pub coulomb_band_rad_s: f64,
    /// Name of every unknown (`m_1`, ..., `fv_1`, ..., `offset_Fx`, ...).
    pub parameter_names: Vec<String>,
    /// The model's a-priori values of every unknown.
    pub prior: Vec<f64>,
    /// An equivalent full parameter vector: the a-priori values where the data cannot see
    /// a parameter separately, the rest set so that its base parameters are the estimates;
    /// where that leaves a link unphysical, those unseen values moved until every link is
    /// (`kraken_identify::physical::physical_equivalent`), when some choice makes them so.
    /// It predicts every channel exactly as the base parameters do.
    pub parameters: Vec<f64>,
    /// The base parameters.
    pub base_parameters: Vec<BaseParameter>,
    /// The sensor offset, when estimated.
    pub offset: Option<OffsetReport>,
    /// Unknowns no channel sees at all.
    pub unidentifiable: Vec<String>,
    /// Filtering.
    pub filter: FilterSettings,
    /// Fit statistics.
    pub fit: FitStatistics,
}

impl IdentificationResult {
    /// Write as pretty JSON.
    ///
    /// # Errors
    /// [`ResultFileError::Io`].
    pub fn save(&self, path: &Path) -> Result<(), ResultFileError> {
        let text = serde_json::to_string_pretty(self).expect("the result serialises");
        // Whole or not at all, also across a crash: a failed run leaves no result file.
        crate::durable::write_atomically(path, text.as_bytes())
            .map_err(|(path, source)| ResultFileError::Io { path, source })
    }

    /// Read and check a result file.
    ///
    /// # Errors
    /// [`ResultFileError::Bad`] if unreadable, larger than [`MAX_RESULT_FILE_BYTES`], not
    /// this format, or inconsistent.
    pub fn load(path: &Path) -> Result<Self, ResultFileError> {
        let text = crate::bounded::read_text(path, MAX_RESULT_FILE_BYTES, "a result file")
            .map_err(|e| ResultFileError::Bad { path: path.to_owned(), reason: e.to_string() })?;
        Self::from_json(&text, path)
    }

    /// Parse and check the text of a result file (`path` only names it in errors).
    ///
    /// # Errors
    /// [`ResultFileError::Bad`] if not this format or inconsistent: a `dof` outside
    /// `1..=MAX_DOF`, sizes that do not match the layout, a non-finite parameter.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, ResultFileError> {
        let bad = |reason: String| ResultFileError::Bad { path: path.to_owned(), reason };
        let r: Self = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        if r.format != FORMAT {
            return Err(bad(format!("format `{}`, expected `{FORMAT}`", r.format)));
        }
        if r.dof == 0 || r.dof > MAX_DOF {
            return Err(bad(format!("dof = {}: an arm has 1 to {MAX_DOF} joints", r.dof)));
        }
        // `dof` is checked above, `layout.dof` only against it below: the size may overflow.
        let Some(n) = r.layout.checked_len() else {
            return Err(bad(format!("layout.dof = {}: the column count overflows", r.layout.dof)));
        };
        if r.layout.dof != r.dof
            || r.joint_names.len() != r.dof
            || r.parameters.len() != n
            || r.prior.len() != n
        {
            return Err(bad(format!(
                "{} joints, {} joint names, {} parameters and {} prior values for {n} unknowns",
                r.dof,
                r.joint_names.len(),
                r.parameters.len(),
                r.prior.len()
            )));
        }
        if !r.parameters.iter().chain(&r.gravity).all(|v| v.is_finite()) {
            return Err(bad("a parameter is not finite".into()));
        }
        if r.sensor_mounting.is_some_and(|m| !m.is_finite()) {
            return Err(bad("sensor_mounting is not finite".into()));
        }
        if !(r.coulomb_band_rad_s.is_finite() && r.coulomb_band_rad_s >= 0.0) {
            return Err(bad(format!(
                "coulomb_band_rad_s = {}: the Coulomb velocity band must be 0 or positive",
                r.coulomb_band_rad_s
            )));
        }
        Ok(r)
    }

    /// Check that `chain` is the arm this result is for (joint count and names).
    ///
    /// # Errors
    /// [`ResultFileError::Bad`] naming the mismatch.
    pub fn check_model(&self, chain: &HostChain, path: &Path) -> Result<(), ResultFileError> {
        let names: Vec<String> = chain.joints().iter().map(|j| j.name.as_str().to_owned()).collect();
        if names != self.joint_names {
            return Err(ResultFileError::Bad {
                path: path.to_owned(),
                reason: format!("identified for joints {:?}, the model has {names:?}", self.joint_names),
            });
        }
        Ok(())
    }

    /// `chain` with the identified parameters: link inertias from the equivalent full
    /// vector, friction when identified. It predicts the base wrench (less the offset) and
    /// the joint torques (less the rotor inertia) of the fit.
    ///
    /// # Errors
    /// [`ResultFileError::Bad`] if the chain is not the one identified.
    pub fn apply_to(&self, chain: &HostChain, path: &Path) -> Result<HostChain, ResultFileError> {
        self.check_model(chain, path)?;
        let bad = |reason: String| ResultFileError::Bad { path: path.to_owned(), reason };
        let mut out = chain.clone();
        out.set_parameters(&self.parameters[..PARAMS_PER_LINK * self.dof]).map_err(|e| bad(e.to_string()))?;
        if self.layout.motor {
            for j in 0..self.dof {
                let c = self.layout.motor_start() + MOTOR_PARAMS_PER_JOINT * j;
                let f = Friction {
                    viscous: self.parameters[c],
                    coulomb: self.parameters[c + 1],
                    velocity_band: self.coulomb_band_rad_s,
                };
                out.set_friction(j, f).map_err(|e| bad(e.to_string()))?;
            }
        }
        Ok(out)
    }
}

/// `chain` with every joint's Coulomb term smoothed in `band` (rad/s): the torque rows'
/// sign in a fit and in its predictions.
pub fn with_coulomb_band(chain: &HostChain, band: f64) -> HostChain {
    let mut out = chain.clone();
    for j in 0..out.dof() {
        let f = Friction { velocity_band: band, ..out.joints()[j].friction };
        // The joint exists: j < dof.
        let _ = out.set_friction(j, f);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sensor_mounting_is_the_sensor_table_and_nothing_else_is_one() {
        let m = SensorMounting::parse_toml(
            "[model]\nname = \"x\"\n[sensor]\nfilter = \"F2\"\nmounting_rpy = [0.1, 0, -0.2]\n",
        )
        .unwrap();
        assert_eq!(m, SensorMounting { xyz_m: [0.0; 3], rpy_rad: [0.1, 0.0, -0.2] });
        for (text, why) in [
            ("[controller]\nkp = 1.0\n", "no [sensor] table"),
            ("[sensor]\nmounting_rpy = [0.1, 0]\n", "3"),
            ("[sensor]\nmounting_xyz = [nan, 0, 0]\n", "not finite"),
            ("[sensor\n", "TOML"),
        ] {
            let e = SensorMounting::parse_toml(text).unwrap_err();
            assert!(e.contains(why) || (why == "TOML" && !e.is_empty()), "{text:?}: {e}");
        }
    }

    fn result(dof: usize) -> IdentificationResult {
        let layout = Layout { dof, motor: true, offset: true };
        let n = layout.len();
        IdentificationResult {
            format: FORMAT.into(),
            model: "lab_2dof".into(),
            dof,
            joint_names: (1..=dof).map(|j| format!("joint{j}")).collect(),
            layout,
            channels: Channels { wrench: true, torques: true },
            gravity: [0.0, 0.0, -9.81],
            sensor_mounting: None,
            coulomb_band_rad_s: 0.0,
            parameter_names: layout.names(),
            prior: vec![0.0; n],
            parameters: vec![1.0; n],
            base_parameters: Vec::new(),
            offset: None,
            unidentifiable: Vec::new(),
            filter: FilterSettings {
                kind: "butterworth".into(),
                order: 4,
                cutoff_hz: 10.0,
                differentiation: "central".into(),
                rates_hz: vec![500.0],
            },
            fit: FitStatistics {
                samples: 1,
                edge_samples_unused: 0,
                rank: 1,
                condition_number: 1.0,
                condition_number_scaled: 1.0,
                channels: Vec::new(),
                logs: Vec::new(),
            },
        }
    }

    #[test]
    fn a_result_round_trips_through_json() {
        let r = result(2);
        let text = serde_json::to_string(&r).unwrap();
        assert_eq!(IdentificationResult::from_json(&text, Path::new("R.json")).unwrap(), r);
    }

    /// A `layout.dof` near `usize::MAX / 13` overflowed the column count (a panic in a debug
    /// build, a wrapped size that could pass the length checks in release).
    #[test]
    fn layouts_whose_sizes_overflow_are_refused() {
        let text = serde_json::to_string(&result(2)).unwrap();
        let huge = usize::MAX / 13 + 1;
        let layout = text.replacen(r#""dof":2,"motor""#, &format!(r#""dof":{huge},"motor""#), 1);
        assert_ne!(layout, text);
        let e = IdentificationResult::from_json(&layout, Path::new("R.json")).unwrap_err().to_string();
        assert!(e.contains("overflows"), "{e}");
        let dof = text.replacen(r#""dof":2,"joint_names""#, &format!(r#""dof":{huge},"joint_names""#), 1);
        assert_ne!(dof, text);
        let e = IdentificationResult::from_json(&dof, Path::new("R.json")).unwrap_err().to_string();
        assert!(e.contains("1 to 12 joints"), "{e}");
        let e = IdentificationResult::from_json(&serde_json::to_string(&result(0)).unwrap(), Path::new("R"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("dof = 0"), "{e}");
    }
}
