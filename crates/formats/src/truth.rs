//! The simulated arm's truth sidecar (`kraken-truth/1`, JSON): what the plant's arm was
//! against the model the controller was given, written beside a simulation's log so that a
//! tool can compare what it identified with what was there. Never read by the controller
//! or the identification.
//!
//! ```json
//! {
//!   "format": "kraken-truth/1",
//!   "model": "lab_2dof",
//!   "seed": 1,
//!   "terms": ["inertia", "joint_offsets", "mounting", "amplifier_gains", "friction", "cable"],
//!   "links": [{"name": "link1", "mass_kg": 2.1, "com_m": [0, 0, 0.1],
//!              "inertia_com_kg_m2": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.002]]}],
//!   "joints": [{"name": "joint1", "offset_rad": 0.004, "amplifier_gain": 1.03,
//!               "friction_scale": 0.9, "stribeck_rise_nm": 0.1, "stribeck_velocity_rad_s": 0.05,
//!               "cogging_nm": 0.02, "cogging_cycles_per_rev": 200, "cogging_phase_rad": 1.2}],
//!   "mounting": {"xyz_m": [0.001, 0, -0.002], "rpy_rad": [0.01, 0, 0.005]},
//!   "cable": {"link": 0, "point_link_m": [0.05, 0, 0], "anchor_base_m": [0.3, 0, 0.25],
//!             "preload_n": 1.0, "rest_length_m": 0.25, "stiffness_n_per_m": 100.0}
//! }
//! ```
//!
//! `offset_rad` is added to the model's joint offset; `amplifier_gain` and
//! `friction_scale` multiply the model's (1: exact); `mounting` is the sensor's true pose in
//! its modelled one (URDF xyz and roll-pitch-yaw); `cable` is `null` without one.

use std::path::{Path, PathBuf};

use kraken_dynamics::{Chain, Mat3, Pose, RigidInertia, Vec3};
use kraken_hal::sim::world::Cable;
use kraken_hal::sim::{JointEffects, Truth, TruthTerms};
use serde::{Deserialize, Serialize};

/// The value of the file's `format` key.
pub const FORMAT: &str = "kraken-truth/1";

/// Largest file a reader accepts (bytes), checked before parsing.
pub const MAX_TRUTH_FILE_BYTES: usize = 1 << 20;

/// Most links (and joints) a file may list.
pub const MAX_TRUTH_LINKS: usize = 64;

/// A truth sidecar file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// The model the truth was drawn from: a built-in name or the URDF's path.
    pub model: String,
    /// The seed it was drawn from.
    pub seed: u64,
    /// The terms on, by name (`kraken_hal::sim::TruthTerms::NAMES`).
    pub terms: Vec<String>,
    /// Per link, in chain order.
    pub links: Vec<TruthLink>,
    /// Per joint, in chain order.
    pub joints: Vec<TruthJoint>,
    /// The sensor's true pose in its modelled one.
    pub mounting: TruthMounting,
    /// The cable, if any.
    pub cable: Option<TruthCable>,
}

/// One link's true inertia.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthLink {
    /// The chain's link name.
    pub name: String,
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass, link frame (m).
    pub com_m: [f64; 3],
    /// Inertia about the centre of mass, link-frame axes (kg·m²), row by row.
    pub inertia_com_kg_m2: [[f64; 3]; 3],
}

/// One joint's truth against the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthJoint {
    /// The chain's joint name.
    pub name: String,
    /// Added to the model's joint offset (rad).
    pub offset_rad: f64,
    /// The amplifier's gain against its model.
    pub amplifier_gain: f64,
    /// The viscous and Coulomb levels against the model's.
    pub friction_scale: f64,
    /// Stribeck rise (N·m).
    pub stribeck_rise_nm: f64,
    /// Stribeck velocity (rad/s).
    pub stribeck_velocity_rad_s: f64,
    /// Ripple amplitude (N·m).
    pub cogging_nm: f64,
    /// Ripple cycles per output turn.
    pub cogging_cycles_per_rev: f64,
    /// Ripple phase (rad).
    pub cogging_phase_rad: f64,
}

/// The sensor's true pose in its modelled one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthMounting {
    /// Translation (m).
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw (rad), as URDF.
    pub rpy_rad: [f64; 3],
}

/// The cable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthCable {
    /// Link it is tied to (0-based).
    pub link: usize,
    /// Tie point, link frame (m).
    pub point_link_m: [f64; 3],
    /// Anchor, base frame (m).
    pub anchor_base_m: [f64; 3],
    /// Tension at the rest length (N).
    pub preload_n: f64,
    /// Length at which the tension is the preload (m).
    pub rest_length_m: f64,
    /// Tension per metre of stretch (N/m).
    pub stiffness_n_per_m: f64,
}

/// Why a truth file was refused.
#[derive(Debug, thiserror::Error)]
pub enum TruthFileError {
    /// Not JSON of this format's keys (the parser's message names the place).
    #[error("{0}")]
    Json(String),
    /// The `format` key is not [`FORMAT`].
    #[error("format = {found:?}: expected {FORMAT:?} (a file of another kind or version?)")]
    Format {
        /// What the file has.
        found: String,
    },
    /// Larger than [`MAX_TRUTH_FILE_BYTES`].
    #[error("{bytes} bytes: larger than the {limit} bytes a truth file may have")]
    TooLarge {
        /// The file's size.
        bytes: u64,
        /// [`MAX_TRUTH_FILE_BYTES`].
        limit: usize,
    },
    /// Reading or writing the file failed.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A value that cannot be (named by its key).
    #[error("{key}: {why}")]
    Value {
        /// Where, as `links[2].mass_kg`.
        key: String,
        /// What is wrong.
        why: String,
    },
}

fn bad(key: impl Into<String>, why: impl Into<String>) -> TruthFileError {
    TruthFileError::Value { key: key.into(), why: why.into() }
}

impl TruthFile {
    /// The file of `truth`, drawn from `chain` (named `model`).
    pub fn from_truth<const N: usize>(model: &str, chain: &Chain<N>, truth: &Truth<N>) -> Self {
        let dof = chain.dof().min(N);
        let links = (0..dof)
            .map(|i| {
                let l = &truth.links[i];
                TruthLink {
                    name: chain.links()[i].name.to_string(),
                    mass_kg: l.mass,
                    com_m: l.com.into(),
                    inertia_com_kg_m2: core::array::from_fn(|r| {
                        core::array::from_fn(|c| l.inertia_com[(r, c)])
                    }),
                }
            })
            .collect();
        let joints = (0..dof)
            .map(|i| {
                let e = &truth.effects[i];
                TruthJoint {
                    name: chain.joints()[i].name.to_string(),
                    offset_rad: truth.joint_offset[i],
                    amplifier_gain: truth.amplifier_gain[i],
                    friction_scale: truth.friction_scale[i],
                    stribeck_rise_nm: e.stribeck_rise_nm,
                    stribeck_velocity_rad_s: e.stribeck_velocity_rad_s,
                    cogging_nm: e.cogging_nm,
                    cogging_cycles_per_rev: e.cogging_cycles_per_rev,
                    cogging_phase_rad: e.cogging_phase_rad,
                }
            })
            .collect();
        let (roll, pitch, yaw) = truth.mounting.rotation.euler_angles();
        let cable = truth.cable.map(|c| TruthCable {
            link: c.link,
            point_link_m: c.point_link.into(),
            anchor_base_m: c.anchor_base.into(),
            preload_n: c.preload_n,
            rest_length_m: c.rest_length_m,
            stiffness_n_per_m: c.stiffness,
        });
        Self {
            format: FORMAT.to_owned(),
            model: model.to_owned(),
            seed: truth.seed,
            terms: TruthTerms::NAMES
                .iter()
                .filter(|n| truth.terms.get(n) == Some(true))
                .map(|n| (*n).to_owned())
                .collect(),
            links,
            joints,
            mounting: TruthMounting {
                xyz_m: truth.mounting.translation.vector.into(),
                rpy_rad: [roll, pitch, yaw],
            },
            cable,
        }
    }

    /// The truth this file describes, for an arm of `N` joints (what the plant was).
    ///
    /// # Errors
    /// [`TruthFileError::Value`] when the file lists more links than `N`.
    pub fn to_truth<const N: usize>(&self) -> Result<Truth<N>, TruthFileError> {
        if self.links.len() > N || self.joints.len() > N {
            return Err(bad(
                "links",
                format!("{} links: more than the {N} joints of the arm", self.links.len()),
            ));
        }
        let mut terms = TruthTerms::NONE;
        for t in &self.terms {
            terms = terms.with(t).map_err(|e| bad("terms", e.to_string()))?;
        }
        let mut links = [RigidInertia::ZERO; N];
        for (slot, l) in links.iter_mut().zip(&self.links) {
            let i = l.inertia_com_kg_m2;
            *slot = RigidInertia {
                mass: l.mass_kg,
                com: Vec3::from(l.com_m),
                inertia_com: Mat3::from_fn(|r, c| i[r][c]),
            };
        }
        let mut t = Truth {
            seed: self.seed,
            terms,
            links,
            joint_offset: [0.0; N],
            mounting: Pose::from_parts(
                Vec3::from(self.mounting.xyz_m).into(),
                nalgebra::Rotation3::from_euler_angles(
                    self.mounting.rpy_rad[0],
                    self.mounting.rpy_rad[1],
                    self.mounting.rpy_rad[2],
                ),
            ),
            amplifier_gain: [1.0; N],
            friction_scale: [1.0; N],
            effects: [JointEffects::NONE; N],
            cable: self.cable.as_ref().map(|c| Cable {
                link: c.link,
                point_link: Vec3::from(c.point_link_m),
                anchor_base: Vec3::from(c.anchor_base_m),
                preload_n: c.preload_n,
                rest_length_m: c.rest_length_m,
                stiffness: c.stiffness_n_per_m,
            }),
        };
        for (i, j) in self.joints.iter().enumerate() {
            t.joint_offset[i] = j.offset_rad;
            t.amplifier_gain[i] = j.amplifier_gain;
            t.friction_scale[i] = j.friction_scale;
            t.effects[i] = JointEffects {
                stribeck_rise_nm: j.stribeck_rise_nm,
                stribeck_velocity_rad_s: j.stribeck_velocity_rad_s,
                cogging_nm: j.cogging_nm,
                cogging_cycles_per_rev: j.cogging_cycles_per_rev,
                cogging_phase_rad: j.cogging_phase_rad,
            };
        }
        Ok(t)
    }

    /// Parse and check a file's text ([`TruthFile::check`]).
    ///
    /// # Errors
    /// [`TruthFileError::TooLarge`] before parsing, [`TruthFileError::Json`] for malformed
    /// JSON or an unknown key, [`TruthFileError::Format`], [`TruthFileError::Value`].
    pub fn parse(text: &str) -> Result<Self, TruthFileError> {
        if text.len() > MAX_TRUTH_FILE_BYTES {
            return Err(TruthFileError::TooLarge { bytes: text.len() as u64, limit: MAX_TRUTH_FILE_BYTES });
        }
        let file: Self = serde_json::from_str(text).map_err(|e| TruthFileError::Json(e.to_string()))?;
        file.check()?;
        Ok(file)
    }

    /// Read and check a file, refusing one larger than [`MAX_TRUTH_FILE_BYTES`] before
    /// reading it.
    ///
    /// # Errors
    /// [`TruthFileError::Io`] naming the path (unreadable, not UTF-8, or too large), the
    /// path in [`TruthFileError::Json`]'s message, else as [`TruthFile::parse`].
    pub fn load(path: &Path) -> Result<Self, TruthFileError> {
        let text = crate::bounded::read_text(path, MAX_TRUTH_FILE_BYTES, "a truth file")
            .map_err(|source| TruthFileError::Io { path: path.to_owned(), source })?;
        Self::parse(&text).map_err(|e| match e {
            TruthFileError::Json(why) => TruthFileError::Json(format!("{}: {why}", path.display())),
            e => e,
        })
    }

    /// Write the file (pretty JSON), atomically and synced.
    ///
    /// # Errors
    /// [`TruthFileError::Io`] naming the path.
    pub fn save(&self, path: &Path) -> Result<(), TruthFileError> {
        let mut text = serde_json::to_string_pretty(self).map_err(|e| TruthFileError::Json(e.to_string()))?;
        text.push('\n');
        crate::durable::write_atomically(path, text.as_bytes())
            .map_err(|(path, source)| TruthFileError::Io { path, source })
    }

    /// Check the file on its own: the format, at most [`MAX_TRUTH_LINKS`] links and as many
    /// joints, known term names, every number finite, masses positive and inertias physical
    /// (symmetric, the triangle inequalities), gains and friction scales positive, the
    /// cable's link listed and its lengths and stiffness not negative.
    ///
    /// # Errors
    /// [`TruthFileError::Format`] or [`TruthFileError::Value`] naming the key.
    pub fn check(&self) -> Result<(), TruthFileError> {
        if self.format != FORMAT {
            return Err(TruthFileError::Format { found: self.format.clone() });
        }
        if self.links.len() > MAX_TRUTH_LINKS || self.joints.len() != self.links.len() {
            return Err(bad(
                "links",
                format!(
                    "{} links and {} joints: as many of each, at most {MAX_TRUTH_LINKS}",
                    self.links.len(),
                    self.joints.len()
                ),
            ));
        }
        for t in &self.terms {
            TruthTerms::NONE.with(t).map_err(|e| bad("terms", e.to_string()))?;
        }
        for (i, l) in self.links.iter().enumerate() {
            check_link(&format!("links[{i}]"), l)?;
        }
        for (i, j) in self.joints.iter().enumerate() {
            let key = |k: &str| format!("joints[{i}].{k}");
            let values = [
                ("offset_rad", j.offset_rad),
                ("stribeck_rise_nm", j.stribeck_rise_nm),
                ("stribeck_velocity_rad_s", j.stribeck_velocity_rad_s),
                ("cogging_nm", j.cogging_nm),
                ("cogging_cycles_per_rev", j.cogging_cycles_per_rev),
                ("cogging_phase_rad", j.cogging_phase_rad),
            ];
            for (k, v) in values {
                if !v.is_finite() {
                    return Err(bad(key(k), format!("{v} is not a finite number")));
                }
            }
            for (k, v) in [("amplifier_gain", j.amplifier_gain), ("friction_scale", j.friction_scale)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(bad(key(k), format!("{v}: a positive factor")));
                }
            }
            if j.stribeck_velocity_rad_s < 0.0 {
                let v = j.stribeck_velocity_rad_s;
                return Err(bad(key("stribeck_velocity_rad_s"), format!("{v} is negative")));
            }
        }
        let m = &self.mounting;
        if m.xyz_m.iter().chain(&m.rpy_rad).any(|v| !v.is_finite()) {
            return Err(bad("mounting", "not finite"));
        }
        if let Some(c) = &self.cable {
            if c.link >= self.links.len() {
                return Err(bad(
                    "cable.link",
                    format!("{}: the file lists {} links", c.link, self.links.len()),
                ));
            }
            let scalars = [c.preload_n, c.rest_length_m, c.stiffness_n_per_m];
            if c.point_link_m.iter().chain(&c.anchor_base_m).chain(&scalars).any(|v| !v.is_finite()) {
                return Err(bad("cable", "not finite"));
            }
            if c.preload_n < 0.0 || c.rest_length_m < 0.0 || c.stiffness_n_per_m < 0.0 {
                return Err(bad("cable", "preload, rest length and stiffness are not negative"));
            }
        }
        Ok(())
    }
}

fn check_link(key: &str, l: &TruthLink) -> Result<(), TruthFileError> {
    let i = l.inertia_com_kg_m2;
    if !(l.mass_kg.is_finite() && l.mass_kg > 0.0) {
        return Err(bad(format!("{key}.mass_kg"), format!("{}: a link's mass is positive", l.mass_kg)));
    }
    if l.com_m.iter().chain(i.iter().flatten()).any(|v| !v.is_finite()) {
        return Err(bad(key.to_owned(), "not finite"));
    }
    let scale = i.iter().flatten().fold(0.0_f64, |a, v| a.max(v.abs())).max(f64::MIN_POSITIVE);
    let tol = 1e-9 * scale;
    if (i[0][1] - i[1][0]).abs() > tol || (i[0][2] - i[2][0]).abs() > tol || (i[1][2] - i[2][1]).abs() > tol {
        return Err(bad(format!("{key}.inertia_com_kg_m2"), "not symmetric"));
    }
    // Physical: the mass distribution's second moments tr(I)/2 - I are positive semi-definite.
    let m = Mat3::from_fn(|r, c| i[r][c]);
    let sigma = Mat3::identity() * (m.trace() / 2.0) - m;
    if sigma.symmetric_eigenvalues().min() < -tol {
        return Err(bad(
            format!("{key}.inertia_com_kg_m2"),
            "not a body's inertia: it breaks the triangle inequality (a moment larger than the other two together)",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_dynamics::models;
    use kraken_hal::sim::TruthRanges;

    #[test]
    fn a_drawn_truth_round_trips_through_its_file() {
        let chain = models::kraken_7dof();
        let truth = Truth::draw(&chain, 9, TruthTerms::ALL, &TruthRanges::DEFAULT);
        let file = TruthFile::from_truth("kraken_7dof", &chain, &truth);
        let text = serde_json::to_string_pretty(&file).unwrap();
        let back = TruthFile::parse(&text).unwrap();
        // serde_json reads a float to within an ulp or so of what it wrote.
        same_to_rounding(&back, &file);
        let t: Truth<7> = file.to_truth().unwrap();
        assert_eq!(
            (t.seed, t.terms, t.links, t.joint_offset),
            (truth.seed, truth.terms, truth.links, truth.joint_offset)
        );
        assert_eq!(
            (t.amplifier_gain, t.friction_scale, t.effects, t.cable),
            (truth.amplifier_gain, truth.friction_scale, truth.effects, truth.cable)
        );
        // The mounting through roll-pitch-yaw, to rounding.
        let d = t.mounting.inverse() * truth.mounting;
        let turn = (d.rotation.matrix() - Mat3::identity()).norm();
        assert!(turn < 1e-12 && d.translation.vector.norm() < 1e-12, "{turn}");
        assert!(back.to_truth::<2>().is_err());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.truth.json");
        file.save(&path).unwrap();
        same_to_rounding(&TruthFile::load(&path).unwrap(), &file);
    }

    /// Every string and integer equal, every float within 4 ulps.
    fn same_to_rounding(a: &TruthFile, b: &TruthFile) {
        fn walk(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
            use serde_json::Value as V;
            match (a, b) {
                (V::Number(x), V::Number(y)) if x.is_f64() || y.is_f64() => {
                    let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                    assert!((x - y).abs() <= 4.0 * f64::EPSILON * x.abs().max(y.abs()), "{at}: {x} != {y}");
                }
                (V::Array(x), V::Array(y)) => {
                    assert_eq!(x.len(), y.len(), "{at}");
                    for (i, (x, y)) in x.iter().zip(y).enumerate() {
                        walk(x, y, &format!("{at}[{i}]"));
                    }
                }
                (V::Object(x), V::Object(y)) => {
                    assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>(), "{at}");
                    for (k, v) in x {
                        walk(v, &y[k], &format!("{at}.{k}"));
                    }
                }
                (x, y) => assert_eq!(x, y, "{at}"),
            }
        }
        walk(&serde_json::to_value(a).unwrap(), &serde_json::to_value(b).unwrap(), "");
    }

    /// The module's example (the fuzz target's seed) is a valid file of one link.
    #[test]
    fn the_documented_example_parses() {
        let f = TruthFile::parse(include_str!("../../../fuzz/corpus/truth_json/one_link.json")).unwrap();
        assert_eq!((f.links.len(), f.terms.len(), f.cable.as_ref().map(|c| c.link)), (1, 6, Some(0)));
        let t: Truth<2> = f.to_truth().unwrap();
        assert_eq!(t.links[0].mass, 2.1);
    }

    #[test]
    fn an_impossible_truth_is_refused_by_its_key() {
        let chain = models::lab_2dof();
        let truth = Truth::draw(&chain, 1, TruthTerms::ALL, &TruthRanges::DEFAULT);
        let good = TruthFile::from_truth("lab_2dof", &chain, &truth);
        let refused = |f: TruthFile| f.check().unwrap_err().to_string();
        let mut f = good.clone();
        f.links[1].mass_kg = -1.0;
        assert_eq!(refused(f), "links[1].mass_kg: -1: a link's mass is positive");
        let mut f = good.clone();
        f.links[0].inertia_com_kg_m2 = [[1.0, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]];
        assert!(refused(f).contains("triangle inequality"));
        let mut f = good.clone();
        f.joints[0].amplifier_gain = 0.0;
        assert!(refused(f).starts_with("joints[0].amplifier_gain"));
        let mut f = good.clone();
        f.terms.push("cables".into());
        assert!(refused(f).starts_with("terms: unknown truth term"));
        let mut f = good.clone();
        f.format = "kraken-hydro/1".into();
        assert!(refused(f).starts_with("format = \"kraken-hydro/1\""));
        let mut f = good.clone();
        f.cable.as_mut().unwrap().link = 2;
        assert!(refused(f).starts_with("cable.link"));
        assert!(matches!(TruthFile::parse("{\"format\": 1}"), Err(TruthFileError::Json(_))));
        let big = " ".repeat(MAX_TRUTH_FILE_BYTES + 1);
        assert!(matches!(TruthFile::parse(&big), Err(TruthFileError::TooLarge { .. })));
    }
}
