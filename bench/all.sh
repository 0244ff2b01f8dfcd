#!/usr/bin/env bash
# Every benchmark of the project beside its baseline, in one run on this machine, and one
# table of the ratios ours / baseline:
#
#   bench/all.sh [LOOP_SECONDS]      # default 30 s per wake-up case; takes 20-30 min
#   bench/all.sh --table             # the table again from the last run's outputs
#
#   kernel                  ours                               baseline
#   dynamics                RNEA, base wrench (criterion)      Pinocchio 4.1 (pip `pin`, C++, same URDF)
#                           joint + base regressor             the goal of issue 20
#   cycle                   one controller cycle (criterion)   the 2 ms period; the issue's goals
#   identification          host-cli identify, 10 min 7-joint  NumPy/SciPy pipeline (bench/identify)
#   loop wake-up            kraken-ctl, sleep and hybrid        a bare C loop of each kind (bench/loop)
#   telemetry               publish to one subscriber          publish with none (criterion)
#   tether                  sample to six Zenoh messages        encoding them alone (criterion)
#
# Run it on an otherwise idle machine (2 cores: anything else running shows in every line).
# It installs the Python baselines into the project's venv (target/pyenv). Not a test.
set -euo pipefail
cd "$(dirname "$0")/.."
loop_seconds=${1:-30}
out="${TMPDIR:-/tmp}/kraken_bench_all"
mkdir -p "$out"
venv=target/pyenv
step() { printf '\n==> %s\n' "$*" >&2; }
if [ "$loop_seconds" != "--table" ]; then
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r python/requirements-test.txt \
  -r bench/identify/requirements.txt
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check ./python

step "criterion: dynamics, cycle, identification core, telemetry, bridge"
cargo bench -q --locked -p kraken-dynamics --bench dynamics -- \
  '(rnea|base_wrench|joint_and_base_regressor)/(lab_2dof|kraken_7dof)$' \
  >"$out/dynamics.txt" 2>&1
cargo bench -q --locked -p kraken-control --bench cycle -- \
  'cycle_(position|cartesian_admittance)/(lab_2dof|kraken_7dof)$' >"$out/cycle.txt" 2>&1
cargo bench -q --locked -p kraken-telemetry --bench ipc -- 'telemetry_publish/(no_subscriber|1_full_subscriber)$' \
  >"$out/ipc.txt" 2>&1
cargo bench -q --locked -p kraken-e2e --bench bridge -- 'bridge_per_sample' >"$out/bridge.txt" 2>&1

step "Pinocchio (C++) on the same models"
for m in lab_2dof kraken_7dof; do
  cargo run -q --release --locked -p kraken-dynamics --example export_urdf -- "$m" >"$out/$m.urdf"
done
PYTHON="$venv/bin/python" PIN_BENCH_VARIANTS=lib bench/pinocchio/run.sh "$out/lab_2dof.urdf" \
  "$out/kraken_7dof.urdf" 2>"$out/pinocchio.err" >"$out/pinocchio.txt"

step "identification: host-cli identify against NumPy/SciPy on a 10-minute 7-joint log"
bench/identify/compare_numpy.sh 600 >"$out/identify.txt"

step "loop wake-up: kraken-ctl against a bare C loop, $loop_seconds s per case"
cargo build -q --release --locked -p kraken-ctl
KRAKEN_CTL=target/release/kraken-ctl bench/loop_latency.sh "$loop_seconds" >"$out/loop.txt"
fi

step "table"
"$venv/bin/python" - "$out" <<'PY'
import json, pathlib, platform, re, subprocess, sys

out = pathlib.Path(sys.argv[1])
crit = pathlib.Path("target/criterion")


def ns(group, bench):
    """Median of a criterion benchmark (ns)."""
    path = crit / group / bench / "new" / "estimates.json"
    return json.load(open(path))["median"]["point_estimate"]


def cpu():
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


mem_gb = int(open("/proc/meminfo").readline().split()[1]) / 2**20
rustc = subprocess.run(["rustc", "--version"], capture_output=True, text=True).stdout.strip()
rt = "PREEMPT_RT" if "PREEMPT_RT" in open("/proc/version").read() else "not PREEMPT_RT"
print(f"machine: {cpu()}, {subprocess.getoutput('nproc')} cores, {mem_gb:.0f} GiB, "
      f"{platform.system()} {platform.release()} ({rt}); {rustc}")
rows = []  # (what, ours, baseline name, baseline, unit)

pin = {}
for line in open(out / "pinocchio.txt"):
    m = re.match(r"pinocchio (\w+) dof=(\d+) ns_per_call=([\d.]+) build=(\w+)", line)
    if m:
        pin[(m[1], int(m[2]))] = float(m[3])
for kernel in ("rnea", "base_wrench"):
    for model, dof in (("lab_2dof", 2), ("kraken_7dof", 7)):
        rows.append((f"{kernel}, {model}", ns(f"dynamics/{kernel}", model), "Pinocchio", pin[(kernel, dof)], "ns"))

# One pass for the joint and base regressors of a 7-joint sample (what identification with
# joint torques computes per sample) against the goal of issue 20.
rows.append(("joint + base regressor, kraken_7dof", ns("dynamics/joint_and_base_regressor", "kraken_7dof"),
             "goal (issue 20)", 1500.0, "ns"))

period_ns = 2e6
goals = {"lab_2dof": 600.0, "kraken_7dof": 1500.0}
for model in ("lab_2dof", "kraken_7dof"):
    for mode in ("position", "cartesian_admittance"):
        t = ns(f"cycle_{mode}", model)
        rows.append((f"cycle {mode}, {model}", t, "2 ms period", period_ns, "ns"))
    # The position cycle (estimation, inner loop, supervision) against the goal of
    # issue 20 (which measured it at 2.56 us for 7 joints), and the whole Cartesian law
    # against one Pinocchio RNEA of the same arm.
    rows.append((f"cycle position, {model}", ns("cycle_position", model), "goal (issue 20)", goals[model], "ns"))
    rows.append((f"cycle cartesian_admittance, {model}", ns("cycle_cartesian_admittance", model),
                 "Pinocchio RNEA", pin[("rnea", 2 if model == "lab_2dof" else 7)], "ns"))

pub0 = ns("telemetry_publish", "no_subscriber")
pub1 = ns("telemetry_publish", "1_full_subscriber")
rows.append(("telemetry publish, 1 subscriber", pub1, "no subscriber", pub0, "ns"))
enc = ns("bridge_per_sample", "encode_only")
put = ns("bridge_per_sample", "encode_and_publish")
rows.append(("bridge, sample to Zenoh", put, "encoding alone", enc, "ns"))

for line in open(out / "identify.txt"):
    f = line.split()
    if len(f) == 7 and f[0].isdigit():
        secs, samples, ours_s, numpy_s, ours_mb, numpy_mb = f[:6]
        rows.append((f"identify {int(secs) // 60} min 7-joint log", float(ours_s), "NumPy/SciPy", float(numpy_s), "s"))
        if int(secs) == 600:
            rows.append(("identify 10 min 7-joint log", float(ours_s), "goal (issue 20)", 1.0, "s"))
        rows.append((f"identify {int(secs) // 60} min, peak RSS", float(ours_mb), "NumPy/SciPy", float(numpy_mb), "MB"))

lat = {}
for line in open(out / "loop.txt"):
    m = re.match(r"(reference|kraken-ctl) (.+?)(?: at [A-Za-z_ ]+)?: .*?p50 (\d+) us, p99 (\d+) us, p99\.9 (\d+) us, max ([\d.]+) us", line)
    if m:
        who = "ctl" if m[1] == "kraken-ctl" else "ref"
        lat[(who, m[2])] = tuple(float(x) for x in m.group(3, 4, 5, 6))
refs = sorted((case for who, case in lat if who == "ref"), key=len, reverse=True)
for (who, case), q in sorted(lat.items()):
    # The bare loop of the same case, or of the longest case this one starts with (a
    # kraken-ctl setting the bare loop does not have, such as pinning).
    base = next((r for r in refs if case.startswith(r)), None)
    if who == "ctl" and base is not None:
        r = lat[("ref", base)]
        # Quantiles are 1 us bucket edges: compare them as such (never below 1 us).
        rows.append((f"wake-up p99.9, {case}", q[2], f"C loop, {base}", r[2], "us"))
        rows.append((f"wake-up max, {case}", q[3], f"C loop, {base}", r[3], "us"))

print(f"\n| {'benchmark':<46} | {'ours':>12} | {'baseline':<28} | {'baseline':>12} | {'ours/baseline':>13} |")
print(f"|{'-' * 48}|{'-' * 14}|{'-' * 30}|{'-' * 14}|{'-' * 15}|")
for what, ours, name, base, unit in rows:
    ratio = ours / base if base else float("nan")
    print(f"| {what:<46} | {ours:>9.4g} {unit:<2} | {name:<28} | {base:>9.4g} {unit:<2} | {ratio:>13.3g} |")
print(f"\nraw outputs in {out}")
PY
