//! Contact location against an independent construction: the wrench of a point force at a
//! sampled surface point (`[F; p x F]`) and its joint torques (`J_cᵀ F` of the dynamics
//! crate's point Jacobian), located back to that point.

use kraken_control::contact::{ContactLocator, ContactState, LocatorConfig};
use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::{Chain, JointVector, Vec3, Wrench, models, point_wrench};
use kraken_testkit::Rng;
use proptest::prelude::*;

mod common;
use common::{inward, surface_point};

fn random_pose<const N: usize>(chain: &Chain<N>, rng: &mut Rng) -> JointVector<N> {
    let (lo, hi) = chain.position_limits();
    JointVector::<N>::from_fn(|j, _| rng.uniform(0.9 * lo[j], 0.9 * hi[j]))
}

fn tau_of<const N: usize>(
    chain: &Chain<N>,
    q: &JointVector<N>,
    link: usize,
    p: &Vec3,
    f: &Vec3,
) -> JointVector<N> {
    let in_link = chain.link_poses(q)[link].inverse_transform_point(&(*p).into()).coords;
    let j = chain.point_jacobian(q, link, &in_link).unwrap();
    j.fixed_rows::<3>(0).tr_mul(f)
}

const EXACT: LocatorConfig = LocatorConfig { torque_noise_nm: 1e-9, ..LocatorConfig::DEFAULT };

/// True when `found` is on the line of action through `p` along `f`, before `p`.
fn before_on_the_line(found: &Vec3, p: &Vec3, f: &Vec3) -> bool {
    let back = found - p;
    back.dot(f) < 0.0 && back.cross(&f.normalize()).norm() < 1e-9
}

/// Noise-free, every push is found at its point (1e-9 m) on its link, unless its line of
/// action enters the arm before it: no measurement tells those apart (the same wrench, and
/// on the same link the same torques), and the first entry along the force is reported,
/// flagged ambiguous when on another link.
fn exact<const N: usize>(chain: &Chain<N>, geometry: Geometry, seed: u64) {
    let locator = ContactLocator::new(geometry, EXACT);
    let mut rng = Rng::new(seed);
    let (mut hidden, mut hidden_base) = (0, 0);
    for link in 0..chain.dof() {
        for _ in 0..60 {
            let q = random_pose(chain, &mut rng);
            let (p, n) = surface_point(chain, &geometry, &q, link, &mut rng);
            let f = inward(&n, &mut rng) * rng.uniform(2.0, 20.0);
            let w: Wrench = point_wrench(&p, &f);
            let tau = tau_of(chain, &q, link, &p, &f);
            for torques in [Some(&tau), None] {
                let c = locator.locate(chain, &q, &w, torques);
                let what = format!("link {link}, q {q:?}, torques {}", torques.is_some());
                assert_eq!(c.state, ContactState::Located, "{what}");
                assert!((c.force - f).norm() < 1e-9);
                assert!(c.normal.dot(&f) < 0.0, "{what}: the force points into the surface");
                if (c.point - p).norm() < 1e-9 {
                    assert_eq!(c.link, link, "{what}");
                } else {
                    assert!(before_on_the_line(&c.point, &p, &f), "{what}: {:?} instead of {p:?}", c.point);
                    assert!(c.link == link || c.ambiguous, "{what}: link {} not flagged", c.link);
                    if torques.is_some() {
                        hidden += 1;
                    } else {
                        hidden_base += 1;
                    }
                }
                if torques.is_some() {
                    assert!(c.torque_residual_nm < 1e-9, "{what}: {}", c.torque_residual_nm);
                }
            }
        }
    }
    let total = 60 * chain.dof();
    println!(
        "{N} joints: of {total} pushes, {hidden} behind another part of their own link along their line \
         (with torques), {hidden_base} behind any part of the arm (base sensor alone)"
    );
    // Most pushes are in the open.
    assert!(hidden_base * 5 < total, "{hidden_base} of {total}");
}

#[test]
fn noise_free_pushes_are_located_exactly_on_the_lab_arm() {
    exact(&models::lab_2dof(), models::lab_2dof_geometry(), 15);
}

#[test]
fn noise_free_pushes_are_located_exactly_on_the_7_joint_arm() {
    exact(&models::kraken_7dof(), models::kraken_7dof_geometry(), 16);
}

#[test]
fn no_location_for_no_force_a_moment_or_a_line_past_the_arm() {
    let chain = models::lab_2dof();
    let locator = ContactLocator::new(models::lab_2dof_geometry(), LocatorConfig::DEFAULT);
    let q = JointVector::<2>::new(0.3, 0.8);
    let small = Wrench::new(0.2, -0.3, 0.1, 0.01, 0.0, 0.02);
    assert_eq!(locator.locate(&chain, &q, &small, None).state, ContactState::NoForce);
    let moment = Wrench::new(0.1, 0.0, 0.0, 0.0, 2.0, 0.0);
    assert_eq!(locator.locate(&chain, &q, &moment, None).state, ContactState::NotPointForce);
    // A force with a moment about its own line: no point force makes it.
    let twist = Wrench::new(0.0, 0.0, 10.0, 0.0, 0.0, 3.0);
    let c = locator.locate(&chain, &q, &twist, None);
    assert_eq!(c.state, ContactState::NotPointForce);
    assert!((c.line_moment_nm - 3.0).abs() < 1e-12);
    // A push 2 m away from the arm.
    let far = point_wrench(&Vec3::new(2.0, 2.0, 0.0), &Vec3::new(0.0, 0.0, -10.0));
    assert_eq!(locator.locate(&chain, &q, &far, None).state, ContactState::Missed);
    let nan = Wrench::new(f64::NAN, 0.0, 10.0, 0.0, 0.0, 0.0);
    assert_eq!(locator.locate(&chain, &q, &nan, None).state, ContactState::NotPointForce);
}

#[test]
fn a_line_that_grazes_the_arm_locates_at_the_nearest_surface_point() {
    // A downward push whose line passes 1 cm beside the lab arm's column.
    let chain = models::lab_2dof();
    let locator = ContactLocator::new(models::lab_2dof_geometry(), LocatorConfig::DEFAULT);
    let q = JointVector::<2>::new(0.0, 0.0);
    let beside = Vec3::new(0.04, 0.0, 0.12);
    let f = Vec3::new(0.0, 10.0, 0.0);
    let c = locator.locate(&chain, &q, &point_wrench(&beside, &f), None);
    assert_eq!(c.state, ContactState::Located, "{c:?}");
    assert_eq!(c.link, 0);
    assert!((c.miss_m - 0.01).abs() < 1e-6, "{c:?}");
    assert!((c.point - Vec3::new(0.03, 0.0, 0.12)).norm() < 1e-6, "{c:?}");
}

proptest! {
    /// Every point of the line of action, with the force, gives the base the wrench the
    /// line was made from.
    #[test]
    fn the_line_of_action_reproduces_the_wrench(
        f in prop::array::uniform3(-50.0..50.0f64),
        p in prop::array::uniform3(-1.0..1.0f64),
        l in -2.0..2.0f64,
    ) {
        let f = Vec3::from(f);
        prop_assume!(f.norm() > 0.1);
        let w = point_wrench(&Vec3::from(p), &f);
        let m = Vec3::new(w[3], w[4], w[5]);
        let p0 = f.cross(&m) / f.norm_squared();
        let back = point_wrench(&(p0 + f.normalize() * l), &f);
        prop_assert!((back - w).norm() < 1e-10 * (1.0 + w.norm()));
        // The line's foot is the point of the line nearest the base origin.
        prop_assert!(p0.dot(&f).abs() < 1e-10 * f.norm());
    }
}
