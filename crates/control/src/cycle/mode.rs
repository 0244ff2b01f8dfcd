//! The running arm's modes and the controller's phases, with the names Python, the logs
//! and the operators use.

/// What the running arm does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Mode {
    /// Follow the trajectory with the PD loop.
    Position = 0,
    /// Joint-space admittance: each joint yields to its external torque.
    JointAdmittance = 1,
    /// Cartesian admittance: the tool yields to the external force.
    CartesianAdmittance = 2,
    /// Cartesian impedance: torque from the tool's motion error, no position loop.
    Impedance = 3,
}

impl Mode {
    /// Every mode, in code order.
    pub const ALL: [Mode; 4] =
        [Mode::Position, Mode::JointAdmittance, Mode::CartesianAdmittance, Mode::Impedance];

    /// The mode's name, as Python and the logs spell it: `position`, `joint_admittance`,
    /// `cartesian_admittance`, `impedance`. [`str::parse`] takes it back (and kebab case,
    /// as kraken-ctl's configuration and host-cli write it).
    pub fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::JointAdmittance => "joint_admittance",
            Self::CartesianAdmittance => "cartesian_admittance",
            Self::Impedance => "impedance",
        }
    }

    /// The mode for people: `position`, `joint admittance`, `Cartesian admittance`,
    /// `impedance` (host-cli monitor, Foxglove).
    pub fn label(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::JointAdmittance => "joint admittance",
            Self::CartesianAdmittance => "Cartesian admittance",
            Self::Impedance => "impedance",
        }
    }

    /// The mode of a code (`Mode as u8`); `None` for another number (255 in a telemetry
    /// sample: not running).
    pub fn from_code(code: u32) -> Option<Mode> {
        Self::ALL.into_iter().find(|m| *m as u32 == code)
    }
}

/// A name that is no mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownMode;

impl core::fmt::Display for UnknownMode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(
            "unknown mode (position, joint_admittance, cartesian_admittance or admittance, impedance)",
        )
    }
}

impl core::error::Error for UnknownMode {}

impl core::str::FromStr for Mode {
    type Err = UnknownMode;

    /// A [`Mode::name`], ASCII case-insensitive, with `-` or `_` between words; also
    /// `admittance` (Cartesian) and `cartesian_impedance`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let is = |canonical: &str| {
            canonical.len() == s.len()
                && canonical
                    .bytes()
                    .zip(s.bytes())
                    .all(|(c, g)| c == if g == b'-' { b'_' } else { g.to_ascii_lowercase() })
        };
        if let Some(m) = Self::ALL.into_iter().find(|m| is(m.name())) {
            return Ok(m);
        }
        if is("admittance") {
            Ok(Self::CartesianAdmittance)
        } else if is("cartesian_impedance") {
            Ok(Self::Impedance)
        } else {
            Err(UnknownMode)
        }
    }
}

/// Where the controller is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Waiting for the first valid measurements.
    Init,
    /// Holding still and averaging the sensor to find its bias.
    Tare,
    /// Tared, holding position, waiting for a start.
    Ready,
    /// Running a mode.
    Running(Mode),
    /// A latched fault; its safe state is in force.
    Fault,
}

impl Phase {
    /// `init`, `tare`, `ready`, `running`, `fault` (Python, the logs, host-cli).
    pub fn name(self) -> &'static str {
        Self::name_of_code(self.code())
    }

    /// The name of a [`Phase::code`]; `unknown` for another number.
    pub fn name_of_code(code: u8) -> &'static str {
        match code {
            0 => "init",
            1 => "tare",
            2 => "ready",
            3 => "running",
            4 => "fault",
            _ => "unknown",
        }
    }

    /// A small integer for telemetry: 0 init, 1 tare, 2 ready, 3 running, 4 fault.
    pub fn code(self) -> u8 {
        match self {
            Self::Init => 0,
            Self::Tare => 1,
            Self::Ready => 2,
            Self::Running(_) => 3,
            Self::Fault => 4,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one table of mode and phase names: each name parses back to its mode, in the
    /// spellings the configuration (kebab), Python (snake) and operators use.
    #[test]
    fn mode_and_phase_names_round_trip() {
        for m in Mode::ALL {
            assert_eq!(m.name().parse::<Mode>(), Ok(m));
            assert_eq!(m.name().replace('_', "-").to_uppercase().parse::<Mode>(), Ok(m));
            assert_eq!(Mode::from_code(m as u32), Some(m));
        }
        assert_eq!("admittance".parse::<Mode>(), Ok(Mode::CartesianAdmittance));
        assert_eq!(" cartesian-impedance ".parse::<Mode>(), Ok(Mode::Impedance));
        assert_eq!("force".parse::<Mode>(), Err(UnknownMode));
        assert_eq!("joint_admittanc".parse::<Mode>(), Err(UnknownMode));
        assert_eq!(Mode::from_code(4), None);
        assert_eq!(Mode::CartesianAdmittance.label(), "Cartesian admittance");
        let phases = [Phase::Init, Phase::Tare, Phase::Ready, Phase::Running(Mode::Impedance), Phase::Fault];
        let names: [&str; 5] = core::array::from_fn(|i| phases[i].name());
        assert_eq!(names, ["init", "tare", "ready", "running", "fault"]);
        assert_eq!(Phase::name_of_code(9), "unknown");
    }
}
