//! The operator's command and the controller's reply: fixed-size `#[repr(C)]` data.

use super::names::mode_of;
use core::fmt::{self, Write as _};
use iceoryx2::prelude::ZeroCopySend;
use kraken_control::InteractionPoint;
use kraken_control::cartesian::AxisSelection;
use kraken_dynamics::MAX_DOF;

/// What an [`OperatorCommand`] asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum CommandKind {
    /// Start a mode from ready (`mode`).
    Start = 1,
    /// Back to ready, holding position.
    Stop = 2,
    /// Re-tare the force sensor.
    Tare = 3,
    /// Clear latched faults.
    ClearFaults = 4,
    /// Admittance stiffness (`values[0]`, N/m or N·m/rad).
    SetStiffness = 5,
    /// Admittance mass (`values[0]`, kg or kg·m²).
    SetMass = 6,
    /// Admittance damping ratio (`values[0]`).
    SetDampingRatio = 7,
    /// Joint set-point (`values[..mode]`, rad; `mode` holds the count).
    SetPoint = 8,
    /// Switch the mode (`mode`).
    SetMode = 9,
    /// The operator station is there (`host-cli heartbeat`, a few times a second).
    Heartbeat = 10,
    /// Where the Cartesian admittance and the impedance act (`mode`: 0 the tool, 1 the
    /// located contact; `kraken_control::InteractionPoint`).
    SetInteraction = 11,
    /// What the gripper holds (`values[0]` mass kg, `values[1..4]` its centre in the tool
    /// frame m, `values[4]` its radius m; `kraken_control::Payload`; all zero: nothing).
    SetPayload = 12,
    /// The gripper (`mode`: 0 move the fingers to the opening `values[0]` m, 1 grip with the
    /// force `values[0]` N, 2 release).
    Gripper = 13,
}

impl CommandKind {
    /// Every kind, in code order.
    pub const ALL: [CommandKind; 13] = [
        Self::Start,
        Self::Stop,
        Self::Tare,
        Self::ClearFaults,
        Self::SetStiffness,
        Self::SetMass,
        Self::SetDampingRatio,
        Self::SetPoint,
        Self::SetMode,
        Self::Heartbeat,
        Self::SetInteraction,
        Self::SetPayload,
        Self::Gripper,
    ];

    /// The kind of a code.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == code)
    }

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Stop => "stop",
            Self::Tare => "tare",
            Self::ClearFaults => "clear faults",
            Self::SetStiffness => "set stiffness",
            Self::SetMass => "set mass",
            Self::SetDampingRatio => "set damping ratio",
            Self::SetPoint => "set point",
            Self::SetMode => "set mode",
            Self::Heartbeat => "heartbeat",
            Self::SetInteraction => "set interaction",
            Self::SetPayload => "set payload",
            Self::Gripper => "gripper",
        }
    }
}

impl fmt::Display for CommandKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// [`CommandKind::Gripper`]: move the fingers to an opening (m).
pub const GRIPPER_OPEN: u32 = 0;
/// [`CommandKind::Gripper`]: grip with a force (N).
pub const GRIPPER_GRIP: u32 = 1;
/// [`CommandKind::Gripper`]: no current.
pub const GRIPPER_RELEASE: u32 = 2;

/// A request from the operator, as it crosses shared memory.
///
/// `kind` is a [`CommandKind`] code. `mode` is the mode code for `Start` and `SetMode`
/// (0 position, 1 joint admittance, 2 Cartesian admittance, 3 impedance), the number
/// of joint values for `SetPoint`, the interaction point for `SetInteraction` (0 tool,
/// 1 contact), and for `SetStiffness`, `SetMass` and `SetDampingRatio` the axes they apply
/// to (`kraken_control::cartesian::AxisSelection`: 0 the translational ones, today's
/// scalar form; 1..=6 x, y, z, rx, ry, rz; 7 the rotational ones; 8 the null space);
/// `values[0]` is the parameter of `SetStiffness`, `SetMass` and `SetDampingRatio`. Unused
/// fields are zero.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct OperatorCommand {
    /// [`CommandKind`] code.
    pub kind: u32,
    /// Mode code, or the value count of a set-point.
    pub mode: u32,
    /// Parameters.
    pub values: [f64; MAX_DOF],
}

const _: () = assert!(core::mem::size_of::<OperatorCommand>().is_multiple_of(8));

impl OperatorCommand {
    fn new(kind: CommandKind, mode: u32, first: f64) -> Self {
        let mut values = [0.0; MAX_DOF];
        values[0] = first;
        Self { kind: kind as u32, mode, values }
    }

    /// Start `mode` from ready.
    pub fn start(mode: u32) -> Self {
        Self::new(CommandKind::Start, mode, 0.0)
    }

    /// Back to ready, holding the present position.
    pub fn stop() -> Self {
        Self::new(CommandKind::Stop, 0, 0.0)
    }

    /// Re-tare the force sensor.
    pub fn tare() -> Self {
        Self::new(CommandKind::Tare, 0, 0.0)
    }

    /// Clear latched faults.
    pub fn clear_faults() -> Self {
        Self::new(CommandKind::ClearFaults, 0, 0.0)
    }

    /// Admittance stiffness `k` (N/m, N·m/rad in joint space).
    pub fn set_stiffness(k: f64) -> Self {
        Self::new(CommandKind::SetStiffness, 0, k)
    }

    /// [`Self::set_stiffness`], [`Self::set_mass`] or [`Self::set_damping_ratio`] (`kind`)
    /// on `axes` only (N·m/rad and kg·m² about the rotational ones).
    pub fn on_axes(self, axes: AxisSelection) -> Self {
        Self { mode: axes.code(), ..self }
    }

    /// The axes a parameter change applies to (`None` for an unknown code).
    pub fn axes(&self) -> Option<AxisSelection> {
        AxisSelection::from_code(self.mode)
    }

    /// Admittance mass `m` (kg, kg·m² in joint space).
    pub fn set_mass(m: f64) -> Self {
        Self::new(CommandKind::SetMass, 0, m)
    }

    /// Admittance damping ratio `xi`.
    pub fn set_damping_ratio(xi: f64) -> Self {
        Self::new(CommandKind::SetDampingRatio, 0, xi)
    }

    /// Joint set-point `q` (rad); at most [`MAX_DOF`] values are carried, `mode` keeps the
    /// count given so the controller can refuse a wrong one.
    pub fn set_point(q: &[f64]) -> Self {
        let mut values = [0.0; MAX_DOF];
        let n = q.len().min(MAX_DOF);
        values[..n].copy_from_slice(&q[..n]);
        Self { kind: CommandKind::SetPoint as u32, mode: u32::try_from(q.len()).unwrap_or(u32::MAX), values }
    }

    /// Switch to `mode`.
    pub fn set_mode(mode: u32) -> Self {
        Self::new(CommandKind::SetMode, mode, 0.0)
    }

    /// The operator station's heartbeat.
    pub fn heartbeat() -> Self {
        Self::new(CommandKind::Heartbeat, 0, 0.0)
    }

    /// Act at `point` from now on (Cartesian admittance and impedance).
    pub fn set_interaction(point: InteractionPoint) -> Self {
        Self::new(CommandKind::SetInteraction, point as u32, 0.0)
    }

    /// The gripper holds `mass_kg` with its centre at `com_tool_m` (tool frame), a sphere of
    /// `radius_m`; [`OperatorCommand::set_payload`]`(0.0, [0.0; 3], 0.0)` for nothing.
    pub fn set_payload(mass_kg: f64, com_tool_m: [f64; 3], radius_m: f64) -> Self {
        let mut values = [0.0; MAX_DOF];
        values[0] = mass_kg;
        values[1..4].copy_from_slice(&com_tool_m);
        values[4] = radius_m;
        Self { kind: CommandKind::SetPayload as u32, mode: 0, values }
    }

    /// The gripper: [`GRIPPER_OPEN`] to the opening `value` (m), [`GRIPPER_GRIP`] with the
    /// force `value` (N), [`GRIPPER_RELEASE`].
    pub fn gripper(action: u32, value: f64) -> Self {
        Self::new(CommandKind::Gripper, action, value)
    }

    /// The kind; `None` for an unknown code.
    pub fn kind(&self) -> Option<CommandKind> {
        CommandKind::from_code(self.kind)
    }

    /// The values that mean something for this kind: one for the admittance parameters,
    /// `mode` (at most [`MAX_DOF`]) for a set-point, none otherwise.
    pub fn values(&self) -> &[f64] {
        match self.kind() {
            Some(CommandKind::SetStiffness | CommandKind::SetMass | CommandKind::SetDampingRatio) => {
                &self.values[..1]
            }
            Some(CommandKind::SetPoint) => &self.values[..(self.mode as usize).min(MAX_DOF)],
            Some(CommandKind::SetPayload) => &self.values[..5],
            Some(CommandKind::Gripper) => &self.values[..1],
            _ => &[],
        }
    }

    /// The obvious checks a client makes before sending: a known kind and mode, finite
    /// numbers, a positive mass, a stiffness and damping ratio not below zero, 1 to
    /// [`MAX_DOF`] set-point values. The controller checks its own ranges and its state.
    ///
    /// # Errors
    /// [`InvalidCommand`] saying what is wrong.
    pub fn check(&self) -> Result<(), InvalidCommand> {
        let kind = self.kind().ok_or(InvalidCommand::UnknownKind(self.kind))?;
        let v = self.values[0];
        match kind {
            CommandKind::Start | CommandKind::SetMode => {
                mode_of(self.mode).ok_or(InvalidCommand::UnknownMode(self.mode))?;
            }
            CommandKind::SetInteraction => {
                InteractionPoint::from_code(self.mode)
                    .ok_or(InvalidCommand::UnknownInteraction(self.mode))?;
            }
            CommandKind::SetStiffness | CommandKind::SetMass | CommandKind::SetDampingRatio
                if self.axes().is_none() =>
            {
                return Err(InvalidCommand::UnknownAxes(self.mode));
            }
            CommandKind::SetStiffness | CommandKind::SetDampingRatio if !v.is_finite() || v < 0.0 => {
                return Err(InvalidCommand::Negative { what: kind.parameter(), value: v });
            }
            CommandKind::SetMass if !v.is_finite() || v <= 0.0 => {
                return Err(InvalidCommand::NotPositive { what: kind.parameter(), value: v });
            }
            CommandKind::Gripper => {
                if self.mode > GRIPPER_RELEASE {
                    return Err(InvalidCommand::UnknownGripperAction(self.mode));
                }
                if !v.is_finite() || v < 0.0 {
                    return Err(InvalidCommand::Negative { what: "gripper opening or force", value: v });
                }
            }
            CommandKind::SetPayload => {
                if self.values[..5].iter().any(|x| !x.is_finite()) {
                    return Err(InvalidCommand::PayloadNotFinite);
                }
                if v < 0.0 {
                    return Err(InvalidCommand::Negative { what: "payload mass", value: v });
                }
            }
            CommandKind::SetPoint => {
                let n = self.mode as usize;
                if n == 0 || n > MAX_DOF {
                    return Err(InvalidCommand::PointLength(self.mode));
                }
                if let Some(joint) = self.values[..n].iter().position(|x| !x.is_finite()) {
                    return Err(InvalidCommand::PointNotFinite { joint: joint + 1 });
                }
            }
            _ => {}
        }
        Ok(())
    }
}

impl CommandKind {
    fn parameter(self) -> &'static str {
        match self {
            Self::SetStiffness => "stiffness",
            Self::SetMass => "mass",
            Self::SetDampingRatio => "damping ratio",
            _ => "value",
        }
    }
}

/// Why a command fails the client-side check ([`OperatorCommand::check`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InvalidCommand {
    /// Not a [`CommandKind`] code.
    UnknownKind(u32),
    /// Not a mode code (0..=3).
    UnknownMode(u32),
    /// Not an interaction point code (0 tool, 1 contact).
    UnknownInteraction(u32),
    /// A payload's mass, centre or radius is not a finite number.
    PayloadNotFinite,
    /// Not a gripper action (0 open, 1 grip, 2 release).
    UnknownGripperAction(u32),
    /// Not an axis selection code (0 translation, 1..=6 x..rz, 7 rotation, 8 null).
    UnknownAxes(u32),
    /// A parameter that must be a finite number >= 0.
    Negative {
        /// Which parameter.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A parameter that must be a finite number > 0.
    NotPositive {
        /// Which parameter.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A set-point with no values or more than [`MAX_DOF`].
    PointLength(u32),
    /// A set-point value that is not finite (joint from 1).
    PointNotFinite {
        /// Joint number from 1.
        joint: usize,
    },
}

impl fmt::Display for InvalidCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownKind(k) => write!(f, "unknown command kind {k}"),
            Self::UnknownMode(m) => {
                write!(
                    f,
                    "unknown mode {m} (0 position, 1 joint admittance, 2 Cartesian admittance, 3 impedance)"
                )
            }
            Self::UnknownAxes(a) => {
                write!(f, "unknown axes {a} (0 translation, 1..=6 x, y, z, rx, ry, rz, 7 rotation, 8 null)")
            }
            Self::UnknownInteraction(p) => write!(f, "unknown interaction point {p} (0 tool, 1 contact)"),
            Self::UnknownGripperAction(a) => {
                write!(f, "unknown gripper action {a} (0 open, 1 grip, 2 release)")
            }
            Self::PayloadNotFinite => {
                f.write_str("payload: its mass, centre and radius must be finite numbers")
            }
            Self::Negative { what, value } => write!(f, "{what} must be a finite number >= 0, not {value}"),
            Self::NotPositive { what, value } => write!(f, "{what} must be a finite number > 0, not {value}"),
            Self::PointLength(n) => write!(f, "a set-point needs 1 to {MAX_DOF} joint values, not {n}"),
            Self::PointNotFinite { joint } => {
                write!(f, "set-point value of joint {joint} is not a finite number")
            }
        }
    }
}

impl core::error::Error for InvalidCommand {}

/// Bytes of a request's client name.
pub const CLIENT_NAME_CAPACITY: usize = 63;

/// Now on `CLOCK_MONOTONIC` (ns): one clock for every process of the machine, so a
/// request's deadline means the same to its client and to the controller.
pub fn monotonic_ns() -> u64 {
    use nix::time::{ClockId, clock_gettime};
    clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map_or(0, |t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
}

/// An [`OperatorCommand`] as it crosses shared memory: with the time after which it must not
/// be executed and the name of who sent it.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandRequest {
    /// What is asked.
    pub command: OperatorCommand,
    /// [`monotonic_ns`] after which the controller answers "expired" instead of executing
    /// it (the client has given up by then); 0 for none (the relay's own timeout only).
    pub deadline_ns: u64,
    /// Bytes of `client` in use.
    pub client_len: u8,
    /// UTF-8 name of the client (`host-cli@<hostname>:<pid>`).
    pub client: [u8; CLIENT_NAME_CAPACITY],
}

const _: () = assert!(core::mem::size_of::<CommandRequest>().is_multiple_of(8));

impl CommandRequest {
    /// `command` from `client` (cut at a character boundary to [`CLIENT_NAME_CAPACITY`]
    /// bytes), not to be executed after `deadline_ns`.
    pub fn new(command: OperatorCommand, deadline_ns: u64, client: &str) -> Self {
        let mut n = client.len().min(CLIENT_NAME_CAPACITY);
        while !client.is_char_boundary(n) {
            n -= 1;
        }
        let mut name = [0; CLIENT_NAME_CAPACITY];
        name[..n].copy_from_slice(&client.as_bytes()[..n]);
        Self { command, deadline_ns, client_len: n as u8, client: name }
    }

    /// The client's name; the valid UTF-8 prefix if a foreign writer broke it.
    pub fn client(&self) -> &str {
        utf8_prefix(&self.client[..(self.client_len as usize).min(CLIENT_NAME_CAPACITY)])
    }

    /// How long past its deadline `now_ns` is (ns), `None` while it may still be executed.
    pub fn late_ns(&self, now_ns: u64) -> Option<u64> {
        (self.deadline_ns != 0 && now_ns >= self.deadline_ns).then(|| now_ns - self.deadline_ns)
    }
}

/// The longest valid UTF-8 prefix of `bytes`.
fn utf8_prefix(bytes: &[u8]) -> &str {
    match core::str::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => core::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or_default(),
    }
}

/// Bytes of a reply's reason.
pub const REASON_CAPACITY: usize = 118;

/// The controller's verdict on a command: accepted, or refused with a UTF-8 reason.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandReply {
    /// 1 accepted, 0 refused.
    pub accepted: u8,
    /// Bytes of `reason` in use.
    pub reason_len: u8,
    /// UTF-8 reason of a refusal.
    pub reason: [u8; REASON_CAPACITY],
}

const _: () = assert!(core::mem::size_of::<CommandReply>().is_multiple_of(8));

impl CommandReply {
    /// The command was accepted.
    pub fn accepted() -> Self {
        Self { accepted: 1, reason_len: 0, reason: [0; REASON_CAPACITY] }
    }

    /// The command was refused for `reason`, cut at a character boundary to
    /// [`REASON_CAPACITY`] bytes.
    pub fn refused(reason: &str) -> Self {
        let mut reply = Self { accepted: 0, reason_len: 0, reason: [0; REASON_CAPACITY] };
        reply.push_str(reason);
        reply
    }

    /// Refused with a formatted reason, without allocating:
    /// `CommandReply::refused_fmt(format_args!("stiffness {k} above {max}"))`.
    pub fn refused_fmt(reason: fmt::Arguments<'_>) -> Self {
        let mut reply = Self::refused("");
        // Never fails: a full buffer truncates.
        let _ = reply.write_fmt(reason);
        reply
    }

    fn push_str(&mut self, s: &str) {
        let len = self.reason_len as usize;
        let room = REASON_CAPACITY - len;
        let mut n = s.len().min(room);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        self.reason[len..len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.reason_len = (len + n) as u8;
    }

    /// Refused, not executed: the request reached the controller `late_ns` after its
    /// client's deadline, when the client had given up on it.
    pub fn expired(late_ns: u64) -> Self {
        Self::refused_fmt(format_args!(
            "expired: taken {:.1} ms after the client's deadline, not executed",
            late_ns as f64 / 1e6
        ))
    }

    /// True if accepted.
    pub fn is_accepted(&self) -> bool {
        self.accepted != 0
    }

    /// The reason of a refusal ("" if accepted); the valid UTF-8 prefix if a foreign
    /// writer broke it.
    pub fn reason(&self) -> &str {
        utf8_prefix(&self.reason[..(self.reason_len as usize).min(REASON_CAPACITY)])
    }
}

impl fmt::Write for CommandReply {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.push_str(s);
        Ok(())
    }
}

impl fmt::Display for CommandReply {
    /// `accepted` or `refused: <reason>`, as `host-cli` prints it.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_accepted() { f.write_str("accepted") } else { write!(f, "refused: {}", self.reason()) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constructors_set_kind_mode_and_values() {
        let c = OperatorCommand::set_stiffness(3.0);
        assert_eq!((c.kind(), c.values()), (Some(CommandKind::SetStiffness), &[3.0][..]));
        assert_eq!(OperatorCommand::set_mass(0.5).values(), [0.5]);
        assert_eq!(OperatorCommand::set_damping_ratio(0.9).kind(), Some(CommandKind::SetDampingRatio));
        let s = OperatorCommand::start(2);
        assert_eq!((s.kind(), s.mode, s.values()), (Some(CommandKind::Start), 2, &[][..]));
        assert_eq!(OperatorCommand::set_mode(1).mode, 1);
        assert_eq!(OperatorCommand::stop().kind(), Some(CommandKind::Stop));
        assert_eq!(OperatorCommand::tare().kind(), Some(CommandKind::Tare));
        assert_eq!(OperatorCommand::clear_faults().kind(), Some(CommandKind::ClearFaults));
        let p = OperatorCommand::set_point(&[0.1, -0.2]);
        assert_eq!((p.mode, p.values()), (2, &[0.1, -0.2][..]));
        assert!(p.values[2..].iter().all(|&v| v == 0.0));
        for k in CommandKind::ALL {
            assert_eq!(CommandKind::from_code(k as u32), Some(k));
        }
        assert_eq!(CommandKind::from_code(0), None);
        assert_eq!(OperatorCommand::heartbeat().kind(), Some(CommandKind::Heartbeat));
        let i = OperatorCommand::set_interaction(InteractionPoint::Contact);
        assert_eq!((i.kind(), i.mode, i.values()), (Some(CommandKind::SetInteraction), 1, &[][..]));
        let g = OperatorCommand::set_payload(0.3, [0.04, 0.0, 0.01], 0.03);
        assert_eq!(
            (g.kind(), g.values()),
            (Some(CommandKind::SetPayload), &[0.3, 0.04, 0.0, 0.01, 0.03][..])
        );
        assert!(g.check().is_ok() && OperatorCommand::set_payload(0.0, [0.0; 3], 0.0).check().is_ok());
        assert_eq!(
            OperatorCommand::set_payload(-1.0, [0.0; 3], 0.0).check(),
            Err(InvalidCommand::Negative { what: "payload mass", value: -1.0 })
        );
        assert_eq!(
            OperatorCommand::set_payload(1.0, [0.0, f64::NAN, 0.0], 0.0).check(),
            Err(InvalidCommand::PayloadNotFinite)
        );
        let grip = OperatorCommand::gripper(GRIPPER_GRIP, 30.0);
        assert_eq!((grip.kind(), grip.mode, grip.values()), (Some(CommandKind::Gripper), 1, &[30.0][..]));
        assert!(grip.check().is_ok());
        assert_eq!(OperatorCommand::gripper(3, 1.0).check(), Err(InvalidCommand::UnknownGripperAction(3)));
        assert!(OperatorCommand::gripper(GRIPPER_OPEN, f64::NAN).check().is_err());
        assert_eq!(CommandKind::from_code(14), None);
    }

    #[test]
    fn check_catches_the_obvious() {
        assert!(OperatorCommand::set_stiffness(0.0).check().is_ok());
        assert!(OperatorCommand::set_stiffness(-1.0).check().is_err());
        assert!(OperatorCommand::set_stiffness(f64::NAN).check().is_err());
        assert!(OperatorCommand::set_mass(0.0).check().is_err());
        assert!(OperatorCommand::set_mass(f64::INFINITY).check().is_err());
        assert!(OperatorCommand::set_damping_ratio(0.9).check().is_ok());
        assert_eq!(OperatorCommand::start(4).check(), Err(InvalidCommand::UnknownMode(4)));
        assert!(OperatorCommand::set_mode(3).check().is_ok());
        assert!(OperatorCommand::set_interaction(InteractionPoint::Tool).check().is_ok());
        let rz = OperatorCommand::set_stiffness(5.0).on_axes(AxisSelection::Rotation);
        assert_eq!((rz.check(), rz.axes(), rz.values()), (Ok(()), Some(AxisSelection::Rotation), &[5.0][..]));
        assert_eq!(OperatorCommand::set_stiffness(1.0).axes(), Some(AxisSelection::Translation));
        let bad = OperatorCommand { mode: 9, ..OperatorCommand::set_mass(1.0) };
        assert_eq!(bad.check(), Err(InvalidCommand::UnknownAxes(9)));
        let unknown = OperatorCommand { mode: 2, ..OperatorCommand::set_interaction(InteractionPoint::Tool) };
        assert_eq!(unknown.check(), Err(InvalidCommand::UnknownInteraction(2)));
        assert_eq!(OperatorCommand::set_point(&[]).check(), Err(InvalidCommand::PointLength(0)));
        assert_eq!(
            OperatorCommand::set_point(&[0.0; MAX_DOF + 1]).check(),
            Err(InvalidCommand::PointLength(13))
        );
        assert_eq!(
            OperatorCommand::set_point(&[0.0, f64::NAN]).check(),
            Err(InvalidCommand::PointNotFinite { joint: 2 })
        );
        let bad = OperatorCommand { kind: 77, mode: 0, values: [0.0; MAX_DOF] };
        assert_eq!(bad.check(), Err(InvalidCommand::UnknownKind(77)));
        assert_eq!(
            OperatorCommand::set_mass(-2.0).check().unwrap_err().to_string(),
            "mass must be a finite number > 0, not -2"
        );
    }

    #[test]
    fn a_request_carries_its_client_and_expires_at_its_deadline() {
        let r = CommandRequest::new(OperatorCommand::stop(), 1_000, "host-cli@lab:42");
        assert_eq!((r.command, r.client()), (OperatorCommand::stop(), "host-cli@lab:42"));
        assert_eq!((r.late_ns(999), r.late_ns(1_000), r.late_ns(1_500)), (None, Some(0), Some(500)));
        assert_eq!(CommandRequest::new(OperatorCommand::stop(), 0, "x").late_ns(u64::MAX), None);
        let long = CommandRequest::new(OperatorCommand::tare(), 1, &"é".repeat(40));
        assert_eq!(long.client(), "é".repeat(31));
        let reply = CommandReply::expired(2_500_000);
        assert_eq!(
            reply.to_string(),
            "refused: expired: taken 2.5 ms after the client's deadline, not executed"
        );
    }

    #[test]
    fn reply_reason_is_cut_at_a_char_boundary() {
        let ok = CommandReply::accepted();
        assert!(ok.is_accepted() && ok.reason().is_empty());
        assert_eq!(ok.to_string(), "accepted");
        let no = CommandReply::refused("not allowed in phase Fault");
        assert!(!no.is_accepted());
        assert_eq!(no.to_string(), "refused: not allowed in phase Fault");
        // 117 ASCII bytes then a 2-byte character: only the ASCII part fits.
        let long = format!("{}é and more", "a".repeat(117));
        let cut = CommandReply::refused(&long);
        assert_eq!(cut.reason(), "a".repeat(117));
        let cut = CommandReply::refused(&"é".repeat(100));
        assert_eq!(cut.reason(), "é".repeat(59));
        let f = CommandReply::refused_fmt(format_args!("stiffness {} above {}", 20_000.0, 10_000));
        assert_eq!(f.reason(), "stiffness 20000 above 10000");
        let mut broken = CommandReply::refused("abc");
        broken.reason[1] = 0xff;
        assert_eq!(broken.reason(), "a");
        broken.reason_len = 255;
        assert_eq!(broken.reason(), "a");
    }
}
