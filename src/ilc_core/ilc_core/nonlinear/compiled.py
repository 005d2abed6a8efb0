"""CasADi functions as compiled C code, and called on numpy buffers without conversion.

``compiled(f)``: the same expression graph, run without the virtual machine. It generates C for
``f`` (casadi.CodeGenerator), compiles it into a shared library with the system C compiler and
loads it back (casadi.external). The arithmetic is the graph's own, operation by operation, so
results equal the virtual machine's to rounding (measured: bit-identical on the cart-pendulum
inverse). Libraries are cached on disk under the SHA-256 of their C source, so a second process
(a restarted learner, the next run of a Monte Carlo study) loads the library instead of
compiling it again.

Where no compiler is found, compilation fails, or ``ILC_COMPILE=0`` is set, ``compiled``
returns None and callers keep evaluating ``f`` in the CasADi virtual machine (the fallback).

``BufferedFunction(f)``: calls f (compiled or not) through casadi.FunctionBuffer on numpy arrays.
Converting numpy arrays to and from casadi.DM costs ~0.1 us per element (measured: 1.3 ms of a
1.4 ms PWA simulation of 999 steps, whose compiled evaluation takes 23 us).

Environment: ``CC`` (compiler, default ``cc``), ``ILC_COMPILE`` (``0`` disables), ``ILC_CACHE_DIR``
(libraries in its learner/ folder, see :mod:`ilc_core.cache_dir`).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pathlib
import shutil
import subprocess
import tempfile

import casadi as ca
import numpy as np

from ilc_core.cache_dir import cache_dir

COMPILE_FROM = 300  # trial length from which per-trial functions are compiled (below, the VM is fast enough)
# -O1: measured 4.9 s vs 5.9 s (-O2) to compile at M = 1e5, same speed; no FMA contraction: the VM's rounding
FLAGS = ("-O1", "-fPIC", "-shared", "-ffp-contract=off")


def compiler() -> str | None:
    """Path of the C compiler, or None when there is none or ``ILC_COMPILE=0``."""
    if os.environ.get("ILC_COMPILE", "1").strip() == "0":
        return None
    return _which(os.environ.get("CC", "cc"), os.environ.get("PATH", ""))


@functools.lru_cache(maxsize=8)
def _which(cc: str, path: str) -> str | None:
    """The compiler's path (cached: a PATH search costs ~0.3 ms, more than a compiled scan)."""
    return shutil.which(cc, path=path)


def learner_cache_dir() -> pathlib.Path:
    """Folder of the compiled learner functions: the learner/ folder of :func:`ilc_core.cache_dir.cache_dir`."""
    return cache_dir("learner")


def _source(f: ca.Function) -> str:
    """C source of ``f`` (one file, no header)."""
    gen = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    gen.add(f)
    return gen.dump()


def build_library(cc: str, source: str, target: pathlib.Path, flags=FLAGS) -> None:
    """Compile ``source`` into the shared library ``target`` (atomic: written aside, then renamed)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        src, lib = pathlib.Path(tmp, "f.c"), pathlib.Path(tmp, "f.so")
        src.write_text(source)
        done = subprocess.run([cc, *flags, str(src), "-o", str(lib), "-lm"], capture_output=True, text=True,
                              timeout=900)
        if done.returncode:
            raise RuntimeError(f"{cc} failed: {done.stderr.strip()[:500]}")
        os.replace(lib, target)


def cached_library(folder: pathlib.Path, name: str, source: str, flags=FLAGS) -> pathlib.Path:
    """The shared library of ``source``, built once per machine: ``folder/name-<SHA-256 of source, compiler
    name, flags, CasADi version>.so`` (a cached library needs no compiler). RuntimeError when it must be built
    and there is no compiler, when ILC_COMPILE=0, or when the compiler fails."""
    if os.environ.get("ILC_COMPILE", "1").strip() == "0":
        raise RuntimeError("compiling is disabled (ILC_COMPILE=0)")
    cc_name = os.environ.get("CC", "cc")
    key = hashlib.sha256("\0".join([ca.__version__, cc_name, *flags, source]).encode()).hexdigest()[:32]
    target = folder / f"{name}-{key}.so"
    if not target.exists():
        cc = compiler()
        if cc is None:
            raise RuntimeError(f"no C compiler {cc_name!r} on PATH")
        build_library(cc, source, target, flags)
    return target


def compiled(f: ca.Function) -> ca.Function | None:
    """``f`` as a loaded compiled library, or None where it cannot be compiled (keep ``f``).

    Parameters
    ----------
    f : casadi.Function
        Any CasADi function (MX or SX graph) without free variables.
    """
    try:
        return ca.external(f.name(), str(cached_library(learner_cache_dir(), f.name(), _source(f))))
    except (OSError, RuntimeError, subprocess.SubprocessError):
        return None


class BufferedFunction:
    """``f`` evaluated on numpy arrays through casadi.FunctionBuffer (no DM conversion).

    Arguments are passed as arrays holding each input's entries in CasADi's column-major order
    (a vector as is; an (n, K) matrix as the C-ordered (K, n) array); every output comes back
    as a new 1-D array of its entries in the same order. Only for functions with dense outputs.
    """

    def __init__(self, f: ca.Function):
        if not all(f.sparsity_out(i).is_dense() for i in range(f.n_out())):
            raise ValueError(f"{f.name()}: buffered evaluation needs dense outputs")
        self.function = f
        self._buffer, self._evaluate = f.buffer()
        self._sizes = [f.nnz_in(i) for i in range(f.n_in())]
        self._out = [np.empty(f.nnz_out(i)) for i in range(f.n_out())]
        for i, out in enumerate(self._out):
            self._buffer.set_res(i, memoryview(out))

    def __call__(self, *args) -> tuple[np.ndarray, ...]:
        held = []
        for i, (arg, size) in enumerate(zip(args, self._sizes)):
            arr = np.ascontiguousarray(arg, dtype=np.float64).reshape(-1)
            if arr.size != size:
                raise ValueError(f"{self.function.name()}: input {i} has {arr.size} entries, expected {size}")
            held.append(arr)  # kept alive until the evaluation has read it
            self._buffer.set_arg(i, memoryview(arr))
        self._evaluate()
        if self._buffer.ret() != 0:
            raise RuntimeError(f"{self.function.name()}: evaluation failed (status {self._buffer.ret()})")
        return tuple(out.copy() for out in self._out)
