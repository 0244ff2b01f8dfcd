"""kraken-ctl killed with SIGKILL at random instants: every file it leaves is read back by
the project's reader (``kraken.read_mcap``) and by the independent Python ``mcap`` reader
(with ``mcap-ros2-support`` decoding the CDR), and both see the same messages: every chunk
but the open one intact, nothing decoded wrong."""

from __future__ import annotations

import json
import os
import random
import signal
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap_ros2.decoder import DecoderFactory

import kraken
from test_mcap_log import find_cargo

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def kraken_ctl() -> Path:
    cargo = find_cargo()
    subprocess.run([cargo, "build", "-q", "--locked", "--workspace", "--tests"], cwd=REPO, check=True)
    meta = subprocess.run(
        [cargo, "metadata", "-q", "--format-version", "1", "--no-deps"], cwd=REPO, check=True, capture_output=True
    )
    return Path(json.loads(meta.stdout)["target_directory"]) / "debug" / "kraken-ctl"


def independent_cycles(path: Path) -> list[int]:
    """The cycle numbers of /kraken/cycle by the mcap package, up to where the file breaks."""
    cycles = []
    with open(path, "rb") as f:
        # Read front to back, as a cut file must be (it has no summary to seek by).
        reader = NonSeekingReader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        try:
            for _schema, channel, _message, decoded in reader.iter_decoded_messages(log_time_order=False):
                if channel.topic == "/kraken/cycle":
                    cycles.append(decoded.cycle)
        # The cut: the open chunk (its length still the placeholder), or the file ends
        # inside a record's header, which the package reports as a short `struct` read.
        except (McapError, struct.error, EOFError):
            pass
    return cycles


def test_sigkill_at_random_instants(kraken_ctl: Path, tmp_path: Path) -> None:
    rng = random.Random(1220)
    config = tmp_path / "kraken.toml"
    instance = f"py-{os.getpid()}-kill"
    config.write_text(
        f'[telemetry]\ninstance = "{instance}"\n[loop]\nrealtime = false\n'
        f'[hal]\nlock_dir = "{tmp_path}"\n[safety]\nmax_stall_periods = 500\nmax_late_cycles = 1000\n'
    )
    recovered = []
    for k in range(10):
        log = tmp_path / f"killed-{k}.mcap"
        args = [str(kraken_ctl), "--config", str(config), "--log", str(log), "--duration", "30"]
        if k % 2 == 0:
            args.append("--as-fast-as-possible")
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 30
        while not log.exists() or log.stat().st_size == 0:
            assert time.monotonic() < deadline, "no log appeared"
            time.sleep(0.01)
        time.sleep(rng.uniform(0.6, 1.5))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        ours = kraken.read_mcap(log)
        cycles = ours["/kraken/cycle"]["cycle"]
        theirs = independent_cycles(log)
        # Both readers see the same intact chunks, and they count up without a hole.
        assert np.array_equal(cycles, theirs), (k, len(cycles), len(theirs))
        assert np.array_equal(cycles, np.arange(len(cycles))), k
        assert len(ours["gaps"]["missing"]) == 0
        for topic in ("/joint_states", "/joint_commands", "/base_wrench", "/external_wrench"):
            assert len(ours[topic]["t"]) == len(cycles), (k, topic)
        assert np.isfinite(ours["/joint_states"]["position"]).all()
        recovered.append(len(cycles))
    # Killed after at least 0.6 s, with chunks closed every 0.5 s: each file has samples.
    assert all(n > 0 for n in recovered), recovered
