//! Which unknowns a fit has and in which order: the columns of the full regressor.

use kraken_dynamics::{HostChain, PARAMS_PER_LINK};
use serde::{Deserialize, Serialize};

/// Names of the ten standard parameters of a link (thesis eq. 2.5), link frame, inertia
/// about the link origin.
pub const LINK_PARAMETER_NAMES: [&str; PARAMS_PER_LINK] =
    ["m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz"];

/// Names of the six sensor offsets, sensor frame (N, N·m).
pub const OFFSET_NAMES: [&str; 6] =
    ["offset_Fx", "offset_Fy", "offset_Fz", "offset_Mx", "offset_My", "offset_Mz"];

/// The unknowns of a fit, in column order:
/// `[phi_1 .. phi_n (10 n)]`, then if `motor`: per joint `[fv_j, fc_j, Ia_j]` (viscous and
/// Coulomb friction, eq. 2.24-2.25, and the rotor inertia seen at the joint, which only the
/// joint torques see), then if `offset`: the six sensor offsets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    /// Joints of the arm.
    pub dof: usize,
    /// Friction and rotor-inertia columns (needs joint torques to be identifiable).
    pub motor: bool,
    /// Sensor offset columns.
    pub offset: bool,
}

/// Motor columns per joint.
pub const MOTOR_PARAMS_PER_JOINT: usize = 3;

impl Layout {
    /// Number of columns.
    ///
    /// # Panics
    /// When it overflows `usize` (in debug builds; [`Layout::checked_len`] does not).
    pub fn len(&self) -> usize {
        PARAMS_PER_LINK * self.dof
            + if self.motor { MOTOR_PARAMS_PER_JOINT * self.dof } else { 0 }
            + self.offset_len()
    }

    /// Number of columns, `None` when it overflows `usize` (a corrupt `dof` in a file).
    pub fn checked_len(&self) -> Option<usize> {
        let per_joint = PARAMS_PER_LINK + if self.motor { MOTOR_PARAMS_PER_JOINT } else { 0 };
        per_joint.checked_mul(self.dof)?.checked_add(self.offset_len())
    }

    /// Never empty for an arm; for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn offset_len(&self) -> usize {
        if self.offset { 6 } else { 0 }
    }

    /// First motor column (valid when `motor`).
    pub fn motor_start(&self) -> usize {
        PARAMS_PER_LINK * self.dof
    }

    /// First offset column (valid when `offset`).
    pub fn offset_start(&self) -> usize {
        self.len() - self.offset_len()
    }

    /// Name of column `col`: `m_1`, `Izz_2`, `fv_1`, `fc_1`, `Ia_1`, `offset_Fz` (links and
    /// joints counted from 1).
    pub fn name(&self, col: usize) -> String {
        let links = PARAMS_PER_LINK * self.dof;
        if col < links {
            return format!("{}_{}", LINK_PARAMETER_NAMES[col % PARAMS_PER_LINK], col / PARAMS_PER_LINK + 1);
        }
        if self.motor && col < self.offset_start() {
            let k = col - links;
            let name = ["fv", "fc", "Ia"][k % MOTOR_PARAMS_PER_JOINT];
            return format!("{name}_{}", k / MOTOR_PARAMS_PER_JOINT + 1);
        }
        OFFSET_NAMES[col - self.offset_start()].to_owned()
    }

    /// Every column's name.
    pub fn names(&self) -> Vec<String> {
        (0..self.len()).map(|c| self.name(c)).collect()
    }

    /// The values a model gives every column: its standard parameters, its friction, zero
    /// rotor inertia and zero offsets. Used as the a-priori values of parameters the data
    /// cannot separate.
    pub fn prior(&self, chain: &HostChain) -> Vec<f64> {
        let mut out = vec![0.0; self.len()];
        chain.write_parameters(&mut out[..PARAMS_PER_LINK * self.dof]);
        if self.motor {
            for (j, joint) in chain.joints().iter().enumerate() {
                let c = self.motor_start() + MOTOR_PARAMS_PER_JOINT * j;
                out[c] = joint.friction.viscous;
                out[c + 1] = joint.friction.coulomb;
            }
        }
        out
    }
}

/// Which measured channels a fit uses: the six sensor components, and the joint torques
/// (efforts) when logged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Channels {
    /// The base sensor's six components (thesis eq. 2.17).
    pub wrench: bool,
    /// The joint torques (eq. 2.22; with `wrench`, the combined model eq. 2.23).
    pub torques: bool,
}

/// Names of the wrench channels (load on the sensor, sensor frame).
pub const WRENCH_CHANNEL_NAMES: [&str; 6] = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"];

impl Channels {
    /// Number of channels for `dof` joints.
    pub fn count(&self, dof: usize) -> usize {
        (if self.wrench { 6 } else { 0 }) + if self.torques { dof } else { 0 }
    }

    /// Channel names: `Fx` .. `Mz`, then `tau_1` ...
    pub fn names(&self, dof: usize) -> Vec<String> {
        let mut out = Vec::new();
        if self.wrench {
            out.extend(WRENCH_CHANNEL_NAMES.iter().map(|s| (*s).to_owned()));
        }
        if self.torques {
            out.extend((1..=dof).map(|j| format!("tau_{j}")));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_columns() {
        let l = Layout { dof: 2, motor: true, offset: true };
        assert_eq!(l.len(), 20 + 6 + 6);
        let n = l.names();
        assert_eq!(n[0], "m_1");
        assert_eq!(n[19], "Izz_2");
        assert_eq!(n[20], "fv_1");
        assert_eq!(n[25], "Ia_2");
        assert_eq!(n[28], "offset_Fz");
        assert_eq!(n.len(), l.len());
        assert_eq!(l.checked_len(), Some(l.len()));
        assert_eq!(Layout { dof: usize::MAX / 4, motor: false, offset: true }.checked_len(), None);
    }
}
