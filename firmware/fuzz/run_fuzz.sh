#!/bin/sh
# Fuzz the firmware's attacker-facing input paths, SECONDS each (CI: 30):
#   fuzz_gateway_serial   the gateway's serial input path (fuzz_gateway_serial.cpp)
#   fuzz_robot_radio      the robot's radio receive path: auth_open + Robot::on_radio
#   fuzz_auth_structured  validly tagged units (the harness holds the key) past the MAC, with
#                         replays, reordering, losses, cuts, bit flips and forgeries
#   fuzz_gateway_radio    the gateway's radio relay path: ACK payloads from the fuzzer
#   fuzz_robot_v2_auth    the robot's wired v2 path: GROUP bodies through Robot::on_group and the
#                         keyed RobotAuth seam, validly tagged units + replays/flips/forgeries, v1
#   fuzz_gateway_v2_radio the gateway's radio schedule v2 relay path: the UPLINK window's packets
#                         from the fuzzer, relayed verbatim as TELEMETRY_V2 or counted
#   fuzz/run_fuzz.sh SECONDS [LIBFUZZER_FLAG...]   from firmware/ or anywhere
# FUZZ_TARGETS="name ..." runs only those.  Builds with clang++ -fsanitize=fuzzer,address,undefined
# into build/fuzz/ (gitignored), keeps a corpus per target (build/fuzz/corpus/ for the gateway's,
# build/fuzz/corpus_NAME/ for the others) and crash inputs in build/fuzz/artifacts/.  Prints one
# summary line per target; libFuzzer's full output is kept in build/fuzz/fuzz.log (the gateway's)
# and build/fuzz/NAME.log, and its last lines are shown on failure.  Exits non-zero when the build
# fails or any target finds a crash, a sanitizer report or a broken invariant.
set -eu
SECONDS_TOTAL=${1:?usage: run_fuzz.sh SECONDS [LIBFUZZER_FLAG...]}
shift
HERE=$(cd "$(dirname "$0")/.." && pwd)
make -C "$HERE" --no-print-directory fuzz >/dev/null
OUT="$HERE/build/fuzz"
mkdir -p "$OUT/artifacts"
status=0
for target in ${FUZZ_TARGETS:-fuzz_gateway_serial fuzz_robot_radio fuzz_auth_structured fuzz_gateway_radio fuzz_robot_v2_auth fuzz_gateway_v2_radio}; do
    if [ "$target" = fuzz_gateway_serial ]; then
        LOG="$OUT/fuzz.log"
        CORPUS="$OUT/corpus"
    else
        LOG="$OUT/$target.log"
        CORPUS="$OUT/corpus_$target"
    fi
    mkdir -p "$CORPUS"
    set +e
    "$OUT/$target" -max_total_time="$SECONDS_TOTAL" -max_len=1024 -timeout=10 \
        -artifact_prefix="$OUT/artifacts/" -print_final_stats=1 "$@" "$CORPUS" >"$LOG" 2>&1
    rc=$?
    set -e
    runs=$(awk '/stat::number_of_executed_units/ {print $2}' "$LOG")
    rate=$(awk '/stat::average_exec_per_sec/ {print $2}' "$LOG")
    cov=$(grep -Eo 'cov: [0-9]+' "$LOG" | tail -1 || true)
    echo "$target: exit $rc, ${runs:-?} runs in ${SECONDS_TOTAL} s (${rate:-?} exec/s), ${cov:-cov: ?}; log $LOG"
    if [ "$rc" -ne 0 ]; then
        echo "$target FAILED; last lines of $LOG:" >&2
        tail -n 40 "$LOG" >&2
        status=$rc
    fi
done
exit "$status"
