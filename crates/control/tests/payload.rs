//! Picking something up (issue 16's gripper payload): the simulated arm is given an object
//! at the tool mid-run; unless the controller's model carries it too, the base sensor's
//! estimate reads its weight as an external force and the admittance yields to it. With
//! `Command::SetPayload` at the same moment, nothing is felt, and putting it down
//! (`Payload::NONE`) leaves nothing either.

use core::cell::RefCell;
use kraken_control::admittance::AxisParams;
use kraken_control::{Command, CommandError, Controller, ControllerConfig, Mode, Payload, Phase};
use kraken_dynamics::{GRAVITY_EARTH, Mat3, RigidInertia, Vec3, models};
use kraken_hal::FilterStage;
use kraken_hal::ForceTorqueSensor;
use kraken_hal::sim::{SimArm, SimConfig};

const DT: f64 = 0.002;
/// The object: 0.3 kg, a sphere of radius 3 cm centred 4 cm past the tool point along the
/// tool's x axis.
const OBJECT: Payload = Payload { mass_kg: 0.3, com_tool_m: [0.04, 0.0, 0.0], radius_m: 0.03 };
const K: f64 = 300.0;

/// What a run measured, each the mean over the last second of a phase: the estimated tool
/// force (N) and the tool's position (m) before the pick-up, holding the object, and after
/// it is put down.
struct Felt {
    force: [Vec3; 3],
    tool: [Vec3; 3],
}

/// The lab arm under Cartesian admittance (`K` N/m): 2 s to settle, the object picked up
/// (the simulated arm carries it; the model too when `tell` is set), 3 s, put down, 3 s.
fn pick_up_and_put_down(tell: bool) -> (Felt, Controller<2>) {
    let chain = models::lab_2dof();
    let mut sc = SimConfig::new(chain.clone());
    sc.initial_q = [0.0, core::f64::consts::FRAC_PI_2];
    let sim = RefCell::new(SimArm::new(sc));
    let mut cfg = ControllerConfig::<2>::lab();
    cfg.cartesian = AxisParams { inertia: 0.5, stiffness: K, damping_ratio: 1.0 };
    let mut ctrl = Controller::new(chain.clone(), cfg).unwrap();
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    sensor.set_filter(FilterStage::F2).unwrap();
    let object = OBJECT.inertia_in_link(chain.tool());
    let mut sums = [(Vec3::zeros(), Vec3::zeros(), 0); 3];
    for k in 1..=4250_usize {
        if k == 250 {
            assert_eq!(ctrl.phase(), Phase::Ready, "{:?}", ctrl.supervisor().first());
            ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
        }
        if k == 1250 {
            sim.borrow_mut().set_payload(object).unwrap();
            if tell {
                ctrl.command(Command::SetPayload(OBJECT)).unwrap();
            }
        }
        if k == 2750 {
            sim.borrow_mut().set_payload(RigidInertia::ZERO).unwrap();
            if tell {
                ctrl.command(Command::SetPayload(Payload::NONE)).unwrap();
            }
        }
        let s = ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
        sim.borrow_mut().advance(DT);
        let phase = match k {
            750..1250 => Some(0),
            2250..2750 => Some(1),
            3750..4250 => Some(2),
            _ => None,
        };
        if let Some(i) = phase {
            let tool = chain.tool_pose(sim.borrow().q()).translation.vector;
            sums[i].0 += Vec3::from(s.tool_force);
            sums[i].1 += tool;
            sums[i].2 += 1;
        }
    }
    assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
    let mean = |i: usize| (sums[i].0 / sums[i].2 as f64, sums[i].1 / sums[i].2 as f64);
    let felt = Felt { force: [mean(0).0, mean(1).0, mean(2).0], tool: [mean(0).1, mean(1).1, mean(2).1] };
    (felt, ctrl)
}

/// Untold, the estimate reads the object's weight (`-m g` along z within 5 %) and the tool
/// sinks by `m g / K` (within 10 %); told, the estimate stays within 0.03 N of before and
/// the tool within 0.3 mm; put down and told, the same.
#[test]
fn an_object_the_model_carries_is_not_felt_as_an_external_force() {
    let weight = OBJECT.mass_kg * GRAVITY_EARTH;
    let (untold, _) = pick_up_and_put_down(false);
    let felt = untold.force[1] - untold.force[0];
    let sank = untold.tool[1] - untold.tool[0];
    println!(
        "untold: the estimate changes by {:.3} N (weight {weight:.3} N), the tool by {:.2} mm (m g / K {:.2} mm)",
        felt.z,
        sank.z * 1e3,
        -weight / K * 1e3
    );
    assert!((felt.z / -weight - 1.0).abs() < 0.05, "{felt}");
    assert!((sank.z / (-weight / K) - 1.0).abs() < 0.1, "{sank}");

    let (told, ctrl) = pick_up_and_put_down(true);
    assert_eq!(ctrl.payload(), Payload::NONE);
    for (i, label) in [(1, "holding"), (2, "put down")] {
        let felt = told.force[i] - told.force[0];
        let moved = told.tool[i] - told.tool[0];
        println!(
            "told, {label}: the estimate changes by {:.4} N, the tool by {:.3} mm",
            felt.norm(),
            moved.norm() * 1e3
        );
        assert!(felt.norm() < 0.03, "{label}: felt {felt}");
        assert!(moved.norm() < 3e-4, "{label}: moved {moved}");
    }
}

/// An impossible payload is refused with its cause and the model keeps the one before.
#[test]
fn an_impossible_payload_is_refused_and_changes_nothing() {
    let chain = models::lab_2dof();
    let mut ctrl = Controller::new(chain.clone(), ControllerConfig::<2>::lab()).unwrap();
    ctrl.command(Command::SetPayload(OBJECT)).unwrap();
    let heavy = chain.total_mass() + OBJECT.mass_kg;
    for bad in [
        Payload { mass_kg: -0.3, ..OBJECT },
        Payload { mass_kg: 50.0, ..OBJECT },
        Payload { com_tool_m: [0.0, 0.0, 40.0], ..OBJECT },
        Payload { radius_m: f64::NAN, ..OBJECT },
    ] {
        let e = ctrl.command(Command::SetPayload(bad)).unwrap_err();
        assert!(matches!(e, CommandError::Payload(_)), "{e}");
        assert_eq!(ctrl.payload(), OBJECT);
        assert!((ctrl.chain().total_mass() - heavy).abs() < 1e-12);
    }
    // The model's last link: the bar plus the sphere (a second formulation: the payload's
    // own inertia combined by hand).
    let last = ctrl.chain().links()[1].inertia;
    let bar = chain.links()[1].inertia;
    let com = chain.tool().transform_point(&Vec3::from(OBJECT.com_tool_m).into()).coords;
    let sphere = 0.4 * OBJECT.mass_kg * OBJECT.radius_m * OBJECT.radius_m;
    let by_hand = bar.combined(&RigidInertia::new(OBJECT.mass_kg, com, Mat3::identity() * sphere));
    assert!((last.first_moment() - by_hand.first_moment()).norm() < 1e-15);
    assert!((last.inertia_origin() - by_hand.inertia_origin()).norm() < 1e-15);
}
