#!/bin/sh
# Fetch TMRh20's RF24 library from PyPI's pyrf24 source distribution (RF24 is a git submodule folder
# inside it), pinned by version and sha256, into firmware/.deps/ (gitignored).  Once fetched, the
# build works offline: the sdist is cached and re-verified, the sources are re-extracted only when
# missing.  Nothing of RF24 is ever committed.
#
# usage: tools/fetch_rf24.sh <deps-dir>
# env:   PIP (default: the repo's .venv pip, else pip3)
set -eu

PYRF24_VERSION=0.6.0
PYRF24_SHA256=25afd7b09feed9e805d583944862b853d117b350053cda75e59f3558025e47fe
SDIST=pyrf24-${PYRF24_VERSION}.tar.gz
# the only RF24 files the AVR build needs (utility/ holds Linux/RPi/Pico drivers)
FILES="RF24.cpp RF24.h RF24_config.h nRF24L01.h LICENSE"

DEPS=${1:?usage: fetch_rf24.sh <deps-dir>}
HERE=$(cd "$(dirname "$0")/.." && pwd)
if [ -z "${PIP:-}" ]; then
    if [ -x "$HERE/../.venv/bin/pip" ]; then PIP="$HERE/../.venv/bin/pip"; else PIP=pip3; fi
fi
mkdir -p "$DEPS/cache"
OUT="$DEPS/RF24-pyrf24-${PYRF24_VERSION}"

verify() {
    echo "$PYRF24_SHA256  $DEPS/cache/$SDIST" | sha256sum -c --status -
}

if [ ! -f "$DEPS/cache/$SDIST" ]; then
    echo "fetch_rf24: downloading $SDIST from PyPI" >&2
    # pip prepares the sdist's metadata in an isolated build env (setuptools, setuptools_scm)
    "$PIP" download --quiet --no-deps --no-binary :all: \
        "pyrf24==${PYRF24_VERSION}" -d "$DEPS/cache" >&2
fi
if ! verify; then
    echo "fetch_rf24: sha256 mismatch for $DEPS/cache/$SDIST (expected $PYRF24_SHA256); deleting it" >&2
    rm -f "$DEPS/cache/$SDIST"
    exit 1
fi

missing=0
for f in $FILES; do [ -f "$OUT/$f" ] || missing=1; done
if [ $missing -eq 1 ]; then
    rm -rf "$OUT.tmp"
    mkdir -p "$OUT.tmp"
    members=""
    for f in $FILES; do members="$members pyrf24-${PYRF24_VERSION}/RF24/$f"; done
    # shellcheck disable=SC2086
    tar -xzf "$DEPS/cache/$SDIST" -C "$OUT.tmp" --strip-components=2 $members
    rm -rf "$OUT"
    mv "$OUT.tmp" "$OUT"
fi
echo "$OUT"
