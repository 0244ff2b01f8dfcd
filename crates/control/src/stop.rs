//! Carrying out a stop ([`StopCategory`]) while the controller is in its fault phase: the
//! set-point each category tracks, and the escalations (a stop 2 whose cause persists or
//! whose following error grows becomes a stop 1; a stop 1 that does not reach rest in time
//! becomes a stop 0).

use crate::safety::StopCategory;
use crate::trajectory::Setpoint;

/// How stops are carried out and when they escalate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopConfig {
    /// Deceleration of the stop-1 reference on the joint that moves fastest (rad/s²); the
    /// others decelerate in proportion, so the arm stops on its path.
    pub decel_rad_s2: f64,
    /// Time a stop 1 may take beyond its deceleration ramp to come to rest before it
    /// becomes a stop 0 (s).
    pub settle_s: f64,
    /// Joint speeds below which the arm is at rest (rad/s).
    pub rest_rad_s: f64,
    /// Cycles at rest that end a stop 1 in a stop 0.
    pub rest_cycles: u32,
    /// A stop 2 whose cause is still present after this long becomes a stop 1 (s).
    pub hold_escalate_s: f64,
    /// A stop 2 whose joints are further than this from the held position becomes a
    /// stop 1 (rad): the hold is losing.
    pub hold_max_error_rad: f64,
}

impl StopConfig {
    /// Defaults for the lab arms: 2 rad/s² (the lab arm at its 2 rad/s speed limit stops
    /// in one second), one further second to settle, rest below 0.02 rad/s for 50 ms, a
    /// persisting hold escalates after 10 s or at 0.1 rad off the held position.
    pub const DEFAULT: StopConfig = StopConfig {
        decel_rad_s2: 2.0,
        settle_s: 1.0,
        rest_rad_s: 0.02,
        rest_cycles: 25,
        hold_escalate_s: 10.0,
        hold_max_error_rad: 0.1,
    };

    /// Refuses values that make no stop.
    ///
    /// # Errors
    /// The name of the first setting that is not finite and positive.
    pub fn check(&self) -> Result<(), &'static str> {
        let positive = [
            ("decel_rad_s2", self.decel_rad_s2),
            ("settle_s", self.settle_s),
            ("rest_rad_s", self.rest_rad_s),
            ("hold_escalate_s", self.hold_escalate_s),
            ("hold_max_error_rad", self.hold_max_error_rad),
        ];
        match positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            Some((name, _)) => Err(name),
            None => Ok(()),
        }
    }
}

/// What the drives do this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StopOutput<const N: usize> {
    /// Track this set-point with the PD loop (stop 2 and stop 1).
    Track(Setpoint<N>),
    /// Power off: 0 V, drives disabled, brakes applied (stop 0).
    PowerOff,
}

/// A stop in progress.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stop<const N: usize> {
    category: StopCategory,
    /// When the present category began (controller time, s).
    since_s: f64,
    /// Stop 2: the held position. Stop 1: the reference, moving.
    q_ref: [f64; N],
    /// Stop 1: the reference's rate, and its deceleration per joint.
    qd_ref: [f64; N],
    decel: [f64; N],
    /// Stop 1: length of the deceleration ramp (s).
    ramp_s: f64,
    rest: u32,
}

impl<const N: usize> Stop<N> {
    /// Begin a stop of `category` at time `t_s` with the arm at `q`, moving at `qd`.
    pub fn new(category: StopCategory, t_s: f64, q: &[f64; N], qd: &[f64; N], cfg: &StopConfig) -> Self {
        let mut s = Self {
            category,
            since_s: t_s,
            q_ref: *q,
            qd_ref: [0.0; N],
            decel: [0.0; N],
            ramp_s: 0.0,
            rest: 0,
        };
        s.enter(category, t_s, q, qd, cfg);
        s
    }

    /// The category carried out.
    pub fn category(&self) -> StopCategory {
        self.category
    }

    /// Escalate to `category` if it is stricter than the present one (a stop never
    /// becomes milder while its faults are latched).
    pub fn escalate(
        &mut self,
        category: StopCategory,
        t_s: f64,
        q: &[f64; N],
        qd: &[f64; N],
        cfg: &StopConfig,
    ) {
        if category > self.category {
            self.enter(category, t_s, q, qd, cfg);
        }
    }

    fn enter(&mut self, category: StopCategory, t_s: f64, q: &[f64; N], qd: &[f64; N], cfg: &StopConfig) {
        self.category = category;
        self.since_s = t_s;
        self.rest = 0;
        self.q_ref = *q;
        match category {
            StopCategory::Stop2 | StopCategory::Stop0 => {
                self.qd_ref = [0.0; N];
                self.decel = [0.0; N];
                self.ramp_s = 0.0;
            }
            StopCategory::Stop1 => {
                // Every joint's rate reaches zero at the same time: the fastest at the
                // configured deceleration, the others slower, along the path.
                let fastest = qd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                self.ramp_s = fastest / cfg.decel_rad_s2;
                self.qd_ref = *qd;
                self.decel =
                    core::array::from_fn(|j| if self.ramp_s > 0.0 { qd[j] / self.ramp_s } else { 0.0 });
            }
        }
    }

    /// One cycle of `dt_s` at time `t_s`, the arm at `(q, qd)`; `cause_present` when a
    /// latched fault's check still fails. Escalates as configured and returns what the
    /// drives do.
    pub fn update(
        &mut self,
        t_s: f64,
        dt_s: f64,
        q: &[f64; N],
        qd: &[f64; N],
        cause_present: bool,
        cfg: &StopConfig,
    ) -> StopOutput<N> {
        match self.category {
            StopCategory::Stop2 => {
                let off = (0..N).any(|j| (q[j] - self.q_ref[j]).abs() > cfg.hold_max_error_rad);
                let persists = cause_present && t_s - self.since_s >= cfg.hold_escalate_s;
                if off || persists {
                    self.enter(StopCategory::Stop1, t_s, q, qd, cfg);
                    return self.update(t_s, dt_s, q, qd, cause_present, cfg);
                }
                StopOutput::Track(Setpoint::at_rest(self.q_ref))
            }
            StopCategory::Stop1 => {
                let elapsed = t_s - self.since_s;
                let mut qdd = [0.0; N];
                for j in 0..N {
                    if elapsed < self.ramp_s {
                        self.qd_ref[j] -= self.decel[j] * dt_s;
                        qdd[j] = -self.decel[j];
                    } else {
                        self.qd_ref[j] = 0.0;
                    }
                    self.q_ref[j] += self.qd_ref[j] * dt_s;
                }
                let at_rest = elapsed >= self.ramp_s && qd.iter().all(|v| v.abs() < cfg.rest_rad_s);
                self.rest = if at_rest { self.rest + 1 } else { 0 };
                if self.rest >= cfg.rest_cycles || elapsed > self.ramp_s + cfg.settle_s {
                    self.enter(StopCategory::Stop0, t_s, q, qd, cfg);
                    return StopOutput::PowerOff;
                }
                StopOutput::Track(Setpoint { q: self.q_ref, qd: self.qd_ref, qdd })
            }
            StopCategory::Stop0 => StopOutput::PowerOff,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.002;

    /// A perfect tracker: the arm is where the set-point is.
    fn follow<const N: usize>(
        stop: &mut Stop<N>,
        q: &mut [f64; N],
        qd: &mut [f64; N],
        t: &mut f64,
        cause: bool,
    ) -> StopOutput<N> {
        *t += DT;
        let out = stop.update(*t, DT, q, qd, cause, &StopConfig::DEFAULT);
        if let StopOutput::Track(sp) = out {
            *q = sp.q;
            *qd = sp.qd;
        }
        out
    }

    /// Stop 1 from speed: the rates fall linearly together (the fastest at the configured
    /// deceleration), the distance is v² / 2a on the fastest joint and in proportion on the
    /// others, then rest ends it in a stop 0.
    #[test]
    fn stop_1_decelerates_along_the_path_then_powers_off() {
        let cfg = StopConfig::DEFAULT;
        let (mut q, mut qd) = ([0.0, 1.0], [1.0, -0.5]);
        let mut t = 0.0;
        let mut stop = Stop::new(StopCategory::Stop1, t, &q, &qd, &cfg);
        let ramp = 1.0 / cfg.decel_rad_s2;
        let mut steps = 0;
        while let StopOutput::Track(_) = follow(&mut stop, &mut q, &mut qd, &mut t, false) {
            steps += 1;
            assert!(steps < 2000, "no stop 0");
            // The rates keep their ratio: the path is a straight line in joint space.
            assert!((qd[1] + 0.5 * qd[0]).abs() < 1e-12);
        }
        assert_eq!(stop.category(), StopCategory::Stop0);
        let expect = 1.0 / (2.0 * cfg.decel_rad_s2);
        assert!((q[0] - expect).abs() < 2e-3, "{} vs {expect}", q[0]);
        assert!((q[1] - (1.0 - 0.5 * expect)).abs() < 1e-3, "{}", q[1]);
        // At rest after the ramp for the rest cycles, not before.
        let t_end = steps as f64 * DT;
        assert!(t_end >= ramp && t_end < ramp + (cfg.rest_cycles as f64 + 3.0) * DT, "{t_end}");
    }

    /// A stop 1 that does not reach rest (the arm keeps moving whatever is commanded)
    /// becomes a stop 0 after the ramp and the settling time.
    #[test]
    fn a_stop_1_that_never_rests_times_out_into_stop_0() {
        let cfg = StopConfig::DEFAULT;
        let mut stop = Stop::new(StopCategory::Stop1, 0.0, &[0.0], &[0.5], &cfg);
        let mut t = 0.0;
        let mut q = [0.0];
        loop {
            t += DT;
            q[0] += 0.5 * DT;
            if stop.update(t, DT, &q, &[0.5], false, &cfg) == StopOutput::PowerOff {
                break;
            }
            assert!(t < 10.0);
        }
        let bound = 0.5 / cfg.decel_rad_s2 + cfg.settle_s;
        assert!((t - bound).abs() < 2.0 * DT, "{t} vs {bound}");
    }

    /// A stop 2 holds; it becomes a stop 1 when its cause persists for the configured time
    /// or when the arm is pushed off the held position, and never becomes milder.
    #[test]
    fn stop_2_holds_then_escalates_on_a_persisting_cause_or_a_growing_error() {
        let cfg = StopConfig::DEFAULT;
        let (mut q, mut qd, mut t) = ([0.3, 0.4], [0.0; 2], 0.0);
        let mut stop = Stop::new(StopCategory::Stop2, t, &q, &qd, &cfg);
        // A cause gone after a second: it holds on indefinitely.
        for k in 0..10_000 {
            let out = follow(&mut stop, &mut q, &mut qd, &mut t, k < 500);
            assert_eq!(out, StopOutput::Track(Setpoint::at_rest([0.3, 0.4])));
        }
        // A cause that stays: stop 1 after hold_escalate_s.
        let (mut q, mut qd, mut t) = ([0.3, 0.4], [0.0; 2], 0.0);
        let mut stop = Stop::new(StopCategory::Stop2, t, &q, &qd, &cfg);
        while stop.category() == StopCategory::Stop2 {
            follow(&mut stop, &mut q, &mut qd, &mut t, true);
        }
        assert!((t - cfg.hold_escalate_s).abs() < 2.0 * DT, "{t}");
        assert_eq!(stop.category(), StopCategory::Stop1);
        // Pushed off: stop 1 at once.
        let mut stop = Stop::new(StopCategory::Stop2, 0.0, &[0.3, 0.4], &[0.0; 2], &cfg);
        stop.update(DT, DT, &[0.3 + 1.01 * cfg.hold_max_error_rad, 0.4], &[0.0; 2], false, &cfg);
        assert_eq!(stop.category(), StopCategory::Stop1);
        // Never milder.
        stop.escalate(StopCategory::Stop2, 0.1, &[0.0; 2], &[0.0; 2], &cfg);
        assert_eq!(stop.category(), StopCategory::Stop1);
        stop.escalate(StopCategory::Stop0, 0.1, &[0.0; 2], &[0.0; 2], &cfg);
        assert_eq!(stop.category(), StopCategory::Stop0);
        assert_eq!(stop.update(0.2, DT, &[0.0; 2], &[0.0; 2], false, &cfg), StopOutput::PowerOff);
    }

    #[test]
    fn settings_that_make_no_stop_are_refused() {
        assert_eq!(StopConfig::DEFAULT.check(), Ok(()));
        let bad = StopConfig { decel_rad_s2: 0.0, ..StopConfig::DEFAULT };
        assert_eq!(bad.check(), Err("decel_rad_s2"));
        let bad = StopConfig { hold_escalate_s: f64::NAN, ..StopConfig::DEFAULT };
        assert_eq!(bad.check(), Err("hold_escalate_s"));
    }
}
