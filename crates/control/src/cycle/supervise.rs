//! The supervisor's checks of each cycle, the faults they trip, and the phase changes the
//! measurements drive (init to tare, the tare's average to ready).

use super::sample::SensorReading;
use super::{Controller, Mode, Phase};
use crate::contact::Contact;
use crate::external::ExternalEstimate;
use crate::safety::{Fault, StopCategory};
use crate::stop::Stop;
use kraken_dynamics::{JointVector, Wrench};
use kraken_hal::{Error, ErrorKind, MotorDrives};

impl<const N: usize> Controller<N> {
    pub(super) fn trip(&mut self, fault: Fault, index: Option<usize>) {
        self.trip_caused(fault, index, None);
    }

    /// A fault a device's error caused, its [`ErrorKind`] kept in the record. The first
    /// fault begins its stop; a later one escalates it if its category is stricter.
    pub(super) fn trip_caused(&mut self, fault: Fault, index: Option<usize>, cause: Option<ErrorKind>) {
        self.supervisor.trip_caused(fault, index.map(|i| i as u8), self.time_s, cause);
        let category = match (fault, self.cfg.heartbeat) {
            (Fault::EStop, _) => self.cfg.estop_category,
            (Fault::OperatorLost, Some(h)) => h.category,
            _ => fault.stop_category(),
        };
        let st = self.estimator.state();
        match &mut self.stop {
            Some(stop) if self.phase == Phase::Fault => {
                stop.escalate(category, self.time_s, &st.q, &st.qd, &self.cfg.stop);
            }
            _ => {
                // Before the first reading (init) there is no motion to control: power off.
                let category = if self.last_q.is_none() { StopCategory::Stop0 } else { category };
                self.hold_here();
                self.stop = Some(Stop::new(category, self.time_s, &st.q, &st.qd, &self.cfg.stop));
                self.phase = Phase::Fault;
            }
        }
    }

    /// Lateness above half a period, more than `max_late_cycles` in a row, is an overrun.
    /// and so is one stall longer than `max_stall_periods`.
    pub(super) fn supervise_timing(&mut self, late_us: u32) {
        let late_s = f64::from(late_us) * 1e-6;
        if late_s > f64::from(self.cfg.max_stall_periods) * self.cfg.dt_s {
            self.trip(Fault::Overrun, None);
        }
        if late_s > self.cfg.dt_s / 2.0 {
            self.late_cycles += 1;
            if self.late_cycles > self.cfg.max_late_cycles {
                self.trip(Fault::Overrun, None);
            }
        } else {
            self.late_cycles = 0;
        }
    }

    /// Position and speed limits, in every phase once the joints have been read.
    pub(super) fn supervise_joint_limits(&mut self, q: &JointVector<N>, qd: &JointVector<N>) {
        if self.phase == Phase::Init {
            return;
        }
        for j in 0..self.chain.dof() {
            let limits = self.chain.joints()[j].limits;
            if q[j] < limits.lower || q[j] > limits.upper {
                self.trip(Fault::PositionLimit, Some(j));
            }
            if qd[j].abs() > limits.velocity {
                self.trip(Fault::VelocityLimit, Some(j));
            }
        }
    }

    /// The following error while the position loop runs (not in impedance, which has no
    /// position loop, nor with the power off): the arm must be near last cycle's command.
    pub(super) fn supervise_following(&mut self, q: &JointVector<N>) {
        let position_loop = match self.phase {
            Phase::Init => false,
            Phase::Running(mode) => mode != Mode::Impedance,
            Phase::Fault => self.stop_category().is_some_and(|c| c != StopCategory::Stop0),
            Phase::Tare | Phase::Ready => true,
        };
        if !position_loop {
            return;
        }
        if let Some(j) =
            (0..self.chain.dof()).find(|&j| (q[j] - self.q_cmd[j]).abs() > self.cfg.max_following_error_rad)
        {
            self.trip(Fault::FollowingError, Some(j));
        }
    }

    /// The E-stop input, every cycle in every phase: pressed trips the E-stop; a drive that
    /// cannot tell is a drive fault.
    pub(super) fn supervise_stop_input<D: MotorDrives<N>>(&mut self, drives: &mut D) {
        match drives.stop_input() {
            Ok(kraken_hal::StopInput::Released) => {}
            Ok(kraken_hal::StopInput::Pressed) => self.trip(Fault::EStop, None),
            Err(e) => self.trip_caused(Fault::DriveFault, None, Some(e.kind())),
        }
    }

    /// The operator's heartbeat, while a mode it started runs (and in the fault that
    /// followed, so a clear waits for the operator's return).
    pub(super) fn supervise_operator(&mut self) {
        if self.operator_armed && !self.operator_present() {
            self.trip(Fault::OperatorLost, None);
        }
    }

    /// A heartbeat younger than the configured timeout (false without a heartbeat setting).
    pub(super) fn operator_present(&self) -> bool {
        match (self.cfg.heartbeat, self.last_heartbeat_s) {
            (Some(h), Some(t)) => self.time_s - t <= h.timeout_s,
            _ => false,
        }
    }

    /// A finite reading beyond full scale, or a step between samples no load makes.
    pub(super) fn implausible_axis(&self, w: &[f64; 6], previous: Option<[f64; 6]>) -> Option<usize> {
        let beyond = (0..6).find(|&k| w[k].abs() > self.cfg.sensor_full_scale[k]);
        let jump =
            previous.and_then(|last| (0..6).find(|&k| (w[k] - last[k]).abs() > self.cfg.max_wrench_step[k]));
        beyond.or(jump)
    }

    /// The collision reflex wherever the tared estimate is live (holding in ready, and
    /// running; the estimate is zero elsewhere), naming the link hit when the contact is
    /// located.
    pub(super) fn collision_reflex(&mut self, est: &ExternalEstimate<N>, contact: &Contact) {
        if est.tool_force.norm() > self.cfg.collision_force_n {
            let link = contact.is_located().then_some(contact.link);
            self.trip(Fault::Collision, link);
        }
    }

    /// The phase changes the measurements drive: init -> tare once both devices read, and
    /// the tare's average (at rest only, restarted whenever a joint moves: the model's
    /// gravity reaction is subtracted, so any pose will do) -> ready.
    pub(super) fn advance_phase(
        &mut self,
        joints_read: bool,
        reading: &SensorReading,
        q: &[f64; N],
        qd: &JointVector<N>,
    ) {
        if self.phase == Phase::Init && joints_read && reading.usable {
            self.estimator.reset(q);
            self.model_estimator.reset(q);
            self.begin_tare();
        }
        if self.phase != Phase::Tare {
            return;
        }
        // The average restarts whenever a joint moves; the PD keeps holding where the tare
        // began (a set-point that followed the arm would let a falling arm fall).
        if !qd.iter().all(|v| v.abs() < self.cfg.tare_rest_rad_s) {
            self.tare_sum = [0.0; 6];
            self.tare_count = 0;
            return;
        }
        if !reading.usable {
            return;
        }
        if self.tare_skip > 0 {
            self.tare_skip -= 1;
            return;
        }
        // What the model leaves unexplained at this cycle's state: an arm at rest still
        // settles a little, and a heavy one's inertia shows in the base wrench.
        let m = self.model_estimator.state();
        let unexplained = self.external.unexplained(
            &self.chain,
            &JointVector::from(*q),
            &JointVector::from(m.qd),
            &JointVector::from(m.qdd),
            &reading.wrench,
            &self.base,
        );
        for (s, r) in self.tare_sum.iter_mut().zip(unexplained.iter()) {
            *s += r;
        }
        self.tare_count += 1;
        if self.tare_count >= self.cfg.tare_cycles {
            let n = f64::from(self.tare_count);
            self.external.set_bias(Wrench::from(self.tare_sum.map(|s| s / n)));
            self.tared = true;
            self.phase = Phase::Ready;
        }
    }
}
