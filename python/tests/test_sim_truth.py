"""kraken.SimArm(truth=...): a simulated arm that is not its model, checked against the
closed form of a resting arm's weight on the base sensor."""

from __future__ import annotations

import numpy as np
import pytest

import kraken

LAB = kraken.Robot.builtin("lab_2dof")
G = np.array([0.0, 0.0, -9.80665])
Q0 = [0.4, 0.9]


def resting(truth):
    """The reading of the arm locked by its brakes at Q0, and its truth."""
    sim = kraken.SimArm(LAB, q0=Q0, noise=False, brakes=True, truth=truth)
    sim.step(0.05)
    return sim.read_wrench(), sim.truth


def weight_on_sensor(truth) -> np.ndarray:
    """Force and moment about the base origin the links' weights put on the sensor."""
    poses = LAB.link_poses(Q0)
    force, moment = np.zeros(3), np.zeros(3)
    for m, c, pose in zip(truth["masses"], truth["coms"], poses):
        p = pose[:3, :3] @ c + pose[:3, 3]
        force += m * G
        moment += np.cross(p, m * G)
    return np.concatenate([force, moment])


def test_a_perturbed_arm_weighs_on_the_sensor_what_its_truth_says() -> None:
    w0, t0 = resting(None)
    w1, t1 = resting({"seed": 5, "terms": ["inertia"]})
    assert t0["terms"] == [] and t1["terms"] == ["inertia"]
    # The nominal truth is the model: its masses are the robot's.
    np.testing.assert_allclose(t0["masses"], LAB.parameters()[0::10], rtol=0, atol=0)
    assert np.max(np.abs(t1["masses"] / t0["masses"] - 1.0)) <= 0.15
    assert not np.allclose(t1["masses"], t0["masses"])
    # The bias cancels in the difference; what remains is the weights' difference.
    expected = weight_on_sensor(t1) - weight_on_sensor(t0)
    assert np.linalg.norm(expected[:3]) > 0.05
    np.testing.assert_allclose(w1 - w0, expected, atol=1e-6)


def test_a_mounting_error_is_the_only_change_when_it_is_the_only_term() -> None:
    w0, _ = resting(None)
    w1, t1 = resting({"seed": 2, "terms": ["mounting"]})
    np.testing.assert_array_equal(t1["amplifier_gains"], [1.0, 1.0])
    m = t1["mounting"]
    assert m.shape == (4, 4) and not np.allclose(m, np.eye(4))
    # The same load seen in the true sensor frame (mounting = the frame's pose in the
    # modelled one): force turned, moment turned and shifted to the new origin.
    load = weight_on_sensor(resting(None)[1])
    bias = w0 - load
    r, p = m[:3, :3], m[:3, 3]
    f = r.T @ load[:3]
    n = r.T @ (load[3:] - np.cross(p, load[:3]))
    np.testing.assert_allclose(w1 - bias, np.concatenate([f, n]), atol=1e-6)


def test_truth_is_reproducible_and_refuses_what_it_does_not_know() -> None:
    a = kraken.SimArm(LAB, truth="perturbed").truth
    b = kraken.SimArm(LAB, truth={"seed": 1}).truth
    assert a["terms"] == ["inertia", "joint_offsets", "mounting", "amplifier_gains", "friction", "cable"]
    for k in ("masses", "coms", "inertias", "joint_offsets", "amplifier_gains", "mounting"):
        np.testing.assert_array_equal(a[k], b[k])
    assert a["cable"] is True and a["inertias"].shape == (2, 3, 3)
    c = kraken.SimArm(LAB, truth={"seed": 2}).truth
    assert not np.array_equal(a["masses"], c["masses"])
    for bad in ("perturbd", {"terms": ["cables"]}, {"seed": -1}, {"sed": 1}, 3.0):
        with pytest.raises(kraken.KrakenError):
            kraken.SimArm(LAB, truth=bad)
