//! The identification workflow end to end, as a user runs it: `host-cli excite` designs a
//! trajectory for the lab arm, `kraken-ctl` runs it on the simulated arm (as fast as
//! possible) and logs it, `host-cli identify` fits the model to that log and `host-cli
//! validate` predicts it. Plus the refusals of `excite`.

use std::process::Command;

mod common;
use common::{host_cli, kraken_ctl, run, validate_lab};

use kraken_formats::excitation::ExcitationFile;
use kraken_telemetry::log::read_log;

/// The scaled condition number on the line of `excite`'s output that starts with `prefix`.
fn condition(out: &str, prefix: &str) -> f64 {
    let line =
        out.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("no `{prefix}` in {out}"));
    let after = line.split("): ").nth(1).expect("the number after the colon");
    after.split(' ').next().unwrap().parse().unwrap()
}

#[test]
fn excite_run_on_the_simulated_arm_then_identify() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let (traj, log, result) = (d("excite.toml"), d("run.mcap"), d("result.json"));
    let (ok, out, err) = run(host_cli().args(["excite", "--model", "lab_2dof", "--duration", "30"]).args([
        "--iterations",
        "300",
        "--out",
        traj.to_str().unwrap(),
    ]));
    assert!(ok, "{out}\n{err}");
    println!("{out}");
    let (before, after) =
        (condition(&out, "condition number before"), condition(&out, "condition number after"));
    assert!(after < before, "{before} -> {after}");
    assert!(out.contains(&format!("wrote {}", traj.display())), "{out}");
    let file = ExcitationFile::load(&traj).unwrap();
    assert_eq!(file.joint_names, ["joint1", "joint2"]);
    assert_eq!((file.periods, file.duration_s), (3, 30.0));
    assert!((file.condition.scaled - after).abs() < 0.05 * after);

    let cfg = d("kraken.toml");
    std::fs::write(
        &cfg,
        format!(
            "[telemetry]\ninstance = \"test-{}-excite\"\n[log]\npath = \"{}\"\n[loop]\nrealtime = false\n\
             [scenario]\nkind = \"excitation\"\ntrajectory = \"{}\"\n",
            std::process::id(),
            log.display(),
            traj.display()
        ),
    )
    .unwrap();
    let (ok, out, err) =
        run(Command::new(kraken_ctl()).arg("--config").arg(&cfg).arg("--as-fast-as-possible"));
    assert!(ok, "{out}\n{err}");
    println!("{out}");
    assert!(out.contains("faults: none"), "{out}");
    assert!(out.contains("position (excitation"), "{out}");

    // The arm followed the design: within its limits (plus the tracking error), and it
    // reached both ends of each joint's swing.
    let recorded = read_log(&log).unwrap();
    assert!(!recorded.truncated);
    let t_end = recorded.joint_states.last().unwrap().stamp_ns as f64 * 1e-9;
    assert!(t_end > 30.0 && t_end < 60.0, "the log ends at {t_end} s (simulated time)");
    for j in 0..2 {
        let q: Vec<f64> = recorded.joint_states.iter().map(|m| m.position[j]).collect();
        let (lo, hi) = q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        assert!(
            lo > file.limits.lower[j] - 0.01 && hi < file.limits.upper[j] + 0.01,
            "joint {j}: {lo}..{hi}"
        );
        let f = file.fourier::<2>().unwrap();
        let designed = (0..30_000).map(|k| f.at(k as f64 * 1e-3).q[j]);
        let (dlo, dhi) = designed.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        assert!(
            (lo - dlo).abs() < 0.01 && (hi - dhi).abs() < 0.01,
            "joint {j}: ran {lo}..{hi}, designed {dlo}..{dhi}"
        );
    }

    let (ok, out, err) = run(host_cli()
        .args(["identify", "--model", "lab_2dof", "--no-torques", "--out"])
        .arg(&result)
        .arg(&log));
    assert!(ok, "{out}\n{err}");
    println!("{out}");
    assert!(out.contains("18 base parameters"), "{out}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&result).unwrap()).unwrap();
    let scaled = r["fit"]["condition_number_scaled"].as_f64().unwrap();
    println!("designed (one period, unweighted) {after:.2}, identify's (whole log, weighted) {scaled:.2}");
    assert!(scaled < 100.0, "{scaled}");

    for (name, ratio) in validate_lab(&result, &log, &d("validate.json")).1 {
        assert!(ratio < 0.05, "{name}: {ratio}");
    }
}

#[test]
fn bad_excite_settings_are_refused_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.toml");
    for (flag, value) in [
        ("--harmonics", "0"),
        ("--harmonics", "9"),
        ("--fundamental", "0"),
        ("--fundamental", "-0.5"),
        ("--fundamental", "NaN"),
        ("--duration", "0"),
        ("--max-acceleration", "nan"),
        ("--iterations", "0"),
    ] {
        let (ok, stdout, err) = run(host_cli()
            .args(["excite", "--model", "lab_2dof", "--out"])
            .arg(&out)
            .arg(format!("{flag}={value}")));
        assert!(!ok, "{flag} {value}: {stdout}");
        assert!(err.contains(flag), "{flag} {value}: {err}");
        assert!(!out.exists());
    }
    let (ok, _, err) = run(host_cli().args(["excite", "--model", "octopus", "--out"]).arg(&out));
    assert!(!ok && err.contains("neither a built-in"), "{err}");
}

/// The README's identification steps, as written (a 60 s design identified with the joint
/// efforts, validated on a second design): every channel, torques included, within 2 % of
/// its spread. Regression: the ideal sign of the Coulomb term chattered at rest and the
/// torque channels were 10-13 % off; the ideal sign (`--coulomb-band 0`) still is.
#[test]
fn readme_steps_predict_every_channel_within_two_percent() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let ctl = kraken_ctl();
    for (name, extra) in [("excite", vec![]), ("check", vec!["--seed", "2", "--duration", "30"])] {
        let traj = d(&format!("{name}.toml"));
        let (ok, out, err) =
            run(host_cli().args(["excite", "--model", "lab_2dof"]).args(&extra).arg("--out").arg(&traj));
        assert!(ok, "{out}\n{err}");
        let cfg = d(&format!("{name}-run.toml"));
        std::fs::write(
            &cfg,
            format!(
                "[telemetry]\ninstance = \"test-{}-readme-{name}\"\n[log]\npath = \"{}\"\n[loop]\nrealtime = false\n\
                 [scenario]\nkind = \"excitation\"\ntrajectory = \"{}\"\n",
                std::process::id(),
                d(&format!("{name}.mcap")).display(),
                traj.display()
            ),
        )
        .unwrap();
        let (ok, out, err) = run(Command::new(&ctl).arg("--config").arg(&cfg).arg("--as-fast-as-possible"));
        assert!(ok && out.contains("faults: none"), "{out}\n{err}");
    }
    let ratios = |band: &str| {
        let (result, json) = (d(&format!("result-{band}.json")), d(&format!("validate-{band}.json")));
        let (ok, out, err) = run(host_cli()
            .args(["identify", "--model", "lab_2dof", "--coulomb-band", band, "--out"])
            .arg(&result)
            .arg(d("excite.mcap")));
        assert!(ok, "{out}\n{err}");
        let (out, ratios) = validate_lab(&result, &d("check.mcap"), &json);
        println!("--coulomb-band {band}:\n{out}");
        ratios
    };
    let default = ratios(&kraken_identify::estimate::DEFAULT_COULOMB_BAND_RAD_S.to_string());
    assert_eq!(default.len(), 8, "six wrench and two torque channels: {default:?}");
    for (name, ratio) in &default {
        assert!(*ratio < 0.02, "{name}: {:.2} % of its spread", 100.0 * ratio);
    }
    let ideal = ratios("0");
    assert!(ideal.iter().filter(|(n, _)| n.starts_with("tau")).all(|(_, r)| *r > 0.05), "{ideal:?}");
}
