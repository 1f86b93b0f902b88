#!/usr/bin/env bash
# Fuzz the C++ serial stream decoder for SECONDS in total: builds both libFuzzer targets into
# protocol/fuzz/build/ (gitignored), writes the seed corpora from the golden vectors, and runs
# each target for SECONDS/2 (-max_total_time).  Exits non-zero if a build fails or a target
# finds a crash (an invariant trap, an ASan/UBSan report, a timeout or an out-of-memory).
# Usage: protocol/fuzz/run.sh SECONDS        (CI: protocol/fuzz/run.sh 60)
# Crash inputs land in protocol/fuzz/build/artifacts-<mode>/; replay one with
#   protocol/fuzz/build/fuzz_frame_decoder_<mode> <file>
set -euo pipefail
if [ $# -ne 1 ] || ! [[ "$1" =~ ^[0-9]+$ ]] || [ "$1" -lt 2 ]; then
    echo "usage: $0 SECONDS   (total fuzzing time, at least 2)" >&2
    exit 2
fi
TOTAL="$1"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
BUILD="$HERE/build"
if [ -z "${PYTHON:-}" ]; then
    if [ -x "$ROOT/.venv/bin/python" ]; then PYTHON="$ROOT/.venv/bin/python"; else PYTHON=python3; fi
fi

"$HERE/build.sh" "$BUILD"
rm -rf "$BUILD/seeds"
(cd "$ROOT" && "$PYTHON" -m protocol.fuzz.make_corpus "$BUILD/seeds")

EACH=$((TOTAL / 2))
status=0
for mode in raw structured; do
    corpus="$BUILD/corpus-$mode"
    artifacts="$BUILD/artifacts-$mode"
    mkdir -p "$corpus" "$artifacts"
    log="$BUILD/$mode.log"
    set +e
    "$BUILD/fuzz_frame_decoder_$mode" -max_total_time="$EACH" -timeout=10 -max_len=1024 -print_final_stats=1 \
        -artifact_prefix="$artifacts/" "$corpus" "$BUILD/seeds/$mode" >"$log" 2>&1
    rc=$?
    set -e
    runs=$(awk '/stat::number_of_executed_units/ {print $2}' "$log")
    rate=$(awk '/stat::average_exec_per_sec/ {print $2}' "$log")
    cov=$(grep -Eo 'cov: [0-9]+' "$log" | tail -1 || true)
    echo "fuzz_frame_decoder_$mode: exit $rc, ${runs:-?} runs in ${EACH} s (${rate:-?} exec/s), ${cov:-cov: ?}"
    if [ "$rc" -ne 0 ]; then
        echo "fuzz_frame_decoder_$mode FAILED; last lines of $log:" >&2
        tail -n 40 "$log" >&2
        status=1
    fi
done
exit "$status"
