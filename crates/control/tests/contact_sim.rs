//! Contact location on the simulated arm, as the cycle sees it: pushes of 2, 5 and 20 N at
//! random points of every link (random poses, random directions into the surface), the
//! JR3's noise at 8 kHz through its filter and the estimator, joint friction; located from
//! the cycle's external wrench alone and with the external joint torques (the model's
//! torques less the commanded ones). The table gives, per arm, link and force, the
//! localisation error's median and 95th percentile and the share put on the wrong link.

use core::cell::RefCell;
use kraken_control::admittance::AxisParams;
use kraken_control::contact::{ContactLocator, LocatorConfig};
use kraken_control::cycle::ImpedanceParams;
use kraken_control::{Command, Controller, ControllerConfig, InteractionPoint, Mode, Phase};
use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::{BaseMotion, Chain, Friction, JointVector, Vec3, Wrench, models};
use kraken_hal::drive::DriveModel;
use kraken_hal::sim::world::ScriptedForce;
use kraken_hal::sim::{SensorModel, SimArm, SimConfig};
use kraken_hal::{FilterStage, ForceTorqueSensor};
use kraken_testkit::Rng;

mod common;
use common::{inward, surface_point};

const DT: f64 = 0.002;
const FORCES: [f64; 3] = [2.0, 5.0, 20.0];
const POINTS_PER_LINK: usize = 50;
const PUSHES_PER_POSE: usize = 6;
/// Cycles the external wrench is averaged over before locating (0.1 s).
const AVERAGE: usize = 50;

/// One push's outcome.
#[derive(Clone, Copy, Debug)]
struct Outcome {
    link: usize,
    force: f64,
    /// Error (m) and link right, base sensor alone; `None` when not located.
    base: Option<(f64, bool)>,
    /// The same with the joint torques.
    torques: Option<(f64, bool)>,
}

/// Every push on `chain` at random poses.
fn survey<const N: usize>(
    chain: Chain<N>,
    geometry: Geometry,
    sensor: SensorModel,
    seed: u64,
) -> Vec<Outcome> {
    let locator = ContactLocator::new(geometry, LocatorConfig::DEFAULT);
    let mut rng = Rng::new(seed);
    let (lo, hi) = chain.position_limits();
    // Every (link, force) pair POINTS_PER_LINK times, shuffled over the poses.
    let mut plan: Vec<(usize, f64)> = (0..chain.dof())
        .flat_map(|l| FORCES.iter().flat_map(move |&f| core::iter::repeat_n((l, f), POINTS_PER_LINK)))
        .collect();
    for i in (1..plan.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        plan.swap(i, j);
    }
    let mut out = Vec::with_capacity(plan.len());
    for pushes in plan.chunks(PUSHES_PER_POSE) {
        let mut sim_cfg = SimConfig::new(chain.clone());
        sim_cfg.sensor = sensor;
        sim_cfg.initial_q = core::array::from_fn(|j| rng.uniform(0.8 * lo[j], 0.8 * hi[j]));
        // Drives sized to each joint's torque (the lab's SC-610 on the FHA-8C for the lab
        // arm; the same scaling to the 7-joint arm's larger joints).
        let drives: [DriveModel; N] = core::array::from_fn(|j| {
            let effort = chain.joints()[j].limits.effort;
            DriveModel::SC610_FHA8C.sized_for(effort)
        });
        for (m, d) in sim_cfg.motors.iter_mut().zip(&drives) {
            m.drive = *d;
        }
        let mut cfg = ControllerConfig::<N>::lab();
        cfg.drives = drives;
        cfg.sensor_full_scale = sensor.full_scale;
        // The reflex would stop the survey at the larger pushes near the base.
        cfg.collision_force_n = 1e6;
        let sim = RefCell::new(SimArm::new(sim_cfg));
        let mut ctrl = Controller::new(chain.clone(), cfg).unwrap();
        let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
        sensor.set_filter(FilterStage::F1).unwrap();
        // Run `n` cycles: the last sample, and the external wrench averaged over the last
        // AVERAGE of them (the per-cycle estimate carries the joint accelerations' noise
        // through the model's inertia).
        let mut cycles = |ctrl: &mut Controller<N>, n: usize| {
            let mut last = None;
            let mut sum = Wrench::zeros();
            for k in 0..n {
                let s = ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
                if k + AVERAGE >= n {
                    sum += Wrench::from(s.wrench_ext);
                }
                last = Some(s);
                sim.borrow_mut().advance(DT);
            }
            (last.unwrap(), sum / AVERAGE.min(n) as f64)
        };
        cycles(&mut ctrl, 250);
        assert_eq!(ctrl.phase(), Phase::Ready, "{:?}", ctrl.supervisor().first());
        for &(link, force) in pushes {
            let q_now = *sim.borrow().q();
            let (p, n) = surface_point(&chain, &geometry, &q_now, link, &mut rng);
            let point_link = chain.link_poses(&q_now)[link].inverse_transform_point(&p.into()).coords;
            let f = inward(&n, &mut rng) * force;
            let start = sim.borrow().time_s() + 0.02;
            sim.borrow_mut().world_mut().forces[0] = Some(ScriptedForce {
                link,
                point_link,
                force_base: f,
                start_s: start,
                hold_s: 0.3,
                ramp_s: 0.03,
            });
            // To the end of the hold.
            let (s, wrench) = cycles(&mut ctrl, 160);
            assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
            let q = JointVector::<N>::from(s.q);
            let truth = chain.link_poses(sim.borrow().q())[link].transform_point(&point_link.into()).coords;
            let model =
                chain.rnea(&q, &JointVector::from(s.qd), &JointVector::from(s.qdd), &BaseMotion::default());
            let tau_ext = model - JointVector::from(s.torque_cmd);
            let score = |c: kraken_control::contact::Contact| {
                c.is_located().then(|| ((c.point - truth).norm(), c.link == link))
            };
            out.push(Outcome {
                link,
                force,
                base: score(locator.locate(&chain, &q, &wrench, None)),
                torques: score(locator.locate(&chain, &q, &wrench, Some(&tau_ext))),
            });
            // Let the push end and the arm settle.
            sim.borrow_mut().world_mut().forces[0] = None;
            cycles(&mut ctrl, 50);
        }
    }
    out
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Per (link, force): median and p95 error (cm) and wrong-link share (%), and how many
/// were not located, for the base sensor alone and with torques; printed as a table.
fn table(arm: &str, outcomes: &[Outcome], dof: usize) -> Vec<(usize, f64, [f64; 6])> {
    println!("\n{arm}: localisation error (cm) median / p95, wrong link %, not located");
    println!(
        "| link | force | base alone: median | p95 | wrong link | none | with torques: median | p95 | wrong link | none |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for link in 0..dof {
        for &force in &FORCES {
            let these: Vec<&Outcome> =
                outcomes.iter().filter(|o| o.link == link && o.force == force).collect();
            let stats = |pick: &dyn Fn(&Outcome) -> Option<(f64, bool)>| {
                let mut err: Vec<f64> =
                    these.iter().filter_map(|o| pick(o)).map(|(e, _)| e * 100.0).collect();
                let wrong = these.iter().filter_map(|o| pick(o)).filter(|(_, ok)| !ok).count();
                let none = these.iter().filter(|o| pick(o).is_none()).count();
                let located = err.len().max(1) as f64;
                (
                    percentile(&mut err.clone(), 0.5),
                    percentile(&mut err, 0.95),
                    100.0 * wrong as f64 / located,
                    none,
                )
            };
            let b = stats(&|o| o.base);
            let t = stats(&|o| o.torques);
            println!(
                "| {} | {force:.0} N | {:.2} | {:.2} | {:.0} | {} | {:.2} | {:.2} | {:.0} | {} |",
                link + 1,
                b.0,
                b.1,
                b.2,
                b.3,
                t.0,
                t.1,
                t.2,
                t.3
            );
            rows.push((link, force, [b.0, b.1, b.2, t.0, t.1, t.2]));
        }
    }
    rows
}

fn overall(
    outcomes: &[Outcome],
    min_force: f64,
    pick: impl Fn(&Outcome) -> Option<(f64, bool)>,
) -> (f64, f64) {
    let these: Vec<(f64, bool)> = outcomes.iter().filter(|o| o.force >= min_force).filter_map(pick).collect();
    let mut err: Vec<f64> = these.iter().map(|(e, _)| *e).collect();
    let right = these.iter().filter(|(_, ok)| *ok).count() as f64 / these.len().max(1) as f64;
    (percentile(&mut err, 0.5), right)
}

#[test]
fn pushes_on_the_lab_arm_are_located() {
    let outcomes = survey(models::lab_2dof(), models::lab_2dof_geometry(), SensorModel::LAB, 20_261_221);
    table("lab arm", &outcomes, 2);
    let (median, right) = overall(&outcomes, 5.0, |o| o.base);
    let (_, right_t) = overall(&outcomes, 0.0, |o| o.torques);
    println!(
        "lab arm, >= 5 N, base alone: median {:.2} cm, right link {:.1} %; all forces with torques: right link {:.1} %",
        median * 100.0,
        right * 100.0,
        right_t * 100.0
    );
    // The goals: under 2 cm median at 5 N and more with the base sensor alone, the right
    // link at least 95 % of the time with the joint torques.
    assert!(median < 0.02, "median {median} m");
    assert!(right_t >= 0.95, "right link {right_t}");
}

#[test]
fn pushes_on_the_7_joint_arm_are_located() {
    // The 7-joint arm's weight needs a larger sensor at its base: four times the lab JR3's
    // full scale, and four times its noise (a sensor's noise scales with its range).
    let big = SensorModel {
        noise_std: SensorModel::LAB.noise_std.map(|s| 4.0 * s),
        full_scale: SensorModel::LAB.full_scale.map(|s| 4.0 * s),
        ..SensorModel::LAB
    };
    let outcomes = survey(models::kraken_7dof(), models::kraken_7dof_geometry(), big, 20_261_222);
    table("7-joint arm", &outcomes, 7);
    let (median, right) = overall(&outcomes, 5.0, |o| o.base);
    let (_, right_t) = overall(&outcomes, 0.0, |o| o.torques);
    println!(
        "7-joint arm, >= 5 N, base alone: median {:.2} cm, right link {:.1} %; all forces with torques: right link {:.1} %",
        median * 100.0,
        right * 100.0,
        right_t * 100.0
    );
}

/// The cycle itself locates: with the lab arm's surface set, a 5 N push on the bar shows
/// in every cycle's sample as a contact on link 2 within a millimetre of the point, and
/// none before the push.
#[test]
fn the_cycle_publishes_where_the_arm_is_touched() {
    let chain = models::lab_2dof();
    let mut sim_cfg = SimConfig::new(chain.clone());
    sim_cfg.initial_q = [0.3, 1.2];
    let point_link = Vec3::new(-0.12, 0.0, 0.064);
    let q0 = JointVector::<2>::from(sim_cfg.initial_q);
    let pose = chain.link_poses(&q0)[1];
    let force = pose.rotation * Vec3::new(0.0, 0.0, -5.0);
    sim_cfg.world.forces[0] = Some(ScriptedForce {
        link: 1,
        point_link,
        force_base: force,
        start_s: 1.0,
        hold_s: 60.0,
        ramp_s: 0.05,
    });
    let sim = RefCell::new(SimArm::new(sim_cfg));
    let mut ctrl = Controller::new(chain.clone(), ControllerConfig::lab()).unwrap();
    ctrl.set_surface(models::lab_2dof_geometry(), LocatorConfig::DEFAULT).unwrap();
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    sensor.set_filter(FilterStage::F1).unwrap();
    let (mut errors, mut residuals) = (Vec::new(), Vec::new());
    for k in 0..1000 {
        let s = ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
        sim.borrow_mut().advance(DT);
        let t = f64::from(k) * DT;
        if (0.4..0.95).contains(&t) {
            assert!(!s.contact.is_located(), "located before the push at {t} s: {:?}", s.contact);
        }
        if t > 1.5 {
            assert!(s.contact.is_located() && s.contact.link == 1, "{t} s: {:?}", s.contact);
            let truth = chain.link_poses(sim.borrow().q())[1].transform_point(&point_link.into()).coords;
            errors.push((s.contact.point - truth).norm());
            assert!((s.contact.force - force).norm() < 0.2, "{:?}", s.contact.force);
            // Located with the external joint torques too: they agree with the point.
            residuals.push(s.contact.torque_residual_nm);
        }
    }
    let worst = errors.iter().copied().fold(0.0, f64::max);
    let worst_residual = residuals.iter().copied().fold(0.0, f64::max);
    println!(
        "cycle's contact during the push: worst error {:.2} mm over {} cycles, torque residual at most {worst_residual:.3} N·m",
        worst * 1e3,
        errors.len()
    );
    assert!(worst < 1e-3, "worst {worst} m");
    // Friction (0.8 N·m at each joint) is what the joint torques cannot see past.
    assert!(residuals.iter().all(|r| r.is_finite()) && worst_residual < 1.0, "{worst_residual}");
}

/// The collision reflex names where the arm was hit: a 60 N push on the lab arm's bar
/// trips it with link 2 (index 1) in the fault record.
#[test]
fn the_collision_reflex_names_the_link_hit() {
    let chain = models::lab_2dof();
    let mut sim_cfg = SimConfig::new(chain.clone());
    sim_cfg.initial_q = [0.3, 1.2];
    let q0 = JointVector::<2>::from(sim_cfg.initial_q);
    let force = chain.link_poses(&q0)[1].rotation * Vec3::new(0.0, 0.0, -60.0);
    let point_link = Vec3::new(-0.05, 0.0, 0.064);
    sim_cfg.world.forces[0] = Some(ScriptedForce {
        link: 1,
        point_link,
        force_base: force,
        start_s: 1.0,
        hold_s: 1.0,
        ramp_s: 0.05,
    });
    let sim = RefCell::new(SimArm::new(sim_cfg));
    let mut ctrl = Controller::new(chain, ControllerConfig::lab()).unwrap();
    ctrl.set_surface(models::lab_2dof_geometry(), LocatorConfig::DEFAULT).unwrap();
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    sensor.set_filter(FilterStage::F1).unwrap();
    for _ in 0..750 {
        ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
        sim.borrow_mut().advance(DT);
    }
    let first = ctrl.supervisor().first().expect("the reflex tripped");
    assert_eq!(first.fault, kraken_control::Fault::Collision, "{first:?}");
    assert_eq!(first.index, Some(1), "{first:?}");
}

/// A 5 N push at the lab arm's "elbow" (link 2, a third of the bar from joint 2) held for
/// 3 s, on face `face` of the bar: `y` turns joint 2, `z` mostly joint 1. Returns the
/// point's displacement (m, base frame, averaged over the last second), the force, and the
/// controller at the end.
fn elbow_push(
    mode: Mode,
    interaction: InteractionPoint,
    face: char,
    friction: bool,
) -> (Vec3, Vec3, Controller<2>) {
    elbow_push_with(mode, interaction, face, friction, |_, _, _| {})
}

/// [`elbow_push`], calling `each(cycle, controller, sample)` after every cycle.
fn elbow_push_with(
    mode: Mode,
    interaction: InteractionPoint,
    face: char,
    friction: bool,
    mut each: impl FnMut(usize, &mut Controller<2>, &kraken_control::CycleSample<2>),
) -> (Vec3, Vec3, Controller<2>) {
    let mut chain = models::lab_2dof();
    if !friction {
        for j in 0..2 {
            chain.set_friction(j, Friction::default()).unwrap();
        }
    }
    let mut sim_cfg = SimConfig::new(chain.clone());
    sim_cfg.initial_q = [0.3, 1.2];
    let q0 = JointVector::<2>::from(sim_cfg.initial_q);
    // The bar is a 300 x 30 x 30 mm box centred at (-0.15, 0, 0.049) in frame 2 (at the
    // tip, x2 along the bar, z2 along joint 2's axis); joint 2 sits at x2 = -0.3.
    let (point_link, inward) = match face {
        'y' => (Vec3::new(-0.2, 0.015, 0.049), -Vec3::y()),
        _ => (Vec3::new(-0.2, 0.0, 0.064), -Vec3::z()),
    };
    let force = chain.link_poses(&q0)[1].rotation * inward * ELBOW_PUSH_N;
    sim_cfg.world.forces[0] = Some(ScriptedForce {
        link: 1,
        point_link,
        force_base: force,
        start_s: 1.0,
        hold_s: 60.0,
        ramp_s: 0.2,
    });
    let sim = RefCell::new(SimArm::new(sim_cfg));
    let mut cfg = ControllerConfig::<2>::lab();
    cfg.cartesian = AxisParams { inertia: 2.0, stiffness: ELBOW_K, damping_ratio: 1.0 };
    cfg.impedance = ImpedanceParams::uniform(ELBOW_K, 30.0, 20.0, 2.0, 1.0);
    cfg.interaction = interaction;
    let mut ctrl = Controller::new(chain.clone(), cfg).unwrap();
    ctrl.set_surface(models::lab_2dof_geometry(), LocatorConfig::DEFAULT).unwrap();
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    sensor.set_filter(FilterStage::F1).unwrap();
    let point = |sim: &SimArm<2>| chain.link_poses(sim.q())[1].transform_point(&point_link.into()).coords;
    let (mut p0, mut sum, mut n) = (Vec3::zeros(), Vec3::zeros(), 0);
    for k in 1..=2500_usize {
        let t = k as f64 * DT;
        if k == 250 {
            assert_eq!(ctrl.phase(), Phase::Ready, "{:?}", ctrl.supervisor().first());
            ctrl.command(Command::Start { mode, trajectory: None }).unwrap();
        }
        let sample = ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
        each(k, &mut ctrl, &sample);
        sim.borrow_mut().advance(DT);
        if k == 475 {
            p0 = point(&sim.borrow());
        }
        if t > 4.0 {
            sum += point(&sim.borrow()) - p0;
            n += 1;
        }
    }
    assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
    (sum / f64::from(n), force, ctrl)
}

const ELBOW_PUSH_N: f64 = 5.0;
const ELBOW_K: f64 = 250.0;

/// What a spring `K` at the point gives for force `f`: the force's share the point can move
/// along (its projection on the range of the point's Jacobian at the start; a 2-joint arm
/// moves a point in a plane) over `K`. The point moves on an arc (a fifth of a radian
/// here), so the tests compare the displacement along this vector.
fn spring_at_point(f: &Vec3, point_link: &Vec3) -> Vec3 {
    let chain = models::lab_2dof();
    let jv = chain
        .point_jacobian(&JointVector::from([0.3, 1.2]), 1, point_link)
        .unwrap()
        .fixed_rows::<3>(0)
        .clone_owned();
    let p = jv * (jv.transpose() * jv).try_inverse().unwrap() * jv.transpose();
    p * f / ELBOW_K
}

/// Contact-point admittance: a push on the elbow makes the elbow yield, by `F / K` along the
/// force (within 10 %) for the push across the bar that turns joint 2; for the push along
/// joint 2's axis, which joint 1 yields to only in part, by the share it can move along.
/// The law anchors at the located point. At the tool the same push moves the elbow by far
/// less (the tool force that explains the wrench is smaller than the push). Impedance at
/// the contact gives the same stiffness where friction does not hold the joints (impedance
/// has no position loop to overcome it: 0.8 N·m at joint 2 is 8 N at the elbow).
#[test]
fn a_push_on_the_elbow_makes_the_elbow_yield() {
    let points = [('y', Vec3::new(-0.2, 0.015, 0.049)), ('z', Vec3::new(-0.2, 0.0, 0.064))];
    for (face, point_link) in points {
        let (d, f, ctrl) = elbow_push(Mode::CartesianAdmittance, InteractionPoint::Contact, face, true);
        let expect = spring_at_point(&f, &point_link);
        let along = d.dot(&f) / f.norm();
        println!(
            "admittance at the contact, face {face}: {:.2} mm along F (F/K {:.2} mm), {:.2} mm along the spring's {:.2} mm",
            along * 1e3,
            f.norm() / ELBOW_K * 1e3,
            d.dot(&expect.normalize()) * 1e3,
            expect.norm() * 1e3
        );
        assert!((d.dot(&expect) / expect.norm_squared() - 1.0).abs() < 0.1, "face {face}: {d} vs {expect}");
        if face == 'y' {
            assert!((along * ELBOW_K / f.norm() - 1.0).abs() < 0.1, "along F {along} m");
        }
        let anchor = ctrl.anchor();
        assert_eq!(anchor.link, 1, "{anchor:?}");
        assert!((anchor.point - point_link).norm() < 0.01, "{anchor:?}");
        let (d_tool, _, _) = elbow_push(Mode::CartesianAdmittance, InteractionPoint::Tool, face, true);
        let along_tool = d_tool.dot(&f) / f.norm();
        println!("admittance at the tool, face {face}: {:.2} mm along F", along_tool * 1e3);
        assert!(along_tool < 0.5 * expect.norm(), "face {face}: the tool law moved the elbow {along_tool} m");
    }
    let (face, point_link) = points[0];
    let (d, f, _) = elbow_push(Mode::Impedance, InteractionPoint::Contact, face, false);
    let expect = spring_at_point(&f, &point_link);
    println!(
        "impedance at the contact, no friction: {:.2} mm along the spring's {:.2} mm",
        d.dot(&expect.normalize()) * 1e3,
        expect.norm() * 1e3
    );
    assert!((d.dot(&expect) / expect.norm_squared() - 1.0).abs() < 0.1, "impedance: {d} vs {expect}");
}

/// The operator switches to the contact in the middle of the push (the tool law has yielded
/// for a second): the command does not jump at the switch (the admittance's offset becomes
/// the elbow's own), and the elbow then settles at `F / K` as if the law had been there
/// from the start.
#[test]
fn switching_to_the_contact_mid_push_does_not_jump() {
    let mut steps = Vec::new();
    let mut last = None::<[f64; 2]>;
    let (d, f, ctrl) =
        elbow_push_with(Mode::CartesianAdmittance, InteractionPoint::Tool, 'y', true, |k, ctrl, s| {
            if k == 1000 {
                ctrl.command(Command::SetInteraction(InteractionPoint::Contact)).unwrap();
            }
            if let Some(prev) = last {
                steps.push((k, (s.q_cmd[0] - prev[0]).abs().max((s.q_cmd[1] - prev[1]).abs())));
            }
            last = Some(s.q_cmd);
        });
    let step = |k: usize| steps.iter().find(|s| s.0 == k).map_or(f64::NAN, |s| s.1);
    let accel = step(1003) - step(1002);
    println!(
        "command step per cycle: {:.1e} rad before the switch, then {:.1e}, {:.1e}, {:.1e}: growing by {accel:.1e} a cycle",
        step(1000),
        step(1001),
        step(1002),
        step(1003)
    );
    // No jump: the command leaves the tool's rest at the admittance's own acceleration (the
    // located 5 N less the spring on a 2 kg virtual mass), its steps growing by the same
    // amount each cycle from a microradian; a jump would be one step of millimetres.
    assert!(step(1000) < 1e-5, "{}", step(1000));
    assert!(step(1001) < 2.0 * accel && accel < 1e-4, "{} {accel}", step(1001));
    assert_eq!(ctrl.interaction(), InteractionPoint::Contact);
    let expect = spring_at_point(&f, &Vec3::new(-0.2, 0.015, 0.049));
    assert!((d.dot(&expect) / expect.norm_squared() - 1.0).abs() < 0.1, "{d} vs {expect}");
}
