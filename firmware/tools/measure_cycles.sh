#!/bin/sh
# Runs the cycle benchmark ELF in simavr (16 MHz ATmega328P) and prints its UART output, one
# "<figure> robots=<n> cycles=<count>" line each.  simavr colours and dots its UART echo; both
# are stripped.  The program ends by sleeping with interrupts off, which makes simavr exit.
set -eu
ELF=${1:?usage: measure_cycles.sh build/cycle_bench.elf}
timeout 120 simavr -m atmega328p -f 16000000 "$ELF" 2>&1 \
    | tr -d '\r' | sed 's/\x1b\[[0-9;]*m//g' \
    | grep -a -o -E '[a-z0-9_]+ robots=[0-9]+ cycles=[0-9]+|done'
