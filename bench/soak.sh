#!/usr/bin/env bash
# Soak: kraken-ctl on the simulated arm, first as fast as possible, then in real time, with a
# recorder (host-cli record) and a monitor (host-cli monitor) attached and operator
# commands arriving at random instants. Not a test (scripts/check.sh does not run it).
#
#   bench/soak.sh                  # 1 h of simulated time as fast as possible, 10 min real time
#   SOAK_FAST_S=300 SOAK_REAL_S=60 bench/soak.sh   # shorter
#
# Per phase it reports: kraken-ctl's RSS sampled every SOAK_RSS_PERIOD_S (default 5 s) and
# its least-squares slope (kB per hour; flat is the goal), the summary (faults, overruns,
# lateness percentiles, telemetry lost, log drops), the recorder's log (samples, holes),
# and the commands sent and accepted. Files go to SOAK_DIR (default target/soak).
set -euo pipefail
cd "$(dirname "$0")/.."

fast_s=${SOAK_FAST_S:-3600}
real_s=${SOAK_REAL_S:-600}
rss_period=${SOAK_RSS_PERIOD_S:-5}
out=${SOAK_DIR:-target/soak}
mkdir -p "$out"
rm -f "$out"/*.mcap
cargo build --release --locked -q -p kraken-ctl -p kraken-host-cli
bin=$(cargo metadata -q --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release

phase() {
  local name=$1 duration=$2 fast=$3
  local instance="soak-$$-$name"
  local cfg="$out/$name.toml"
  # Faults are what the soak looks for, so the supervisor keeps its defaults; the hold
  # scenario starts the admittance and leaves the arm to the operator's commands.
  printf '[telemetry]\ninstance = "%s"\n[scenario]\nkind = "hold"\n[hal]\nlock_dir = "%s"\n' \
    "$instance" "$out" >"$cfg"
  local args=(--config "$cfg" --log "$out/$name.mcap" --duration "$duration")
  [ "$fast" = 1 ] && args+=(--as-fast-as-possible)
  printf '\n==> %s: %s s of simulated time%s\n' "$name" "$duration" "$([ "$fast" = 1 ] && echo ', as fast as possible')"
  "$bin/kraken-ctl" "${args[@]}" >"$out/$name.summary" 2>"$out/$name.stderr" &
  local ctl=$!
  sleep 1
  "$bin/host-cli" record --instance "$instance" --timeout 30 "$out/$name-recorded.mcap" \
    >"$out/$name-record.out" 2>&1 &
  local rec=$!
  "$bin/host-cli" monitor --instance "$instance" --timeout 30 >/dev/null 2>&1 &
  local mon=$!
  # The operator: a command every 0.2 to 2 s, at random.
  (
    sent=0 accepted=0
    while kill -0 "$ctl" 2>/dev/null; do
      case $((RANDOM % 6)) in
        0) c=(set stiffness "$((RANDOM % 9 + 1))") ;;
        1) c=(set mass "0.$((RANDOM % 8 + 2))") ;;
        2) c=(set damping "0.$((RANDOM % 5 + 5))") ;;
        3) m=(position joint-admittance admittance impedance); c=(set mode "${m[$((RANDOM % 4))]}") ;;
        4) c=(stop) ;;
        5) c=(start admittance) ;;
      esac
      sent=$((sent + 1))
      if "$bin/host-cli" --instance "$instance" --timeout 2 "${c[@]}" >/dev/null 2>&1; then
        accepted=$((accepted + 1))
      fi
      sleep "$(awk -v r=$RANDOM 'BEGIN { printf "%.2f", 0.2 + 1.8 * r / 32767 }')"
    done
    echo "$sent $accepted" >"$out/$name.commands"
  ) &
  local op=$!
  # RSS of the controller, every few seconds.
  : >"$out/$name.rss"
  local t0=$SECONDS
  while kill -0 "$ctl" 2>/dev/null; do
    rss=$(awk '/^VmRSS/ { print $2 }' "/proc/$ctl/status" 2>/dev/null || true)
    [ -n "$rss" ] && echo "$((SECONDS - t0)) $rss" >>"$out/$name.rss"
    sleep "$rss_period"
  done
  local status=0
  wait "$ctl" || status=$?
  wait "$op" || true
  kill "$mon" 2>/dev/null || true
  wait "$rec" || true
  wait "$mon" 2>/dev/null || true
  cat "$out/$name.summary"
  echo "kraken-ctl exit status: $status"
  read -r sent accepted <"$out/$name.commands" || true
  echo "operator commands: $sent sent, $accepted accepted (the rest refused for the phase or mode)"
  python3 - "$out/$name.rss" <<'EOF'
import sys
rows = [tuple(map(float, l.split())) for l in open(sys.argv[1]) if l.strip()]
if len(rows) < 3:
    print("RSS: too few samples")
else:
    t = [r[0] for r in rows]; m = [r[1] for r in rows]
    tm, mm = sum(t) / len(t), sum(m) / len(m)
    slope = sum((a - tm) * (b - mm) for a, b in zip(t, m)) / sum((a - tm) ** 2 for a in t)
    print(f"RSS: {len(rows)} samples, first {m[0]:.0f} kB, last {m[-1]:.0f} kB, max {max(m):.0f} kB, "
          f"slope {slope * 3600:.1f} kB/h (least squares)")
EOF
  if [ -f "$out/$name-recorded.mcap" ]; then
    echo "recorder: $(tail -n 3 "$out/$name-record.out" | tr '\n' ' ')"
  fi
}

phase fast "$fast_s" 1
phase realtime "$real_s" 0
