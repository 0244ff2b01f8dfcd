//! What draws the arm: its description (`/robot_description`, URDF), its links' frames
//! (`/tf`, `/tf_static`) and the forces and targets as markers (`/kraken/markers`), all
//! derived from the sample's joint angles and wrenches off the 500 Hz thread (the log
//! writer's thread, the live relay's).

use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::urdf::{FrameTree, UrdfError, UrdfOptions};
use kraken_dynamics::{HostChain, JointVector, Pose, Vec3};
use nalgebra::{Rotation3, Translation3, UnitQuaternion};

use super::cdr::{CdrWriter, write_header};
use super::marker::{
    ARROW, CONTACT_ARROW_M_PER_N, CONTACT_ARROW_RGBA, IDENTITY, MARKER_ADD, MARKER_DELETE, MarkerFrame,
    SPHERE, ViewMarker, write_marker,
};
use crate::TelemetrySample;

/// Longest URDF a description holds (bytes): it is one message of the log, well inside
/// the readers' record limit ([`MAX_RECORD_BYTES`](super::MAX_RECORD_BYTES)).
pub const MAX_DESCRIPTION_BYTES: usize = 8 << 20;

/// `/tf` messages per second of sample time by default (plenty for a viewer).
pub const DEFAULT_TF_RATE_HZ: f64 = 50.0;
/// The highest `/tf` rate: one per sample at 500 Hz.
pub const MAX_TF_RATE_HZ: f64 = 500.0;

/// Metres of arrow per newton of the external, contact and applied forces (as the contact
/// marker: 1 cm per N).
pub const FORCE_ARROW_M_PER_N: f64 = CONTACT_ARROW_M_PER_N;
/// Metres of arrow per newton of the base sensor's force: it carries the arm's weight, so
/// shorter (5 mm per N).
pub const BASE_WRENCH_ARROW_M_PER_N: f64 = 0.005;
/// Length of each axis of the commanded tool pose's triad (m).
pub const TRIAD_AXIS_M: f64 = 0.08;
/// Radius of the equilibrium point's sphere (m).
pub const EQUILIBRIUM_RADIUS_M: f64 = 0.015;

/// Marker namespaces of `/kraken/markers`, one marker each (the triad: ids 0, 1, 2 for x,
/// y, z).
pub const MARKER_NS_BASE_WRENCH: &str = "kraken/base_wrench";
/// The estimated external force: at the located contact point, else at the tool.
pub const MARKER_NS_EXTERNAL_FORCE: &str = "kraken/external_force";
/// The force the simulated world applies (none on a real arm).
pub const MARKER_NS_APPLIED_FORCE: &str = "kraken/applied_force";
/// The admittance's (or impedance's) spring rest point.
pub const MARKER_NS_EQUILIBRIUM: &str = "kraken/equilibrium";
/// The commanded tool pose (the forward kinematics of the commanded joints), as an axes
/// triad.
pub const MARKER_NS_COMMAND: &str = "kraken/command";

/// Markers per `/kraken/markers` message.
pub const MARKERS: usize = 7;

/// Why a robot description cannot be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DescriptionError {
    /// The URDF does not read as the chain import reads it.
    #[error("the robot description: {0}")]
    Urdf(#[from] UrdfError),
    /// The URDF file cannot be read.
    #[error("cannot read the URDF {path}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A URDF longer than [`MAX_DESCRIPTION_BYTES`] (meshes belong in files it refers to).
    #[error("the robot description is {0} bytes, more than the {MAX_DESCRIPTION_BYTES} a log holds")]
    TooLarge(usize),
    /// A `/tf` rate out of range.
    #[error("tf rate {0} Hz: must be in (0, {MAX_TF_RATE_HZ}] (one per sample at most)")]
    Rate(f64),
}

/// The arm as a viewer draws it: the URDF published on `/robot_description`, the tree of
/// its links' frames at the logged joint angles for `/tf` and `/tf_static`, and the chain
/// whose forward kinematics place the markers.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDescription {
    urdf: String,
    tree: FrameTree,
    chain: HostChain,
    /// The frame of the raw sensor reading; under the root as the identity when the URDF
    /// has no link of that name (the base frame is the sensor's by convention).
    sensor_frame: String,
    sensor_is_link: bool,
    tf_period_ns: u64,
}

/// One transform of `/tf` or `/tf_static`: `child`'s frame in `parent`'s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameTransform<'a> {
    /// The parent frame (`header.frame_id`).
    pub parent: &'a str,
    /// The child frame (`child_frame_id`).
    pub child: &'a str,
    /// The child's origin in the parent frame (m).
    pub translation: [f64; 3],
    /// The child's orientation in the parent frame, a unit quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

impl FrameTransform<'_> {
    fn new<'a>(parent: &'a str, child: &'a str, pose: &Pose) -> FrameTransform<'a> {
        let t = pose.translation.vector;
        FrameTransform {
            parent,
            child,
            translation: [t.x, t.y, t.z],
            rotation: quaternion_xyzw(&pose.rotation),
        }
    }
}

fn quaternion_xyzw(r: &Rotation3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(r).coords;
    [q.x, q.y, q.z, q.w]
}

impl RobotDescription {
    /// A chain drawn by its export: [`HostChain::to_urdf_with_visuals`] of `geometry` (the
    /// built-in arms' surfaces), or the bare [`HostChain::to_urdf`] without one (frames
    /// only). `sensor_frame` names the raw reading's frame.
    ///
    /// # Errors
    /// [`DescriptionError::Urdf`] if the export does not read back (a chain whose names are
    /// not valid XML).
    pub fn from_chain(
        chain: &HostChain,
        geometry: Option<&Geometry>,
        robot_name: &str,
        sensor_frame: &str,
    ) -> Result<Self, DescriptionError> {
        let urdf = match geometry {
            Some(g) => chain.to_urdf_with_visuals(robot_name, g),
            None => chain.to_urdf(robot_name),
        };
        let tree = FrameTree::from_urdf_str(&urdf, UrdfOptions::default())?;
        Ok(Self::new(urdf, tree, chain.clone(), sensor_frame))
    }

    /// A URDF model's own text, passed through as it is (its visuals, materials and meshes
    /// for the viewer), its frames by the chain import's rules with `options`.
    ///
    /// # Errors
    /// [`DescriptionError::TooLarge`], or [`DescriptionError::Urdf`]: the chain import
    /// refuses the file.
    pub fn from_urdf(
        urdf: String,
        options: UrdfOptions<'_>,
        sensor_frame: &str,
    ) -> Result<Self, DescriptionError> {
        if urdf.len() > MAX_DESCRIPTION_BYTES {
            return Err(DescriptionError::TooLarge(urdf.len()));
        }
        let tree = FrameTree::from_urdf_str(&urdf, options)?;
        let chain = HostChain::from_urdf_str(&urdf, options)?;
        Ok(Self::new(urdf, tree, chain, sensor_frame))
    }

    /// [`RobotDescription::from_urdf`] of the file at `path`, read at most one byte past
    /// [`MAX_DESCRIPTION_BYTES`] (a huge file is refused without reading it all).
    ///
    /// # Errors
    /// [`DescriptionError::Io`], or as [`RobotDescription::from_urdf`].
    pub fn from_urdf_file(
        path: &std::path::Path,
        options: UrdfOptions<'_>,
        sensor_frame: &str,
    ) -> Result<Self, DescriptionError> {
        use std::io::Read as _;
        let mut text = String::new();
        std::fs::File::open(path)
            .and_then(|f| f.take(MAX_DESCRIPTION_BYTES as u64 + 1).read_to_string(&mut text))
            .map_err(|source| DescriptionError::Io { path: path.to_owned(), source })?;
        Self::from_urdf(text, options, sensor_frame)
    }

    fn new(urdf: String, tree: FrameTree, chain: HostChain, sensor_frame: &str) -> Self {
        let sensor_is_link =
            sensor_frame == tree.root() || tree.joints().iter().any(|j| j.child == sensor_frame);
        Self {
            urdf,
            tree,
            chain,
            sensor_frame: sensor_frame.to_owned(),
            sensor_is_link,
            tf_period_ns: (1e9 / DEFAULT_TF_RATE_HZ) as u64,
        }
    }

    /// The same description publishing `/tf` at `hz` per second of sample time.
    ///
    /// # Errors
    /// [`DescriptionError::Rate`] outside `(0, MAX_TF_RATE_HZ]`.
    pub fn with_tf_rate(mut self, hz: f64) -> Result<Self, DescriptionError> {
        if !(hz > 0.0 && hz <= MAX_TF_RATE_HZ) {
            return Err(DescriptionError::Rate(hz));
        }
        self.tf_period_ns = (1e9 / hz).round() as u64;
        Ok(self)
    }

    /// The URDF text of `/robot_description`.
    pub fn urdf(&self) -> &str {
        &self.urdf
    }

    /// The chain whose joints the samples carry.
    pub fn chain(&self) -> &HostChain {
        &self.chain
    }

    /// The base frame: the URDF's root link.
    pub fn base_frame(&self) -> &str {
        self.tree.root()
    }

    /// The frame of the raw sensor reading.
    pub fn sensor_frame(&self) -> &str {
        &self.sensor_frame
    }

    /// The period of `/tf` in sample time (ns).
    pub fn tf_period_ns(&self) -> u64 {
        self.tf_period_ns
    }

    /// The transforms of `/tf_static`: every fixed joint of the URDF, and the sensor frame
    /// under the root (the identity: the base frame is the sensor's) when the URDF has no
    /// link of its name.
    pub fn static_transforms(&self) -> impl Iterator<Item = FrameTransform<'_>> + Clone {
        let sensor = (!self.sensor_is_link)
            .then(|| FrameTransform::new(self.tree.root(), &self.sensor_frame, &Pose::identity()));
        self.tree
            .joints()
            .iter()
            .filter(|j| !j.is_moving())
            .map(|j| FrameTransform::new(&j.parent, &j.child, &j.origin))
            .chain(sensor)
    }

    /// The transforms of `/tf` at joint positions `q` (one per chain joint): every moving
    /// joint's child link in its parent link.
    pub fn moving_transforms<'a>(
        &'a self,
        q: &'a [f64],
    ) -> impl Iterator<Item = FrameTransform<'a>> + Clone + 'a {
        self.tree
            .joints()
            .iter()
            .filter(|j| j.is_moving())
            .map(move |j| FrameTransform::new(&j.parent, &j.child, &j.transform(q)))
    }

    /// `/robot_description` as CDR (`std_msgs/msg/String`) into `buf`, as a log stores it.
    pub fn description_cdr(&self, buf: &mut Vec<u8>) {
        encode_string(buf, &self.urdf);
    }

    /// `/tf_static` as CDR (`tf2_msgs/msg/TFMessage`) stamped `stamp_ns` into `buf`.
    pub fn tf_static_cdr(&self, stamp_ns: u64, buf: &mut Vec<u8>) {
        encode_tf(buf, stamp_ns, self.static_transforms());
    }

    /// `/tf` at joint positions `q` as CDR, stamped `stamp_ns`, into `buf`.
    pub fn tf_cdr(&self, stamp_ns: u64, q: &[f64], buf: &mut Vec<u8>) {
        encode_tf(buf, stamp_ns, self.moving_transforms(q));
    }

    /// `/kraken/markers` of sample `s` as CDR (`visualization_msgs/msg/MarkerArray`),
    /// stamped with it, into `buf`.
    pub fn markers_cdr(&self, s: &TelemetrySample, buf: &mut Vec<u8>) {
        encode_markers(buf, s.time_ns, &self.markers(s), self.base_frame(), self.sensor_frame());
    }

    /// The markers of sample `s`: the base sensor's force at the sensor, the estimated
    /// external force onto the located contact point (else the tool), the simulated world's
    /// applied force onto the tool, the spring's rest point, and the commanded tool pose's
    /// axes. An arrow's head is where the force acts, its tail back along the force on the
    /// arm (the contact marker's convention); the base wrench's arrow starts at the sensor
    /// and points along the force the load exerts on it. A marker with nothing finite to
    /// draw is a DELETE.
    pub fn markers(&self, s: &TelemetrySample) -> [ViewMarker; MARKERS] {
        let n = s.joints().min(self.chain.dof());
        let at = |q: &[f64]| {
            self.chain.tool_pose(&JointVector::<12>::from_fn(|i, _| if i < n { q[i] } else { 0.0 }))
        };
        let tool = at(&s.q).translation.vector;
        let v = |a: &[f64]| Vec3::new(a[0], a[1], a[2]);
        let raw = v(&s.wrench_raw[..3]);
        let base = ViewMarker::arrow(
            MARKER_NS_BASE_WRENCH,
            MarkerFrame::Sensor,
            [0.2, 0.45, 1.0, 1.0],
            Vec3::zeros(),
            raw * BASE_WRENCH_ARROW_M_PER_N,
        );
        let located = s.contact_state == u32::from(kraken_control::contact::ContactState::Located.code());
        let (point, force) =
            if located { (v(&s.contact_point), v(&s.contact_force)) } else { (tool, v(&s.tool_force)) };
        let external = ViewMarker::arrow(
            MARKER_NS_EXTERNAL_FORCE,
            MarkerFrame::Base,
            CONTACT_ARROW_RGBA,
            point - force * FORCE_ARROW_M_PER_N,
            point,
        );
        let applied = v(&s.applied_force);
        let applied = ViewMarker::arrow(
            MARKER_NS_APPLIED_FORCE,
            MarkerFrame::Base,
            [0.1, 0.8, 0.3, 0.6],
            tool - applied * FORCE_ARROW_M_PER_N,
            tool,
        );
        let eq = v(&s.equilibrium);
        let equilibrium = ViewMarker {
            ns: MARKER_NS_EQUILIBRIUM,
            id: 0,
            kind: SPHERE,
            action: if eq.iter().all(|x| x.is_finite()) { MARKER_ADD } else { MARKER_DELETE },
            frame: MarkerFrame::Base,
            pose: if eq.iter().all(|x| x.is_finite()) {
                [eq.x, eq.y, eq.z, 0.0, 0.0, 0.0, 1.0]
            } else {
                IDENTITY
            },
            scale: [2.0 * EQUILIBRIUM_RADIUS_M; 3],
            color: [1.0, 0.85, 0.1, 0.8],
            points: [[0.0; 3]; 2],
            point_count: 0,
        };
        let command = at(&s.q_cmd);
        let finite = command.translation.vector.iter().all(|x| x.is_finite())
            && command.rotation.matrix().iter().all(|x| x.is_finite());
        let p = command.translation.vector;
        // An ARROW by pose points along its pose's x axis: the tool's x, y (x turned +90°
        // about z) and z (x turned -90° about y).
        let turns = [
            Rotation3::identity(),
            Rotation3::from_axis_angle(&Vec3::z_axis(), core::f64::consts::FRAC_PI_2),
            Rotation3::from_axis_angle(&Vec3::y_axis(), -core::f64::consts::FRAC_PI_2),
        ];
        let colors = [[0.9, 0.1, 0.1, 0.9], [0.1, 0.8, 0.1, 0.9], [0.1, 0.3, 0.95, 0.9]];
        let triad = core::array::from_fn::<_, 3, _>(|i| {
            let pose = Pose::from_parts(Translation3::from(p), command.rotation * turns[i]);
            let q = quaternion_xyzw(&pose.rotation);
            ViewMarker {
                ns: MARKER_NS_COMMAND,
                id: i as i32,
                kind: ARROW,
                action: if finite { MARKER_ADD } else { MARKER_DELETE },
                frame: MarkerFrame::Base,
                pose: if finite { [p.x, p.y, p.z, q[0], q[1], q[2], q[3]] } else { IDENTITY },
                scale: [TRIAD_AXIS_M, 0.006, 0.006],
                color: colors[i],
                points: [[0.0; 3]; 2],
                point_count: 0,
            }
        });
        [base, external, applied, equilibrium, triad[0], triad[1], triad[2]]
    }
}

/// `std_msgs/msg/String` of `text`.
fn encode_string(buf: &mut Vec<u8>, text: &str) {
    let mut w = CdrWriter::new(buf);
    w.string(text);
}

/// `tf2_msgs/msg/TFMessage` of `transforms`, each stamped `stamp_ns`.
fn encode_tf<'a>(
    buf: &mut Vec<u8>,
    stamp_ns: u64,
    transforms: impl Iterator<Item = FrameTransform<'a>> + Clone,
) {
    let mut w = CdrWriter::new(buf);
    w.len(transforms.clone().count());
    for t in transforms {
        write_header(&mut w, stamp_ns, t.parent);
        w.string(t.child);
        w.f64_array(&t.translation);
        w.f64_array(&t.rotation);
    }
}

/// `visualization_msgs/msg/MarkerArray` of `markers`, stamped `stamp_ns`, in the frames
/// `base` and `sensor`; field for field in the order of the schema text.
fn encode_markers(buf: &mut Vec<u8>, stamp_ns: u64, markers: &[ViewMarker], base: &str, sensor: &str) {
    let mut w = CdrWriter::new(buf);
    w.len(markers.len());
    for m in markers {
        let frame = match m.frame {
            MarkerFrame::Base => base,
            MarkerFrame::Sensor => sensor,
        };
        write_marker(&mut w, stamp_ns, frame, m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lab arm's markers: the base arrow is the raw force at 5 mm per N, the external
    /// arrow ends at the tool (nothing located) or at the contact point, NaN fields delete.
    #[test]
    fn markers_put_the_forces_where_they_act() {
        let chain = kraken_dynamics::models::builtin("lab_2dof").unwrap();
        let r = RobotDescription::from_chain(&chain, None, "lab", "jr3").unwrap();
        let mut s = TelemetrySample { dof: 2, ..TelemetrySample::default() };
        s.q[..2].copy_from_slice(&[0.4, -0.3]);
        s.q_cmd[..2].copy_from_slice(&[0.5, -0.2]);
        s.wrench_raw = [1.0, -2.0, -15.0, 0.1, 0.2, 0.3];
        s.tool_force = [0.0, 2.0, 0.0];
        s.contact_state = 1;
        s.equilibrium = [f64::NAN; 3];
        s.applied_force = [f64::NAN; 3];
        let m = r.markers(&s);
        let pad = |q: &[f64]| JointVector::<12>::from_fn(|i, _| q.get(i).copied().unwrap_or(0.0));
        let tool = chain.tool_pose(&pad(&s.q[..2])).translation.vector;
        assert_eq!(m[0].ns, MARKER_NS_BASE_WRENCH);
        assert_eq!(m[0].points(), &[[0.0; 3], [0.005, -0.01, -0.075]]);
        assert_eq!(m[1].points()[1], <[f64; 3]>::from(tool));
        assert!((m[1].points()[1][1] - m[1].points()[0][1] - 0.02).abs() < 1e-15);
        assert_eq!((m[2].action, m[3].action), (super::super::MARKER_DELETE, super::super::MARKER_DELETE));
        // The triad's x arrow is the commanded tool's x axis.
        let cmd = chain.tool_pose(&pad(&s.q_cmd[..2]));
        let [.., qx, qy, qz, qw] = m[4].pose;
        let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
        assert!((rot * Vec3::x() - cmd.rotation * Vec3::x()).norm() < 1e-12);
        let [.., qx, qy, qz, qw] = m[6].pose;
        let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
        assert!((rot * Vec3::x() - cmd.rotation * Vec3::z()).norm() < 1e-12);
        // Located: the arrow moves onto the contact point with the contact's force.
        s.contact_state = 0;
        s.contact_point = [0.1, 0.2, 0.3];
        s.contact_force = [0.0, 0.0, -4.0];
        s.equilibrium = [0.3, 0.0, 0.25];
        let m = r.markers(&s);
        assert_eq!(m[1].points(), &[[0.1, 0.2, 0.3 + 0.04], [0.1, 0.2, 0.3]]);
        assert_eq!((m[3].action, &m[3].pose[..3]), (super::super::MARKER_ADD, &[0.3, 0.0, 0.25][..]));
    }

    #[test]
    fn a_description_refuses_a_bad_rate_and_a_huge_urdf() {
        let chain = kraken_dynamics::models::builtin("lab_2dof").unwrap();
        let r = RobotDescription::from_chain(&chain, None, "lab", "jr3").unwrap();
        for bad in [0.0, -1.0, 501.0, f64::NAN] {
            assert!(matches!(r.clone().with_tf_rate(bad), Err(DescriptionError::Rate(_))), "{bad}");
        }
        assert_eq!(r.clone().with_tf_rate(100.0).unwrap().tf_period_ns(), 10_000_000);
        let huge = format!("{}<!--{}-->", chain.to_urdf("lab"), " ".repeat(MAX_DESCRIPTION_BYTES));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("huge.urdf");
        std::fs::write(&path, &huge).unwrap();
        assert!(matches!(
            RobotDescription::from_urdf(huge, UrdfOptions::default(), "jr3"),
            Err(DescriptionError::TooLarge(_))
        ));
        // From the file: refused the same, having read one byte past the limit.
        let read = RobotDescription::from_urdf_file(&path, UrdfOptions::default(), "jr3");
        assert!(matches!(read, Err(DescriptionError::TooLarge(n)) if n == MAX_DESCRIPTION_BYTES + 1));
        let missing =
            RobotDescription::from_urdf_file(&dir.path().join("none.urdf"), UrdfOptions::default(), "jr3");
        assert!(matches!(missing, Err(DescriptionError::Io { .. })));
    }
}
