"""kraken.read_mcap against the formulas of the Rust example ``write_sample_log`` (the same
log the independent-reader test in test_mcap_log.py checks), a truncated copy, and files
that are not Kraken logs."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import kraken
from test_mcap_log import BASE_FRAME, CYCLES, DOF, NAMES, SENSOR_FRAME, expected, find_cargo


@pytest.fixture(scope="module")
def sample_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("kraken_mcap") / "log.mcap"
    repo = Path(__file__).resolve().parents[2]
    cmd = [find_cargo(), "run", "-q", "-p", "kraken-telemetry", "--example", "write_sample_log", "--", str(out)]
    done = subprocess.run(cmd, cwd=repo, env=os.environ.copy(), capture_output=True, text=True)
    assert done.returncode == 0, f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}"
    return out


def check_against_formulas(log: dict, count: int) -> None:
    e = [expected(k) for k in range(count)]
    t_ns = np.array([x["time_ns"] for x in e], dtype=np.uint64)
    js = log["/joint_states"]
    assert js["stamp_ns"].dtype == np.uint64 and np.array_equal(js["stamp_ns"], t_ns)
    assert np.array_equal(js["t"], t_ns * 1e-9)
    assert js["position"].shape == (count, DOF)
    assert np.array_equal(js["position"], [x["q"] for x in e])
    assert np.array_equal(js["velocity"], [x["qd"] for x in e])
    assert np.array_equal(js["effort"], [x["torque_cmd"] for x in e])
    jc = log["/joint_commands"]
    assert np.array_equal(jc["position"], [x["q_cmd"] for x in e])
    assert np.array_equal(jc["effort"], [x["torque_cmd"] for x in e])
    assert "velocity" not in jc
    bw = log["/base_wrench"]
    assert bw["wrench"].shape == (count, 6) and bw["frame_id"] == SENSOR_FRAME
    assert np.array_equal(bw["wrench"], [x["wrench_raw"] for x in e])
    ew = log["/external_wrench"]
    assert ew["frame_id"] == BASE_FRAME
    assert np.array_equal(ew["wrench"], [x["wrench_ext"] for x in e])
    c = log["/kraken/cycle"]
    assert np.array_equal(c["cycle"], np.arange(count))
    for field in ("phase", "mode", "stop", "faults", "sensor_counter", "soft_limited", "warnings", "wake_late_ns", "compute_ns", "period_ns", "overruns", "spin_ns"):
        assert np.array_equal(c[field], [x[field] for x in e]), field
    assert np.array_equal(c["unexplained"], [x["unexplained"] for x in e])
    assert np.array_equal(c["tool_force"], [x["tool_force"] for x in e])
    assert np.array_equal(c["volts"], [x["volts"] for x in e])
    assert np.array_equal(c["acceleration"], [x["qdd"] for x in e])
    for field in (
        "contact_state",
        "contact_link",
        "contact_point",
        "contact_force",
        "manipulability",
        "gripper_width",
        "gripper_force",
        "gripper_state",
        "base_gravity",
        "base_angular_velocity",
        "base_angular_acceleration",
        "base_linear_acceleration",
        "water_velocity",
    ):
        assert np.array_equal(c[field], [x[field] for x in e]), field


def test_whole_log(sample_log: Path) -> None:
    log = kraken.read_mcap(sample_log)
    assert log["joint_names"] == NAMES
    assert log["model"] == "lab_2dof"
    assert log["base_frame"] == BASE_FRAME and log["sensor_frame"] == SENSOR_FRAME
    assert log["truncated"] is False and log["truncation"] is None
    check_against_formulas(log, CYCLES)
    assert kraken.read_mcap(str(sample_log))["/joint_states"]["position"].shape == (CYCLES, DOF)


def test_truncated_log_returns_the_intact_chunks(sample_log: Path, tmp_path: Path) -> None:
    data = sample_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    log = kraken.read_mcap(cut)
    assert log["truncated"] is True
    assert isinstance(log["truncation"], str) and log["truncation"]
    count = len(log["/joint_states"]["t"])
    # Chunks of 250 cycles: at least one intact, not all of them (the reader decompresses
    # as it reads, so the cut chunk's whole samples before the cut come back too).
    assert 250 <= count < CYCLES
    assert all(len(log[t]["t"]) == count for t in ("/joint_commands", "/base_wrench", "/external_wrench", "/kraken/cycle"))
    check_against_formulas(log, count)
    assert log["joint_names"] == NAMES


def test_files_that_are_not_kraken_logs(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an MCAP file at all")
    with pytest.raises(kraken.KrakenError, match="not an MCAP file"):
        kraken.read_mcap(junk)
    magic_then_junk = tmp_path / "magic.mcap"
    magic_then_junk.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    # Its first "record" claims 5.8e17 bytes: refused by the reader's limits before anything
    # is allocated, naming the limit.
    with pytest.raises(kraken.KrakenError, match="record length 578437695752307201 is above the reader's limit"):
        kraken.read_mcap(magic_then_junk)
    with pytest.raises(FileNotFoundError):
        kraken.read_mcap(tmp_path / "missing.mcap")


def test_every_sample_field_is_where_sample_fields_says(sample_log: Path) -> None:
    log = kraken.read_mcap(sample_log)
    count = len(log["/kraken/cycle"]["cycle"])
    names = {f["name"] for f in kraken.SAMPLE_FIELDS}
    assert {"time_ns", "q", "qd", "qdd", "q_cmd", "torque_cmd", "volts", "wrench_raw", "wrench_ext"} <= names
    for f in kraken.SAMPLE_FIELDS:
        assert f["unit"] == "" or f["unit"][0].isalpha(), f
        for topic, key in f["log"]:
            values = np.asarray(log[topic][key])
            assert len(values) == count, (f["name"], topic, key)
            if f["per_joint"]:
                assert values.shape == (count, DOF), (f["name"], topic, key)
    # The formulas of the example, read through the table (the loop timing is one field of
    # the sample and four of the log).
    e = [expected(k) for k in range(count)]
    e = [{**x, "cycle": k} for k, x in enumerate(e)]
    checked = set()
    for f in kraken.SAMPLE_FIELDS:
        for topic, key in f["log"]:
            formula = key if f["name"] == "timing" else f["name"]
            assert np.array_equal(log[topic][key], [x[formula] for x in e]), (f["name"], topic, key)
            checked.add(f["name"])
    assert names - checked == {"dof"}
