#!/usr/bin/env python3
"""A plain NumPy/SciPy identification pipeline, the baseline of `host-cli identify`.

    python bench/identify/baseline_numpy.py --model kraken_7dof --cutoff 4 LOG.mcap [--json out.json]

What it does, on the base wrench alone (as `host-cli identify --no-torques`):

1. read /joint_states positions and /base_wrench with the pure-Python `mcap` + `mcap_ros2`
   decoder (any ros2-profile log, such as `synthetic_log`'s), or with `--reader kraken`
   (`kraken.read_mcap`, faster, but only for kraken-ctl logs, which carry all its topics);
   timed, but not part of the compared figure;
2. filter: zero-phase Butterworth (`scipy.signal.butter` order 4 + `filtfilt`) of positions
   and wrench at `--cutoff`, rates and accelerations by the 5-point central differences
   `host-cli` uses; the same number of edge samples is dropped at each end;
3. regressor assembly: the base-wrench regressor (6 x 10n per sample) by the Newton-Euler
   forward recursion vectorised over all samples, the link geometry parsed from the model's
   URDF (`robot.to_urdf()`, joint origin xyz/rpy and axis), plus the six offset columns; all
   rows stacked into one `6N x (10n + 6)` matrix (rows weighted by 1 / each channel's spread,
   columns scaled to unit norm);
4. pivoted QR: `scipy.linalg.qr(A, mode='raw', pivoting=True)` (LAPACK geqp3; the raw mode
   keeps the Householder reflectors instead of forming Q), numerical rank
   `|R_ii| > max(m, n) eps |R_11|`;
5. solve: `Q^T y` by LAPACK ormqr on the reflectors, back substitution on the independent
   columns (the others zero); residual RMS per channel.

The NumPy regressor is checked at startup against `kraken.Robot.base_regressor` of the same
URDF on random states (to 1e-9), and `Y_b @ parameters` against the built-in model's base
wrench, so the baseline computes the right thing.

Needs numpy, scipy (bench/identify/requirements.txt; `compare_numpy.sh` installs it into the
project's venv) and the `kraken` module. Prints the time per stage and the peak RSS
(`ru_maxrss`).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
import scipy.linalg
import scipy.signal

import kraken


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll, pitch, yaw: Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def parse_urdf(text: str) -> list[dict]:
    """The movable joints from base to tip: origin rotation and translation, unit axis."""
    root = ET.fromstring(text)
    joints = [j for j in root.findall("joint") if j.get("type") in ("revolute", "continuous")]
    children = {j.find("parent").get("link"): j for j in joints}
    parents = {j.find("child").get("link") for j in joints}
    base = next(p for p in children if p not in parents)
    chain, link = [], base
    while link in children:
        j = children[link]
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        a = j.find("axis")
        axis = np.array([float(v) for v in (a.get("xyz") if a is not None else "1 0 0").split()])
        chain.append({"name": j.get("name"), "rot": rpy_matrix(*rpy), "xyz": np.array(xyz), "axis": axis / np.linalg.norm(axis)})
        link = j.find("child").get("link")
    return chain


def skew(v: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 3) cross-product matrices."""
    s = np.zeros(v.shape[:-1] + (3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


def inertia_map(w: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 6): I w = L(w) [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]."""
    out = np.zeros(w.shape[:-1] + (3, 6))
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = x, y, z
    out[..., 1, 1], out[..., 1, 3], out[..., 1, 4] = x, y, z
    out[..., 2, 2], out[..., 2, 4], out[..., 2, 5] = x, y, z
    return out


def link_blocks(chain: list[dict], gravity: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray):
    """Yield, per link i, the (N, 3, 10) force and moment blocks of the base-wrench regressor
    (the wrench the base exerts on the arm, base frame, about its origin) for the link's
    parameters [m, mcx, mcy, mcz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (link frame, about its origin).
    Forward recursion in link coordinates; each link's Newton-Euler wrench moved to the base."""
    n_samples = q.shape[0]
    rot = np.broadcast_to(np.eye(3), (n_samples, 3, 3))
    pos = np.zeros((n_samples, 3))
    w = np.zeros((n_samples, 3))
    wd = np.zeros((n_samples, 3))
    acc = np.broadcast_to(-gravity, (n_samples, 3)).copy()  # the base accelerates up at g
    for i, j in enumerate(chain):
        u, r = j["axis"], j["xyz"]
        th = q[:, i]
        s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
        su = skew(u[None, :])[0]
        e = j["rot"] @ (np.eye(3) + s * su + (1.0 - c) * (su @ su))  # parent <- child
        et = np.swapaxes(e, 1, 2)
        # Origin acceleration of the child, still in parent coordinates, then all in child.
        a_par = acc + np.cross(wd, r) + np.cross(w, np.cross(w, r))
        w_in = np.einsum("nij,nj->ni", et, w)
        w = w_in + u * qd[:, i : i + 1]
        wd = np.einsum("nij,nj->ni", et, wd) + u * qdd[:, i : i + 1] + np.cross(w_in, u * qd[:, i : i + 1])
        acc = np.einsum("nij,nj->ni", et, a_par)
        pos = pos + np.einsum("nij,j->ni", rot, r)
        rot = rot @ e
        # Newton-Euler wrench of the link in its frame, linear in its 10 parameters.
        f = np.zeros((n_samples, 3, 10))
        m = np.zeros((n_samples, 3, 10))
        sw = skew(w)
        f[:, :, 0] = acc
        f[:, :, 1:4] = skew(wd) + sw @ sw
        m[:, :, 1:4] = -skew(acc)
        m[:, :, 4:10] = inertia_map(wd) + sw @ inertia_map(w)
        force = rot @ f
        moment = rot @ m + np.cross(pos[:, :, None], force, axisa=1, axisb=1, axisc=1)
        yield i, force, moment


def base_regressor(chain, gravity, q, qd, qdd) -> np.ndarray:
    """(N, 6, 10n) base-wrench regressor, as `kraken.Robot.base_regressor`."""
    n = len(chain)
    y = np.zeros((q.shape[0], 6, 10 * n))
    for i, force, moment in link_blocks(chain, gravity, q, qd, qdd):
        y[:, :3, 10 * i : 10 * i + 10] = force
        y[:, 3:, 10 * i : 10 * i + 10] = moment
    return y


def verify(robot, urdf_robot, chain, gravity, count: int = 300) -> float:
    rng = np.random.default_rng(7)
    n = robot.dof
    q = rng.uniform(-np.pi, np.pi, (count, n))
    qd = rng.uniform(-2.0, 2.0, (count, n))
    qdd = rng.uniform(-10.0, 10.0, (count, n))
    ours = base_regressor(chain, gravity, q, qd, qdd)
    theirs = urdf_robot.base_regressor(q, qd, qdd)
    err = float(np.abs(ours - theirs).max())
    scale = max(1.0, float(np.abs(theirs).max()))
    assert err <= 1e-9 * scale, f"NumPy regressor differs from kraken's by {err}"
    # The URDF re-expresses the link frames: same dynamics as the built-in model.
    w = np.einsum("nck,k->nc", ours, urdf_robot.parameters())
    werr = float(np.abs(w - robot.base_wrench(q, qd, qdd)).max())
    assert werr <= 1e-9 * max(1.0, float(np.abs(w).max())), f"base wrench differs by {werr}"
    return err


def read_log(path: str, reader: str, joint_names: list[str]):
    if reader == "kraken":
        log = kraken.read_mcap(path)
        order = [log["joint_names"].index(nm) for nm in joint_names]
        js, bw = log["/joint_states"], log["/base_wrench"]
        return js["t"], js["position"][:, order], bw["t"], bw["wrench"]
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    tq, q, tw, w = [], [], [], []
    with open(path, "rb") as f:
        for _schema, channel, message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/joint_states", "/base_wrench"]
        ):
            t = message.log_time * 1e-9
            if channel.topic == "/joint_states":
                idx = {nm: k for k, nm in enumerate(msg.name)}
                tq.append(t)
                q.append([msg.position[idx[nm]] for nm in joint_names])
            else:
                tw.append(t)
                fo, to = msg.wrench.force, msg.wrench.torque
                w.append([fo.x, fo.y, fo.z, to.x, to.y, to.z])
    return np.array(tq), np.array(q), np.array(tw), np.array(w)


def margin(cutoff: float, rate: float) -> int:
    """Edge samples host-cli drops at each end (20 time constants of the slowest pole)."""
    zeta = math.sin(math.pi / 8)
    return math.ceil(20.0 / (zeta * 2 * math.pi * cutoff) * rate) + 4


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("log")
    ap.add_argument("--model", default="kraken_7dof")
    ap.add_argument("--cutoff", type=float, required=True, help="low-pass cut-off (Hz), as host-cli --cutoff")
    ap.add_argument("--reader", choices=["mcap", "kraken"], default="mcap")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()

    times: dict[str, float] = {}
    robot = kraken.Robot.builtin(args.model)
    urdf = robot.to_urdf()
    chain = parse_urdf(urdf)
    urdf_robot = kraken.Robot.from_urdf_string(urdf)
    gravity = np.asarray(robot.gravity_vector, dtype=float)
    assert [j["name"] for j in chain] == robot.joint_names
    err = verify(robot, urdf_robot, chain, gravity)
    print(f"NumPy regressor matches kraken.Robot.base_regressor on 300 random states (max |diff| {err:.1e})")

    t0 = time.perf_counter()
    tq, q, tw, w = read_log(args.log, args.reader, robot.joint_names)
    times["read"] = time.perf_counter() - t0
    if len(tq) != len(tw) or np.abs(tq - tw).max() > 1e-6:
        # Different stamps: interpolate the wrench onto the joint states' times.
        w = np.stack([np.interp(tq, tw, w[:, c]) for c in range(6)], axis=1)
    rss_read = peak_rss_mb()

    # --- filter and differentiate
    t0 = time.perf_counter()
    rate = 1.0 / float(np.median(np.diff(tq)))
    b, a = scipy.signal.butter(4, args.cutoff, fs=rate)
    qf = scipy.signal.filtfilt(b, a, q, axis=0)
    wf = scipy.signal.filtfilt(b, a, w, axis=0)
    h = 1.0 / rate
    edge = max(margin(args.cutoff, rate), 2)
    sl = slice(edge, len(tq) - edge)
    qm2, qm1, q0, qp1, qp2 = (qf[edge + k : len(tq) - edge + k] for k in (-2, -1, 0, 1, 2))
    qd = (-qp2 + 8 * qp1 - 8 * qm1 + qm2) / (12 * h)
    qdd = (-qp2 + 16 * qp1 - 30 * q0 + 16 * qm1 - qm2) / (12 * h * h)
    q_use = np.ascontiguousarray(q0)
    y = np.ascontiguousarray(wf[sl].T).reshape(-1)  # channel-major: row c * N + s
    del qf, wf, qm2, qm1, qp1, qp2
    times["filter"] = time.perf_counter() - t0

    # --- regressor assembly: 6N x (10 n + 6), channel-major rows, Fortran order for LAPACK
    t0 = time.perf_counter()
    n_s, n = q_use.shape[0], len(chain)
    p_all = 10 * n + 6
    A = np.zeros((6 * n_s, p_all), order="F")
    for i, force, moment in link_blocks(chain, gravity, q_use, qd, qdd):
        for c in range(3):
            # The sensor reads the load on it: minus the base's wrench on the arm.
            A[c * n_s : (c + 1) * n_s, 10 * i : 10 * i + 10] = -force[:, c, :]
            A[(3 + c) * n_s : (4 + c) * n_s, 10 * i : 10 * i + 10] = -moment[:, c, :]
        del force, moment
    for c in range(6):
        A[c * n_s : (c + 1) * n_s, 10 * n + c] = 1.0
    # Rows weighted by each channel's spread (unit free), columns scaled to unit norm.
    spread = np.array([y[c * n_s : (c + 1) * n_s].std() for c in range(6)])
    for c in range(6):
        A[c * n_s : (c + 1) * n_s] /= spread[c]
        y[c * n_s : (c + 1) * n_s] /= spread[c]
    norms = np.sqrt(np.einsum("ij,ij->j", A, A))
    seen = norms > 1e-12 * norms.max()
    norms[~seen] = 1.0
    A /= norms
    times["assembly"] = time.perf_counter() - t0
    rss_assembly = peak_rss_mb()

    # --- pivoted QR and numerical rank
    t0 = time.perf_counter()
    (qr_raw, tau), r_fac, piv = scipy.linalg.qr(A, mode="raw", pivoting=True, check_finite=False)
    diag = np.abs(np.diag(r_fac))
    gamma = max(A.shape) * np.finfo(float).eps * diag.max()
    rank = int(np.sum(diag > gamma))
    times["qr"] = time.perf_counter() - t0

    # --- solve on the independent columns
    t0 = time.perf_counter()
    ormqr = scipy.linalg.get_lapack_funcs("ormqr", (qr_raw,))
    lwork = ormqr("L", "T", qr_raw, tau, y[:, None], -1)[1][0].real
    qty, _, info = ormqr("L", "T", qr_raw, tau, y[:, None].copy(order="F"), max(int(lwork), 1), overwrite_c=1)
    assert info == 0
    del qr_raw
    z = scipy.linalg.solve_triangular(r_fac[:rank, :rank], qty[:rank, 0])
    x = np.zeros(p_all)
    x[piv[:rank]] = z
    resid = y - A @ x
    rms = [float(np.sqrt(np.mean(resid[c * n_s : (c + 1) * n_s] ** 2)) * spread[c]) for c in range(6)]
    times["solve"] = time.perf_counter() - t0
    theta = x / norms  # in the URDF link frames; dependent columns zero (a basic solution)
    offset = theta[10 * n :]

    compared = times["filter"] + times["assembly"] + times["qr"] + times["solve"]
    names = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]
    print(f"{n_s} samples used of {len(tq)} at {rate:.1f} Hz, cut-off {args.cutoff} Hz; A is {A.shape[0]} x {A.shape[1]} ({A.nbytes / 1e9:.2f} GB)")
    print(f"numerical rank {rank} of {p_all} columns")
    for k in ("read", "filter", "assembly", "qr", "solve"):
        print(f"  {k:<9} {times[k]:9.2f} s")
    print(f"  compared  {compared:9.2f} s (filter + assembly + QR + solve)")
    print(f"peak RSS {peak_rss_mb():.0f} MB (after reading {rss_read:.0f} MB, after assembly {rss_assembly:.0f} MB)")
    print("residual RMS: " + ", ".join(f"{nm} {v:.3e}" for nm, v in zip(names, rms)))
    print("offset (separable ones): " + ", ".join(f"{nm} {v:.4f}" for nm, v in zip(names, offset)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {
                    "samples": n_s,
                    "rank": rank,
                    "times_s": times,
                    "compared_s": compared,
                    "peak_rss_mb": peak_rss_mb(),
                    "residual_rms": dict(zip(names, rms)),
                    "offset": offset.tolist(),
                },
                f,
                indent=1,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
