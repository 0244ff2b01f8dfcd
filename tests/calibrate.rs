//! The sensor calibration as a user runs it: `kraken-ctl` holds the simulated lab arm, whose
//! JR3 is mounted turned and offset, still in a few poses (`[scenario] kind = "poses"`) and
//! logs it; `host-cli calibrate` finds the mounting rotation and the bias from that log; the
//! `[sensor]` keys it writes make the next run measure a push right. Plus its refusals.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{host_cli, kraken_ctl, run, validate_lab};

use nalgebra::Rotation3;

/// kraken-ctl on the simulated arm with `extra` config, logging to `dir/name.mcap`.
fn kraken_run(dir: &Path, name: &str, extra: &str, args: &[&str]) -> (PathBuf, String) {
    let log = dir.join(format!("{name}.mcap"));
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(
        &cfg,
        format!(
            "[telemetry]\ninstance = \"test-{}-cal-{name}\"\n[log]\npath = \"{}\"\n[loop]\nrealtime = false\n{extra}",
            std::process::id(),
            log.display()
        ),
    )
    .unwrap();
    let (ok, out, err) =
        run(Command::new(kraken_ctl()).arg("--config").arg(&cfg).arg("--as-fast-as-possible").args(args));
    assert!(ok, "{out}\n{err}");
    (log, out)
}

/// The simulated sensor's true mounting.
const XYZ: [f64; 3] = [0.01, -0.02, -0.05];
const RPY: [f64; 3] = [0.15, -0.1, 2.0];
/// `SensorModel::LAB`'s bias (sensor frame), which the simulator adds to every reading.
const BIAS: [f64; 6] = [1.5, -0.8, 3.0, 0.12, -0.05, 0.02];

fn sim_section() -> String {
    format!("[sim]\nsensor_xyz = {XYZ:?}\nsensor_rpy = {RPY:?}\n")
}

#[test]
fn calibrate_recovers_a_mis_mounted_sensor_from_a_static_poses_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let poses = "[scenario]\nkind = \"poses\"\nposes = [[0.0, 1.57], [0.8, 1.2], [-0.8, 1.0], [0.0, 0.5]]\n\
                 hold_s = 3.0\n";
    let (log, out) = kraken_run(dir.path(), "poses", &format!("{}{poses}", sim_section()), &[]);
    assert!(out.contains("faults: none"), "{out}");

    let (toml, json) = (d("sensor.toml"), d("cal.json"));
    let xyz = format!("{},{},{}", XYZ[0], XYZ[1], XYZ[2]);
    let (ok, out, err) = run(host_cli()
        .args(["calibrate", "--model", "lab_2dof", "--yaw", "fit", "--mounting-xyz", &xyz])
        .args(["--out", toml.to_str().unwrap(), "--json", json.to_str().unwrap(), log.to_str().unwrap()]));
    assert!(ok, "{out}\n{err}");
    println!("{out}{err}");
    assert!(out.contains("[sensor]") && out.contains("mounting_rpy = ["), "{out}");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let cal = &doc["calibration"];
    assert_eq!(cal["poses"], 4, "{cal}");
    let num = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();
    let rpy = &cal["mounting_rpy"];
    let got = Rotation3::from_euler_angles(num(rpy, 0), num(rpy, 1), num(rpy, 2));
    let truth = Rotation3::from_euler_angles(RPY[0], RPY[1], RPY[2]);
    let angle = got.angle_to(&truth);
    // Tolerances: 1 mrad of rotation, 20 mN and 2 mN·m of bias (the simulator's noise is
    // 0.05 N and 0.004 N·m per 8 kHz sample; the poses average seconds of it).
    assert!(angle < 1e-3, "rotation off by {angle} rad: {rpy}");
    let bias = &cal["bias"];
    for k in 0..6 {
        let tol = if k < 3 { 0.02 } else { 0.002 };
        assert!((num(bias, k) - BIAS[k]).abs() < tol, "bias {bias} against {BIAS:?}");
    }

    // The keys as written make the default scenario measure its 0.15 N push.
    let (_, out) = kraken_run(
        dir.path(),
        "after",
        &format!("{}{}", sim_section(), std::fs::read_to_string(&toml).unwrap()),
        &[],
    );
    assert!(out.contains("faults: none"), "{out}");
    let peak: f64 = out
        .lines()
        .find_map(|l| l.strip_prefix("peak estimated external force: "))
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse().ok())
        .expect("summary has the peak force");
    assert!((peak - 0.15).abs() < 0.03, "peak {peak} N for a 0.15 N push\n{out}");
}

/// A drawn truth's mounting error (`[sim] truth`, the term `mounting` alone): the poses run
/// writes it beside its log, and `host-cli calibrate`, told only the translation, finds the
/// rotation the sidecar says within 1 mrad (the model is the arm's: `--yaw fit`).
#[test]
fn calibrate_finds_the_mounting_error_a_drawn_truth_wrote_beside_its_log() {
    let dir = tempfile::tempdir().unwrap();
    let poses = "[scenario]\nkind = \"poses\"\nposes = [[0.0, 1.57], [0.8, 1.2], [-0.8, 1.0], [0.0, 0.5]]\n\
                 hold_s = 3.0\n[sim]\ntruth = { seed = 4, terms = [\"mounting\"] }\n";
    let (log, out) = kraken_run(dir.path(), "drawn", poses, &[]);
    assert!(out.contains("faults: none"), "{out}");
    let truth = kraken_formats::truth::TruthFile::load(&dir.path().join("drawn.truth.json")).unwrap();
    assert_eq!(truth.terms, ["mounting"]);
    let (xyz, rpy) = (truth.mounting.xyz_m, truth.mounting.rpy_rad);
    let json = dir.path().join("cal.json");
    let (ok, out, err) = run(host_cli()
        .args([
            "calibrate",
            "--model",
            "lab_2dof",
            // The model is the arm's own: its yaw can be fitted.
            "--yaw",
            "fit",
            // `=`: a value that starts with a minus sign is not an option.
            &format!("--mounting-xyz={},{},{}", xyz[0], xyz[1], xyz[2]),
        ])
        .args(["--json", json.to_str().unwrap(), log.to_str().unwrap()]));
    assert!(ok, "{out}\n{err}");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let found = &doc["calibration"]["mounting_rpy"];
    let num = |i: usize| found[i].as_f64().unwrap();
    let got = Rotation3::from_euler_angles(num(0), num(1), num(2));
    let drawn = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    println!(
        "drawn mounting error {:.2} mrad, calibration off by {:.3} mrad",
        drawn.angle() * 1e3,
        got.angle_to(&drawn) * 1e3
    );
    assert!(drawn.angle() > 5e-3, "seed 4 draws a visible error: {rpy:?}");
    assert!(got.angle_to(&drawn) < 1e-3, "calibration {found} against the truth {rpy:?}");
}

#[test]
fn calibrate_refuses_logs_without_enough_static_poses() {
    let dir = tempfile::tempdir().unwrap();
    // 1.5 s of holding one pose: not 1 s settling + 1 s at rest.
    let (log, _) = kraken_run(
        dir.path(),
        "hold",
        "[controller]\nmode = \"position\"\n[scenario]\nkind = \"hold\"\n",
        &["--duration", "1.5"],
    );
    let log = log.to_str().unwrap();
    let (ok, _, err) = run(host_cli().args(["calibrate", "--model", "lab_2dof", log]));
    assert!(!ok);
    assert!(err.contains("not at rest long enough"), "{err}");
    // Shorter windows accepted: one pose, too few for a rotation.
    let (ok, _, err) = run(host_cli().args([
        "calibrate",
        "--model",
        "lab_2dof",
        "--settle",
        "0.2",
        "--min-rest",
        "0.5",
        log,
    ]));
    assert!(!ok);
    assert!(err.contains("1 static pose(s), at least 3"), "{err}");
    let (ok, _, err) = run(host_cli().args(["calibrate", "--model", "lab_2dof", "--settle", "nan", log]));
    assert!(!ok && err.contains("rest options"), "{err}");
    let (ok, _, err) = run(host_cli().args(["calibrate", "--model", "lab_2dof", "/nonexistent.mcap"]));
    assert!(!ok && err.contains("nonexistent"), "{err}");
}

/// The calibration in the pipeline, on an arm that is not its model (`[sim] truth`, every
/// term but the cable, seed 1: masses, centres of mass, joint zeros, the sensor's mounting,
/// amplifier gains, friction): `host-cli calibrate` on a poses run finds the sensor's tilt,
/// `host-cli identify --sensor` fits an excitation run through it, and on a second
/// trajectory `host-cli validate` finds that model better than the one fitted without:
/// above all Mz, into which the tilt turns the large moments about x and y.
#[test]
fn the_model_identified_through_the_calibration_beats_the_one_without() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let truth = "[sim]\ntruth = { seed = 1, terms = [\"inertia\", \"joint_offsets\", \"mounting\", \
                 \"amplifier_gains\", \"friction\"] }\n";
    let poses = "[scenario]\nkind = \"poses\"\nposes = [[0.0, 1.57], [0.8, 1.2], [-0.8, 1.0], [0.0, 0.5], \
                 [1.5, 1.9], [-1.5, 0.3]]\nhold_s = 3.0\n";
    let (log, _) = kraken_run(dir.path(), "poses", &format!("{truth}{poses}"), &[]);
    let sensor = d("sensor.toml");
    let (ok, out, err) =
        run(host_cli().args(["calibrate", "--model", "lab_2dof", "--out"]).arg(&sensor).arg(&log));
    assert!(ok, "{out}\n{err}");
    let drawn = kraken_formats::truth::TruthFile::load(&d("poses.truth.json")).unwrap().mounting.rpy_rad;
    let found = kraken_formats::identification::SensorMounting::load_toml(&sensor).unwrap().rpy_rad;
    let vertical =
        |r: [f64; 3]| Rotation3::from_euler_angles(r[0], r[1], r[2]).inverse() * nalgebra::Vector3::z();
    let tilt_error = (vertical(found) - vertical(drawn)).norm();
    println!(
        "drawn mounting {drawn:?}, calibrated {found:?}: the vertical off by {:.3} mrad",
        tilt_error * 1e3
    );
    assert!(tilt_error < 1e-3, "the tilt off by {tilt_error} rad");

    let mut logs = Vec::new();
    for (name, design) in
        [("excite", vec!["--duration", "30"]), ("check", vec!["--seed", "2", "--duration", "20"])]
    {
        let traj = d(&format!("{name}-design.toml"));
        let (ok, out, err) =
            run(host_cli().args(["excite", "--model", "lab_2dof"]).args(&design).arg("--out").arg(&traj));
        assert!(ok, "{out}\n{err}");
        let scenario = format!("[scenario]\nkind = \"excitation\"\ntrajectory = \"{}\"\n", traj.display());
        let (log, out) = kraken_run(dir.path(), name, &format!("{truth}{scenario}"), &[]);
        assert!(out.contains("faults: none"), "{out}");
        logs.push(log);
    }
    let ratios = |with: bool| {
        let (result, json) = (d(&format!("result-{with}.json")), d(&format!("validate-{with}.json")));
        let mut identify = host_cli();
        identify.args(["identify", "--model", "lab_2dof", "--out"]).arg(&result).arg(&logs[0]);
        if with {
            identify.arg("--sensor").arg(&sensor);
        }
        let (ok, out, err) = run(&mut identify);
        assert!(ok, "{out}\n{err}");
        let (out, ratios) = validate_lab(&result, &logs[1], &json);
        println!("{}:\n{out}", if with { "through the calibration" } else { "without" });
        ratios[..6].iter().map(|(_, r)| *r).collect::<Vec<_>>()
    };
    let (without, with) = (ratios(false), ratios(true));
    let worst = |r: &[f64]| r.iter().cloned().fold(0.0, f64::max);
    assert!(worst(&with) < 0.05, "through the calibration, every wrench channel within 5 %: {with:?}");
    assert!(worst(&with) < 0.5 * worst(&without), "{with:?} against {without:?}");
    assert!(with[5] < 0.25 * without[5], "Mz: {} against {}", with[5], without[5]);
}
