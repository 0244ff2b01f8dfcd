//! One conformance suite for every implementation of the HAL traits: what the control cycle
//! relies on, whatever the device behind it.

#![allow(dead_code, unreachable_pub)]

use kraken_hal::{
    EncoderScale, Encoders, Error, ErrorKind, FilterStage, ForceTorqueSensor, MotorDrives, StopInput,
};

/// A sensor under a constant, noise-free load; `tick` lets its device produce new samples.
pub fn force_torque_sensor<S: ForceTorqueSensor>(sensor: &mut S, tick: &mut dyn FnMut(&mut S)) {
    sensor.set_filter(FilterStage::F1).unwrap();
    assert_eq!(sensor.filter(), FilterStage::F1);
    tick(sensor);
    let a = sensor.read_wrench().expect("a fresh sample");
    assert!(a.wrench_sensor.iter().all(|v| v.is_finite()));
    assert!(a.status.fault().is_none(), "{:?}", a.status);
    tick(sensor);
    let b = sensor.read_wrench().expect("a fresh sample");
    assert_ne!(a.counter, b.counter, "the sample counter advances with the device");
    // Without new samples the reads turn stale within a few periods, and recover.
    let stale = (0..20).find_map(|_| sensor.read_wrench().err());
    assert_eq!(stale.map(|e| e.kind()), Some(ErrorKind::Stale), "a stopped counter is stale data");
    tick(sensor);
    sensor.read_wrench().expect("fresh again");
    // Tare: the present load reads as zero afterwards.
    sensor.tare().unwrap();
    tick(sensor);
    let z = sensor.read_wrench().unwrap();
    assert!(z.wrench_sensor.iter().all(|v| v.abs() < 1e-3), "after tare {:?}", z.wrench_sensor);
    for stage in FilterStage::ALL {
        sensor.set_filter(stage).unwrap();
        assert_eq!(sensor.filter(), stage);
    }
}

/// Encoders whose device can be put at known joint angles.
pub fn encoders<const N: usize, E: Encoders<N>>(enc: &mut E, set_angles: &mut dyn FnMut(&[f64; N])) {
    for angles in [[0.0; N], core::array::from_fn(|i| 0.3 * (i as f64 + 1.0) - 1.0), [-2.5; N]] {
        set_angles(&angles);
        let q = enc.read_positions_rad().unwrap();
        let scales: [EncoderScale; N] = *enc.scales();
        for i in 0..N {
            assert!(
                (q[i] - angles[i]).abs() <= scales[i].resolution_rad(),
                "joint {i}: {} vs {}",
                q[i],
                angles[i]
            );
        }
    }
}

/// Drives whose applied outputs (V) can be read back, with the E-stop released.
pub fn motor_drives<const N: usize, D: MotorDrives<N>>(
    drives: &mut D,
    outputs: &dyn Fn() -> [f64; N],
    step_v: f64,
) {
    assert_eq!(drives.stop_input().unwrap(), StopInput::Released);
    drives.disable().unwrap();
    assert!(!drives.is_enabled());
    assert!(drives.brakes_engaged(), "disabled drives hold their brakes");
    assert_eq!(drives.command_volts(&[1.0; N]).unwrap_err().kind(), ErrorKind::NotReady);
    assert!(outputs().iter().all(|v| *v == 0.0), "disabled drives output 0 V");
    drives.enable().unwrap();
    assert!(drives.is_enabled());
    assert!(!drives.brakes_engaged(), "enabling releases the brakes");
    assert!(outputs().iter().all(|v| *v == 0.0), "enabled drives start at 0 V");
    let cmd: [f64; N] = core::array::from_fn(|i| 2.5 - i as f64);
    assert!(drives.command_volts(&cmd).unwrap().is_empty());
    let out = outputs();
    for i in 0..N {
        assert!((out[i] - cmd[i]).abs() <= step_v, "channel {i}: {} vs {}", out[i], cmd[i]);
    }
    let mut over = [0.0; N];
    over[0] = 12.0;
    let clamped = drives.command_volts(&over).unwrap();
    assert!(clamped.contains(0) && (1..N).all(|i| !clamped.contains(i)));
    assert!((outputs()[0] - 10.0).abs() <= step_v);
    let mut nan = [0.0; N];
    nan[N - 1] = f64::NAN;
    assert_eq!(drives.command_volts(&nan).unwrap_err().kind(), ErrorKind::OutOfRange);
    assert!(outputs().iter().all(|v| v.abs() <= step_v), "a NaN command leaves every output at 0 V");
    drives.command_volts(&cmd).unwrap();
    drives.safe_stop();
    assert!(!drives.is_enabled());
    assert!(drives.brakes_engaged(), "a safe stop applies the brakes");
    assert!(outputs().iter().all(|v| *v == 0.0), "safe stop outputs 0 V");
}
