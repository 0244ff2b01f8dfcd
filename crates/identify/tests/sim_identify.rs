//! Identification end to end on logs of the simulated arm (noise, quantisation, a sensor
//! offset, friction, the F/T at twice the encoder rate): the identified model predicts the
//! base wrench of a *different* trajectory within 1 % of each channel's spread.

mod common;

use std::path::Path;

use kraken_dynamics::{Chain, DhRow, HostChain, models};
use kraken_identify::source::Topics;
use kraken_identify::{FitOptions, IdentificationResult, identify_logs, validate};

fn check<const N: usize>(
    chain: Chain<N>,
    q0: [f64; N],
    f_hz: f64,
    seconds: f64,
    amplitude: f64,
    dir: &Path,
) -> IdentificationResult {
    // 70 % of each joint's speed limit.
    let speed: [f64; N] = core::array::from_fn(|j| 0.7 * chain.joints()[j].limits.velocity);
    let train = dir.join("train.mcap");
    let test = dir.join("test.mcap");
    common::simulate_log(
        chain.clone(),
        common::fourier(11, f_hz, 5, amplitude, speed, q0),
        seconds,
        3,
        &train,
    );
    common::simulate_log(
        chain.clone(),
        common::fourier(23, 1.3 * f_hz, 4, amplitude, speed, q0),
        0.6 * seconds,
        4,
        &test,
    );
    let host: HostChain = chain.resized().unwrap();
    let result = identify_logs(&host, "sim", &[train], &FitOptions::default(), &mut |_| {}).unwrap();
    println!(
        "{N} joints: {} base parameters, cond {:.1} (scaled {:.1}), cutoff {:.2} Hz, {} samples",
        result.base_parameters.len(),
        result.fit.condition_number,
        result.fit.condition_number_scaled,
        result.filter.cutoff_hz,
        result.fit.samples
    );
    for c in &result.fit.channels {
        println!("  fit {:>6}: rms {:.4} spread {:.4} ratio {:.5}", c.name, c.rms, c.spread, c.ratio);
    }
    let measured =
        validate::validate_logs(&result, &host, std::slice::from_ref(&test), &Default::default()).unwrap();
    for c in &measured.channels {
        println!("  vs measured {:>6}: rms {:.4} spread {:.4} ratio {:.5}", c.name, c.rms, c.spread, c.ratio);
    }
    let options = validate::ValidateOptions {
        topics: Topics { base_wrench: common::TRUE_WRENCH_TOPIC.into(), ..Topics::default() },
        ..Default::default()
    };
    let report = validate::validate_logs(&result, &host, &[test], &options).unwrap();
    for c in &report.channels {
        println!("  vs true {:>6}: rms {:.4} spread {:.4} ratio {:.5}", c.name, c.rms, c.spread, c.ratio);
    }
    for c in report.channels.iter().take(6) {
        assert!(c.ratio < 0.01, "{N} joints, {}: prediction error {:.4} of the spread", c.name, c.ratio);
    }
    // A real arm made these logs: some physical parameter set has the identified base
    // parameters, and the witness found predicts as the result does.
    let physical = kraken_identify::physical::check(&result);
    assert!(physical.is_physical(), "{N} joints: {:?}", physical.explanation());
    println!("  physical: margins {:?}", physical.margins);
    result
}

/// The lab arm's sensor read with the opposite sign (the base wrench alone, as the thesis
/// had it): the fit is as good as ever, but no physical arm has its base parameters, and
/// the check says so with the likely cause.
#[test]
fn a_negated_sensor_is_found_unphysical() {
    let dir = tempfile::tempdir().unwrap();
    let chain = models::lab_2dof();
    let speed: [f64; 2] = core::array::from_fn(|j| 0.7 * chain.joints()[j].limits.velocity);
    let log = dir.path().join("negated.mcap");
    let trajectory = common::fourier(11, 0.3, 5, 1.0, speed, [0.0, 0.8]);
    common::simulate_log_with_sensor_sign(chain.clone(), trajectory, 40.0, 3, &log, -1.0);
    let host: HostChain = chain.resized().unwrap();
    let options = FitOptions { use_efforts: Some(false), ..FitOptions::default() };
    let result = identify_logs(&host, "sim", &[log], &options, &mut |_| {}).unwrap();
    let physical = kraken_identify::physical::check(&result);
    let why = physical.explanation().expect("a negated sensor is no physical arm");
    println!("{why}");
    assert!(why.contains("sign convention") && why.contains("link"), "{why}");
    // The fit is as good as ever: the explanation puts the sign before a wrong model.
    assert!(why.contains("fit is good"), "{why}");
}

#[test]
fn lab_arm_predicts_a_different_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let r = check(models::lab_2dof(), [0.0, 0.8], 0.3, 40.0, 1.0, dir.path());
    // Sensor offset estimated where a base sensor can: every axis but Fz, which shares its
    // base parameter with the masses.
    let offset = r.offset.as_ref().unwrap();
    assert!(offset.confounded_with[2].iter().any(|n| n == "m_1"), "{:?}", offset.confounded_with[2]);
    assert!(offset.confounded_with[0].is_empty());
}

#[test]
fn seven_joint_arm_predicts_a_different_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    check(models::kraken_7dof(), [0.0, 0.6, 0.0, 1.0, 0.0, 0.5, 0.0], 0.25, 60.0, 0.8, dir.path());
}

/// The lab arm's log identified with another arm's geometry. A column of the wrong height
/// or with its twist the other way round is no physical arm and a poor fit, and the check
/// says a wrong model is the likelier cause. A different length or zero angle of the last
/// link only moves its frame within the body: the same arm (its parameters absorb the
/// change), found physical and fitting as well as the right model.
#[test]
fn a_log_of_another_arm_is_found_unphysical() {
    use core::f64::consts::FRAC_PI_2;
    let dir = tempfile::tempdir().unwrap();
    let chain = models::lab_2dof();
    let speed: [f64; 2] = core::array::from_fn(|j| 0.7 * chain.joints()[j].limits.velocity);
    let log = dir.path().join("lab.mcap");
    let trajectory = common::fourier(11, 0.3, 5, 1.0, speed, [0.0, 0.8]);
    common::simulate_log(chain.clone(), trajectory, 40.0, 3, &log);
    let links = [chain.links()[0].inertia, chain.links()[1].inertia];
    let fit = |rows: [DhRow; 2]| {
        let mut model: Chain<2> = Chain::from_standard_dh(&rows, &links).unwrap();
        for j in 0..2 {
            model.set_limits(j, chain.joints()[j].limits).unwrap();
            model.set_friction(j, chain.joints()[j].friction).unwrap();
        }
        let host: HostChain = model.resized().unwrap();
        let result =
            identify_logs(&host, "sim", std::slice::from_ref(&log), &FitOptions::default(), &mut |_| {})
                .unwrap();
        kraken_identify::physical::check(&result)
    };
    let link2 = DhRow::revolute(0.0, 0.3, 0.0, -FRAC_PI_2);
    let right = fit([DhRow::revolute(0.25, 0.0, -FRAC_PI_2, 0.0), link2]);
    assert!(right.is_physical(), "{:?}", right.explanation());
    let right_fit = right.worst_fit.clone().unwrap().1;
    assert!(right_fit < 0.03, "{right_fit}");
    for (what, rows) in [
        ("twist flipped", [DhRow::revolute(0.25, 0.0, FRAC_PI_2, 0.0), link2]),
        ("column 0.10 m", [DhRow::revolute(0.10, 0.0, -FRAC_PI_2, 0.0), link2]),
    ] {
        let check = fit(rows);
        let why = check.explanation().unwrap_or_else(|| panic!("{what}: found physical"));
        println!("{what}: {why}");
        assert!(why.contains("fit is poor") && why.contains("wrong model"), "{what}: {why}");
    }
    for (what, row) in [
        ("last link 0.5 m", DhRow::revolute(0.0, 0.5, 0.0, -FRAC_PI_2)),
        ("no offset", DhRow::revolute(0.0, 0.3, 0.0, 0.0)),
    ] {
        let check = fit([DhRow::revolute(0.25, 0.0, -FRAC_PI_2, 0.0), row]);
        assert!(check.is_physical(), "{what}: {:?}", check.explanation());
        assert!((check.worst_fit.unwrap().1 - right_fit).abs() < 1e-3, "{what}");
    }
}

/// The 7-joint arm with a light wrist, as public arms are built (link 7 of 0.17 kg with
/// moments of about 1e-4 kg·m², links 5 and 6 of 0.3 and 0.2 kg): the distal links'
/// inertias are at the noise level of a base sensor's fit, so some of their base
/// parameters are zero within their uncertainty and a slightly negative estimate must
/// not make the arm unphysical.
fn light_wrist() -> Chain<7> {
    use kraken_dynamics::{RigidInertia, Vec3};
    let mut chain = models::kraken_7dof();
    for (link, mass, radius, length) in
        [(4, 0.30, 0.040, 0.10), (5, 0.20, 0.035, 0.08), (6, 0.17, 0.035, 0.06)]
    {
        let body = RigidInertia::solid_cylinder(mass, radius, length, 2, Vec3::new(0.0, 0.0, 0.01));
        chain.set_link_inertia(link, body).unwrap();
    }
    chain
}

#[test]
fn a_light_wrist_is_found_physical_and_its_negated_sensor_and_a_wrong_model_are_not() {
    let dir = tempfile::tempdir().unwrap();
    let chain = light_wrist();
    let q0 = [0.0, 0.6, 0.0, 1.0, 0.0, 0.5, 0.0];
    let result = check(chain.clone(), q0, 0.25, 60.0, 0.8, dir.path());
    for b in result.base_parameters.iter().filter(|b| b.definition.ends_with("_7")) {
        println!("  {}: {:.3e} +- {:.1e}", b.definition, b.value, b.std);
    }
    // The same arm's sensor read with the opposite sign: refused, the sign named.
    let speed: [f64; 7] = core::array::from_fn(|j| 0.7 * chain.joints()[j].limits.velocity);
    let negated = dir.path().join("negated.mcap");
    let trajectory = common::fourier(11, 0.25, 5, 0.8, speed, q0);
    common::simulate_log_with_sensor_sign(chain.clone(), trajectory, 60.0, 3, &negated, -1.0);
    let host: HostChain = chain.resized().unwrap();
    let options = FitOptions { use_efforts: Some(false), ..FitOptions::default() };
    let result = identify_logs(&host, "sim", &[negated], &options, &mut |_| {}).unwrap();
    let why = kraken_identify::physical::check(&result).explanation().expect("a negated sensor is no arm");
    println!("negated: {why}");
    assert!(why.contains("sign convention"), "{why}");
    // The light wrist's log identified with the elbow's twist the other way round: another
    // arm, no physical one, a poor fit.
    let log = dir.path().join("train.mcap");
    // models::kraken_7dof's table with row 4's twist -pi/2 turned to +pi/2.
    use core::f64::consts::FRAC_PI_2;
    let rows = [
        DhRow::revolute(0.20, 0.0, -FRAC_PI_2, 0.0),
        DhRow::revolute(0.0, 0.0, FRAC_PI_2, 0.0),
        DhRow::revolute(0.40, 0.0, FRAC_PI_2, 0.0),
        DhRow::revolute(0.0, 0.0, FRAC_PI_2, 0.0),
        DhRow::revolute(0.39, 0.0, -FRAC_PI_2, 0.0),
        DhRow::revolute(0.0, 0.0, FRAC_PI_2, 0.0),
        DhRow::revolute(0.12, 0.0, 0.0, 0.0),
    ];
    let links: [_; 7] = core::array::from_fn(|i| chain.links()[i].inertia);
    let mut wrong: Chain<7> = Chain::from_standard_dh(&rows, &links).unwrap();
    for j in 0..7 {
        wrong.set_limits(j, chain.joints()[j].limits).unwrap();
        wrong.set_friction(j, chain.joints()[j].friction).unwrap();
    }
    wrong.set_tool(*chain.tool());
    let host: HostChain = wrong.resized().unwrap();
    let result = identify_logs(&host, "sim", &[log], &FitOptions::default(), &mut |_| {}).unwrap();
    let why = kraken_identify::physical::check(&result).explanation().expect("another arm's model");
    println!("wrong model: {why}");
    assert!(why.contains("wrong model"), "{why}");
}

/// A model whose a-priori mass of the lab arm's second link is a twelfth of the arm's: the
/// data cannot see that mass separately (it shares a base parameter with the other and the
/// offset), so the a-priori value fills it and, with the identified first moments, puts the
/// link's centre of mass 1.8 m out and its inertia about it negative. The result's vector
/// moves what the data cannot see until every link is physical (the dynamics crate's own
/// check of the principal moments, a second formulation of the pseudo-inertia's), with its
/// base parameters exactly the estimates.
#[test]
fn a_result_s_links_are_physical_when_its_base_parameters_are() {
    let dir = tempfile::tempdir().unwrap();
    let arm = models::lab_2dof();
    let speed: [f64; 2] = core::array::from_fn(|j| 0.7 * arm.joints()[j].limits.velocity);
    let log = dir.path().join("train.mcap");
    common::simulate_log(arm.clone(), common::fourier(11, 0.3, 5, 1.0, speed, [0.0, 0.8]), 40.0, 3, &log);
    let mut model: HostChain = arm.resized().unwrap();
    let link = model.links()[1].inertia;
    let light = kraken_dynamics::RigidInertia::new(0.05, link.com, link.inertia_com);
    model.set_link_inertia(1, light).unwrap();
    let options = FitOptions { use_efforts: Some(false), ..FitOptions::default() };
    let result = identify_logs(&model, "sim", &[log], &options, &mut |_| {}).unwrap();
    let m2 = result.parameter_names.iter().position(|n| n == "m_2").unwrap();
    assert_eq!(result.prior[m2], 0.05);
    assert!(result.parameters[m2] > 0.05, "m_2 = {}", result.parameters[m2]);
    let identified = result.apply_to(&model, Path::new("result")).unwrap();
    let report = identified.consistency();
    assert!(report.is_consistent(), "{report}");
    for b in &result.base_parameters {
        let value: f64 = b
            .terms
            .iter()
            .map(|(n, c)| c * result.parameters[result.parameter_names.iter().position(|p| p == n).unwrap()])
            .sum();
        assert!(
            (value - b.value).abs() <= 1e-9 * b.value.abs().max(1.0),
            "{}: {value} against {}",
            b.name,
            b.value
        );
    }
    assert!(kraken_identify::physical::check(&result).is_physical());
}
