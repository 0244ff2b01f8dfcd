//! Names of the small integers in the sample and the commands: phases, modes, fault bits.

use kraken_control::{Fault, Mode};

/// Mode code of position control (`kraken_control::Mode::Position as u32`).
pub const MODE_POSITION: u32 = Mode::Position as u32;
/// Mode code of joint admittance.
pub const MODE_JOINT_ADMITTANCE: u32 = Mode::JointAdmittance as u32;
/// Mode code of Cartesian admittance.
pub const MODE_CARTESIAN_ADMITTANCE: u32 = Mode::CartesianAdmittance as u32;
/// Mode code of Cartesian impedance.
pub const MODE_IMPEDANCE: u32 = Mode::Impedance as u32;

/// The mode of a code, as `kraken_control::Mode` ([`Mode::from_code`]).
pub fn mode_of(code: u32) -> Option<Mode> {
    Mode::from_code(code)
}

/// A mode's display name ([`Mode::label`]); `None` for an unknown code (255 in a sample:
/// not running).
pub fn mode_name(code: u32) -> Option<&'static str> {
    Mode::from_code(code).map(Mode::label)
}

/// The code of a mode name (`Mode`'s `FromStr`: ASCII case-insensitive, `-` or `_`,
/// `admittance` for Cartesian).
pub fn parse_mode(name: &str) -> Option<u32> {
    name.parse::<Mode>().ok().map(|m| m as u32)
}

/// A phase code's name ([`kraken_control::Phase::name_of_code`]).
pub fn phase_name(code: u8) -> &'static str {
    kraken_control::Phase::name_of_code(code)
}

/// The names of the faults set in `bits` (bit `Fault as u8`), in bit order; bits without
/// a fault are skipped.
pub fn fault_names(bits: u32) -> impl Iterator<Item = &'static str> {
    Fault::ALL.into_iter().filter(move |&f| bits & (1 << f as u8) != 0).map(Fault::name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_bits_follow_the_order_of_the_names() {
        let expected = [
            "position limit",
            "velocity limit",
            "torque limit",
            "voltage limit",
            "not finite",
            "sensor stale",
            "sensor saturated",
            "sensor fault",
            "encoder jump",
            "encoder fault",
            "drive fault",
            "collision",
            "overrun",
        ];
        for (i, name) in expected.iter().enumerate() {
            assert_eq!(fault_names(1 << i).collect::<Vec<_>>(), [*name]);
        }
        assert_eq!(
            fault_names(0b1_0000_0000_0101).collect::<Vec<_>>(),
            ["position limit", "torque limit", "overrun"]
        );
        assert_eq!(fault_names(1 << 31).count(), 0);
    }

    #[test]
    fn modes_parse_and_name() {
        assert_eq!(parse_mode("position"), Some(0));
        assert_eq!(parse_mode("Joint_Admittance"), Some(1));
        assert_eq!(parse_mode("admittance"), Some(2));
        assert_eq!(parse_mode("impedance"), Some(3));
        assert_eq!(parse_mode("force"), None);
        assert_eq!(mode_name(2), Some("Cartesian admittance"));
        assert_eq!(mode_name(255), None);
        for m in [Mode::Position, Mode::JointAdmittance, Mode::CartesianAdmittance, Mode::Impedance] {
            assert_eq!(mode_of(m as u32), Some(m));
        }
        assert_eq!(phase_name(3), "running");
    }
}
