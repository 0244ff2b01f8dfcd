//! What the sections share: per-joint values, names read as settings, named enums, poses.
//!
//! A value for every joint or one per joint ([`PerJoint`]), a value of another crate read
//! by its name ([`Setting`]), the configuration's own enums of names (`named_enum!`), and
//! a pose from the URDF's `xyz` and `rpy` ([`pose_of`]).

use anyhow::{Result, bail};
use kraken_control::{CartesianAxes, InteractionPoint, Mode};
use kraken_dynamics::Pose;
use kraken_hal::FilterStage;
use nalgebra::{Rotation3, Translation3};
use serde::Deserialize;

// ---- Per joint ----

/// A value for every joint, or one per joint: a gain or an angle (`f64`), or whole encoder
/// counts ([`PerJointCounts`]).
#[derive(Clone, Debug, PartialEq)]
pub enum PerJoint<T = f64> {
    /// The same for all.
    All(T),
    /// One per joint.
    Each(Vec<T>),
}

/// Whole counts for every joint, or one per joint.
pub type PerJointCounts = PerJoint<i64>;

/// A value a [`PerJoint`] holds, with the type name a TOML value of neither form is refused
/// with (`data did not match any variant of untagged enum PerJoint`).
pub trait PerJointValue: Clone {
    /// The name in the refusal.
    const TYPE_NAME: &'static str;
}

impl PerJointValue for f64 {
    const TYPE_NAME: &'static str = "PerJoint";
}

impl PerJointValue for i64 {
    const TYPE_NAME: &'static str = "PerJointCounts";
}

impl<'de, T: PerJointValue + Deserialize<'de>> Deserialize<'de> for PerJoint<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        /// The two forms, read as serde reads an untagged enum.
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Given<T> {
            All(T),
            Each(Vec<T>),
        }
        match Given::deserialize(d) {
            Ok(Given::All(v)) => Ok(Self::All(v)),
            Ok(Given::Each(v)) => Ok(Self::Each(v)),
            // Neither form (the only refusal of an untagged enum): serde's message, naming
            // the type as the configuration's reader knows it.
            Err(_) => Err(serde::de::Error::custom(format_args!(
                "data did not match any variant of untagged enum {}",
                T::TYPE_NAME
            ))),
        }
    }
}

impl<T: PerJointValue> PerJoint<T> {
    /// The values for `n` joints.
    ///
    /// # Errors
    /// A list of the wrong length.
    pub fn resolve(&self, n: usize, key: &str) -> Result<Vec<T>> {
        match self {
            Self::All(v) => Ok(vec![v.clone(); n]),
            Self::Each(v) if v.len() == n => Ok(v.clone()),
            Self::Each(v) => bail!("{key}: {} values for a {n}-joint arm", v.len()),
        }
    }

    /// The values given, whatever the joint count.
    pub(super) fn values(&self) -> &[T] {
        match self {
            Self::All(v) => std::slice::from_ref(v),
            Self::Each(v) => v,
        }
    }
}

// ---- Named values ----

/// A configuration value that is one of a few names: deserialised by name, an unknown
/// one refused naming its key and the names it may take.
macro_rules! named_enum {
    ($(#[$m:meta])* $ty:ident, $key:literal, { $($(#[$vm:meta])* $v:ident => $name:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum $ty { $($(#[$vm])* $v),+ }

        impl $ty {
            /// The name the configuration spells.
            pub fn name(self) -> &'static str {
                match self { $(Self::$v => $name),+ }
            }
        }

        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                match s.as_str() {
                    $($name => Ok(Self::$v),)+
                    _ => Err(serde::de::Error::custom(format!(
                        concat!($key, " = {:?}: must be one of ", $(concat!("\"", $name, "\" ")),+),
                        s
                    ))),
                }
            }
        }
    };
}
pub(crate) use named_enum;

/// A configuration value that names a value of another crate (`T`): read by its name, an
/// unknown one refused naming its key and what it may be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Setting<T>(pub T);

/// A value a [`Setting`] reads by name: its key and what it may be, for the refusal
/// `key = "name": must be ...`.
pub trait Named: Sized {
    /// The configuration key, `controller.mode`.
    const KEY: &'static str;
    /// What a name must be, `"tool" or "contact"`.
    const MUST_BE: &'static str;
    /// The value of this name, if there is one.
    fn from_name(name: &str) -> Option<Self>;
}

impl<'de, T: Named> Deserialize<'de> for Setting<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        T::from_name(&s)
            .map(Self)
            .ok_or_else(|| serde::de::Error::custom(format!("{} = {s:?}: must be {}", T::KEY, T::MUST_BE)))
    }
}

/// `[controller] mode`: a [`Mode`] by its name (kebab or snake case, as `Mode`'s
/// `FromStr` takes it).
pub type ModeSetting = Setting<Mode>;

impl Named for Mode {
    const KEY: &'static str = "controller.mode";
    const MUST_BE: &'static str =
        "one of \"position\", \"joint-admittance\", \"cartesian-admittance\", \"impedance\"";
    fn from_name(name: &str) -> Option<Self> {
        name.parse().ok()
    }
}

impl ModeSetting {
    /// The configuration's spelling: kebab case.
    pub fn name(self) -> String {
        self.0.name().replace('_', "-")
    }
}

/// `[controller] interaction`: an [`InteractionPoint`] by its name, `tool` or `contact`.
pub type InteractionSetting = Setting<InteractionPoint>;

impl Named for InteractionPoint {
    const KEY: &'static str = "controller.interaction";
    const MUST_BE: &'static str = "\"tool\" or \"contact\"";
    fn from_name(name: &str) -> Option<Self> {
        name.parse().ok()
    }
}

/// `[controller] axes`: [`CartesianAxes`] by name, `auto`, `translation` or `pose`.
pub type AxesSetting = Setting<CartesianAxes>;

impl Named for CartesianAxes {
    const KEY: &'static str = "controller.axes";
    const MUST_BE: &'static str = "\"auto\", \"translation\" or \"pose\"";
    fn from_name(name: &str) -> Option<Self> {
        name.parse().ok()
    }
}

/// `[sensor] filter`: a JR3 [`FilterStage`] by its name, `"F0"` to `"F6"` (lower case too,
/// as [`FilterStage::from_name`] takes it).
pub type FilterSetting = Setting<FilterStage>;

impl Named for FilterStage {
    const KEY: &'static str = "sensor.filter";
    const MUST_BE: &'static str = "one of F0..F6";
    fn from_name(name: &str) -> Option<Self> {
        FilterStage::from_name(name)
    }
}

// ---- Poses ----

/// A pose from a translation (m) and URDF roll-pitch-yaw angles (rad):
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn pose_of(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}
