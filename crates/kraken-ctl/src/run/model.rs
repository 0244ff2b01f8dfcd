//! The arm's model: the plant's and the controller's, their surface and their water.

use crate::config::Config;
use anyhow::{Context, Result};
use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::urdf::UrdfOptions;
use kraken_dynamics::{HostChain, ModelSource, Water};
use kraken_formats::hydro::HydroFile;
use kraken_formats::identification::IdentificationResult;

/// Where the configured model comes from: `model.urdf`, else the built-in `model.name`.
fn source(cfg: &Config) -> ModelSource<'_> {
    match &cfg.model.urdf {
        Some(path) => {
            ModelSource::Urdf { path, options: UrdfOptions { tip_link: cfg.model.tip_link.as_deref() } }
        }
        None => ModelSource::Builtin(cfg.model.name.as_deref().unwrap_or_default()),
    }
}

/// Load the configured model as a host chain.
///
/// # Errors
/// An unknown model or a bad URDF.
pub(crate) fn load_model(cfg: &Config) -> Result<(String, HostChain)> {
    let source = source(cfg);
    let chain = source.chain().with_context(|| match source {
        ModelSource::Urdf { path, .. } => format!("model.urdf {}", path.display()),
        ModelSource::Builtin(name) => format!("model.name {name}"),
    })?;
    Ok((source.name(), chain))
}

/// The arm's surface for the contact locator: the built-in model's, or the URDF's
/// `<collision>` elements (what was approximated or left out said on stderr); `None`, with
/// the reason on stderr, when there is none: the run goes on without contact location.
pub(super) fn contact_surface(cfg: &Config) -> Option<Geometry> {
    let found = source(cfg).surface().map_err(|e| e.to_string()).map(|u| {
        for note in &u.notes {
            eprintln!("kraken-ctl: contact location: {note}");
        }
        if !u.uncovered.is_empty() {
            eprintln!(
                "kraken-ctl: contact location: no <collision> on {}: contacts there are not located",
                u.uncovered.join(", ")
            );
        }
        u.geometry
    });
    match found {
        Ok(g) if !g.is_empty() => Some(g),
        Ok(_) => {
            eprintln!("kraken-ctl: contact location off: the model has no <collision> on its moving links");
            None
        }
        Err(e) => {
            eprintln!("kraken-ctl: contact location off: {e}");
            None
        }
    }
}

/// Put `chain` in `water`: each link's buoyancy, added mass and drag from the arm's
/// surface (strip theory, `kraken_dynamics::hydro`), then the entries of `water.hydro`.
///
/// # Errors
/// An unreadable or impossible sidecar file, naming the link and key.
pub(super) fn submerge(
    cfg: &Config,
    chain: &mut HostChain,
    water: Water,
    surface: Option<&Geometry>,
) -> Result<()> {
    match surface {
        Some(g) => chain.submerge(water, g).context("water: the hydrodynamics of the model's surface")?,
        None => {
            chain.set_water(Some(water)).context("water.density")?;
            if cfg.water.hydro.is_none() {
                eprintln!(
                    "kraken-ctl: water: the model has no surface, so no link has buoyancy, added mass or drag; give them in water.hydro"
                );
            }
        }
    }
    if let Some(path) = &cfg.water.hydro {
        let file = HydroFile::load(path).with_context(|| format!("water.hydro {}", path.display()))?;
        if let Some(d) = file.density
            && (d - water.density).abs() > 0.01 * water.density
        {
            eprintln!(
                "kraken-ctl: water.hydro {} gives its values for {d} kg/m³, the arm is in {} kg/m³: its added mass is used as given",
                path.display(),
                water.density
            );
        }
        file.apply(chain).with_context(|| format!("water.hydro {}", path.display()))?;
    }
    Ok(())
}

/// The controller's model: `chain` with the identified parameters of `model.parameters`
/// when given (and a note of where they came from), else `chain` itself.
///
/// # Errors
/// An unreadable result, one identified for another arm, or one fitted through another
/// sensor mounting than `[sensor]`'s, naming the key.
pub(super) fn controller_model(cfg: &Config, chain: &HostChain) -> Result<(HostChain, Option<String>)> {
    let Some(path) = &cfg.model.parameters else { return Ok((chain.clone(), None)) };
    let key = || format!("model.parameters {}", path.display());
    let result = IdentificationResult::load(path).with_context(key)?;
    let model = result.apply_to(chain, path).with_context(key)?;
    let fitted = result.sensor_mounting.unwrap_or_default();
    let ours = (cfg.sensor.mounting_xyz, cfg.sensor.mounting_rpy);
    let same = |a: &[f64; 3], b: &[f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6);
    if !(same(&fitted.xyz_m, &ours.0) && same(&fitted.rpy_rad, &ours.1)) {
        anyhow::bail!(
            "{}: identified with the sensor mounted at xyz {:?} m, rpy {:?} rad, but [sensor] mounts it at \
             xyz {:?}, rpy {:?}: the model's wrench would be read through another frame (set [sensor] \
             mounting_xyz and mounting_rpy as the identification's --sensor file says, or identify again)",
            key(),
            fitted.xyz_m,
            fitted.rpy_rad,
            ours.0,
            ours.1
        );
    }
    let note = format!(
        "identified parameters from {} ({} base parameters)",
        path.display(),
        result.base_parameters.len()
    );
    Ok((model, Some(note)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::BaseKind;
    use crate::run::devices::surroundings;
    use crate::run::tests::config_err;
    use kraken_dynamics::models;

    /// `[water]`, `[base]` and the simulated ROV: the defaults are a lab arm in air on a
    /// fixed base; a submerged run puts the plant and (unless told not to) the model in the
    /// water, and impossible settings are named.
    #[test]
    fn water_and_base_settings_reach_the_run_and_bad_ones_are_named() {
        let cfg = crate::config::Config::parse("").unwrap();
        assert_eq!(cfg.water.water(), None);
        assert_eq!(cfg.base.kind, BaseKind::Fixed);
        assert_eq!(cfg.sim.base_profile(), None);
        assert_eq!(surroundings(&cfg), "");
        let wet = crate::config::Config::parse(
            "[water]\nmedium = \"sea\"\ndensity = 1027.0\n[base]\nkind = \"imu\"\n[sim]\nheave_m = 0.2\nroll_deg = 5.0",
        )
        .unwrap();
        assert_eq!(wet.water.water(), Some(Water { density: 1027.0 }));
        let profile = wet.sim.base_profile().unwrap();
        assert!((profile.roll_rad - 5f64.to_radians()).abs() < 1e-15 && profile.heave_m == 0.2);
        let text = surroundings(&wet);
        assert!(text.contains("in sea water (1027 kg/m³, in the model)") && text.contains("IMU"), "{text}");
        let mut chain = models::builtin("lab_2dof").unwrap();
        submerge(&wet, &mut chain, Water { density: 1027.0 }, Some(&models::lab_2dof_geometry())).unwrap();
        assert!(chain.link_hydro().iter().all(|h| h.volume > 0.0));
        for (text, key) in [
            ("[water]\nmedium = \"oil\"", "water.medium"),
            ("[water]\nmedium = \"sea\"\ndensity = 100.0", "water.density"),
            ("[water]\ndensity = 1000.0", "the arm is in air"),
            (
                "[base]\nkind = \"imu\"\n[hal]\nbackend = \"jr3-q8\"\nq8_pci = \"0000:03:00.0\"",
                "no IMU driver",
            ),
            ("[base]\ngravity_tolerance = 0.0", "base.gravity_tolerance"),
            ("[sim]\nheave_m = -1.0", "sim.heave_m"),
            ("[sim]\ncurrent_m_s = [0.0, 9.0, 0.0]", "sim.current_m_s"),
            ("[sim]\nimu = \"laser\"", "sim.imu"),
        ] {
            let e = config_err(text);
            assert!(e.contains(key), "{text}: {e}");
        }
        // A sidecar that does not exist is named with its key.
        let missing = crate::config::Config::parse(
            "[water]\nmedium = \"fresh\"\nhydro = \"/nonexistent/arm.hydro.toml\"",
        )
        .unwrap();
        let mut chain = models::builtin("lab_2dof").unwrap();
        let e = submerge(&missing, &mut chain, Water::FRESH, None).unwrap_err();
        assert!(format!("{e:#}").contains("water.hydro /nonexistent/arm.hydro.toml"), "{e:#}");
    }
}
