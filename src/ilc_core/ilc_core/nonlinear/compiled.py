"""CasADi functions as compiled C code: the same expression graph, run without the virtual machine.

``compiled(f)`` generates C for ``f`` (casadi.CodeGenerator), compiles it into a shared library
with the system C compiler and loads it back (casadi.external). The arithmetic is the graph's
own, operation by operation, so results equal the virtual machine's to rounding (measured:
bit-identical on the cart-pendulum inverse). Libraries are cached on disk under the SHA-256 of
their C source, so a second process (a restarted learner, the next run of a Monte Carlo study)
loads the library instead of compiling it again.

Where no compiler is found, compilation fails, or ``ILC_COMPILE=0`` is set, ``compiled``
returns None and callers keep evaluating ``f`` in the CasADi virtual machine (the fallback).
Environment: ``CC`` (compiler, default ``cc``), ``ILC_COMPILE`` (``0`` disables),
``ILC_CACHE_DIR`` (default ``$XDG_CACHE_HOME/ilc-ros`` or ``~/.cache/ilc-ros``).
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import shutil
import subprocess
import tempfile

import casadi as ca

FLAGS = ("-O1", "-fPIC", "-shared")  # -O1: measured 4.9 s vs 5.9 s (-O2) to compile at M = 1e5, same speed


def compiler() -> str | None:
    """Path of the C compiler, or None when there is none or ``ILC_COMPILE=0``."""
    if os.environ.get("ILC_COMPILE", "1").strip() == "0":
        return None
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def cache_dir() -> pathlib.Path:
    """Folder of the compiled libraries (``ILC_CACHE_DIR``, else the user's cache folder)."""
    if os.environ.get("ILC_CACHE_DIR"):
        return pathlib.Path(os.environ["ILC_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache"
    return pathlib.Path(base) / "ilc-ros" / "casadi"


def _source(f: ca.Function) -> str:
    """C source of ``f`` (one file, no header), generated in a temporary folder."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("f.c", {"with_header": False})
        gen.add(f)
        gen.generate(tmp + os.sep)
        return pathlib.Path(tmp, "f.c").read_text()


def _build(cc: str, source: str, target: pathlib.Path) -> None:
    """Compile ``source`` into the shared library ``target`` (atomic: written aside, then renamed)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        src, lib = pathlib.Path(tmp, "f.c"), pathlib.Path(tmp, "f.so")
        src.write_text(source)
        subprocess.run([cc, *FLAGS, str(src), "-o", str(lib)], check=True, capture_output=True, timeout=900)
        os.replace(lib, target)


def compiled(f: ca.Function) -> ca.Function | None:
    """``f`` as a loaded compiled library, or None where it cannot be compiled (keep ``f``).

    Parameters
    ----------
    f : casadi.Function
        Any CasADi function (MX or SX graph) without free variables.
    """
    cc = compiler()
    if cc is None:
        return None
    try:
        source = _source(f)
        key = hashlib.sha256("\0".join([ca.__version__, cc, *FLAGS, source]).encode()).hexdigest()[:32]
        target = cache_dir() / f"{f.name()}-{key}.so"
        if not target.exists():
            _build(cc, source, target)
        return ca.external(f.name(), str(target))
    except (OSError, RuntimeError, subprocess.SubprocessError):
        return None
