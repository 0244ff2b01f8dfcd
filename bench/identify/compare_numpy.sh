#!/usr/bin/env bash
# `host-cli identify` against a plain NumPy/SciPy pipeline (baseline_numpy.py) on the same
# synthetic 7-joint logs, in one run: wall time and peak RSS of each, and the ratios.
#
#   bench/identify/compare_numpy.sh [SECONDS ...]      # default: 600 3600 (10 min, 1 h)
#
# Both fit the base wrench alone (`--no-torques`) with the same fixed cut-off, so both do
# the same work: filter, differentiate, regressor, pivoted QR, solve. Our figure is the
# whole command (reading the MCAP file included); the baseline's "compared" figure leaves
# its reading out (it is timed apart), which favours the baseline. Needs ~20 GB of RAM for
# the 1 h baseline (its regressor alone is 6.6 GB). Run it on an idle machine.
set -euo pipefail
cd "$(dirname "$0")/../.."

durations=("$@")
[ ${#durations[@]} -gt 0 ] || durations=(600 3600)
model=kraken_7dof
cutoff=4
out="${TMPDIR:-/tmp}/kraken_identify_vs_numpy"
mkdir -p "$out"

cargo build -q --release --locked -p kraken-host-cli --bin host-cli
cargo build -q --release --locked -p kraken-identify --example synthetic_log
venv=target/pyenv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r python/requirements-test.txt \
  -r bench/identify/requirements.txt
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check ./python

# Wall seconds and peak RSS (MB) of a command, from GNU time.
measure() {
  local name=$1
  shift
  /usr/bin/time -f "%e %M" -o "$out/$name.time" "$@" >"$out/$name.out" 2>"$out/$name.err" || {
    cat "$out/$name.err" >&2
    exit 1
  }
}

printf '%-8s %10s %10s %10s %12s %12s %10s\n' seconds samples "ours s" "numpy s" "ours MB" "numpy MB" "speed-up"
for s in "${durations[@]}"; do
  log="$out/$model-$s.mcap"
  [ -f "$log" ] || target/release/examples/synthetic_log "$model" "$s" "$log" >/dev/null
  measure "ours-$s" target/release/host-cli identify --model "$model" --no-torques --cutoff "$cutoff" \
    --out "$out/result-$s.json" "$log"
  measure "numpy-$s" "$venv/bin/python" bench/identify/baseline_numpy.py --model "$model" --cutoff "$cutoff" \
    --json "$out/numpy-$s.json" "$log"
  read -r ours_s ours_kb <"$out/ours-$s.time"
  read -r _ numpy_kb <"$out/numpy-$s.time"
  "$venv/bin/python" - "$s" "$ours_s" "$ours_kb" "$numpy_kb" "$out/numpy-$s.json" <<'PY'
import json, sys
s, ours_s, ours_kb, numpy_kb, path = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
b = json.load(open(path))
print(f"{s:<8} {b['samples']:>10} {ours_s:>10.2f} {b['compared_s']:>10.2f} {ours_kb / 1024:>12.0f} "
      f"{numpy_kb / 1024:>12.0f} {b['compared_s'] / ours_s:>9.1f}x")
PY
done
echo "logs, outputs and timings in $out"
