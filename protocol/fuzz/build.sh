#!/usr/bin/env bash
# Build the two libFuzzer targets of protocol/fuzz/fuzz_frame_decoder.cpp into OUTDIR
# (default protocol/fuzz/build):  fuzz_frame_decoder_raw and fuzz_frame_decoder_structured.
# clang++ with ASan + UBSan, any sanitizer report aborts; warnings are errors.
# Usage: build.sh [OUTDIR [HEADER_DIR]]   HEADER_DIR (default protocol/cpp) holds the
# daftc_protocol.h to fuzz; the tests point it at a deliberately broken copy.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
OUT="${1:-$HERE/build}"
HEADER_DIR="${2:-$ROOT/protocol/cpp}"
CXX="${CXX_FUZZ:-clang++}"
mkdir -p "$OUT"
FLAGS=(-std=c++11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
       -Wall -Wextra -Werror -I"$HEADER_DIR")
"$CXX" "${FLAGS[@]}" "$HERE/fuzz_frame_decoder.cpp" -o "$OUT/fuzz_frame_decoder_raw"
"$CXX" "${FLAGS[@]}" -DDAFTC_FUZZ_STRUCTURED "$HERE/fuzz_frame_decoder.cpp" -o "$OUT/fuzz_frame_decoder_structured"
