//! The gripper's law closed around the simulated gripper at 500 Hz: open and close by
//! position, a grip at a force limit through the motor current (checked against the
//! simulated object's own squeeze, `k (w_object - w)`), a grip changed live, a grip on
//! nothing, a bad reading.

use kraken_control::gripper::{GripperConfig, GripperError, GripperGoal, GripperLaw};
use kraken_hal::ErrorKind;
use kraken_hal::sim::{GripObject, SimGripper, SimGripperConfig};
use kraken_hal::{ErrorType, GripperMotor};

const DT: f64 = 0.002;

/// Step for `seconds`; the fastest closing speed seen (m/s).
fn run(law: &mut GripperLaw, g: &mut SimGripper, seconds: f64) -> f64 {
    let mut fastest = 0.0_f64;
    for _ in 0..(seconds / DT).round() as usize {
        let s = law.step(g, DT).unwrap();
        fastest = fastest.max(-s.speed_m_s);
        g.advance(DT);
    }
    fastest
}

/// From 20 mm open to 60 mm and back to 10 mm: within 0.2 mm of each in 1 s, never past
/// the stroke; no grip is reported on a position move.
#[test]
fn it_opens_and_closes_by_position() {
    let mut g = SimGripper::new(SimGripperConfig::ROV, 0.02);
    let mut law = GripperLaw::new(GripperConfig::ROV).unwrap();
    for target in [0.06, 0.01] {
        law.command(GripperGoal::Width(target)).unwrap();
        run(&mut law, &mut g, 1.0);
        println!("to {:.0} mm: at {:.3} mm", target * 1e3, g.width_m() * 1e3);
        assert!((g.width_m() - target).abs() < 2e-4, "{} for {target}", g.width_m());
        assert!(!law.status().holding);
    }
    assert_eq!(law.command(GripperGoal::Width(0.2)), Err(GripperError::Width(0.2)));
    assert!(matches!(law.command(GripperGoal::Width(f64::NAN)), Err(GripperError::Width(w)) if w.is_nan()));
    assert_eq!(law.goal(), GripperGoal::Width(0.01), "a refused goal changes nothing");
}

/// A 40 mm object of 20 kN/m gripped at 30 N: the fingers close at the closing speed, stop
/// on it, squeeze it with 30 N within 5 % (its own spring says so: `k (w_o - w)`, 1.5 mm
/// in), and the grip holds; 10 N asked live squeezes 10 N.
#[test]
fn it_grips_an_object_with_the_force_asked() {
    let mut g = SimGripper::new(SimGripperConfig::ROV, 0.08);
    g.place(Some(GripObject { width_m: 0.04, stiffness_n_m: 20_000.0 }));
    let mut law = GripperLaw::new(GripperConfig::ROV).unwrap();
    for force in [30.0, 10.0] {
        law.command(GripperGoal::Grip(force)).unwrap();
        let fastest = run(&mut law, &mut g, 1.5);
        let s = law.status();
        println!(
            "grip {force} N: squeezes {:.2} N (the current says {:.2} N) at {:.3} mm, closing at most {:.0} mm/s, holding {}",
            g.contact_force_n(),
            s.grip_force_n,
            g.width_m() * 1e3,
            fastest * 1e3,
            s.holding
        );
        assert!((g.contact_force_n() / force - 1.0).abs() < 0.05, "{} N for {force}", g.contact_force_n());
        assert!((s.grip_force_n / force - 1.0).abs() < 0.05);
        assert!(s.holding);
        if force == 30.0 {
            // The approach at the closing speed, 50 mm/s (the contact's ringing after it a
            // little more); the second grip starts on the object.
            assert!(fastest < 0.06, "closed at {fastest} m/s");
        }
    }
    assert_eq!(law.command(GripperGoal::Grip(150.0)), Err(GripperError::Force(150.0)));
    assert_eq!(law.command(GripperGoal::Grip(0.0)), Err(GripperError::Force(0.0)));
}

/// Gripping nothing: the fingers close on each other, and that is not a grip.
#[test]
fn a_grip_on_nothing_is_not_holding() {
    let mut g = SimGripper::new(SimGripperConfig::ROV, 0.05);
    let mut law = GripperLaw::new(GripperConfig::ROV).unwrap();
    law.command(GripperGoal::Grip(20.0)).unwrap();
    run(&mut law, &mut g, 2.0);
    assert!(g.width_m() < 1e-3, "{}", g.width_m());
    assert!(!law.status().holding);
}

/// An encoder that fails, or reads NaN: an error, and the motor told zero current. A motor
/// that refuses its current: the device's error, by its kind.
#[test]
fn a_bad_reading_leaves_the_motor_without_current() {
    struct Broken {
        reading: Result<f64, ErrorKind>,
        current: f64,
        refuse: Option<ErrorKind>,
    }
    impl ErrorType for Broken {
        type Error = ErrorKind;
    }
    impl GripperMotor for Broken {
        fn read_width_m(&mut self) -> Result<f64, ErrorKind> {
            self.reading
        }
        fn set_current_a(&mut self, amps: f64) -> Result<(), ErrorKind> {
            self.current = amps;
            self.refuse.map_or(Ok(()), Err)
        }
    }
    let mut law = GripperLaw::new(GripperConfig::ROV).unwrap();
    law.command(GripperGoal::Grip(50.0)).unwrap();
    for reading in [Err(ErrorKind::Disconnected), Ok(f64::NAN)] {
        let mut b = Broken { reading, current: 3.0, refuse: None };
        assert_eq!(law.step(&mut b, DT), Err(GripperError::Reading));
        assert_eq!(b.current, 0.0);
        assert!(!law.status().holding);
    }
    let mut b = Broken { reading: Ok(0.05), current: 0.0, refuse: Some(ErrorKind::DeviceFault) };
    assert_eq!(law.step(&mut b, DT), Err(GripperError::Device(ErrorKind::DeviceFault)));
    assert!(!law.status().holding);
    assert_eq!(
        GripperLaw::new(GripperConfig { kp_a_per_m: -1.0, ..GripperConfig::ROV }),
        Err(GripperError::Config)
    );
}
