#!/usr/bin/env bash
# Wake-up lateness of the 500 Hz loop, sleep against hybrid wake, beside a bare C loop of
# each kind (bench/loop/reference.c) in the same run, on this machine:
#
#   bench/loop_latency.sh [SECONDS]      # default 30 s per case; KRAKEN_CTL=path to reuse a build
#
# kraken-ctl runs its default scenario on the simulated arm in real time (SCHED_FIFO when
# allowed: run as root or with CAP_SYS_NICE), once with [loop] wake = "sleep" and once per
# spin window with wake = "hybrid"; each prints the summary's lateness line (p50, p99,
# p99.9, max) and, hybrid, the CPU share its spinning took. Not a test: timing on a shared
# machine is a measurement, reported here and in docs/realtime.md.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-30}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cc -O2 -o "$work/reference" bench/loop/reference.c
# KRAKEN_CTL names another build (the dev profile's target/debug/kraken-ctl is optimised too).
ctl=${KRAKEN_CTL:-target/release/kraken-ctl}
[ -n "${KRAKEN_CTL:-}" ] || cargo build --release --locked -p kraken-ctl >/dev/null
printf 'machine: %s, %s cores, kernel %s\n' "$(uname -m)" "$(nproc)" "$(uname -r)"
grep -q PREEMPT_RT /proc/version && echo "kernel: PREEMPT_RT" || echo "kernel: not PREEMPT_RT"
run_ctl() { # label, extra [loop] keys
    printf '[telemetry]\ninstance = "bench-loop-%s"\n[loop]\n%b\n[scenario]\nkind = "hold"\n' "$$" "$2" \
        > "$work/cfg.toml"
    KRAKEN_LOCK_DIR="$work" "$ctl" --config "$work/cfg.toml" --duration "$seconds" --log "$work/$1.mcap" \
        | grep -E 'wake-up lateness|wake: hybrid' | sed "s/^/kraken-ctl $1: /"
    rm -f "$work/$1.mcap"
}
"$work/reference" sleep "$seconds"
run_ctl sleep 'wake = "sleep"'
for spin in 100 250 450; do
    "$work/reference" hybrid "$seconds" "$spin" | sed "s/^reference hybrid/reference hybrid $spin us/"
    run_ctl "hybrid-$spin" "wake = \"hybrid\"\nspin_us = $spin.0"
done
