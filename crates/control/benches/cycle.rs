//! One full control cycle (encoders, estimation, base-sensor external wrench, Cartesian
//! admittance or impedance, PD, safety, drive commands) at 2 and 7 joints, against fixture
//! devices that answer at once, so only the cycle's own work is timed. Each mode twice: without
//! a surface (the baseline), and `_located`: with the model's surface, a steady 5 N push on
//! the last link located every cycle, and the law acting at the contact. On the 7-joint arm
//! the Cartesian laws act on the tool's pose (6 rows, and the null space in admittance).
//!
//! Run: `cargo bench -p kraken-control --bench cycle`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use kraken_control::contact::{ContactLocator, LocatorConfig};
use kraken_control::{Command, Controller, ControllerConfig, InteractionPoint, Mode, Phase};
use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::{BaseMotion, Chain, JointVector, Wrench, models, point_wrench};
use kraken_hal::{
    EncoderScale, Encoders, ErrorKind, ErrorType, ForceTorqueSensor, JointMask, MotorDrives, StopInput,
    WrenchSample,
};
use std::hint::black_box;

/// A sensor that reads the arm's resting load with a fresh counter every read.
struct Sensor {
    reading: [f64; 6],
    counter: u16,
}
impl ErrorType for Sensor {
    type Error = ErrorKind;
}
impl ForceTorqueSensor for Sensor {
    fn read_wrench(&mut self) -> Result<WrenchSample, ErrorKind> {
        self.counter = self.counter.wrapping_add(16);
        Ok(WrenchSample { wrench_sensor: self.reading, counter: self.counter, status: Default::default() })
    }
    fn tare(&mut self) -> Result<(), ErrorKind> {
        Ok(())
    }
    fn set_filter(&mut self, _: kraken_hal::FilterStage) -> Result<(), ErrorKind> {
        Ok(())
    }
    fn filter(&self) -> kraken_hal::FilterStage {
        kraken_hal::FilterStage::F1
    }
}

/// Encoders at a pose, dithering by one count.
struct Enc<const N: usize> {
    counts: [i64; N],
    scales: [EncoderScale; N],
    k: i64,
}
impl<const N: usize> ErrorType for Enc<N> {
    type Error = ErrorKind;
}
impl<const N: usize> Encoders<N> for Enc<N> {
    fn read_counts(&mut self) -> Result<[i64; N], ErrorKind> {
        self.k ^= 1;
        Ok(self.counts.map(|c| c + self.k))
    }
    fn scales(&self) -> &[EncoderScale; N] {
        &self.scales
    }
}

/// Drives that take every command.
struct Drives(bool);
impl ErrorType for Drives {
    type Error = ErrorKind;
}
impl<const N: usize> MotorDrives<N> for Drives {
    fn enable(&mut self) -> Result<(), ErrorKind> {
        self.0 = true;
        Ok(())
    }
    fn disable(&mut self) -> Result<(), ErrorKind> {
        self.0 = false;
        Ok(())
    }
    fn safe_stop(&mut self) {
        self.0 = false;
    }
    fn is_enabled(&self) -> bool {
        self.0
    }
    fn stop_input(&mut self) -> Result<StopInput, ErrorKind> {
        // A bench fixture: no E-stop wired, always released.
        Ok(StopInput::Released)
    }
    fn command_volts(&mut self, v: &[f64; N]) -> Result<JointMask, ErrorKind> {
        black_box(v);
        Ok(JointMask::NONE)
    }
}

/// A 5 N push into the last link's surface at `q` that the locator finds there: its wrench
/// on the arm (base frame, about the base origin).
fn push_on_last_link<const N: usize>(chain: &Chain<N>, geometry: &Geometry, q: &JointVector<N>) -> Wrench {
    let link = chain.dof() - 1;
    let poses = chain.link_poses(q);
    let locator = ContactLocator::new(*geometry, LocatorConfig::DEFAULT);
    for c in geometry.colliders().iter().filter(|c| c.link == link) {
        for k in 1..10 {
            let (p, n) = c.shape.surface_point(0.1 * f64::from(k), 0.37, 0.61);
            let x = c.pose_in_base(&poses[link]);
            let (p, n) = (x.transform_point(&p.into()).coords, x.rotation * n);
            let w = point_wrench(&p, &(-n * 5.0));
            let found = locator.locate(chain, q, &w, None);
            if found.is_located() && found.link == link && (found.point - p).norm() < 1e-6 {
                return w;
            }
        }
    }
    panic!("no point of the last link's surface is located");
}

fn bench_cycle<const N: usize>(
    c: &mut Criterion,
    label: &str,
    chain: Chain<N>,
    geometry: Geometry,
    q: [f64; N],
) {
    let scales = [EncoderScale::FHA8C_100; N];
    let counts: [i64; N] = core::array::from_fn(|i| scales[i].counts(q[i]));
    let z = JointVector::<N>::zeros();
    let w = chain.base_wrench(&JointVector::from(q), &z, &z, &BaseMotion::EARTH);
    let push = push_on_last_link(&chain, &geometry, &JointVector::from(q));
    for (mode, name) in [
        (Mode::Position, "cycle_position"),
        (Mode::JointAdmittance, "cycle_joint_admittance"),
        (Mode::CartesianAdmittance, "cycle_cartesian_admittance"),
        (Mode::Impedance, "cycle_impedance"),
    ] {
        for located in [false, true] {
            let mut cfg = ControllerConfig::<N>::lab();
            cfg.collision_force_n = 1e9;
            // Stiff enough that the push moves the command by a millimetre (the encoders stay).
            cfg.cartesian.stiffness = 5000.0;
            cfg.joint.stiffness = 5000.0;
            // The whole law: the load fed forward too (its Jacobians at the measured joints).
            cfg.force_feedforward = 1.0;
            let mut ctrl = Controller::new(chain.clone(), cfg).expect("lab config is valid");
            let mut reading: [f64; 6] = core::array::from_fn(|k| -w[k]);
            if located {
                ctrl.set_surface(geometry, LocatorConfig::DEFAULT).expect("the model's surface");
                ctrl.command(Command::SetInteraction(InteractionPoint::Contact)).unwrap();
            }
            let mut sensor = Sensor { reading, counter: 0 };
            let mut enc = Enc { counts, scales, k: 0 };
            let mut drives = Drives(false);
            for _ in 0..300 {
                ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
            }
            assert_eq!(ctrl.phase(), Phase::Ready);
            ctrl.command(Command::Start { mode, trajectory: None }).unwrap();
            if located {
                // The base holds the arm against the push with minus its wrench, and the
                // sensor reads minus the base's wrench: plus the push.
                for (r, p) in reading.iter_mut().zip(push.iter()) {
                    *r += p;
                }
                sensor.reading = reading;
                for _ in 0..300 {
                    ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
                }
                let s = ctrl.step(&mut sensor, &mut enc, &mut drives, 0);
                assert!(s.contact.is_located(), "{:?}", s.contact);
                assert_eq!((s.contact.link, ctrl.anchor().link), (chain.dof() - 1, chain.dof() - 1));
            }
            let name = if located { format!("{name}_located") } else { name.to_string() };
            c.bench_with_input(BenchmarkId::new(name, label), &(), |b, ()| {
                b.iter(|| black_box(ctrl.step(&mut sensor, &mut enc, &mut drives, 0)))
            });
            assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
        }
    }
}

/// An IMU that reads a base at rest, a new sample every call.
struct Imu(u32);
impl ErrorType for Imu {
    type Error = ErrorKind;
}
impl kraken_hal::BaseMotionSensor for Imu {
    fn read_motion(&mut self) -> Result<kraken_hal::ImuSample, ErrorKind> {
        self.0 = self.0.wrapping_add(1);
        Ok(kraken_hal::ImuSample {
            specific_force: [0.0, 0.0, kraken_dynamics::GRAVITY_EARTH],
            angular_rate: [0.0; 3],
            gravity: [0.0, 0.0, -kraken_dynamics::GRAVITY_EARTH],
            water_velocity: Some([0.1, 0.0, 0.0]),
            counter: self.0,
        })
    }
}

/// The 7-joint Cartesian admittance in air on a fixed base against the same arm in sea
/// water on the moving-base cycle (its model with buoyancy, added mass and drag, the base's
/// motion from the IMU), in one run.
fn bench_water(c: &mut Criterion) {
    let q = [0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2];
    for wet in [false, true] {
        let mut chain = models::kraken_7dof();
        if wet {
            chain.submerge(kraken_dynamics::Water::SEA, &models::kraken_7dof_geometry()).unwrap();
        }
        let scales = [EncoderScale::FHA8C_100; 7];
        let counts: [i64; 7] = core::array::from_fn(|i| scales[i].counts(q[i]));
        let z = JointVector::<7>::zeros();
        let w = chain.base_wrench(&JointVector::from(q), &z, &z, &BaseMotion::EARTH);
        let mut cfg = ControllerConfig::<7>::lab();
        cfg.collision_force_n = 1e9;
        cfg.cartesian.stiffness = 5000.0;
        cfg.force_feedforward = 1.0;
        let mut ctrl = Controller::new(chain, cfg).expect("lab config is valid");
        let mut sensor = Sensor { reading: core::array::from_fn(|k| -w[k]), counter: 0 };
        let mut enc = Enc { counts, scales, k: 0 };
        let mut drives = Drives(false);
        let mut imu = Imu(0);
        let mut step = |ctrl: &mut Controller<7>| {
            if wet {
                ctrl.step_on_moving_base(&mut sensor, &mut enc, &mut drives, &mut imu, 0)
            } else {
                ctrl.step(&mut sensor, &mut enc, &mut drives, 0)
            }
        };
        for _ in 0..300 {
            step(&mut ctrl);
        }
        assert_eq!(ctrl.phase(), Phase::Ready, "{:?}", ctrl.supervisor().first());
        ctrl.command(Command::Start { mode: Mode::CartesianAdmittance, trajectory: None }).unwrap();
        let label = if wet { "kraken_7dof_sea_moving_base" } else { "kraken_7dof_air_fixed_base" };
        c.bench_with_input(BenchmarkId::new("cycle_cartesian_admittance_water", label), &(), |b, ()| {
            b.iter(|| black_box(step(&mut ctrl)))
        });
        assert!(ctrl.supervisor().latched().is_empty(), "{:?}", ctrl.supervisor().first());
    }
}

fn benches(c: &mut Criterion) {
    bench_water(c);
    bench_cycle(c, "lab_2dof", models::lab_2dof(), models::lab_2dof_geometry(), [0.0, 1.5]);
    bench_cycle(
        c,
        "kraken_7dof",
        models::kraken_7dof(),
        models::kraken_7dof_geometry(),
        [0.1, 0.6, -0.2, 1.2, 0.3, -0.5, 0.2],
    );
}

criterion_group! {
    name = cycle;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(cycle);
