//! Operator commands: answered by the controller or the gripper, and described.
//!
//! Each command is answered by the controller (or the gripper beside the arm), and an
//! accepted one described as the operator typed it for the audit line.

use crate::config::{Config, GripperKind};
use anyhow::Result;
use kraken_control::admittance::AxisParams;
use kraken_control::cartesian::AxisSelection;
use kraken_control::gripper::{GripperConfig, GripperGoal, GripperLaw};
use kraken_control::{Command, Controller, InteractionPoint, Mode, Payload, Phase};
use kraken_hal::sim::{GripObject, SimGripper, SimGripperConfig};
use kraken_telemetry::ipc::{
    CommandKind, CommandReply, GRIPPER_GRIP, GRIPPER_OPEN, GRIPPER_RELEASE, OperatorCommand,
};

/// The gripper kraken-ctl steps beside the arm (`[gripper] kind = "sim"`): its law and the
/// simulated gripper, advanced one period per cycle.
pub(super) struct GripperStation {
    law: GripperLaw,
    device: SimGripper,
}

impl GripperStation {
    /// The configured gripper, if any, open to `gripper.open_m` and holding that opening,
    /// with `gripper.object_width_m`'s object between its fingers.
    pub(super) fn from_config(cfg: &Config) -> Result<Option<Self>> {
        let g = &cfg.gripper;
        if g.kind == GripperKind::None {
            return Ok(None);
        }
        let mut device = SimGripper::new(SimGripperConfig::ROV, g.open_m);
        device.place(
            g.object_width_m.map(|w| GripObject { width_m: w, stiffness_n_m: g.object_stiffness_n_m }),
        );
        let mut law = GripperLaw::new(GripperConfig::ROV).map_err(|e| anyhow::anyhow!("gripper: {e}"))?;
        law.command(GripperGoal::Width(g.open_m)).map_err(|e| anyhow::anyhow!("gripper.open_m: {e}"))?;
        Ok(Some(Self { law, device }))
    }

    /// An operator's gripper command, checked by the law.
    fn answer(&mut self, cmd: &OperatorCommand) -> CommandReply {
        let v = cmd.values[0];
        let goal = match cmd.mode {
            GRIPPER_OPEN => GripperGoal::Width(v),
            GRIPPER_GRIP => GripperGoal::Grip(v),
            GRIPPER_RELEASE => GripperGoal::Release,
            other => return CommandReply::refused_fmt(format_args!("unknown gripper action {other}")),
        };
        match self.law.command(goal) {
            Ok(()) => CommandReply::accepted(),
            Err(e) => CommandReply::refused_fmt(format_args!("{e}")),
        }
    }

    /// One period: the law's step, then the simulated gripper's. Its state for telemetry
    /// (`gripper_state`, opening m, grip force N).
    pub(super) fn step(&mut self, dt: f64) -> (u8, f64, f64) {
        let status = self.law.step(&mut self.device, dt);
        self.device.advance(dt);
        match status {
            Err(_) => (5, f64::NAN, 0.0),
            Ok(s) => {
                let state = match self.law.goal() {
                    GripperGoal::Release => 1,
                    GripperGoal::Width(_) => 2,
                    GripperGoal::Grip(_) if s.holding => 4,
                    GripperGoal::Grip(_) => 3,
                };
                (state, s.width_m, s.grip_force_n)
            }
        }
    }
}

/// [`answer`], and the gripper's commands to the gripper when there is one.
pub(super) fn answer_all<const N: usize>(
    ctrl: &mut Controller<N>,
    gripper: &mut Option<GripperStation>,
    cmd: &OperatorCommand,
) -> CommandReply {
    match (cmd.kind(), gripper) {
        (Some(CommandKind::Gripper), Some(g)) => g.answer(cmd),
        _ => answer(ctrl, cmd),
    }
}

/// The verdict on an operator command: validated by the controller itself (ranges, finite
/// numbers, allowed in the phase), answered with the reason when refused.
///
/// A parameter change composes on the targets last asked for, not on the values in force
/// (those may still be ramping towards the previous change). While impedance runs,
/// `set stiffness` sets the impedance stiffness, its damping following as `sqrt(K)` (the
/// damping ratio the configured gains have stays); the admittance's mass and damping ratio
/// mean nothing there and are refused with the reason.
fn answer<const N: usize>(ctrl: &mut Controller<N>, cmd: &OperatorCommand) -> CommandReply {
    let v = cmd.values;
    let result = match cmd.kind() {
        Some(CommandKind::Start) => match Mode::from_code(cmd.mode) {
            Some(mode) => ctrl.command(Command::Start { mode, trajectory: None }),
            None => return CommandReply::refused_fmt(format_args!("unknown mode {}", cmd.mode)),
        },
        Some(CommandKind::SetMode) => {
            let Some(mode) = Mode::from_code(cmd.mode) else {
                return CommandReply::refused_fmt(format_args!("unknown mode {}", cmd.mode));
            };
            if matches!(ctrl.phase(), Phase::Running(_)) {
                let _ = ctrl.command(Command::Stop);
            }
            ctrl.command(Command::Start { mode, trajectory: None })
        }
        Some(CommandKind::Stop) => ctrl.command(Command::Stop),
        Some(CommandKind::Tare) => ctrl.command(Command::Tare),
        Some(CommandKind::ClearFaults) => ctrl.command(Command::ClearFaults),
        Some(CommandKind::Heartbeat) => ctrl.command(Command::Heartbeat),
        Some(CommandKind::SetInteraction) => match InteractionPoint::from_code(cmd.mode) {
            Some(point) => ctrl.command(Command::SetInteraction(point)),
            None => {
                return CommandReply::refused_fmt(format_args!("unknown interaction point {}", cmd.mode));
            }
        },
        Some(kind @ (CommandKind::SetStiffness | CommandKind::SetMass | CommandKind::SetDampingRatio)) => {
            match set_parameter(ctrl, kind, cmd.mode, v[0]) {
                Ok(result) => result,
                Err(reply) => return reply,
            }
        }
        Some(CommandKind::Gripper) => {
            return CommandReply::refused_fmt(format_args!(
                "this arm has no gripper ([gripper] kind = \"sim\" on the simulated arm)"
            ));
        }
        Some(CommandKind::SetPayload) => ctrl.command(Command::SetPayload(Payload {
            mass_kg: v[0],
            com_tool_m: [v[1], v[2], v[3]],
            radius_m: v[4],
        })),
        Some(CommandKind::SetPoint) => {
            // The mode field carries how many joint values were sent.
            if cmd.mode as usize != N {
                return CommandReply::refused_fmt(format_args!(
                    "set-point has {} values for a {N}-joint arm",
                    cmd.mode
                ));
            }
            let q: [f64; N] = core::array::from_fn(|i| v[i]);
            // As fast as the joints' limits allow, and no faster than a second.
            let duration_s = ctrl.move_duration(&q).1.max(1.0);
            ctrl.command(Command::MoveTo { q, duration_s })
        }
        None => return CommandReply::refused_fmt(format_args!("unknown command kind {}", cmd.kind)),
    };
    match result {
        Ok(()) => CommandReply::accepted(),
        Err(e) => CommandReply::refused_fmt(format_args!("{e}")),
    }
}

/// `set stiffness | mass | damping` on the axes `axes` (an [`AxisSelection`] code): the
/// admittance's, or while impedance runs the impedance's stiffness (its damping following as
/// `sqrt(K)`); each composed on the target last asked for on that axis. An impedance mass
/// or damping ratio is refused here, a rotational axis on an arm that controls its tool's
/// position only by the controller.
fn set_parameter<const N: usize>(
    ctrl: &mut Controller<N>,
    kind: CommandKind,
    axes: u32,
    value: f64,
) -> Result<Result<(), kraken_control::CommandError>, CommandReply> {
    let Some(axes) = AxisSelection::from_code(axes) else {
        return Err(CommandReply::refused_fmt(format_args!("unknown axes {axes}")));
    };
    if ctrl.phase() == Phase::Running(Mode::Impedance) {
        if kind != CommandKind::SetStiffness {
            // (At most REASON_CAPACITY bytes.)
            return Err(CommandReply::refused_fmt(format_args!(
                "impedance has no virtual mass or damping ratio: its damping follows the stiffness"
            )));
        }
        let now = ctrl.impedance_target();
        let (k0, d0) = match axes {
            // The null space's spring is the null-space admittance's own (its damping
            // follows at its damping ratio).
            AxisSelection::Null => {
                let params = AxisParams { stiffness: value, ..ctrl.null_space_target() };
                return Ok(ctrl.command(Command::SetNullSpace(params)));
            }
            AxisSelection::Translation => (now.stiffness[0], now.damping[0]),
            AxisSelection::Rotation => (now.rotational_stiffness[0], now.rotational_damping[0]),
            AxisSelection::Axis(a) if a.is_rotational() => {
                (now.rotational_stiffness[a.index() - 3], now.rotational_damping[a.index() - 3])
            }
            AxisSelection::Axis(a) => (now.stiffness[a.index()], now.damping[a.index()]),
        };
        let damping =
            if k0 > 0.0 && value.is_finite() && value >= 0.0 { d0 * (value / k0).sqrt() } else { d0 };
        return Ok(ctrl.command(match axes {
            AxisSelection::Translation => Command::SetImpedance { stiffness: value, damping },
            AxisSelection::Rotation => Command::SetRotationalImpedance { stiffness: value, damping },
            AxisSelection::Axis(axis) => Command::SetAxisImpedance { axis, stiffness: value, damping },
            AxisSelection::Null => unreachable!("answered above"),
        }));
    }
    let with = |p: AxisParams| match kind {
        CommandKind::SetStiffness => AxisParams { stiffness: value, ..p },
        CommandKind::SetMass => AxisParams { inertia: value, ..p },
        _ => AxisParams { damping_ratio: value, ..p },
    };
    Ok(ctrl.command(match axes {
        AxisSelection::Translation => Command::SetAdmittance(with(ctrl.cartesian_target())),
        AxisSelection::Rotation => Command::SetRotationalAdmittance(with(ctrl.rotational_target())),
        AxisSelection::Axis(axis) => {
            Command::SetAxisAdmittance { axis, params: with(ctrl.axis_target(axis)) }
        }
        AxisSelection::Null => Command::SetNullSpace(with(ctrl.null_space_target())),
    }))
}

/// A command as the operator typed it: `set stiffness 10`, `set point [0.1, 1.5]`, `start 2`.
pub(super) fn describe(cmd: &OperatorCommand) -> String {
    let Some(kind) = cmd.kind() else { return format!("unknown command kind {}", cmd.kind) };
    match (kind, cmd.values()) {
        (CommandKind::Start | CommandKind::SetMode, _) => {
            let mode =
                Mode::from_code(cmd.mode).map_or_else(|| cmd.mode.to_string(), |m| m.name().to_owned());
            format!("{kind} {mode}")
        }
        (CommandKind::SetPoint, q) => format!("{kind} {q:?}"),
        (CommandKind::SetStiffness | CommandKind::SetMass | CommandKind::SetDampingRatio, [v]) => {
            match cmd.axes() {
                Some(AxisSelection::Translation) | None => format!("{kind} {v}"),
                Some(axes) => format!("{kind} {v} --axis {}", axes.name()),
            }
        }
        (CommandKind::Gripper, [v]) => match cmd.mode {
            GRIPPER_OPEN => format!("gripper open {v} m"),
            GRIPPER_GRIP => format!("gripper grip {v} N"),
            _ => "gripper release".to_owned(),
        },
        (CommandKind::SetPayload, [m, x, y, z, r]) => {
            format!("set payload {m} kg at [{x}, {y}, {z}] m, radius {r} m")
        }
        (_, [v]) => format!("{kind} {v}"),
        _ => kind.name().to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::settings::controller_config;
    use crate::run::tests::config_err;
    use kraken_control::ControllerConfig;
    use kraken_control::contact::LocatorConfig;
    use kraken_dynamics::models;
    use kraken_hal::sim::SimArm;
    use kraken_hal::sim::SimConfig;
    use std::cell::RefCell;

    /// A lab controller closed around the simulated arm, tared and ready.
    fn ready() -> (RefCell<SimArm<2>>, Controller<2>) {
        let chain = models::lab_2dof();
        let mut sc = SimConfig::new(chain.clone());
        sc.initial_q = [0.0, core::f64::consts::FRAC_PI_2];
        let sim = RefCell::new(SimArm::new(sc));
        let mut ctrl = Controller::new(chain, ControllerConfig::lab()).unwrap();
        cycles(&sim, &mut ctrl, 250);
        assert_eq!(ctrl.phase(), Phase::Ready);
        (sim, ctrl)
    }

    fn cycles(sim: &RefCell<SimArm<2>>, ctrl: &mut Controller<2>, n: usize) {
        let (mut s, mut e, mut d) = SimArm::handles(sim);
        for _ in 0..n {
            ctrl.step(&mut s, &mut e, &mut d, 0);
            sim.borrow_mut().advance(0.002);
        }
    }

    fn accepted(ctrl: &mut Controller<2>, cmd: &OperatorCommand) {
        let reply = answer(ctrl, cmd);
        assert!(reply.is_accepted(), "{reply}");
    }

    /// Regression: each set command started from the parameters still ramping towards the
    /// last target, so `set mass` right after `set stiffness` reset the stiffness to a value
    /// in between.
    #[test]
    fn quick_set_commands_compose_on_the_targets() {
        let (sim, mut ctrl) = ready();
        accepted(&mut ctrl, &OperatorCommand::start(2));
        cycles(&sim, &mut ctrl, 10);
        accepted(&mut ctrl, &OperatorCommand::set_stiffness(1.0));
        cycles(&sim, &mut ctrl, 1);
        accepted(&mut ctrl, &OperatorCommand::set_mass(0.1));
        let t = ctrl.cartesian_target();
        assert_eq!((t.stiffness, t.inertia, t.damping_ratio), (1.0, 0.1, 1.0));
        // And the parameters in force get there.
        cycles(&sim, &mut ctrl, 1000);
        assert_eq!(ctrl.cartesian_params(), t);
    }

    /// Regression: `set stiffness` was accepted in impedance mode and changed nothing there.
    #[test]
    fn set_stiffness_in_impedance_sets_the_impedance() {
        let (sim, mut ctrl) = ready();
        accepted(&mut ctrl, &OperatorCommand::start(3));
        cycles(&sim, &mut ctrl, 10);
        let before = ctrl.cartesian_target();
        accepted(&mut ctrl, &OperatorCommand::set_stiffness(75.0));
        let t = ctrl.impedance_target();
        // 300 -> 75 N/m: the damping keeps its ratio, 30 sqrt(75 / 300) = 15 N·s/m.
        assert_eq!(t.stiffness, [75.0; 3]);
        assert!((t.damping[0] - 15.0).abs() < 1e-12, "{:?}", t.damping);
        assert_eq!(ctrl.cartesian_target(), before, "the admittance is not touched");
        cycles(&sim, &mut ctrl, 500);
        assert_eq!(ctrl.impedance_params().stiffness, [75.0; 3]);
        // Out of range: refused with the reason, nothing changed.
        let reply = answer(&mut ctrl, &OperatorCommand::set_stiffness(1e6));
        assert!(!reply.is_accepted() && reply.to_string().contains("stiffness"), "{reply}");
        let reply = answer(&mut ctrl, &OperatorCommand::set_mass(0.1));
        assert!(!reply.is_accepted() && reply.to_string().contains("impedance"), "{reply}");
        assert_eq!(ctrl.impedance_target(), t);
        // Outside impedance, set stiffness is the admittance's again.
        accepted(&mut ctrl, &OperatorCommand::set_mode(2));
        accepted(&mut ctrl, &OperatorCommand::set_stiffness(2.0));
        assert_eq!(ctrl.cartesian_target().stiffness, 2.0);
        assert_eq!(ctrl.impedance_target(), t);
    }

    /// Every operator command in every phase (init, tare, ready, running in each mode, a
    /// fault) is answered: accepted, or refused with a reason; a refused one leaves the phase
    /// as it was, and only these are accepted where the phase allows them.
    #[test]
    fn every_command_in_every_phase_is_answered() {
        let commands = [
            OperatorCommand::start(2),
            OperatorCommand::start(9),
            OperatorCommand::set_mode(0),
            OperatorCommand::stop(),
            OperatorCommand::tare(),
            OperatorCommand::clear_faults(),
            OperatorCommand::set_stiffness(2.0),
            OperatorCommand::set_mass(0.4),
            OperatorCommand::set_damping_ratio(0.9),
            OperatorCommand::set_point(&[0.1, 1.5]),
            OperatorCommand::set_point(&[0.1]),
            OperatorCommand::heartbeat(),
            OperatorCommand::set_interaction(InteractionPoint::Contact),
            OperatorCommand::set_interaction(InteractionPoint::Tool),
            OperatorCommand { mode: 7, ..OperatorCommand::set_interaction(InteractionPoint::Tool) },
            OperatorCommand { kind: 99, mode: 0, values: [0.0; kraken_dynamics::MAX_DOF] },
        ];
        let phases = ["init", "tare", "ready", "position", "joint", "cartesian", "impedance", "fault"];
        let mut answered = 0;
        for phase in phases {
            for cmd in &commands {
                let (sim, mut ctrl) = match phase {
                    "init" | "tare" => {
                        let chain = models::lab_2dof();
                        let mut sc = SimConfig::new(chain.clone());
                        sc.initial_q = [0.0, core::f64::consts::FRAC_PI_2];
                        let sim = RefCell::new(SimArm::new(sc));
                        let mut ctrl = Controller::new(chain, ControllerConfig::lab()).unwrap();
                        cycles(&sim, &mut ctrl, usize::from(phase == "tare") * 5);
                        (sim, ctrl)
                    }
                    _ => ready(),
                };
                let mode = ["position", "joint", "cartesian", "impedance"].iter().position(|m| *m == phase);
                if let Some(m) = mode {
                    accepted(&mut ctrl, &OperatorCommand::start(m as u32));
                    cycles(&sim, &mut ctrl, 5);
                }
                if phase == "fault" {
                    sim.borrow_mut().set_estop(true);
                    cycles(&sim, &mut ctrl, 5);
                    sim.borrow_mut().set_estop(false);
                    cycles(&sim, &mut ctrl, 5);
                    assert_eq!(ctrl.phase(), Phase::Fault);
                }
                let before = ctrl.phase();
                let reply = answer(&mut ctrl, cmd);
                answered += 1;
                let text = reply.to_string();
                if reply.is_accepted() {
                    assert_eq!(text, "accepted");
                } else {
                    assert!(text.starts_with("refused: ") && text.len() > 12, "{phase} {cmd:?}: {text}");
                    assert_eq!(ctrl.phase(), before, "{phase} {cmd:?}: a refused command changed the phase");
                }
                // A start, a mode switch and a stop only where they mean something.
                let kind = cmd.kind();
                if reply.is_accepted() && matches!(kind, Some(CommandKind::Start)) {
                    assert_eq!(before, Phase::Ready, "{phase}");
                }
                if reply.is_accepted() && kind == Some(CommandKind::ClearFaults) {
                    assert_eq!(before, Phase::Fault, "{phase}");
                }
                // And the loop goes on after it.
                cycles(&sim, &mut ctrl, 2);
            }
        }
        assert_eq!(answered, phases.len() * commands.len());
    }

    /// `set stiffness | mass | damping --axis`: one axis of a 7-joint arm's tool changes and
    /// the others keep theirs; the rotational ones together; each composes on the target;
    /// the lab arm, which controls its tool's position only, refuses a rotational axis.
    #[test]
    fn parameters_are_set_per_axis() {
        use kraken_control::cartesian::TaskAxis;
        let mut cfg = ControllerConfig::<7>::lab();
        cfg.drives = [kraken_hal::DriveModel::SC610_FHA8C; 7];
        let mut ctrl = Controller::new(models::kraken_7dof(), cfg).unwrap();
        let rz = AxisSelection::Axis(TaskAxis::Rz);
        let reply = answer(&mut ctrl, &OperatorCommand::set_stiffness(8.0).on_axes(rz));
        assert!(reply.is_accepted(), "{reply}");
        let reply = answer(&mut ctrl, &OperatorCommand::set_mass(0.3).on_axes(rz));
        assert!(reply.is_accepted(), "{reply}");
        let before = cfg.rotational;
        assert_eq!(ctrl.axis_target(TaskAxis::Rz), AxisParams { stiffness: 8.0, inertia: 0.3, ..before });
        assert_eq!(ctrl.axis_target(TaskAxis::Rx), before);
        assert_eq!(ctrl.axis_target(TaskAxis::Y), cfg.cartesian);
        let y = AxisSelection::Axis(TaskAxis::Y);
        assert!(answer(&mut ctrl, &OperatorCommand::set_damping_ratio(0.8).on_axes(y)).is_accepted());
        assert_eq!(ctrl.axis_target(TaskAxis::Y), AxisParams { damping_ratio: 0.8, ..cfg.cartesian });
        assert_eq!(ctrl.axis_target(TaskAxis::X), cfg.cartesian);
        assert!(
            answer(&mut ctrl, &OperatorCommand::set_stiffness(2.0).on_axes(AxisSelection::Rotation))
                .is_accepted()
        );
        assert!(TaskAxis::ALL[3..].iter().all(|&a| ctrl.axis_target(a).stiffness == 2.0));
        assert!(
            answer(&mut ctrl, &OperatorCommand::set_stiffness(12.0).on_axes(AxisSelection::Null))
                .is_accepted()
        );
        assert_eq!(ctrl.null_space_target(), AxisParams { stiffness: 12.0, ..cfg.null_space });
        // Out of range on one axis: refused, nothing changed.
        let reply = answer(&mut ctrl, &OperatorCommand::set_stiffness(-1.0).on_axes(rz));
        assert!(!reply.is_accepted() && reply.to_string().contains("stiffness"), "{reply}");
        assert_eq!(ctrl.axis_target(TaskAxis::Rz).stiffness, 2.0);

        let (_sim, mut lab) = ready();
        let reply = answer(&mut lab, &OperatorCommand::set_stiffness(2.0).on_axes(rz));
        assert!(!reply.is_accepted() && reply.to_string().contains("position only (2 joints)"), "{reply}");
        let x = AxisSelection::Axis(TaskAxis::X);
        assert!(answer(&mut lab, &OperatorCommand::set_stiffness(2.0).on_axes(x)).is_accepted());
        let reply = answer(&mut lab, &OperatorCommand { mode: 9, ..OperatorCommand::set_stiffness(2.0) });
        assert!(!reply.is_accepted() && reply.to_string().contains("unknown axes 9"), "{reply}");
        let reply = answer(&mut lab, &OperatorCommand::set_stiffness(2.0).on_axes(AxisSelection::Null));
        assert!(!reply.is_accepted() && reply.to_string().contains("position only"), "{reply}");
    }

    /// `set interaction`: refused without a surface, with the reason; accepted with one, and
    /// the controller acts there; an unknown point is refused. The configuration's
    /// `controller.interaction` reaches the controller, and a bad one is named.
    #[test]
    fn set_interaction_needs_a_surface_and_reaches_the_controller() {
        let (sim, mut ctrl) = ready();
        let reply = answer(&mut ctrl, &OperatorCommand::set_interaction(InteractionPoint::Contact));
        assert!(!reply.is_accepted() && reply.to_string().contains("surface"), "{reply}");
        ctrl.set_surface(models::lab_2dof_geometry(), LocatorConfig::DEFAULT).unwrap();
        accepted(&mut ctrl, &OperatorCommand::start(2));
        accepted(&mut ctrl, &OperatorCommand::set_interaction(InteractionPoint::Contact));
        assert_eq!(ctrl.interaction(), InteractionPoint::Contact);
        cycles(&sim, &mut ctrl, 10);
        let unknown = OperatorCommand { mode: 7, ..OperatorCommand::set_interaction(InteractionPoint::Tool) };
        let reply = answer(&mut ctrl, &unknown);
        assert!(!reply.is_accepted() && reply.to_string().contains("interaction point 7"), "{reply}");
        assert_eq!(ctrl.interaction(), InteractionPoint::Contact);

        let cfg = crate::config::Config::parse("[controller]\ninteraction = \"contact\"").unwrap();
        let chain = models::lab_2dof();
        assert_eq!(controller_config::<2>(&cfg, &chain).unwrap().interaction, InteractionPoint::Contact);
        let cfg =
            crate::config::Config::parse("[controller]\nnull_stiffness = 7.5\nrotational_stiffness = 9.0")
                .unwrap();
        let cc = controller_config::<2>(&cfg, &chain).unwrap();
        assert_eq!((cc.null_space.stiffness, cc.rotational.stiffness), (7.5, 9.0));
        let e = config_err("[controller]\nnull_stiffness = -1.0");
        assert!(e.contains("controller.null_stiffness = -1: must be in 0..=10000"), "{e}");
        let pose = crate::config::Config::parse("[controller]\naxes = \"pose\"").unwrap();
        let e = controller_config::<2>(&pose, &chain).unwrap_err().to_string();
        assert!(e.contains("6 joints or more"), "{e}");
        let e = config_err("[controller]\ninteraction = \"elbow\"");
        assert!(e.contains("controller.interaction = \"elbow\": must be \"tool\" or \"contact\""), "{e}");
    }

    /// The audit line of an accepted command says what it changed: the axes of a parameter,
    /// the gripper's action, the payload.
    #[test]
    fn accepted_commands_are_described_in_full() {
        assert_eq!(describe(&OperatorCommand::set_stiffness(3.0)), "set stiffness 3");
        assert_eq!(
            describe(&OperatorCommand::set_stiffness(200.0).on_axes(AxisSelection::Null)),
            "set stiffness 200 --axis null"
        );
        assert_eq!(describe(&OperatorCommand::gripper(GRIPPER_GRIP, 30.0)), "gripper grip 30 N");
        assert_eq!(describe(&OperatorCommand::gripper(GRIPPER_RELEASE, 0.0)), "gripper release");
        assert_eq!(
            describe(&OperatorCommand::set_payload(0.3, [0.05, 0.0, 0.0], 0.0)),
            "set payload 0.3 kg at [0.05, 0, 0] m, radius 0 m"
        );
    }

    /// `set payload` reaches the model; an impossible one is refused with its cause and the
    /// one before kept.
    #[test]
    fn set_payload_reaches_the_model_and_an_impossible_one_is_refused() {
        let (_sim, mut ctrl) = ready();
        let bare = ctrl.chain().total_mass();
        accepted(&mut ctrl, &OperatorCommand::set_payload(0.3, [0.04, 0.0, 0.0], 0.03));
        assert_eq!(ctrl.payload(), Payload { mass_kg: 0.3, com_tool_m: [0.04, 0.0, 0.0], radius_m: 0.03 });
        assert!((ctrl.chain().total_mass() - bare - 0.3).abs() < 1e-12);
        let reply = answer(&mut ctrl, &OperatorCommand::set_payload(-0.3, [0.0; 3], 0.0));
        assert!(!reply.is_accepted() && reply.to_string().contains("negative"), "{reply}");
        let reply = answer(&mut ctrl, &OperatorCommand::set_payload(0.3, [0.0, 0.0, 30.0], 0.0));
        assert!(!reply.is_accepted() && reply.to_string().contains("tool point"), "{reply}");
        assert_eq!(ctrl.payload().mass_kg, 0.3);
        accepted(&mut ctrl, &OperatorCommand::set_payload(0.0, [0.0; 3], 0.0));
        assert!((ctrl.chain().total_mass() - bare).abs() < 1e-12);
    }
}
