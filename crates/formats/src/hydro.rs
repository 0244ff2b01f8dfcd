//! The hydrodynamics sidecar file (`kraken-hydro/1`, TOML): measured or computed water
//! parameters per link, keyed by the chain's link name, that replace the defaults
//! [`Chain::submerge`] derives from the links' collision surface. URDF has no tag for them,
//! hence a file of its own next to the model (`docs/hydro-format.md`).
//!
//! ```toml
//! format = "kraken-hydro/1"
//! density = 1025.0                # optional: the water the values are for (kg/m³), 900..=1100
//!
//! [links.link2]                   # a link name of the chain
//! volume_m3 = 0.0012              # every key optional: given ones replace the defaults
//! centre_m = [0.15, 0.0, 0.0]     # centre of buoyancy, link frame (m)
//! # added mass, either a diagonal [x y z roll pitch yaw] (kg, kg·m²) at a frame in the link
//! # frame (URDF xyz, m, and roll-pitch-yaw, rad)...
//! added_mass_diagonal = [2.1, 2.1, 0.1, 0.0, 0.03, 0.03]
//! added_mass_origin_xyz = [0.15, 0.0, 0.0]
//! added_mass_origin_rpy = [0.0, 1.5708, 0.0]
//! # ...or the full symmetric 6 x 6 about the link origin, rows [vx vy vz wx wy wz]:
//! # added_mass = [[...], [...], [...], [...], [...], [...]]
//!
//! [[links.link2.drag]]            # replaces all of the link's strips; at most 4
//! from_m = [0.0, 0.0, 0.0]
//! to_m = [0.3, 0.0, 0.0]
//! diameter_m = 0.03
//! cd_normal = 1.2
//! cd_axial = 0.8
//! ```
//!
//! [`HydroFile::parse`] checks the file on its own (format, size, finite numbers, shapes);
//! [`HydroFile::apply`] checks it against a chain (link names, and through
//! [`LinkHydro::check`] the physics of each link's result) and changes the chain only when
//! every link passes. The density is not applied: the caller puts the arm in its water.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use kraken_dynamics::hydro::{AddedMass, DragStrip, MAX_DRAG_STRIPS, move_added_mass};
use kraken_dynamics::{Chain, HydroError, JointVector, LinkHydro, Pose, Vec3};
use serde::{Deserialize, Serialize};

/// The value of the file's `format` key.
pub const FORMAT: &str = "kraken-hydro/1";

/// Largest file a reader accepts (bytes), checked before parsing.
pub const MAX_HYDRO_FILE_BYTES: usize = 1 << 20;

/// The densities a file may name (kg/m³): fresh to sea water with a margin.
const DENSITY_RANGE: core::ops::RangeInclusive<f64> = 900.0..=1100.0;

/// A hydrodynamics sidecar file. In TOML it also carries `format = "kraken-hydro/1"`,
/// written by serialization and checked by deserialization (which runs
/// [`HydroFile::check`] too).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawHydroFile", into = "RawHydroFile")]
pub struct HydroFile {
    /// The water the values were measured or computed for (kg/m³); not applied.
    pub density: Option<f64>,
    /// Per link name, what replaces its defaults.
    pub links: BTreeMap<String, LinkEntry>,
}

/// One link's overrides; an absent key keeps the link's present value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkEntry {
    /// Displaced volume (m³).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume_m3: Option<f64>,
    /// Centre of buoyancy (link frame, m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centre_m: Option<[f64; 3]>,
    /// Added mass as a diagonal `[x, y, z, roll, pitch, yaw]` (kg, kg, kg, kg·m², kg·m²,
    /// kg·m²) at the frame [`LinkEntry::added_mass_origin_xyz`] /
    /// [`LinkEntry::added_mass_origin_rpy`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added_mass_diagonal: Option<[f64; 6]>,
    /// Origin of the diagonal's frame in the link frame (m); zero when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added_mass_origin_xyz: Option<[f64; 3]>,
    /// Orientation of the diagonal's frame in the link frame, URDF roll-pitch-yaw (rad):
    /// `R = Rz(yaw) Ry(pitch) Rx(roll)`; zero when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added_mass_origin_rpy: Option<[f64; 3]>,
    /// Added mass as the full symmetric 6 x 6 about the link origin in link coordinates,
    /// six rows `[vx, vy, vz, wx, wy, wz]` (see [`AddedMass`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added_mass: Option<Vec<Vec<f64>>>,
    /// Drag strips replacing all of the link's (`drag = []` removes them); at most
    /// [`MAX_DRAG_STRIPS`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag: Option<Vec<DragEntry>>,
}

/// One Morison drag strip (see [`DragStrip`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragEntry {
    /// One end (link frame, m).
    pub from_m: [f64; 3],
    /// The other end (link frame, m); equal to `from_m` for a point-like body.
    pub to_m: [f64; 3],
    /// Diameter facing the flow (m), positive.
    pub diameter_m: f64,
    /// Drag coefficient normal to the strip, not negative.
    pub cd_normal: f64,
    /// Drag coefficient of the ends along the strip, not negative.
    pub cd_axial: f64,
}

/// The file as TOML holds it: [`HydroFile`] plus its `format`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHydroFile {
    format: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    density: Option<f64>,
    #[serde(default)]
    links: BTreeMap<String, LinkEntry>,
}

/// Only the `format` key, to tell a file of another format from a malformed one.
#[derive(Deserialize)]
struct FormatOnly {
    format: Option<toml::Value>,
}

/// Why a hydrodynamics file cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HydroFileError {
    /// Not TOML of this format's keys (the parser's message names the key and line).
    #[error("{0}")]
    Toml(String),
    /// The `format` key is missing or not [`FORMAT`].
    #[error("format = {found:?}: expected {FORMAT:?} (a file of another kind or version?)")]
    Format {
        /// What the file has (empty when missing).
        found: String,
    },
    /// Larger than [`MAX_HYDRO_FILE_BYTES`].
    #[error("{bytes} bytes: larger than the {limit} bytes a hydrodynamics file may have")]
    TooLarge {
        /// The file's size.
        bytes: u64,
        /// [`MAX_HYDRO_FILE_BYTES`].
        limit: usize,
    },
    /// Reading the file failed (or it is larger than [`MAX_HYDRO_FILE_BYTES`]: kind
    /// [`std::io::ErrorKind::FileTooLarge`]).
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A link name the chain does not have.
    #[error("[links.{name}]: the chain has no link {name:?} (a typo?); its links: {known}")]
    UnknownLink {
        /// The name in the file.
        name: String,
        /// The chain's link names, comma-separated.
        known: String,
    },
    /// A value out of range or of the wrong shape.
    #[error("{}: {why}", key_path(.link, .key))]
    Value {
        /// The link's name; empty for a top-level key.
        link: String,
        /// The key, with an index where it has one (`drag[1].diameter_m`).
        key: String,
        /// What is wrong.
        why: String,
    },
    /// The link's resulting hydrodynamics fail [`LinkHydro::check`].
    #[error("{}: {source}", key_path(.link, .key))]
    Model {
        /// The link's name.
        link: String,
        /// The key whose value the check refused.
        key: String,
        /// What the check found.
        #[source]
        source: HydroError,
    },
}

/// `links.<link>.<key>`, or `<key>` at the top level.
fn key_path(link: &str, key: &str) -> String {
    if link.is_empty() { key.to_owned() } else { format!("links.{link}.{key}") }
}

impl HydroFile {
    /// Parse and check a file's text ([`HydroFile::check`]).
    ///
    /// # Errors
    /// [`HydroFileError::TooLarge`] before parsing, [`HydroFileError::Format`] for another
    /// format (before any other key is looked at), [`HydroFileError::Toml`] for malformed
    /// TOML or an unknown key, [`HydroFileError::Value`] naming the key.
    pub fn parse(text: &str) -> Result<Self, HydroFileError> {
        if text.len() > MAX_HYDRO_FILE_BYTES {
            return Err(HydroFileError::TooLarge { bytes: text.len() as u64, limit: MAX_HYDRO_FILE_BYTES });
        }
        let raw: RawHydroFile = match toml::from_str(text) {
            Ok(raw) => raw,
            Err(e) => {
                // A wrong `format` explains the rest: report it rather than its keys.
                if let Ok(FormatOnly { format }) = toml::from_str::<FormatOnly>(text) {
                    let found = match format {
                        None => String::new(),
                        Some(toml::Value::String(s)) => s,
                        Some(other) => other.to_string(),
                    };
                    if found != FORMAT {
                        return Err(HydroFileError::Format { found });
                    }
                }
                return Err(HydroFileError::Toml(e.to_string()));
            }
        };
        Self::from_raw(raw)
    }

    /// Read and check a file, refusing one larger than [`MAX_HYDRO_FILE_BYTES`] before
    /// parsing it.
    ///
    /// # Errors
    /// [`HydroFileError::Io`] naming the path (unreadable, not UTF-8, or too large), the
    /// path in [`HydroFileError::Toml`]'s message, else as [`HydroFile::parse`].
    pub fn load(path: &Path) -> Result<Self, HydroFileError> {
        let text = crate::bounded::read_text(path, MAX_HYDRO_FILE_BYTES, "a hydrodynamics file")
            .map_err(|source| HydroFileError::Io { path: path.to_owned(), source })?;
        Self::parse(&text).map_err(|e| match e {
            HydroFileError::Toml(why) => HydroFileError::Toml(format!("{}: {why}", path.display())),
            e => e,
        })
    }

    /// Check the file on its own: the density in 900..=1100 kg/m³, every number finite,
    /// volumes not negative, one added-mass form per link (the origin keys only with the
    /// diagonal), a full matrix of 6 rows of 6, at most [`MAX_DRAG_STRIPS`] strips, each
    /// with a positive diameter and coefficients not negative. Symmetry and positivity of
    /// the added mass are the chain's check, in [`HydroFile::apply`].
    ///
    /// # Errors
    /// The first problem, as [`HydroFileError::Value`] naming the link and key.
    pub fn check(&self) -> Result<(), HydroFileError> {
        if let Some(d) = self.density
            && !DENSITY_RANGE.contains(&d)
        {
            return Err(value(
                "",
                "density",
                format!(
                    "{d}: not in {}..={} kg/m³ (water; g/cm³ or kg/l given?)",
                    DENSITY_RANGE.start(),
                    DENSITY_RANGE.end()
                ),
            ));
        }
        for (link, entry) in &self.links {
            entry.check(link)?;
        }
        Ok(())
    }

    /// Replace the hydrodynamics of the chain's links the file names: each link's present
    /// [`LinkHydro`] (as [`Chain::submerge`] left it, say) with the file's keys replaced,
    /// through [`Chain::set_link_hydro`]. The chain's water is not changed. All or nothing:
    /// on an error the chain is as it was.
    ///
    /// # Errors
    /// [`HydroFileError::UnknownLink`] for a name the chain does not have,
    /// [`HydroFile::check`]'s, or [`HydroFileError::Model`] when a link's result fails
    /// [`LinkHydro::check`] (a negative volume, an added mass not symmetric or not positive
    /// semi-definite).
    pub fn apply<const N: usize>(&self, chain: &mut Chain<N>) -> Result<(), HydroFileError> {
        self.check()?;
        let mut out = chain.clone();
        for (name, entry) in &self.links {
            let Some(i) = out.links().iter().position(|l| l.name.as_str() == name) else {
                let known: Vec<&str> = out.links().iter().map(|l| l.name.as_str()).collect();
                return Err(HydroFileError::UnknownLink { name: name.clone(), known: known.join(", ") });
            };
            let hydro = entry.replaced(&out.link_hydro()[i]);
            out.set_link_hydro(i, hydro).map_err(|source| HydroFileError::Model {
                link: name.clone(),
                key: entry.key_of(source).to_owned(),
                source,
            })?;
        }
        *chain = out;
        Ok(())
    }

    fn from_raw(raw: RawHydroFile) -> Result<Self, HydroFileError> {
        if raw.format != FORMAT {
            return Err(HydroFileError::Format { found: raw.format });
        }
        let file = HydroFile { density: raw.density, links: raw.links };
        file.check()?;
        Ok(file)
    }
}

impl TryFrom<RawHydroFile> for HydroFile {
    type Error = HydroFileError;

    fn try_from(raw: RawHydroFile) -> Result<Self, Self::Error> {
        Self::from_raw(raw)
    }
}

impl From<HydroFile> for RawHydroFile {
    fn from(file: HydroFile) -> Self {
        RawHydroFile { format: FORMAT.to_owned(), density: file.density, links: file.links }
    }
}

fn value(link: &str, key: &str, why: String) -> HydroFileError {
    HydroFileError::Value { link: link.to_owned(), key: key.to_owned(), why }
}

fn finite(link: &str, key: &str, v: &[f64]) -> Result<(), HydroFileError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(value(link, key, format!("{v:?}: not a finite number")))
    }
}

impl LinkEntry {
    fn check(&self, link: &str) -> Result<(), HydroFileError> {
        if let Some(v) = self.volume_m3 {
            finite(link, "volume_m3", &[v])?;
            if v < 0.0 {
                return Err(value(link, "volume_m3", format!("{v}: negative (m³)")));
            }
        }
        if let Some(c) = &self.centre_m {
            finite(link, "centre_m", c)?;
        }
        if let Some(d) = &self.added_mass_diagonal {
            finite(link, "added_mass_diagonal", d)?;
        }
        for (key, v) in [
            ("added_mass_origin_xyz", &self.added_mass_origin_xyz),
            ("added_mass_origin_rpy", &self.added_mass_origin_rpy),
        ] {
            if let Some(v) = v {
                finite(link, key, v)?;
                if self.added_mass_diagonal.is_none() {
                    return Err(value(
                        link,
                        key,
                        "given without added_mass_diagonal, the matrix it places".into(),
                    ));
                }
            }
        }
        if let Some(m) = &self.added_mass {
            if self.added_mass_diagonal.is_some() {
                return Err(value(
                    link,
                    "added_mass",
                    "given with added_mass_diagonal: one added-mass form per link".into(),
                ));
            }
            if m.len() != 6 || m.iter().any(|row| row.len() != 6) {
                let shape: Vec<usize> = m.iter().map(Vec::len).collect();
                return Err(value(
                    link,
                    "added_mass",
                    format!("rows of lengths {shape:?}: 6 rows of 6 needed"),
                ));
            }
            for (r, row) in m.iter().enumerate() {
                finite(link, &format!("added_mass[{r}]"), row)?;
            }
        }
        if let Some(strips) = &self.drag {
            if strips.len() > MAX_DRAG_STRIPS {
                return Err(value(
                    link,
                    "drag",
                    format!("{} strips: at most {MAX_DRAG_STRIPS} per link", strips.len()),
                ));
            }
            for (k, s) in strips.iter().enumerate() {
                let key = |name: &str| format!("drag[{k}].{name}");
                finite(link, &key("from_m"), &s.from_m)?;
                finite(link, &key("to_m"), &s.to_m)?;
                for (name, v) in
                    [("diameter_m", s.diameter_m), ("cd_normal", s.cd_normal), ("cd_axial", s.cd_axial)]
                {
                    finite(link, &key(name), &[v])?;
                }
                if s.diameter_m <= 0.0 {
                    return Err(value(
                        link,
                        &key("diameter_m"),
                        format!("{}: not positive (m)", s.diameter_m),
                    ));
                }
                for (name, v) in [("cd_normal", s.cd_normal), ("cd_axial", s.cd_axial)] {
                    if v < 0.0 {
                        return Err(value(link, &key(name), format!("{v}: negative")));
                    }
                }
            }
        }
        Ok(())
    }

    /// `present` with this entry's keys replaced (the entry checked).
    fn replaced(&self, present: &LinkHydro) -> LinkHydro {
        let mut h = *present;
        if let Some(v) = self.volume_m3 {
            h.volume = v;
        }
        if let Some(c) = self.centre_m {
            h.centre = Vec3::from(c);
        }
        if let Some(d) = self.added_mass_diagonal {
            let at = pose_of(
                self.added_mass_origin_xyz.unwrap_or([0.0; 3]),
                self.added_mass_origin_rpy.unwrap_or([0.0; 3]),
            );
            let diagonal = AddedMass::from_diagonal(&JointVector::<6>::from(d));
            h.added_mass = move_added_mass(&diagonal, &at);
        }
        if let Some(m) = &self.added_mass {
            h.added_mass = AddedMass::from_fn(|r, c| m[r][c]);
        }
        if let Some(strips) = &self.drag {
            h.drag = [None; MAX_DRAG_STRIPS];
            for (slot, s) in h.drag.iter_mut().zip(strips) {
                *slot = Some(DragStrip {
                    from: Vec3::from(s.from_m),
                    to: Vec3::from(s.to_m),
                    diameter: s.diameter_m,
                    cd_normal: s.cd_normal,
                    cd_axial: s.cd_axial,
                });
            }
        }
        h
    }

    /// The key behind a [`LinkHydro::check`] refusal of this entry's result.
    fn key_of(&self, e: HydroError) -> &'static str {
        let added_mass = if self.added_mass.is_some() {
            "added_mass"
        } else if self.added_mass_diagonal.is_some() {
            "added_mass_diagonal"
        } else {
            "added_mass (the default kept)"
        };
        match e {
            HydroError::NegativeVolume => "volume_m3",
            HydroError::BadDrag => "drag",
            // The file's numbers are finite: only moving a huge diagonal overflows.
            HydroError::AddedMassNotSymmetric | HydroError::AddedMassNotPositive | HydroError::NotFinite => {
                added_mass
            }
            _ => "(the link)",
        }
    }
}

/// A pose from a translation (m) and URDF roll-pitch-yaw (rad), `R = Rz(yaw) Ry(pitch)
/// Rx(roll)`: nalgebra's `Rotation3::from_euler_angles`, as `kraken-ctl`'s `pose_of` and
/// the URDF reader build it (written out here: this crate names no nalgebra type).
fn pose_of(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    let mut pose = Pose::identity();
    pose.translation.vector = Vec3::from(xyz);
    let m = pose.rotation.matrix_mut_unchecked();
    // Row-major, as `Matrix3::new`.
    let rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ];
    for (r, row) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            m[(r, c)] = *v;
        }
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The roll-pitch-yaw rotation is `Rz(yaw) Ry(pitch) Rx(roll)`, composed of rotations
    /// about the axes (a second construction).
    #[test]
    fn rpy_is_urdf_fixed_axis_xyz() {
        let (r, p, y) = (0.3, -0.7, 1.1);
        let about = |axis: Vec3, angle: f64| Pose::new(Vec3::zeros(), axis * angle);
        let expected = about(Vec3::z(), y) * about(Vec3::y(), p) * about(Vec3::x(), r);
        let got = pose_of([0.1, -0.2, 0.3], [r, p, y]);
        assert!((got.rotation.matrix() - expected.rotation.matrix()).abs().max() < 1e-15);
        assert_eq!(got.translation.vector, Vec3::new(0.1, -0.2, 0.3));
        // Pitch of a quarter turn takes x to -z (URDF's convention).
        let quarter = pose_of([0.0; 3], [0.0, core::f64::consts::FRAC_PI_2, 0.0]);
        assert!((quarter.rotation * Vec3::x() + Vec3::z()).norm() < 1e-15);
    }

    #[test]
    fn errors_name_link_and_key() {
        let e = value("link2", "drag[1].diameter_m", "0: not positive (m)".into()).to_string();
        assert_eq!(e, "links.link2.drag[1].diameter_m: 0: not positive (m)");
        assert_eq!(value("", "density", "x".into()).to_string(), "density: x");
    }
}
