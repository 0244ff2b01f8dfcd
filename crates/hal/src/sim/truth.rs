//! The simulated arm's own truth: a perturbed copy of the nominal model, drawn from a seed,
//! so that the controller and the identification meet an arm that is not their model.
//!
//! # The terms
//! Each is on or off by name ([`TruthTerms`]); every draw is uniform within the documented
//! range of [`TruthRanges`] ([`TruthRanges::DEFAULT`] says the defaults and why):
//!
//! | name | what differs from the model |
//! |---|---|
//! | `inertia` | each link's mass, centre of mass and inertia (kept physical, see below) |
//! | `joint_offsets` | each joint's zero against its encoder |
//! | `mounting` | the sensor's pose in the base frame (rotation and translation) |
//! | `amplifier_gains` | each amplifier's transconductance (A/V) |
//! | `friction` | viscous and Coulomb levels, a Stribeck rise at low speed, the harmonic drive's position ripple (cogging); no backlash (see [`TruthRanges`]) |
//! | `cable` | the thesis' cable: the motors' leads pulling on link 1 from the frame, elastic and pose-dependent |
//!
//! # Physical by construction
//! A link's inertia is perturbed through its mass distribution's second moments about the
//! centre of mass, `Σ = tr(I)/2 · 1 − I` (positive semi-definite exactly when the inertia is
//! physical): the perturbed `Σ' = (1+δm) D Σ D` with `D` a positive diagonal stays positive
//! semi-definite, so `I' = tr(Σ') · 1 − Σ'` satisfies the triangle inequalities whatever is
//! drawn. The centre of mass moves by at most a fraction of the link's radius of gyration.
//!
//! The truth is the plant's business only: the controller and the identification are given
//! the nominal model and never see it (kraken-ctl writes it beside the log for comparison).

use super::models::{JointEffects, SimConfig};
use super::world::Cable;
use kraken_dynamics::{Chain, Mat3, Pose, RigidInertia, Vec3};
use kraken_rng::Rng;
use nalgebra::{Rotation3, Translation3};

/// Which terms of the truth differ from the model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TruthTerms {
    /// Links' mass, centre of mass, inertia.
    pub inertia: bool,
    /// Joints' zeros.
    pub joint_offsets: bool,
    /// The sensor's mounting.
    pub mounting: bool,
    /// The amplifiers' gains.
    pub amplifier_gains: bool,
    /// Friction and cogging.
    pub friction: bool,
    /// The cable's pull.
    pub cable: bool,
}

/// A term name that is not one of [`TruthTerms::NAMES`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownTerm;

impl core::fmt::Display for UnknownTerm {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("unknown truth term (known:")?;
        for (i, name) in TruthTerms::NAMES.iter().enumerate() {
            f.write_str(if i == 0 { " " } else { ", " })?;
            f.write_str(name)?;
        }
        f.write_str(")")
    }
}

impl core::error::Error for UnknownTerm {}

impl TruthTerms {
    /// The model itself: today's simulator.
    pub const NONE: TruthTerms = TruthTerms {
        inertia: false,
        joint_offsets: false,
        mounting: false,
        amplifier_gains: false,
        friction: false,
        cable: false,
    };
    /// Every term.
    pub const ALL: TruthTerms = TruthTerms {
        inertia: true,
        joint_offsets: true,
        mounting: true,
        amplifier_gains: true,
        friction: true,
        cable: true,
    };
    /// The terms' names, in the order of the fields.
    pub const NAMES: [&'static str; 6] =
        ["inertia", "joint_offsets", "mounting", "amplifier_gains", "friction", "cable"];

    /// These terms with `name` on.
    ///
    /// # Errors
    /// [`UnknownTerm`] for a name not in [`TruthTerms::NAMES`].
    pub fn with(mut self, name: &str) -> Result<Self, UnknownTerm> {
        *self.flag(name).ok_or(UnknownTerm)? = true;
        Ok(self)
    }

    /// Whether the term `name` is on (`None` for an unknown name).
    pub fn get(&self, name: &str) -> Option<bool> {
        let mut copy = *self;
        copy.flag(name).map(|f| *f)
    }

    fn flag(&mut self, name: &str) -> Option<&mut bool> {
        Some(match name {
            "inertia" => &mut self.inertia,
            "joint_offsets" => &mut self.joint_offsets,
            "mounting" => &mut self.mounting,
            "amplifier_gains" => &mut self.amplifier_gains,
            "friction" => &mut self.friction,
            "cable" => &mut self.cable,
            _ => return None,
        })
    }
}

/// How far the truth may be from the model: each value is drawn uniformly in `±range`
/// (relative ranges as fractions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthRanges {
    /// Link mass, relative (0.15: ±15 %).
    pub mass: f64,
    /// Centre-of-mass shift per axis, as a fraction of the link's radius of gyration.
    pub com: f64,
    /// Second moments of the mass distribution per link axis, relative.
    pub inertia: f64,
    /// Joint zero (rad).
    pub joint_offset_rad: f64,
    /// Sensor mounting rotation per axis (rad).
    pub mounting_rad: f64,
    /// Sensor mounting translation per axis (m).
    pub mounting_m: f64,
    /// Amplifier gain, relative.
    pub amplifier_gain: f64,
    /// Viscous and Coulomb friction levels, relative.
    pub friction: f64,
    /// Stribeck rise: the breakaway torque exceeds the Coulomb level by a fraction drawn in
    /// `[0, stribeck]` of it.
    pub stribeck: f64,
    /// Cogging amplitude: at most this fraction of the joint's Coulomb level (N·m per N·m).
    pub cogging: f64,
}

impl TruthRanges {
    /// The default ranges: an arm built to drawing with catalogue parts (see the module
    /// table). **Assumed** values: mass ±15 %, centre of mass ±15 % of the radius of
    /// gyration, second moments ±20 %, joint zeros ±10 mrad (0.57°), mounting ±20 mrad
    /// and ±3 mm, amplifier gains ±10 %, friction ±30 % with a Stribeck rise up to +50 %,
    /// cogging up to 10 % of the Coulomb level.
    ///
    /// There is no backlash: a harmonic drive has almost none, and its lost motion is the
    /// flexspline's compliance, which needs the rotor as a body of its own on a stiff spring.
    /// Neither simple form is honest: the encoder jumping across the band with the torque's
    /// sign makes a 500 Hz PD chatter across it, and the rotor crossing a rigid gap and
    /// meeting the link inelastically rattles at the 8 kHz step.
    pub const DEFAULT: TruthRanges = TruthRanges {
        mass: 0.15,
        com: 0.15,
        inertia: 0.20,
        joint_offset_rad: 0.010,
        mounting_rad: 0.020,
        mounting_m: 0.003,
        amplifier_gain: 0.10,
        friction: 0.30,
        stribeck: 0.50,
        cogging: 0.10,
    };
}

impl Default for TruthRanges {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The harmonic drive's ripple: two cycles per wave-generator turn, so 200 per output turn
/// through the FHA-8C's 100:1 gear.
pub const COGGING_CYCLES_PER_REV: f64 = 200.0;
/// The Stribeck velocity (rad/s): below it the breakaway torque shows.
pub const STRIBECK_VELOCITY_RAD_S: f64 = 0.05;

/// One drawn truth: what the plant's arm is, against the model it was drawn from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth<const N: usize> {
    /// The seed it was drawn from.
    pub seed: u64,
    /// The terms drawn.
    pub terms: TruthTerms,
    /// The plant's links (the model's when `inertia` is off).
    pub links: [RigidInertia; N],
    /// Added to each joint's offset (rad).
    pub joint_offset: [f64; N],
    /// The sensor's true pose against its modelled one: `true = modelled · mounting`.
    pub mounting: Pose,
    /// Each amplifier's gain against its model (1: exact).
    pub amplifier_gain: [f64; N],
    /// Each joint's viscous and Coulomb level against the model's (1: exact).
    pub friction_scale: [f64; N],
    /// Each joint's effects that the model has no term for.
    pub effects: [JointEffects; N],
    /// The cable, when on.
    pub cable: Option<Cable>,
}

impl<const N: usize> Truth<N> {
    /// The model itself.
    pub fn nominal(chain: &Chain<N>) -> Self {
        Self {
            seed: 0,
            terms: TruthTerms::NONE,
            links: core::array::from_fn(|i| chain.links().get(i).map_or(RigidInertia::ZERO, |l| l.inertia)),
            joint_offset: [0.0; N],
            mounting: Pose::identity(),
            amplifier_gain: [1.0; N],
            friction_scale: [1.0; N],
            effects: [JointEffects::NONE; N],
            cable: None,
        }
    }

    /// Draw the truth of `chain` (the model) from `seed`: the `terms` on, within `ranges`.
    /// The same seed and terms always give the same arm; a term's draws do not depend on
    /// which other terms are on.
    pub fn draw(chain: &Chain<N>, seed: u64, terms: TruthTerms, ranges: &TruthRanges) -> Self {
        let mut t = Self::nominal(chain);
        t.seed = seed;
        t.terms = terms;
        // One stream per term, so that switching one term leaves the others' draws alone.
        let stream = |k: u64| Rng::new(seed ^ k.wrapping_mul(0xA076_1D64_78BD_642F));
        let dof = chain.dof().min(N);
        if terms.inertia {
            let mut rng = stream(1);
            for i in 0..dof {
                t.links[i] = perturbed_inertia(&t.links[i], &mut rng, ranges);
            }
        }
        if terms.joint_offsets {
            let mut rng = stream(2);
            for v in t.joint_offset.iter_mut().take(dof) {
                *v = rng.uniform(-ranges.joint_offset_rad, ranges.joint_offset_rad);
            }
        }
        if terms.mounting {
            let mut rng = stream(3);
            let mut d = || rng.uniform(-ranges.mounting_rad, ranges.mounting_rad);
            let r = Rotation3::from_euler_angles(d(), d(), d());
            let mut m = || rng.uniform(-ranges.mounting_m, ranges.mounting_m);
            t.mounting = Pose::from_parts(Translation3::new(m(), m(), m()), r);
        }
        if terms.amplifier_gains {
            let mut rng = stream(4);
            for g in t.amplifier_gain.iter_mut().take(dof) {
                *g = 1.0 + rng.uniform(-ranges.amplifier_gain, ranges.amplifier_gain);
            }
        }
        if terms.friction {
            let mut rng = stream(5);
            for i in 0..dof {
                t.friction_scale[i] = 1.0 + rng.uniform(-ranges.friction, ranges.friction);
                let coulomb = chain.joints()[i].friction.coulomb * t.friction_scale[i];
                t.effects[i] = JointEffects {
                    stribeck_rise_nm: coulomb * rng.uniform(0.0, ranges.stribeck),
                    stribeck_velocity_rad_s: STRIBECK_VELOCITY_RAD_S,
                    cogging_nm: coulomb * rng.uniform(0.0, ranges.cogging),
                    cogging_cycles_per_rev: COGGING_CYCLES_PER_REV,
                    cogging_phase_rad: rng.uniform(0.0, core::f64::consts::TAU),
                };
            }
        }
        if terms.cable && dof > 0 {
            t.cable = Some(thesis_cable(chain));
        }
        t
    }

    /// Make `cfg`'s plant this truth: its chain's links, joint zeros and friction, the
    /// sensor's mounting, the amplifiers' gains, the joints' extra effects and the cable (in
    /// place of any in the world). `cfg.chain` must be the model the truth was drawn from.
    ///
    /// # Errors
    /// A value that is not finite (the chain refuses it); `cfg` is then partly changed.
    pub fn apply(&self, cfg: &mut SimConfig<N>) -> Result<(), kraken_dynamics::ModelError> {
        if self.terms == TruthTerms::NONE {
            return Ok(());
        }
        let dof = cfg.chain.dof().min(N);
        for i in 0..dof {
            if self.terms.inertia {
                cfg.chain.set_link_inertia(i, self.links[i])?;
            }
            if self.terms.joint_offsets {
                let o = cfg.chain.joints()[i].offset;
                cfg.chain.set_joint_offset(i, o + self.joint_offset[i])?;
            }
            if self.terms.friction {
                let mut f = cfg.chain.joints()[i].friction;
                f.viscous *= self.friction_scale[i];
                f.coulomb *= self.friction_scale[i];
                cfg.chain.set_friction(i, f)?;
            }
            cfg.motors[i].drive.amps_per_volt *= self.amplifier_gain[i];
        }
        cfg.sensor.sensor_in_base *= self.mounting;
        cfg.joint_effects = self.effects;
        if self.cable.is_some() {
            cfg.world.cable = self.cable;
        }
        Ok(())
    }
}

/// `link` with its mass, centre of mass and second moments perturbed within `ranges`,
/// physical whatever is drawn (see the module docs).
fn perturbed_inertia(link: &RigidInertia, rng: &mut Rng, ranges: &TruthRanges) -> RigidInertia {
    let mass_scale = 1.0 + rng.uniform(-ranges.mass, ranges.mass);
    let sigma = Mat3::identity() * (link.inertia_com.trace() / 2.0) - link.inertia_com;
    let d = Mat3::from_diagonal(&Vec3::from_fn(|_, _| {
        libm::sqrt(1.0 + rng.uniform(-ranges.inertia, ranges.inertia))
    }));
    let sigma = (d * sigma * d) * mass_scale;
    let sigma = (sigma + sigma.transpose()) * 0.5;
    let inertia_com = Mat3::identity() * sigma.trace() - sigma;
    let gyration =
        if link.mass > 0.0 { libm::sqrt(link.inertia_com.trace() / (2.0 * link.mass)) } else { 0.0 };
    let shift = Vec3::from_fn(|_, _| rng.uniform(-ranges.com, ranges.com) * gyration);
    RigidInertia { mass: link.mass * mass_scale, com: link.com + shift, inertia_com }
}

/// The thesis' cable: its assembly left the motors' leads suspended, pulling on the arm and
/// on the sensor, felt as a residual force whenever the arm left its initial position.
/// Here: tied to link 1, 5 cm along its frame's x axis, anchored on the frame 25 cm further
/// out at the start pose (`q = 0`), 1 N of preload there and 100 N/m of stretch, so that
/// the pull grows as the arm turns away. **Assumed** values: the thesis names the effect,
/// not the numbers.
fn thesis_cable<const N: usize>(chain: &Chain<N>) -> Cable {
    let tie = Vec3::new(0.05, 0.0, 0.0);
    let zero = kraken_dynamics::JointVector::<N>::zeros();
    let p0 = chain.link_poses(&zero).first().map_or(tie, |p| (p * nalgebra::Point3::from(tie)).coords);
    let out = Vec3::new(p0.x, p0.y, 0.0);
    let out = if out.norm() > 1e-6 { out.normalize() } else { Vec3::x() };
    Cable {
        link: 0,
        point_link: tie,
        anchor_base: p0 + out * 0.25,
        preload_n: 1.0,
        rest_length_m: 0.25,
        stiffness: 100.0,
    }
}
