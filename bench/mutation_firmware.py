"""Mutation testing of the firmware's C++ logic (firmware/src/logic) against its host unit tests.

No packaged C++ mutation tool fits this build (docs/testing.md, "C++ mutation", says which were
tried and why), so this is a small driver of its own:

* the sources are COPIED to a temporary directory (firmware/src, firmware/tests, protocol/cpp):
  the work tree is never touched;
* a tokenizer that skips comments, string and character literals and preprocessor lines finds
  the mutation points of each target file, and each operator yields one mutant per point:

  ======  ====================================================================
  ROR     relational: ``<`` -> ``<=`` / ``>=``, ``<=`` -> ``<`` / ``>``, ``>`` -> ``>=`` /
          ``<=``, ``>=`` -> ``>`` / ``<``, ``==`` <-> ``!=``
  AOR     arithmetic: binary ``+`` <-> ``-``, ``+=`` <-> ``-=``, ``++`` <-> ``--``
  LCR     logical: ``&&`` <-> ``||``; bitwise binary ``&`` <-> ``|``; ``<<`` <-> ``>>``
  UOD     a logical ``!`` deleted
  CRP     integer constant off by one: N -> N + 1 and N -> N - 1 (0 -> 1)
  BLR     ``true`` <-> ``false``
  SDL     a whole expression statement (assignment, call, increment) replaced by ``;``
  ======  ====================================================================

* every mutant is first compiled WITHOUT sanitizers; for a mutated .cpp its object file is
  compared with the original's: identical code means the mutant cannot change behaviour
  (trivial compiler equivalence), so it is counted ``equivalent`` and not run (never for a
  header: its inline code also lands in units outside the host build); a compile error is counted
  ``invalid``; neither enters the score;
* otherwise only the translation units that include the mutated file are rebuilt and linked
  with the original objects of the other units, and the whole host test binary is run (it
  takes ~0.1 s): first the plain build just compiled (``-std=c++11 -O1 -g0``); if every test
  passes, the mutant is rebuilt the way ``make host-tests`` builds the tests (AddressSanitizer +
  UndefinedBehaviorSanitizer) and run again.  A failing test, a sanitizer report, a crash or a
  timeout in either stage kills it.  (``-g0`` and no ``-Werror``: a new warning is not a new
  behaviour.)  The two stages give the same verdicts as running every mutant with the
  sanitizers, at about half the build time: most mutants die in the first.

score = killed / (mutants - invalid - equivalent), per module::

    python bench/mutation_firmware.py            # full run, a table
    python bench/mutation_firmware.py --quick    # a seeded sample, ~10 min on a loaded 2-core VM
    python bench/mutation_firmware.py --json     # the same figures as one JSON object

Compilers and the test binary run under ``nice -n 10``.  The fixed reference workload
(bench/reference.py) is timed in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import filecmp
import json
import os
import random
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `bench` and `protocol` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.errors import DaftcError

ROOT = Path(__file__).resolve().parents[1]

# module name -> the files mutated for it (paths relative to the repository)
MODULES: dict[str, tuple[str, ...]] = {
    "firmware/safety": (
        "firmware/src/logic/safety.cpp",
        "firmware/src/logic/safety.h",
        "firmware/src/logic/seq.h",
    ),
    "firmware/robot": ("firmware/src/logic/robot.cpp", "firmware/src/logic/robot_io.h"),
    "firmware/gateway": ("firmware/src/logic/gateway.cpp",),
    "firmware/radio_timing": ("firmware/src/logic/radio_timing.cpp",),
}
# the translation units of the host test binary (firmware/Makefile, host-tests)
_TEST_UNITS = "firmware/tests"
#: used when firmware/Makefile cannot be read: the units of its HOST_LOGIC
_LOGIC_UNITS_FALLBACK = (
    "firmware/src/logic/gateway.cpp",
    "firmware/src/logic/radio_timing.cpp",
    "firmware/src/logic/robot.cpp",
    "firmware/src/logic/safety.cpp",
)


def logic_units(root: Path) -> tuple[str, ...]:
    """The logic translation units of the host test binary: firmware/Makefile's ``HOST_LOGIC``
    (its ``$(VAR)`` references expanded), so a unit added there (radio_v2, the auth code) is
    linked here too; the fallback list when the Makefile has no HOST_LOGIC."""
    try:
        text = (root / "firmware" / "Makefile").read_text()
    except OSError:
        return _LOGIC_UNITS_FALLBACK
    text = text.replace("\\\n", " ")
    defs = {m.group(1): m.group(2).split() for m in re.finditer(r"^(\w+)\s*:?=\s*(.*)$", text, re.M)}

    def expand(words: list[str], depth: int = 0) -> list[str]:
        out: list[str] = []
        for w in words:
            ref = re.fullmatch(r"\$\((\w+)\)", w)
            if ref and depth < 5:
                out += expand(defs.get(ref.group(1), []), depth + 1)
            else:
                out.append(w)
        return out

    units = [w for w in expand(defs.get("HOST_LOGIC", [])) if w.endswith(".cpp")]
    return tuple(f"firmware/{u}" for u in units) or _LOGIC_UNITS_FALLBACK
_COMMON_FLAGS = (
    "-std=c++11", "-O1", "-g0", "-Wall", "-Wextra",
    "-I../protocol/cpp", "-Isrc/logic", "-Itests",
)
_SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all")
#: --quick's sample per module: ~34 mutants at ~1.5 CPU-s each plus the workspace build, so that
#: bench/mutation.py --quick (Python modules, then these) fits its 10 minutes on 2 cores
QUICK_PER_MODULE = {"firmware/safety": 8, "firmware/robot": 8, "firmware/gateway": 12,
                    "firmware/radio_timing": 6}
TEST_TIMEOUT_S = 30.0
COMPILE_TIMEOUT_S = 300.0


class MutationError(DaftcError):
    """The mutation run cannot start: no compiler, or the unmutated tests do not pass."""


# ---- the mutants ---------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Mutant:
    """One textual change: ``source[start:end]`` replaced by ``new`` in ``path``."""

    module: str
    path: str  # relative to the repository
    line: int  # 1-based line of ``start``
    start: int
    end: int
    new: str
    operator: str

    def apply(self, source: str) -> str:
        return source[: self.start] + self.new + source[self.end :]

    def diff(self, source: str) -> str:
        """``-old line`` / ``+new line`` (the lines the change spans)."""
        line_start = source.rfind("\n", 0, self.start) + 1
        line_end = source.find("\n", self.end)
        line_end = len(source) if line_end < 0 else line_end
        old = source[line_start:line_end]
        new = source[line_start : self.start] + self.new + source[self.end : line_end]
        old_lines = "\n".join(f"-{s}" for s in old.splitlines())
        new_lines = "\n".join(f"+{s}" for s in new.splitlines())
        return f"{old_lines}\n{new_lines}"


@dataclasses.dataclass(frozen=True)
class Token:
    kind: str  # "id", "num", "op"
    text: str
    start: int
    end: int


_TOKEN_RE = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<comment>//[^\n]*|/\*.*?\*/)
  | (?P<pre>^[ \t]*\#(?:[^\n]*\\\n)*[^\n]*)
  | (?P<str>"(?:\\.|[^"\\])*"|'(?:\\.|[^'\\])*')
  | (?P<num>0[xX][0-9a-fA-F]+[uUlL]*|\d+\.\d*(?:[eE][-+]?\d+)?[fF]?|\d+[uUlL]*)
  | (?P<id>[A-Za-z_]\w*)
  | (?P<op><<=|>>=|->|\+\+|--|&&|\|\||<<|>>|<=|>=|==|!=|\+=|-=|\*=|/=|&=|\|=|\^=|::
          |[-+*/%<>=!&|^~?:;,.(){}\[\]])
    """,
    re.VERBOSE | re.DOTALL | re.MULTILINE,
)

_CASTS = {"static_cast", "reinterpret_cast", "const_cast", "dynamic_cast", "template",
          "numeric_limits"}
_NOT_STATEMENT_START = {
    "return", "break", "continue", "case", "default", "goto", "const", "static", "constexpr",
    "using", "typedef", "unsigned", "signed", "struct", "class", "enum", "namespace", "if", "for",
    "while", "do", "switch", "else", "inline", "void", "bool", "int", "char", "long", "short",
    "auto", "volatile", "public", "private", "protected", "template", "sizeof",
}
_VALUE_END = {"id", "num"}


def tokenize(source: str) -> list[Token]:
    """The C++ tokens of ``source`` except whitespace, comments, literals' insides, directives."""
    tokens: list[Token] = []
    pos = 0
    while pos < len(source):
        m = _TOKEN_RE.match(source, pos)
        if m is None:  # a character the grammar does not know: skip it
            pos += 1
            continue
        kind = m.lastgroup or ""
        if kind in ("id", "num", "op"):
            tokens.append(Token(kind, m.group(), m.start(), m.end()))
        elif kind == "str":
            tokens.append(Token("str", m.group(), m.start(), m.end()))
        pos = m.end()
    return tokens


def _template_brackets(tokens: Sequence[Token]) -> set[int]:
    """Indexes of ``<`` / ``>`` tokens that are template brackets (``static_cast<T>`` ...)."""
    marked: set[int] = set()
    for i, tok in enumerate(tokens):
        if tok.text == "<" and i > 0 and tokens[i - 1].text in _CASTS:
            depth = 0
            for j in range(i, min(len(tokens), i + 40)):
                t = tokens[j].text
                if t == "<":
                    depth += 1
                elif t == ">":
                    depth -= 1
                elif t == ">>":
                    depth -= 2
                if depth <= 0:
                    marked.add(i)
                    marked.add(j)
                    break
    return marked


def _is_binary(tokens: Sequence[Token], i: int) -> bool:
    prev = tokens[i - 1] if i > 0 else None
    return prev is not None and (prev.kind in _VALUE_END or prev.text in (")", "]"))


def _int_literal(text: str) -> tuple[int, str, bool] | None:
    m = re.fullmatch(r"(0[xX][0-9a-fA-F]+|\d+)([uUlL]*)", text)
    if m is None:
        return None
    digits = m.group(1)
    is_hex = digits[:2].lower() == "0x"
    return int(digits, 16 if is_hex else 10), m.group(2), is_hex


def _statement_ends(tokens: Sequence[Token]) -> dict[int, int]:
    """Expression statements: index of the first token -> index of its ``;``."""
    out: dict[int, int] = {}
    cond_close: set[int] = set()  # ')' closing the condition of if/while/for
    stack: list[tuple[int, bool]] = []
    for i, tok in enumerate(tokens):
        if tok.text == "(":
            stack.append((i, i > 0 and tokens[i - 1].text in ("if", "while", "for")))
        elif tok.text == ")" and stack:
            _, is_cond = stack.pop()
            if is_cond:
                cond_close.add(i)
    for i, tok in enumerate(tokens):
        if i == 0:
            continue
        prev = tokens[i - 1]
        at_start = prev.text in (";", "{", "}", "else") or i - 1 in cond_close
        if not at_start or tok.kind not in ("id", "op") or tok.text in _NOT_STATEMENT_START:
            continue
        if tok.kind == "op" and tok.text not in ("++", "--", "*", "("):
            continue
        if tok.kind == "id" and i + 1 < len(tokens) and tokens[i + 1].kind == "id":
            continue  # a declaration: `Type name ...`
        if tok.kind == "id" and i + 1 < len(tokens) and tokens[i + 1].text in ("<", "&", "*"):
            continue  # `Type<...> x`, `Type& x`, `Type* x` (a qualified call `ns::f()` is kept)
        depth = 0
        for j in range(i, len(tokens)):
            t = tokens[j].text
            if t in ("(", "[", "{"):
                depth += 1
                if t == "{":
                    break  # a brace inside: a lambda or a block, not a simple statement
            elif t in (")", "]", "}"):
                depth -= 1
                if depth < 0:
                    break
            elif t == ";" and depth == 0:
                out[i] = j
                break
    return out


def mutants_of(module: str, path: str, source: str) -> list[Mutant]:
    """Every mutant of one file, in source order."""
    tokens = tokenize(source)
    templates = _template_brackets(tokens)

    def line_of(pos: int) -> int:
        return source.count("\n", 0, pos) + 1

    out: list[Mutant] = []

    def add(tok: Token, new: str, op: str, start: int | None = None, end: int | None = None) -> None:
        s = tok.start if start is None else start
        e = tok.end if end is None else end
        out.append(Mutant(module, path, line_of(s), s, e, new, op))

    ror = {"<": ("<=", ">="), "<=": ("<", ">"), ">": (">=", "<="), ">=": (">", "<"),
           "==": ("!=",), "!=": ("==",)}
    swaps = {"+=": "-=", "-=": "+=", "++": "--", "--": "++", "&&": "||", "||": "&&",
             "<<": ">>", ">>": "<<", "true": "false", "false": "true"}
    for i, tok in enumerate(tokens):
        t = tok.text
        if tok.kind == "str":
            continue
        if t in ror and i not in templates:
            for new in ror[t]:
                add(tok, new, "ROR")
        elif t in swaps and i not in templates:
            op = {"+=": "AOR", "-=": "AOR", "++": "AOR", "--": "AOR", "true": "BLR",
                  "false": "BLR"}.get(t, "LCR")
            add(tok, swaps[t], op)
        elif t in ("+", "-") and _is_binary(tokens, i):
            add(tok, "-" if t == "+" else "+", "AOR")
        elif t in ("&", "|") and _is_binary(tokens, i):
            add(tok, "|" if t == "&" else "&", "LCR")
        elif t == "!":
            add(tok, "", "UOD")
        elif tok.kind == "num":
            lit = _int_literal(t)
            if lit is None:
                continue
            value, suffix, is_hex = lit
            for v in (value + 1, value - 1):
                if v < 0:
                    continue
                text = (f"0x{v:X}" if is_hex else str(v)) + suffix
                add(tok, text, "CRP")
    for first, semi in _statement_ends(tokens).items():
        add(tokens[first], ";", "SDL", tokens[first].start, tokens[semi].end)
    out.sort(key=lambda m: (m.start, m.end, m.new))
    return out


def all_mutants(root: Path = ROOT, modules: Iterable[str] | None = None,
                files: Iterable[str] | None = None) -> list[Mutant]:
    """Every mutant of the modules (all by default), optionally of those files only."""
    names = list(MODULES) if modules is None else list(modules)
    only = None if files is None else set(files)
    out: list[Mutant] = []
    for name in names:
        if name not in MODULES:
            raise MutationError(f"unknown module {name!r}; known: {', '.join(MODULES)}")
        for path in MODULES[name]:
            if only is None or path in only:
                out.extend(mutants_of(name, path, (root / path).read_text()))
    return out


def sample(mutants: Sequence[Mutant], seed: int, per_module: dict[str, int]) -> list[Mutant]:
    """A seeded sample: at most ``per_module[m]`` mutants of each module, in source order."""
    rng = random.Random(seed)
    out: list[Mutant] = []
    for name in dict.fromkeys(m.module for m in mutants):
        pool = [m for m in mutants if m.module == name]
        k = min(len(pool), per_module.get(name, len(pool)))
        chosen = set(rng.sample(range(len(pool)), k))
        out.extend(m for idx, m in enumerate(pool) if idx in chosen)
    return out


# ---- building and running -------------------------------------------------------------------

@dataclasses.dataclass
class Outcome:
    mutant: Mutant
    status: str  # "killed", "survived", "invalid", "equivalent", "timeout"
    detail: str = ""


class Workspace:
    """A private copy of the sources with the original objects built once (per worker)."""

    def __init__(self, root: Path, base: Path, nice: int) -> None:
        self.dir = base
        for rel in ("firmware/src", "firmware/tests", "protocol/cpp"):
            shutil.copytree(root / rel, base / rel)
        self.fw = base / "firmware"
        self.nice = ["nice", "-n", str(nice)] if nice and shutil.which("nice") else []
        self.cxx = os.environ.get("HOSTCXX", "g++")
        if shutil.which(self.cxx) is None:
            raise MutationError(f"no C++ compiler {self.cxx!r} on PATH (set HOSTCXX)")
        tests = sorted(p.relative_to(base).as_posix() for p in (base / _TEST_UNITS).glob("*.cpp"))
        self.units = tests + list(logic_units(root))
        self.deps = {u: self._deps(u) for u in self.units}
        for kind in ("plain", "orig"):
            (self.fw / "build" / kind).mkdir(parents=True)
        (self.fw / "build" / "mut").mkdir()
        (self.fw / "build" / "tce").mkdir()
        for u in self.units:
            for kind in ("plain", "orig"):
                err = self._compile(u, kind, self._obj(kind, u))
                if err:
                    raise MutationError(f"the unmutated {u} does not compile:\n{err}")
        self.binary = self.fw / "build" / "firmware_tests"
        self.plain_binary = self.fw / "build" / "firmware_tests_plain"
        err = self._link([self._obj("orig", u) for u in self.units], self.binary) or self._link(
            [self._obj("plain", u) for u in self.units], self.plain_binary, sanitize=False)
        if err:
            raise MutationError(f"the unmutated host tests do not link:\n{err}")

    def _obj(self, kind: str, unit: str) -> Path:
        return self.fw / "build" / kind / (unit.replace("/", "_") + ".o")

    def _rel(self, unit: str) -> str:
        return str(Path(unit).relative_to("firmware"))

    def _deps(self, unit: str) -> set[str]:
        proc = subprocess.run(
            [self.cxx, *_COMMON_FLAGS, "-MM", self._rel(unit)], cwd=self.fw, capture_output=True,
            text=True, check=False, timeout=COMPILE_TIMEOUT_S,
        )
        if proc.returncode != 0:
            raise MutationError(f"cannot list the includes of {unit}:\n{proc.stderr}")
        files = proc.stdout.replace("\\\n", " ").split(":", 1)[1].split()
        out: set[str] = set()
        for f in files:
            p = (self.fw / f).resolve()
            try:
                out.add(p.relative_to(self.dir.resolve()).as_posix())
            except ValueError:
                continue
        return out

    def _compile(self, unit: str, kind: str, obj: Path) -> str:
        flags = [*_COMMON_FLAGS, *(_SANITIZE if kind != "plain" else ())]
        proc = subprocess.run(
            [*self.nice, self.cxx, *flags, "-c", self._rel(unit), "-o", str(obj)], cwd=self.fw,
            capture_output=True, text=True, check=False, timeout=COMPILE_TIMEOUT_S,
        )
        return "" if proc.returncode == 0 else (proc.stderr or "compile failed")

    def _link(self, objs: Sequence[Path], out: Path, sanitize: bool = True) -> str:
        flags = _SANITIZE if sanitize else ()
        proc = subprocess.run(
            [*self.nice, self.cxx, *flags, "-o", str(out), *map(str, objs)], cwd=self.fw,
            capture_output=True, text=True, check=False, timeout=COMPILE_TIMEOUT_S,
        )
        return "" if proc.returncode == 0 else (proc.stderr or "link failed")

    def run_tests(self, binary: Path, timeout: float) -> tuple[str, str]:
        """("pass" | "fail" | "timeout", the first failing test or the last output line)."""
        env = dict(os.environ, ASAN_OPTIONS="detect_leaks=0", UBSAN_OPTIONS="print_stacktrace=0")
        try:
            proc = subprocess.run(
                [*self.nice, str(binary)], cwd=self.fw, capture_output=True, text=True,
                check=False, timeout=timeout, env=env, errors="replace",
            )
        except subprocess.TimeoutExpired:
            return "timeout", f"no result within {timeout:.0f} s"
        if proc.returncode == 0 and "failed=0" in proc.stdout:
            return "pass", ""
        fails = [ln.split(":")[0][5:] for ln in proc.stdout.splitlines() if ln.startswith("FAIL ")]
        if fails:
            return "fail", ",".join(fails[:3])
        tail = (proc.stderr.strip().splitlines() or proc.stdout.strip().splitlines() or [""])[-1]
        return "fail", f"exit {proc.returncode}: {tail[:120]}"

    def evaluate(self, mutant: Mutant, timeout: float) -> Outcome:
        """Build and run one mutant: plain build first, the sanitizer build only if it passes."""
        target = self.dir / mutant.path
        original = target.read_text()
        units = [u for u in self.units if mutant.path in self.deps[u]]
        tce = {u: self.fw / "build" / "tce" / (u.replace("/", "_") + ".o") for u in units}
        try:
            target.write_text(mutant.apply(original))
            for u in units:
                err = self._compile(u, "plain", tce[u])
                if err:
                    return Outcome(mutant, "invalid", err.strip().splitlines()[0][:160])
            # Identical objects prove equivalence only when the mutated code is all in them: a
            # .cpp (its static helpers included).  A header's inline code is also compiled into
            # units outside this build (src/hw/*_main.cpp), and tests that call it with constants
            # fold it away: there, identical objects only mean "no test sees it" (a survivor).
            if mutant.path.endswith(".cpp") and all(
                filecmp.cmp(tce[u], self._obj("plain", u), shallow=False) for u in units
            ):
                return Outcome(mutant, "equivalent", "same object code")
            # stage 1: no sanitizers (the objects just compiled); a failure here is final
            binary = self.fw / "build" / "mutant_tests"
            objs = [tce[u] if u in units else self._obj("plain", u) for u in self.units]
            err = self._link(objs, binary, sanitize=False)
            if err:
                return Outcome(mutant, "invalid", err.strip().splitlines()[0][:160])
            verdict, detail = self.run_tests(binary, timeout)
            if verdict != "pass":
                return Outcome(mutant, "killed" if verdict == "fail" else "timeout", detail)
            # stage 2: the host tests' own build, ASan + UBSan, as `make host-tests` runs them
            for u in units:
                err = self._compile(u, "mut", self._obj("mut", u))
                if err:
                    return Outcome(mutant, "invalid", err.strip().splitlines()[0][:160])
        finally:
            target.write_text(original)
        objs = [self._obj("mut" if u in units else "orig", u) for u in self.units]
        err = self._link(objs, binary)
        if err:
            return Outcome(mutant, "invalid", err.strip().splitlines()[0][:160])
        verdict, detail = self.run_tests(binary, timeout)
        status = {"pass": "survived", "fail": "killed", "timeout": "timeout"}[verdict]
        return Outcome(mutant, status, f"sanitizers: {detail}" if detail else "")


def _summary(outcomes: Sequence[Outcome], names: Iterable[str]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for name in names:
        mine = [o for o in outcomes if o.mutant.module == name]
        count = {s: sum(1 for o in mine if o.status == s)
                 for s in ("killed", "survived", "invalid", "equivalent", "timeout")}
        scored = count["killed"] + count["timeout"] + count["survived"]
        killed = count["killed"] + count["timeout"]
        out[name] = {
            "mutants": scored,
            "killed": killed,
            "survived": count["survived"],
            "timeout": count["timeout"],
            "invalid": count["invalid"],
            "equivalent": count["equivalent"],
            "generated": len(mine),
            "score": round(killed / scored, 4) if scored else 1.0,
        }
    return out


def run(quick: bool = False, seed: int = 0, progress: Callable[[str], None] | None = None, *,
        modules: Sequence[str] | None = None, jobs: int = 1, nice: int = 10,
        root: Path = ROOT, per_module: int | None = None,
        files: Sequence[str] | None = None) -> dict[str, object]:
    """Mutate the firmware logic and run the host tests against each mutant.

    Returns ``{"modules": {name: {"mutants", "killed", "score", "survived", "timeout", "invalid",
    "equivalent", "generated"}}, "overall_score", "survivors": [{"file", "line", "operator",
    "diff"}], "seconds", "quick", "seed", "sampled", "total_generated", "seconds_per_mutant"}``.
    ``mutants`` counts the scored mutants (compile errors and object-identical ones excluded);
    ``killed`` includes timeouts.  ``per_module`` samples that many mutants of each module (seeded,
    like ``quick`` but with one size for all); ``cpu_seconds`` is the CPU time of the compilers
    and test runs (load-independent: cpu_seconds / 2 is the wall time on an idle 2-core machine).
    """
    names = list(MODULES) if modules is None else list(modules)
    everything = all_mutants(root, names, files)
    if per_module is not None:
        chosen = sample(everything, seed, dict.fromkeys(names, per_module))
    elif quick:
        chosen = sample(everything, seed, QUICK_PER_MODULE)
    else:
        chosen = list(everything)
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="daftc-mutc-") as tmp:
        workers = [Workspace(root, Path(tmp) / f"w{k}", nice) for k in range(max(1, jobs))]
        t_base = time.perf_counter()
        for binary in (workers[0].binary, workers[0].plain_binary):
            verdict, detail = workers[0].run_tests(binary, TEST_TIMEOUT_S * 4)
            if verdict != "pass":
                raise MutationError(f"the unmutated host tests do not pass ({binary.name}): {detail}")
        timeout = max(TEST_TIMEOUT_S, 20.0 * (time.perf_counter() - t_base))
        sources = {p: (root / p).read_text() for p in {m.path for m in chosen}}
        outcomes: list[Outcome] = []
        done = 0

        def work(k: int) -> list[Outcome]:
            nonlocal done
            mine: list[Outcome] = []
            for m in chosen[k :: len(workers)]:
                o = workers[k].evaluate(m, timeout)
                mine.append(o)
                done += 1
                if progress is not None:
                    progress(f"[{done}/{len(chosen)}] {o.status:<10} {m.path}:{m.line} {m.operator} "
                             f"{o.detail}".rstrip())
            return mine

        with ThreadPoolExecutor(max_workers=len(workers)) as pool:
            for part in pool.map(work, range(len(workers))):
                outcomes.extend(part)
    seconds = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    outcomes.sort(key=lambda o: (o.mutant.path, o.mutant.start, o.mutant.new))
    summary = _summary(outcomes, names)
    scored = sum(s["mutants"] for s in summary.values())
    killed = sum(s["killed"] for s in summary.values())
    survivors = [
        {"file": o.mutant.path, "line": o.mutant.line, "operator": o.mutant.operator,
         "diff": o.mutant.diff(sources[o.mutant.path])}
        for o in outcomes if o.status == "survived"
    ]
    return {
        "modules": summary,
        "overall_score": round(killed / scored, 4) if scored else 1.0,
        "survivors": survivors,
        "seconds": round(seconds, 1),
        "cpu_seconds": round(cpu, 1),
        "seconds_per_mutant": round(seconds / len(chosen), 3) if chosen else 0.0,
        "quick": quick,
        "seed": seed,
        "sampled": len(chosen),
        "total_generated": len(everything),
        "jobs": len(workers),
        "sanitizers": "address,undefined",
    }


# ---- command line -----------------------------------------------------------------------------

def _table(result: dict[str, object]) -> str:
    modules = result["modules"]
    assert isinstance(modules, dict)
    lines = [f"{'module':<24}{'generated':>10}{'invalid':>9}{'equiv.':>8}{'mutants':>9}"
             f"{'killed':>8}{'survived':>10}{'score':>8}"]
    for name, s in modules.items():
        lines.append(f"{name:<24}{s['generated']:>10}{s['invalid']:>9}{s['equivalent']:>8}"
                     f"{s['mutants']:>9}{s['killed']:>8}{s['survived']:>10}{s['score']:>8.3f}")
    lines.append(f"overall score {result['overall_score']:.3f}; {result['sampled']} of "
                 f"{result['total_generated']} mutants run in {result['seconds']} s "
                 f"({result['seconds_per_mutant']} s each, {result['jobs']} job(s); "
                 f"{result['cpu_seconds']} CPU s)")
    survivors = result["survivors"]
    assert isinstance(survivors, list)
    if survivors:
        lines.append("\nsurvivors:")
        for s in survivors:
            lines.append(f"{s['file']}:{s['line']} [{s['operator']}]")
            lines.extend(f"    {d}" for d in s["diff"].splitlines())
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a seeded sample (~10 min)")
    parser.add_argument("--seed", type=int, default=0, help="the sample's seed (with --quick)")
    parser.add_argument("--per-module", type=int, default=None, metavar="N",
                        help="a seeded sample of N mutants of each module")
    parser.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    parser.add_argument("--module", action="append", choices=list(MODULES),
                        help="only this module (repeatable)")
    parser.add_argument("--file", action="append", metavar="PATH",
                        help="only the mutants of this file (repository path; repeatable)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel workers (default 1)")
    parser.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    parser.add_argument("--verbose", action="store_true", help="one line per mutant on stderr")
    parser.add_argument("--root", type=Path, default=ROOT,
                        help="the tree to copy (firmware/ + protocol/cpp), default this repository; "
                             "e.g. an export of an older commit to measure its tests")
    args = parser.parse_args(argv)
    if args.list:
        for m in all_mutants(args.root, args.module, args.file):
            src = (args.root / m.path).read_text()
            print(f"{m.path}:{m.line} [{m.operator}] {m.diff(src).splitlines()[-1][1:].strip()}")
        return 0
    from bench.reference import reference_workload

    ref_before = reference_workload()
    progress = (lambda s: print(s, file=sys.stderr, flush=True)) if args.verbose else None
    try:
        result = run(args.quick, args.seed, progress, modules=args.module, jobs=args.jobs,
                     root=args.root.resolve(), per_module=args.per_module, files=args.file)
    except MutationError as exc:
        print(f"mutation_firmware: {exc}", file=sys.stderr)
        return 2
    result["reference"] = {"before": ref_before, "after": reference_workload()}
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(_table(result))
        print(f"\nreference workload (bench/reference.py): {ref_before['reference_ms']:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
