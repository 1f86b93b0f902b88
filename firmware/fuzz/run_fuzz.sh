#!/bin/sh
# Fuzz the gateway's serial input path (fuzz_gateway_serial.cpp) for SECONDS (CI: 30).
#   fuzz/run_fuzz.sh SECONDS            from firmware/ or anywhere
# Builds with clang++ -fsanitize=fuzzer,address,undefined into build/fuzz/ (gitignored), keeps a
# corpus in build/fuzz/corpus/ and crash inputs in build/fuzz/artifacts/.  Exits non-zero when
# the build fails or the fuzzer finds a crash, a sanitizer report or a broken invariant.
set -eu
SECONDS_TOTAL=${1:?usage: run_fuzz.sh SECONDS}
HERE=$(cd "$(dirname "$0")/.." && pwd)
make -C "$HERE" --no-print-directory fuzz >/dev/null
OUT="$HERE/build/fuzz"
mkdir -p "$OUT/corpus" "$OUT/artifacts"
exec "$OUT/fuzz_gateway_serial" -max_total_time="$SECONDS_TOTAL" -max_len=1024 -timeout=10 \
    -artifact_prefix="$OUT/artifacts/" -print_final_stats=1 "$OUT/corpus"
