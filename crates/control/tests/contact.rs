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

/// How far `point` is from the line of action of the wrench `w` (m): the moment about it
/// less its part along `F` is `δ × F` for the offset `δ` to the line, so
/// `|δ| = |(M - point × F) × F| / |F|²`; zero when a force `F` at `point` makes `w`.
fn off_the_line(point: &Vec3, w: &Wrench) -> f64 {
    let (f, m) = (Vec3::new(w[0], w[1], w[2]), Vec3::new(w[3], w[4], w[5]));
    (m - point.cross(&f)).cross(&f).norm() / f.norm_squared()
}

/// Each link's least distance to the line `a + s d` (|s| < 0.5 m) and the line's point
/// there, by sampling it every 10 µm against every collider's signed distance: the
/// near-miss search's independent reference.
fn nearest_by_sampling<const N: usize>(
    chain: &Chain<N>,
    geometry: &Geometry,
    q: &JointVector<N>,
    a: &Vec3,
    d: &Vec3,
) -> Vec<(f64, Vec3)> {
    let poses = chain.link_poses(q);
    let mut best = vec![(f64::INFINITY, Vec3::zeros()); chain.dof()];
    for k in -50_000..=50_000 {
        let x = a + d * (f64::from(k) * 1e-5);
        for c in geometry.colliders() {
            let local = c.pose_in_base(&poses[c.link]).inverse_transform_point(&x.into()).coords;
            let sd = c.shape.signed_distance(&local);
            if sd < best[c.link].0 {
                best[c.link] = (sd, x);
            }
        }
    }
    best
}

#[test]
fn a_near_miss_is_located_on_the_line_of_action_not_at_the_surface_point_beside_it() {
    // A push along y whose line passes 1 cm beside the lab arm's column (radius 30 mm, on
    // the z axis at q = 0), as from a bump on the column the surface leaves out.
    let chain = models::lab_2dof();
    let locator = ContactLocator::new(models::lab_2dof_geometry(), LocatorConfig::DEFAULT);
    let q = JointVector::<2>::new(0.0, 0.0);
    let beside = Vec3::new(0.04, 0.0, 0.12);
    let f = Vec3::new(0.0, 10.0, 0.0);
    let w = point_wrench(&beside, &f);
    let tau = tau_of(&chain, &q, 0, &beside, &f);
    for torques in [None, Some(&tau)] {
        let c = locator.locate(&chain, &q, &w, torques);
        assert_eq!(c.state, ContactState::Located, "{c:?}");
        assert_eq!(c.link, 0);
        assert!((c.miss_m - 0.01).abs() < 1e-6, "{c:?}");
        // The line's point nearest the column, which reproduces the wrench; the surface
        // point 1 cm beside it (the old answer) would add a moment of 0.1 N·m.
        assert!((c.point - beside).norm() < 1e-6, "{c:?}");
        assert!(off_the_line(&c.point, &w) < 1e-12, "{c:?}");
        assert!((c.normal - Vec3::x()).norm() < 1e-6, "{c:?}");
        assert!((c.point - c.normal * c.miss_m - Vec3::new(0.03, 0.0, 0.12)).norm() < 1e-6, "{c:?}");
        assert!(!c.ambiguous && c.candidates == 1, "{c:?}");
        if torques.is_some() {
            // A force along the line on the same link moves the joints as the true one.
            assert!(c.torque_residual_nm < 1e-9, "{c:?}");
        }
    }
}

#[test]
fn a_line_past_the_arm_by_more_than_max_miss_is_missed() {
    // The same push moved out from the column: within max_miss_m (3 cm) it locates, on its
    // line, beyond it it is not located.
    let chain = models::lab_2dof();
    let locator = ContactLocator::new(models::lab_2dof_geometry(), LocatorConfig::DEFAULT);
    let q = JointVector::<2>::new(0.0, 0.0);
    let f = Vec3::new(0.0, 10.0, 0.0);
    let within = Vec3::new(0.03 + 0.029, 0.0, 0.12);
    let c = locator.locate(&chain, &q, &point_wrench(&within, &f), None);
    assert!(c.is_located() && c.link == 0, "{c:?}");
    assert!((c.miss_m - 0.029).abs() < 1e-6 && (c.point - within).norm() < 1e-6, "{c:?}");
    let beyond = Vec3::new(0.03 + 0.031, 0.0, 0.12);
    let c = locator.locate(&chain, &q, &point_wrench(&beyond, &f), None);
    assert_eq!(c.state, ContactState::Missed, "{c:?}");
    assert!(!c.is_located() && c.point.iter().all(|v| v.is_nan()) && c.miss_m.is_nan(), "{c:?}");
    // A tighter max_miss_m turns the 1 cm graze into a miss.
    let tight = ContactLocator::new(
        models::lab_2dof_geometry(),
        LocatorConfig { max_miss_m: 0.005, ..LocatorConfig::DEFAULT },
    );
    let graze = point_wrench(&Vec3::new(0.04, 0.0, 0.12), &f);
    assert_eq!(tight.locate(&chain, &q, &graze, None).state, ContactState::Missed);
}

#[test]
fn a_near_miss_beside_two_links_is_ambiguous_without_torques_and_told_apart_with_them() {
    // At q = 0 the bar (link 1) stands on the hub (link 0): a horizontal line at z = 0.29
    // past the bar's vertical edge at (x, y) = (15, 64) mm, 5 mm out along the diagonal,
    // runs about 14 mm past the hub's rim and enters nothing.
    let chain = models::lab_2dof();
    let geometry = models::lab_2dof_geometry();
    let locator = ContactLocator::new(geometry, LocatorConfig::DEFAULT);
    let q = JointVector::<2>::new(0.0, 0.0);
    let out = Vec3::new(1.0, 1.0, 0.0).normalize();
    let a = Vec3::new(0.015, 0.064, 0.29) + out * 0.005;
    let d = Vec3::new(1.0, -1.0, 0.0).normalize();
    let f = d * 5.0;
    let w = point_wrench(&a, &f);
    let reference = nearest_by_sampling(&chain, &geometry, &q, &a, &d);
    let ((bar_miss, bar_point), (hub_miss, hub_point)) = (reference[1], reference[0]);
    assert!((bar_miss - 0.005).abs() < 1e-7 && (bar_point - a).norm() < 2e-5, "{reference:?}");
    assert!(hub_miss > bar_miss && hub_miss < LocatorConfig::DEFAULT.max_miss_m, "{reference:?}");

    let c = locator.locate(&chain, &q, &w, None);
    assert_eq!((c.state, c.link, c.candidates), (ContactState::Located, 1, 2), "{c:?}");
    assert!(c.ambiguous, "a near miss with another link's near miss on its line: {c:?}");
    assert!((c.miss_m - bar_miss).abs() < 1e-7 && (c.point - bar_point).norm() < 2e-5, "{c:?}");
    assert!(off_the_line(&c.point, &w) < 1e-12, "{c:?}");
    assert!((c.next_candidate_m - (hub_point - bar_point).norm()).abs() < 4e-5, "{c:?}");

    // With the joint torques of the force on the bar at its point on the line, the hub's
    // candidate (link 0 moves no joint 1) no longer explains them.
    let tau = tau_of(&chain, &q, 1, &a, &f);
    let c = locator.locate(&chain, &q, &w, Some(&tau));
    assert_eq!((c.state, c.link), (ContactState::Located, 1), "{c:?}");
    assert!(!c.ambiguous && c.torque_residual_nm < 1e-9, "{c:?}");
    assert!((c.point - bar_point).norm() < 2e-5, "{c:?}");
    // Pushed on the hub instead (a force on link 0 along the same line), the torques pick
    // the hub's candidate, on the line too.
    let tau = tau_of(&chain, &q, 0, &hub_point, &f);
    let c = locator.locate(&chain, &q, &w, Some(&tau));
    assert_eq!((c.state, c.link), (ContactState::Located, 0), "{c:?}");
    assert!((c.miss_m - hub_miss).abs() < 1e-7 && (c.point - hub_point).norm() < 2e-5, "{c:?}");
    assert!(c.torque_residual_nm < 1e-9 && off_the_line(&c.point, &w) < 1e-12, "{c:?}");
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

/// The external wrench's noise as the cycle estimates it on the lab arm at rest, per cycle
/// (the JR3's 8 kHz noise through its F1 filter, read at 500 Hz; `[N, N, N, N·m, N·m, N·m]`,
/// measured on the simulated arm): the held-out experiment's noise.
const ESTIMATOR_NOISE: [f64; 6] = [0.020, 0.020, 0.032, 0.0016, 0.0016, 0.0012];

/// One held-out push's outcome.
#[derive(Debug)]
struct Held {
    state: ContactState,
    right_link: bool,
    error_m: f64,
    miss_m: f64,
    /// Distance of the located point from the true line of action (m).
    off_line_m: f64,
    /// How far the noise moved the line there (m): the measured line's distance from the
    /// true line's point nearest the located point ([`off_the_line`]).
    shift_m: f64,
    /// Distance of the located point from the measured line (m).
    off_measured_m: f64,
}

/// 200 pushes of 5 N at random points of the lab arm's outer surface (alternately on each
/// link, at most 60° from the inward normal), their wrench plus `scale` times the
/// estimator's noise, located from the base sensor alone.
fn held_out(locator: &ContactLocator, seed: u64, scale: f64) -> Vec<Held> {
    let chain = models::lab_2dof();
    let geometry = *locator.geometry();
    let mut rng = Rng::new(seed);
    (0..200)
        .map(|k| {
            let link = k % 2;
            let q = random_pose(&chain, &mut rng);
            let (p, n) = surface_point(&chain, &geometry, &q, link, &mut rng);
            let f = inward(&n, &mut rng) * 5.0;
            let noise = Wrench::from_fn(|a, _| scale * ESTIMATOR_NOISE[a] * rng.normal());
            let w = point_wrench(&p, &f) + noise;
            let c = locator.locate(&chain, &q, &w, None);
            let fd = f.normalize();
            let foot = p + fd * (c.point - p).dot(&fd);
            Held {
                state: c.state,
                right_link: c.link == link,
                error_m: (c.point - p).norm(),
                miss_m: c.miss_m,
                off_line_m: (c.point - p).cross(&fd).norm(),
                shift_m: off_the_line(&foot, &w),
                off_measured_m: off_the_line(&c.point, &w),
            }
        })
        .collect()
}

/// Of the located pushes: right link (%), median distance to the true point (m), how many
/// more than 2.7 cm off the true line, how many off it by more than the noise's shift
/// (1 % and 1 µm of slack: the two lines are skew, the shift is taken at the foot), how
/// many near misses.
fn summary(out: &[Held]) -> (usize, f64, f64, usize, usize, usize) {
    let located: Vec<&Held> = out.iter().filter(|h| h.state == ContactState::Located).collect();
    let right = located.iter().filter(|h| h.right_link).count();
    let mut err: Vec<f64> = located.iter().map(|h| h.error_m).collect();
    err.sort_by(f64::total_cmp);
    let far = located.iter().filter(|h| h.off_line_m > 0.027).count();
    let beyond = located.iter().filter(|h| h.off_line_m > 1.01 * h.shift_m + 1e-6).count();
    let near = located.iter().filter(|h| h.miss_m > 0.0).count();
    (located.len(), 100.0 * right as f64 / located.len() as f64, err[err.len() / 2], far, beyond, near)
}

#[test]
fn held_out_pushes_are_located_on_their_measured_line_of_action() {
    // Issue 34: the near-miss fallback returned the surface point nearest the line, off it
    // by the miss (up to max_miss_m). Every located point must reproduce the measured
    // wrench (be on its line, to 1 nm) and so lie within the noise's shift of the true line.
    let locator = ContactLocator::new(models::lab_2dof_geometry(), LocatorConfig::DEFAULT);
    for (scale, seed) in [(1.0, 34), (1.0, 35), (8.0, 34), (8.0, 35)] {
        let out = held_out(&locator, seed, scale);
        let (located, right, median, far, beyond, near) = summary(&out);
        println!(
            "{scale}x estimator noise, seed {seed}: {located} of 200 located, right link {right:.1} %, \
             median error {:.2} mm, {far} more than 2.7 cm off the true line, {beyond} off it by more \
             than the noise's shift, {near} near misses",
            median * 1e3
        );
        for h in out.iter().filter(|h| h.state == ContactState::Located) {
            assert!(h.off_measured_m < 1e-9, "{scale}x, seed {seed}: off the measured line: {h:?}");
        }
        // At 8x the lines' skew outgrows the shift's 1 % slack now and then (an entry 1.1 %
        // past it, seed 34): there the measured line alone is the check.
        if scale == 1.0 {
            assert_eq!(located, 200);
            assert_eq!(beyond, 0, "{scale}x, seed {seed}");
            assert_eq!(far, 0, "{scale}x, seed {seed}");
            assert!(right >= 95.0 && median < 2e-3, "{scale}x, seed {seed}: {right} %, {median} m");
            assert!(near > 0, "the experiment exercises the near-miss fallback");
        }
    }
}
