//! The simulated arm: the same traits as the JR3 and Q8, backed by the real dynamics, so the
//! control cycle cannot tell them apart. The embedded default.
//!
//! One [`SimArm`] holds the plant, the motors and drives, the JR3 model and the world. The
//! cycle sees it through three handles ([`SimSensor`], [`SimEncoders`], [`SimDrives`]) that
//! share it through a `RefCell` (no allocation), exactly as the Q8's encoders and DACs share
//! one card. Time moves only when the runtime calls [`SimArm::advance`]: in real time after
//! each deadline, or as fast as possible.
//!
//! Each internal step is one JR3 sample (8 kHz): the world's forces are evaluated, the motor
//! torques follow the drives' current loops, friction acts, and the state advances by one
//! classic Runge-Kutta step of the forward dynamics (with the rotor inertias reflected
//! through the gear added to the mass matrix). The sensor then samples the true base wrench
//! at that step, adds bias, noise and saturation, and feeds the F0-F6 cascade.

pub mod filter;
pub mod rng;
pub mod world;

use crate::drive::{DriveModel, JointMask, MotorDrives};
use crate::encoder::{EncoderScale, Encoders};
use crate::error::{Error, ErrorKind, ErrorType};
use crate::ft::{AxisMask, FilterStage, ForceTorqueSensor, SensorStatus, WrenchSample};
use core::cell::RefCell;
use core::fmt;
use filter::{JR3_RATE_HZ, Jr3Cascade};
use kraken_dynamics::{
    BaseMotion, Chain, JointVector, Link, Pose, RigidInertia, Vec3, Wrench, point_wrench, wrench_to_frame,
};
use nalgebra::SMatrix;
use rng::Rng;
use world::World;

/// Largest number of scripted faults.
pub const MAX_FAULTS: usize = 8;

/// A motor with its drive (thesis Table 3.2 for the defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorModel {
    /// Volts to torque.
    pub drive: DriveModel,
    /// Rotor inertia reflected to the output through the gear (kg·m²): 0.029 for the FHA-8C-100.
    pub rotor_inertia: f64,
    /// Output speed at which the drive runs out of voltage (rad/s): 60 rpm for the FHA-8C-100.
    pub max_speed_rad_s: f64,
    /// Current-loop time constant (s), `L / R` = 0.22 mH / 0.54 Ohm for the FHA-8C.
    pub time_constant_s: f64,
}

impl MotorModel {
    /// FHA-8C-100 with an SC-610 drive.
    pub const FHA8C_100: MotorModel = MotorModel {
        drive: DriveModel::SC610_FHA8C,
        rotor_inertia: 0.029,
        max_speed_rad_s: core::f64::consts::TAU,
        time_constant_s: 0.22e-3 / 0.54,
    };

    /// Torque the motor can give towards `tau` at speed `qd`: full torque up to 80 % of the
    /// top speed, then falling linearly to zero at the top speed when driving with the motion
    /// (the back-EMF eats the drive's voltage); braking is not limited. **Modelled**.
    pub fn available(&self, tau: f64, qd: f64) -> f64 {
        if tau * qd <= 0.0 {
            return tau;
        }
        let knee = 0.8 * self.max_speed_rad_s;
        let scale = ((self.max_speed_rad_s - qd.abs()) / (self.max_speed_rad_s - knee)).clamp(0.0, 1.0);
        tau * scale
    }
}

/// The JR3 as the simulator sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// Pose of the sensor frame in the base frame (the thesis: identical).
    pub sensor_in_base: Pose,
    /// Constant offset added to every axis (N, N·m): no JR3 is ever perfectly tared.
    pub bias: [f64; 6],
    /// Standard deviation of white noise per axis at 8 kHz (N, N·m).
    pub noise_std: [f64; 6],
    /// Full scale per axis (N, N·m): readings clip there and report saturation.
    pub full_scale: [f64; 6],
}

impl SensorModel {
    /// A JR3 of 400 N / 800 N (z) and 60 N·m full scale at the base of the lab arm (the
    /// joint-1 motor's 44.8 N·m reaction must fit), with a few newtons of bias and noise of a
    /// few hundredths. **Assumed** values.
    pub const LAB: SensorModel = SensorModel {
        sensor_in_base: Pose::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.0),
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
                1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
            )),
        ),
        bias: [1.5, -0.8, 3.0, 0.12, -0.05, 0.02],
        noise_std: [0.05, 0.05, 0.08, 0.004, 0.004, 0.003],
        full_scale: [400.0, 400.0, 800.0, 60.0, 60.0, 60.0],
    };
}

/// A fault the simulator injects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// The sensor gives no data: reads fail as disconnected.
    SensorDropout,
    /// The sensor reports NaN on every axis.
    SensorNan,
    /// Every axis off by this much (N, N·m) while active: give it a window of a cycle or
    /// two for a spike.
    SensorSpike {
        /// Added to each axis.
        magnitude: f64,
    },
    /// The sensor's value and counter freeze.
    SensorStuck,
    /// Axis `axis` is driven past full scale.
    SensorSaturation {
        /// Axis 0..6.
        axis: usize,
    },
    /// Joint `joint`'s encoder is off by `counts`.
    EncoderGlitch {
        /// Joint index.
        joint: usize,
        /// Count error.
        counts: i64,
    },
    /// The drives refuse commands and output nothing.
    DriveFault,
    /// The runtime should see its cycle this late (us); see [`SimArm::injected_lateness_us`].
    LateCycle {
        /// Lateness (us).
        late_us: u32,
    },
}

/// A fault over a time window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultEvent {
    /// What.
    pub fault: Fault,
    /// From (s).
    pub start_s: f64,
    /// For (s).
    pub duration_s: f64,
}

impl FaultEvent {
    fn active(&self, t: f64) -> bool {
        t >= self.start_s && t < self.start_s + self.duration_s
    }
}

/// Everything the simulated arm is made of.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig<const N: usize> {
    /// The rigid-body plant.
    pub chain: Chain<N>,
    /// Motors and drives.
    pub motors: [MotorModel; N],
    /// Joint friction from the chain's [`kraken_dynamics::Friction`] (off: frictionless).
    pub friction: bool,
    /// Velocity (rad/s) below which Coulomb friction is smoothed (`tanh(qd / v)`).
    pub coulomb_smoothing_rad_s: f64,
    /// Encoder scales.
    pub encoders: [EncoderScale; N],
    /// The JR3.
    pub sensor: SensorModel,
    /// Reads without a new sample before the sensor reports stale.
    pub stale_reads: u32,
    /// The world.
    pub world: World<N>,
    /// Scripted faults.
    pub faults: [Option<FaultEvent>; MAX_FAULTS],
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Joint positions at time 0 (rad); the arm starts at rest.
    pub initial_q: [f64; N],
}

impl<const N: usize> SimConfig<N> {
    /// A chain with FHA-8C-100 motors, SC-610 drives, its own friction, 800 000
    /// counts/rev encoders and the lab JR3, at rest at `q = 0`, in air.
    pub fn new(chain: Chain<N>) -> Self {
        Self {
            chain,
            motors: [MotorModel::FHA8C_100; N],
            friction: true,
            coulomb_smoothing_rad_s: 0.01,
            encoders: [EncoderScale::FHA8C_100; N],
            sensor: SensorModel::LAB,
            stale_reads: 4,
            world: World::EMPTY,
            faults: [None; MAX_FAULTS],
            seed: 1,
            initial_q: [0.0; N],
        }
    }
}

/// Why a simulated device refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SimError {
    /// The simulated sensor dropped out.
    Dropout,
    /// The sensor counter did not advance.
    Stale,
    /// The drives are faulted.
    DriveFault,
    /// Drives commanded while disabled.
    NotEnabled,
    /// A command that is not a finite number.
    NotFinite,
    /// The simulator is borrowed elsewhere (a handle used inside another's call).
    Busy,
}

impl Error for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Dropout => ErrorKind::Disconnected,
            Self::Stale => ErrorKind::Stale,
            Self::DriveFault => ErrorKind::DeviceFault,
            Self::NotEnabled => ErrorKind::NotReady,
            Self::NotFinite => ErrorKind::OutOfRange,
            Self::Busy => ErrorKind::Busy,
        }
    }
}

impl core::error::Error for SimError {}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Dropout => "simulated sensor dropout",
            Self::Stale => "simulated sensor counter stopped",
            Self::DriveFault => "simulated drive fault",
            Self::NotEnabled => "drives are disabled",
            Self::NotFinite => "command is not a finite number",
            Self::Busy => "simulator busy",
        })
    }
}

/// The simulated arm (see the [module docs](self)).
#[derive(Clone, Debug)]
pub struct SimArm<const N: usize> {
    cfg: SimConfig<N>,
    /// The plant's inertia: the chain, plus added mass under water.
    wet: Chain<N>,
    t_s: f64,
    q: JointVector<N>,
    qd: JointVector<N>,
    qdd: JointVector<N>,
    torque: JointVector<N>,
    volts: [f64; N],
    enabled: bool,
    ext: [Wrench; N],
    true_base_wrench: Wrench,
    cascade: Jr3Cascade,
    raw_saturated: AxisMask,
    counter: u16,
    rng: Rng,
    offsets: [f64; 6],
    filter: FilterStage,
    last_read_counter: Option<u16>,
    same_counter_reads: u32,
}

impl<const N: usize> SimArm<N> {
    /// A simulator at rest at `cfg.initial_q`, drives disabled, sensor on F2.
    pub fn new(cfg: SimConfig<N>) -> Self {
        let mut wet = cfg.chain.clone();
        if let Some(water) = &cfg.world.water {
            for (i, h) in water.links.iter().enumerate().take(cfg.chain.dof()) {
                let added = RigidInertia::new(h.added_mass_kg, h.centre_link, nalgebra::Matrix3::zeros());
                let Link { inertia, .. } = cfg.chain.links()[i];
                // Finite inputs combine to finite values; the chain already holds them.
                let _ = wet.set_link_inertia(i, inertia.combined(&added));
            }
        }
        let mut q = JointVector::<N>::zeros();
        for (i, v) in cfg.initial_q.iter().enumerate() {
            q[i] = *v;
        }
        let mut arm = Self {
            wet,
            t_s: 0.0,
            q,
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
            torque: JointVector::zeros(),
            volts: [0.0; N],
            enabled: false,
            ext: [Wrench::zeros(); N],
            true_base_wrench: Wrench::zeros(),
            cascade: Jr3Cascade::new([0.0; 6]),
            raw_saturated: AxisMask::NONE,
            counter: 0,
            rng: Rng::new(cfg.seed),
            offsets: [0.0; 6],
            filter: FilterStage::F2,
            last_read_counter: None,
            same_counter_reads: 0,
            cfg,
        };
        // Start the sensor settled at the resting reading (no filter start-up transient).
        arm.update_world();
        arm.qdd = arm.accelerations(&arm.q.clone(), &arm.qd.clone());
        let reading = arm.ideal_reading();
        arm.cascade = Jr3Cascade::new(reading);
        arm
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig<N> {
        &self.cfg
    }

    /// The world, to script it while running (a push that starts now, an obstacle moved).
    pub fn world_mut(&mut self) -> &mut World<N> {
        &mut self.cfg.world
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// True joint positions (rad).
    pub fn q(&self) -> &JointVector<N> {
        &self.q
    }

    /// True joint rates (rad/s).
    pub fn qd(&self) -> &JointVector<N> {
        &self.qd
    }

    /// True joint accelerations at the last step (rad/s²).
    pub fn qdd(&self) -> &JointVector<N> {
        &self.qdd
    }

    /// Motor torques the drives' current loops deliver at the joints (N·m), before the
    /// back-EMF limit at the present speed.
    pub fn motor_torque(&self) -> &JointVector<N> {
        &self.torque
    }

    /// Drive commands in force (V): what the drives were last told, 0 when disabled.
    pub fn commanded_volts(&self) -> [f64; N] {
        if self.enabled { self.volts } else { [0.0; N] }
    }

    /// True wrench the base exerts on the arm at the last step (base frame, about its origin).
    pub fn true_base_wrench(&self) -> &Wrench {
        &self.true_base_wrench
    }

    /// External wrenches on each link at the last step (link frame, about its origin).
    pub fn external_wrenches(&self) -> &[Wrench; N] {
        &self.ext
    }

    /// Set the joint state directly (tests, initial conditions).
    pub fn set_state(&mut self, q: &JointVector<N>, qd: &JointVector<N>) {
        self.q = *q;
        self.qd = *qd;
    }

    /// Kinetic plus potential energy of links and rotors (J), for a fixed base.
    pub fn mechanical_energy(&self) -> f64 {
        let g = self.cfg.world.base_motion(self.t_s).gravity;
        let rotors: f64 = self
            .cfg
            .motors
            .iter()
            .enumerate()
            .map(|(i, m)| 0.5 * m.rotor_inertia * self.qd[i] * self.qd[i])
            .sum();
        self.wet.kinetic_energy(&self.q, &self.qd, &BaseMotion::ZERO)
            + rotors
            + self.cfg.chain.potential_energy(&self.q, &g)
    }

    /// The lateness a [`Fault::LateCycle`] asks the runtime to add to this cycle, if one is
    /// active: the simulator has no clock of its own to be late with.
    pub fn injected_lateness_us(&self) -> Option<u32> {
        self.active_faults().find_map(|f| match f {
            Fault::LateCycle { late_us } => Some(late_us),
            _ => None,
        })
    }

    fn active_faults(&self) -> impl Iterator<Item = Fault> + '_ {
        let t = self.t_s;
        self.cfg.faults.iter().flatten().filter(move |e| e.active(t)).map(|e| e.fault)
    }

    fn fault_active(&self, pred: impl Fn(&Fault) -> bool) -> bool {
        self.active_faults().any(|f| pred(&f))
    }

    /// Advance the simulation by `dt_s` (rounded to whole 8 kHz steps).
    pub fn advance(&mut self, dt_s: f64) {
        let steps = libm::round(dt_s * JR3_RATE_HZ).max(0.0) as u64;
        for _ in 0..steps {
            self.step();
        }
    }

    fn step(&mut self) {
        let dt = 1.0 / JR3_RATE_HZ;
        self.update_world();
        self.update_motor_torque(dt);
        let (q0, qd0) = (self.q, self.qd);
        // Classic RK4 on (q, qd); external and motor torques held over the step.
        let k1v = qd0;
        let k1a = self.accelerations(&q0, &qd0);
        let k2v = qd0 + k1a * (dt / 2.0);
        let k2a = self.accelerations(&(q0 + k1v * (dt / 2.0)), &k2v);
        let k3v = qd0 + k2a * (dt / 2.0);
        let k3a = self.accelerations(&(q0 + k2v * (dt / 2.0)), &k3v);
        let k4v = qd0 + k3a * dt;
        let k4a = self.accelerations(&(q0 + k3v * dt), &k4v);
        self.qdd = k1a;
        // The sensor samples the state at the start of the step with its acceleration.
        self.sample_sensor();
        self.q = q0 + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
        self.qd = qd0 + (k1a + k2a * 2.0 + k3a * 2.0 + k4a) * (dt / 6.0);
        self.t_s += dt;
    }

    fn friction(&self, qd: &JointVector<N>) -> JointVector<N> {
        let mut f = JointVector::<N>::zeros();
        if !self.cfg.friction {
            return f;
        }
        let eps = self.cfg.coulomb_smoothing_rad_s.max(1e-9);
        for (i, j) in self.cfg.chain.joints().iter().enumerate() {
            f[i] = j.friction.viscous * qd[i] + j.friction.coulomb * libm::tanh(qd[i] / eps);
        }
        f
    }

    /// Forward dynamics with rotor inertias: `(M + diag(I_r)) qdd = tau - f - b(q, qd, ext)`.
    fn accelerations(&self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        let base = self.cfg.world.base_motion(self.t_s);
        let zero = JointVector::<N>::zeros();
        let bias = self.wet.inverse_dynamics(q, qd, &zero, &base, Some(&self.ext)).torque;
        let mut m: SMatrix<f64, N, N> = self.wet.mass_matrix(q);
        for i in 0..N {
            m[(i, i)] += if i < self.wet.dof() { self.cfg.motors[i].rotor_inertia } else { 1.0 };
        }
        // The current loop delivers `torque`; the back-EMF limits it at the present speed.
        let applied = JointVector::<N>::from_fn(|i, _| {
            if i < self.wet.dof() { self.cfg.motors[i].available(self.torque[i], qd[i]) } else { 0.0 }
        });
        let rhs = applied - self.friction(qd) - bias;
        match nalgebra::Cholesky::new(m) {
            Some(c) => c.solve(&rhs),
            // A plant with massless links and rotors is a configuration error; hold still
            // rather than integrate NaN.
            None => zero,
        }
    }

    fn update_motor_torque(&mut self, dt: f64) {
        let drive_ok = self.enabled && !self.fault_active(|f| matches!(f, Fault::DriveFault));
        for i in 0..self.wet.dof() {
            let m = &self.cfg.motors[i];
            let target = if drive_ok { m.drive.torque_for_volts(self.volts[i]) } else { 0.0 };
            let alpha = 1.0 - libm::exp(-dt / m.time_constant_s.max(1e-9));
            self.torque[i] += (target - self.torque[i]) * alpha;
        }
    }

    /// External wrenches on each link from the world at the present state (link frames).
    fn update_world(&mut self) {
        let t = self.t_s;
        let chain = &self.cfg.chain;
        let world = &self.cfg.world;
        let base = world.base_motion(t);
        let poses = chain.link_poses(&self.q);
        let mut ext = [Wrench::zeros(); N];
        let mut push = |link: usize, point: &Vec3, force_base: &Vec3| {
            if link < chain.dof() {
                let f_link = poses[link].rotation.inverse() * force_base;
                ext[link] += point_wrench(point, &f_link);
            }
        };
        let velocity = |link: usize, point: &Vec3| -> Vec3 {
            chain
                .point_jacobian(&self.q, link, point)
                .map_or(Vec3::zeros(), |j| (j * self.qd).fixed_rows::<3>(0).into())
        };
        let position = |link: usize, point: &Vec3| -> Vec3 {
            poses.get(link).map_or(Vec3::zeros(), |p| (p * nalgebra::Point3::from(*point)).coords)
        };
        for f in world.forces.iter().flatten() {
            let s = f.profile(t);
            if s != 0.0 {
                push(f.link, &f.point_link, &(f.force_base * s));
            }
        }
        for o in world.obstacles.iter().flatten() {
            let p = position(o.link, &o.point_link);
            let v = velocity(o.link, &o.point_link);
            push(o.link, &o.point_link, &o.force(&p, &v));
        }
        if let Some(c) = &world.cable {
            push(c.link, &c.point_link, &c.force(&position(c.link, &c.point_link)));
        }
        if let Some(w) = &world.water {
            for (i, h) in w.links.iter().enumerate().take(chain.dof()) {
                // Buoyancy, and cancel the weight of the added mass (gravity is folded into
                // the base acceleration for every kilogram of the wet chain).
                let lift = -base.gravity * (w.density * h.volume_m3 + h.added_mass_kg);
                let v = velocity(i, &h.centre_link);
                let drag = -v * (0.5 * w.density * h.drag_area_m2 * v.norm());
                push(i, &h.centre_link, &(lift + drag));
            }
        }
        self.ext = ext;
    }

    /// The noise-free reading: the load on the sensor (minus the base wrench), in the sensor
    /// frame, plus bias.
    fn ideal_reading(&mut self) -> [f64; 6] {
        let base = self.cfg.world.base_motion(self.t_s);
        let id = self.wet.inverse_dynamics(&self.q, &self.qd, &self.qdd, &base, Some(&self.ext));
        self.true_base_wrench = id.base_wrench;
        let load = wrench_to_frame(&(-id.base_wrench), &self.cfg.sensor.sensor_in_base);
        core::array::from_fn(|k| load[k] + self.cfg.sensor.bias[k])
    }

    fn sample_sensor(&mut self) {
        if self.fault_active(|f| matches!(f, Fault::SensorStuck)) {
            return;
        }
        let mut x = self.ideal_reading();
        let s = self.cfg.sensor;
        for (k, v) in x.iter_mut().enumerate() {
            *v += s.noise_std[k] * self.rng.normal();
        }
        if let Some(m) = self.active_faults().find_map(|f| match f {
            Fault::SensorSpike { magnitude } => Some(magnitude),
            _ => None,
        }) {
            x.iter_mut().for_each(|v| *v += m);
        }
        for f in self.active_faults() {
            if let Fault::SensorSaturation { axis } = f
                && axis < 6
            {
                x[axis] = 2.0 * s.full_scale[axis];
            }
        }
        let mut sat = AxisMask::NONE;
        for (k, v) in x.iter_mut().enumerate() {
            if v.abs() >= s.full_scale[k] {
                sat = sat.with(k);
                *v = v.clamp(-s.full_scale[k], s.full_scale[k]);
            }
        }
        self.raw_saturated = sat;
        self.cascade.push(&x);
        self.counter = self.counter.wrapping_add(1);
    }

    fn read_sensor(&mut self) -> Result<WrenchSample, SimError> {
        if self.fault_active(|f| matches!(f, Fault::SensorDropout)) {
            return Err(SimError::Dropout);
        }
        if self.last_read_counter == Some(self.counter) {
            self.same_counter_reads += 1;
            if self.same_counter_reads > self.cfg.stale_reads {
                return Err(SimError::Stale);
            }
        } else {
            self.same_counter_reads = 0;
        }
        self.last_read_counter = Some(self.counter);
        let out = self.cascade.output(self.filter);
        let mut wrench = core::array::from_fn(|k| out[k] - self.offsets[k]);
        if self.fault_active(|f| matches!(f, Fault::SensorNan)) {
            wrench = [f64::NAN; 6];
        }
        Ok(WrenchSample {
            wrench_sensor: wrench,
            counter: self.counter,
            status: SensorStatus { saturated: self.raw_saturated, ..SensorStatus::default() },
        })
    }

    fn encoder_counts(&self) -> [i64; N] {
        let mut c: [i64; N] = core::array::from_fn(|i| self.cfg.encoders[i].counts(self.q[i]));
        for f in self.active_faults() {
            if let Fault::EncoderGlitch { joint, counts } = f
                && joint < N
            {
                c[joint] += counts;
            }
        }
        c
    }

    fn command(&mut self, volts: &[f64; N]) -> Result<JointMask, SimError> {
        if self.fault_active(|f| matches!(f, Fault::DriveFault)) {
            self.volts = [0.0; N];
            return Err(SimError::DriveFault);
        }
        if !self.enabled {
            return Err(SimError::NotEnabled);
        }
        if volts.iter().any(|v| !v.is_finite()) {
            self.volts = [0.0; N];
            return Err(SimError::NotFinite);
        }
        let mut clamped = JointMask::NONE;
        for i in 0..N {
            let lim = self.cfg.motors[i].drive.volt_limit;
            if volts[i].abs() > lim {
                clamped = clamped.with(i);
            }
            self.volts[i] = volts[i].clamp(-lim, lim);
        }
        Ok(clamped)
    }

    /// The three device handles of a simulator kept in a `RefCell`.
    pub fn handles(cell: &RefCell<SimArm<N>>) -> (SimSensor<'_, N>, SimEncoders<'_, N>, SimDrives<'_, N>) {
        let (scales, filter) = {
            let arm = cell.borrow();
            (arm.cfg.encoders, arm.filter)
        };
        (SimSensor { arm: cell, filter }, SimEncoders { arm: cell, scales }, SimDrives { arm: cell })
    }
}

/// The simulated JR3.
#[derive(Debug)]
pub struct SimSensor<'a, const N: usize> {
    arm: &'a RefCell<SimArm<N>>,
    filter: FilterStage,
}

/// The simulated encoders.
#[derive(Debug)]
pub struct SimEncoders<'a, const N: usize> {
    arm: &'a RefCell<SimArm<N>>,
    scales: [EncoderScale; N],
}

/// The simulated drives.
#[derive(Debug)]
pub struct SimDrives<'a, const N: usize> {
    arm: &'a RefCell<SimArm<N>>,
}

impl<'a, const N: usize> SimEncoders<'a, N> {
    /// The same encoders read with other scales: what the software believes about sign,
    /// zero and resolution (the runtime's calibration), while the simulated hardware keeps
    /// counting with [`SimConfig::encoders`]. A calibration that differs from the hardware
    /// then shows as wrong joint angles, as it would on the real arm.
    #[must_use]
    pub fn with_scales(self, scales: [EncoderScale; N]) -> Self {
        Self { scales, ..self }
    }
}

impl<const N: usize> ErrorType for SimSensor<'_, N> {
    type Error = SimError;
}
impl<const N: usize> ErrorType for SimEncoders<'_, N> {
    type Error = SimError;
}
impl<const N: usize> ErrorType for SimDrives<'_, N> {
    type Error = SimError;
}

impl<const N: usize> ForceTorqueSensor for SimSensor<'_, N> {
    fn read_wrench(&mut self) -> Result<WrenchSample, SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.read_sensor()
    }

    fn tare(&mut self) -> Result<(), SimError> {
        let mut arm = self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?;
        if arm.fault_active(|f| matches!(f, Fault::SensorDropout)) {
            return Err(SimError::Dropout);
        }
        arm.offsets = arm.cascade.output(arm.filter);
        Ok(())
    }

    fn set_filter(&mut self, stage: FilterStage) -> Result<(), SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.filter = stage;
        self.filter = stage;
        Ok(())
    }

    fn filter(&self) -> FilterStage {
        self.filter
    }
}

impl<const N: usize> Encoders<N> for SimEncoders<'_, N> {
    fn read_counts(&mut self) -> Result<[i64; N], SimError> {
        Ok(self.arm.try_borrow().map_err(|_| SimError::Busy)?.encoder_counts())
    }

    fn scales(&self) -> &[EncoderScale; N] {
        &self.scales
    }
}

impl<const N: usize> MotorDrives<N> for SimDrives<'_, N> {
    fn enable(&mut self) -> Result<(), SimError> {
        let mut arm = self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?;
        if arm.fault_active(|f| matches!(f, Fault::DriveFault)) {
            return Err(SimError::DriveFault);
        }
        arm.volts = [0.0; N];
        arm.enabled = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), SimError> {
        let mut arm = self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?;
        arm.volts = [0.0; N];
        arm.enabled = false;
        Ok(())
    }

    fn safe_stop(&mut self) {
        if let Ok(mut arm) = self.arm.try_borrow_mut() {
            arm.volts = [0.0; N];
            arm.enabled = false;
        }
    }

    fn is_enabled(&self) -> bool {
        self.arm.try_borrow().map(|a| a.enabled).unwrap_or(false)
    }

    fn command_volts(&mut self, volts: &[f64; N]) -> Result<JointMask, SimError> {
        self.arm.try_borrow_mut().map_err(|_| SimError::Busy)?.command(volts)
    }
}
