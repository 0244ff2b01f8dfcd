//! What reaches the drives: the stop carried out in a fault, the torques to volts within
//! the limits, and the drives commanded.

use super::{Controller, Phase};
use crate::safety::{Fault, StopCategory};
use crate::stop::{Stop, StopOutput};
use kraken_dynamics::JointVector;
use kraken_hal::{Error, MotorDrives};

impl<const N: usize> Controller<N> {
    /// The stop carried out, while in the fault phase.
    pub fn stop_category(&self) -> Option<StopCategory> {
        self.stop.as_ref().filter(|_| self.phase == Phase::Fault).map(Stop::category)
    }

    /// The stop's set-point through the PD loop (stop 2, stop 1), nothing at stop 0.
    pub(super) fn carry_out_stop(&mut self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        let present = !self.supervisor.present().is_empty();
        let (t, dt) = (self.time_s, self.cfg.dt_s);
        let (qa, qda): ([f64; N], [f64; N]) =
            (core::array::from_fn(|j| q[j]), core::array::from_fn(|j| qd[j]));
        let out = match &mut self.stop {
            Some(stop) => stop.update(t, dt, &qa, &qda, present, &self.cfg.stop),
            None => StopOutput::PowerOff,
        };
        match out {
            StopOutput::Track(sp) => {
                self.q_cmd = JointVector::from(sp.q);
                self.qd_cmd = JointVector::from(sp.qd);
                self.qdd_cmd = JointVector::from(sp.qdd);
                self.pd(&sp, q, qd)
            }
            StopOutput::PowerOff => JointVector::zeros(),
        }
    }

    /// Torques to drive volts within the joint's and the drive's torque limits; a limit
    /// hit for more than `max_saturated_cycles` in a row is a fault, a value that is not
    /// finite commands 0 V and trips one.
    pub(super) fn volts_for(&mut self, torque: &JointVector<N>) -> [f64; N] {
        let mut volts = [0.0; N];
        let mut saturated = false;
        for j in 0..N.min(self.chain.dof()) {
            let limit = self.chain.joints()[j].limits.effort.min(self.cfg.drives[j].max_torque);
            let t = torque[j].clamp(-limit, limit);
            saturated |= t != torque[j];
            let v = self.cfg.drives[j].volts_for_torque(t);
            saturated |= (v * self.cfg.drives[j].torque_per_volt() - t).abs() > 1e-9;
            volts[j] = v;
        }
        if !volts.iter().all(|v| v.is_finite()) {
            self.trip(Fault::NotFinite, None);
            volts = [0.0; N];
        }
        self.saturated_cycles = if saturated { self.saturated_cycles + 1 } else { 0 };
        if self.saturated_cycles > self.cfg.max_saturated_cycles {
            self.trip(Fault::TorqueLimit, None);
        }
        volts
    }

    /// The drives: off in init and in a drives-off fault, else enabled (when wanted) and
    /// commanded; returns the volts really sent.
    pub(super) fn command_drives<D: MotorDrives<N>>(&mut self, drives: &mut D, volts: [f64; N]) -> [f64; N] {
        let drives_off = self.stop_category() == Some(StopCategory::Stop0);
        if drives_off || self.phase == Phase::Init {
            drives.safe_stop();
            return [0.0; N];
        }
        if !drives.is_enabled()
            && self.drives_wanted
            && let Err(e) = drives.enable()
        {
            self.trip_caused(Fault::DriveFault, None, Some(e.kind()));
        }
        match drives.command_volts(&volts) {
            Ok(clamped) if !clamped.is_empty() => {
                self.trip(Fault::VoltageLimit, None);
                volts
            }
            Ok(_) => volts,
            Err(e) => {
                self.trip_caused(Fault::DriveFault, None, Some(e.kind()));
                drives.safe_stop();
                [0.0; N]
            }
        }
    }
}
