//! What the simulated arm meets: scripted pushes, spring-damper obstacles, the cable that
//! spoiled the thesis' identification, a current, and a moving ROV base.

use kraken_dynamics::{BaseMotion, GRAVITY_EARTH, Vec3};

/// How many items of each kind a world holds (fixed, so the simulator needs no allocation).
pub const MAX_ITEMS: usize = 4;

/// The ramp in and out of a push as kraken-ctl's scenarios script it (s).
pub const PUSH_RAMP_S: f64 = 0.3;

/// A force scripted in time at a point of a link (the thesis' "virtual force").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScriptedForce {
    /// Link index (0 = the link of joint 1).
    pub link: usize,
    /// Point of application in the link frame (m).
    pub point_link: Vec3,
    /// Force in the base frame at full strength (N).
    pub force_base: Vec3,
    /// Start time (s).
    pub start_s: f64,
    /// Time at full strength (s), after the ramp up and before the ramp down.
    pub hold_s: f64,
    /// Linear ramp time up and down (s); 0 for a step.
    pub ramp_s: f64,
}

impl ScriptedForce {
    /// Strength 0..=1 at time `t`.
    pub fn profile(&self, t: f64) -> f64 {
        let x = t - self.start_s;
        let r = self.ramp_s;
        if x < 0.0 || x > 2.0 * r + self.hold_s {
            0.0
        } else if r > 0.0 && x < r {
            x / r
        } else if r > 0.0 && x > r + self.hold_s {
            (2.0 * r + self.hold_s - x) / r
        } else {
            1.0
        }
    }
}

/// A plane obstacle that pushes back like a spring and damper when a link point enters it
/// (the thesis' spring-like obstacle, Fig. 4.19-4.22).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Link index of the probing point.
    pub link: usize,
    /// Probing point in the link frame (m).
    pub point_link: Vec3,
    /// Unit normal of the surface in the base frame, pointing into free space.
    pub normal_base: Vec3,
    /// The surface is `normal . x = offset_m` (m); points with `normal . x < offset_m` are inside.
    pub offset_m: f64,
    /// Stiffness (N/m).
    pub stiffness: f64,
    /// Damping (N·s/m), only while in contact and never pulling.
    pub damping: f64,
}

impl Obstacle {
    /// Contact force (base frame, N) on the point at `p` moving at `v` (base frame).
    pub fn force(&self, p: &Vec3, v: &Vec3) -> Vec3 {
        let depth = self.offset_m - self.normal_base.dot(p);
        if depth <= 0.0 {
            return Vec3::zeros();
        }
        let push = self.stiffness * depth - self.damping * self.normal_base.dot(v);
        self.normal_base * push.max(0.0)
    }
}

/// A cable anchored on the ROV frame (not through the sensor) and tied to a link: an
/// elastic, configuration-dependent load on the arm that the base sensor feels, as in the
/// thesis lab.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cable {
    /// Link the cable is tied to.
    pub link: usize,
    /// Tie point in the link frame (m).
    pub point_link: Vec3,
    /// Anchor in the base frame (m).
    pub anchor_base: Vec3,
    /// Tension at `rest_length_m` (N).
    pub preload_n: f64,
    /// Length at which the tension is the preload (m).
    pub rest_length_m: f64,
    /// Tension per metre of stretch (N/m); a slack cable pulls with zero.
    pub stiffness: f64,
}

impl Cable {
    /// Force on the link (base frame, N) with the tie point at `p`.
    pub fn force(&self, p: &Vec3) -> Vec3 {
        let d = self.anchor_base - p;
        let len = d.norm();
        if len < 1e-9 {
            return Vec3::zeros();
        }
        let tension = (self.preload_n + self.stiffness * (len - self.rest_length_m)).max(0.0);
        d * (tension / len)
    }
}

/// A sinusoidal heave and roll of the ROV base, and the gravity it sees.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BaseProfile {
    /// Heave amplitude along base z (m).
    pub heave_m: f64,
    /// Heave frequency (Hz).
    pub heave_hz: f64,
    /// Roll amplitude about base x (rad).
    pub roll_rad: f64,
    /// Roll frequency (Hz).
    pub roll_hz: f64,
}

impl BaseProfile {
    /// Base motion and gravity in base coordinates at time `t`: heave
    /// `z = A sin(w t)`, roll `phi = B sin(w t)`; gravity `(0, 0, -g)` in the world
    /// seen from the rolled base; the water (a `current` in the world, m/s) relative to
    /// the heaving base.
    pub fn at(&self, t: f64, current: &Vec3) -> BaseMotion {
        let tau = core::f64::consts::TAU;
        let (wh, wr) = (tau * self.heave_hz, tau * self.roll_hz);
        let phi = self.roll_rad * libm::sin(wr * t);
        let phid = self.roll_rad * wr * libm::cos(wr * t);
        let phidd = -self.roll_rad * wr * wr * libm::sin(wr * t);
        let heave_acc_world = Vec3::new(0.0, 0.0, -self.heave_m * wh * wh * libm::sin(wh * t));
        let heave_vel_world = Vec3::new(0.0, 0.0, self.heave_m * wh * libm::cos(wh * t));
        // World to base coordinates: the base is rolled by phi about x.
        let (s, c) = (libm::sin(phi), libm::cos(phi));
        let to_base = |v: Vec3| Vec3::new(v.x, c * v.y + s * v.z, -s * v.y + c * v.z);
        BaseMotion {
            gravity: to_base(Vec3::new(0.0, 0.0, -GRAVITY_EARTH)),
            angular_velocity: Vec3::new(phid, 0.0, 0.0),
            angular_acceleration: Vec3::new(phidd, 0.0, 0.0),
            linear_acceleration: to_base(heave_acc_world),
            water_velocity: to_base(current - heave_vel_world),
        }
    }
}

/// Everything outside the arm. The water is the arm's own model's
/// ([`Chain::set_water`](kraken_dynamics::Chain::set_water) on the simulated chain): the
/// plant integrates the same buoyancy, added mass and drag the controller's model holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct World {
    /// Scripted forces.
    pub forces: [Option<ScriptedForce>; MAX_ITEMS],
    /// Obstacles.
    pub obstacles: [Option<Obstacle>; MAX_ITEMS],
    /// A cable, if any.
    pub cable: Option<Cable>,
    /// Base motion, if the base moves; else at rest under `(0, 0, -g)`.
    pub base: Option<BaseProfile>,
    /// A constant current in the world frame (m/s), felt by an arm in water.
    pub current: Vec3,
}

impl World {
    /// Nothing: a lab arm in air on a fixed base.
    pub const EMPTY: World = World {
        forces: [None; MAX_ITEMS],
        obstacles: [None; MAX_ITEMS],
        cable: None,
        base: None,
        current: Vec3::new(0.0, 0.0, 0.0),
    };

    /// The base motion, gravity and the water's velocity at time `t`.
    pub fn base_motion(&self, t: f64) -> BaseMotion {
        match &self.base {
            Some(b) => b.at(t, &self.current),
            None => BaseMotion { water_velocity: self.current, ..BaseMotion::EARTH },
        }
    }
}

impl Default for World {
    fn default() -> Self {
        Self::EMPTY
    }
}
