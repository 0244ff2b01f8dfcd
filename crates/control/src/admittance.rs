//! Admittance: the desired mass-spring-damper `M x'' + D x' + K x = F` per axis (thesis eq.
//! 2.38-2.43), `D = 2 xi sqrt(M K)`, driven by the external force, giving the offset the
//! position loop must follow. Integrated by the trapezoidal rule (A-stable, second order):
//! exact steady state `F / K` and the natural frequency `sqrt(K / M)` to `O(dt²)`.
//!
//! The operator changes `K`, `M` and `xi` live: [`Admittance::set_target`] validates them
//! and the axis moves its parameters towards the target at a bounded rate, so the arm does
//! not jump.

/// Parameters of one axis: inertia (kg or kg·m²), stiffness (N/m or N·m/rad), damping ratio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisParams {
    /// Virtual inertia, > 0: a mass (kg) along a translation, a moment of inertia (kg·m²)
    /// about a rotation or a joint. Operators set it as the axis' "mass".
    pub inertia: f64,
    /// Virtual stiffness, >= 0 (0: pure damper, the arm yields and stays).
    pub stiffness: f64,
    /// Damping ratio `xi`, >= 0 (>= 0.707 avoids overshoot, >= 1 none at all).
    pub damping_ratio: f64,
}

impl AxisParams {
    /// The damping `D = 2 xi sqrt(M K)` (eq. 2.43); for `K = 0`, `2 xi M` per second so a
    /// pure damper still stops.
    pub fn damping(&self) -> f64 {
        if self.stiffness > 0.0 {
            2.0 * self.damping_ratio * libm::sqrt(self.inertia * self.stiffness)
        } else {
            2.0 * self.damping_ratio * self.inertia
        }
    }
}

/// Allowed ranges and the largest rate of change of the parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdmittanceLimits {
    /// Smallest and largest inertia (kg or kg·m²).
    pub inertia: (f64, f64),
    /// Smallest and largest stiffness.
    pub stiffness: (f64, f64),
    /// Smallest and largest damping ratio.
    pub damping_ratio: (f64, f64),
    /// Largest factor by which mass and stiffness change in one second (4.0: at most 4x, or
    /// a quarter, per second; 2.0: doubling each second), a number greater than 1. The
    /// damping ratio moves by at most this much (absolute) per second.
    pub rate_per_s: f64,
}

impl AdmittanceLimits {
    /// Ranges that hold the thesis' values with margin: M in 0.01..100, K in 0..10 000,
    /// xi in 0.3..5, changing by at most 4x per second.
    pub const DEFAULT: AdmittanceLimits = AdmittanceLimits {
        inertia: (0.01, 100.0),
        stiffness: (0.0, 10_000.0),
        damping_ratio: (0.3, 5.0),
        rate_per_s: 4.0,
    };
}

/// Why new admittance parameters were refused (nothing changes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamError {
    /// A value that is not finite.
    NotFinite,
    /// Inertia (the virtual mass) outside its range.
    Inertia(f64),
    /// Stiffness outside its range.
    Stiffness(f64),
    /// Damping ratio outside its range.
    DampingRatio(f64),
    /// Impedance damping (N·s/m) outside its range.
    Damping(f64),
    /// A setting (of [`crate::stop::StopConfig`], or a move's acceleration) that is not
    /// finite and positive.
    Setting(&'static str),
}

impl core::error::Error for ParamError {}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "admittance parameters must be finite numbers"),
            Self::Setting(name) => write!(f, "{name} must be finite and positive"),
            Self::Inertia(v) => {
                write!(f, "virtual mass {v} (kg, or kg·m² about a rotation) is outside the allowed range")
            }
            Self::Stiffness(v) => write!(f, "stiffness {v} is outside the allowed range"),
            Self::DampingRatio(v) => write!(f, "damping ratio {v} is outside the allowed range"),
            Self::Damping(v) => write!(f, "damping {v} N·s/m is outside the allowed range"),
        }
    }
}

/// `A`-axis admittance (3 for a Cartesian tool position, `N` for joint space).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Admittance<const A: usize> {
    params: [AxisParams; A],
    target: [AxisParams; A],
    limits: AdmittanceLimits,
    x: [f64; A],
    xd: [f64; A],
    f_prev: [f64; A],
}

impl<const A: usize> Admittance<A> {
    /// An admittance at rest with `params` on every axis.
    ///
    /// # Errors
    /// As [`Admittance::set_target`].
    pub fn new(params: AxisParams, limits: AdmittanceLimits) -> Result<Self, ParamError> {
        validate(&params, &limits)?;
        Ok(Self {
            params: [params; A],
            target: [params; A],
            limits,
            x: [0.0; A],
            xd: [0.0; A],
            f_prev: [0.0; A],
        })
    }

    /// Ask for new parameters on every axis; they are reached smoothly.
    ///
    /// # Errors
    /// [`ParamError`] for a value outside the limits or not finite; nothing changes then.
    pub fn set_target(&mut self, params: AxisParams) -> Result<(), ParamError> {
        validate(&params, &self.limits)?;
        self.target = [params; A];
        Ok(())
    }

    /// Ask for new parameters on axis `axis` only; reached smoothly.
    ///
    /// # Errors
    /// As [`Admittance::set_target`], and [`ParamError::Setting`] for an axis past `A`.
    pub fn set_axis_target(&mut self, axis: usize, params: AxisParams) -> Result<(), ParamError> {
        validate(&params, &self.limits)?;
        *self.target.get_mut(axis).ok_or(ParamError::Setting("axis"))? = params;
        Ok(())
    }

    /// The parameters in force (moving towards the target).
    pub fn params(&self) -> &[AxisParams; A] {
        &self.params
    }

    /// The parameters asked for last (what the axes move towards). A change of one
    /// parameter composes on this, not on [`Admittance::params`]: those are still on their
    /// way and would undo the previous change.
    pub fn target(&self) -> &[AxisParams; A] {
        &self.target
    }

    /// Offset and rate of each axis.
    pub fn state(&self) -> ([f64; A], [f64; A]) {
        (self.x, self.xd)
    }

    /// Continue from offset `x` and rate `xd` (the parameters and the last force stay), as
    /// when the point the admittance drives moves to another place on the arm.
    pub fn set_state(&mut self, x: [f64; A], xd: [f64; A]) {
        self.x = x;
        self.xd = xd;
    }

    /// Back to rest at zero offset.
    pub fn reset(&mut self) {
        self.x = [0.0; A];
        self.xd = [0.0; A];
        self.f_prev = [0.0; A];
    }

    /// Advance by `dt` under force `force`; returns the offset, rate and acceleration.
    pub fn step(&mut self, force: &[f64; A], dt: f64) -> ([f64; A], [f64; A], [f64; A]) {
        let mut acc = [0.0; A];
        for i in 0..A {
            self.params[i] = approach(&self.params[i], &self.target[i], self.limits.rate_per_s, dt);
            let p = self.params[i];
            let (m, k, d) = (p.inertia, p.stiffness, p.damping());
            // State s = (x, v), s' = A s + b f with A = [[0, 1], [-k/m, -d/m]], b = [0, 1/m].
            // Trapezoidal: (I - A h/2) s1 = (I + A h/2) s0 + b h (f0 + f1) / 2.
            let h2 = dt / 2.0;
            let (a21, a22) = (-k / m, -d / m);
            let (x0, v0) = (self.x[i], self.xd[i]);
            let r1 = x0 + h2 * v0;
            let r2 = v0 + h2 * (a21 * x0 + a22 * v0) + dt * (self.f_prev[i] + force[i]) / (2.0 * m);
            // [[1, -h2], [-h2 a21, 1 - h2 a22]] s1 = r.
            let det = (1.0 - h2 * a22) - h2 * h2 * a21;
            let x1 = ((1.0 - h2 * a22) * r1 + h2 * r2) / det;
            let v1 = (h2 * a21 * r1 + r2) / det;
            self.x[i] = x1;
            self.xd[i] = v1;
            self.f_prev[i] = force[i];
            acc[i] = (force[i] - d * v1 - k * x1) / m;
        }
        (self.x, self.xd, acc)
    }
}

fn validate(p: &AxisParams, l: &AdmittanceLimits) -> Result<(), ParamError> {
    check_rate(l.rate_per_s)?;
    if !(p.inertia.is_finite() && p.stiffness.is_finite() && p.damping_ratio.is_finite()) {
        return Err(ParamError::NotFinite);
    }
    if p.inertia < l.inertia.0 || p.inertia > l.inertia.1 {
        return Err(ParamError::Inertia(p.inertia));
    }
    if p.stiffness < l.stiffness.0 || p.stiffness > l.stiffness.1 {
        return Err(ParamError::Stiffness(p.stiffness));
    }
    if p.damping_ratio < l.damping_ratio.0 || p.damping_ratio > l.damping_ratio.1 {
        return Err(ParamError::DampingRatio(p.damping_ratio));
    }
    Ok(())
}

/// A rate limit must be a factor greater than 1 per second (1 or less would never reach, or
/// move away from, the target).
pub(crate) fn check_rate(rate_per_s: f64) -> Result<(), ParamError> {
    if rate_per_s.is_finite() && rate_per_s > 1.0 {
        Ok(())
    } else {
        Err(ParamError::Setting("rate_per_s (a factor per second, greater than 1)"))
    }
}

/// The factor a value may change by in one period `dt` at `rate_per_s` per second:
/// `rate_per_s^dt`, so that the periods of one second compose to `rate_per_s`.
pub(crate) fn step_factor(rate_per_s: f64, dt: f64) -> f64 {
    libm::exp(libm::log(rate_per_s) * dt)
}

/// Move `from` towards `to` over one period `dt`: mass and stiffness by at most a factor
/// `rate_per_s^dt` (stiffness below 0.01 moving as if it were 0.01, so zero is reached and
/// left), the damping ratio by at most `rate_per_s * dt`.
fn approach(from: &AxisParams, to: &AxisParams, rate_per_s: f64, dt: f64) -> AxisParams {
    let factor = step_factor(rate_per_s, dt);
    let ratio_step = rate_per_s * dt;
    let geometric = |a: f64, b: f64, floor: f64| geometric_step(a, b, floor, factor);
    let toward = |a: f64, b: f64| a + (b - a).clamp(-ratio_step, ratio_step);
    AxisParams {
        inertia: geometric(from.inertia, to.inertia, 1e-6),
        stiffness: geometric(from.stiffness, to.stiffness, 0.01),
        damping_ratio: toward(from.damping_ratio, to.damping_ratio),
    }
}

/// One step of `a` towards `b` by at most a factor `step` (> 1); below `floor` the value
/// moves as if it were `floor` and lands on `b` (so a zero stiffness is reached and left).
pub(crate) fn geometric_step(a: f64, b: f64, floor: f64, step: f64) -> f64 {
    let (a1, b1) = (a.max(floor), b.max(floor));
    let next = if b1 > a1 { (a1 * step).min(b1) } else { (a1 / step).max(b1) };
    if b <= floor && next <= floor * step { b } else { next }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(p: AxisParams, force: f64, seconds: f64) -> (f64, f64, f64) {
        let dt = 0.002;
        let limits = AdmittanceLimits { damping_ratio: (0.05, 5.0), ..AdmittanceLimits::DEFAULT };
        let mut a = Admittance::<1>::new(p, limits).unwrap();
        let (mut peak, mut last, mut first_peak_t) = (0.0_f64, 0.0, None);
        let mut prev = 0.0;
        for i in 0..(seconds / dt) as usize {
            let (x, _, _) = a.step(&[force], dt);
            if x[0] < prev && first_peak_t.is_none() {
                first_peak_t = Some(i as f64 * dt);
            }
            prev = x[0];
            peak = peak.max(x[0]);
            last = x[0];
        }
        (peak, last, first_peak_t.unwrap_or(f64::NAN))
    }

    #[test]
    fn step_response_has_the_steady_state_frequency_and_overshoot_of_the_model() {
        for (m, k) in [(0.1, 1.0), (0.1, 3.0), (0.5, 1.0), (0.5, 3.0)] {
            // Steady state F / K, for a well damped axis.
            let (peak, last, _) = run(AxisParams { inertia: m, stiffness: k, damping_ratio: 1.0 }, 0.5, 30.0);
            assert!((last - 0.5 / k).abs() < 1e-6 * (0.5 / k), "{m} {k}: {last}");
            assert!(peak <= 0.5 / k * (1.0 + 1e-9), "no overshoot for xi = 1");
            // Lightly damped: first peak at pi / w_d, overshoot exp(-pi xi / sqrt(1 - xi²)).
            let xi = 0.2;
            let (peak, _, t_peak) =
                run(AxisParams { inertia: m, stiffness: k, damping_ratio: xi }, 0.5, 30.0);
            let wn = libm::sqrt(k / m);
            let wd = wn * libm::sqrt(1.0 - xi * xi);
            let overshoot = libm::exp(-core::f64::consts::PI * xi / libm::sqrt(1.0 - xi * xi));
            assert!((peak / (0.5 / k) - 1.0 - overshoot).abs() < 0.01, "{m} {k}: {peak}");
            assert!((t_peak - core::f64::consts::PI / wd).abs() < 0.01 * core::f64::consts::PI / wd + 0.004);
        }
    }

    #[test]
    fn parameter_changes_are_validated_and_smoothed() {
        let p = AxisParams { inertia: 0.1, stiffness: 1.0, damping_ratio: 1.0 };
        let mut a = Admittance::<3>::new(p, AdmittanceLimits::DEFAULT).unwrap();
        assert_eq!(a.set_target(AxisParams { stiffness: f64::NAN, ..p }), Err(ParamError::NotFinite));
        assert_eq!(a.set_target(AxisParams { inertia: -1.0, ..p }), Err(ParamError::Inertia(-1.0)));
        assert_eq!(a.set_target(AxisParams { stiffness: 1e9, ..p }), Err(ParamError::Stiffness(1e9)));
        assert_eq!(a.params()[0], p, "refused targets change nothing");
        a.set_target(AxisParams { stiffness: 100.0, ..p }).unwrap();
        a.step(&[0.0; 3], 0.002);
        assert!(a.params()[0].stiffness < 1.01, "one step moves a little: {}", a.params()[0].stiffness);
        for _ in 0..2000 {
            a.step(&[0.0; 3], 0.002);
        }
        assert_eq!(a.params()[0].stiffness, 100.0, "and the target is reached");
    }

    /// Seconds for the stiffness in force to reach `to` from `from` at `limits`.
    fn seconds_to_reach(from: f64, to: f64, limits: AdmittanceLimits) -> f64 {
        let dt = 0.002;
        let p = AxisParams { inertia: 0.5, stiffness: from, damping_ratio: 1.0 };
        let mut a = Admittance::<1>::new(p, limits).unwrap();
        a.set_target(AxisParams { stiffness: to, ..p }).unwrap();
        let mut cycles = 0;
        while a.params()[0].stiffness != to {
            let before = a.params()[0].stiffness;
            a.step(&[0.0], dt);
            // Above the floor of 0.01 N/m, never more than a factor rate_per_s^dt a cycle.
            let ratio = a.params()[0].stiffness.max(0.01) / before.max(0.01);
            let most = libm::pow(limits.rate_per_s, dt) * (1.0 + 1e-12);
            assert!(ratio.max(1.0 / ratio) <= most, "one cycle's factor {ratio}");
            cycles += 1;
            assert!(cycles < 1_000_000, "{from} -> {to} never reached");
        }
        cycles as f64 * dt
    }

    #[test]
    fn a_stiffness_changes_by_the_rate_limit_per_second_and_no_faster() {
        // 1 -> 1000 N/m at 4x per second: log(1000) / log(4) = 4.98 s (it took 0.126 s when
        // each cycle multiplied by exp(4 dt), 55x per second).
        let t = seconds_to_reach(1.0, 1000.0, AdmittanceLimits::DEFAULT);
        let expected = libm::log(1000.0) / libm::log(4.0);
        assert!((t - expected).abs() <= 0.002 + 1e-9, "1 -> 1000 N/m took {t} s, expected {expected} s");
        // Down again at the same rate, and 2.0 doubles each second.
        assert!((seconds_to_reach(1000.0, 1.0, AdmittanceLimits::DEFAULT) - expected).abs() <= 0.002 + 1e-9);
        let doubling = AdmittanceLimits { rate_per_s: 2.0, ..AdmittanceLimits::DEFAULT };
        assert!((seconds_to_reach(10.0, 80.0, doubling) - 3.0).abs() <= 0.002 + 1e-9);
        // From zero, the stiffness moves as if it were 0.01 N/m: log(1e5) / log(4) s.
        let from_zero = seconds_to_reach(0.0, 1000.0, AdmittanceLimits::DEFAULT);
        assert!((from_zero - libm::log(1e5) / libm::log(4.0)).abs() <= 0.004, "{from_zero}");
    }

    #[test]
    fn a_rate_limit_that_is_not_a_factor_above_one_is_refused() {
        let p = AxisParams { inertia: 0.1, stiffness: 1.0, damping_ratio: 1.0 };
        for rate_per_s in [1.0, 0.5, 0.0, -4.0, f64::NAN, f64::INFINITY] {
            let limits = AdmittanceLimits { rate_per_s, ..AdmittanceLimits::DEFAULT };
            assert!(matches!(Admittance::<1>::new(p, limits), Err(ParamError::Setting(_))), "{rate_per_s}");
        }
    }
}
