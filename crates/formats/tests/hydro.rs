//! The hydrodynamics sidecar (`kraken-hydro/1`) on the lab arm: an override of a link's
//! buoyancy moves the base wrench by the closed form, absent keys keep the surface's
//! defaults, the two added-mass forms of one body agree, every refusal names its cause
//! and leaves the chain as it was, and a file round-trips through TOML.

use kraken_dynamics::hydro::{AddedMass, MAX_DRAG_STRIPS, move_added_mass};
use kraken_dynamics::{BaseMotion, Chain, HydroError, JointVector, Pose, Vec3, Water, models};
use kraken_formats::hydro::{DragEntry, FORMAT, HydroFile, HydroFileError, LinkEntry, MAX_HYDRO_FILE_BYTES};

/// The lab arm in fresh water with its surface's defaults.
fn wet_lab() -> Chain<2> {
    let mut arm = models::lab_2dof();
    arm.submerge(Water::FRESH, &models::lab_2dof_geometry()).unwrap();
    arm
}

fn max_abs(m: &AddedMass) -> f64 {
    m.abs().max()
}

/// `Rz(yaw) Ry(pitch) Rx(roll)` from rotations about the axes, placed at `xyz`.
fn urdf_pose(xyz: Vec3, rpy: [f64; 3]) -> Pose {
    let about = |axis: Vec3, angle: f64| Pose::new(Vec3::zeros(), axis * angle);
    let r = about(Vec3::z(), rpy[2]) * about(Vec3::y(), rpy[1]) * about(Vec3::x(), rpy[0]);
    Pose::translation(xyz.x, xyz.y, xyz.z) * r
}

#[test]
fn lab_arm_links_are_named_link1_and_link2() {
    let arm = models::lab_2dof();
    let names: Vec<&str> = arm.links().iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names, ["link1", "link2"]);
}

/// Link 2's volume and centre of buoyancy from the file: the base wrench at rest moves by
/// `rho dV g` and by the moment of the buoyancy moved (closed form over link 2's pose);
/// link 2's added mass and drag strips and all of link 1 keep the surface's values, and
/// the water stays the caller's.
#[test]
fn volume_and_centre_override_moves_the_base_wrench_by_the_closed_form() {
    let mut arm = wet_lab();
    let before = arm.clone();
    let old = before.link_hydro()[1];
    assert!(old.volume > 0.0 && old.drag[0].is_some(), "the surface gives link 2 water: {old:?}");
    let file = HydroFile::parse(
        r#"
format = "kraken-hydro/1"
density = 1025.0

[links.link2]
volume_m3 = 0.0012
centre_m = [-0.12, 0.01, 0.04]
"#,
    )
    .unwrap();
    file.apply(&mut arm).unwrap();

    let new = arm.link_hydro()[1];
    assert_eq!(new.volume, 0.0012);
    assert_eq!(new.centre, Vec3::new(-0.12, 0.01, 0.04));
    assert_eq!(new.added_mass, old.added_mass);
    assert_eq!(new.drag, old.drag);
    assert_eq!(arm.link_hydro()[0], before.link_hydro()[0]);
    assert_eq!(arm.water(), Some(&Water::FRESH), "density in the file is not applied");

    let q = JointVector::<2>::new(0.4, -0.7);
    let z = JointVector::<2>::zeros();
    let dw =
        arm.base_wrench(&q, &z, &z, &BaseMotion::EARTH) - before.base_wrench(&q, &z, &z, &BaseMotion::EARTH);
    let rho = Water::FRESH.density;
    let g = BaseMotion::EARTH.gravity;
    let pose = arm.link_poses(&q)[1];
    let at = |c: Vec3| pose.rotation * c + pose.translation.vector;
    let (f_new, f_old) = (g * (rho * new.volume), g * (rho * old.volume));
    let force = f_new - f_old;
    let moment = at(new.centre).cross(&f_new) - at(old.centre).cross(&f_old);
    let dv = new.volume - old.volume;
    assert!((dw[2] - (-rho * dv * 9.80665)).abs() < 1e-12, "{} vs {}", dw[2], -rho * dv * 9.80665);
    assert!(dw[0].abs() < 1e-12 && dw[1].abs() < 1e-12, "{dw}");
    for k in 0..3 {
        assert!((dw[k] - force[k]).abs() < 1e-12, "force {k}: {dw} vs {force}");
        assert!((dw[3 + k] - moment[k]).abs() < 1e-12, "moment {k}: {dw} vs {moment}");
    }
    assert!(moment.norm() > 1e-3, "the test moves the centre enough to see: {moment}");
}

/// The diagonal at a frame in the link frame and the full matrix about the link origin of
/// the same body (written here with `move_added_mass`, serialized as rows) give the same
/// added mass; the drag strips given replace all of the link's.
#[test]
fn diagonal_form_equals_full_matrix_form() {
    let diagonal = [2.1, 1.7, 0.1, 0.01, 0.03, 0.05];
    let (xyz, rpy) = ([-0.15, 0.01, 0.049], [0.2, 1.2, -0.4]);
    let diag_text = format!(
        "format = \"kraken-hydro/1\"\n[links.link2]\nadded_mass_diagonal = {diagonal:?}\n\
         added_mass_origin_xyz = {xyz:?}\nadded_mass_origin_rpy = {rpy:?}\n\
         [[links.link2.drag]]\nfrom_m = [0.0, 0.0, 0.0]\nto_m = [-0.3, 0.0, 0.0]\n\
         diameter_m = 0.03\ncd_normal = 1.2\ncd_axial = 0.8\n"
    );
    let mut by_diagonal = wet_lab();
    let default = by_diagonal.link_hydro()[1];
    HydroFile::parse(&diag_text).unwrap().apply(&mut by_diagonal).unwrap();

    let body = AddedMass::from_diagonal(&JointVector::<6>::from(diagonal));
    let full = move_added_mass(&body, &urdf_pose(Vec3::from(xyz), rpy));
    let rows: Vec<Vec<f64>> = (0..6).map(|r| (0..6).map(|c| full[(r, c)]).collect()).collect();
    let entry = LinkEntry { added_mass: Some(rows), ..LinkEntry::default() };
    let file = HydroFile { density: None, links: [("link2".to_owned(), entry)].into() };
    let text = toml::to_string(&file).unwrap();
    assert!(text.contains("added_mass = [["), "{text}");
    let mut by_matrix = wet_lab();
    HydroFile::parse(&text).unwrap().apply(&mut by_matrix).unwrap();

    let (a, b) = (by_diagonal.link_hydro()[1].added_mass, by_matrix.link_hydro()[1].added_mass);
    assert!(max_abs(&(a - b)) < 1e-12, "{a} vs {b}");
    // Not the default, and coupled: moving the diagonal off the origin couples v and w.
    assert!(max_abs(&(a - default.added_mass)) > 1e-3);
    assert!(a.fixed_view::<3, 3>(0, 3).abs().max() > 1e-3, "{a}");
    // The matrix form leaves the drag alone; the [[drag]] replaced all of the strips.
    assert_eq!(by_matrix.link_hydro()[1].drag, default.drag);
    let strips = by_diagonal.link_hydro()[1].drag;
    assert_eq!(strips.iter().flatten().count(), 1);
    let s = strips[0].unwrap();
    assert_eq!((s.to, s.diameter, s.cd_normal, s.cd_axial), (Vec3::new(-0.3, 0.0, 0.0), 0.03, 1.2, 0.8));
}

/// `drag = []` removes a link's strips.
#[test]
fn empty_drag_list_removes_the_strips() {
    let mut arm = wet_lab();
    assert!(arm.link_hydro()[0].drag.iter().flatten().count() > 0);
    HydroFile::parse("format = \"kraken-hydro/1\"\n[links.link1]\ndrag = []\n")
        .unwrap()
        .apply(&mut arm)
        .unwrap();
    assert_eq!(arm.link_hydro()[0].drag, [None; MAX_DRAG_STRIPS]);
}

/// Applies `text` (if it parses) to the lab arm and returns the error; the chain must be
/// unchanged after it.
fn refusal(text: &str) -> HydroFileError {
    let mut arm = wet_lab();
    let before = arm.clone();
    let e = match HydroFile::parse(text) {
        Err(e) => e,
        Ok(file) => file.apply(&mut arm).expect_err("the file must be refused"),
    };
    assert_eq!(arm, before, "the chain changed on a refused file: {e}");
    e
}

fn with_link(body: &str) -> String {
    format!("format = \"kraken-hydro/1\"\n[links.link1]\nvolume_m3 = 0.002\n[links.link2]\n{body}\n")
}

fn matrix(m: [[f64; 6]; 6]) -> String {
    let rows: Vec<String> = m.iter().map(|r| format!("{r:?}")).collect();
    format!("added_mass = [{}]", rows.join(", "))
}

#[test]
fn unknown_link_lists_the_chains_links() {
    let e = refusal("format = \"kraken-hydro/1\"\n[links.link_2]\nvolume_m3 = 0.001\n");
    let msg = e.to_string();
    assert!(
        matches!(&e, HydroFileError::UnknownLink { name, known } if name == "link_2" && known == "link1, link2")
    );
    assert!(msg.contains("link_2") && msg.contains("link1, link2") && msg.contains("typo"), "{msg}");
}

#[test]
fn wrong_format_string_is_refused_before_its_keys() {
    let e = refusal("format = \"kraken-hydro/2\"\n[links.link2]\nvolume_m3 = 0.001\nswirl = 3\n");
    assert!(matches!(&e, HydroFileError::Format { found } if found == "kraken-hydro/2"), "{e}");
    assert!(e.to_string().contains(FORMAT), "{e}");
    let e = refusal("format = \"kraken-excitation/1\"\nmodel = \"lab_2dof\"\n");
    assert!(matches!(&e, HydroFileError::Format { found } if found == "kraken-excitation/1"), "{e}");
    let e = refusal("[links.link2]\nvolume_m3 = 0.001\n");
    assert!(matches!(&e, HydroFileError::Format { found } if found.is_empty()), "{e}");
}

#[test]
fn both_added_mass_forms_are_refused() {
    let mut identity = [[0.0; 6]; 6];
    for (i, row) in identity.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let e = refusal(&with_link(&format!(
        "added_mass_diagonal = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n{}",
        matrix(identity)
    )));
    assert!(
        matches!(&e, HydroFileError::Value { link, key, .. } if link == "link2" && key == "added_mass"),
        "{e}"
    );
    assert!(e.to_string().contains("added_mass_diagonal"), "{e}");
    // The origin keys without the diagonal they place.
    let e = refusal(&with_link("added_mass_origin_xyz = [0.1, 0.0, 0.0]"));
    assert!(matches!(&e, HydroFileError::Value { key, .. } if key == "added_mass_origin_xyz"), "{e}");
}

/// Refused by the chain's check (`LinkHydro::check`), after link 1's entry (first in the
/// file's order) was applied to the copy: all or nothing.
#[test]
fn negative_definite_added_mass_is_refused_by_the_model() {
    let mut m = [[0.0; 6]; 6];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = -0.5;
    }
    let e = refusal(&with_link(&matrix(m)));
    assert!(
        matches!(&e, HydroFileError::Model { link, key, source: HydroError::AddedMassNotPositive }
            if link == "link2" && key == "added_mass"),
        "{e}"
    );
    let msg = e.to_string();
    assert!(msg.contains("links.link2.added_mass") && msg.contains("positive semi-definite"), "{msg}");
    // A negative diagonal entry likewise, naming the diagonal's key.
    let e = refusal(&with_link("added_mass_diagonal = [1.0, -1.0, 1.0, 0.0, 0.0, 0.0]"));
    assert!(
        matches!(&e, HydroFileError::Model { key, source: HydroError::AddedMassNotPositive, .. }
            if key == "added_mass_diagonal"),
        "{e}"
    );
}

#[test]
fn asymmetric_added_mass_is_refused_by_the_model() {
    let mut m = [[0.0; 6]; 6];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 2.0;
    }
    m[0][4] = 0.3;
    let e = refusal(&with_link(&matrix(m)));
    assert!(matches!(&e, HydroFileError::Model { source: HydroError::AddedMassNotSymmetric, .. }), "{e}");
    assert!(e.to_string().contains("not symmetric"), "{e}");
    // A matrix of the wrong shape is the file's own error.
    let e = refusal(&with_link("added_mass = [[1.0, 0.0], [0.0, 1.0]]"));
    assert!(matches!(&e, HydroFileError::Value { key, .. } if key == "added_mass"), "{e}");
    assert!(e.to_string().contains("6 rows of 6"), "{e}");
}

#[test]
fn nan_and_out_of_range_values_are_refused_naming_the_key() {
    let e = refusal(&with_link("volume_m3 = nan"));
    assert!(
        matches!(&e, HydroFileError::Value { link, key, .. } if link == "link2" && key == "volume_m3"),
        "{e}"
    );
    assert!(e.to_string().contains("links.link2.volume_m3") && e.to_string().contains("finite"), "{e}");
    let e = refusal(&with_link("centre_m = [0.0, inf, 0.0]"));
    assert!(matches!(&e, HydroFileError::Value { key, .. } if key == "centre_m"), "{e}");
    let e = refusal(&with_link("volume_m3 = -0.001"));
    assert!(matches!(&e, HydroFileError::Value { key, .. } if key == "volume_m3"), "{e}");
    let e = refusal("format = \"kraken-hydro/1\"\ndensity = 1.025\n");
    assert!(
        matches!(&e, HydroFileError::Value { link, key, .. } if link.is_empty() && key == "density"),
        "{e}"
    );
    let e = refusal(&with_link(
        "[[links.link2.drag]]\nfrom_m = [0.0, 0.0, 0.0]\nto_m = [0.3, 0.0, 0.0]\ndiameter_m = 0.0\ncd_normal = 1.0\ncd_axial = 0.8",
    ));
    assert!(matches!(&e, HydroFileError::Value { key, .. } if key == "drag[0].diameter_m"), "{e}");
    // A misspelt key: the parser names it and its line.
    let e = refusal(&with_link("volume = 0.001"));
    let msg = e.to_string();
    assert!(
        matches!(e, HydroFileError::Toml(_)) && msg.contains("volume") && msg.contains("line 5"),
        "{msg}"
    );
}

#[test]
fn more_drag_strips_than_a_link_holds_are_refused() {
    let strip = "[[links.link2.drag]]\nfrom_m = [0.0, 0.0, 0.0]\nto_m = [0.3, 0.0, 0.0]\ndiameter_m = 0.03\n\
                 cd_normal = 1.0\ncd_axial = 0.8\n";
    let full = HydroFile::parse(&with_link(&strip.repeat(MAX_DRAG_STRIPS))).unwrap();
    let mut arm = wet_lab();
    full.apply(&mut arm).unwrap();
    assert_eq!(arm.link_hydro()[1].drag.iter().flatten().count(), MAX_DRAG_STRIPS);
    let e = refusal(&with_link(&strip.repeat(MAX_DRAG_STRIPS + 1)));
    assert!(matches!(&e, HydroFileError::Value { key, .. } if key == "drag"), "{e}");
    assert!(e.to_string().contains(&format!("{} strips", MAX_DRAG_STRIPS + 1)), "{e}");
}

#[test]
fn too_large_a_file_is_refused_before_parsing() {
    // Valid TOML, but a comment past the limit: refused on its size alone.
    let mut text = with_link("volume_m3 = 0.001");
    text.push('#');
    text.push_str(&"x".repeat(MAX_HYDRO_FILE_BYTES));
    let e = refusal(&text);
    assert!(
        matches!(e, HydroFileError::TooLarge { bytes, limit } if bytes == text.len() as u64 && limit == MAX_HYDRO_FILE_BYTES)
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.hydro.toml");
    std::fs::write(&path, &text).unwrap();
    let e = HydroFile::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(&e, HydroFileError::Io { source, .. } if source.kind() == std::io::ErrorKind::FileTooLarge),
        "{msg}"
    );
    assert!(msg.contains("big.hydro.toml") && msg.contains(&MAX_HYDRO_FILE_BYTES.to_string()), "{msg}");
    let e = HydroFile::load(&dir.path().join("missing.toml")).unwrap_err();
    assert!(matches!(&e, HydroFileError::Io { .. }) && e.to_string().contains("missing.toml"), "{e}");
}

#[test]
fn load_reads_what_parse_reads_and_names_the_path_of_bad_toml() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lab.hydro.toml");
    let text = with_link("centre_m = [-0.15, 0.0, 0.049]");
    std::fs::write(&path, &text).unwrap();
    assert_eq!(HydroFile::load(&path).unwrap(), HydroFile::parse(&text).unwrap());
    std::fs::write(&path, "format = \"kraken-hydro/1\"\n[links.link2\n").unwrap();
    let e = HydroFile::load(&path).unwrap_err();
    assert!(matches!(e, HydroFileError::Toml(_)) && e.to_string().contains("lab.hydro.toml"), "{e}");
}

/// A file with every key written by `toml::to_string` parses back equal (and through serde
/// directly: the `format` key is written and checked).
#[test]
fn round_trip_through_toml() {
    let full: Vec<Vec<f64>> = (0..6)
        .map(|r| {
            (0..6)
                .map(|c| {
                    if r == c {
                        1.5
                    } else if r + c == 5 {
                        0.1
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let drag = |d: f64| DragEntry {
        from_m: [0.0, -0.0, 1e-300],
        to_m: [0.3, 0.1, -0.2],
        diameter_m: d,
        cd_normal: 1.1,
        cd_axial: 0.0,
    };
    let file = HydroFile {
        density: Some(1025.0),
        links: [
            (
                "link1".to_owned(),
                LinkEntry {
                    volume_m3: Some(0.000_123_456_789),
                    centre_m: Some([0.1, 0.2, 0.3]),
                    added_mass_diagonal: Some([2.1, 2.1, 0.1, 0.0, 0.03, 0.03]),
                    added_mass_origin_xyz: Some([0.15, 0.0, 0.0]),
                    added_mass_origin_rpy: Some([0.0, 1.25, 0.0]),
                    added_mass: None,
                    drag: Some(vec![drag(0.03), drag(0.05)]),
                },
            ),
            (
                "link2".to_owned(),
                LinkEntry { added_mass: Some(full), drag: Some(vec![]), ..LinkEntry::default() },
            ),
            ("with space".to_owned(), LinkEntry { volume_m3: Some(0.0), ..LinkEntry::default() }),
        ]
        .into(),
    };
    let text = toml::to_string(&file).unwrap();
    assert!(text.starts_with("format = \"kraken-hydro/1\""), "{text}");
    assert_eq!(HydroFile::parse(&text).unwrap(), file, "{text}");
    assert_eq!(toml::from_str::<HydroFile>(&text).unwrap(), file);
    // Serde checks too: a wrong format does not deserialize.
    let other = text.replace("kraken-hydro/1", "kraken-hydro/0");
    assert!(toml::from_str::<HydroFile>(&other).unwrap_err().to_string().contains("kraken-hydro/0"));
}

/// The example of `docs/hydro-format.md` (its first TOML block) parses and applies to the
/// lab arm.
#[test]
fn the_documented_example_applies_to_the_lab_arm() {
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/hydro-format.md")).unwrap();
    let example = doc.split("```toml\n").nth(1).and_then(|s| s.split("```").next()).unwrap();
    let mut arm = wet_lab();
    let before = arm.clone();
    HydroFile::parse(example).unwrap().apply(&mut arm).unwrap();
    assert_ne!(arm.link_hydro()[1], before.link_hydro()[1]);
}
