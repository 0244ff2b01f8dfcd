//! The lab arm's tool, the plane obstacle it meets, and a controller's spring in series with it.

use anyhow::{Result, anyhow};
use kraken_dynamics::{JointVector, Vec3, models};

use super::config::{num, vec3};

/// The lab arm's tool relative to joint 1's axis (the base z axis), at the joints `q`.
pub(super) fn tool(q: [f64; 2]) -> Vec3 {
    models::lab_2dof().tool_pose(&JointVector::<2>::from(q)).translation.vector
}

/// The torque about joint 1's axis (base z) of the force `f` at the tool at `q`.
pub(super) fn torque_z(q: [f64; 2], f: &Vec3) -> f64 {
    tool(q).cross(f).z
}

/// A plane obstacle of a log's configuration, its first `[[sim.obstacles]]`: a point of
/// its surface, its normal into free space, its stiffness (N/m).
pub(super) struct Wall {
    point: Vec3,
    normal: Vec3,
    pub(super) stiffness: f64,
}

impl Wall {
    /// The first `[[sim.obstacles]]` of `config`.
    pub(super) fn of(config: &toml::Table) -> Result<Self> {
        let wall = config
            .get("sim")
            .and_then(|s| s.get("obstacles"))
            .and_then(|o| o.as_array())
            .and_then(|a| a.first())
            .and_then(|o| o.as_table())
            .ok_or_else(|| anyhow!("the scenario has no [[sim.obstacles]]"))?;
        Ok(Self {
            point: vec3(wall.get("point_m")).ok_or_else(|| anyhow!("sim.obstacles.point_m"))?,
            normal: vec3(wall.get("normal")).ok_or_else(|| anyhow!("sim.obstacles.normal"))?.normalize(),
            stiffness: wall
                .get("stiffness_n_m")
                .and_then(num)
                .ok_or_else(|| anyhow!("sim.obstacles.stiffness_n_m"))?,
        })
    }

    /// The torque about joint 1 of the wall's push on the tool, joint 2 at `q2`.
    fn torque(&self, q: f64, q2: f64) -> f64 {
        let depth = self.normal.dot(&(self.point - tool([q, q2]))).max(0.0);
        torque_z([q, q2], &(self.normal * (self.stiffness * depth)))
    }

    /// Joint 1 where the tool meets the surface, between `free` (outside) and `inside`.
    pub(super) fn contact(&self, free: f64, inside: f64, q2: f64) -> f64 {
        let (mut lo, mut hi) = (free, inside);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.normal.dot(&(self.point - tool([mid, q2]))) > 0.0 { hi = mid } else { lo = mid }
        }
        hi
    }
}

/// The controller's spring and the wall in series: joint 1 where `spring(q) + wall(q) +
/// bias = 0` (the spring's torque about joint 1 towards the reference `q_ref`, the wall's,
/// and a constant such as a friction torque), by bisection between the free side and the
/// reference: `(q, the wall's torque)`.
pub(super) fn series_equilibrium(
    q_ref: f64,
    q2: f64,
    spring: impl Fn(f64) -> f64,
    wall: &Wall,
    bias: f64,
) -> Option<(f64, f64)> {
    let f = |q: f64| spring(q) + wall.torque(q, q2) + bias;
    let (mut lo, mut hi) = (q_ref - 1.5, q_ref);
    if f(lo).signum() == f(hi).signum() {
        return None;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid).signum() == f(lo).signum() { lo = mid } else { hi = mid }
    }
    let q = 0.5 * (lo + hi);
    Some((q, wall.torque(q, q2)))
}
