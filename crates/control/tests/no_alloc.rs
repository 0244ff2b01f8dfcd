//! The 500 Hz path allocates nothing: a counting global allocator sees no allocation on
//! this thread while the controller runs thousands of cycles against the simulated arm, in
//! every mode, through a stop 2 and a stop 1 ending in a stop 0, and their clearing.

use core::cell::RefCell;
use kraken_control::{Command, Controller, ControllerConfig, Mode};
use kraken_dynamics::{Vec3, models};
use kraken_hal::sim::world::ScriptedForce;
use kraken_hal::sim::{Fault, FaultEvent, SimArm, SimConfig};
use kraken_testkit::{CountingAllocator, allocations, assert_counting};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn thousands_of_cycles_allocate_nothing() {
    assert_counting();

    let mut cfg = SimConfig::new(models::lab_2dof());
    cfg.initial_q = [0.0, 1.5];
    cfg.world.forces[0] = Some(ScriptedForce {
        link: 1,
        point_link: Vec3::zeros(),
        force_base: Vec3::new(0.0, 0.2, 0.0),
        start_s: 1.5,
        hold_s: 1.0,
        ramp_s: 0.1,
    });
    cfg.faults[0] = Some(FaultEvent { fault: Fault::SensorStuck, start_s: 7.0, duration_s: 0.1 });
    // A stall: an overrun, a stop 1 that ends in a stop 0 (power off, brakes on).
    cfg.faults[1] =
        Some(FaultEvent { fault: Fault::LateCycle { late_us: 30_000 }, start_s: 8.5, duration_s: 0.002 });
    let chain = cfg.chain.clone();
    let sim = RefCell::new(SimArm::new(cfg));
    let (mut sensor, mut enc, mut drives) = SimArm::handles(&sim);
    let mut ctrl = Controller::new(chain, ControllerConfig::lab()).unwrap();

    let start = allocations();
    let mut cycles = 0;
    let mut run = |ctrl: &mut Controller<2>, seconds: f64| {
        for _ in 0..(seconds / 0.002) as usize {
            let late = sim.borrow().injected_lateness_us().unwrap_or(0);
            let s = ctrl.step(&mut sensor, &mut enc, &mut drives, late);
            std::hint::black_box(&s);
            sim.borrow_mut().advance(0.002);
            cycles += 1;
        }
    };
    run(&mut ctrl, 0.5);
    for mode in [Mode::CartesianAdmittance, Mode::JointAdmittance, Mode::Impedance, Mode::Position] {
        ctrl.command(Command::Start { mode, trajectory: None }).unwrap();
        run(&mut ctrl, 1.5);
        ctrl.command(Command::Stop).unwrap();
        run(&mut ctrl, 0.1);
    }
    // Into a fault (the stuck sensor at 7 s) and out again.
    run(&mut ctrl, 1.0);
    assert!(!ctrl.supervisor().latched().is_empty(), "the stuck sensor tripped a fault");
    ctrl.command(Command::ClearFaults).unwrap();
    run(&mut ctrl, 0.5);
    ctrl.command(Command::Start { mode: Mode::Position, trajectory: None }).unwrap();
    run(&mut ctrl, 1.0);
    assert_eq!(
        ctrl.stop_category(),
        Some(kraken_control::StopCategory::Stop0),
        "{:?}",
        ctrl.supervisor().first()
    );
    ctrl.command(Command::ClearFaults).unwrap();
    run(&mut ctrl, 0.5);
    assert_eq!(allocations() - start, 0, "the cycle allocated");
    assert!(cycles > 4000, "{cycles} cycles");
}
