"""kraken.Controller closed around kraken.SimArm from Python, as a user of another
simulator would close it: encoder angles and the sensor reading in, torques out. The arm
holds still, yields to a push by F / K in Cartesian admittance, and trips the collision
reflex on a hard one; commands, faults and input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

import kraken

DT = 0.002
# The lab arm with link 2 horizontal: the tool at (0.3, 0, 0.25), free along y and z.
HORIZONTAL = [0.0, math.pi / 2]


class Loop:
    def __init__(self, robot: kraken.Robot, q0, **ctrl) -> None:
        self.sim = kraken.SimArm(robot, q0=q0, seed=5)
        self.ctrl = kraken.Controller(robot, dt=DT, **ctrl)

    def run(self, seconds: float, each=None) -> None:
        for _ in range(round(seconds / DT)):
            tau = self.ctrl.step(self.sim.time, self.sim.read_positions(), self.sim.read_wrench())
            self.sim.step(DT, torque=tau)
            if each is not None:
                each()

    def tool(self) -> np.ndarray:
        return self.sim.tool_pose[:3, 3].copy()


@pytest.fixture
def lab() -> kraken.Robot:
    return kraken.Robot.builtin("lab_2dof")


def test_tare_then_hold_still(lab: kraken.Robot) -> None:
    loop = Loop(lab, HORIZONTAL)
    assert loop.ctrl.phase == "init" and loop.ctrl.sample is None
    with pytest.raises(kraken.CommandRefused, match="start refused: not allowed in phase Init"):
        loop.ctrl.start("cartesian_admittance")
    loop.run(0.5)
    assert loop.ctrl.phase == "ready", loop.ctrl.first_fault

    def wander(seconds: float) -> float:
        start, worst = loop.tool(), [0.0]
        loop.run(seconds, lambda: worst.__setitem__(0, max(worst[0], np.abs(loop.tool() - start).max())))
        return worst[0]

    # The PD loop holds the pose stiffly.
    loop.ctrl.start("position")
    assert loop.ctrl.phase == "running" and loop.ctrl.mode == "position"
    assert wander(1.0) < 1e-4
    assert np.abs(loop.sim.qd).max() < 1e-3
    s = loop.ctrl.sample
    assert s is not None and s["phase"] == "running" and s["faults"] == []
    # Holding against gravity: joint 2 carries link 2 horizontally (about 0.9 N·m).
    assert abs(lab.gravity(HORIZONTAL)[1]) > 0.5
    assert s["torque_cmd"][1] == pytest.approx(lab.gravity(HORIZONTAL)[1], rel=0.05)
    # With nothing pushing, the estimated tool force is the sensor noise and tare residue.
    assert np.abs(s["tool_force"]).max() < 0.05
    loop.ctrl.stop()
    assert loop.ctrl.phase == "ready" and loop.ctrl.mode is None
    # A 3 N/m admittance drifts with that residue (0.01 N is 3 mm) but stays put.
    loop.ctrl.start("cartesian_admittance")
    assert wander(1.0) < 0.01
    assert loop.ctrl.faults == []
    assert loop.ctrl.time == pytest.approx(2.5, abs=1e-9)


def test_yields_to_a_push_by_force_over_stiffness(lab: kraken.Robot) -> None:
    stiffness, force = 3.0, 0.12  # 4 cm at steady state
    loop = Loop(lab, HORIZONTAL, mass=0.5, stiffness=stiffness, damping_ratio=1.0)
    loop.run(0.5)
    loop.ctrl.start("cartesian_admittance")
    loop.run(0.5)
    before = loop.tool()
    loop.sim.push([0.0, force, 0.0])
    loop.run(6.0)
    moved = loop.tool() - before
    assert loop.ctrl.faults == [], loop.ctrl.first_fault
    assert moved[1] == pytest.approx(force / stiffness, rel=0.15), moved
    assert abs(moved[0]) < 0.01 and abs(moved[2]) < 0.01
    # The controller felt the push through the base sensor alone.
    assert loop.ctrl.sample["tool_force"][1] == pytest.approx(force, rel=0.3)
    # A stiffer spring: the same push moves the tool less.
    loop.ctrl.set_admittance(0.5, 6.0, 1.0)
    loop.run(6.0)
    assert (loop.tool() - before)[1] == pytest.approx(force / 6.0, rel=0.2)


def test_impedance_stiffness_changes_live(lab: kraken.Robot) -> None:
    """Impedance K = 300 N/m on a frictionless arm: a 3 N push deflects the tool by F / K;
    halving K live (the damping kept at its ratio) doubles it."""
    loop = Loop(lab, HORIZONTAL)
    loop.sim = kraken.SimArm(lab, q0=HORIZONTAL, seed=5, friction=False)
    loop.run(0.5)
    loop.ctrl.start("impedance")
    loop.run(0.5)
    before = loop.tool()
    force = 3.0
    loop.sim.push([0.0, force, 0.0])
    loop.run(3.0)
    d300 = (loop.tool() - before)[1]
    loop.ctrl.set_impedance(150.0, 30.0 / math.sqrt(2.0))
    loop.run(3.0)
    d150 = (loop.tool() - before)[1]
    assert loop.ctrl.faults == [], loop.ctrl.first_fault
    assert d300 == pytest.approx(force / 300.0, rel=0.05)
    assert d150 == pytest.approx(force / 150.0, rel=0.05)
    with pytest.raises(kraken.CommandRefused, match="stiffness"):
        loop.ctrl.set_impedance(-1.0, 10.0)


def test_hard_push_trips_the_collision_reflex_and_clears(lab: kraken.Robot) -> None:
    loop = Loop(lab, HORIZONTAL)
    loop.run(0.5)
    loop.ctrl.start("cartesian_admittance")
    loop.sim.push([0.0, 0.0, -60.0], duration=0.3)
    loop.run(0.5)
    assert loop.ctrl.phase == "fault"
    assert "collision" in loop.ctrl.faults
    name, _, when = loop.ctrl.first_fault
    assert name == "collision" and 0.5 < when < 0.8  # the push came at 0.5 s
    assert loop.ctrl.sample["stop"] == 2  # a collision holds with power on: stop 2
    loop.run(0.5)  # the push is over; the safe state holds
    loop.ctrl.clear_faults()
    assert loop.ctrl.phase == "ready" and loop.ctrl.faults == []
    loop.run(0.01)
    assert loop.ctrl.sample["stop"] is None
    with pytest.raises(kraken.CommandRefused):
        loop.ctrl.clear_faults()


def test_non_finite_readings_are_device_faults(lab: kraken.Robot) -> None:
    # A static arm at rest: one encoder reading and one sensor reading, given every cycle.
    sim = kraken.SimArm(lab, q0=HORIZONTAL)
    q, w = sim.read_positions(), sim.read_wrench()
    ctrl = kraken.Controller(lab)
    for k in range(300):
        ctrl.step(k * DT, q, w)
    assert ctrl.phase == "ready" and ctrl.drives_enabled
    tau = ctrl.step(300 * DT, [math.nan, q[1]], w)
    assert ctrl.phase == "fault" and "encoder fault" in ctrl.faults
    assert np.array_equal(tau, [0.0, 0.0]) and not ctrl.drives_enabled
    ctrl2 = kraken.Controller(lab)
    for k in range(300):
        ctrl2.step(k * DT, q, w)
    ctrl2.step(300 * DT, q, [math.nan] * 6)
    assert ctrl2.phase == "fault" and "sensor fault" in ctrl2.faults
    # A sensor fault holds the position (drives stay on).
    assert ctrl2.drives_enabled


def test_late_steps_are_overruns(lab: kraken.Robot) -> None:
    sim = kraken.SimArm(lab, q0=HORIZONTAL)
    q, w = sim.read_positions(), sim.read_wrench()
    ctrl = kraken.Controller(lab)
    for k in range(20):
        ctrl.step(k * DT, q, w)
    assert ctrl.faults == []
    # Called at a third of the rate the controller was configured for.
    for k in range(1, 21):
        ctrl.step(19 * DT + k * 3 * DT, q, w)
    assert "overrun" in ctrl.faults


def test_input_checks(lab: kraken.Robot) -> None:
    ctrl = kraken.Controller(lab)
    with pytest.raises(kraken.KrakenError, match=r"q: expected shape \(2,\)"):
        ctrl.step(0.0, [0.0, 0.0, 0.0], np.zeros(6))
    with pytest.raises(kraken.KrakenError, match=r"measured_wrench: expected shape \(6,\)"):
        ctrl.step(0.0, [0.0, 0.0], np.zeros(3))
    ctrl.step(0.0, [0.0, 0.0], np.zeros(6))
    with pytest.raises(kraken.KrakenError, match="does not advance"):
        ctrl.step(0.0, [0.0, 0.0], np.zeros(6))
    with pytest.raises(kraken.KrakenError, match="unknown mode"):
        ctrl.start("dance")
    with pytest.raises(kraken.KrakenError, match="admittance parameters"):
        kraken.Controller(lab, mass=-1.0)
    with pytest.raises(kraken.KrakenError, match=r"kp: expected shape \(2,\)"):
        kraken.Controller(lab, kp=[1.0, 2.0, 3.0])
    with pytest.raises(kraken.KrakenError, match="dt"):
        kraken.Controller(lab, dt=0.0)
    sim = kraken.SimArm(lab)
    with pytest.raises(kraken.KrakenError, match="not both"):
        sim.step(DT, volts=[0.0, 0.0], torque=[0.0, 0.0])
    with pytest.raises(kraken.KrakenError, match="link 5 does not exist"):
        sim.push([1.0, 0.0, 0.0], link=5)
    with pytest.raises(kraken.KrakenError, match="standard gravity"):
        kraken.SimArm(lab.with_gravity([0.0, 0.0, -1.0]))


def test_passive_sim_arm_falls_under_gravity(lab: kraken.Robot) -> None:
    sim = kraken.SimArm(lab, q0=HORIZONTAL, noise=False)
    z0 = sim.tool_pose[2, 3]
    sim.step(0.2)  # drives off: link 2 falls
    assert sim.tool_pose[2, 3] < z0 - 0.005
    assert sim.time == pytest.approx(0.2)
    # The sensor reads minus the base wrench, plus its bias.
    w = sim.read_wrench()
    assert w.shape == (6,) and np.abs(w + sim.base_wrench).max() < 5.0
    sim.set_state(HORIZONTAL, [0.0, 0.0])
    assert np.allclose(sim.q, HORIZONTAL)
    assert not sim.brakes_engaged


def test_a_sim_arm_with_brakes_holds_unpowered_and_moves_powered(lab: kraken.Robot) -> None:
    sim = kraken.SimArm(lab, q0=HORIZONTAL, noise=False, brakes=True)
    assert sim.brakes_engaged
    z0 = sim.tool_pose[2, 3]
    sim.step(0.2)  # drives off: the brakes hold link 2 where it is
    assert sim.tool_pose[2, 3] == z0 and np.array_equal(sim.q, HORIZONTAL)
    # Powered with no torque: the brakes let go and link 2 falls.
    sim.step(0.2, torque=[0.0, 0.0])
    assert not sim.brakes_engaged and sim.tool_pose[2, 3] < z0 - 0.005
    sim.step(0.01)  # off again: locked at once, wherever it is
    q = sim.q.copy()
    sim.step(0.2)
    assert sim.brakes_engaged and np.array_equal(sim.q, q)


@pytest.mark.parametrize("name", ["kraken_7dof", "lab_2dof"])
def test_every_joint_count_dispatches(name: str) -> None:
    robot = kraken.Robot.builtin(name)
    q0 = [0.6 if i % 2 else 0.0 for i in range(robot.dof)] if robot.dof > 2 else HORIZONTAL
    loop = Loop(robot, q0, kp=1500.0, kd=10.0)
    assert loop.ctrl.dof == loop.sim.dof == robot.dof
    loop.run(0.5)
    assert loop.ctrl.phase == "ready", loop.ctrl.first_fault
    loop.ctrl.start("position")
    loop.run(0.3)
    assert loop.ctrl.faults == [], loop.ctrl.first_fault
    assert np.abs(loop.sim.q - q0).max() < 0.01


def chain_urdf(n: int) -> str:
    """A vertical chain of `n` revolute joints about y, 0.1 m links of 1 kg."""
    links = "".join(
        f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1"/>'
        f'<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        for i in range(1, n + 1)
    )
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
        f'<origin xyz="0 0 {0.1 if i > 1 else 0.0}"/><axis xyz="0 1 0"/>'
        f'<limit lower="-3" upper="3" effort="100" velocity="3"/></joint>'
        for i in range(1, n + 1)
    )
    return f'<robot name="c{n}"><link name="l0"/>{links}{joints}</robot>'


def test_the_controller_is_built_for_1_to_8_joints_and_refuses_9() -> None:
    for n in range(1, 9):
        robot = kraken.Robot.from_urdf_string(chain_urdf(n))
        ctrl, sim = kraken.Controller(robot, dt=DT), kraken.SimArm(robot, q0=np.zeros(n))
        assert ctrl.dof == sim.dof == n
        assert ctrl.step(0.0, sim.read_positions(), sim.read_wrench()).shape == (n,)
    nine = kraken.Robot.from_urdf_string(chain_urdf(9))
    assert nine.dof == 9
    for make in (lambda: kraken.Controller(nine, dt=DT), lambda: kraken.SimArm(nine, q0=np.zeros(9))):
        with pytest.raises(kraken.KrakenError, match="run arms of 1 to 8 joints; this one has 9"):
            make()


def test_a_push_on_the_elbow_yields_there_under_contact_admittance(lab: kraken.Robot) -> None:
    """The cycle locates the push on link 2 from the base sensor, and with the law at the
    contact the pushed point yields by F / K along the force (the tool law moves it a third
    of that: the tool force that explains the wrench is smaller than the push)."""
    q0 = np.array([0.3, 1.2])
    stiffness, newtons = 250.0, 5.0
    # A third of the bar from joint 2, on the face across it (frame 2 = the tool frame).
    point = np.array([-0.2, 0.015, 0.049])
    rotation = lab.forward_kinematics(q0)[:3, :3]
    force = rotation @ np.array([0.0, -newtons, 0.0])

    def moved(interaction: str) -> tuple[float, Loop]:
        loop = Loop(lab, q0, mass=2.0, stiffness=stiffness, interaction=interaction)
        assert loop.ctrl.interaction == interaction
        loop.run(0.5)
        loop.ctrl.start("cartesian_admittance")
        loop.run(0.4)

        def where() -> np.ndarray:
            t = loop.sim.tool_pose
            return t[:3, :3] @ point + t[:3, 3]

        before = where()
        loop.sim.push(force, link=1, point=point, ramp=0.2)
        loop.run(3.5)
        assert loop.ctrl.faults == [], loop.ctrl.first_fault
        return float((where() - before) @ force / newtons), loop

    along, loop = moved("contact")
    assert along == pytest.approx(newtons / stiffness, rel=0.1)
    s = loop.ctrl.sample
    assert s["contact_state"] == "located" and s["contact_link"] == 1
    link, anchor = loop.ctrl.anchor
    assert link == 1 and np.linalg.norm(anchor - point) < 0.01
    at_tool, _ = moved("tool")
    assert at_tool < 0.5 * newtons / stiffness
    # Switching back while running is accepted; a name that is not a point is refused.
    loop.ctrl.set_interaction("tool")
    assert loop.ctrl.interaction == "tool"
    with pytest.raises(kraken.KrakenError, match='unknown interaction point "elbow"'):
        loop.ctrl.set_interaction("elbow")
    with pytest.raises(kraken.KrakenError, match="unknown interaction point"):
        kraken.Controller(lab, interaction="wrist")


def test_gains_are_set_per_axis_where_the_arm_controls_them(lab: kraken.Robot) -> None:
    seven = kraken.Controller(kraken.Robot.builtin("kraken_7dof"))
    seven.set_admittance(0.2, 8.0, 1.0, axis="rz")
    seven.set_admittance(0.1, 4.0, 1.0, axis="rotation")
    seven.set_admittance(2.0, 300.0, 0.9, axis="y")
    seven.set_impedance(30.0, 3.0, axis="rx")
    seven.set_admittance(0.5, 10.0, 1.0, axis="null")
    with pytest.raises(kraken.KrakenError, match="the null space's spring is the same in impedance"):
        seven.set_impedance(10.0, 1.0, axis="null")
    with pytest.raises(kraken.CommandRefused, match="outside the allowed range"):
        seven.set_impedance(600.0, 3.0, axis="rotation")
    # The lab arm's 2 joints hold its tool's position only.
    two = kraken.Controller(lab)
    two.set_admittance(0.5, 3.0, 1.0, axis="x")
    with pytest.raises(kraken.CommandRefused, match=r"position only \(2 joints\)"):
        two.set_admittance(0.1, 4.0, 1.0, axis="rotation")
    with pytest.raises(kraken.KrakenError, match="unknown axis 'elbow'|unknown axis \"elbow\""):
        two.set_impedance(10.0, 1.0, axis="elbow")


def test_force_feedforward_removes_the_position_loops_own_compliance(lab: kraken.Robot) -> None:
    """A soft position loop (Kp 20 N·m/rad) bends under the push the admittance yields to:
    the tool moves by F / K plus J Kp^-1 J^T F (a second formulation, from the Jacobian).
    With the load fed forward to the motors it moves by F / K alone."""
    stiffness, kp, push = 30.0, 20.0, np.array([0.0, 0.3, 0.0])
    j = lab.jacobian(HORIZONTAL)[:3]
    bend = j @ j.T @ push / kp
    assert bend[1] > 0.1 * push[1] / stiffness  # the loop's share is large enough to see
    for share, expect in [(0.0, push / stiffness + bend), (1.0, push / stiffness)]:
        loop = Loop(lab, HORIZONTAL, kp=kp, stiffness=stiffness, force_feedforward=share)
        loop.sim = kraken.SimArm(lab, q0=HORIZONTAL, seed=5, friction=False)
        loop.run(0.5)
        loop.ctrl.start("cartesian_admittance")
        loop.run(0.5)
        before = loop.tool()
        loop.sim.push(push)
        loop.run(4.0)
        moved = loop.tool() - before
        assert loop.ctrl.faults == [], loop.ctrl.first_fault
        assert moved[1] == pytest.approx(expect[1], rel=0.05), (share, moved, expect)
    with pytest.raises(kraken.KrakenError, match="force_feedforward is 1.5"):
        kraken.Controller(lab, force_feedforward=1.5)


def test_the_sample_carries_the_manipulability(lab: kraken.Robot) -> None:
    """The lab arm's tool position: the product of the singular values of its linear
    Jacobian (numpy's SVD, a second formulation) at the measured joints; zero stretched."""
    for q0 in (HORIZONTAL, [0.4, 0.8], [0.0, 0.0]):
        loop = Loop(lab, q0)
        loop.run(0.1)
        s = loop.ctrl.sample
        expect = np.prod(np.linalg.svd(lab.jacobian(s["q"])[:3], compute_uv=False))
        assert s["manipulability"] == pytest.approx(expect, rel=1e-9, abs=1e-12), q0
    assert s["manipulability"] < 1e-6


def test_the_sample_carries_the_base_motion_the_model_used(lab: kraken.Robot) -> None:
    """On a fixed base: the robot's gravity, the base at rest, still water."""
    loop = Loop(lab, HORIZONTAL)
    loop.run(0.05)
    s = loop.ctrl.sample
    assert np.array_equal(s["base_gravity"], [0.0, 0.0, -9.80665])
    for key in ("base_angular_velocity", "base_angular_acceleration", "base_linear_acceleration", "water_velocity"):
        assert s[key].shape == (3,) and not s[key].any(), key


def test_a_payload_the_model_carries_is_not_felt(lab: kraken.Robot) -> None:
    """The simulated arm picks up 0.2 kg at the tool: untold, the estimate reads its weight
    (-m g along z); told with ``set_payload`` (``com`` as a Fortran-ordered float32 array, any
    array numpy users pass), it reads nothing; impossible payloads are refused."""
    weight = 0.2 * 9.80665

    def felt(tell: bool) -> float:
        loop = Loop(lab, HORIZONTAL)
        loop.run(0.5)
        loop.ctrl.start("position")
        loop.run(0.5)
        before = loop.ctrl.sample["tool_force"][2]
        com = np.asfortranarray(np.array([[0.02, 0.0, 0.0]], dtype=np.float32))[0]
        loop.sim.set_payload(0.2, com=com, radius=0.02)
        if tell:
            loop.ctrl.set_payload(0.2, com=com, radius=0.02)
            mass, c, r = loop.ctrl.payload
            assert mass == 0.2 and r == 0.02 and c == pytest.approx([0.02, 0.0, 0.0])
        forces = []
        loop.run(1.0, lambda: forces.append(loop.ctrl.sample["tool_force"][2]))
        return float(np.mean(forces[-250:])) - before

    assert felt(False) == pytest.approx(-weight, rel=0.05)
    assert abs(felt(True)) < 0.02
    ctrl = kraken.Controller(lab)
    for bad, match in [(-1.0, "negative"), (50.0, "rated"), (float("nan"), "finite")]:
        with pytest.raises(kraken.CommandRefused, match=match):
            ctrl.set_payload(bad)
    with pytest.raises(kraken.CommandRefused, match="tool point"):
        ctrl.set_payload(1.0, com=[0.0, 0.0, 3.0])
    with pytest.raises(kraken.KrakenError, match="com"):
        ctrl.set_payload(1.0, com=[0.0, 0.0])
    assert ctrl.payload[0] == 0.0
