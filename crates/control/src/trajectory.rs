//! Joint trajectories with analytic rates and accelerations: hold, minimum-jerk point to
//! point, the thesis' bell-shaped move (eq. 4.2) and its Fourier excitation (eq. 2.27-2.29).

/// Largest number of harmonics of a Fourier excitation.
pub const MAX_HARMONICS: usize = 8;

/// Desired joint positions, rates and accelerations (rad, rad/s, rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint<const N: usize> {
    /// Positions.
    pub q: [f64; N],
    /// Rates.
    pub qd: [f64; N],
    /// Accelerations.
    pub qdd: [f64; N],
}

impl<const N: usize> Setpoint<N> {
    /// At rest at `q`.
    pub fn at_rest(q: [f64; N]) -> Self {
        Self { q, qd: [0.0; N], qdd: [0.0; N] }
    }
}

/// A minimum-jerk move: `q = q0 + (q1 - q0) s(tau)`, `s = 10 tau³ - 15 tau⁴ + 6 tau⁵`,
/// `tau = (t - start) / duration`; at rest at both ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinJerk<const N: usize> {
    /// Start positions.
    pub from: [f64; N],
    /// End positions.
    pub to: [f64; N],
    /// Start time (s).
    pub start_s: f64,
    /// Duration (s), > 0.
    pub duration_s: f64,
}

impl<const N: usize> MinJerk<N> {
    /// The setpoint at time `t`.
    pub fn at(&self, t: f64) -> Setpoint<N> {
        let d = self.duration_s.max(1e-9);
        let x = ((t - self.start_s) / d).clamp(0.0, 1.0);
        let (s, sd, sdd) = if x <= 0.0 || x >= 1.0 {
            (if x >= 1.0 { 1.0 } else { 0.0 }, 0.0, 0.0)
        } else {
            let (x2, x3) = (x * x, x * x * x);
            (
                10.0 * x3 - 15.0 * x3 * x + 6.0 * x3 * x2,
                (30.0 * x2 - 60.0 * x3 + 30.0 * x2 * x2) / d,
                (60.0 * x - 180.0 * x2 + 120.0 * x3) / (d * d),
            )
        };
        let dq: [f64; N] = core::array::from_fn(|i| self.to[i] - self.from[i]);
        Setpoint {
            q: core::array::from_fn(|i| self.from[i] + dq[i] * s),
            qd: core::array::from_fn(|i| dq[i] * sd),
            qdd: core::array::from_fn(|i| dq[i] * sdd),
        }
    }
}

/// The thesis' validation move (eq. 4.2): `q = q0 + amplitude f(t)` with the generalized
/// bell `f = 1 / (1 + |(t - c) / a|^(2b))`: out to `q0 + amplitude` and back, flat on top.
/// The thesis used `a = 3 s`, `b = 16`, `c = 15 s`, `amplitude = pi/2` on joint 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bell<const N: usize> {
    /// Positions at rest before and after (rad).
    pub base: [f64; N],
    /// Excursion per joint at the top (rad).
    pub amplitude: [f64; N],
    /// Half width `a` (s).
    pub a_s: f64,
    /// Steepness `b` (an integer keeps every derivative smooth).
    pub b: u32,
    /// Centre `c` (s).
    pub c_s: f64,
}

impl<const N: usize> Bell<N> {
    /// The thesis' move on joint 1 from `base`: `a = 3`, `b = 16`, `c = 15`, `pi/2`.
    pub fn thesis(base: [f64; N]) -> Self {
        let mut amplitude = [0.0; N];
        if N > 0 {
            amplitude[0] = core::f64::consts::FRAC_PI_2;
        }
        Self { base, amplitude, a_s: 3.0, b: 16, c_s: 15.0 }
    }

    /// `f, f', f''` at time `t`.
    pub fn profile(&self, t: f64) -> (f64, f64, f64) {
        let a = self.a_s.max(1e-9);
        let n = 2.0 * f64::from(self.b.max(1));
        let u = (t - self.c_s) / a;
        // g = u^n with n even, g' = n u^(n-1) / a, g'' = n (n - 1) u^(n-2) / a².
        let g = libm::pow(u, n);
        let g1 = n * libm::pow(u, n - 1.0) / a;
        let g2 = n * (n - 1.0) * libm::pow(u, n - 2.0) / (a * a);
        let h = 1.0 + g;
        (1.0 / h, -g1 / (h * h), 2.0 * g1 * g1 / (h * h * h) - g2 / (h * h))
    }

    /// The setpoint at time `t`.
    pub fn at(&self, t: f64) -> Setpoint<N> {
        let (f, fd, fdd) = self.profile(t);
        Setpoint {
            q: core::array::from_fn(|i| self.base[i] + self.amplitude[i] * f),
            qd: core::array::from_fn(|i| self.amplitude[i] * fd),
            qdd: core::array::from_fn(|i| self.amplitude[i] * fdd),
        }
    }
}

/// A Fourier excitation per joint (thesis eq. 2.27-2.29):
/// `q_j = q_j0 + sum_p a_p^j cos(w_f p t) + b_p^j sin(w_f p t)`, `p = 1..harmonics`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fourier<const N: usize> {
    /// Fundamental angular frequency `w_f` (rad/s).
    pub omega_f: f64,
    /// Harmonics in use (<= [`MAX_HARMONICS`]).
    pub harmonics: usize,
    /// Cosine coefficients per joint (rad).
    pub a: [[f64; MAX_HARMONICS]; N],
    /// Sine coefficients per joint (rad).
    pub b: [[f64; MAX_HARMONICS]; N],
    /// Offsets `q_j0` (rad).
    pub q0: [f64; N],
}

impl<const N: usize> Fourier<N> {
    /// The setpoint at time `t`.
    pub fn at(&self, t: f64) -> Setpoint<N> {
        let mut sp = Setpoint::at_rest(self.q0);
        let h = self.harmonics.min(MAX_HARMONICS);
        for j in 0..N {
            let (q, qd, qdd) = fourier_series(self.omega_f, &self.a[j][..h], &self.b[j][..h], t);
            sp.q[j] += q;
            sp.qd[j] = qd;
            sp.qdd[j] = qdd;
        }
        sp
    }
}

/// One joint's Fourier series (eq. 2.27-2.29) without its offset, and its first two
/// derivatives at `t`: `sum_p a_p cos(w p t) + b_p sin(w p t)`, `p = 1..len(a)`, `w = omega_f`.
/// The one evaluation for the trajectory the controller runs and the excitation design.
pub fn fourier_series(omega_f: f64, a: &[f64], b: &[f64], t: f64) -> (f64, f64, f64) {
    let (mut q, mut qd, mut qdd) = (0.0, 0.0, 0.0);
    for (p, (a, b)) in a.iter().zip(b).enumerate() {
        let w = omega_f * (p + 1) as f64;
        let (s, c) = (libm::sin(w * t), libm::cos(w * t));
        q += a * c + b * s;
        qd += w * (-a * s + b * c);
        qdd += -w * w * (a * c + b * s);
    }
    (q, qd, qdd)
}

/// The trajectory a position-controlled mode follows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Trajectory<const N: usize> {
    /// Stay at a position.
    Hold([f64; N]),
    /// Minimum jerk point to point.
    MinJerk(MinJerk<N>),
    /// The bell-shaped move.
    Bell(Bell<N>),
    /// Fourier excitation.
    Fourier(Fourier<N>),
}

impl<const N: usize> Trajectory<N> {
    /// The setpoint at time `t` (s).
    pub fn at(&self, t: f64) -> Setpoint<N> {
        match self {
            Self::Hold(q) => Setpoint::at_rest(*q),
            Self::MinJerk(m) => m.at(t),
            Self::Bell(b) => b.at(t),
            Self::Fourier(f) => f.at(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rates and accelerations against central differences of the positions.
    fn check_derivatives<const N: usize>(tr: &Trajectory<N>, times: &[f64]) {
        let h = 1e-5;
        for &t in times {
            let (m, s, p) = (tr.at(t - h), tr.at(t), tr.at(t + h));
            for j in 0..N {
                let qd = (p.q[j] - m.q[j]) / (2.0 * h);
                let qdd = (p.qd[j] - m.qd[j]) / (2.0 * h);
                assert!((qd - s.qd[j]).abs() < 1e-5 * (1.0 + qd.abs()), "t={t} j={j}: {qd} vs {}", s.qd[j]);
                assert!(
                    (qdd - s.qdd[j]).abs() < 1e-4 * (1.0 + qdd.abs()),
                    "t={t} j={j}: {qdd} vs {}",
                    s.qdd[j]
                );
            }
        }
    }

    #[test]
    fn derivatives_are_consistent() {
        let mj =
            Trajectory::MinJerk(MinJerk { from: [0.1, -0.2], to: [1.0, 0.5], start_s: 1.0, duration_s: 2.0 });
        check_derivatives(&mj, &[1.3, 1.9, 2.6]);
        let bell = Trajectory::Bell(Bell::thesis([0.0, core::f64::consts::FRAC_PI_2]));
        check_derivatives(&bell, &[11.0, 12.2, 13.0, 17.5, 18.1]);
        let mut a = [[0.0; MAX_HARMONICS]; 2];
        let mut b = [[0.0; MAX_HARMONICS]; 2];
        // The thesis' coefficients (the fundamental is not stated: 0.1 Hz here).
        a[0][..5].copy_from_slice(&[0.2, 0.42, 0.02, 1.0, 0.4]);
        b[0][..5].copy_from_slice(&[0.2, 0.4, 0.04, 0.4, 0.4]);
        a[1][0] = 0.3;
        b[1][1] = -0.2;
        let f = Trajectory::Fourier(Fourier {
            omega_f: 0.2 * core::f64::consts::PI,
            harmonics: 5,
            a,
            b,
            q0: [0.89, 0.0],
        });
        check_derivatives(&f, &[0.0, 1.7, 4.2, 9.9]);
    }

    #[test]
    fn min_jerk_starts_and_ends_at_rest() {
        let m = MinJerk { from: [0.0], to: [2.0], start_s: 0.0, duration_s: 1.0 };
        assert_eq!(m.at(-1.0), Setpoint::at_rest([0.0]));
        assert_eq!(m.at(2.0), Setpoint::at_rest([2.0]));
        let mid = m.at(0.5);
        assert!((mid.q[0] - 1.0).abs() < 1e-12 && (mid.qd[0] - 3.75).abs() < 1e-12);
    }

    #[test]
    fn thesis_bell_is_flat_on_top_and_at_rest_far_away() {
        let b = Bell::thesis([0.0; 1]);
        assert!((b.at(15.0).q[0] - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Half height at c +- a.
        assert!((b.at(12.0).q[0] - core::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert!(b.at(0.0).q[0].abs() < 1e-6 && b.at(30.0).q[0].abs() < 1e-6);
    }
}
