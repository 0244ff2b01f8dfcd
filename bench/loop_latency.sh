#!/usr/bin/env bash
# Wake-up lateness of the 500 Hz loop, sleep against hybrid wake, beside a bare C loop of
# each kind (bench/loop/reference.c) in the same run, on this machine:
#
#   bench/loop_latency.sh [SECONDS]      # default 60 s per case; KRAKEN_CTL=path to reuse a build
#
# kraken-ctl runs its default scenario on the simulated arm in real time (SCHED_FIFO when
# allowed: run as root or with CAP_SYS_NICE), with [loop] wake = "sleep" and with "hybrid"
# at several spin windows, /dev/cpu_dma_latency held at 0 or not, and pinned with its log
# writer and relay kept off the loop's CPU; each prints the summary's lateness line (p50,
# p99, p99.9, max) and, hybrid, the CPU share its spinning took. Not a test: timing on a
# shared machine is a measurement, reported here and in docs/realtime.md. Run it on an
# otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cc -O2 -o "$work/reference" bench/loop/reference.c
# KRAKEN_CTL names another build (the dev profile's target/debug/kraken-ctl is optimised too).
ctl=${KRAKEN_CTL:-target/release/kraken-ctl}
[ -n "${KRAKEN_CTL:-}" ] || cargo build --release --locked -p kraken-ctl >/dev/null
printf 'machine: %s, %s cores, kernel %s\n' "$(uname -m)" "$(nproc)" "$(uname -r)"
grep -q PREEMPT_RT /proc/version && echo "kernel: PREEMPT_RT" || echo "kernel: not PREEMPT_RT"
echo "cpuidle driver: $(cat /sys/devices/system/cpu/cpuidle/current_driver 2>/dev/null || echo unknown)"
ref() { # label, DMA_LATENCY, mode args...
    local label=$1 dma=$2
    shift 2
    DMA_LATENCY=$dma "$work/reference" "$@" | sed -E "s/^reference [^:]* at /reference $label at /"
}
ctl() { # label, extra [loop] keys
    printf '[telemetry]\ninstance = "bench-loop-%s"\n[loop]\n%b\n[scenario]\nkind = "hold"\n' "$$" "$2" \
        > "$work/cfg.toml"
    KRAKEN_LOCK_DIR="$work" "$ctl" --config "$work/cfg.toml" --duration "$seconds" --log "$work/$1.mcap" \
        | grep -E 'wake-up lateness|wake: hybrid' | sed "s/^/kraken-ctl $1: /"
    rm -f "$work/$1.mcap"
}
ref sleep 0 sleep "$seconds"
ctl sleep 'wake = "sleep"\ncpu_dma_latency = false'
ref "sleep, cpu_dma_latency 0" 1 sleep "$seconds"
ctl "sleep, cpu_dma_latency 0" 'wake = "sleep"'
for spin in 100 250 450; do
    ref "hybrid $spin us" 0 hybrid "$seconds" "$spin"
    ctl "hybrid $spin us" "wake = \"hybrid\"\nspin_us = $spin.0\ncpu_dma_latency = false"
done
ctl "hybrid 100 us, cpu_dma_latency 0" 'wake = "hybrid"\nspin_us = 100.0'
if [ "$(nproc)" -ge 2 ]; then
    last=$(($(nproc) - 1))
    ctl "hybrid 100 us, loop on CPU $last, helpers off it" "wake = \"hybrid\"\nspin_us = 100.0\ncpu = $last"
fi
