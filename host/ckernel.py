"""Small C kernels built at first use with the system compiler, kept in a per-user cache.

One mechanism for every compiled hot path (host.estimation.bank_kernel and est_kernel,
host.control.safety_kernel, host.team.batch_kernel, sim_robot.kernel): the
library's name carries a hash of its sources and flags, so a changed source builds a new one; the
build goes to a temporary file renamed into place, so a failed or interrupted build leaves nothing
behind; no compiler, or a failing one, gives None and the caller runs its Python reference.
:func:`open_library` loads a built library and binds it (None when it cannot be loaded or is of
another layout); :func:`addr` is the array address the kernels take.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def cache_dir() -> Path:
    """Where built kernels are kept: $DAFTC_CACHE_DIR, else $XDG_CACHE_HOME/daftc or ~/.cache/daftc."""
    if os.environ.get("DAFTC_CACHE_DIR"):
        return Path(os.environ["DAFTC_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "daftc"


def find_compiler() -> str | None:
    """The system C compiler (``cc``, else ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")


def build(name: str, sources: Sequence[Path], flags: Sequence[str], target_dir: Path | None = None,
          compiler: str | None = None) -> Path | None:
    """The shared library ``name-<hash>.so`` of these sources and flags in target_dir (default
    :func:`cache_dir`), built if missing; None when there is no compiler or the build failed.
    compiler overrides :func:`find_compiler`."""
    source = b"".join(p.read_bytes() for p in sources)
    tag = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:16]
    folder = target_dir if target_dir is not None else cache_dir()
    lib = folder / f"{name}-{tag}.so"
    if lib.exists():
        return lib
    cc = compiler or find_compiler()
    if cc is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}-", suffix=".so.part")
        os.close(fd)
        try:
            done = subprocess.run([cc, *flags, "-o", tmp, *(str(p) for p in sources), "-lm"],
                                  capture_output=True, check=False, timeout=120)
            if done.returncode != 0:
                return None
            os.replace(tmp, lib)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except (OSError, subprocess.SubprocessError):
        return None
    return lib


def open_library(path: Path, bind: Callable[[ctypes.CDLL], bool]) -> ctypes.CDLL | None:
    """The built library at path, or None: not loadable (OSError), an entry point missing
    (AttributeError), or ``bind`` (which sets the entry points' types) returned False because the
    library's layout is not the caller's (bind logs why)."""
    try:
        lib = ctypes.CDLL(str(path))
        if not bind(lib):
            return None
    except (OSError, AttributeError):
        return None
    return lib


_from_buffer = ctypes.c_char.from_buffer
_addressof = ctypes.addressof


def addr(a: Any) -> int:
    """The data address of a numpy array (what a kernel's pointer argument takes).

    Read through the buffer protocol (ctypes' ``from_buffer``: ~4x cheaper than building
    ``__array_interface__``'s dict, and a tick takes a few dozen of these); an array that does not
    export a writable contiguous buffer of at least one byte (read-only, strided, empty) is read
    from ``__array_interface__`` instead: the same address."""
    try:
        address: int = _addressof(_from_buffer(a))
    except (TypeError, ValueError, BufferError):
        address = a.__array_interface__["data"][0]
    return address
