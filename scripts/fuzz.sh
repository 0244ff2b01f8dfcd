#!/usr/bin/env bash
# Runs every fuzz target of fuzz/ (cargo-fuzz, nightly), one after the other, one job each:
#   scripts/fuzz.sh                 # 20 s per target
#   scripts/fuzz.sh 600             # 10 min per target
#   scripts/fuzz.sh runs=1000000    # a million executions per target
#   scripts/fuzz.sh runs=1000000,300  # a million, or 5 min, whichever comes first
#   scripts/fuzz.sh 60 cdr idm      # only these targets
# Installs cargo-fuzz when missing. New inputs go to a scratch corpus under the target
# directory, seeded from the committed fuzz/corpus/<target>/; a crash leaves its input in
# fuzz/artifacts/<target>/ and stops the script. Not part of the tests (scripts/check.sh).
set -euo pipefail
cd "$(dirname "$0")/.."

budget=${1:-20}
shift || true
case $budget in
  runs=*,*) r=${budget#runs=}; limit=(-runs="${r%%,*}" -max_total_time="${r#*,}") ;;
  runs=*) limit=(-runs="${budget#runs=}") ;;
  *) limit=(-max_total_time="$budget") ;;
esac

command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}/fuzz

targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cd fuzz && cargo +nightly fuzz list)
fi

for t in "${targets[@]}"; do
  scratch="$CARGO_TARGET_DIR/corpus/$t"
  mkdir -p "$scratch" "fuzz/corpus/$t"
  printf '\n==> %s (%s)\n' "$t" "$budget"
  start=$(date +%s)
  log="$CARGO_TARGET_DIR/$t.log"
  status=0
  (cd fuzz && cargo +nightly fuzz run -O "$t" "$scratch" "corpus/$t" -- \
    "${limit[@]}" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -print_final_stats=1) >"$log" 2>&1 ||
    status=$?
  grep -E '^(#[0-9]+.*DONE|stat::number_of_executed_units|==[0-9]+==|SUMMARY|Done|Test unit written)' "$log" || true
  if [ "$status" -ne 0 ]; then
    grep -E 'ERROR|panicked|Failing input|artifacts/' "$log" | head -n 20 || true
    echo "fuzz target $t failed (whole log: $log)"
    exit "$status"
  fi
  printf '    %s s wall\n' "$(($(date +%s) - start))"
done
