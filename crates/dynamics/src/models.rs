//! Built-in arm models: the thesis' 2-joint lab prototype and a 7-joint ROV arm.
//!
//! Geometry of `lab_2dof` is the thesis' Table 4.1 and its centres of mass Table 4.2;
//! everything else here (masses, inertias, friction, limits, and all of `kraken_7dof`)
//! is **assumed**, chosen to be plausible and physically consistent, with the reason next
//! to each value. Identify the real arm (`host-cli identify`) before trusting them.

use crate::chain::{Chain, Friction, JointLimits, ModelError};
use crate::dh::DhRow;
use crate::geometry::{Collider, Geometry, Shape};
use crate::{HostChain, Pose, RigidInertia, Vec3};
use core::f64::consts::{FRAC_PI_2, PI};
use nalgebra::{Rotation3, Translation3};

/// Names accepted by [`builtin`].
pub const BUILTIN_MODELS: [&str; 2] = ["lab_2dof", "kraken_7dof"];

/// Harmonic Drive FHA-8C-100 (thesis Table 3.2): 44.8 N·m peak output torque.
const FHA8C_MAX_TORQUE_NM: f64 = 44.8;
/// FHA-8C-100: 60 rpm maximum output speed.
const FHA8C_MAX_SPEED_RAD_S: f64 = 2.0 * PI;

/// A built-in model by name, as a host chain.
///
/// # Errors
/// [`UnknownModel`] for a name not in [`BUILTIN_MODELS`].
pub fn builtin(name: &str) -> Result<HostChain, UnknownModel> {
    let chain = match name {
        "lab_2dof" => lab_2dof().resized(),
        "kraken_7dof" => kraken_7dof().resized(),
        _ => return Err(UnknownModel),
    };
    // Both fit in MAX_DOF joints by construction.
    chain.map_err(|_| UnknownModel)
}

/// A built-in model's surface by name ([`lab_2dof_geometry`], [`kraken_7dof_geometry`]).
///
/// # Errors
/// [`UnknownModel`] for a name not in [`BUILTIN_MODELS`].
pub fn builtin_geometry(name: &str) -> Result<Geometry, UnknownModel> {
    match name {
        "lab_2dof" => Ok(lab_2dof_geometry()),
        "kraken_7dof" => Ok(kraken_7dof_geometry()),
        _ => Err(UnknownModel),
    }
}

/// A model name that is not built in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown built-in model (known: lab_2dof, kraken_7dof)")]
pub struct UnknownModel;

/// The lab prototype of the thesis: 2 revolute joints, standard DH (Table 4.1):
///
/// | joint | d (m) | a (m) | alpha (rad) | offset (rad) |
/// |---|---|---|---|---|
/// | 1 | 0.25 | 0 | -pi/2 | 0 |
/// | 2 | 0 | 0.3 | 0 | -pi/2 |
///
/// Base frame = JR3 sensor frame, z up along joint 1; at `q = 0` the arm points up and
/// the tool (frame 2, the tip) is at `(0.3 c1 s2, 0.3 s1 s2, 0.3 c2 + 0.25)` (eq. 4.1).
pub fn lab_2dof() -> Chain<2> {
    let rows = [DhRow::revolute(0.25, 0.0, -FRAC_PI_2, 0.0), DhRow::revolute(0.0, 0.3, 0.0, -FRAC_PI_2)];
    let links = [
        // Link 1 carries the joint-2 FHA-8C (about 0.4 kg) and its aluminium bracket:
        // assumed 1.0 kg in all, a cylinder of radius 40 mm and length 100 mm about the
        // joint-2 axis (z1), centred at Table 4.2's centre of mass (0.009, 0, 0) m.
        RigidInertia::solid_cylinder(1.0, 0.04, 0.10, 2, Vec3::new(0.009, 0.0, 0.0)),
        // Link 2 is a 0.3 m aluminium bar from joint 2 to the tip (frame 2 sits at the
        // tip, x2 along the bar): assumed 0.6 kg, a 300 x 30 x 30 mm box centred at
        // Table 4.2's centre of mass (-0.15, 0, 0.049) m (mid-bar, offset along the axis).
        RigidInertia::solid_box(0.6, Vec3::new(0.30, 0.03, 0.03), Vec3::new(-0.15, 0.0, 0.049)),
    ];
    let mut chain = Chain::from_standard_dh(&rows, &links).expect("Table 4.1 is a valid chain");
    let limits = [
        // Assumed: joint 1 turns a half turn each way; joint 2 is kept off the base.
        (-PI, PI),
        (-2.0, 2.0),
    ];
    for (i, (lower, upper)) in limits.into_iter().enumerate() {
        let limits =
            JointLimits { lower, upper, velocity: FHA8C_MAX_SPEED_RAD_S, effort: FHA8C_MAX_TORQUE_NM };
        // Assumed: a harmonic drive's no-load running torque is of the order of 1 N·m at
        // the output and rises with speed; the thesis did not measure it.
        let friction = Friction { viscous: 0.5, coulomb: 0.8, velocity_band: 0.0 };
        chain.set_limits(i, limits).expect("joint exists");
        chain.set_friction(i, friction).expect("joint exists");
    }
    chain
}

/// The 7-joint arm's links: the housing of the next joint (a cylinder on the next joint's
/// axis, z of this link's frame, at its origin) plus a structural tube from this joint to
/// the next. (housing kg, housing radius m, housing length m, tube kg, tube radius m).
///
/// The thesis (§1.3): the Kraken arm's motors "will be all in a waterproof box, under the
/// ROV", so no motor rides on a link. A joint's housing holds the output stage of its
/// transmission (bearings, the final gear or pulley, the shaft seal), about 45 % of what a
/// link-mounted motor and gear of its torque class weigh; the tubes carry the transmission
/// shafts to the joints past them (0.3 kg more each than a bare tube). Totals in air: 9.4 kg
/// with the 1.2 kg gripper, against 14 kg for the same arm with its motors on the links.
/// Two consequences, both assumed as the lab arm has them: the motors' rotor inertias still
/// reach the joints through the transmissions (the simulated drives' reflected inertia,
/// `kraken-hal`'s `MotorModel::rotor_inertia`), and the transmissions' reactions are taken
/// by the joint-1 stage's housing on the base sensor's top plate, so the sensor reads the
/// arm's wrench as with motors on the links (a transmission crossing the sensor's bore to a
/// box below it would take joint 1's torque past the sensor's Mz: its model would add the
/// drive's torque back).
const KRAKEN_7DOF_BUILD: [(f64, f64, f64, f64, f64); 7] = [
    (1.1, 0.070, 0.14, 0.8, 0.05),  // shoulder yaw: column and shoulder-pitch stage
    (0.9, 0.065, 0.13, 0.0, 0.0),   // shoulder pitch: upper-arm roll stage
    (0.9, 0.060, 0.12, 1.3, 0.045), // upper arm: elbow stage
    (0.7, 0.055, 0.11, 0.0, 0.0),   // elbow: forearm roll stage
    (0.6, 0.050, 0.10, 1.0, 0.04),  // forearm: wrist pitch stage
    (0.5, 0.045, 0.09, 0.0, 0.0),   // wrist pitch: wrist roll stage
    (0.0, 0.0, 0.0, 0.4, 0.04),     // wrist roll: flange (gripper added below)
];

/// A plausible 7-joint electric ROV arm of about 1 m reach (all values assumed).
///
/// Standard DH, the S-R-S layout of redundant arms (shoulder yaw-pitch-roll, elbow,
/// wrist roll-pitch-roll) with a 0.20 m base column, 0.40 m upper arm, 0.39 m forearm,
/// 0.12 m wrist and a 0.15 m gripper (tool frame): 1.06 m from shoulder to tool.
///
/// | joint | d (m) | a (m) | alpha (rad) |
/// |---|---|---|---|
/// | 1 | 0.20 | 0 | -pi/2 |
/// | 2 | 0 | 0 | pi/2 |
/// | 3 | 0.40 | 0 | pi/2 |
/// | 4 | 0 | 0 | -pi/2 |
/// | 5 | 0.39 | 0 | -pi/2 |
/// | 6 | 0 | 0 | pi/2 |
/// | 7 | 0.12 | 0 | 0 |
///
/// At `q = 0` the arm points straight up (a singular pose, like any S-R-S arm).
pub fn kraken_7dof() -> Chain<7> {
    let rows = [
        DhRow::revolute(0.20, 0.0, -FRAC_PI_2, 0.0),
        DhRow::revolute(0.0, 0.0, FRAC_PI_2, 0.0),
        DhRow::revolute(0.40, 0.0, FRAC_PI_2, 0.0),
        DhRow::revolute(0.0, 0.0, -FRAC_PI_2, 0.0),
        DhRow::revolute(0.39, 0.0, -FRAC_PI_2, 0.0),
        DhRow::revolute(0.0, 0.0, FRAC_PI_2, 0.0),
        DhRow::revolute(0.12, 0.0, 0.0, 0.0),
    ];
    let mut links = [RigidInertia::ZERO; 7];
    for (i, (row, &(mm, mr, ml, tm, tr))) in rows.iter().zip(&KRAKEN_7DOF_BUILD).enumerate() {
        let housing = RigidInertia::solid_cylinder(mm, mr, ml, 2, Vec3::zeros());
        // The tube runs along z of the moved joint frame from 0 to d; the link frame sits
        // at its end (joint_to_link), so move it into link coordinates.
        let post = row.standard_joint(i).joint_to_link;
        let d = post.translation.vector.norm();
        let tube = RigidInertia::solid_cylinder(tm, tr, d, 2, Vec3::new(0.0, 0.0, d / 2.0))
            .transformed(&post.inverse());
        links[i] = if tm > 0.0 { housing.combined(&tube) } else { housing };
    }
    // The gripper: 1.2 kg, a cylinder of radius 50 mm over the 0.15 m to the tool frame.
    let gripper = RigidInertia::solid_cylinder(1.2, 0.05, 0.15, 2, Vec3::new(0.0, 0.0, 0.075));
    links[6] = links[6].combined(&gripper);

    let mut chain = Chain::from_standard_dh(&rows, &links).expect("the 7-joint table is a valid chain");
    chain.set_tool(Pose::translation(0.0, 0.0, 0.15));
    // (limit rad, speed rad/s, torque N·m): rolls turn further than pitches; torque falls
    // from shoulder to wrist. Assumed, for a 5 kg payload at full reach under water.
    let limits = [
        (2.97, 1.2, 120.0),
        (2.09, 1.2, 120.0),
        (2.97, 1.5, 80.0),
        (2.09, 1.5, 80.0),
        (2.97, 2.0, 40.0),
        (2.09, 2.0, 40.0),
        (3.05, 2.5, 20.0),
    ];
    for (i, (lim, vel, eff)) in limits.into_iter().enumerate() {
        let limits = JointLimits { lower: -lim, upper: lim, velocity: vel, effort: eff };
        // Assumed harmonic-drive friction, proportional to the joint's torque class.
        let friction = Friction { viscous: eff * 0.02, coulomb: eff * 0.02, velocity_band: 0.0 };
        chain.set_limits(i, limits).expect("joint exists");
        chain.set_friction(i, friction).expect("joint exists");
    }
    chain
}

/// The lab arm's surface (assumed cross-sections; the thesis gives the lengths only): the
/// column, a cylinder of radius 30 mm from the sensor's top face to the joint-2 motor;
/// that motor, a cylinder of radius 40 mm and length 100 mm about the joint-2 axis (as
/// [`lab_2dof`]'s inertia); the 0.3 m bar of link 2, a 300 x 30 x 30 mm box (as its
/// inertia).
pub fn lab_2dof_geometry() -> Geometry {
    // Frame 1 sits at the top of the column, its y axis pointing down the column.
    let column = Pose::from_parts(
        Translation3::new(0.0, 0.145, 0.0),
        Rotation3::from_axis_angle(&Vec3::x_axis(), -FRAC_PI_2),
    );
    let bar = Pose::translation(-0.15, 0.0, 0.049);
    let colliders = [
        Collider::new(0, column, Shape::Cylinder { radius: 0.03, length: 0.21 }),
        Collider::new(0, Pose::identity(), Shape::Cylinder { radius: 0.04, length: 0.10 }),
        Collider::new(1, bar, Shape::Box { size: Vec3::new(0.30, 0.03, 0.03) }),
    ];
    geometry_of(&colliders)
}

/// The 7-joint arm's surface, from the same build table as [`kraken_7dof`]'s inertia:
/// each link's joint housing (a cylinder on the next joint's axis at the link frame's
/// origin), its structural tube (a cylinder from this joint to the next), and on the last
/// link the gripper (a cylinder of radius 50 mm over the 0.15 m to the tool frame).
pub fn kraken_7dof_geometry() -> Geometry {
    let chain = kraken_7dof();
    let mut out = [Collider::new(0, Pose::identity(), Shape::Sphere { radius: 1.0 }); 14];
    let mut n = 0;
    for (i, &(_, mr, ml, _, tr)) in KRAKEN_7DOF_BUILD.iter().enumerate() {
        if mr > 0.0 {
            out[n] = Collider::new(i, Pose::identity(), Shape::Cylinder { radius: mr, length: ml });
            n += 1;
        }
        let post = chain.joints()[i].joint_to_link;
        let d = post.translation.vector.norm();
        if tr > 0.0 && d > 0.0 {
            let tube = post.inverse() * Pose::translation(0.0, 0.0, d / 2.0);
            out[n] = Collider::new(i, tube, Shape::Cylinder { radius: tr, length: d });
            n += 1;
        }
    }
    out[n] =
        Collider::new(6, Pose::translation(0.0, 0.0, 0.075), Shape::Cylinder { radius: 0.05, length: 0.15 });
    n += 1;
    geometry_of(&out[..n])
}

fn geometry_of(colliders: &[Collider]) -> Geometry {
    let mut g = Geometry::new();
    for c in colliders {
        g.push(*c).expect("a built-in collider is valid");
    }
    g
}

impl<const N: usize> Chain<N> {
    /// The same chain with capacity `M` (for example a firmware `Chain<7>` as a
    /// [`HostChain`]).
    ///
    /// # Errors
    /// [`ModelError::TooManyJoints`] if `dof > M`.
    pub fn resized<const M: usize>(&self) -> Result<Chain<M>, ModelError> {
        let mut out = Chain::<M>::new();
        for (j, l) in self.joints().iter().zip(self.links()) {
            out.push(*j, *l)?;
        }
        out.set_tool(*self.tool());
        let (b, t) = self.frame_names();
        out.set_frame_names(b, t);
        // The source chain holds checked values: they pass again.
        for (i, h) in self.link_hydro().iter().enumerate() {
            let _ = out.set_link_hydro(i, *h);
        }
        let _ = out.set_water(self.water().copied());
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_models_are_physically_consistent() {
        let lab = lab_2dof();
        assert_eq!(lab.dof(), 2);
        assert!(lab.consistency().is_consistent(), "{}", lab.consistency());
        let k = kraken_7dof();
        assert_eq!(k.dof(), 7);
        assert!(k.consistency().is_consistent(), "{}", k.consistency());
        for name in BUILTIN_MODELS {
            assert!(builtin(name).is_ok());
        }
        assert_eq!(builtin("nope"), Err(UnknownModel));
        for name in BUILTIN_MODELS {
            let (chain, geometry) = (builtin(name).unwrap(), builtin_geometry(name).unwrap());
            geometry.check(chain.dof()).unwrap();
            assert!((0..chain.dof()).all(|l| geometry.covers(l)), "{name}: a link without a surface");
        }
    }

    #[test]
    fn builtin_surfaces_hold_the_links_centres_of_mass() {
        // Each link's centre of mass is inside its own surface (or on a link of no mass):
        // geometry and inertia describe one arm.
        let lab = lab_2dof();
        let k = kraken_7dof();
        let check = |poses: &[Pose], links: &[crate::Link], g: &Geometry| {
            for (l, (pose, link)) in poses.iter().zip(links).enumerate() {
                let com = pose.transform_point(&link.inertia.com.into()).coords;
                let inside = g.colliders().iter().filter(|c| c.link == l).any(|c| {
                    let local = c.pose_in_base(pose).inverse_transform_point(&com.into()).coords;
                    c.shape.signed_distance(&local) < 0.0
                });
                assert!(inside, "link {l}: centre of mass {com:?} outside its surface");
            }
        };
        let q = nalgebra::SVector::<f64, 2>::new(0.4, -0.7);
        check(&lab.link_poses(&q), lab.links(), &lab_2dof_geometry());
        let q = nalgebra::SVector::<f64, 7>::from_fn(|i, _| 0.3 * i as f64 - 0.8);
        check(&k.link_poses(&q), k.links(), &kraken_7dof_geometry());
    }

    #[test]
    fn kraken_7dof_reaches_about_a_metre() {
        let k = kraken_7dof();
        let up = k.tool_pose(&nalgebra::SVector::zeros()).translation.vector;
        // Straight up: 0.20 column + 0.40 + 0.39 + 0.12 + 0.15 tool.
        approx::assert_relative_eq!(up, Vec3::new(0.0, 0.0, 1.26), epsilon = 1e-12);
    }
}
