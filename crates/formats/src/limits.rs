//! The check of a trajectory against an arm's joint limits: what `kraken-ctl` requires of
//! an excitation file before anything moves (and what `host-cli excite` designs within).

use kraken_control::trajectory::Fourier;
use kraken_dynamics::Chain;

/// Most samples [`check_fourier`] takes: one period of 1000 s at 1 ms (the longest period
/// an excitation file may have, `excitation::MIN_FUNDAMENTAL_HZ`).
pub const MAX_CHECK_SAMPLES: usize = 1_000_000;

/// The first point where a trajectory leaves its arm's limits.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LimitViolation {
    /// A position outside `[lower, upper]`.
    #[error("q{} = {value:.4} rad at t = {t_s:.3} s, outside the joint's limits [{lower}, {upper}]", joint + 1)]
    Position {
        /// Joint (from 0).
        joint: usize,
        /// Time from the trajectory's start (s).
        t_s: f64,
        /// The position (rad).
        value: f64,
        /// The joint's lower limit.
        lower: f64,
        /// The joint's upper limit.
        upper: f64,
    },
    /// A speed above the joint's limit.
    #[error("qd{} = {value:.4} rad/s at t = {t_s:.3} s, above the joint's speed limit {limit}", joint + 1)]
    Speed {
        /// Joint (from 0).
        joint: usize,
        /// Time from the trajectory's start (s).
        t_s: f64,
        /// The speed (rad/s).
        value: f64,
        /// The joint's limit (rad/s).
        limit: f64,
    },
    /// A period too long to check in [`MAX_CHECK_SAMPLES`] samples (or not a number).
    #[error("a period of {period_s} s needs more than {MAX_CHECK_SAMPLES} check samples")]
    PeriodTooLong {
        /// The period checked (s).
        period_s: f64,
    },
}

/// Check `trajectory` over `duration_s` (one period suffices for a periodic one) against
/// `chain`'s position and speed limits, every millisecond (or 20 samples per period of the
/// highest harmonic when that is finer).
///
/// # Errors
/// The first [`LimitViolation`] in time (a NaN position counts as outside), or
/// [`LimitViolation::PeriodTooLong`] past [`MAX_CHECK_SAMPLES`].
pub fn check_fourier<const N: usize>(
    trajectory: &Fourier<N>,
    duration_s: f64,
    chain: &Chain<N>,
) -> Result<(), LimitViolation> {
    let period_s = (core::f64::consts::TAU / trajectory.omega_f).min(duration_s);
    let highest_hz = trajectory.harmonics.max(1) as f64 * trajectory.omega_f / core::f64::consts::TAU;
    let dt = if highest_hz > 0.0 { 1e-3f64.min(0.05 / highest_hz) } else { 1e-3 };
    let steps = (period_s / dt).ceil();
    if steps.is_nan() || steps > MAX_CHECK_SAMPLES as f64 {
        return Err(LimitViolation::PeriodTooLong { period_s });
    }
    for k in 0..=steps as usize {
        let t_s = k as f64 * dt;
        let s = trajectory.at(t_s);
        for (joint, j) in chain.joints().iter().enumerate() {
            let (l, value) = (j.limits, s.q[joint]);
            if !(value >= l.lower && value <= l.upper) {
                return Err(LimitViolation::Position { joint, t_s, value, lower: l.lower, upper: l.upper });
            }
            if s.qd[joint].abs() > l.velocity {
                return Err(LimitViolation::Speed { joint, t_s, value: s.qd[joint], limit: l.velocity });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_control::trajectory::MAX_HARMONICS;
    use kraken_dynamics::models;

    fn one_harmonic(fundamental_hz: f64, a: [f64; 2], b: [f64; 2]) -> Fourier<2> {
        let mut aa = [[0.0; MAX_HARMONICS]; 2];
        let mut bb = [[0.0; MAX_HARMONICS]; 2];
        for j in 0..2 {
            aa[j][0] = a[j];
            bb[j][0] = b[j];
        }
        Fourier { omega_f: core::f64::consts::TAU * fundamental_hz, harmonics: 1, a: aa, b: bb, q0: [0.0; 2] }
    }

    #[test]
    fn a_trajectory_inside_passes_and_the_first_violation_is_named() {
        let lab = models::lab_2dof();
        assert_eq!(check_fourier(&one_harmonic(0.1, [0.5, 0.5], [0.0, 0.0]), 10.0, &lab), Ok(()));
        // Joint 2 swings to 2.5 rad (its limit 2): outside a quarter period in.
        match check_fourier(&one_harmonic(0.1, [0.0, 0.0], [0.0, 2.5]), 10.0, &lab) {
            Err(LimitViolation::Position { joint: 1, t_s, value, upper: 2.0, .. }) => {
                assert!(value > 2.0 && t_s > 0.0 && t_s < 2.5, "{t_s} {value}");
            }
            other => panic!("{other:?}"),
        }
        // Joint 1 at 2 Hz, amplitude 0.6: 7.5 rad/s at t = 0, above 2 pi rad/s.
        let e = check_fourier(&one_harmonic(2.0, [0.0, 0.0], [0.6, 0.0]), 0.5, &lab).unwrap_err();
        assert!(matches!(e, LimitViolation::Speed { joint: 0, .. }), "{e:?}");
        assert!(e.to_string().starts_with("qd1 = 7.5398 rad/s at t = 0.000 s"), "{e}");
    }

    /// A fundamental of 1e-300 Hz asked for 1e303 samples: start-up hung in the check.
    #[test]
    fn an_endless_period_is_refused_not_checked() {
        let lab = models::lab_2dof();
        let slow = one_harmonic(1e-300, [0.0; 2], [0.0; 2]);
        let e = check_fourier(&slow, 1e300, &lab).unwrap_err();
        assert!(matches!(e, LimitViolation::PeriodTooLong { .. }), "{e:?}");
        let nan = one_harmonic(f64::NAN, [0.0; 2], [0.0; 2]);
        assert!(matches!(check_fourier(&nan, 1.0, &lab), Err(LimitViolation::Position { .. })));
        assert!(matches!(check_fourier(&nan, f64::NAN, &lab), Err(LimitViolation::PeriodTooLong { .. })));
        // 1000 s at 1 ms is the most it checks.
        assert_eq!(check_fourier(&one_harmonic(1e-3, [0.1; 2], [0.0; 2]), 1e3, &lab), Ok(()));
    }
}
