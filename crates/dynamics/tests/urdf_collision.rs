//! The arm's surface from URDF `<collision>` elements: each primitive placed on its chain
//! link (through fixed joints, as the inertia is), the base side left out, an STL mesh
//! approximated by a capsule that holds it, and every malformed element a clear error.

use kraken_dynamics::geometry::Shape;
use kraken_dynamics::urdf::{
    UrdfError, UrdfOptions, geometry_from_urdf_file, geometry_from_urdf_str, stl_vertices,
};
use kraken_dynamics::{HostChain, Vec3};

const INERTIAL: &str = r#"<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

fn arm(collisions: [&str; 4]) -> String {
    let [base, upper, fore, tool] = collisions;
    format!(
        r#"<robot name="t">
  <link name="base">{base}</link>
  <link name="upper">{INERTIAL}{upper}</link>
  <link name="fore">{INERTIAL}{fore}</link>
  <link name="tool">{tool}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="40"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.3" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" velocity="2" effort="40"/></joint>
  <joint name="flange" type="fixed"><parent link="fore"/><child link="tool"/><origin xyz="0.25 0 0"/></joint>
</robot>"#
    )
}

#[test]
fn collisions_land_on_their_chain_links() {
    let xml = arm([
        r#"<collision><geometry><cylinder radius="0.1" length="0.2"/></geometry></collision>"#,
        r#"<collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.04" length="0.3"/></geometry></collision>
           <collision><geometry><sphere radius="0.05"/></geometry></collision>"#,
        r#"<collision><origin xyz="0.12 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.03" length="0.2"/></geometry></collision>"#,
        r#"<collision><origin xyz="0.02 0 0"/><geometry><box size="0.04 0.06 0.06"/></geometry></collision>"#,
    ]);
    let g = geometry_from_urdf_str(&xml, UrdfOptions::default()).unwrap();
    let c = g.geometry.colliders();
    assert_eq!(c.len(), 4, "the base's collision is left out");
    assert!(g.notes.iter().any(|n| n.contains("'base'") && n.contains("base side")), "{:?}", g.notes);
    assert!(g.uncovered.is_empty());
    assert_eq!([c[0].link, c[1].link, c[2].link, c[3].link], [0, 0, 1, 1]);
    assert_eq!(c[0].shape, Shape::Cylinder { radius: 0.04, length: 0.3 });
    assert!((c[0].origin.translation.vector - Vec3::new(0.0, 0.0, 0.15)).norm() < 1e-12);
    // The tool's box is on the forearm, through the fixed flange: at x = 0.25 + 0.02.
    assert_eq!(c[3].shape, Shape::Box { size: Vec3::new(0.04, 0.06, 0.06) });
    assert!((c[3].origin.translation.vector - Vec3::new(0.27, 0.0, 0.0)).norm() < 1e-12);
    // The capsule lies along the forearm's x (rpy pitch of 90 degrees turns z onto x).
    assert!((c[2].origin.rotation * Vec3::z() - Vec3::x()).norm() < 1e-12);
    // The same link indices as the chain's, and its check agrees.
    let chain = HostChain::from_urdf_str(&xml, UrdfOptions::default()).unwrap();
    g.geometry.check(chain.dof()).unwrap();
    // A point on the forearm's capsule, in the base frame, is at zero distance.
    let q = nalgebra::SVector::<f64, 12>::zeros();
    let poses = chain.link_poses(&q);
    let tip_of_capsule = poses[1] * c[2].origin * nalgebra::Point3::new(0.0, 0.0, 0.13);
    let (d, k) = g.geometry.signed_distance(&poses[..2], &tip_of_capsule.coords);
    assert!(d.abs() < 1e-12 && k == Some(2), "{d} {k:?}");
}

#[test]
fn a_link_without_collisions_is_reported() {
    let xml = arm(["", r#"<collision><geometry><sphere radius="0.05"/></geometry></collision>"#, "", ""]);
    let g = geometry_from_urdf_str(&xml, UrdfOptions::default()).unwrap();
    assert_eq!(g.uncovered, vec!["fore".to_string()]);
}

fn binary_stl(triangles: &[[Vec3; 3]]) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(triangles.len() as u32).to_le_bytes());
    for t in triangles {
        out.extend_from_slice(&[0u8; 12]);
        for v in t {
            for x in v.iter() {
                out.extend_from_slice(&(*x as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0u8; 2]);
    }
    out
}

#[test]
fn a_mesh_is_approximated_by_a_capsule_that_holds_it() {
    let dir = tempfile::tempdir().unwrap();
    // Two triangles spanning a 0.3 x 0.08 x 0.05 block (mm scaled by 0.001).
    let corners = [Vec3::new(0.0, 0.0, 0.0), Vec3::new(300.0, 80.0, 0.0), Vec3::new(300.0, 0.0, 50.0)];
    let other = [Vec3::new(0.0, 80.0, 50.0), Vec3::new(150.0, 40.0, 25.0), Vec3::new(0.0, 80.0, 0.0)];
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    std::fs::write(dir.path().join("meshes/fore.stl"), binary_stl(&[corners, other])).unwrap();
    let xml = arm([
        "",
        r#"<collision><geometry><sphere radius="0.05"/></geometry></collision>"#,
        r#"<collision><geometry><mesh filename="meshes/fore.stl" scale="0.001 0.001 0.001"/></geometry></collision>"#,
        "",
    ]);
    let path = dir.path().join("arm.urdf");
    std::fs::write(&path, &xml).unwrap();
    let g = geometry_from_urdf_file(&path, UrdfOptions::default()).unwrap();
    assert!(g.notes.iter().any(|n| n.contains("bounding capsule")), "{:?}", g.notes);
    let c = g.geometry.colliders()[1];
    assert!(matches!(c.shape, Shape::Capsule { .. }));
    for v in corners.iter().chain(&other) {
        let local = c.origin.inverse_transform_point(&(v * 0.001).into()).coords;
        assert!(c.shape.signed_distance(&local) < 1e-6, "{v:?} outside");
    }
    // From text there is no directory to find the mesh in.
    let e = geometry_from_urdf_str(&xml, UrdfOptions::default()).unwrap_err();
    assert!(matches!(e, UrdfError::Mesh { .. }) && e.to_string().contains("fore.stl"), "{e}");
    // ASCII STL reads the same vertices.
    let ascii = "solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid x\n";
    assert_eq!(stl_vertices(ascii.as_bytes()).unwrap().len(), 3);
    assert!(stl_vertices(b"not an stl").is_err());
    assert!(stl_vertices(&binary_stl(&[corners])[..100]).is_err());
}

#[test]
fn malformed_collisions_are_clear_errors() {
    for (collision, expect) in [
        (
            r#"<collision><geometry><cone radius="1"/></geometry></collision>"#,
            "<cone> is not a collision shape",
        ),
        (r#"<collision><geometry><sphere radius="-0.1"/></geometry></collision>"#, "not a positive number"),
        (r#"<collision><geometry><cylinder radius="0.1"/></geometry></collision>"#, "length"),
        (r#"<collision><geometry><box size="0.1 nan 0.1"/></geometry></collision>"#, "not a finite number"),
        (r#"<collision></collision>"#, "without <geometry>"),
        (
            r#"<collision><geometry><mesh filename="package://arm/m.stl"/></geometry></collision>"#,
            "package://",
        ),
    ] {
        let xml = arm(["", collision, "", ""]);
        let e = geometry_from_urdf_str(&xml, UrdfOptions::default()).unwrap_err().to_string();
        assert!(e.contains(expect), "{collision}: {e}");
    }
}
