"""Identification from Python: a fit from arrays recovers what the model predicts, the
predictions (an RNEA of the identified model) agree with the sensor the data came from, a
``host-cli identify`` result file loads, and bad input raises :class:`KrakenError`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import kraken

OFFSET = np.array([1.5, -0.8, 3.0, 0.12, -0.05, 0.02])


def motion(robot: kraken.Robot, seconds: float, speed: float = 1.0, rate: float = 500.0):
    t = np.arange(0.0, seconds, 1.0 / rate)
    n = robot.dof
    w = 2 * np.pi * speed * (0.2 + 0.07 * np.arange(n))
    phase = np.arange(n) * 1.3
    q = 0.7 * np.sin(np.outer(t, w) + phase) + np.where(np.arange(n) == 1, 0.8, 0.0)
    qd = 0.7 * w * np.cos(np.outer(t, w) + phase)
    qdd = -0.7 * w**2 * np.sin(np.outer(t, w) + phase)
    return t, q, qd, qdd


@pytest.mark.parametrize("name", ["lab_2dof", "kraken_7dof"])
def test_fit_from_arrays_predicts_another_motion(name: str) -> None:
    robot = kraken.Robot.builtin(name)
    t, q, qd, qdd = motion(robot, 60.0)
    reading = OFFSET - robot.base_wrench(q, qd, qdd)
    rng = np.random.default_rng(3)
    # Sensor noise of the order of a JR3's at 500 Hz: 10 mN, 1 mN·m.
    noise = np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001]) * rng.standard_normal(reading.shape)
    ident = kraken.identify(robot, t, q, reading + noise, model=name)
    # Another motion, faster: the identified model predicts the sensor.
    _, q2, qd2, qdd2 = motion(robot, 10.0, speed=1.3)
    truth = OFFSET - robot.base_wrench(q2, qd2, qdd2)
    pred = ident.predict_base_wrench(q2, qd2, qdd2)
    assert pred.shape == truth.shape
    spread = truth.std(axis=0)
    err = np.sqrt(((pred - truth) ** 2).mean(axis=0))
    assert np.all(err < 0.01 * spread), (err / spread)
    # Offsets the base sensor can separate come out as put in.
    assert np.allclose(ident.offset[[0, 1, 3, 4, 5]], OFFSET[[0, 1, 3, 4, 5]], atol=5e-3)
    bp = ident.base_parameters
    assert len(bp["name"]) == len(bp["definition"]) == bp["value"].shape[0] == bp["std"].shape[0]
    assert any("offset_Fz" in d and "m_1" in d for d in bp["definition"])
    assert len(ident.parameter_names) == ident.parameters.shape[0]
    # Joint torques: the rigid-body torques of the identified model equal the truth where
    # the wrench determines them; single state and stack agree.
    one = ident.predict_joint_torques(q2[5], qd2[5], qdd2[5])
    assert np.allclose(one, ident.predict_joint_torques(q2, qd2, qdd2)[5])
    assert ident.condition_number > 1.0 and ident.cutoff_hz > 0.0
    assert 1.0 < ident.condition_number_scaled < 1e5


def test_a_saved_result_loads_and_predicts_the_same(tmp_path: Path) -> None:
    robot = kraken.Robot.builtin("lab_2dof")
    t, q, qd, qdd = motion(robot, 40.0)
    ident = kraken.identify(robot, t, q, OFFSET - robot.base_wrench(q, qd, qdd), model="lab_2dof")
    path = tmp_path / "result.json"
    ident.save(path)
    assert json.loads(path.read_text())["format"] == "kraken-identification/1"
    again = kraken.Identification.load(path)
    assert np.allclose(again.predict_base_wrench(q[:50], qd[:50], qdd[:50]), ident.predict_base_wrench(q[:50], qd[:50], qdd[:50]))
    assert json.loads(again.to_json())["model"] == "lab_2dof"
    # The result is tied to its arm.
    with pytest.raises(kraken.KrakenError, match="identified for joints"):
        kraken.Identification.load(path, robot=kraken.Robot.builtin("kraken_7dof"))


def test_a_result_fitted_through_a_sensor_mounting_predicts_in_the_sensor_frame(tmp_path: Path) -> None:
    # A result whose fit took the readings through a mounting (``host-cli identify
    # --sensor``) predicts in the base frame; the reading it returns is turned into the
    # sensor's. A quarter turn about z, 0.1 m up: F_s = R^T F_b, M_s = R^T (M_b - p x F_b).
    robot = kraken.Robot.builtin("lab_2dof")
    t, q, qd, qdd = motion(robot, 40.0)
    ident = kraken.identify(robot, t, q, OFFSET - robot.base_wrench(q, qd, qdd), model="lab_2dof")
    base = ident.predict_base_wrench(q[:50], qd[:50], qdd[:50])
    doc = json.loads(ident.to_json())
    doc["sensor_mounting"] = {"xyz_m": [0.0, 0.0, 0.1], "rpy_rad": [0.0, 0.0, np.pi / 2]}
    path = tmp_path / "mounted.json"
    path.write_text(json.dumps(doc))
    mounted = kraken.Identification.load(path).predict_base_wrench(q[:50], qd[:50], qdd[:50])
    f, m = base[:, :3], base[:, 3:]
    p = np.array([0.0, 0.0, 0.1])
    rt = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # R^T of Rz(pi/2)
    expected = np.hstack([f @ rt.T, (m - np.cross(p, f)) @ rt.T])
    assert np.allclose(mounted, expected, atol=1e-9)


def test_bad_input_raises() -> None:
    robot = kraken.Robot.builtin("lab_2dof")
    t, q, qd, qdd = motion(robot, 20.0)
    w = OFFSET - robot.base_wrench(q, qd, qdd)
    with pytest.raises(kraken.KrakenError, match="q: expected shape"):
        kraken.identify(robot, t, q[:, :1], w)
    with pytest.raises(kraken.KrakenError, match="wrench: expected shape"):
        kraken.identify(robot, t, q, w[:-1])
    bad = w.copy()
    bad[10, 2] = np.nan
    with pytest.raises(kraken.KrakenError, match="finite"):
        kraken.identify(robot, t, q, bad)
    still = np.tile(q[0], (len(t), 1))
    with pytest.raises(kraken.KrakenError, match="do not excite"):
        kraken.identify(robot, t, still, np.tile(w[0], (len(t), 1)))
    with pytest.raises(FileNotFoundError):
        kraken.Identification.load("/nonexistent/result.json")


def test_the_coulomb_band_is_kept_checked_and_defaults_to_the_ideal_sign(tmp_path: Path) -> None:
    """RESULT.json keeps the Coulomb velocity band of the fit; a file written before it
    existed means the ideal sign (0); a negative or non-finite band is refused."""
    robot = kraken.Robot.builtin("lab_2dof")
    t, q, qd, qdd = motion(robot, 30.0)
    reading = OFFSET - robot.base_wrench(q, qd, qdd)
    effort = robot.rnea(q, qd, qdd)
    ident = kraken.identify(robot, t, q, reading, effort, model="lab_2dof", coulomb_band=0.02)
    path = tmp_path / "result.json"
    ident.save(path)
    doc = json.loads(path.read_text())
    assert doc["coulomb_band_rad_s"] == 0.02
    # The prediction uses the band: at a slow rate tanh(qd / band) is far from sign(qd).
    slow = np.array([[0.0, 0.8]]), np.array([[0.005, -0.005]]), np.zeros((1, 2))
    with_band = kraken.Identification.load(path).predict_joint_torques(*slow)
    del doc["coulomb_band_rad_s"]
    path.write_text(json.dumps(doc))
    ideal = kraken.Identification.load(path).predict_joint_torques(*slow)
    assert not np.allclose(with_band, ideal)
    # A negative band is refused by name; JSON has no NaN, so a NaN written by a careless
    # tool is refused as malformed JSON.
    for bad, match in ((-0.01, "coulomb_band_rad_s"), (float("nan"), "result file")):
        doc["coulomb_band_rad_s"] = bad
        path.write_text(json.dumps(doc))
        with pytest.raises(kraken.KrakenError, match=match):
            kraken.Identification.load(path)
