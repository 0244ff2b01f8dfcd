"""The dynamics against Pinocchio on the same arms, read by Pinocchio from URDF files.

The built-in models are exported with ``Robot.to_urdf`` (``Chain::to_urdf``: URDF link
frames at the joints, joint offsets folded into the origins) and loaded by Pinocchio's own
URDF parser. Everything compared is independent of where the link frames sit: joint
torques, base wrench, mass matrix, tool pose, tool Jacobian.

The base wrench in Pinocchio, two ways:

1. After ``pin.rnea``, ``data.f[1]`` is the spatial force joint 1's parent (the universe,
   i.e. the fixed base) transmits to the subtree of joint 1, in joint 1's frame, gravity
   included (Pinocchio folds gravity into the base acceleration as we do).
   ``data.liMi[1].act(data.f[1])`` expresses it in the base frame about the base origin:
   the wrench the base exerts on the arm. (``liMi[1]`` is the universe-to-joint-1 placement
   at ``q``, which ``rnea`` fills; ``data.oMi`` is not updated by ``rnea`` in Pinocchio 4.1
   and would need a ``forwardKinematics`` first.) ``pin.Force`` is ``[linear; angular]``,
   our ``[F; M]`` order.
2. Newton-Euler for the whole arm from the centroidal momentum rate ``dh_G`` (about the
   centre of mass ``c``, world-aligned, ``pin.computeCentroidalMomentumTimeVariation``):
   ``F = dh_G.linear - m g`` and, about the base origin, ``M = dh_G.angular + c x F``
   (gravity acts at ``c``, so it adds no moment about ``c``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import kraken
from conftest import random_states

G = np.array([0.0, 0.0, -9.80665])
TOL = 1e-9


@pytest.fixture(scope="module", params=["kraken_7dof", "lab_2dof"])
def arms(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    ours = kraken.Robot.builtin(request.param)
    path = tmp_path_factory.mktemp("urdf") / f"{request.param}.urdf"
    path.write_text(ours.to_urdf(request.param))
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = G
    assert model.nq == model.nv == ours.dof, "every joint a 1-DOF revolute joint in Pinocchio too"
    assert [model.names[i] for i in range(1, model.njoints)] == ours.joint_names
    # Our model read back from the same file (URDF link frames), and the built-in one (DH frames).
    return [ours, kraken.Robot.from_urdf(path, tip_link="tool")], model


def scaled(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / (1.0 + np.abs(b).max()))


def test_rnea_matches_pinocchio(arms) -> None:
    robots, model = arms
    data = model.createData()
    q, qd, qdd = random_states(model.nq, 40, seed=11)
    want = np.stack([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(len(q))])
    for robot in robots:
        assert scaled(robot.rnea(q, qd, qdd), want) < TOL


def test_base_wrench_matches_pinocchio_joint1_force(arms) -> None:
    robots, model = arms
    data = model.createData()
    q, qd, qdd = random_states(model.nq, 40, seed=12)
    want = []
    for i in range(len(q)):
        pin.rnea(model, data, q[i], qd[i], qdd[i])
        f = data.liMi[1].act(data.f[1])
        want.append(np.concatenate([f.linear, f.angular]))
    want = np.array(want)
    for robot in robots:
        assert scaled(robot.base_wrench(q, qd, qdd), want) < TOL


def test_base_wrench_matches_pinocchio_centroidal_momentum_rate(arms) -> None:
    robots, model = arms
    data = model.createData()
    mass = pin.computeTotalMass(model)
    q, qd, qdd = random_states(model.nq, 40, seed=13)
    want = []
    for i in range(len(q)):
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, q[i], qd[i], qdd[i])
        c = data.com[0].copy()
        force = dh.linear - mass * G
        want.append(np.concatenate([force, dh.angular + np.cross(c, force)]))
    want = np.array(want)
    for robot in robots:
        assert robot.total_mass == pytest.approx(mass, rel=1e-12)
        assert scaled(robot.base_wrench(q, qd, qdd), want) < TOL


def test_mass_matrix_matches_pinocchio(arms) -> None:
    robots, model = arms
    data = model.createData()
    q, _, _ = random_states(model.nq, 40, seed=14)
    want = []
    for qi in q:
        m = pin.crba(model, data, qi).copy()
        want.append(np.triu(m) + np.triu(m, 1).T)  # CRBA fills the upper triangle
    want = np.array(want)
    for robot in robots:
        assert scaled(robot.mass_matrix(q), want) < TOL


def test_gravity_matches_pinocchio(arms) -> None:
    robots, model = arms
    data = model.createData()
    q, _, _ = random_states(model.nq, 20, seed=15)
    want = np.stack([pin.computeGeneralizedGravity(model, data, qi) for qi in q])
    for robot in robots:
        assert scaled(robot.gravity(q), want) < TOL


def test_tool_pose_and_jacobian_match_pinocchio(arms) -> None:
    robots, model = arms
    data = model.createData()
    tool = model.getFrameId("tool")
    assert tool < model.nframes
    q, _, _ = random_states(model.nq, 40, seed=16)
    poses, jacs = [], []
    for qi in q:
        pin.framesForwardKinematics(model, data, qi)
        poses.append(data.oMf[tool].homogeneous.copy())
        jacs.append(pin.computeFrameJacobian(model, data, qi, tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
    poses, jacs = np.array(poses), np.array(jacs)
    for robot in robots:
        assert np.abs(robot.forward_kinematics(q) - poses).max() < TOL
        assert np.abs(robot.jacobian(q) - jacs).max() < TOL
