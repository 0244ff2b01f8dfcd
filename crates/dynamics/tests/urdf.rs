//! URDF import: geometry with skewed axes and offset origins, fixed-joint merging, and
//! every malformed input as a clear error.

mod common;

use approx::assert_relative_eq;
use common::Rng;
use core::f64::consts::FRAC_PI_2;
use kraken_dynamics::urdf::{UrdfError, UrdfOptions};
use kraken_dynamics::{Chain, HostChain, JointKind, JointVector, Pose, Vec3, models};
use nalgebra::{Rotation3, Translation3, Unit};

/// Three moving joints with skewed, unnormalised axes and offset, rotated origins; a
/// sensor-frame link fixed off the chain (with mass); a tool link fixed to the last link.
const SKEWED: &str = r#"<?xml version="1.0"?>
<robot name="skewed">
  <link name="base"/>
  <link name="upper">
    <inertial>
      <origin xyz="0.05 0.01 0.12" rpy="0.2 -0.1 0.4"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0.0" iyy="0.018" iyz="-0.002" izz="0.01"/>
    </inertial>
    <visual><geometry><box size="1 1 1"/></geometry></visual>
  </link>
  <link name="camera">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="fore">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <link name="slide">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0.3 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0015"/>
    </inertial>
  </link>
  <link name="tool0"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0.01 -0.02 0.25" rpy="0.1 0.2 -0.3"/>
    <axis xyz="0.3 -0.5 0.81"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="3"/>
    <dynamics damping="0.4" friction="0.7"/>
  </joint>
  <joint name="camera_mount" type="fixed">
    <parent link="upper"/><child link="camera"/>
    <origin xyz="0 0.1 0.05" rpy="0 0 1.0"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0.0 0.05 0.3" rpy="-0.4 0.0 0.6"/>
    <axis xyz="0 1 0.2"/>
  </joint>
  <joint name="slider" type="prismatic">
    <parent link="fore"/><child link="slide"/>
    <origin xyz="0.4 0 0" rpy="0 0.5 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.2" effort="100" velocity="0.5"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="slide"/><child link="tool0"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.5"/>
  </joint>
</robot>
"#;

fn pose(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Forward kinematics of SKEWED written out from the file's numbers with nalgebra alone.
fn skewed_tool_by_hand(q: &[f64; 3]) -> Pose {
    let rot = |axis: Vec3, a: f64| {
        Pose::from_parts(Translation3::identity(), Rotation3::from_axis_angle(&Unit::new_normalize(axis), a))
    };
    let slide = |axis: Vec3, d: f64| {
        Pose::from_parts(Translation3::from(axis.normalize() * d), Rotation3::identity())
    };
    pose([0.01, -0.02, 0.25], [0.1, 0.2, -0.3])
        * rot(Vec3::new(0.3, -0.5, 0.81), q[0])
        * pose([0.0, 0.05, 0.3], [-0.4, 0.0, 0.6])
        * rot(Vec3::new(0.0, 1.0, 0.2), q[1])
        * pose([0.4, 0.0, 0.0], [0.0, 0.5, 0.0])
        * slide(Vec3::x(), q[2])
        * pose([0.0, 0.0, 0.1], [0.0, 0.0, 0.5])
}

/// Regression: without a tip named, the tool sat at the last moving joint's origin; a URDF
/// whose chain ends in fixed links (a flange, `tool0`) has its end-effector at the leaf,
/// where Pinocchio frames, KDL chains and MoveIt put it.
#[test]
fn the_default_tool_is_the_unique_leaf_of_the_chain() {
    let named = HostChain::from_urdf_str(SKEWED, UrdfOptions { tip_link: Some("tool0") }).unwrap();
    let default = HostChain::from_urdf_str(SKEWED, UrdfOptions::default()).unwrap();
    assert_eq!(default.frame_names().1.as_str(), "tool0");
    let mut qv = JointVector::<12>::zeros();
    qv.fixed_rows_mut::<3>(0).copy_from_slice(&[0.3, -1.1, 0.12]);
    assert_relative_eq!(
        default.tool_pose(&qv).to_homogeneous(),
        skewed_tool_by_hand(&[0.3, -1.1, 0.12]).to_homogeneous(),
        epsilon = 1e-12
    );
    assert_relative_eq!(default.tool_jacobian(&qv), named.tool_jacobian(&qv), epsilon = 1e-12);

    // Two fixed links in a row (flange, then tool0): the leaf, through both.
    let flange = SKEWED
        .replace(r#"<link name="tool0"/>"#, r#"<link name="flange"/><link name="tool0"/>"#)
        .replace(
            r#"<parent link="slide"/><child link="tool0"/>"#,
            r#"<parent link="slide"/><child link="flange"/>"#,
        )
        .replace(
            "</robot>",
            r#"<joint name="flange_tool" type="fixed"><parent link="flange"/><child link="tool0"/>
                 <origin xyz="0.02 0 0.03" rpy="0.1 0 0"/></joint></robot>"#,
        );
    let chain = HostChain::from_urdf_str(&flange, UrdfOptions::default()).unwrap();
    assert_eq!(chain.frame_names().1.as_str(), "tool0");
    let expected = skewed_tool_by_hand(&[0.3, -1.1, 0.12]) * pose([0.02, 0.0, 0.03], [0.1, 0.0, 0.0]);
    assert_relative_eq!(chain.tool_pose(&qv).to_homogeneous(), expected.to_homogeneous(), epsilon = 1e-12);

    // Two leaves after the last moving link (a tool and a camera beside it): no unique
    // end-effector, so the last moving link's frame, as before; naming one chooses it.
    let two = SKEWED.replace(
        "</robot>",
        r#"<link name="wrist_cam"/><joint name="cam" type="fixed"><parent link="slide"/>
             <child link="wrist_cam"/><origin xyz="0 0.05 0"/></joint></robot>"#,
    );
    let chain = HostChain::from_urdf_str(&two, UrdfOptions::default()).unwrap();
    assert_eq!(chain.frame_names().1.as_str(), "slide");
    let last_joint =
        skewed_tool_by_hand(&[0.3, -1.1, 0.12]) * pose([0.0, 0.0, 0.1], [0.0, 0.0, 0.5]).inverse();
    assert_relative_eq!(chain.tool_pose(&qv).to_homogeneous(), last_joint.to_homogeneous(), epsilon = 1e-12);
    let chain = HostChain::from_urdf_str(&two, UrdfOptions { tip_link: Some("wrist_cam") }).unwrap();
    assert_eq!(chain.frame_names().1.as_str(), "wrist_cam");
}

#[test]
fn skewed_chain_imports_with_its_geometry_limits_and_friction() {
    let chain = HostChain::from_urdf_str(SKEWED, UrdfOptions { tip_link: Some("tool0") }).unwrap();
    assert_eq!(chain.dof(), 3);
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["shoulder", "elbow", "slider"]);
    assert_eq!(chain.joints()[2].kind, JointKind::Prismatic);
    assert_eq!(chain.frame_names().0.as_str(), "base");
    assert_eq!(chain.frame_names().1.as_str(), "tool0");
    assert_eq!((chain.base_frame(), chain.tool_frame()), ("base", "tool0"));
    // A chain that names no frames is logged and exported with the project's names.
    let unnamed = kraken_dynamics::Chain::<2>::new();
    assert_eq!((unnamed.base_frame(), unnamed.tool_frame()), ("base", "tool"));
    let j0 = &chain.joints()[0];
    assert_eq!(
        (j0.limits.lower, j0.limits.upper, j0.limits.effort, j0.limits.velocity),
        (-2.5, 2.5, 40.0, 3.0)
    );
    assert_eq!((j0.friction.viscous, j0.friction.coulomb), (0.4, 0.7));
    assert!(chain.joints()[1].limits.lower.is_infinite(), "continuous joints have no position limits");
    // The camera's mass is merged into the upper arm; the massless tool frame adds none.
    assert_relative_eq!(chain.total_mass(), 2.0 + 0.3 + 1.5 + 0.7, epsilon = 1e-12);

    let mut rng = Rng::new(11);
    for _ in 0..20 {
        let q = [rng.uniform(-2.0, 2.0), rng.uniform(-3.0, 3.0), rng.uniform(0.0, 0.2)];
        let mut qv = JointVector::<12>::zeros();
        qv.fixed_rows_mut::<3>(0).copy_from_slice(&q);
        assert_relative_eq!(
            chain.tool_pose(&qv).to_homogeneous(),
            skewed_tool_by_hand(&q).to_homogeneous(),
            epsilon = 1e-12
        );
    }
}

/// A link split in two halves joined by a fixed joint (the second half's inertial given
/// in a rotated frame) has the dynamics of the whole link written as one box.
#[test]
fn fixed_joints_merge_mass_com_and_inertia() {
    let arm = |link2: &str| {
        format!(
            r#"<robot name="merge">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial></link>
  {link2}
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.3" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/></joint>
</robot>"#
        )
    };
    // Whole: a 0.4 x 0.1 x 0.1 m box of 2 kg centred 0.2 m along x:
    // Ixx = 2 (0.01 + 0.01) / 12, Iyy = Izz = 2 (0.16 + 0.01) / 12.
    let whole = arm(r#"<link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="2"/>
        <inertia ixx="0.0033333333333333335" ixy="0" ixz="0" iyy="0.028333333333333332" iyz="0" izz="0.028333333333333332"/></inertial></link>"#);
    // Halves: 0.2 x 0.1 x 0.1 m, 1 kg each: Ixx = 0.02/12, Iyy = Izz = 0.05/12. The outer
    // half hangs on a fixed joint at x = 0.2 turned 90 degrees about z, so its inertial
    // frame sits 0.1 m along that link's -y... i.e. along l2's +x, with y and x swapped.
    let split = arm(r#"<link name="l2"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
        <inertia ixx="0.0016666666666666668" ixy="0" ixz="0" iyy="0.004166666666666667" iyz="0" izz="0.004166666666666667"/></inertial></link>
      <link name="l2b"><inertial><origin xyz="0 -0.1 0"/><mass value="1"/>
        <inertia ixx="0.004166666666666667" ixy="0" ixz="0" iyy="0.0016666666666666668" iyz="0" izz="0.004166666666666667"/></inertial></link>
      <joint name="weld" type="fixed"><parent link="l2"/><child link="l2b"/>
        <origin xyz="0.2 0 0" rpy="0 0 1.5707963267948966"/></joint>"#);
    let a = Chain::<2>::from_urdf_str(&whole, UrdfOptions::default()).unwrap();
    // The weld's child is the split arm's leaf, so its default tool; name l2 to compare.
    let b = Chain::<2>::from_urdf_str(&split, UrdfOptions { tip_link: Some("l2") }).unwrap();
    assert_relative_eq!(a.links()[1].inertia.com, b.links()[1].inertia.com, epsilon = 1e-12);
    assert_relative_eq!(a.links()[1].inertia.inertia_com, b.links()[1].inertia.inertia_com, epsilon = 1e-12);
    common::assert_same_dynamics(&a, &b, 5, 1e-12);
}

/// The lab arm written by hand as URDF (link frames at the joints, the DH offset folded
/// into joint 2's origin, inertials moved from the DH frames) has the dynamics and tool
/// pose of the built-in standard-DH model.
#[test]
fn lab_arm_urdf_equals_builtin_dh_model() {
    // Joint 2's origin is Tz(0.25) Rx(-pi/2) Rz(-pi/2) (DH row 1, then row 2's offset).
    let r = Rotation3::from_axis_angle(&Vec3::x_axis(), -FRAC_PI_2)
        * Rotation3::from_axis_angle(&Vec3::z_axis(), -FRAC_PI_2);
    let (roll, pitch, yaw) = r.euler_angles();
    let xml = format!(
        r#"<robot name="lab">
  <link name="sensor"/>
  <link name="link1"><inertial><origin xyz="0.009 0 0.25" rpy="-{h} 0 0"/><mass value="1.0"/>
    <inertia ixx="{c_across}" ixy="0" ixz="0" iyy="{c_across}" iyz="0" izz="0.0008"/></inertial></link>
  <link name="link2"><inertial><origin xyz="0.15 0 0.049"/><mass value="0.6"/>
    <inertia ixx="0.00009" ixy="0" ixz="0" iyy="{b_long}" iyz="0" izz="{b_long}"/></inertial></link>
  <link name="tip"/>
  <joint name="joint1" type="revolute"><parent link="sensor"/><child link="link1"/><axis xyz="0 0 1"/></joint>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.25" rpy="{roll} {pitch} {yaw}"/><axis xyz="0 0 1"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="link2"/><child link="tip"/><origin xyz="0.3 0 0"/></joint>
</robot>"#,
        h = FRAC_PI_2,
        c_across = (3.0 * 0.04 * 0.04 + 0.1 * 0.1) / 12.0,
        b_long = 0.6 * (0.09 + 0.0009) / 12.0,
    );
    let urdf = Chain::<2>::from_urdf_str(&xml, UrdfOptions { tip_link: Some("tip") }).unwrap();
    common::assert_same_dynamics(&models::lab_2dof(), &urdf, 9, 1e-12);
}

fn err(xml: &str) -> UrdfError {
    match HostChain::from_urdf_str(xml, UrdfOptions::default()) {
        Ok(c) => panic!("expected an error, got a chain of {} joints", c.dof()),
        Err(e) => e,
    }
}

const LINK: &str = r#"<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

fn robot(body: &str) -> String {
    format!("<robot name=\"r\">{body}</robot>")
}

#[test]
fn malformed_files_are_clear_errors() {
    let e = err("this is not xml <");
    assert!(matches!(e, UrdfError::Xml(_)), "{e}");

    let e = err("<sdf version=\"1.6\"><model/></sdf>");
    assert!(matches!(e, UrdfError::NotUrdf { .. }) && e.to_string().contains("<sdf>"), "{e}");

    let e = err(&robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link>
        <joint name="j" type="banana"><parent link="a"/><child link="b"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::UnknownJointType { .. }) && e.to_string().contains("banana"), "{e}");

    let e = err(&robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link>
        <joint name="j" type="floating"><parent link="a"/><child link="b"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::UnsupportedJointType { .. }), "{e}");

    // A cycle: a -> b -> c -> a leaves no root.
    let e = err(&robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><link name="c">{LINK}</link>
        <joint name="ab" type="revolute"><parent link="a"/><child link="b"/></joint>
        <joint name="bc" type="revolute"><parent link="b"/><child link="c"/></joint>
        <joint name="ca" type="revolute"><parent link="c"/><child link="a"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::Cycle { .. }), "{e}");

    // A cycle beside a proper root: r -> a, and b <-> c.
    let e = err(&robot(&format!(
        r#"<link name="r"/><link name="a">{LINK}</link><link name="b">{LINK}</link><link name="c">{LINK}</link>
        <joint name="ra" type="revolute"><parent link="r"/><child link="a"/></joint>
        <joint name="bc" type="revolute"><parent link="b"/><child link="c"/></joint>
        <joint name="cb" type="revolute"><parent link="c"/><child link="b"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::Cycle { .. }), "{e}");

    let e = err(&robot(
        r#"<link name="a"/><link name="b"/>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>"#,
    ));
    assert!(matches!(e, UrdfError::MissingInertial { .. }) && e.to_string().contains("'b'"), "{e}");

    // Ixx + Iyy < Izz: no body has it.
    let e = err(&robot(
        r#"<link name="a"/><link name="b"><inertial><mass value="1"/>
        <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.05"/></inertial></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>"#,
    ));
    assert!(matches!(e, UrdfError::NonPhysicalInertial { .. }) && e.to_string().contains("triangle"), "{e}");

    let e = err(&robot(
        r#"<link name="a"/><link name="b"><inertial><mass value="-2"/>
        <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>"#,
    ));
    assert!(matches!(e, UrdfError::NonPhysicalInertial { .. }), "{e}");

    let e = err(&robot(
        r#"<link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="0.01"/></inertial></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>"#,
    ));
    assert!(matches!(e, UrdfError::Missing { .. }) && e.to_string().contains("ixy"), "{e}");

    let e = err(&robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0 nan 0"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::BadNumber { line: 3, .. }), "{e}");

    let e = err(&robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link>
        <joint name="j" type="revolute"><parent link="a"/><child link="zz"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::UnknownLink { .. }), "{e}");

    // Two moving branches from one link: the gripper finger is off the chain.
    let e = err(&robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link><link name="c">{LINK}</link><link name="d">{LINK}</link>
        <joint name="j1" type="revolute"><parent link="a"/><child link="b"/></joint>
        <joint name="j2" type="revolute"><parent link="b"/><child link="c"/></joint>
        <joint name="finger" type="prismatic"><parent link="b"/><child link="d"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::OffChain { .. }), "{e}");

    let e = err(&robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::ZeroAxis { .. }), "{e}");

    let e = err(&robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link><link name="c">{LINK}</link>
        <joint name="j1" type="revolute"><parent link="a"/><child link="b"/></joint>
        <joint name="j2" type="revolute"><parent link="a"/><child link="c"/></joint>
        <joint name="j3" type="revolute"><parent link="b"/><child link="c"/></joint>"#
    )));
    assert!(matches!(e, UrdfError::TwoParents { .. }), "{e}");

    let e = err(&robot(r#"<link name="a"/><link name="b"/>"#));
    assert!(matches!(e, UrdfError::SeveralRoots { .. }), "{e}");

    let e = err(&robot(r#"<link name="a"/>"#));
    assert!(matches!(e, UrdfError::NoJoints), "{e}");

    let e = err(&robot(r#"<link name="a"/><link name="a"/>"#));
    assert!(matches!(e, UrdfError::Duplicate { .. }), "{e}");

    let too_many: String = (0..3)
        .map(|i| {
            format!(
                r#"<link name="l{}">{LINK}</link><joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{}"/></joint>"#,
                i + 1,
                i + 1
            )
        })
        .collect();
    let e =
        Chain::<2>::from_urdf_str(&robot(&format!("<link name=\"l0\"/>{too_many}")), UrdfOptions::default())
            .unwrap_err();
    assert!(matches!(e, UrdfError::TooManyJoints { dof: 3, capacity: 2 }), "{e}");

    let e = HostChain::from_urdf_str(SKEWED, UrdfOptions { tip_link: Some("camera") }).unwrap_err();
    assert!(matches!(e, UrdfError::BadTip { .. }), "{e}");
    let e = HostChain::from_urdf_str(SKEWED, UrdfOptions { tip_link: Some("nowhere") }).unwrap_err();
    assert!(matches!(e, UrdfError::BadTip { .. }), "{e}");

    let e = HostChain::from_urdf_file("/nonexistent/arm.urdf", UrdfOptions::default()).unwrap_err();
    assert!(matches!(e, UrdfError::Io { .. }), "{e}");
}

/// A gripper branch is still an error with the tip named, and the error names the
/// branch that is off the path to the tip.
/// Limits no arm has: a negative effort used to load and then panic the control cycle at
/// `clamp(-effort, effort)`.
#[test]
fn physically_impossible_limits_are_refused_with_the_line() {
    let with_limit = |limit: &str| {
        robot(&format!(
            r#"<link name="a"/><link name="b">{LINK}</link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
        {limit}</joint>"#
        ))
    };
    for (limit, what) in [
        (r#"<limit lower="-1" upper="1" effort="-5" velocity="1"/>"#, "effort limit is negative"),
        (r#"<limit lower="-1" upper="1" effort="5" velocity="-1"/>"#, "velocity limit is negative"),
        (r#"<limit lower="1" upper="-1" effort="5" velocity="1"/>"#, "lower position limit is above"),
    ] {
        let e = err(&with_limit(limit));
        assert!(matches!(e, UrdfError::ImpossibleLimit { line: 3, .. }), "{e}");
        assert!(e.to_string().contains(what) && e.to_string().contains("'j'"), "{e}");
    }
    let e = err(&with_limit(r#"<limit lower="-1" upper="1" effort="inf" velocity="1"/>"#));
    assert!(matches!(e, UrdfError::BadNumber { .. }), "{e}");
    // A continuous joint ignores position limits, so only effort and velocity count.
    let continuous = with_limit(r#"<limit lower="1" upper="-1" effort="5" velocity="1"/>"#)
        .replace("revolute", "continuous");
    assert!(HostChain::from_urdf_str(&continuous, UrdfOptions::default()).is_ok());
}

#[test]
fn off_chain_error_names_the_branch_away_from_the_tip() {
    let xml = robot(&format!(
        r#"<link name="a"/><link name="b">{LINK}</link><link name="c">{LINK}</link><link name="d">{LINK}</link>
        <joint name="finger" type="prismatic"><parent link="b"/><child link="d"/></joint>
        <joint name="j1" type="revolute"><parent link="a"/><child link="b"/></joint>
        <joint name="j2" type="revolute"><parent link="b"/><child link="c"/></joint>"#
    ));
    let e = HostChain::from_urdf_str(&xml, UrdfOptions { tip_link: Some("c") }).unwrap_err();
    match e {
        UrdfError::OffChain { joint, chain_joint } => {
            assert_eq!(joint, "finger");
            assert_eq!(chain_joint, "j1");
        }
        other => panic!("{other}"),
    }
}

/// Export and import again: names, limits, friction, tool pose and dynamics survive
/// (link frames move to the joints, so compare frame-independent quantities).
/// A URDF whose tip is its last moving link (no flange): the chain's tool frame is that
/// link's, and `to_urdf` wrote a second `<link>` of the same name, a file it could not read
/// back (found by the fuzzer, target `urdf`, on its seed `bench/pinocchio/test_arm_2dof.urdf`).
#[test]
fn export_of_a_chain_whose_tool_is_its_last_link_loads_back() {
    let xml = robot(&format!(
        r#"<link name="base"/><link name="l1">{LINK}</link><link name="l2">{LINK}</link>
        <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/></joint>
        <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/>
        <axis xyz="0 1 0"/></joint>"#
    ));
    let chain = HostChain::from_urdf_str(&xml, UrdfOptions::default()).unwrap();
    assert_eq!(chain.tool_frame(), "l2");
    let back = HostChain::from_urdf_str(&chain.to_urdf("r"), UrdfOptions::default()).unwrap();
    assert_eq!((back.dof(), back.tool_frame()), (2, "l2"));
    assert_eq!(back.tool(), chain.tool());
    // One position limit only (found by the fuzzer next): exported as continuous, it lost it.
    let one_sided =
        xml.replace(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 1 0"/><limit upper="2.9" effort="1"/>"#);
    let chain = HostChain::from_urdf_str(&one_sided, UrdfOptions::default()).unwrap();
    let back = HostChain::from_urdf_str(&chain.to_urdf("r"), UrdfOptions::default()).unwrap();
    assert_eq!(back.joints()[1].limits, chain.joints()[1].limits);
    assert_eq!(back.joints()[1].limits.upper, 2.9);
    let pinocchio = include_str!("../../../bench/pinocchio/test_arm_2dof.urdf");
    let chain = HostChain::from_urdf_str(pinocchio, UrdfOptions::default()).unwrap();
    HostChain::from_urdf_str(&chain.to_urdf("r"), UrdfOptions::default()).unwrap();
}

#[test]
fn urdf_export_round_trips() {
    fn check<const N: usize>(chain: &Chain<N>, seed: u64) {
        let xml = chain.to_urdf("roundtrip");
        let (_, tool) = chain.frame_names();
        let tip = if tool.as_str().is_empty() { "tool" } else { tool.as_str() };
        let back = Chain::<N>::from_urdf_str(&xml, UrdfOptions { tip_link: Some(tip) })
            .unwrap_or_else(|e| panic!("{e}\n{xml}"));
        assert_eq!(back.dof(), chain.dof());
        for (a, b) in chain.joints().iter().zip(back.joints()) {
            assert_eq!(a.name, b.name);
            assert_eq!(a.kind, b.kind);
            // URDF's <dynamics> has no velocity band for the Coulomb term: it comes back 0.
            assert_eq!((a.friction.viscous, a.friction.coulomb), (b.friction.viscous, b.friction.coulomb));
            assert_eq!(b.friction.velocity_band, 0.0);
            assert_eq!(a.limits, b.limits);
        }
        common::assert_same_dynamics(chain, &back, seed, 1e-10);
    }
    check(&models::lab_2dof(), 1);
    check(&models::kraken_7dof(), 2);
    let mut rng = Rng::new(3);
    check(&common::random_chain::<5>(&mut rng, 5), 4);
}
