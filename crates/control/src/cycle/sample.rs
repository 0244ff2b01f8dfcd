//! What one cycle measures and reports: the telemetry sample, the readings of the joints,
//! the base sensor and the IMU, the external wrench and the contact.

use super::{Controller, Phase};
use crate::contact::{Contact, ContactState};
use crate::external::ExternalEstimate;
use crate::safety::{Fault, FaultSet, StopCategory};
use kraken_dynamics::{BaseMotion, CycleKinematics, JointVector, Vec3, Wrench};
use kraken_hal::imu::ImuSample;
use kraken_hal::{Encoders, Error, ErrorKind, ForceTorqueSensor};

/// Everything one cycle saw and did: the telemetry sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleSample<const N: usize> {
    /// Controller time (s).
    pub time_s: f64,
    /// Measured joint positions (rad).
    pub q: [f64; N],
    /// Estimated rates (rad/s).
    pub qd: [f64; N],
    /// Estimated accelerations (rad/s²).
    pub qdd: [f64; N],
    /// Commanded positions (rad).
    pub q_cmd: [f64; N],
    /// Torques asked of the drives (N·m).
    pub torque_cmd: [f64; N],
    /// Volts sent.
    pub volts: [f64; N],
    /// Raw sensor reading (load on the sensor, sensor frame).
    pub wrench_raw: [f64; 6],
    /// Estimated external wrench on the arm (base frame, about its origin).
    pub wrench_ext: [f64; 6],
    /// Estimated tool force (base frame, N).
    pub tool_force: [f64; 3],
    /// Share of the external wrench a tool force cannot explain.
    pub unexplained: f64,
    /// Sensor sample counter.
    pub sensor_counter: u16,
    /// Phase.
    pub phase: Phase,
    /// Latched faults.
    pub faults: FaultSet,
    /// The stop carried out (in the fault phase).
    pub stop: Option<StopCategory>,
    /// Joints held at a soft limit this cycle, bit `j` for joint `j`.
    pub soft_limited: u32,
    /// The manipulability of the tool's controlled directions at the measured joints
    /// ([`crate::cartesian::task_manipulability`]): zero at a singularity (m³ and rad³ for
    /// the pose; m², m³ for the position of an arm of 2, 3 or more joints).
    pub manipulability: f64,
    /// Where the arm is touched ([`Controller::set_surface`]): located from the external
    /// wrench low-passed like the tool force, in ready and running.
    pub contact: Contact,
    /// The base's motion and gravity in the model the cycle subtracted: the configured
    /// gravity on a fixed base, the IMU's estimate on a moving one
    /// ([`Controller::step_on_moving_base`]; the last good estimate after it was lost).
    pub base: BaseMotion,
    /// The rest point of the Cartesian spring at the anchor, base frame (m): where the
    /// trajectory puts the anchor, under Cartesian admittance and impedance; NaN in the other
    /// modes (joint admittance's springs are per joint) and when not running.
    pub equilibrium: [f64; 3],
}

/// What the cycle saw of the arm's surroundings, for the law: the located contact and the
/// external wrench low-passed (base frame, about its origin).
#[derive(Clone, Copy, Debug)]
pub(super) struct Interaction {
    pub(super) contact: Contact,
    pub(super) wrench: Wrench,
}

/// One cycle's force/torque reading.
#[derive(Clone, Copy, Debug)]
pub(super) struct SensorReading {
    /// The raw reading (load on the sensor, sensor frame); zeros without a sample.
    pub(super) wrench: [f64; 6],
    /// The sensor's sample counter.
    pub(super) counter: u16,
    /// Finite and without a fault flag: the estimate and the tare may use it.
    pub(super) usable: bool,
}

impl<const N: usize> Controller<N> {
    /// The base's motion from the IMU's sample, if the base moves.
    pub(super) fn read_base(&mut self, imu: Option<&mut dyn FnMut() -> Result<ImuSample, ErrorKind>>) {
        let Some(read) = imu else { return };
        match self.base_filter.update(read()) {
            Ok(m) => self.base = m,
            Err(e) => self.trip_caused(Fault::BaseMotionLost, None, Some(e.kind())),
        }
    }

    /// The encoders: finite, no jump larger than `max_encoder_step_rad`, into both
    /// trackers. `None` when there is no usable reading this cycle (the fault is tripped).
    pub(super) fn read_joints<E: Encoders<N>>(&mut self, encoders: &mut E) -> Option<[f64; N]> {
        let measured = match encoders.read_positions_rad() {
            Ok(q) if q.iter().all(|v| v.is_finite()) => Some(q),
            Ok(_) => {
                self.trip(Fault::NotFinite, None);
                None
            }
            Err(e) => {
                self.trip_caused(Fault::EncoderFault, None, Some(e.kind()));
                None
            }
        };
        if let (Some(q), Some(last)) = (measured, self.last_q)
            && let Some(j) = (0..N).find(|&j| (q[j] - last[j]).abs() > self.cfg.max_encoder_step_rad)
        {
            self.trip(Fault::EncoderJump, Some(j));
        }
        if let Some(q) = measured {
            self.last_q = Some(q);
            self.estimator.update(&q);
            self.model_estimator.update(&q);
        }
        measured
    }

    /// The force/torque sensor: a finite, plausible reading without a fault flag is
    /// usable; anything else trips its fault (the position loop stays sound: a held fault).
    pub(super) fn read_sensor<S: ForceTorqueSensor>(&mut self, sensor: &mut S) -> SensorReading {
        let mut reading = SensorReading { wrench: [0.0; 6], counter: 0, usable: false };
        // The step is checked between consecutive usable readings only, from the tare on
        // (the first reading after power-up or a gap has nothing to step from).
        let previous = self.last_wrench.take();
        match sensor.read_wrench() {
            Ok(s) => {
                reading.wrench = s.wrench_sensor;
                reading.counter = s.counter;
                if !reading.wrench.iter().all(|v| v.is_finite()) {
                    self.trip(Fault::SensorFault, None);
                } else {
                    match s.status.fault() {
                        None => match self.implausible_axis(&reading.wrench, previous) {
                            None => {
                                reading.usable = true;
                                if self.phase != Phase::Init {
                                    self.last_wrench = Some(reading.wrench);
                                }
                            }
                            Some(k) => self.trip(Fault::SensorImplausible, Some(k)),
                        },
                        Some(ErrorKind::Saturated) => {
                            self.trip_caused(Fault::SensorSaturated, None, Some(ErrorKind::Saturated));
                        }
                        Some(kind) => self.trip_caused(Fault::SensorFault, None, Some(kind)),
                    }
                }
            }
            Err(e) => {
                let f = if e.kind() == ErrorKind::Stale { Fault::SensorStale } else { Fault::SensorFault };
                self.trip_caused(f, None, Some(e.kind()));
                if e.kind() == ErrorKind::NotReady {
                    // The sensor is (re)starting: on the JR3 after a watchdog or with a new
                    // head, its zero and calibration are read again. The tare's bias is no
                    // longer the sensor's: the clear re-tares.
                    self.tared = false;
                }
            }
        }
        reading
    }

    /// The external wrench once tared (zero before and without a usable reading), its tool
    /// force and joint torques low-passed, and the collision reflex (ready and running).
    pub(super) fn estimate_external(
        &mut self,
        reading: &SensorReading,
        kin: &CycleKinematics<N>,
    ) -> ExternalEstimate<N> {
        if !(reading.usable && matches!(self.phase, Phase::Ready | Phase::Running(_))) {
            if let Some(r) = &mut self.replica {
                r.unprime();
            }
            return ExternalEstimate {
                wrench_base: Wrench::zeros(),
                tool_force: Vec3::zeros(),
                tau_ext: JointVector::zeros(),
                unexplained: 0.0,
                model_torque: JointVector::zeros(),
            };
        }
        let m = self.model_estimator.state();
        let (mqd, mqdd) = (JointVector::from(m.qd), JointVector::from(m.qdd));
        // At the measured joints, from the cycle's joint transforms.
        let model = self.chain.inverse_dynamics_in(kin, &mqd, &mqdd, &self.base, None);
        let seen = match &mut self.replica {
            Some(r) => r.filter(&model.base_wrench),
            None => model.base_wrench,
        };
        let mut e = self.external.compare(&seen, &model.torque, &kin.tool, &reading.wrench);
        let f = self.force_filter.update(&[e.tool_force.x, e.tool_force.y, e.tool_force.z]);
        e.tool_force = Vec3::from(f);
        e.tau_ext = JointVector::from(self.torque_filter.update(&core::array::from_fn(|j| e.tau_ext[j])));
        e
    }

    /// The contact of this cycle's external wrench (and joint torques, when configured),
    /// low-passed; none before the tare, in a fault, and without a surface.
    pub(super) fn locate_contact(&mut self, q: &JointVector<N>, est: &ExternalEstimate<N>) -> Interaction {
        let w = self.contact_filter.update(&core::array::from_fn(|k| est.wrench_base[k]));
        let live = matches!(self.phase, Phase::Ready | Phase::Running(_));
        let tau = (live && self.cfg.contact_joint_torques).then(|| {
            let t = est.model_torque - self.last_torque;
            JointVector::from(self.contact_torque_filter.update(&core::array::from_fn(|j| t[j])))
        });
        let contact = match &self.locator {
            Some(locator) if live => locator.locate(&self.chain, q, &Wrench::from(w), tau.as_ref()),
            Some(_) => Contact::none(ContactState::NoForce, Vec3::zeros(), f64::NAN),
            None => Contact::none(ContactState::NoSurface, Vec3::zeros(), f64::NAN),
        };
        Interaction { contact, wrench: Wrench::from(w) }
    }
}
