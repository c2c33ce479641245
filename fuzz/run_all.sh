#!/usr/bin/env bash
# Runs every fuzz target (or those named) for RUNS executions each, one after
# another on one core, and prints a line per target: executions, seconds,
# findings. Logs go to fuzz/logs/TARGET.log, crashing inputs to fuzz/artifacts/.
#   fuzz/run_all.sh [TARGET...]        RUNS=1000000 by default
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
set -uo pipefail
cd "$(dirname "$0")"
RUNS=${RUNS:-1000000}
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    mapfile -t targets < <(cargo +nightly fuzz list)
fi
mkdir -p logs
# The seed corpus, cut from data/ (existing corpus entries are kept).
(cd .. && cargo run --quiet --locked --bin hairbench -- fuzz-corpus fuzz/corpus) >/dev/null || exit 1
cargo +nightly fuzz build -a || exit 1
status=0
for t in "${targets[@]}"; do
    start=$(date +%s)
    nice cargo +nightly fuzz run -a "$t" -- -runs="$RUNS" -rss_limit_mb=2048 -timeout=10 \
        -print_final_stats=1 >"logs/$t.log" 2>&1
    rc=$?
    # libFuzzer's own count and time (the build cargo fuzz may do first is not in it).
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "logs/$t.log" | grep -o '[0-9]*$')
    seconds=$(grep -o 'Done [0-9]* runs in [0-9]* second' "logs/$t.log" | grep -o 'in [0-9]*' | grep -o '[0-9]*')
    seconds=${seconds:-$(($(date +%s) - start)) (wall)}
    if [ $rc -eq 0 ]; then finding=none; else finding="exit $rc, see logs/$t.log"; status=1; fi
    echo "$t: ${execs:-?} executions, ${seconds} s, findings: $finding"
done
exit $status
