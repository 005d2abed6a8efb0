"""The interface of lifted maps (a model u_l -> y_l or an inverse y_l -> u_l) and a CasADi
implementation with O(N) Jacobian-vector and vector-Jacobian products.

Jacobians are in numerator layout, J[i, j] = d out_i / d in_j (extraction A39).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import casadi as ca
import numpy as np

from ilc_core.law import LawError, as_trial_vector
from ilc_core.nonlinear.compiled import COMPILE_FROM, BufferedFunction, compiled
from ilc_core.nonlinear.lifting import Lifting


def as_sx(f: ca.Function) -> ca.Function:
    """``f`` expanded to SX (faster virtual machine) when it can be, else ``f`` itself."""
    try:
        return f.expand()
    except RuntimeError:
        return f


class LiftedMap(ABC):
    """A map between lifted vectors of length M = lifting.size.

    For a model (eq. 3.11) the argument is the lifted input and the value the lifted output;
    for an inverse (eq. 4.45, 5.79) the other way round. Subclasses implement ``_value`` and
    ``_jvp``; ``_vjp`` and ``_jacobian`` have dense fallbacks that subclasses should override
    when a cheaper form exists. All public methods validate their arguments (LawError) and
    refuse to return non-finite numbers (LawError naming the map).
    """

    name: str = "lifted map"

    def __init__(self, lifting: Lifting):
        self.lifting = lifting

    @property
    def size(self) -> int:
        return self.lifting.size

    @property
    def relative_degree(self) -> int:
        return self.lifting.mu

    # --- public, validated -------------------------------------------------------------
    def value(self, x) -> np.ndarray:
        """The map at x (length M)."""
        return self._finite("value", self._value(self._arg("argument", x)))

    def jvp(self, x, v) -> np.ndarray:
        """Jacobian-vector product J(x) v, O(M) work."""
        return self._finite("jvp", self._jvp(self._arg("argument", x), self._arg("direction", v)))

    def vjp(self, x, w) -> np.ndarray:
        """Vector-Jacobian product J(x)^T w."""
        return self._finite("vjp", self._vjp(self._arg("argument", x), self._arg("cotangent", w)))

    def jacobian(self, x) -> np.ndarray:
        """Dense M x M Jacobian J(x) (Newton ILC, test oracle); O(M^2) memory."""
        jac = np.asarray(self._jacobian(self._arg("argument", x)), dtype=np.float64)
        return self._finite("jacobian", jac)

    # --- to implement ------------------------------------------------------------------
    @abstractmethod
    def _value(self, x: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _jvp(self, x: np.ndarray, v: np.ndarray) -> np.ndarray: ...

    def _vjp(self, x, w):
        return self._jacobian(x).T @ w

    def _jacobian(self, x):
        eye = np.eye(self.size)
        return np.column_stack([self._jvp(x, eye[:, j]) for j in range(self.size)])

    # --- helpers -----------------------------------------------------------------------
    def _arg(self, what, x):
        return as_trial_vector(f"{self.name} {what}", x, self.size)

    def _finite(self, what, out):
        out = np.asarray(out, dtype=np.float64)
        if not np.all(np.isfinite(out)):
            raise LawError(f"{self.name} {what} is not finite (model or inverse outside its valid range)")
        return out


class CasadiLiftedMap(LiftedMap):
    """A lifted map given as a CasADi expression ``out(arg)``, with AD products.

    Parameters
    ----------
    lifting : Lifting
    arg : casadi.MX or casadi.SX, shape (M, 1)
        The symbolic argument.
    out : casadi expression, shape (M, 1)
        The lifted value as a function of ``arg`` only (parameters embedded as constants).
    name : str
        Used in error messages.
    expand_below : int
        Functions of maps with M <= expand_below are expanded to CasADi SX on their first
        evaluation: about 5x faster per trial, at a one-time cost (~0.5 s at M = 1000) and
        memory that grow with M. Larger maps stay MX (O(M) memory).
    compile_from : int or None
        Functions of maps with M >= compile_from are compiled to C on their first evaluation
        (:func:`ilc_core.nonlinear.compiled.compiled`; measured on the cart-pendulum ILILC JVP:
        0.6 ms instead of 6 ms at M = 1000, 0.08 s instead of 0.9 s at M = 1e5, the same
        numbers), at a one-time cost of ~1 s (M = 1000) to ~6 s (M = 1e5) that the disk cache
        saves on later runs. Without a compiler, or with None, the virtual machine is used.

    Notes
    -----
    ``jvp`` uses forward-mode and ``vjp`` reverse-mode AD (``casadi.jtimes``), each one
    pass through the O(M) graph; ``jacobian`` builds the dense matrix with
    ``casadi.jacobian`` on first use. ``backends[key]`` says how each function ran
    ("compiled", "sx" or "mx"; absent before its first use).
    """

    def __init__(self, lifting: Lifting, arg, out, name: str = "lifted map", expand_below: int = 4000,
                 compile_from: int | None = COMPILE_FROM):
        super().__init__(lifting)
        self.name = name
        if arg.shape != (lifting.size, 1) or out.shape != (lifting.size, 1):
            raise ValueError(f"{name}: argument {arg.shape} and value {out.shape} must both be ({lifting.size}, 1)")
        sym = type(arg).sym
        v = sym("v", lifting.size)
        self._arg_sym, self._out_sym = arg, out
        self._expand = lifting.size <= expand_below
        self._compile = compile_from is not None and lifting.size >= compile_from
        self._functions = {"value": ca.Function("value", [arg], [out]),
                           "jvp": ca.Function("jvp", [arg, v], [ca.jtimes(out, arg, v)]),
                           "vjp": ca.Function("vjp", [arg, v], [ca.jtimes(out, arg, v, True)])}
        self.backends: dict[str, str] = {}
        self._callers: dict = {}
        self._jac = None

    def _call(self, key: str, *args):
        """Evaluate the function ``key`` on 1-D arrays; one output comes back as an array, several as a tuple.

        On its first use the function is compiled (large maps) or expanded to SX (small ones).
        """
        if key not in self.backends:
            self._prepare(key)
        out = self._callers[key](*args)
        return out[0] if isinstance(out, tuple) and len(out) == 1 else out

    def _prepare(self, key: str) -> None:
        f = self._functions[key]
        fast = compiled(f) if self._compile else None
        if fast is not None:
            self._functions[key] = f = fast
            self.backends[key] = "compiled"
        elif self._expand:
            self._functions[key] = f = as_sx(f)
            self.backends[key] = "sx" if f.is_a("SXFunction") else "mx"
        else:
            self.backends[key] = "mx"
        dense = all(f.sparsity_out(i).is_dense() for i in range(f.n_out()))
        self._callers[key] = BufferedFunction(f) if dense else f  # buffers: no DM conversion of M-vectors

    def _value(self, x):
        return np.asarray(self._call("value", x)).ravel()

    def _jvp(self, x, v):
        return np.asarray(self._call("jvp", x, v)).ravel()

    def _vjp(self, x, w):
        return np.asarray(self._call("vjp", x, w)).ravel()

    def _jacobian(self, x):
        if self._jac is None:
            self._jac = ca.Function("jacobian", [self._arg_sym], [ca.jacobian(self._out_sym, self._arg_sym)])
        return np.asarray(ca.densify(self._jac(x)))


class LinearLiftedMap(LiftedMap):
    """An affine lifted map x -> J x + c with a given dense matrix (test oracle, small LTI)."""

    def __init__(self, lifting: Lifting, matrix, offset=None, name: str = "linear lifted map"):
        super().__init__(lifting)
        self.name = name
        self.matrix = np.asarray(matrix, dtype=np.float64)
        if self.matrix.shape != (lifting.size, lifting.size):
            raise ValueError(f"{name}: matrix {self.matrix.shape} must be ({lifting.size}, {lifting.size})")
        self.offset = np.zeros(lifting.size) if offset is None else as_trial_vector("offset", offset, lifting.size)

    def _value(self, x):
        return self.matrix @ x + self.offset

    def _jvp(self, x, v):
        return self.matrix @ v

    def _vjp(self, x, w):
        return self.matrix.T @ w

    def _jacobian(self, x):
        return self.matrix.copy()
