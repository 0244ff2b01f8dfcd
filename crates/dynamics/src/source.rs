//! Where a model comes from: a built-in name or a URDF file, loaded the one way every
//! program loads it (kraken-ctl's `[model]`, host-cli's `--model`, Python's `Robot`).
//!
//! A [`ModelSource`] gives the chain the dynamics run on and, separately, the surface the
//! contact locator and the water model need: a model without a usable surface still runs,
//! so the surface is its own fallible call and its failure is for the caller to report.

use std::path::Path;
use std::string::{String, ToString};
use std::vec::Vec;

use crate::HostChain;
use crate::models::{self, BUILTIN_MODELS, UnknownModel};
use crate::urdf::{UrdfError, UrdfGeometry, UrdfOptions, geometry_from_urdf_file};

/// A model: one of [`BUILTIN_MODELS`] or a URDF file with the link that is the tool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelSource<'a> {
    /// A built-in model by name ([`models::builtin`]).
    Builtin(&'a str),
    /// A URDF file; `options.tip_link` names the tool link.
    Urdf {
        /// The file.
        path: &'a Path,
        /// The URDF import's options.
        options: UrdfOptions<'a>,
    },
}

/// Why a model could not be found or loaded.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// A name that is neither built in nor a file.
    #[error("model `{spec}` is neither a built-in model {BUILTIN_MODELS:?} nor a file")]
    NotFound {
        /// The name as given.
        spec: String,
    },
    /// A tool link was named for a built-in model (it has its own tool).
    #[error("--tip-link only applies to a URDF model")]
    TipLinkOnBuiltin,
    /// A built-in name that is not one.
    #[error(transparent)]
    Unknown(#[from] UnknownModel),
    /// The URDF file could not be read or imported.
    #[error(transparent)]
    Urdf(#[from] UrdfError),
}

impl<'a> ModelSource<'a> {
    /// The model a user names as `spec` (a command line's `--model`): a built-in name, else
    /// a URDF file, with `tip_link` for a URDF only.
    ///
    /// # Errors
    /// [`SourceError::TipLinkOnBuiltin`] for a tool link with a built-in name,
    /// [`SourceError::NotFound`] when `spec` is no built-in name and no file.
    pub fn from_spec(spec: &'a str, tip_link: Option<&'a str>) -> Result<Self, SourceError> {
        if BUILTIN_MODELS.contains(&spec) {
            return match tip_link {
                Some(_) => Err(SourceError::TipLinkOnBuiltin),
                None => Ok(Self::Builtin(spec)),
            };
        }
        let path = Path::new(spec);
        if !path.is_file() {
            return Err(SourceError::NotFound { spec: spec.to_string() });
        }
        Ok(Self::Urdf { path, options: UrdfOptions { tip_link } })
    }

    /// How the model is named to a person: the built-in name or the file's path.
    pub fn name(&self) -> String {
        match self {
            Self::Builtin(name) => (*name).to_string(),
            Self::Urdf { path, .. } => path.display().to_string(),
        }
    }

    /// The chain the dynamics run on.
    ///
    /// # Errors
    /// An unknown built-in name; a URDF file that cannot be read or imported.
    pub fn chain(&self) -> Result<HostChain, SourceError> {
        match self {
            Self::Builtin(name) => Ok(models::builtin(name)?),
            Self::Urdf { path, options } => Ok(HostChain::from_urdf_file(path, *options)?),
        }
    }

    /// The links' surface, on the chain's links: the built-in model's own, or the URDF's
    /// `<collision>` elements with what was approximated, left out or not covered.
    ///
    /// # Errors
    /// As [`ModelSource::chain`], and a collision element the import does not understand.
    pub fn surface(&self) -> Result<UrdfGeometry, SourceError> {
        match self {
            Self::Builtin(name) => Ok(UrdfGeometry {
                geometry: models::builtin_geometry(name)?,
                notes: Vec::new(),
                uncovered: Vec::new(),
            }),
            Self::Urdf { path, options } => Ok(geometry_from_urdf_file(path, *options)?),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::format;

    #[test]
    fn a_spec_is_a_builtin_name_or_an_existing_file() {
        assert_eq!(ModelSource::from_spec("lab_2dof", None).unwrap(), ModelSource::Builtin("lab_2dof"));
        let e = ModelSource::from_spec("lab_2dof", Some("tool0")).unwrap_err();
        assert!(matches!(e, SourceError::TipLinkOnBuiltin), "{e}");
        let e = ModelSource::from_spec("no/such/arm.urdf", None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "model `no/such/arm.urdf` is neither a built-in model [\"lab_2dof\", \"kraken_7dof\"] nor a file"
        );
        // A directory is not a model file.
        let dir = env!("CARGO_MANIFEST_DIR");
        assert!(matches!(ModelSource::from_spec(dir, None), Err(SourceError::NotFound { .. })));
    }

    #[test]
    fn a_builtin_source_gives_the_builtin_chain_and_surface() {
        for name in BUILTIN_MODELS {
            let s = ModelSource::Builtin(name);
            assert_eq!(s.name(), name);
            assert_eq!(s.chain().unwrap(), models::builtin(name).unwrap());
            let u = s.surface().unwrap();
            assert_eq!(u.geometry, models::builtin_geometry(name).unwrap());
            assert!(u.notes.is_empty() && u.uncovered.is_empty());
        }
        assert!(matches!(ModelSource::Builtin("nope").chain(), Err(SourceError::Unknown(_))));
    }

    #[test]
    fn a_urdf_source_reads_the_file_as_the_importers_do() {
        let dir = std::env::temp_dir().join(format!("kraken-source-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("arm.urdf");
        let chain = models::builtin("kraken_7dof").unwrap();
        let geometry = models::builtin_geometry("kraken_7dof").unwrap();
        std::fs::write(&path, chain.to_urdf_with_visuals("arm", &geometry)).unwrap();
        let spec = path.to_str().unwrap();
        let s = ModelSource::from_spec(spec, None).unwrap();
        assert_eq!(s.name(), spec);
        let options = UrdfOptions { tip_link: None };
        assert_eq!(s.chain().unwrap(), HostChain::from_urdf_file(&path, options).unwrap());
        assert_eq!(s.surface().unwrap().geometry, geometry_from_urdf_file(&path, options).unwrap().geometry);
        std::fs::write(&path, "<robot").unwrap();
        assert!(matches!(s.chain(), Err(SourceError::Urdf(UrdfError::Xml(_)))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
