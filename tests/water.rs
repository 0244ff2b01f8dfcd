//! The tank test end to end, as a user runs it: `host-cli excite` designs a trajectory for
//! the lab arm, `kraken-ctl` runs it on the simulated arm in fresh water (its link 2 as a
//! sidecar file says, not as the model's surface gives it), `host-cli identify --water`
//! fits the buoyancy and writes a sidecar, and `kraken-ctl` runs with that sidecar.

use std::process::Command;

mod common;
use common::{host_cli, kraken_ctl, run};

use kraken_dynamics::{Water, models};
use kraken_formats::hydro::HydroFile;

/// The truth: link 2 displaces 0.324 L (the surface says 0.27 L) with its centre of buoyancy
/// at (-0.12, 0.01, 0.029) m in its frame.
const TRUTH: &str = r#"format = "kraken-hydro/1"
density = 1000.0

[links.link2]
volume_m3 = 0.000324
centre_m = [-0.12, 0.01, 0.029]
"#;

#[test]
fn a_tank_test_identifies_the_buoyancy_and_kraken_ctl_runs_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let (traj, log, fit, truth) =
        (d("excite.toml"), d("tank.mcap"), d("fit.hydro.toml"), d("truth.hydro.toml"));
    std::fs::write(&truth, TRUTH).unwrap();
    let (ok, out, err) = run(host_cli()
        .args(["excite", "--model", "lab_2dof", "--duration", "30", "--iterations", "200", "--out"])
        .arg(&traj));
    assert!(ok, "{out}\n{err}");
    let config = |name: &str, extra: &str| {
        let cfg = d(&format!("{name}.toml"));
        std::fs::write(
            &cfg,
            format!(
                "[telemetry]\ninstance = \"test-{}-{name}\"\n[log]\npath = \"{}\"\n[loop]\nrealtime = false\n\
                 [hal]\nlock_dir = \"{}\"\n{extra}",
                std::process::id(),
                d(&format!("{name}.mcap")).display(),
                dir.path().display()
            ),
        )
        .unwrap();
        cfg
    };
    let cfg = config(
        "tank",
        &format!(
            "[water]\nmedium = \"fresh\"\nhydro = \"{}\"\n[scenario]\nkind = \"excitation\"\ntrajectory = \"{}\"\n",
            truth.display(),
            traj.display()
        ),
    );
    let (ok, out, err) =
        run(Command::new(kraken_ctl()).arg("--config").arg(&cfg).arg("--as-fast-as-possible"));
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("faults: none") && out.contains("in fresh water"), "{out}");
    assert_eq!(d("tank.mcap"), log);

    let (ok, out, err) =
        run(host_cli().args(["identify", "--model", "lab_2dof", "--water", "--out"]).arg(&fit).arg(&log));
    assert!(ok, "{out}\n{err}");
    println!("{out}");
    assert!(out.contains("rank 4 of 8"), "{out}");
    assert!(out.contains("rho_V_cx_2 + 0.3000 rho_V_2 ="), "the regrouping is named: {out}");
    assert!(out.contains("not from these logs"), "{out}");

    // What the written sidecar gives link 2, against the truth: the moments the data see.
    let file = HydroFile::load(&fit).unwrap();
    let mut chain = models::lab_2dof();
    chain.submerge(Water::FRESH, &models::lab_2dof_geometry()).unwrap();
    file.apply(&mut chain).unwrap();
    let h = chain.link_hydro()[1];
    let (m, c) = (1000.0 * h.volume, h.centre);
    let (m_true, c_true) = (0.324, [-0.12, 0.01, 0.029]);
    let about_axis = m * c.x + 0.3 * m;
    let about_axis_true = m_true * c_true[0] + 0.3 * m_true;
    assert!((about_axis / about_axis_true - 1.0).abs() < 0.02, "{about_axis} vs {about_axis_true}");
    assert!(
        (m * c.y - m_true * c_true[1]).abs() < 0.02 * m_true * 0.1,
        "{} vs {}",
        m * c.y,
        m_true * c_true[1]
    );

    // kraken-ctl takes the fitted sidecar as its water model.
    let cfg = config(
        "fitted",
        &format!("[water]\nmedium = \"fresh\"\nhydro = \"{}\"\n[scenario]\nkind = \"hold\"\n", fit.display()),
    );
    let (ok, out, err) = run(Command::new(kraken_ctl()).arg("--config").arg(&cfg).args([
        "--as-fast-as-possible",
        "--duration",
        "2",
    ]));
    assert!(ok && out.contains("faults: none"), "{out}\n{err}");
}

/// `--water` on a model in air with bad settings is refused by name.
#[test]
fn a_bad_water_fit_is_refused_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.toml");
    let (ok, _, err) = run(host_cli()
        .args(["identify", "--model", "lab_2dof", "--water", "--density", "10", "--out"])
        .arg(&out)
        .arg(dir.path().join("none.mcap")));
    assert!(!ok && err.contains("--density"), "{err}");
    let (ok, _, err) = run(host_cli()
        .args(["identify", "--model", "lab_2dof", "--density", "1000", "--out"])
        .arg(&out)
        .arg("a.mcap"));
    assert!(!ok && err.contains("--water"), "{err}");
    // Settings of the rigid fit that the water fit has no use for are refused, not ignored.
    let (ok, _, err) = run(host_cli()
        .args(["identify", "--model", "lab_2dof", "--water", "--torques", "--out"])
        .arg(&out)
        .arg("a.mcap"));
    assert!(!ok && err.contains("--torques"), "{err}");
}
