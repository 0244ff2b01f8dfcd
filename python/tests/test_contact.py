"""kraken.Robot.locate_contact: a push at a known point of the lab arm's surface is found
there (the wrench built here from the force and the point, the joint torques from the
tool Jacobian moved to the point), batches equal one-by-one calls whatever the memory
layout, and bad input is refused."""

from __future__ import annotations

import numpy as np
import pytest

import kraken


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def push_on_the_bar(robot: kraken.Robot, q: np.ndarray, along: float, newtons: float):
    """A push down onto the top face of the lab arm's bar (link 2, a 300 x 30 x 30 mm box
    centred 0.15 m behind the tip and 49 mm up its joint axis): point, force, wrench, torques."""
    t = robot.forward_kinematics(q)
    p = t[:3, :3] @ np.array([-along, 0.0, 0.064]) + t[:3, 3]
    f = -t[:3, 2] * newtons
    w = np.concatenate([f, np.cross(p, f)])
    j = robot.jacobian(q)
    j_point = j[:3] - skew(p - t[:3, 3]) @ j[3:]
    return p, f, w, j_point.T @ f


def test_a_push_is_found_where_it_is() -> None:
    robot = kraken.Robot.builtin("lab_2dof")
    q = np.array([0.4, 1.1])
    p, f, w, tau = push_on_the_bar(robot, q, 0.1, 10.0)
    for torques in (None, tau):
        c = robot.locate_contact(q, w, torques)
        assert c["located"] and c["state"] == 0 and c["link"] == 1
        assert np.allclose(c["point"], p, atol=1e-9)
        assert np.allclose(c["force"], f)
        assert np.allclose(c["normal"], -f / 10.0, atol=1e-9)
    assert np.isnan(robot.locate_contact(q, w)["torque_residual"])
    assert robot.locate_contact(q, w, tau)["torque_residual"] < 1e-9
    # Nothing touching, and a pure moment: no location, said so.
    none = robot.locate_contact(q, np.zeros(6))
    assert none["state"] == 1 and not none["located"] and none["link"] == -1
    assert np.all(np.isnan(none["point"]))
    assert robot.locate_contact(q, [0, 0, 0, 0, 3.0, 0])["state"] == 2


def test_a_near_miss_is_located_on_the_line_of_action() -> None:
    """Issue 34: a line passing beside the arm within ``max_miss`` is located at its point
    nearest the surface, which reproduces the wrench, not at the surface point beside it."""
    robot = kraken.Robot.builtin("lab_2dof")
    q = np.zeros(2)
    # At q = 0 the column (link 0, radius 30 mm) stands on the z axis; a push along y whose
    # line passes 1 cm beside it.
    beside = np.array([0.04, 0.0, 0.12])
    f = np.array([0.0, 10.0, 0.0])
    w = np.concatenate([f, np.cross(beside, f)])
    c = robot.locate_contact(q, w)
    assert c["located"] and c["state"] == 0 and c["link"] == 0
    assert abs(c["miss"] - 0.01) < 1e-6
    assert np.allclose(c["point"], beside, atol=1e-6)
    assert np.allclose(np.cross(c["point"], c["force"]), w[3:], atol=1e-9)
    assert np.allclose(c["point"] - c["miss"] * c["normal"], [0.03, 0.0, 0.12], atol=1e-6)
    # Farther than max_miss (3 cm by default, or as given): the line misses the arm.
    far = np.array([0.061, 0.0, 0.12])
    missed = robot.locate_contact(q, np.concatenate([f, np.cross(far, f)]))
    assert missed["state"] == 3 and not missed["located"] and missed["link"] == -1
    assert np.all(np.isnan(missed["point"]))
    assert robot.locate_contact(q, w, max_miss=0.005)["state"] == 3


def test_batches_equal_single_calls_in_any_memory_layout() -> None:
    robot = kraken.Robot.builtin("lab_2dof")
    rng = np.random.default_rng(7)
    qs, ws, taus = [], [], []
    for _ in range(40):
        q = rng.uniform([-2.5, -1.5], [2.5, 1.5])
        _, _, w, tau = push_on_the_bar(robot, q, rng.uniform(0.02, 0.28), rng.uniform(2, 20))
        qs.append(q), ws.append(w), taus.append(tau)
    q, w, tau = np.array(qs), np.array(ws), np.array(taus)
    batch = robot.locate_contact(q, w, tau)
    assert batch["point"].shape == (40, 3) and batch["link"].shape == (40,)
    assert np.all(batch["link"] == 1)
    for k in range(0, 40, 7):
        one = robot.locate_contact(q[k], w[k], tau[k])
        for key in batch:
            assert np.array_equal(batch[key][k], one[key], equal_nan=True), key
    # Fortran order, a strided view, a reversed view: the same answer to the bit.
    wide = np.zeros((40, 12))
    wide[:, ::2] = w
    layouts = [
        (np.asfortranarray(q), np.asfortranarray(w), np.asfortranarray(tau)),
        (q, wide[:, ::2], tau),
        (q[::-1][::-1], w, np.ascontiguousarray(tau[:, ::-1])[:, ::-1]),
    ]
    for lq, lw, lt in layouts:
        again = robot.locate_contact(lq, lw, lt)
        for key in batch:
            assert np.array_equal(again[key], batch[key], equal_nan=True), key
    # float32 joints and a list of wrenches: converted, the same as their float64 values.
    q32 = q.astype(np.float32)
    a = robot.locate_contact(q32, w.tolist(), tau)
    b = robot.locate_contact(q32.astype(np.float64), w, tau)
    assert np.array_equal(a["point"], b["point"]) and np.array_equal(a["link"], b["link"])


def test_bad_input_is_refused() -> None:
    robot = kraken.Robot.builtin("lab_2dof")
    with pytest.raises(kraken.KrakenError, match="wrench: expected shape"):
        robot.locate_contact([0.1, 0.2], [1.0, 2.0, 3.0])
    with pytest.raises(kraken.KrakenError, match="q: expected shape"):
        robot.locate_contact([0.1, 0.2, 0.3], np.zeros(6))
    with pytest.raises(kraken.KrakenError, match="tau_ext: expected shape"):
        robot.locate_contact(np.zeros((3, 2)), np.zeros((3, 6)), np.zeros((2, 2)))
    with pytest.raises(kraken.KrakenError, match="finite"):
        robot.locate_contact([0.1, np.nan], np.zeros(6))
    with pytest.raises(kraken.KrakenError, match="min_force"):
        robot.locate_contact([0.1, 0.2], np.zeros(6), min_force=-1.0)
    # A URDF without collision elements has no surface to locate on.
    bare = kraken.Robot.from_urdf_string(robot.to_urdf())
    with pytest.raises(kraken.KrakenError, match="no surface"):
        bare.locate_contact([0.1, 0.2], np.zeros(6))
