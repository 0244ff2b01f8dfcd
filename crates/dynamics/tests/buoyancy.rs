//! Buoyancy from the arm's surface counts each point of water once: against an independent
//! integration of the shapes `/robot_description` draws (the URDF of
//! `to_urdf_with_visuals`, read back here with its own parser and placed by its own joint
//! origins, each point of space tested against each drawn shape by a membership test of its
//! own, by stratified sampling), per link and for the whole arm; the pose dependence of
//! constant per-link values; and a link with more shapes than drag strips refused by name.

use kraken_dynamics::geometry::{Collider, Geometry, Shape};
use kraken_dynamics::hydro::{MAX_DRAG_STRIPS, SEA_WATER_DENSITY, SurfaceError, shape_volume};
use kraken_dynamics::volume::union_moments;
use kraken_dynamics::{
    Chain, HydroError, Joint, JointVector, Link, Name, Pose, RigidInertia, Vec3, Water, models,
};
use nalgebra::{Point3, Rotation3, Translation3};
use std::collections::HashMap;

/// One shape as drawn: its link, its pose in the root frame at `q = 0` (inverted), what it
/// is, and its axis-aligned bounding box there.
#[derive(Clone, Debug)]
struct Drawn {
    link: String,
    inverse: Pose,
    kind: Kind,
    lo: Vec3,
    hi: Vec3,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Sphere(f64),
    Cylinder(f64, f64),
    Box(Vec3),
}

impl Kind {
    /// Whether the point `p` (shape frame) is inside.
    fn contains(self, p: &Vec3) -> bool {
        match self {
            Kind::Sphere(r) => p.norm_squared() <= r * r,
            Kind::Cylinder(r, l) => p.x * p.x + p.y * p.y <= r * r && p.z.abs() <= l / 2.0,
            Kind::Box(s) => p.x.abs() <= s.x / 2.0 && p.y.abs() <= s.y / 2.0 && p.z.abs() <= s.z / 2.0,
        }
    }

    /// Half the edges of a box in the shape frame that holds it.
    fn half_box(self) -> Vec3 {
        match self {
            Kind::Sphere(r) => Vec3::repeat(r),
            Kind::Cylinder(r, l) => Vec3::new(r, r, l / 2.0),
            Kind::Box(s) => s / 2.0,
        }
    }

    /// Surface area (m²).
    fn area(self) -> f64 {
        use std::f64::consts::PI;
        match self {
            Kind::Sphere(r) => 4.0 * PI * r * r,
            Kind::Cylinder(r, l) => 2.0 * PI * r * (r + l),
            Kind::Box(s) => 2.0 * (s.x * s.y + s.y * s.z + s.z * s.x),
        }
    }
}

fn floats(text: &str) -> Vec<f64> {
    text.split_whitespace().map(|t| t.parse().unwrap()).collect()
}

/// A URDF `<origin>` (absent: the identity); `R = Rz(yaw) Ry(pitch) Rx(roll)`.
fn origin(node: roxmltree::Node<'_, '_>) -> Pose {
    let Some(o) = node.children().find(|c| c.has_tag_name("origin")) else { return Pose::identity() };
    let xyz = o.attribute("xyz").map_or(vec![0.0; 3], floats);
    let rpy = o.attribute("rpy").map_or(vec![0.0; 3], floats);
    let (r, p, y) = (rpy[0], rpy[1], rpy[2]);
    let rot = Rotation3::from_axis_angle(&Vec3::z_axis(), y)
        * Rotation3::from_axis_angle(&Vec3::y_axis(), p)
        * Rotation3::from_axis_angle(&Vec3::x_axis(), r);
    Pose::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rot)
}

/// Every `<visual>` of the URDF but the root link's (the sensor disc, under the base), at
/// `q = 0`: each link's frame the product of its joints' origins from the root.
fn drawn_shapes(urdf: &str) -> Vec<Drawn> {
    let doc = roxmltree::Document::parse(urdf).unwrap();
    let robot = doc.root_element();
    let mut parent_of = HashMap::new();
    for j in robot.children().filter(|c| c.has_tag_name("joint")) {
        let child =
            |tag: &str| j.children().find(|c| c.has_tag_name(tag)).unwrap().attribute("link").unwrap();
        parent_of.insert(child("child").to_string(), (child("parent").to_string(), origin(j)));
    }
    let frame = |mut link: String| {
        let mut pose = Pose::identity();
        while let Some((parent, o)) = parent_of.get(&link) {
            pose = o * pose;
            link = parent.clone();
        }
        pose
    };
    let mut out = Vec::new();
    for link in robot.children().filter(|c| c.has_tag_name("link")) {
        let name = link.attribute("name").unwrap().to_string();
        if !parent_of.contains_key(&name) {
            continue;
        }
        let at = frame(name.clone());
        for v in link.children().filter(|c| c.has_tag_name("visual")) {
            let g = v.children().find(|c| c.has_tag_name("geometry")).unwrap();
            let s = g.children().find(|c| c.is_element()).unwrap();
            let num = |a: &str| s.attribute(a).unwrap().parse::<f64>().unwrap();
            let kind = match s.tag_name().name() {
                "sphere" => Kind::Sphere(num("radius")),
                "cylinder" => Kind::Cylinder(num("radius"), num("length")),
                "box" => Kind::Box(Vec3::from_vec(floats(s.attribute("size").unwrap()))),
                other => panic!("a drawn <{other}>"),
            };
            let pose = at * origin(v);
            let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
            let h = kind.half_box();
            for corner in 0..8 {
                let sign = |bit: usize| if corner & bit == 0 { -1.0 } else { 1.0 };
                let p = (pose * Point3::new(sign(1) * h.x, sign(2) * h.y, sign(4) * h.z)).coords;
                (lo, hi) = (lo.inf(&p), hi.sup(&p));
            }
            out.push(Drawn { link: name.clone(), inverse: pose.inverse(), kind, lo, hi });
        }
    }
    out
}

/// What the sampling gives for one link: volume (m³), first moment (m⁴, root frame), and
/// the bounds of its error.
#[derive(Clone, Debug)]
struct Sampled {
    link: String,
    volume: f64,
    moment: Vec3,
    /// Standard error of the volume (m³): only the cubes the surface passes through vary,
    /// each by at most `h⁶/4`, and a surface of area `A` passes through at most
    /// `sqrt(3) A / h²` of them (`A` the link's shapes' areas summed, more than its union's).
    sigma: f64,
    /// The half-diagonal of the link's shapes' box: how far a cube's point is from the
    /// centre at most, so the centre's standard error is at most `sigma` times this over
    /// the volume.
    reach: f64,
}

/// Volume and first moment per link of the drawn shapes, each point of space counted once,
/// for the first link (in the URDF's order) whose shape holds it: one uniformly jittered
/// point in each cube of side `h` (stratified sampling, unbiased).
fn sampled(shapes: &[Drawn], h: f64, seed: u64) -> Vec<Sampled> {
    let mut links: Vec<Sampled> = Vec::new();
    for s in shapes {
        if !links.iter().any(|l| l.link == s.link) {
            let mine = || shapes.iter().filter(|m| m.link == s.link);
            let lo = mine().fold(Vec3::repeat(f64::INFINITY), |a, m| a.inf(&m.lo));
            let hi = mine().fold(Vec3::repeat(f64::NEG_INFINITY), |a, m| a.sup(&m.hi));
            let area: f64 = mine().map(|m| m.kind.area()).sum();
            links.push(Sampled {
                link: s.link.clone(),
                volume: 0.0,
                moment: Vec3::zeros(),
                sigma: h * h * h * (3f64.sqrt() * area / (h * h) / 4.0).sqrt(),
                reach: (hi - lo).norm(),
            });
        }
    }
    let index: Vec<usize> =
        shapes.iter().map(|s| links.iter().position(|l| l.link == s.link).unwrap()).collect();
    let lo = shapes.iter().fold(Vec3::repeat(f64::INFINITY), |a, s| a.inf(&s.lo));
    let hi = shapes.iter().fold(Vec3::repeat(f64::NEG_INFINITY), |a, s| a.sup(&s.hi));
    let n = ((hi - lo) / h).map(|v| v.ceil() as usize);
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let cell = h * h * h;
    for k in 0..n.z {
        let z0 = lo.z + h * k as f64;
        // The shapes whose box reaches this layer, in the URDF's order.
        let near: Vec<usize> =
            (0..shapes.len()).filter(|&s| shapes[s].lo.z <= z0 + h && shapes[s].hi.z >= z0).collect();
        for j in 0..n.y {
            for i in 0..n.x {
                let p = Vec3::new(
                    lo.x + h * (i as f64 + next()),
                    lo.y + h * (j as f64 + next()),
                    z0 + h * next(),
                );
                let owner = near.iter().copied().find(|&s| {
                    let d = &shapes[s];
                    (0..3).all(|a| p[a] >= d.lo[a] && p[a] <= d.hi[a])
                        && d.kind.contains(&d.inverse.transform_point(&p.into()).coords)
                });
                if let Some(s) = owner {
                    links[index[s]].volume += cell;
                    links[index[s]].moment += p * cell;
                }
            }
        }
    }
    links
}

/// The library's volume and centre of buoyancy per link, in the root frame at `q = 0`.
fn library<const N: usize>(chain: &Chain<N>) -> Vec<(String, f64, Vec3)> {
    let poses = chain.link_poses(&JointVector::<N>::zeros());
    chain
        .links()
        .iter()
        .zip(chain.link_hydro())
        .zip(&poses)
        .map(|((l, h), pose)| (l.name.to_string(), h.volume, (pose * Point3::from(h.centre)).coords))
        .collect()
}

/// Compare the library's per-link and total volume and centre of buoyancy with the
/// sampled union of the drawn shapes: within five standard errors.
fn compare<const N: usize>(name: &str, mut chain: Chain<N>, geometry: &Geometry) {
    let urdf = chain.to_urdf_with_visuals(name, geometry);
    let drawn = drawn_shapes(&urdf);
    let sampled = sampled(&drawn, 0.0015, 7);
    chain.submerge(Water::SEA, geometry).unwrap();
    let ours = library(&chain);
    let (mut v_ours, mut m_ours, mut v_ref, mut m_ref) = (0.0, Vec3::zeros(), 0.0, Vec3::zeros());
    let (mut sigma, mut reach) = (0.0_f64, 0.0_f64);
    for (link, v, c) in &ours {
        let r = sampled.iter().find(|s| s.link == *link).unwrap();
        let cr = r.moment / r.volume;
        println!(
            "{name} {link}: {:.4} L against {:.4} L sampled (sigma {:.3} mL), centre {:.2?} mm against {:.2?} mm",
            v * 1e3,
            r.volume * 1e3,
            r.sigma * 1e6,
            (c * 1e3).as_slice(),
            (cr * 1e3).as_slice()
        );
        assert!((v - r.volume).abs() < 5.0 * r.sigma, "{name} {link}: {v} m³ against {} m³", r.volume);
        let off = (c - cr).norm();
        assert!(off < 5.0 * r.sigma * r.reach / r.volume, "{name} {link}: centre {off} m off");
        (v_ours, m_ours, v_ref, m_ref) = (v_ours + v, m_ours + c * *v, v_ref + r.volume, m_ref + r.moment);
        sigma = sigma.hypot(r.sigma);
        reach = reach.max(r.reach);
    }
    let off = (m_ours / v_ours - m_ref / v_ref).norm();
    println!(
        "{name}: {:.4} L against {:.4} L sampled (sigma {:.3} mL), centres {:.3} mm apart",
        v_ours * 1e3,
        v_ref * 1e3,
        sigma * 1e6,
        off * 1e3
    );
    assert!((v_ours - v_ref).abs() < 5.0 * sigma, "{name}: {v_ours} m³ against {v_ref} m³");
    assert!(off < 5.0 * sigma * reach / v_ref, "{name}: centres {off} m apart");
}

#[test]
fn buoyancy_is_the_union_of_the_drawn_shapes_per_link_and_in_all() {
    compare("kraken_7dof", models::kraken_7dof(), &models::kraken_7dof_geometry());
    compare("lab_2dof", models::lab_2dof(), &models::lab_2dof_geometry());
}

/// What broke: the 7-joint arm's volume was the sum of its shapes, 15.50 L, where they
/// overlap (tubes into housings, the housings of the roll and pitch stages crossing at one
/// centre) and displace 10.33 L: 5.3 L too much, 53 N of buoyancy in sea water.
#[test]
fn the_7dof_arm_displaces_the_union_not_the_sum_of_its_shapes() {
    let geometry = models::kraken_7dof_geometry();
    let sum: f64 = geometry.colliders().iter().map(|c| shape_volume(&c.shape)).sum();
    assert!((sum - 15.498e-3).abs() < 1e-6, "{sum}");
    let mut arm = models::kraken_7dof();
    arm.submerge(Water::SEA, &geometry).unwrap();
    print_before_after(&arm, &geometry);
    let volume: f64 = arm.link_hydro().iter().map(|h| h.volume).sum();
    assert!((volume - 10.328e-3).abs() < 2e-6, "{volume} m³, the sum of the shapes is {sum}");
    // Still lighter than the water it displaces (9.4 kg): it floats.
    assert!(SEA_WATER_DENSITY * volume > arm.total_mass());
    // The lab arm's bar reaches into the joint-2 motor: 18.7 mL less than the sum.
    let geometry = models::lab_2dof_geometry();
    let sum: f64 = geometry.colliders().iter().map(|c| shape_volume(&c.shape)).sum();
    let mut lab = models::lab_2dof();
    lab.submerge(Water::FRESH, &geometry).unwrap();
    print_before_after(&lab, &geometry);
    let volume: f64 = lab.link_hydro().iter().map(|h| h.volume).sum();
    assert!((sum - volume - 18.7e-6).abs() < 0.2e-6, "{volume} m³ against the sum {sum}");
}

/// The figures of `docs/underwater.md`: per link and in all, the sum of the shapes (as
/// before) against the union, in sea water at g = 9.81 m/s², and how far the centre of
/// buoyancy moved (link frame; the whole arm's in the base frame at `q = 0`).
fn print_before_after<const N: usize>(arm: &Chain<N>, geometry: &Geometry) {
    let weight = |v: f64| SEA_WATER_DENSITY * 9.81 * v;
    let poses = arm.link_poses(&JointVector::<N>::zeros());
    println!("link: sum L (N) -> union L (N), centre moved mm");
    let (mut vs, mut ms, mut vu, mut mu) = (0.0, Vec3::zeros(), 0.0, Vec3::zeros());
    for (k, (l, h)) in arm.links().iter().zip(arm.link_hydro()).enumerate() {
        let mine = geometry.colliders().iter().filter(|c| c.link == k);
        let v: f64 = mine.clone().map(|c| shape_volume(&c.shape)).sum();
        let m: Vec3 = mine.map(|c| c.origin.translation.vector * shape_volume(&c.shape)).sum();
        let moved = if h.volume > 0.0 { (m / v - h.centre).norm() * 1e3 } else { f64::NAN };
        println!(
            "{}: {:.3} L ({:.1} N) -> {:.3} L ({:.1} N), {:.1} mm",
            l.name,
            v * 1e3,
            weight(v),
            h.volume * 1e3,
            weight(h.volume),
            moved
        );
        (vs, vu) = (vs + v, vu + h.volume);
        ms += (poses[k] * Point3::from(m / v)).coords * v;
        mu += (poses[k] * Point3::from(h.centre)).coords * h.volume;
    }
    println!(
        "arm: {:.3} L ({:.1} N) -> {:.3} L ({:.1} N), {:.1} mm",
        vs * 1e3,
        weight(vs),
        vu * 1e3,
        weight(vu),
        (ms / vs - mu / vu).norm() * 1e3
    );
}

/// Constant per-link values are the union at `q = 0`; in other poses the arm's shapes
/// overlap a little differently (a tube of one link against the next's housing). Over
/// poses within a radian of straight, the total stays within 1 % of the union there and
/// the centre of buoyancy within 5 mm (the docs' figure).
#[test]
fn the_union_changes_little_with_the_pose() {
    let geometry = models::kraken_7dof_geometry();
    let mut arm = models::kraken_7dof();
    arm.submerge(Water::SEA, &geometry).unwrap();
    let mut state = 3u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut worst_v, mut worst_c) = (0.0_f64, 0.0_f64);
    for _ in 0..8 {
        let q = JointVector::<7>::from_fn(|_, _| 2.0 * next() - 1.0);
        let poses = arm.link_poses(&q);
        let shapes: Vec<(Pose, Shape)> =
            geometry.colliders().iter().map(|c| (poses[c.link] * c.origin, c.shape)).collect();
        let union = union_moments(&shapes, &[]).unwrap();
        let (mut v, mut m) = (0.0, Vec3::zeros());
        for (h, pose) in arm.link_hydro().iter().zip(&poses) {
            v += h.volume;
            m += (pose * Point3::from(h.centre)).coords * h.volume;
        }
        worst_v = worst_v.max((v - union.volume).abs() / union.volume);
        worst_c = worst_c.max((m / v - union.centroid().unwrap()).norm());
    }
    println!("worst over the poses: volume {:.3} %, centre {:.2} mm", worst_v * 100.0, worst_c * 1e3);
    assert!(worst_v < 0.01 && worst_c < 0.005, "{worst_v} {worst_c}");
}

/// A link of more shapes than drag strips is refused, by name, not given the drag of some
/// of them; at the limit every shape has its strip.
#[test]
fn a_link_with_more_shapes_than_drag_strips_is_refused_by_name() {
    let mut chain = Chain::<1>::new();
    let link = Link {
        name: Name::new("forearm").unwrap(),
        inertia: RigidInertia::solid_box(1.0, Vec3::repeat(0.1), Vec3::zeros()),
    };
    chain.push(Joint::revolute(Name::new("j").unwrap(), Pose::identity(), Vec3::z()), link).unwrap();
    let mut geometry = Geometry::new();
    for k in 0..MAX_DRAG_STRIPS {
        let at = Pose::translation(0.1 * k as f64, 0.0, 0.0);
        geometry.push(Collider::new(0, at, Shape::Sphere { radius: 0.03 })).unwrap();
    }
    chain.submerge(Water::SEA, &geometry).unwrap();
    assert_eq!(chain.link_hydro()[0].drag.iter().flatten().count(), MAX_DRAG_STRIPS);
    let before = chain.clone();
    geometry
        .push(Collider::new(0, Pose::translation(-0.1, 0.0, 0.0), Shape::Sphere { radius: 0.03 }))
        .unwrap();
    let mut wet = Chain::<1>::new();
    wet.push(*before.joints().first().unwrap(), before.links()[0]).unwrap();
    let e = wet.submerge(Water::SEA, &geometry).unwrap_err();
    assert_eq!(
        e,
        HydroError::Surface {
            link: Name::new("forearm").unwrap(),
            error: SurfaceError::TooManyShapes { shapes: MAX_DRAG_STRIPS + 1 }
        }
    );
    let text = e.to_string();
    assert!(text.contains("'forearm'") && text.contains("drag strips"), "{text}");
    // Nothing changed: still in air, no hydrodynamics.
    assert!(wet.water().is_none() && wet.link_hydro()[0].volume == 0.0);
}
