//! The plant: the arm's state and its integration, the drives' current loops, the world's
//! forces and the JR3's sampling, one 8 kHz step at a time.

use super::error::SimError;
use super::faults::{self, Fault};
use super::filter::{JR3_RATE_HZ, Jr3Cascade};
use super::models::{JointEffects, SimConfig};
use super::world::World;
use crate::drive::{JointMask, clamp_volts};
use crate::ft::{AxisMask, FilterStage, SensorStatus, StaleWatch, WrenchSample};
use kraken_dynamics::{BaseMotion, JointVector, RigidInertia, Vec3, Wrench, point_wrench, wrench_to_frame};
use kraken_rng::Rng;
use nalgebra::SMatrix;

/// The simulated arm (see the [module docs](super)).
#[derive(Clone, Debug)]
pub struct SimArm<const N: usize> {
    cfg: SimConfig<N>,
    t_s: f64,
    q: JointVector<N>,
    qd: JointVector<N>,
    qdd: JointVector<N>,
    torque: JointVector<N>,
    volts: [f64; N],
    enabled: bool,
    /// The brakes hold the joints.
    braked: bool,
    /// The E-stop button as the runtime pressed it ([`SimArm::set_estop`]).
    estop_button: bool,
    /// 8 kHz steps since the last command reached the enabled drives.
    steps_since_command: u64,
    /// The watchdog fired since the last enable.
    watchdog_fired: bool,
    /// The watchdog fired and no command has reported it yet (the driver still believes
    /// the drives enabled, as the Q8's does).
    expiry_unseen: bool,
    ext: [Wrench; N],
    /// The sum of the world's forces on the arm at the last step (base frame, N).
    ext_force_base: Vec3,
    true_base_wrench: Wrench,
    cascade: Jr3Cascade,
    raw_saturated: AxisMask,
    counter: u16,
    rng: Rng,
    offsets: [f64; 6],
    filter: FilterStage,
    /// Reads that found the sample counter unchanged.
    stale: StaleWatch,
    /// The last link as configured, before any payload.
    unloaded_last: RigidInertia,
}

impl<const N: usize> SimArm<N> {
    /// A simulator at rest at `cfg.initial_q`, drives disabled (brakes applied if the arm has
    /// them), sensor on F2.
    pub fn new(cfg: SimConfig<N>) -> Self {
        let unloaded_last = cfg.chain.links().last().map_or(RigidInertia::ZERO, |l| l.inertia);
        let mut q = JointVector::<N>::zeros();
        for (i, v) in cfg.initial_q.iter().enumerate() {
            q[i] = *v;
        }
        let mut arm = Self {
            unloaded_last,
            t_s: 0.0,
            q,
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
            torque: JointVector::zeros(),
            volts: [0.0; N],
            enabled: false,
            braked: cfg.brakes,
            estop_button: false,
            steps_since_command: 0,
            watchdog_fired: false,
            expiry_unseen: false,
            ext: [Wrench::zeros(); N],
            ext_force_base: Vec3::zeros(),
            true_base_wrench: Wrench::zeros(),
            cascade: Jr3Cascade::new([0.0; 6]),
            raw_saturated: AxisMask::NONE,
            counter: 0,
            rng: Rng::new(cfg.seed),
            offsets: [0.0; 6],
            filter: FilterStage::F2,
            stale: StaleWatch::new(),
            cfg,
        };
        // Start the sensor settled at the resting reading (no filter start-up transient).
        arm.update_world();
        arm.qdd = arm.accelerations(&arm.q.clone(), &arm.qd.clone());
        let reading = arm.ideal_reading();
        arm.cascade = Jr3Cascade::new(reading);
        arm
    }

    /// The arm picks up `payload` (its inertia in the last link's frame) from now on, in
    /// place of any it held: its weight and inertia load the joints and the base sensor as
    /// the links' own do. [`RigidInertia::ZERO`] puts it down. (A chain without joints
    /// has no link to hold it: nothing changes.)
    ///
    /// # Errors
    /// [`SimError::NotFinite`] for a payload that is not finite; nothing changes then.
    pub fn set_payload(&mut self, payload: RigidInertia) -> Result<(), SimError> {
        let Some(last) = self.cfg.chain.dof().checked_sub(1) else { return Ok(()) };
        let loaded = self.unloaded_last.combined(&payload);
        self.cfg.chain.set_link_inertia(last, loaded).map_err(|_| SimError::NotFinite)
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig<N> {
        &self.cfg
    }

    /// The world, to script it while running (a push that starts now, an obstacle moved).
    pub fn world_mut(&mut self) -> &mut World {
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

    /// The sum of the forces the world applies to the arm at the last step (scripted
    /// pushes, obstacles, the cable), base frame (N): what an estimate of the external force
    /// should find.
    pub fn external_force(&self) -> Vec3 {
        self.ext_force_base
    }

    /// The drive-enable output: true while the amplifiers are enabled (off at once when
    /// the watchdog fires).
    pub fn enable_output(&self) -> bool {
        self.enabled
    }

    /// True while the brakes hold the joints (always false for an arm without brakes,
    /// [`SimConfig::brakes`]).
    pub fn brakes_engaged(&self) -> bool {
        self.braked
    }

    /// True while the E-stop is pressed: by [`SimArm::set_estop`] or a [`Fault::EStop`].
    pub fn estop_pressed(&self) -> bool {
        self.estop_button || self.fault_active(|f| matches!(f, Fault::EStop))
    }

    /// Press (`true`) or release the E-stop button.
    pub fn set_estop(&mut self, pressed: bool) {
        self.estop_button = pressed;
    }

    /// True if the drives' watchdog has fired since they were last enabled.
    pub fn watchdog_expired(&self) -> bool {
        self.watchdog_fired
    }

    /// Set the joint state directly (tests, initial conditions). While the brakes are
    /// applied the next step zeroes the rates again.
    pub fn set_state(&mut self, q: &JointVector<N>, qd: &JointVector<N>) {
        self.q = *q;
        self.qd = *qd;
    }

    /// Kinetic plus potential energy of links and rotors (J), for a fixed base; in water
    /// with the added mass's kinetic energy (still water) and buoyancy's potential; with a
    /// truth's drive ripple, its potential.
    pub fn mechanical_energy(&self) -> f64 {
        let g = self.cfg.world.base_motion(self.t_s).gravity;
        let rotors: f64 = self
            .cfg
            .motors
            .iter()
            .enumerate()
            .map(|(i, m)| 0.5 * m.rotor_inertia * self.qd[i] * self.qd[i])
            .sum();
        let ripple: f64 =
            (0..self.cfg.chain.dof()).map(|i| self.cfg.joint_effects[i].ripple_energy(self.q[i])).sum();
        self.cfg.chain.kinetic_energy(&self.q, &self.qd, &BaseMotion::ZERO)
            + rotors
            + self.cfg.chain.potential_energy(&self.q, &g)
            + ripple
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
        faults::active_at(&self.cfg.faults, self.t_s)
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
        self.watch_commands();
        self.update_world();
        self.update_motor_torque(dt);
        if self.braked {
            // Locked joints: the brakes take any load (no slip modelled), the rates are zero
            // and the motor torque goes into the brakes. The sensor still sees the arm's
            // weight and the world's forces through the locked chain.
            self.qd = JointVector::zeros();
            self.qdd = JointVector::zeros();
            self.sample_sensor();
            self.t_s += dt;
            return;
        }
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

    /// The drives' watchdog, at the start of each step: enabled drives without a command for
    /// [`SimConfig::watchdog_timeout_s`] (rounded up to whole steps) disable themselves and
    /// apply the brakes before this step integrates. A NaN timeout fires at once.
    fn watch_commands(&mut self) {
        if !self.enabled {
            return;
        }
        // The tolerance keeps 6 ms at 48 steps (0.006 * 8000 is not exactly 48 in binary).
        let limit_steps = libm::ceil(self.cfg.watchdog_timeout_s * JR3_RATE_HZ - 1e-9);
        let within = (self.steps_since_command as f64) < limit_steps;
        if !within {
            self.disable_drives();
            self.watchdog_fired = true;
            self.expiry_unseen = true;
        }
        self.steps_since_command = self.steps_since_command.saturating_add(1);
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

    /// The joints' effects beyond the chain's friction (a truth's Stribeck rise, with
    /// friction on, and its ripple); zero for the model's arm.
    fn joint_effects(&self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        let eps = self.cfg.coulomb_smoothing_rad_s.max(1e-9);
        let e = &self.cfg.joint_effects;
        JointVector::<N>::from_fn(|i, _| {
            if i >= self.cfg.chain.dof() {
                return 0.0;
            }
            let stribeck = if self.cfg.friction { e[i].stribeck(qd[i], eps) } else { 0.0 };
            stribeck + e[i].ripple(q[i])
        })
    }

    /// Forward dynamics with rotor inertias: `(M + diag(I_r)) qdd = tau - f - b(q, qd, ext)`.
    fn accelerations(&self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        let base = self.cfg.world.base_motion(self.t_s);
        let zero = JointVector::<N>::zeros();
        let bias = self.cfg.chain.inverse_dynamics(q, qd, &zero, &base, Some(&self.ext)).torque;
        let mut m: SMatrix<f64, N, N> = self.cfg.chain.mass_matrix(q);
        for i in 0..N {
            m[(i, i)] += if i < self.cfg.chain.dof() { self.cfg.motors[i].rotor_inertia } else { 1.0 };
        }
        // The current loop delivers `torque`; the back-EMF limits it at the present speed.
        let applied = JointVector::<N>::from_fn(|i, _| {
            if i < self.cfg.chain.dof() { self.cfg.motors[i].available(self.torque[i], qd[i]) } else { 0.0 }
        });
        let mut rhs = applied - self.friction(qd) - bias;
        if self.cfg.joint_effects != [JointEffects::NONE; N] {
            rhs -= self.joint_effects(q, qd);
        }
        match nalgebra::Cholesky::new(m) {
            Some(c) => c.solve(&rhs),
            // A plant with massless links and rotors is a configuration error; hold still
            // rather than integrate NaN.
            None => zero,
        }
    }

    /// The current loops follow the command with their lag while the drive works; a disabled
    /// or faulted amplifier's output stage is off and delivers no torque at once.
    fn update_motor_torque(&mut self, dt: f64) {
        let drive_ok = self.enabled && !self.fault_active(|f| matches!(f, Fault::DriveFault));
        if !drive_ok {
            self.torque = JointVector::zeros();
            return;
        }
        for i in 0..self.cfg.chain.dof() {
            let m = &self.cfg.motors[i];
            let target = m.drive.torque_for_volts(self.volts[i]);
            let alpha = 1.0 - libm::exp(-dt / m.time_constant_s.max(1e-9));
            self.torque[i] += (target - self.torque[i]) * alpha;
        }
    }

    /// External wrenches on each link from the world at the present state (link frames).
    fn update_world(&mut self) {
        let t = self.t_s;
        let chain = &self.cfg.chain;
        let world = &self.cfg.world;
        let poses = chain.link_poses(&self.q);
        let mut ext = [Wrench::zeros(); N];
        let mut total = Vec3::zeros();
        let mut push = |link: usize, point: &Vec3, force_base: &Vec3| {
            if link < chain.dof() {
                let f_link = poses[link].rotation.inverse() * force_base;
                ext[link] += point_wrench(point, &f_link);
                total += force_base;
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
        self.ext = ext;
        self.ext_force_base = total;
    }

    /// The noise-free reading: the load on the sensor (minus the base wrench), in the sensor
    /// frame, plus bias.
    fn ideal_reading(&mut self) -> [f64; 6] {
        let base = self.cfg.world.base_motion(self.t_s);
        let id = self.cfg.chain.inverse_dynamics(&self.q, &self.qd, &self.qdd, &base, Some(&self.ext));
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

    pub(super) fn read_sensor(&mut self) -> Result<WrenchSample, SimError> {
        if self.fault_active(|f| matches!(f, Fault::SensorDropout)) {
            return Err(SimError::Dropout);
        }
        self.stale.note(self.counter, self.cfg.stale_reads).map_err(|_| SimError::Stale)?;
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

    pub(super) fn encoder_counts(&self) -> [i64; N] {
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

    pub(super) fn command(&mut self, volts: &[f64; N]) -> Result<JointMask, SimError> {
        if self.fault_active(|f| matches!(f, Fault::DriveFault)) {
            self.volts = [0.0; N];
            return Err(SimError::DriveFault);
        }
        if self.expiry_unseen {
            self.expiry_unseen = false;
            return Err(SimError::WatchdogExpired);
        }
        if !self.enabled {
            return Err(SimError::NotEnabled);
        }
        // Only a healthy command refreshes the watchdog (as on the Q8): a refused value sets
        // 0 V and lets it run on.
        let limits = core::array::from_fn(|i| self.cfg.motors[i].drive.volt_limit);
        match clamp_volts(volts, &limits) {
            Ok((volts, clamped)) => {
                self.steps_since_command = 0;
                self.volts = volts;
                Ok(clamped)
            }
            Err(_) => {
                self.volts = [0.0; N];
                Err(SimError::NotFinite)
            }
        }
    }

    /// The filter stage the sensor reports.
    pub(super) fn sensor_filter(&self) -> FilterStage {
        self.filter
    }

    /// Report `stage` from now on.
    pub(super) fn set_sensor_filter(&mut self, stage: FilterStage) {
        self.filter = stage;
    }

    /// Zero the sensor at its present output.
    pub(super) fn tare_sensor(&mut self) -> Result<(), SimError> {
        if self.fault_active(|f| matches!(f, Fault::SensorDropout)) {
            return Err(SimError::Dropout);
        }
        self.offsets = self.cascade.output(self.filter);
        Ok(())
    }

    /// Enable the drives at 0 V (the enable output on, then the brakes released, within the
    /// same instant), the watchdog restarted, unless they are faulted.
    pub(super) fn enable_drives(&mut self) -> Result<(), SimError> {
        if self.fault_active(|f| matches!(f, Fault::DriveFault)) {
            return Err(SimError::DriveFault);
        }
        self.volts = [0.0; N];
        self.enabled = true;
        self.braked = false;
        self.steps_since_command = 0;
        self.watchdog_fired = false;
        self.expiry_unseen = false;
        Ok(())
    }

    /// 0 V on every drive, the enable output off, the brakes applied (if any).
    pub(super) fn disable_drives(&mut self) {
        self.volts = [0.0; N];
        self.enabled = false;
        self.braked = self.cfg.brakes;
        self.expiry_unseen = false;
    }

    /// True while the driver holds the drives enabled: also after a watchdog expiry until a
    /// command reports it ([`MotorDrives::is_enabled`](crate::MotorDrives::is_enabled)).
    pub(super) fn drives_enabled(&self) -> bool {
        self.enabled || self.expiry_unseen
    }
}
