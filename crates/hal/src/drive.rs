//! Motor drives, commanded in volts, with their enable output, brakes and E-stop input; and
//! the drive model that turns torque into volts.

use crate::error::ErrorType;

/// A set of joints, bit `i` for joint `i`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct JointMask(pub u32);

impl JointMask {
    /// No joint.
    pub const NONE: JointMask = JointMask(0);

    /// True if joint `i` is in the set.
    pub fn contains(self, i: usize) -> bool {
        i < 32 && self.0 & (1 << i) != 0
    }

    /// This set with joint `i` added.
    #[must_use]
    pub fn with(self, i: usize) -> Self {
        if i < 32 { Self(self.0 | (1 << i)) } else { self }
    }

    /// True if no joint is set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// An analog current-command amplifier driving a geared motor: volts -> current ->
/// output torque, `tau = torque_constant * amps_per_volt * v`, limited to `max_torque`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveModel {
    /// Amplifier transconductance (A per V of command).
    pub amps_per_volt: f64,
    /// Output-side torque constant (N·m/A), gear included.
    pub torque_constant: f64,
    /// Largest output torque (N·m).
    pub max_torque: f64,
    /// Command range: `[-volt_limit, volt_limit]` (V).
    pub volt_limit: f64,
}

impl DriveModel {
    /// SC-610 amplifier on an FHA-8C-100 (thesis Table 3.2: 2.7 N·m/A at the output,
    /// 44.8 N·m peak). The amplifier's scaling is not in the thesis; **assumed**: full
    /// command (+-10 V) gives the motor's peak torque, 44.8 / 2.7 / 10 = 1.66 A/V.
    pub const SC610_FHA8C: DriveModel = DriveModel {
        amps_per_volt: 44.8 / 2.7 / 10.0,
        torque_constant: 2.7,
        max_torque: 44.8,
        volt_limit: 10.0,
    };

    /// This amplifier's scaling for a joint whose peak torque is `max_torque` (N·m): full
    /// command gives that torque, as [`Self::SC610_FHA8C`] gives the FHA-8C's (a larger
    /// joint of the 7-joint arm with a drive sized to it).
    pub const fn sized_for(self, max_torque: f64) -> Self {
        Self { amps_per_volt: max_torque / self.torque_constant / self.volt_limit, max_torque, ..self }
    }

    /// Output torque (N·m) per volt of command.
    pub fn torque_per_volt(&self) -> f64 {
        self.torque_constant * self.amps_per_volt
    }

    /// The command (V) for a torque (N·m), clamped to the command range.
    pub fn volts_for_torque(&self, torque_nm: f64) -> f64 {
        (torque_nm / self.torque_per_volt()).clamp(-self.volt_limit, self.volt_limit)
    }

    /// The torque (N·m) a command (V) asks for, within the torque limit.
    pub fn torque_for_volts(&self, volts: f64) -> f64 {
        let v = volts.clamp(-self.volt_limit, self.volt_limit);
        (v * self.torque_per_volt()).clamp(-self.max_torque, self.max_torque)
    }
}

/// A volt command with a value that is not a finite number, refused by [`clamp_volts`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NonFiniteVolts {
    /// The first joint whose value is not finite.
    pub joint: usize,
}

/// The check every drive makes before it outputs a command (V): refuse it if any value is not
/// finite, else clamp joint `i` to `[-limits_v[i], limits_v[i]]` (a [`DriveModel::volt_limit`]
/// or the card's range) and report the joints that were clamped.
///
/// # Errors
/// [`NonFiniteVolts`] naming the first joint that is NaN or infinite; nothing is clamped then,
/// and the caller's outputs should go to 0 V ([`MotorDrives::command_volts`]).
pub fn clamp_volts<const N: usize>(
    volts: &[f64; N],
    limits_v: &[f64; N],
) -> Result<([f64; N], JointMask), NonFiniteVolts> {
    if let Some(joint) = volts.iter().position(|v| !v.is_finite()) {
        return Err(NonFiniteVolts { joint });
    }
    let mut clamped = JointMask::NONE;
    let out = core::array::from_fn(|i| {
        let lim = limits_v[i];
        if volts[i].abs() > lim {
            clamped = clamped.with(i);
        }
        volts[i].clamp(-lim, lim)
    });
    Ok((out, clamped))
}

/// What the E-stop / enable-switch circuit reads, at the drive card's digital input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StopInput {
    /// The circuit is closed: power may be given.
    Released,
    /// The E-stop is pressed (or the enable switch let go, or the loop is open): stop 0.
    Pressed,
}

impl StopInput {
    /// True if pressed.
    pub fn is_pressed(self) -> bool {
        self == Self::Pressed
    }
}

/// `N` motor drives commanded together, with their drive-enable output, their brakes and
/// the E-stop input wired to the same card.
///
/// Disabled drives output 0 V, their enable output is off and their brakes are applied. The
/// brakes are fail-safe (spring-applied, released by power): engaged whenever the drives
/// are not powered. A command is written to all channels at once (the Q8's simultaneous
/// update), so joints never see half a command.
pub trait MotorDrives<const N: usize>: ErrorType {
    /// Enable the drives: outputs at 0 V, the drive-enable output on, then the brakes
    /// released (in that order: the amplifiers hold the joints before the brakes let go).
    ///
    /// # Errors
    /// The driver's error; the drives stay disabled and the brakes applied.
    fn enable(&mut self) -> Result<(), Self::Error>;

    /// Outputs to 0 V, the drive-enable output off, the brakes applied.
    ///
    /// # Errors
    /// The driver's error (0 V, enable off and brakes on are still written where possible).
    fn disable(&mut self) -> Result<(), Self::Error>;

    /// Stop 0, best effort and unable to fail: 0 V on every output, the drive-enable output
    /// off, the brakes applied.
    fn safe_stop(&mut self);

    /// True while the driver holds the drives enabled: enabled, and no stop seen since. A
    /// hardware watchdog that fired on its own shows at the next
    /// [`command_volts`](Self::command_volts), as its error; from then on this is false.
    fn is_enabled(&self) -> bool;

    /// True while the brakes are applied, as the driver last set them.
    ///
    /// The default, `!self.is_enabled()`, is what this trait's contract makes true of every
    /// implementation: only [`enable`](Self::enable) releases the brakes, and everything
    /// that ends "enabled" applies them. A driver whose brakes can engage on their own
    /// (a watchdog) overrides it.
    fn brakes_engaged(&self) -> bool {
        !self.is_enabled()
    }

    /// Read the E-stop / enable-switch input.
    ///
    /// # Errors
    /// The driver's error when the input cannot be read (the caller should treat that as
    /// pressed).
    fn stop_input(&mut self) -> Result<StopInput, Self::Error>;

    /// Command every drive (V). Values beyond the range are clamped and reported in the
    /// returned mask.
    ///
    /// # Errors
    /// [`crate::ErrorKind::OutOfRange`] for a value that is not finite (then every output is
    /// set to 0 V), [`crate::ErrorKind::NotReady`] when disabled,
    /// [`crate::ErrorKind::DeviceFault`] when a watchdog fired (the drives are then disabled,
    /// brakes applied).
    fn command_volts(&mut self, volts: &[f64; N]) -> Result<JointMask, Self::Error>;
}

impl<const N: usize, T: MotorDrives<N> + ?Sized> MotorDrives<N> for &mut T {
    fn enable(&mut self) -> Result<(), Self::Error> {
        (**self).enable()
    }
    fn disable(&mut self) -> Result<(), Self::Error> {
        (**self).disable()
    }
    fn safe_stop(&mut self) {
        (**self).safe_stop()
    }
    fn is_enabled(&self) -> bool {
        (**self).is_enabled()
    }
    fn brakes_engaged(&self) -> bool {
        (**self).brakes_engaged()
    }
    fn stop_input(&mut self) -> Result<StopInput, Self::Error> {
        (**self).stop_input()
    }
    fn command_volts(&mut self, volts: &[f64; N]) -> Result<JointMask, Self::Error> {
        (**self).command_volts(volts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drive_sized_for_a_joint_gives_its_peak_torque_at_full_command() {
        let d = DriveModel::SC610_FHA8C.sized_for(120.0);
        assert!((d.torque_for_volts(d.volt_limit) - 120.0).abs() < 1e-12);
        assert!((d.volts_for_torque(60.0) - 5.0).abs() < 1e-12);
        // The lab's own drive is the FHA-8C's peak.
        assert_eq!(DriveModel::SC610_FHA8C.sized_for(44.8), DriveModel::SC610_FHA8C);
    }

    #[test]
    fn clamp_volts_refuses_non_finite_values_naming_the_first_joint() {
        let limits = [10.0; 4];
        assert_eq!(clamp_volts(&[0.0, f64::NAN, 1.0, f64::NAN], &limits), Err(NonFiniteVolts { joint: 1 }));
        assert_eq!(clamp_volts(&[f64::INFINITY, 0.0, 0.0, 0.0], &limits), Err(NonFiniteVolts { joint: 0 }));
        assert_eq!(
            clamp_volts(&[0.0, 0.0, 0.0, f64::NEG_INFINITY], &limits),
            Err(NonFiniteVolts { joint: 3 })
        );
    }

    #[test]
    fn clamp_volts_clamps_at_each_joints_limit_and_marks_only_those_beyond() {
        // Joint 0 within, 1 exactly at +limit (not clamped), 2 beyond -limit, 3 beyond its own
        // smaller limit, 4 within a limit another joint would exceed.
        let limits = [10.0, 10.0, 10.0, 2.5, 12.0];
        let (out, mask) = clamp_volts(&[3.0, 10.0, -10.5, 4.0, 11.0], &limits).unwrap();
        assert_eq!(out, [3.0, 10.0, -10.0, 2.5, 11.0]);
        assert_eq!(mask, JointMask(0b0_1100));
        assert!(
            !mask.contains(0)
                && !mask.contains(1)
                && mask.contains(2)
                && mask.contains(3)
                && !mask.contains(4)
        );
    }

    #[test]
    fn clamp_volts_passes_a_command_within_range_unchanged() {
        let (out, mask) = clamp_volts(&[-10.0, 0.0, 9.999], &[10.0; 3]).unwrap();
        assert_eq!((out, mask), ([-10.0, 0.0, 9.999], JointMask::NONE));
    }
}
