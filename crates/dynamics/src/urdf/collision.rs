//! The arm's surface from a URDF's `<collision>` elements, on the chain's links.
//!
//! Read: `<collision>` with `<origin>` and a `<geometry>` of `<box size>`, `<cylinder
//! radius length>` (along z, centred), `<sphere radius>`, `<capsule radius length>` (the
//! SDFormat / Drake extension: a cylinder of that length with hemispherical ends), or
//! `<mesh filename scale>` of an STL file (binary or ASCII), which is **approximated by its
//! bounding capsule** (along its bounding box's longest side; [`bounding_capsule`]) and
//! noted. A collision on a link fixed to a moving link is placed on that link, as its
//! inertia is; one on the base side of the sensor is left out (the sensor does not feel a
//! push there) and noted.

use super::{Parsed, UrdfError, UrdfOptions, child, elements, line, numbers, origin, required};
use crate::geometry::{Collider, Geometry, Shape, bounding_capsule};
use crate::{Pose, Vec3};
use roxmltree::{Document, Node};
use std::format;
use std::path::Path;
use std::string::{String, ToString};
use std::vec::Vec;

/// Largest mesh file read (bytes).
pub const MAX_MESH_BYTES: u64 = 256 << 20;

/// The surface read from a URDF.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfGeometry {
    /// The colliders, on the chain's links.
    pub geometry: Geometry,
    /// What was approximated or left out, for a person.
    pub notes: Vec<String>,
    /// Links of the chain with no collision: a contact there cannot be located.
    pub uncovered: Vec<String>,
}

/// The surface of the chain [`crate::Chain::from_urdf_str`] reads from `xml` with the same
/// `options`. Mesh files need a directory to be found in: see [`geometry_from_urdf_file`].
///
/// # Errors
/// As the chain's import; [`UrdfError::Collision`] for a collision element that is not
/// understood or not a valid shape, [`UrdfError::Mesh`] for any mesh.
pub fn geometry_from_urdf_str(xml: &str, options: UrdfOptions<'_>) -> Result<UrdfGeometry, UrdfError> {
    read(xml, options, None)
}

/// [`geometry_from_urdf_str`] of a file; mesh file names are relative to its directory.
///
/// # Errors
/// [`UrdfError::Io`], else as [`geometry_from_urdf_str`], and [`UrdfError::Mesh`] for a
/// mesh that cannot be found or read.
pub fn geometry_from_urdf_file(
    path: impl AsRef<Path>,
    options: UrdfOptions<'_>,
) -> Result<UrdfGeometry, UrdfError> {
    let path = path.as_ref();
    let xml = std::fs::read_to_string(path)
        .map_err(|source| UrdfError::Io { path: path.display().to_string(), source })?;
    read(&xml, options, Some(path.parent().unwrap_or(Path::new("."))))
}

fn read(xml: &str, options: UrdfOptions<'_>, dir: Option<&Path>) -> Result<UrdfGeometry, UrdfError> {
    let parsed = Parsed::new(xml, options)?;
    let tree = parsed.tree();
    let doc = &parsed.doc;
    let mut geometry = Geometry::new();
    let mut notes = Vec::new();
    for node in elements(doc.root_element(), "link") {
        let name = required(doc, node, "name")?;
        let (link, pose) = parsed.placement(&tree, name);
        for col in elements(node, "collision") {
            let Some(link) = link else {
                notes.push(format!("link '{name}': a collision on the base side of the sensor, left out"));
                continue;
            };
            let bad =
                |why: String| UrdfError::Collision { link: name.to_string(), line: line(doc, col), why };
            let (shape_pose, shape) = shape(doc, col, dir, name, &mut notes)?;
            geometry
                .push(Collider::new(link, pose * origin(doc, col)? * shape_pose, shape))
                .map_err(|e| bad(e.to_string()))?;
        }
    }
    let uncovered = (0..parsed.path.len())
        .filter(|&l| !geometry.covers(l))
        .map(|l| parsed.joints[parsed.path[l]].child.clone())
        .collect();
    Ok(UrdfGeometry { geometry, notes, uncovered })
}

/// The shape of one `<collision>` and its pose in the collision's frame.
fn shape(
    doc: &Document<'_>,
    col: Node<'_, '_>,
    dir: Option<&Path>,
    link: &str,
    notes: &mut Vec<String>,
) -> Result<(Pose, Shape), UrdfError> {
    let at = line(doc, col);
    let bad = |why: String| UrdfError::Collision { link: link.to_string(), line: at, why };
    let geom = child(col, "geometry").ok_or_else(|| bad("<collision> without <geometry>".into()))?;
    let node = geom.children().find(|c| c.is_element()).ok_or_else(|| bad("an empty <geometry>".into()))?;
    let num = |attr: &str| -> Result<f64, UrdfError> {
        Ok(numbers::<1>(doc, node, attr, required(doc, node, attr)?)?[0])
    };
    let shape = match node.tag_name().name() {
        "box" => {
            Shape::Box { size: Vec3::from(numbers::<3>(doc, node, "size", required(doc, node, "size")?)?) }
        }
        "cylinder" => Shape::Cylinder { radius: num("radius")?, length: num("length")? },
        "sphere" => Shape::Sphere { radius: num("radius")? },
        "capsule" => Shape::Capsule { radius: num("radius")?, length: num("length")? },
        "mesh" => {
            let file = required(doc, node, "filename")?;
            let scale = match node.attribute("scale") {
                Some(t) => Vec3::from(numbers::<3>(doc, node, "scale", t)?),
                None => Vec3::repeat(1.0),
            };
            let mesh_err = |why: String| UrdfError::Mesh {
                link: link.to_string(),
                file: file.to_string(),
                line: at,
                why,
            };
            let points = mesh_points(file, dir).map_err(mesh_err)?;
            let points: Vec<Vec3> = points.iter().map(|p| p.component_mul(&scale)).collect();
            let (pose, capsule) = bounding_capsule(&points).ok_or_else(|| mesh_err("no vertices".into()))?;
            notes.push(format!(
                "link '{link}': mesh {file} approximated by its bounding capsule ({capsule:?})"
            ));
            return Ok((pose, capsule));
        }
        other => {
            return Err(bad(format!(
                "<{other}> is not a collision shape read here (box, cylinder, sphere, capsule, mesh)"
            )));
        }
    };
    if !shape.is_valid() {
        return Err(bad(format!("{shape:?} has a dimension that is not a positive number")));
    }
    Ok((Pose::identity(), shape))
}

/// The vertices of an STL mesh named by a URDF `filename`.
fn mesh_points(file: &str, dir: Option<&Path>) -> Result<Vec<Vec3>, String> {
    if file.starts_with("package://") {
        return Err("package:// names need ROS to resolve; give the path relative to the URDF file".into());
    }
    let name = file.strip_prefix("file://").unwrap_or(file);
    let path = match dir {
        _ if Path::new(name).is_absolute() => Path::new(name).to_path_buf(),
        Some(d) => d.join(name),
        None => return Err("a mesh file needs the URDF's directory: read the URDF from its file".into()),
    };
    let len = std::fs::metadata(&path).map_err(|e| format!("{}: {e}", path.display()))?.len();
    if len > MAX_MESH_BYTES {
        return Err(format!("{}: {len} bytes, more than the {MAX_MESH_BYTES} read", path.display()));
    }
    let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    stl_vertices(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// The vertices of an STL file, binary (80-byte header, triangle count, 50 bytes per
/// triangle) or ASCII (`vertex x y z` lines). Refused: anything else, a count that does not
/// match the size, a value that is not finite.
pub fn stl_vertices(bytes: &[u8]) -> Result<Vec<Vec3>, String> {
    if bytes.len() >= 84 {
        let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if count.checked_mul(50).and_then(|n| n.checked_add(84)) == Some(bytes.len()) {
            let mut out = Vec::with_capacity(count * 3);
            for t in bytes[84..].chunks_exact(50) {
                for v in 0..3 {
                    let at = 12 + 12 * v;
                    let f = |k: usize| {
                        let b = &t[at + 4 * k..at + 4 * k + 4];
                        f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    };
                    out.push(Vec3::new(f(0), f(1), f(2)));
                }
            }
            return finite(out);
        }
    }
    let text = std::str::from_utf8(bytes)
        .map_err(|_| "neither a binary STL (size and count disagree) nor ASCII".to_string())?;
    if !text.trim_start().starts_with("solid") {
        return Err("neither a binary STL (size and count disagree) nor an ASCII one (no 'solid')".into());
    }
    let mut out = Vec::new();
    for (n, l) in text.lines().enumerate() {
        let mut it = l.split_whitespace();
        if it.next() != Some("vertex") {
            continue;
        }
        let mut v = [0.0; 3];
        for x in &mut v {
            *x = it
                .next()
                .and_then(|t| t.parse::<f64>().ok())
                .ok_or_else(|| format!("line {}: a vertex needs three numbers", n + 1))?;
        }
        out.push(Vec3::from(v));
    }
    finite(out)
}

fn finite(points: Vec<Vec3>) -> Result<Vec<Vec3>, String> {
    if points.iter().all(|p| p.iter().all(|v| v.is_finite())) {
        Ok(points)
    } else {
        Err("a vertex that is not finite".into())
    }
}
