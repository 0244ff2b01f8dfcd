//! Cartesian impedance gains that the operator changes live, as the admittance's:
//! validated, then approached at a bounded rate so the force the arm exerts does not jump.
//!
//! The law itself (`tau = g(q) + Jvᵀ (K e + D e') + Jwᵀ (K_r e_r + D_r e_r') - D_joint qd`)
//! lives in the cycle; this holds the gains in force and the ones asked for. The rotational
//! gains act where the arm controls the tool's orientation (`crate::CartesianAxes::Pose`).

use crate::admittance::{ParamError, check_rate, geometric_step, step_factor};

/// Impedance parameters of the tool's position and orientation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpedanceParams {
    /// Stiffness per axis (N/m).
    pub stiffness: [f64; 3],
    /// Damping per axis (N·s/m).
    pub damping: [f64; 3],
    /// Rotational stiffness about each base axis (N·m/rad), on the rotation-vector error.
    pub rotational_stiffness: [f64; 3],
    /// Rotational damping about each base axis (N·m·s/rad).
    pub rotational_damping: [f64; 3],
    /// Joint damping that keeps the joints the task does not constrain still (N·m·s/rad).
    pub joint_damping: f64,
}

impl ImpedanceParams {
    /// Translational stiffness `k` and damping `d` on every axis, rotational `k_rot` and
    /// `d_rot`, joint damping `joint_damping`.
    pub const fn uniform(k: f64, d: f64, k_rot: f64, d_rot: f64, joint_damping: f64) -> Self {
        Self {
            stiffness: [k; 3],
            damping: [d; 3],
            rotational_stiffness: [k_rot; 3],
            rotational_damping: [d_rot; 3],
            joint_damping,
        }
    }
}

/// Allowed impedance gains and their rate of change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpedanceLimits {
    /// Smallest and largest stiffness (N/m).
    pub stiffness: (f64, f64),
    /// Smallest and largest damping (N·s/m).
    pub damping: (f64, f64),
    /// Smallest and largest rotational stiffness (N·m/rad).
    pub rotational_stiffness: (f64, f64),
    /// Smallest and largest rotational damping (N·m·s/rad).
    pub rotational_damping: (f64, f64),
    /// Largest factor by which stiffness and damping change in one second (4.0: at most 4x,
    /// or a quarter, per second), a number greater than 1.
    pub rate_per_s: f64,
}

impl ImpedanceLimits {
    /// K in 0..5000 N/m, D in 0..500 N·s/m (kraken-ctl's configuration ranges), K_r in
    /// 0..500 N·m/rad, D_r in 0..50 N·m·s/rad, at most 4x per second (as the admittance).
    pub const DEFAULT: ImpedanceLimits = ImpedanceLimits {
        stiffness: (0.0, 5000.0),
        damping: (0.0, 500.0),
        rotational_stiffness: (0.0, 500.0),
        rotational_damping: (0.0, 50.0),
        rate_per_s: 4.0,
    };
}

/// The impedance gains in force, moving towards the last ones asked for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveImpedance {
    params: ImpedanceParams,
    target: ImpedanceParams,
    limits: ImpedanceLimits,
}

impl LiveImpedance {
    /// Gains `params`, already in force.
    ///
    /// # Errors
    /// [`ParamError`] for a gain outside `limits` or not finite.
    pub fn new(params: ImpedanceParams, limits: ImpedanceLimits) -> Result<Self, ParamError> {
        validate(&params, &limits)?;
        Ok(Self { params, target: params, limits })
    }

    /// Ask for stiffness `stiffness` and damping `damping` on every axis (the joint damping
    /// stays); they are reached at the limits' rate.
    ///
    /// # Errors
    /// [`ParamError::Stiffness`] / [`ParamError::Damping`] outside the limits,
    /// [`ParamError::NotFinite`]; nothing changes then.
    pub fn set_target(&mut self, stiffness: f64, damping: f64) -> Result<(), ParamError> {
        let t = ImpedanceParams { stiffness: [stiffness; 3], damping: [damping; 3], ..self.target };
        validate(&t, &self.limits)?;
        self.target = t;
        Ok(())
    }

    /// Ask for rotational stiffness `stiffness` (N·m/rad) and damping `damping`
    /// (N·m·s/rad) about every axis; reached at the limits' rate.
    ///
    /// # Errors
    /// As [`Self::set_target`]; nothing changes then.
    pub fn set_rotational_target(&mut self, stiffness: f64, damping: f64) -> Result<(), ParamError> {
        let t = ImpedanceParams {
            rotational_stiffness: [stiffness; 3],
            rotational_damping: [damping; 3],
            ..self.target
        };
        validate(&t, &self.limits)?;
        self.target = t;
        Ok(())
    }

    /// Ask for stiffness and damping on one task axis (0..3 x, y, z in N/m and N·s/m; 3..6
    /// about x, y, z in N·m/rad and N·m·s/rad); reached at the limits' rate.
    ///
    /// # Errors
    /// As [`Self::set_target`], and [`ParamError::Setting`] for an axis past 5.
    pub fn set_axis_target(&mut self, axis: usize, stiffness: f64, damping: f64) -> Result<(), ParamError> {
        let mut t = self.target;
        match axis {
            0..3 => (t.stiffness[axis], t.damping[axis]) = (stiffness, damping),
            3..6 => (t.rotational_stiffness[axis - 3], t.rotational_damping[axis - 3]) = (stiffness, damping),
            _ => return Err(ParamError::Setting("axis")),
        }
        validate(&t, &self.limits)?;
        self.target = t;
        Ok(())
    }

    /// The gains in force.
    pub fn params(&self) -> &ImpedanceParams {
        &self.params
    }

    /// The gains asked for last (a change of one gain composes on these).
    pub fn target(&self) -> &ImpedanceParams {
        &self.target
    }

    /// Advance the gains by one period `dt` towards the target; returns those in force.
    pub fn step(&mut self, dt: f64) -> &ImpedanceParams {
        let rate = step_factor(self.limits.rate_per_s, dt);
        for i in 0..3 {
            self.params.stiffness[i] =
                geometric_step(self.params.stiffness[i], self.target.stiffness[i], 0.01, rate);
            self.params.damping[i] =
                geometric_step(self.params.damping[i], self.target.damping[i], 0.01, rate);
            self.params.rotational_stiffness[i] = geometric_step(
                self.params.rotational_stiffness[i],
                self.target.rotational_stiffness[i],
                0.001,
                rate,
            );
            self.params.rotational_damping[i] = geometric_step(
                self.params.rotational_damping[i],
                self.target.rotational_damping[i],
                0.001,
                rate,
            );
        }
        &self.params
    }
}

fn validate(p: &ImpedanceParams, l: &ImpedanceLimits) -> Result<(), ParamError> {
    check_rate(l.rate_per_s)?;
    let all = p
        .stiffness
        .iter()
        .chain(&p.damping)
        .chain(&p.rotational_stiffness)
        .chain(&p.rotational_damping)
        .chain(core::iter::once(&p.joint_damping));
    if !all.clone().all(|v| v.is_finite()) {
        return Err(ParamError::NotFinite);
    }
    if let Some(&k) = p.stiffness.iter().find(|&&k| k < l.stiffness.0 || k > l.stiffness.1) {
        return Err(ParamError::Stiffness(k));
    }
    if let Some(&d) = p.damping.iter().find(|&&d| d < l.damping.0 || d > l.damping.1) {
        return Err(ParamError::Damping(d));
    }
    let (kr, dr) = (l.rotational_stiffness, l.rotational_damping);
    if let Some(&k) = p.rotational_stiffness.iter().find(|&&k| k < kr.0 || k > kr.1) {
        return Err(ParamError::Stiffness(k));
    }
    if let Some(&d) = p.rotational_damping.iter().find(|&&d| d < dr.0 || d > dr.1) {
        return Err(ParamError::Damping(d));
    }
    if p.joint_damping < 0.0 {
        return Err(ParamError::Damping(p.joint_damping));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab() -> ImpedanceParams {
        ImpedanceParams::uniform(300.0, 30.0, 20.0, 2.0, 1.0)
    }

    #[test]
    fn a_new_target_is_reached_at_the_bounded_rate() {
        let mut z = LiveImpedance::new(lab(), ImpedanceLimits::DEFAULT).unwrap();
        z.set_target(75.0, 15.0).unwrap();
        let dt = 0.002;
        let mut prev = *z.params();
        let mut steps = 0;
        while z.params().stiffness[0] != 75.0 {
            let p = *z.step(dt);
            // Never more than a factor 4^dt per cycle: 4 per second.
            assert!(prev.stiffness[0] / p.stiffness[0] <= 4.0_f64.powf(dt) * (1.0 + 1e-12));
            prev = p;
            steps += 1;
            assert!(steps < 10_000);
        }
        // 300 -> 75 is a factor 4: one second at 4x per second, 500 cycles.
        let expected = (1.0 / dt).round() as i32;
        assert!((steps - expected).abs() <= 1, "{steps} cycles, expected {expected}");
        assert_eq!(z.params().damping, [15.0; 3]);
        assert_eq!(z.params().joint_damping, 1.0);
        assert_eq!(z.params().rotational_stiffness, [20.0; 3], "the rotational gains stay");
        z.set_rotational_target(5.0, 1.0).unwrap();
        for _ in 0..1001 {
            z.step(dt);
        }
        assert_eq!((z.params().rotational_stiffness, z.params().rotational_damping), ([5.0; 3], [1.0; 3]));
        assert_eq!(z.params().stiffness, [75.0; 3]);
    }

    #[test]
    fn out_of_range_and_not_finite_gains_change_nothing() {
        let mut z = LiveImpedance::new(lab(), ImpedanceLimits::DEFAULT).unwrap();
        assert_eq!(z.set_target(-1.0, 10.0), Err(ParamError::Stiffness(-1.0)));
        assert_eq!(z.set_target(6000.0, 10.0), Err(ParamError::Stiffness(6000.0)));
        assert_eq!(z.set_target(100.0, 501.0), Err(ParamError::Damping(501.0)));
        assert_eq!(z.set_target(f64::NAN, 10.0), Err(ParamError::NotFinite));
        assert_eq!(z.set_rotational_target(600.0, 1.0), Err(ParamError::Stiffness(600.0)));
        assert_eq!(z.set_rotational_target(10.0, -1.0), Err(ParamError::Damping(-1.0)));
        assert_eq!(*z.target(), lab());
        assert!(
            LiveImpedance::new(ImpedanceParams { joint_damping: -1.0, ..lab() }, ImpedanceLimits::DEFAULT)
                .is_err()
        );
        for rate_per_s in [1.0, 0.9, f64::NAN] {
            let limits = ImpedanceLimits { rate_per_s, ..ImpedanceLimits::DEFAULT };
            assert!(matches!(LiveImpedance::new(lab(), limits), Err(ParamError::Setting(_))), "{rate_per_s}");
        }
    }
}
