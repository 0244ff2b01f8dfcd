//! What the contact tests share: random pushes on an arm's outer surface.

use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::{Chain, JointVector, Vec3};
use kraken_testkit::Rng;

/// A point on `link`'s outer surface at `q` and its normal, base frame.
pub(crate) fn surface_point<const N: usize>(
    chain: &Chain<N>,
    geometry: &Geometry,
    q: &JointVector<N>,
    link: usize,
    rng: &mut Rng,
) -> (Vec3, Vec3) {
    let poses = chain.link_poses(q);
    let area = geometry.link_area(link);
    loop {
        let mut pick = rng.uniform(0.0, area);
        let mut chosen = None;
        for (k, c) in geometry.colliders().iter().enumerate().filter(|(_, c)| c.link == link) {
            chosen = Some((k, c));
            pick -= c.shape.area();
            if pick <= 0.0 {
                break;
            }
        }
        let (k, c) = chosen.expect("every link has a surface");
        let (p, n) =
            c.shape.surface_point(rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
        let x = c.pose_in_base(&poses[link]);
        let (p, n) = (x.transform_point(&p.into()).coords, x.rotation * n);
        let outer = geometry.colliders().iter().enumerate().all(|(j, o)| {
            j == k || {
                let local = o.pose_in_base(&poses[o.link]).inverse_transform_point(&p.into()).coords;
                o.shape.signed_distance(&local) > 1e-6
            }
        });
        if outer {
            return (p, n);
        }
    }
}

/// A direction into the surface of normal `n`, at most 60° from `-n`.
pub(crate) fn inward(n: &Vec3, rng: &mut Rng) -> Vec3 {
    loop {
        let u = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
        let d = (-n + u * 0.9).normalize();
        if d.dot(n) < -0.5 {
            return d;
        }
    }
}
