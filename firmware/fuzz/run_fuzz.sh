#!/bin/sh
# Fuzz the gateway's serial input path (fuzz_gateway_serial.cpp) for SECONDS (CI: 30).
#   fuzz/run_fuzz.sh SECONDS [LIBFUZZER_FLAG...]   from firmware/ or anywhere
# Builds with clang++ -fsanitize=fuzzer,address,undefined into build/fuzz/ (gitignored), keeps a
# corpus in build/fuzz/corpus/ and crash inputs in build/fuzz/artifacts/.  Prints one summary line;
# libFuzzer's full output is kept in build/fuzz/fuzz.log and its last lines are shown on failure.
# Exits non-zero when the build fails or the fuzzer finds a crash, a sanitizer report or a broken
# invariant.
set -eu
SECONDS_TOTAL=${1:?usage: run_fuzz.sh SECONDS [LIBFUZZER_FLAG...]}
shift
HERE=$(cd "$(dirname "$0")/.." && pwd)
make -C "$HERE" --no-print-directory fuzz >/dev/null
OUT="$HERE/build/fuzz"
LOG="$OUT/fuzz.log"
mkdir -p "$OUT/corpus" "$OUT/artifacts"
set +e
"$OUT/fuzz_gateway_serial" -max_total_time="$SECONDS_TOTAL" -max_len=1024 -timeout=10 \
    -artifact_prefix="$OUT/artifacts/" -print_final_stats=1 "$@" "$OUT/corpus" >"$LOG" 2>&1
rc=$?
set -e
runs=$(awk '/stat::number_of_executed_units/ {print $2}' "$LOG")
rate=$(awk '/stat::average_exec_per_sec/ {print $2}' "$LOG")
cov=$(grep -Eo 'cov: [0-9]+' "$LOG" | tail -1 || true)
echo "fuzz_gateway_serial: exit $rc, ${runs:-?} runs in ${SECONDS_TOTAL} s (${rate:-?} exec/s), ${cov:-cov: ?}; log $LOG"
if [ "$rc" -ne 0 ]; then
    echo "fuzz_gateway_serial FAILED; last lines of $LOG:" >&2
    tail -n 40 "$LOG" >&2
fi
exit "$rc"
