//! Buoyancy from a simulated tank test (`kraken_identify::water`): the lab arm in fresh
//! water, its true displaced volumes and centres of buoyancy different from the model's
//! (a model built from the collision surface, 20 % and a few centimetres off), excited by
//! a Fourier trajectory and logged as a real setup logs. The fit recovers what the data can
//! tell apart and names the rest.

mod common;

use kraken_dynamics::{Chain, HostChain, LinkHydro, Vec3, Water, models};
use kraken_identify::water::{BUOYANCY_PER_LINK, WaterOptions, identify_water};

/// The lab arm in fresh water as the surface gives it.
fn modelled() -> Chain<2> {
    let mut chain = models::lab_2dof();
    chain.submerge(Water::FRESH, &models::lab_2dof_geometry()).unwrap();
    chain
}

#[test]
fn a_tank_test_recovers_the_buoyancy_the_data_can_see() {
    let model = modelled();
    // The truth: each link displaces 20 % more, its centre of buoyancy moved.
    let mut truth = model.clone();
    for (i, shift) in [Vec3::new(0.01, -0.02, 0.015), Vec3::new(0.03, 0.01, -0.02)].iter().enumerate() {
        let h = model.link_hydro()[i];
        truth.set_link_hydro(i, LinkHydro { volume: 1.2 * h.volume, centre: h.centre + shift, ..h }).unwrap();
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("tank.mcap");
    let speed: [f64; 2] = core::array::from_fn(|j| 0.7 * truth.joints()[j].limits.velocity);
    let trajectory = common::fourier(11, 0.3, 5, 1.0, speed, [0.0, 0.8]);
    common::simulate_log(truth.clone(), trajectory, 40.0, 3, &log);
    let host: HostChain = model.resized().unwrap();
    let fit = identify_water(&host, &[log], &WaterOptions::default()).unwrap();
    let rho = 1000.0;
    let expected = |link: usize, k: usize| {
        let h = truth.link_hydro()[link];
        if k == 0 { rho * h.volume } else { rho * h.volume * h.centre[k - 1] }
    };
    for e in &fit.estimates {
        println!(
            "{:<14} {:>10.5} (model {:>9.5}) ± {:?}  {:?}",
            e.name, e.value, e.prior, e.std, e.combination
        );
    }
    println!(
        "rank {} of 8, condition {:.1}, {} samples, residual RMS {:?}",
        fit.rank, fit.condition, fit.samples, fit.residual_rms
    );
    // On a fixed base buoyancy is a vertical force, constant in the base frame: the sensor
    // offset's. What the data see are the moments of each link's buoyancy that turn with it:
    // link 1 (turning about the vertical) its first moment across the vertical, link 2
    // (about a horizontal axis) its first moment across that axis, about the axis.
    let truth_psi: Vec<f64> = (0..2)
        .flat_map(|i| (0..BUOYANCY_PER_LINK).map(move |k| (i, k)))
        .map(|(i, k)| expected(i, k))
        .collect();
    let index = |name: &str| fit.estimates.iter().position(|e| e.name == name).unwrap();
    let mut seen = Vec::new();
    for (i, e) in fit.estimates.iter().enumerate().take(8) {
        let Some((text, value)) = &e.combination else { continue };
        // The same combination of the true parameters, from its text's coefficients.
        let mut want = truth_psi[i];
        let words: Vec<&str> = text.split(' ').collect();
        for w in words[1..].chunks(3) {
            let sign = if w[0] == "-" { -1.0 } else { 1.0 };
            let c: f64 = w[1].parse().unwrap();
            want += sign * c * truth_psi[index(w[2])];
        }
        let scale = want.abs().max(0.01 * truth_psi[BUOYANCY_PER_LINK]);
        assert!((value - want).abs() < 0.02 * scale, "{text}: {value} vs {want}");
        seen.push(e.name.clone());
    }
    assert_eq!(seen, ["rho_V_cx_1", "rho_V_cz_1", "rho_V_cx_2", "rho_V_cy_2"], "the identifiable set");
    // The vertical force of each link's buoyancy is the offset's: named, kept at the model.
    for name in ["rho_V_1", "rho_V_2"] {
        let e = &fit.estimates[index(name)];
        assert!(e.std.is_none() && e.value == e.prior && e.combination.is_none(), "{e:?}");
    }
    assert_eq!(fit.rank, 4);
    assert!(fit.condition < 100.0, "{}", fit.condition);
}

/// A model in air, or no log, is refused by name.
#[test]
fn a_dry_model_is_refused() {
    let host: HostChain = models::lab_2dof().resized().unwrap();
    let e = identify_water(&host, &["x.mcap".into()], &WaterOptions::default()).unwrap_err();
    assert!(e.to_string().contains("not in water"), "{e}");
}

/// A link the model gives no volume, under first moments the data see, has no centre of
/// buoyancy to write: refused with its name, not kept at the model's zero volume while the
/// fitted moments are dropped (as before).
#[test]
fn a_link_without_volume_under_fitted_moments_is_refused_by_name() {
    let truth = modelled();
    let mut model = truth.clone();
    let h = model.link_hydro()[1];
    model.set_link_hydro(1, LinkHydro { volume: 0.0, ..h }).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("tank.mcap");
    let speed: [f64; 2] = core::array::from_fn(|j| 0.7 * truth.joints()[j].limits.velocity);
    common::simulate_log(truth.clone(), common::fourier(11, 0.3, 5, 1.0, speed, [0.0, 0.8]), 20.0, 5, &log);
    let host: HostChain = model.resized().unwrap();
    let fit = identify_water(&host, &[log], &WaterOptions::default()).unwrap();
    // Link 1 keeps the model's volume, its centre from the fitted moments.
    let first = fit.link_hydro(&host, 0).unwrap();
    assert_eq!(first.volume, truth.link_hydro()[0].volume);
    let e = fit.link_hydro(&host, 1).unwrap_err();
    let name = host.links()[1].name.as_str().to_owned();
    assert!(
        matches!(&e, kraken_identify::IdentifyError::NoVolume { link, std: None, .. } if *link == name),
        "{e:?}"
    );
    assert!(e.to_string().contains(&format!("link {name}")) && e.to_string().contains("no volume"), "{e}");
}
