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

/// The tank test on an ROV that heaves ±0.2 m at 0.2 Hz and rolls ±5° at 0.1 Hz, the
/// controller reading its MEMS IMU (DVL-aided): kraken-ctl logs the base motion its model
/// used, and `host-cli identify --water` fits with it. The roll turns gravity in the base
/// frame, so what a fixed base hides becomes identifiable: the arm's whole displaced mass
/// (a horizontal force the offset cannot hold) and link 1's first moment across the roll
/// axis. Each link's own `rho V` is not: a buoyancy force is the same wherever it acts,
/// and link 2's is regrouped into its first moment about its joint (its frame's origin is
/// at its far end). Each combination the fit reports is within 2 % of the truth with the
/// JR3's F2 delay modelled; without it the arm's motion reads late and biases them.
#[test]
fn on_a_rolling_rov_the_logged_base_motion_identifies_the_whole_buoyancy() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let (traj, truth, fit) = (d("excite.toml"), d("truth.hydro.toml"), d("fit.hydro.toml"));
    std::fs::write(&truth, TRUTH).unwrap();
    let (ok, out, err) = run(host_cli()
        .args(["excite", "--model", "lab_2dof", "--duration", "30", "--iterations", "200", "--out"])
        .arg(&traj));
    assert!(ok, "{out}\n{err}");
    let (cfg, log) = (d("rov.toml"), d("rov.mcap"));
    std::fs::write(
        &cfg,
        format!(
            "[telemetry]\ninstance = \"test-{}-rov\"\n[log]\npath = \"{}\"\n[loop]\nrealtime = false\n\
             [hal]\nlock_dir = \"{}\"\n[water]\nmedium = \"fresh\"\nhydro = \"{}\"\n[base]\nkind = \"imu\"\n\
             [sim]\nheave_m = 0.2\nheave_hz = 0.2\nroll_deg = 5.0\nroll_hz = 0.1\nimu = \"mems-dvl\"\n\
             [scenario]\nkind = \"excitation\"\ntrajectory = \"{}\"\n",
            std::process::id(),
            log.display(),
            dir.path().display(),
            truth.display(),
            traj.display()
        ),
    )
    .unwrap();
    let (ok, out, err) =
        run(Command::new(kraken_ctl()).arg("--config").arg(&cfg).arg("--as-fast-as-possible"));
    assert!(ok && out.contains("faults: none"), "{out}\n{err}");

    // The truth: link 1 as its surface gives it, link 2 as the sidecar says.
    let mut chain = models::lab_2dof();
    chain.submerge(Water::FRESH, &models::lab_2dof_geometry()).unwrap();
    HydroFile::load(&truth).unwrap().apply(&mut chain).unwrap();
    let psi = |name: &str| -> f64 {
        let (what, link) = name.rsplit_once('_').unwrap();
        let h = chain.link_hydro()[link.parse::<usize>().unwrap() - 1];
        let m = 1000.0 * h.volume;
        match what {
            "rho_V" => m,
            "rho_V_cx" => m * h.centre.x,
            "rho_V_cy" => m * h.centre.y,
            "rho_V_cz" => m * h.centre.z,
            _ => panic!("{name}"),
        }
    };
    // Each reported combination `a + c b ... = value` against the same combination of the
    // truth; errors relative to it (at least a tenth of the arm's displaced mass times 1 cm).
    let worst = |out: &str| -> (usize, f64) {
        let (mut n, mut worst) = (0, 0.0_f64);
        for line in out.lines().filter(|l| l.starts_with("rho_V") && l.contains(" = ")) {
            let (_, combination) = line.split_at(line.find("  rho_V").unwrap() + 2);
            let (text, value) = combination.rsplit_once(" = ").unwrap();
            let words: Vec<&str> = text.split(' ').collect();
            let mut want = psi(words[0]);
            for w in words[1..].chunks(3) {
                let sign = if w[0] == "-" { -1.0 } else { 1.0 };
                want += sign * w[1].parse::<f64>().unwrap() * psi(w[2]);
            }
            let value: f64 = value.trim().parse().unwrap();
            let scale = want.abs().max(0.1 * psi("rho_V_1") * 0.01);
            worst = worst.max((value - want).abs() / scale);
            n += 1;
        }
        (n, worst)
    };
    let identify = |delay: &str| {
        let (ok, out, err) = run(host_cli()
            .args(["identify", "--model", "lab_2dof", "--water", "--sensor-delay", delay, "--out"])
            .arg(&fit)
            .arg(&log));
        assert!(ok, "{out}\n{err}");
        println!("{out}");
        out
    };
    // The simulated JR3's F2 stage lags 1.81 ms (`kraken_hal::sim::filter::Jr3Cascade::
    // group_delay_s`, pinned by the hal's tests).
    let out = identify("1.81");
    assert!(out.contains("rank 6 of 8") && out.contains("on the logged base motion"), "{out}");
    assert!(out.contains("rho_V_1 + 1.0000 rho_V_2 ="), "the whole displaced mass: {out}");
    assert!(out.contains("rho_V_cy_1 = "), "link 1 across the roll axis: {out}");
    let (n, err) = worst(&out);
    println!("with the sensor delay: {n} combinations, worst error {:.2} %", 100.0 * err);
    assert!(n == 6 && err < 0.02, "{n} combinations, worst error {err}");
    let (_, late) = worst(&identify("0"));
    println!("without it: worst error {:.2} %", 100.0 * late);
    assert!(late > 2.0 * err, "the delay matters: {late} vs {err}");

    // The rigid fit assumes a fixed base: it refuses this log, saying why, writes nothing.
    let result = d("rigid.json");
    let (ok, _, err) =
        run(host_cli().args(["identify", "--model", "lab_2dof", "--out"]).arg(&result).arg(&log));
    assert!(!ok && err.contains("recorded on a moving base") && err.contains("--water"), "{err}");
    assert!(!result.exists());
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
