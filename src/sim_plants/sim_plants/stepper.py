"""Compiled trial loops: a truth simulation's CasADi step function run over a whole trial.

A truth simulation is one CasADi step function (x, w, theta) -> (x_next, y). Its maths exists once,
as that function; StepLoop evaluates it either as machine code (CasADi's C code generation of the
step, a fixed C loop around it, the system C compiler, a disk cache) or, where no compiler works,
in CasADi's virtual machine (the step mapped and accumulated over the trial). Both evaluate the same
expression graph in the same order, so they agree to rounding (docs/speed.md).
"""

from __future__ import annotations

import ctypes
import pathlib
import subprocess
import warnings

import casadi as ca
import numpy as np

from ilc_core.cache_dir import cache_dir
from ilc_core.nonlinear.compiled import cached_library

_LOOP_C = """
#include <string.h>
int {step}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
/* Y[k] = y of the last of ``substeps`` steps from x with input W[k] (k = 0..n-1); returns 1 if a step failed. */
int ilc_trial(const casadi_real* x0, const casadi_real* W, const casadi_real* theta, casadi_real* Y,
              long n, long substeps) {{
  casadi_real x[{nx}], xn[{nx}], y[{ny}], work[{sz_w} + 1];
  casadi_int iwork[{sz_iw} + 1];
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  long k, s;
  memcpy(x, x0, sizeof x);
  for (k = 0; k < n; ++k) {{
    for (s = 0; s < substeps; ++s) {{
      arg[0] = x; arg[1] = W + k * {nw}; arg[2] = theta; res[0] = xn; res[1] = y;
      if ({step}(arg, res, iwork, work, 0)) return 1;
      memcpy(x, xn, sizeof x);
    }}
    memcpy(Y + k * {ny}, y, sizeof y);
  }}
  return 0;
}}
"""
_BACKENDS = ("auto", "compiled", "vm")
# -O2; no FMA contraction (the VM's rounding); sqrt inline (IEEE results unchanged)
TRUTH_FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-math-errno")


def truth_cache_dir() -> pathlib.Path:
    """Where compiled truth loops are kept: the truth/ folder of ilc_core.cache_dir ($ILC_CACHE_DIR/truth, ...)."""
    return cache_dir("truth")


class StepLoop:
    """Runs a CasADi step function ``(x[nx], w[nw], theta[nt]) -> (x_next[nx], y[ny])`` over a trial.

    Parameters
    ----------
    step : casadi.Function
        The step; its C name is ``step.name()``.
    backend : {"auto", "compiled", "vm"}
        "compiled" builds (or loads from :func:`truth_cache_dir`) a shared library with the system C compiler
        ($CC, else cc) and fails with RuntimeError if that is impossible; "vm" evaluates in CasADi's virtual
        machine; "auto" (default) tries "compiled" and falls back to "vm" with a warning.
    """

    def __init__(self, step: ca.Function, backend: str = "auto"):
        if backend not in _BACKENDS:
            raise ValueError(f"backend must be one of {_BACKENDS}, got {backend!r}")
        if step.n_in() != 3 or step.n_out() != 2:
            raise ValueError(f"step {step.name()} must map (x, w, theta) to (x_next, y)")
        self.step = step
        self.nx, self.nw, self.nt = (step.numel_in(i) for i in range(3))
        self.ny = step.numel_out(1)
        self._vm: dict = {}
        self._lib = None
        if backend != "vm":
            try:
                self._lib = _load_compiled(step, self._loop_source())
            except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                if backend == "compiled":
                    raise RuntimeError(f"cannot compile the truth loop {step.name()}: {exc}") from exc
                warnings.warn(f"truth loop {step.name()} runs in CasADi's virtual machine (slower): {exc}",
                              RuntimeWarning, stacklevel=2)
        self.backend = "compiled" if self._lib is not None else "vm"

    def run(self, x0, W, theta, substeps: int = 1) -> np.ndarray:
        """Y (n, ny): row k is y of the last of ``substeps`` steps with input W[k] (shape (n, nw))."""
        x0 = np.ascontiguousarray(x0, dtype=np.float64).ravel()
        W = np.ascontiguousarray(W, dtype=np.float64).reshape(-1, self.nw)
        theta = np.ascontiguousarray(theta, dtype=np.float64).ravel()
        if x0.size != self.nx or theta.size != self.nt:
            raise ValueError(f"{self.step.name()}: x0 needs {self.nx} and theta {self.nt} values, "
                             f"got {x0.size} and {theta.size}")
        n = W.shape[0]
        if self._lib is None:
            return self._vm_trial(n, int(substeps))(x0, W.T, theta).full().T
        Y = np.empty((n, self.ny))
        if self._lib.ilc_trial(x0, W, theta, Y, n, int(substeps)):
            raise RuntimeError(f"{self.step.name()}: a compiled step failed")
        return Y

    def _loop_source(self) -> str:
        s = self.step
        return _LOOP_C.format(step=s.name(), nx=self.nx, nw=self.nw, ny=self.ny, sz_w=s.sz_w(), sz_iw=s.sz_iw(),
                              sz_arg=s.sz_arg(), sz_res=s.sz_res())

    def _vm_trial(self, n: int, substeps: int) -> ca.Function:
        key = (n, substeps)
        if key not in self._vm:
            x, w, th = ca.MX.sym("x", self.nx), ca.MX.sym("w", self.nw), ca.MX.sym("theta", self.nt)
            xs, ys = self.step.mapaccum(substeps)(x, ca.repmat(w, 1, substeps), ca.repmat(th, 1, substeps))
            sample = ca.Function("sample", [x, w, th], [xs[:, -1], ys[:, -1]])
            W = ca.MX.sym("W", self.nw, n)
            _, Y = sample.mapaccum(n)(x, W, ca.repmat(th, 1, n))
            self._vm[key] = ca.Function(f"{self.step.name()}_trial", [x, W, th], [Y])
        return self._vm[key]


def _load_compiled(step: ca.Function, loop_source: str) -> ctypes.CDLL:
    """The step's generated C plus the loop, compiled once per machine (ilc_core.nonlinear.compiled)."""
    gen = ca.CodeGenerator(f"{step.name()}.c", {"with_header": False})
    gen.add(step)
    lib = cached_library(truth_cache_dir(), step.name(), gen.dump() + loop_source, TRUTH_FLAGS)
    dll = ctypes.CDLL(str(lib))
    vec = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    dll.ilc_trial.argtypes = [vec, vec, vec, np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS,WRITEABLE"),
                              ctypes.c_long, ctypes.c_long]
    dll.ilc_trial.restype = ctypes.c_int
    return dll
