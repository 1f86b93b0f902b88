#!/usr/bin/env python3
"""Worst-case stack use of an AVR ELF by static analysis of its call tree.

usage: stack_usage.py FIRMWARE.elf [--su DIR] [--json]

Frames come from the final (LTO) code's disassembly (``avr-objdump -d``): the prologue's
``push`` instructions plus the frame it allocates (``in r28, 0x3d`` then ``sbiw``/``subi``/
``sbci``, or ``rcall .+0``).  Where GCC's ``-fstack-usage`` output (the ``.su`` files the
Makefile keeps for the gateway) names the same function, the larger of the two is used.
Edges: ``call``/``rcall`` (2 bytes of return address each) and jumps into other functions.
Indirect calls (``icall``/``eicall``) may reach any function whose address is stored in
initialised data (vtables) or that is named in INDIRECT_EXTRA; recursion through them is cut
at the first repeat.  The worst path from ``main`` (entered by a ``call``) is reported, plus
the deepest interrupt handler on top of it (AVR interrupts do not nest here: no handler
re-enables them).

Prints one line per target: the worst path, its bytes, and the free RAM it has to fit in.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

RAM_SIZE = 2048
HEADER = re.compile(r"^([0-9a-f]+) <(.+)>:$")
INSN = re.compile(r"^\s+([0-9a-f]+):\s+((?:[0-9a-f]{2} )+)\s*(\S+)\s*(.*)$")
TARGET = re.compile(r"<([^>+]+)(\+0x[0-9a-f]+)?>")
INDIRECT_EXTRA = re.compile(r"tick_idle")


@dataclass
class Function:
    """One function of the disassembly: its own frame and what it calls."""

    name: str
    address: int
    pushes: int = 0
    alloc: int = 0
    calls: set[str] = field(default_factory=set)
    jumps: set[str] = field(default_factory=set)
    indirect: bool = False

    @property
    def frame(self) -> int:
        return self.pushes + self.alloc


def parse_imm(text: str) -> int:
    text = text.strip().split(";")[0].strip()
    return int(text, 0)


def disassemble(elf: Path) -> dict[str, Function]:
    out = subprocess.run(
        ["avr-objdump", "-d", "-C", str(elf)], check=True, capture_output=True, text=True
    ).stdout
    funcs: dict[str, Function] = {}
    cur: Function | None = None
    frame_ptr = False
    pending_subi = 0
    for line in out.splitlines():
        m = HEADER.match(line)
        if m:
            cur = Function(m.group(2), int(m.group(1), 16))
            funcs[cur.name] = cur
            frame_ptr = False
            pending_subi = 0
            continue
        m = INSN.match(line)
        if not m or cur is None:
            continue
        op, args = m.group(3), m.group(4)
        if op == "push":
            cur.pushes += 1
        elif op == "in" and args.startswith("r28, 0x3d"):
            frame_ptr = True
        elif frame_ptr and op == "sbiw" and args.startswith("r28,"):
            cur.alloc = max(cur.alloc, parse_imm(args.split(",")[1]))
            frame_ptr = False
        elif frame_ptr and op == "subi" and args.startswith("r28,"):
            pending_subi = parse_imm(args.split(",")[1])
        elif frame_ptr and op in ("sbci", "sbc") and args.startswith("r29,") and pending_subi:
            hi = 0 if op == "sbc" else parse_imm(args.split(",")[1])
            cur.alloc = max(cur.alloc, pending_subi + 256 * hi)
            frame_ptr = False
            pending_subi = 0
        elif op == "rcall" and args.startswith(".+0"):
            cur.alloc += 2  # "rcall .+0" pushes 2 bytes as frame space
        elif op in ("call", "rcall", "jmp", "rjmp"):
            t = TARGET.search(args)
            # __vectors is the reset/vector table (a call to address 0 is a null pointer call)
            if t and t.group(1) != cur.name and t.group(1) not in ("__vectors", "__bad_interrupt"):
                (cur.calls if op in ("call", "rcall") else cur.jumps).add(t.group(1))
        elif op in ("icall", "eicall", "ijmp", "eijmp"):
            cur.indirect = True
    return funcs


def data_pointers(elf: Path, funcs: dict[str, Function]) -> set[str]:
    """Functions whose word address appears in .data (vtables, function pointer tables)."""
    out = subprocess.run(
        ["avr-objdump", "-s", "-j", ".data", str(elf)], check=True, capture_output=True, text=True
    ).stdout
    raw = bytearray()
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and re.fullmatch(r"[0-9a-f]{4,}", parts[0]):
            for chunk in parts[1:5]:
                if re.fullmatch(r"[0-9a-f]{2,8}", chunk):
                    raw.extend(bytes.fromhex(chunk))
    by_word = {f.address // 2: f.name for f in funcs.values() if f.address != 0}
    found = set()
    for i in range(0, len(raw) - 1):
        w = raw[i] | (raw[i + 1] << 8)
        if w in by_word:
            found.add(by_word[w])
    return found


def su_frames(su_dir: Path | None) -> dict[str, int]:
    frames: dict[str, int] = {}
    if su_dir is None:
        return frames
    for su in su_dir.glob("*.su"):
        for line in su.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) < 2:
                continue
            name = parts[0].rsplit(":", 1)[-1].split(".")[0]
            frames[name] = max(frames.get(name, 0), int(parts[1]))
    return frames


def short_name(demangled: str) -> str:
    base = demangled.replace("(anonymous namespace)::", "").split("(")[0]
    return base.split("::")[-1].split(" ")[-1]


def analyse(elf: Path, su_dir: Path | None) -> dict[str, object]:
    funcs = disassemble(elf)
    su = su_frames(su_dir)
    for f in funcs.values():
        s = su.get(short_name(f.name))
        if s is not None and s > f.frame:
            f.alloc += s - f.frame
    indirect = {n for n in data_pointers(elf, funcs) if n in funcs}
    indirect |= {n for n in funcs if INDIRECT_EXTRA.search(n)}
    indirect = {n for n in indirect if not n.startswith("__vector")}
    memo: dict[str, tuple[int, list[str]]] = {}

    def depth(name: str, path: tuple[str, ...]) -> tuple[int, list[str]]:
        if name in memo:
            return memo[name]
        f = funcs.get(name)
        if f is None or name in path:
            return 0, []
        best, chain = 0, []
        callees = [(c, 2) for c in f.calls] + [(j, 0) for j in f.jumps]
        if f.indirect:
            callees += [(c, 2) for c in indirect]
        for callee, ret in callees:
            d, c = depth(callee, (*path, name))
            if ret + d > best:
                best, chain = ret + d, c
        result = (f.frame + best, [name, *chain])
        if not f.indirect:  # results through indirect calls depend on the path
            memo[name] = result
        return result

    main_depth, main_chain = depth("main", ())
    isr_depth, isr_chain = 0, []
    for name in funcs:
        if name.startswith("__vector_") and name != "__vector_default":
            d, c = depth(name, ())
            if d + 2 > isr_depth:
                isr_depth, isr_chain = d + 2, c
    size = subprocess.run(
        ["avr-size", "-A", str(elf)], check=True, capture_output=True, text=True
    ).stdout
    static = sum(
        int(line.split()[1])
        for line in size.splitlines()
        if line.split() and line.split()[0] in (".data", ".bss", ".noinit")
    )
    total = 2 + main_depth + isr_depth
    return {
        "elf": str(elf),
        "stack_bytes": total,
        "main_bytes": 2 + main_depth,
        "isr_bytes": isr_depth,
        "static_ram": static,
        "free_ram": RAM_SIZE - static,
        "main_path": main_chain,
        "isr_path": isr_chain,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("elf", type=Path)
    ap.add_argument("--su", type=Path, default=None, help="directory of -fstack-usage .su files")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    r = analyse(args.elf, args.su)
    if args.json:
        sys.stdout.write(json.dumps(r) + "\n")
    else:
        path = " > ".join(short_name(n) for n in r["main_path"])  # type: ignore[union-attr]
        isr = " > ".join(short_name(n) for n in r["isr_path"])  # type: ignore[union-attr]
        sys.stdout.write(
            f"{args.elf.stem}: worst-case stack {r['stack_bytes']} B "
            f"(main {r['main_bytes']} + interrupt {r['isr_bytes']}), "
            f"free RAM above static data {r['free_ram']} B\n"
            f"  main path: {path}\n  interrupt: {isr}\n"
        )
    return 0 if int(r["stack_bytes"]) < int(r["free_ram"]) else 1  # type: ignore[arg-type]


if __name__ == "__main__":
    sys.exit(main())
