//! The 7-joint arm's Cartesian laws on its pose: closed around the simulated arm (the JR3's
//! noise through its filter, friction, drives sized to the joints), a push at the tool
//! moves it by `F / K` with its orientation held, a pure moment turns it by `M / K_r` with
//! its position held, in admittance and in impedance.

use core::cell::RefCell;
use kraken_control::admittance::AxisParams;
use kraken_control::contact::LocatorConfig;
use kraken_control::cycle::ImpedanceParams;
use kraken_control::{CartesianAxes, Command, Controller, ControllerConfig, Mode, Phase};
use kraken_dynamics::{JointVector, Pose, Vec3, models};
use kraken_hal::drive::DriveModel;
use kraken_hal::sim::world::ScriptedForce;
use kraken_hal::sim::{SensorModel, SimArm, SimConfig};
use kraken_hal::{FilterStage, ForceTorqueSensor};

const DT: f64 = 0.002;
/// A pose away from the singularities and the limits.
const Q0: [f64; 7] = [0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2];
const K: f64 = 500.0;
const K_ROT: f64 = 20.0;
/// When the load comes (s): a second after the mode starts, which its admittance's own
/// start (its state from the first second's sensor noise, 1 mrad) has left.
const PUSH_S: f64 = 1.5;

/// What one run measured: the tool's displacement (m) and rotation vector (rad) from just
/// before the load, averaged over the last second, and the load's force and moment about
/// the tool (base frame).
struct Held {
    moved: Vec3,
    turned: Vec3,
    force: Vec3,
    moment: Vec3,
}

/// The simulated 7-joint arm at `q0` and its controller's settings: a sensor with four
/// times the lab JR3's range and noise (the arm's weight needs it; as the contact survey),
/// drives sized to each joint's torque, the tool's admittance and impedance at `K`, `K_ROT`.
fn rig(q0: [f64; 7]) -> (SimConfig<7>, ControllerConfig<7>) {
    let chain = models::kraken_7dof();
    let mut sim_cfg = SimConfig::new(chain.clone());
    sim_cfg.sensor = SensorModel {
        noise_std: SensorModel::LAB.noise_std.map(|s| 4.0 * s),
        full_scale: SensorModel::LAB.full_scale.map(|s| 4.0 * s),
        ..SensorModel::LAB
    };
    sim_cfg.initial_q = q0;
    let drives: [DriveModel; 7] =
        core::array::from_fn(|j| DriveModel::SC610_FHA8C.sized_for(chain.joints()[j].limits.effort));
    for (m, d) in sim_cfg.motors.iter_mut().zip(&drives) {
        m.drive = *d;
    }
    let mut cfg = ControllerConfig::<7>::lab();
    cfg.drives = drives;
    cfg.sensor_full_scale = sim_cfg.sensor.full_scale;
    cfg.cartesian = AxisParams { inertia: 5.0, stiffness: K, damping_ratio: 1.0 };
    cfg.rotational = AxisParams { inertia: 0.2, stiffness: K_ROT, damping_ratio: 1.0 };
    cfg.impedance = ImpedanceParams::uniform(K, 80.0, K_ROT, 2.0, 1.0);
    (sim_cfg, cfg)
}

/// `forces` (link-7 points, base-frame forces) from [`PUSH_S`] on, under `mode`; the
/// displacement from just before, averaged over the run's last second (from 5 s).
fn run(mode: Mode, friction: bool, forces: &[(Vec3, Vec3)]) -> Held {
    run_on(mode, friction, 6, forces, ControllerConfig::<7>::lab().null_space.stiffness, 0.0).0
}

/// [`run`] with the forces on `link`, the null space's stiffness `k_null` and the share
/// `feedforward` of the load fed forward; also the elbow's (frame 4's origin) displacement
/// and the controller.
fn run_on(
    mode: Mode,
    friction: bool,
    link: usize,
    forces: &[(Vec3, Vec3)],
    k_null: f64,
    feedforward: f64,
) -> (Held, Vec3, Controller<7>) {
    let chain = models::kraken_7dof();
    let (mut sim_cfg, mut cfg) = rig(Q0);
    sim_cfg.friction = friction;
    let tool_in_link = *chain.tool();
    for (slot, (point, force)) in forces.iter().enumerate() {
        sim_cfg.world.forces[slot] = Some(ScriptedForce {
            link,
            point_link: *point,
            force_base: *force,
            start_s: PUSH_S,
            hold_s: 60.0,
            ramp_s: 0.2,
        });
    }
    cfg.collision_force_n = 1e6;
    cfg.null_space.stiffness = k_null;
    cfg.force_feedforward = feedforward;
    let sim = RefCell::new(SimArm::new(sim_cfg));
    let mut ctrl = Controller::new(chain.clone(), cfg).unwrap();
    ctrl.set_surface(models::kraken_7dof_geometry(), LocatorConfig::DEFAULT).unwrap();
    assert_eq!(ctrl.cartesian_axes(), CartesianAxes::Pose, "auto is the pose at 7 joints");
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    sensor.set_filter(FilterStage::F1).unwrap();
    let tool = |sim: &SimArm<7>| chain.tool_pose(sim.q());
    let elbow = |sim: &SimArm<7>| chain.link_poses(sim.q())[3].translation.vector;
    let mut start = Pose::identity();
    let mut elbow_start = Vec3::zeros();
    let (mut moved, mut turned, mut elbow_moved, mut n) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), 0);
    for k in 1..=3000_usize {
        if k == 250 {
            assert_eq!(ctrl.phase(), Phase::Ready, "{:?}", ctrl.supervisor().first());
            ctrl.command(Command::Start { mode, trajectory: None }).unwrap();
        }
        ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
        sim.borrow_mut().advance(DT);
        if k == (PUSH_S / DT) as usize - 5 {
            start = tool(&sim.borrow());
            elbow_start = elbow(&sim.borrow());
        }
        if k > 2500 {
            let now = tool(&sim.borrow());
            moved += now.translation.vector - start.translation.vector;
            turned += (now.rotation * start.rotation.inverse()).scaled_axis();
            elbow_moved += elbow(&sim.borrow()) - elbow_start;
            n += 1;
        }
    }
    assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
    // The load at the start pose, about the tool point.
    let poses = chain.link_poses(&JointVector::from(Q0));
    let tool_at = (poses[6] * tool_in_link).translation.vector;
    let (mut force, mut moment) = (Vec3::zeros(), Vec3::zeros());
    for (point, f) in forces {
        let p = poses[link].transform_point(&(*point).into()).coords;
        force += f;
        moment += (p - tool_at).cross(f);
    }
    let held = Held { moved: moved / n as f64, turned: turned / n as f64, force, moment };
    (held, elbow_moved / n as f64, ctrl)
}

/// The tool point and two points `d` either side of it along the tool's x axis (link-7
/// coordinates).
fn tool_points(d: f64) -> (Vec3, Vec3, Vec3) {
    let tool = *models::kraken_7dof().tool();
    let centre = tool.translation.vector;
    let side = tool.rotation * Vec3::x() * d;
    (centre, centre + side, centre - side)
}

fn check(label: &str, h: &Held) {
    let expect_x = h.force / K;
    let expect_r = h.moment / K_ROT;
    println!(
        "{label}: moved {:.2} mm (F/K {:.2} mm), turned {:.2} mrad (M/K_r {:.2} mrad); off: {:.2} mm, {:.3} mrad",
        h.moved.norm() * 1e3,
        expect_x.norm() * 1e3,
        h.turned.norm() * 1e3,
        expect_r.norm() * 1e3,
        (h.moved - expect_x).norm() * 1e3,
        (h.turned - expect_r).norm() * 1e3,
    );
}

/// The position loop's own compliance at the tool, `J Kp⁻¹ Jᵀ` at the start pose, on the
/// wrench `[F; M]` about the tool: the displacement and rotation by which the loop bends
/// under the load the admittance yields to (the lab's gains hold the 7-joint arm's larger
/// lever arms less stiffly).
fn loop_compliance(force: &Vec3, moment: &Vec3) -> (Vec3, Vec3) {
    let chain = models::kraken_7dof();
    let j = chain.tool_jacobian(&JointVector::from(Q0));
    let kp = ControllerConfig::<7>::lab().kp;
    let tau = j.transpose() * nalgebra::Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z);
    let dq = JointVector::<7>::from_fn(|i, _| tau[i] / kp[i]);
    let d = j * dq;
    (Vec3::new(d[0], d[1], d[2]), Vec3::new(d[3], d[4], d[5]))
}

/// A 10 N push at the tool. Impedance (no position loop; friction off, which it cannot
/// overcome): 2 cm along the force within 5 %, the orientation held within 1 mrad.
/// Admittance, the thesis' law: the admittance's `F / K` in series with the position loop's
/// own compliance (a second formulation of what the tool must do), within 5 % and 1 mrad.
/// Admittance with the load fed forward to the motors: `F / K` alone within 5 %, the
/// orientation held within 1 mrad.
#[test]
fn a_push_at_the_tool_moves_it_by_f_over_k_and_keeps_its_orientation() {
    let (centre, _, _) = tool_points(0.0);
    let push = [(centre, Vec3::new(0.0, 10.0, 0.0))];
    let h = run(Mode::Impedance, false, &push);
    check("impedance", &h);
    let expect = h.force / K;
    assert!((h.moved - expect).norm() < 0.05 * expect.norm(), "impedance: {} vs {expect}", h.moved);
    assert!(h.turned.norm() < 1e-3, "impedance: turned {}", h.turned);

    let h = run(Mode::CartesianAdmittance, true, &push);
    check("admittance", &h);
    let (bend, turn) = loop_compliance(&h.force, &h.moment);
    let expect = h.force / K + bend;
    println!(
        "admittance: the loop bends {:.2} mm and {:.2} mrad; expected {:.2} mm, off {:.2} mm and {:.2} mrad",
        bend.norm() * 1e3,
        turn.norm() * 1e3,
        expect.norm() * 1e3,
        (h.moved - expect).norm() * 1e3,
        (h.turned - turn).norm() * 1e3
    );
    assert!((h.moved - expect).norm() < 0.05 * expect.norm(), "admittance: {} vs {expect}", h.moved);
    assert!((h.turned - turn).norm() < 1e-3, "admittance: turned {} vs the loop's {turn}", h.turned);

    let h = run_on(Mode::CartesianAdmittance, true, 6, &push, 20.0, 1.0).0;
    check("admittance, load fed forward", &h);
    let expect = h.force / K;
    assert!((h.moved - expect).norm() < 0.05 * expect.norm(), "fed forward: {} vs {expect}", h.moved);
    assert!(h.turned.norm() < 1e-3, "fed forward: turned {}", h.turned);
}

/// A pure moment at the tool (two opposite 5 N forces 5 cm either side of it, along the
/// tool's x axis): a rotation of `M / K_r` within 5 %, the position held.
#[test]
fn a_moment_at_the_tool_turns_it_by_m_over_k_rot() {
    let (_, a, b) = tool_points(0.05);
    let f = Vec3::new(0.0, 0.0, 5.0);
    for (mode, friction) in [(Mode::CartesianAdmittance, true), (Mode::Impedance, false)] {
        let h = run(mode, friction, &[(a, f), (b, -f)]);
        check(mode.name(), &h);
        let expect = h.moment / K_ROT;
        assert!(h.force.norm() < 1e-12);
        assert!(
            (h.turned - expect).norm() < 0.05 * expect.norm(),
            "{}: {} vs {expect}",
            mode.name(),
            h.turned
        );
        assert!(h.moved.norm() < 2e-3, "{}: moved {}", mode.name(), h.moved);
    }
}

/// The 5 N push on the upper arm of the elbow tests and its linear model at [`Q0`].
struct ElbowPush {
    /// Where (link 2's frame) and the force (base frame).
    point_link: Vec3,
    force: Vec3,
    /// Across the plane of shoulder, elbow and wrist (the push is along minus it).
    across: Vec3,
    /// The tool's Jacobian, its null-space projector (damped as the cycle's), the push's
    /// joint torques `J_cᵀ F` and the elbow's (frame 4's origin) linear Jacobian.
    j: nalgebra::SMatrix<f64, 6, 7>,
    null: nalgebra::SMatrix<f64, 7, 7>,
    tau: JointVector<7>,
    j_elbow: nalgebra::SMatrix<f64, 3, 7>,
}

/// On the upper arm's tube (radius 45 mm), 8 cm before the elbow, pushed across.
fn elbow_push() -> ElbowPush {
    let chain = models::kraken_7dof();
    let q0 = JointVector::from(Q0);
    let poses = chain.link_poses(&q0);
    let (shoulder, elbow, wrist) =
        (poses[1].translation.vector, poses[3].translation.vector, poses[5].translation.vector);
    let across = (elbow - shoulder).cross(&(wrist - shoulder)).normalize();
    let point = elbow + (shoulder - elbow).normalize() * 0.08 + across * 0.045;
    let point_link = poses[2].inverse_transform_point(&point.into()).coords;
    let force = -across * 5.0;
    let j = chain.tool_jacobian(&q0);
    let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * kraken_control::cartesian::DLS_DAMPING;
    let null = nalgebra::SMatrix::<f64, 7, 7>::identity() - j.transpose() * jjt.cholesky().unwrap().solve(&j);
    let tau = chain.point_jacobian(&q0, 2, &point_link).unwrap().fixed_rows::<3>(0).transpose() * force;
    let j_elbow = chain.point_jacobian(&q0, 3, &Vec3::zeros()).unwrap().fixed_rows::<3>(0).clone_owned();
    ElbowPush { point_link, force, across, j, null, tau, j_elbow }
}

/// A 5 N push on the upper arm next to the elbow, across the plane of shoulder, elbow and
/// wrist: located before the last link, so the tool holds (it moves less than 2 mm: the
/// position loop's own bending) while the elbow swings aside in the null space, as the
/// linear model says (`N Jcᵀ F / K_null` through the elbow's Jacobian, within 25 %), by half
/// as much for a null space twice as stiff. With the push fed forward to the motors the
/// tool holds within 0.5 mm.
#[test]
fn a_push_at_the_elbow_moves_the_elbow_in_the_null_space_and_the_tool_holds() {
    let ElbowPush { point_link, force, across, null, tau, j_elbow, .. } = elbow_push();
    let mut swings = Vec::new();
    for (k_null, feedforward) in [(5.0, 0.0), (10.0, 0.0), (5.0, 1.0)] {
        let (h, elbow_moved, ctrl) =
            run_on(Mode::CartesianAdmittance, true, 2, &[(point_link, force)], k_null, feedforward);
        let swing = elbow_moved.dot(&-across);
        let predicted = (j_elbow * (null * tau) / k_null).dot(&-across);
        println!(
            "null space {k_null} N·m/rad, {feedforward} of the load fed forward: the elbow swings {:.1} mm along the push (linear model {:.1} mm), the tool moves {:.2} mm and turns {:.2} mrad",
            swing * 1e3,
            predicted * 1e3,
            h.moved.norm() * 1e3,
            h.turned.norm() * 1e3
        );
        assert!(h.moved.norm() < 2e-3, "{k_null}: the tool moved {}", h.moved);
        assert!(
            (swing / predicted - 1.0).abs() < 0.25,
            "{k_null}: the elbow swung {swing} m, model {predicted}"
        );
        assert!(ctrl.supervisor().latched().is_empty());
        if feedforward > 0.0 {
            // The position loop no longer bends under the push: the tool holds better. (Its
            // turn, 1.2 to 1.4 mrad with or without, is the tool's rotational admittance
            // coming back from where the sensor's noise had it before the push, 0.02 N·m
            // about the tool at a metre from the base sensor: once the push is located
            // the tool's admittance gets no wrench at all.)
            assert!(h.moved.norm() < 0.5e-3, "fed forward: the tool moved {}", h.moved);
        }
        swings.push(swing);
    }
    let ratio = swings[0] / swings[1];
    assert!((ratio - 2.0).abs() < 0.3, "twice the stiffness, {ratio} times less swing");
}

/// Under Cartesian admittance on the tool's pose, the sensor's noise driving the
/// admittance: `joint` moved from 0.4 to -0.4 rad and back (2 s each way, half its speed
/// limit at the peak). No fault; the fastest joint's share of its speed limit, the largest
/// command step (rad) and the smallest manipulability seen.
fn move_through(joint: usize) -> (f64, f64, f64) {
    let chain = models::kraken_7dof();
    let mut q0 = Q0;
    q0[joint] = 0.4;
    let (sim_cfg, cfg) = rig(q0);
    let sim = RefCell::new(SimArm::new(sim_cfg));
    let mut ctrl = Controller::new(chain.clone(), cfg).unwrap();
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    sensor.set_filter(FilterStage::F1).unwrap();
    let mut through = q0;
    through[joint] = -0.4;
    let (mut fastest, mut biggest_step, mut crossed, mut least) = (0.0_f64, 0.0_f64, false, f64::INFINITY);
    let mut last_cmd = None::<[f64; 7]>;
    for k in 1..=6000_usize {
        if k == 250 {
            ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
        }
        if k == 300 || k == 2300 {
            let to = if k == 300 { through } else { q0 };
            let duration_s = ctrl.move_duration(&to).1.max(2.0);
            let moved = ctrl.command(Command::MoveTo { q: to, duration_s });
            assert!(moved.is_ok(), "{moved:?} {:?}", ctrl.supervisor().first());
        }
        let s = ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
        sim.borrow_mut().advance(DT);
        if k > 250 {
            for j in 0..7 {
                fastest = fastest.max(s.qd[j].abs() / chain.joints()[j].limits.velocity);
            }
            if let Some(prev) = last_cmd {
                biggest_step =
                    biggest_step.max((0..7).map(|j| (s.q_cmd[j] - prev[j]).abs()).fold(0.0, f64::max));
            }
            last_cmd = Some(s.q_cmd);
            crossed |= s.q[joint].abs() < 0.01;
            least = least.min(s.manipulability);
        }
    }
    assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
    assert!(crossed, "joint {} passed zero", joint + 1);
    (fastest, biggest_step, least)
}

/// Through the stretched-elbow singularity (joint 4 at zero: the tool's Jacobian loses a
/// direction, its manipulability 0): no fault, every joint within its speed limit, and no
/// jump in the command. (With the least-squares step's damping fixed at its usual 1e-4,
/// the noise in the lost direction threw joint 4 past its speed limit at the singularity;
/// the damping now grows with the manipulability's fall, and the trajectory's own joint
/// motion is fed forward.) Through the wrist's (joint 6 at zero, joints 5 and 7 aligned):
/// the same, where this arm's seventh joint keeps the tool's pose controllable (its
/// manipulability stays well above the damping's threshold).
#[test]
fn the_arm_moves_through_the_elbow_and_wrist_singularities() {
    for (joint, label) in [(3, "elbow"), (5, "wrist")] {
        let (fastest, biggest_step, least) = move_through(joint);
        println!(
            "through the {label} singularity: fastest joint at {:.0} % of its limit, largest command step {:.2} mrad, manipulability down to {least:.4}",
            fastest * 100.0,
            biggest_step * 1e3
        );
        // The move asks for 50 % of the joint's speed limit at its peak (0.8 rad in 2 s); the
        // law adds a little (58 % at the elbow; 87 % with the motors on the links, before
        // the arm's model put them in the box under the ROV).
        assert!(fastest < 0.75, "{label}: a joint reached {fastest} of its speed limit");
        assert!(biggest_step < 5e-3, "{label}: a command step of {biggest_step} rad");
        if joint == 3 {
            assert!(least < 1e-3, "the elbow's singularity: manipulability {least}");
        }
    }
}

/// Joint-limit avoidance in the null space: held with joint 3 (the upper arm's roll, which
/// the tool's pose leaves to the null space with the others) 0.12 rad from its soft limit,
/// inside the avoidance zone (0.2 rad), the null space turns it out to the zone's edge
/// while the tool holds; with the zone off it stays where it was.
#[test]
fn the_null_space_moves_a_joint_out_of_its_limit_zone_and_the_tool_holds() {
    let chain = models::kraken_7dof();
    let mut q0 = Q0;
    let upper = chain.joints()[2].limits.upper - ControllerConfig::<7>::lab().soft_limit_margin_rad;
    q0[2] = upper - 0.12;
    for zone in [0.2, 0.0] {
        let (sim_cfg, mut cfg) = rig(q0);
        cfg.null_limit_zone_rad = zone;
        let sim = RefCell::new(SimArm::new(sim_cfg));
        let mut ctrl = Controller::new(chain.clone(), cfg).unwrap();
        let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
        sensor.set_filter(FilterStage::F1).unwrap();
        let mut start = None;
        let mut limited = 0;
        for k in 1..=1500_usize {
            if k == 250 {
                ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
                start = Some((chain.tool_pose(sim.borrow().q()), sim.borrow().q()[2]));
            }
            let s = ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
            limited |= s.soft_limited;
            sim.borrow_mut().advance(DT);
        }
        let (tool0, q3) = start.unwrap();
        let now = chain.tool_pose(sim.borrow().q());
        let moved = (now.translation.vector - tool0.translation.vector).norm();
        let turned = (now.rotation * tool0.rotation.inverse()).angle();
        let q3_now = sim.borrow().q()[2];
        println!(
            "zone {zone} rad: joint 3 from {:.3} to {:.3} rad (soft limit {upper:.3}), the tool moved {:.2} mm and turned {:.2} mrad",
            q3,
            q3_now,
            moved * 1e3,
            turned * 1e3
        );
        assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
        assert_eq!(limited, 0, "no soft-limit clamp");
        assert!(moved < 2e-3 && turned < 2e-3, "the tool moved {moved} m, turned {turned} rad");
        if zone > 0.0 {
            assert!(
                (q3_now - (upper - zone)).abs() < 0.01,
                "joint 3 at {q3_now}, the zone's edge {}",
                upper - zone
            );
        } else {
            assert!((q3_now - q3).abs() < 0.01, "joint 3 moved from {q3} to {q3_now}");
        }
    }
}

/// Impedance's null space: the same 5 N push on the upper arm by the elbow (friction off,
/// which impedance cannot overcome). At rest the arm's joint stiffness is the tool's spring
/// through its Jacobian plus the null space's, `Jᵀ K J + N K_null` (kinematic projector N),
/// and the displacement `(Jᵀ K J + N K_null)⁻¹ J_cᵀ F`: the elbow swings as that linear
/// model says (within 25 %), and the tool moves as the same model says (its spring takes
/// the share of the push the null space does not: 5.8 mm), within 1 mm of it. With the
/// load fed forward, the task's share of the push is cancelled: the tool holds within 2 mm,
/// the elbow swings as `(Jᵀ K J + N K_null)⁻¹ N J_cᵀ F` says, half as much at twice the
/// null stiffness.
#[test]
fn impedance_yields_at_the_elbow_through_its_null_space() {
    let ElbowPush { point_link, force, across, j, null, tau, j_elbow } = elbow_push();
    let k_task = nalgebra::Matrix6::from_diagonal(&nalgebra::Vector6::new(K, K, K, K_ROT, K_ROT, K_ROT));
    let mut swings = Vec::new();
    for (k_null, feedforward) in [(5.0, 0.0), (5.0, 1.0), (10.0, 1.0)] {
        let (h, elbow_moved, ctrl) =
            run_on(Mode::Impedance, false, 2, &[(point_link, force)], k_null, feedforward);
        let stiffness = j.transpose() * k_task * j + null * k_null;
        let felt = if feedforward > 0.0 { null * tau } else { tau };
        let dq = stiffness.lu().solve(&felt).unwrap();
        let predicted = (j_elbow * dq).dot(&-across);
        let tool = (j * dq).fixed_rows::<3>(0).clone_owned();
        let swing = elbow_moved.dot(&-across);
        println!(
            "impedance, null space {k_null} N·m/rad, {feedforward} fed forward: the elbow swings {:.1} mm (linear model {:.1} mm), the tool moves {:.2} mm (model {:.2} mm)",
            swing * 1e3,
            predicted * 1e3,
            h.moved.norm() * 1e3,
            tool.norm() * 1e3
        );
        assert!(
            (swing / predicted - 1.0).abs() < 0.25,
            "{k_null}: the elbow swung {swing} m, model {predicted}"
        );
        assert!((h.moved - tool).norm() < 1e-3, "{k_null}: the tool moved {}, model {tool}", h.moved);
        assert!(ctrl.supervisor().latched().is_empty());
        if feedforward > 0.0 {
            assert!(h.moved.norm() < 2e-3, "fed forward, the tool moved {}", h.moved);
            swings.push(swing);
        }
    }
    let ratio = swings[0] / swings[1];
    assert!((ratio - 2.0).abs() < 0.4, "twice the stiffness, {ratio} times less swing");
}
