"""Batch RNEA of kraken against a Python loop over Pinocchio's ``pin.rnea`` (not a test).

    target/pyenv/bin/python python/bench/rnea_batch_vs_pinocchio.py [--states 100000]

The same random states of the built-in kraken_7dof (exported with ``Robot.to_urdf`` and
read by Pinocchio's URDF parser): one call of ``Robot.rnea`` on the (N, 7) stack (Rust,
GIL released, the batch split over the machine's cores) against ``pin.rnea`` called once
per state from Python (a C++ call, plus Python's per-call overhead). The batch is timed on
every core the process may use, then pinned to one core (``sched_setaffinity``; the Rust
side splits a batch over the cores it is allowed). Prints the best of ``--repeat`` runs of
each, per state, the ratios, and the largest difference of the results. Run it on an
otherwise idle machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
import pinocchio as pin

import kraken


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    robot = kraken.Robot.builtin("kraken_7dof")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "kraken_7dof.urdf")
        with open(path, "w") as f:
            f.write(robot.to_urdf("kraken_7dof"))
        model = pin.buildModelFromUrdf(path)
    model.gravity.linear = robot.gravity_vector
    data = model.createData()

    rng = np.random.default_rng(1)
    n = robot.dof
    q = rng.uniform(-np.pi, np.pi, (args.states, n))
    qd = rng.uniform(-2.0, 2.0, (args.states, n))
    qdd = rng.uniform(-5.0, 5.0, (args.states, n))

    def ours() -> np.ndarray:
        return robot.rnea(q, qd, qdd)

    def theirs() -> np.ndarray:
        out = np.empty((args.states, n))
        rnea = pin.rnea
        for i in range(args.states):
            out[i] = rnea(model, data, q[i], qd[i], qdd[i])
        return out

    def best(f) -> tuple[float, np.ndarray]:
        times, result = [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            result = f()
            times.append(time.perf_counter() - t0)
        return min(times), result

    cores = sorted(os.sched_getaffinity(0))
    t_ours, r_ours = best(ours)
    os.sched_setaffinity(0, {cores[0]})
    t_one, r_one = best(ours)
    t_pin, r_pin = best(theirs)
    os.sched_setaffinity(0, set(cores))
    assert np.array_equal(r_one, r_ours)
    diff = np.abs(r_ours - r_pin).max()
    per = 1e9 / args.states
    print(f"kraken_7dof rnea, {args.states} states, best of {args.repeat}, {len(cores)} cores allowed")
    print(f"kraken Robot.rnea, one stacked call, {len(cores)} cores: {t_ours * per:8.1f} ns/state ({t_ours:.4f} s)")
    print(f"kraken Robot.rnea, one stacked call, 1 core:  {t_one * per:8.1f} ns/state ({t_one:.4f} s)")
    print(f"Python loop over pin.rnea (1 core):         {t_pin * per:8.1f} ns/state ({t_pin:.4f} s)")
    print(f"ratio pinocchio loop / kraken batch: {t_pin / t_ours:.1f} ({len(cores)} cores), {t_pin / t_one:.1f} (1 core)")
    print(f"largest difference kraken - pinocchio: {diff:.2e} N·m")


if __name__ == "__main__":
    main()
