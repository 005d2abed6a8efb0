"""DiscreteLTI: one SISO discrete-time LTI plant channel, the model laws and model checks build on.

A plant is held as a state-space realisation x(k+1) = A x(k) + B u(k), y(k) = C x(k) + D u(k)
(SI units, sample time T), built from a transfer function, a state-space model or an impulse
response. Continuous models are discretised with a zero-order hold (``ilc_core.lti.zoh``); an
extra input delay of d samples is realised by a shift register of d states in front of the plant.

When the model was given as an impulse response h(0), h(1), ... (Markov parameters), that
response is kept exactly (``markov``) and used for ``impulse_response``, ``lifted``,
``frequency_response`` and ``simulate`` (the plant is then taken as FIR: h is zero beyond the
given samples); the state-space realisation, needed by state-space laws, comes from the
project's ERA (``ilc_core.pulse.era``) and its relative fit is kept in ``realisation_fit``.

Typical use::

    plant = DiscreteLTI.from_transfer_function([77.0], [1.0, 8.8], 0.0025, domain="continuous")
    plant.relative_degree, plant.poles(), plant.is_stable
    model = plant.lifted(2000)       # ilc_core.lifted.LiftedLTI with its aligned StateSpace
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, matrix_balance
from scipy.signal import tf2ss

from ilc_core.lifted import LiftedLTI, StateSpace, toeplitz_matvec
from ilc_core.lifted.model import relative_degree_of
from ilc_core.lti.zoh import zoh
from ilc_core.pulse.era import era

DOMAINS = ("continuous", "discrete")
MARKOV_RTOL = 1e-12         # C A^(k-1) B counts as zero below this times ||C A^(k-1)|| ||B|| (its rounding scale)
REALISATION_RTOL = 1e-6     # automatic ERA order: smallest whose realisation reproduces h to this, relative
MAX_REALISATION_ORDER = 40  # cap of the automatic ERA order


class ModelError(ValueError):
    """A model that cannot be built: ``key`` names the offending argument, the message what was expected."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}")
        self.key = key
        self.detail = message


@dataclass(frozen=True, eq=False, repr=False)
class DiscreteLTI:
    """SISO discrete-time LTI plant x(k+1) = A x + B u, y = C x + D u (SI units, zero initial state).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix (n >= 0; a pure gain has n = 0).
    B : ndarray, shape (n, 1)
        Input matrix [state units / input units].
    C : ndarray, shape (1, n)
        Output matrix [output units / state units].
    D : float
        Feedthrough [output units / input units].
    sample_time : float
        T [s], > 0.
    markov : ndarray or None
        The exact impulse response h(0), h(1), ... [output units / input units] when the model was
        given as one (A, B, C, D is then its ERA realisation); None otherwise.
    realisation_fit : float or None
        ||h - h_realised||_2 / ||h||_2 of that realisation over the given samples; None when exact.

    Raises
    ------
    ModelError
        Wrong shapes, non-finite entries, T <= 0, or an output that does not depend on the input.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    sample_time: float
    markov: np.ndarray | None = None
    realisation_fit: float | None = None

    def __post_init__(self):
        A = _frozen("A", self.A, 2)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ModelError("A", f"expected a square (n, n) matrix, got shape {A.shape}")
        B, C = _frozen("B", self.B, 2), _frozen("C", self.C, 2)
        if B.shape != (n, 1):
            raise ModelError("B", f"expected shape ({n}, 1) to match A {A.shape} (one input), got {B.shape}")
        if C.shape != (1, n):
            raise ModelError("C", f"expected shape (1, {n}) to match A {A.shape} (one output), got {C.shape}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", _finite_number("D", self.D))
        object.__setattr__(self, "sample_time", check_sample_time(self.sample_time))
        if self.markov is not None:
            markov = _frozen("markov", self.markov, 1)
            if markov.size == 0:
                raise ModelError("markov", "expected at least one impulse-response sample")
            object.__setattr__(self, "markov", markov)
        if self.realisation_fit is not None:
            object.__setattr__(self, "realisation_fit", _finite_number("realisation_fit", self.realisation_fit))
        object.__setattr__(self, "_relative_degree", self._find_relative_degree())

    # --- constructors ------------------------------------------------------------------------
    @classmethod
    def from_transfer_function(cls, num, den, sample_time: float, domain: str = "discrete",
                               delay: int = 0) -> DiscreteLTI:
        """Plant num/den (coefficients in descending powers of s or z) with ``delay`` extra input samples.

        Parameters
        ----------
        num, den : sequence of float
            Numerator and denominator, highest power first; den[0] != 0, len(num) <= len(den)
            after dropping leading zeros of num (proper).
        sample_time : float
            T [s].
        domain : {"discrete", "continuous"}
            Continuous models (in s) are discretised with a zero-order hold at T, through the
            controllable canonical realisation of scipy.signal.tf2ss. The (discrete) realisation
            is then diagonally balanced (scipy.linalg.matrix_balance: powers of 2, so exact),
            which keeps canonical-form models of stiff plants well scaled.
        delay : int
            Extra pure input delay [samples], >= 0.
        """
        T, domain, delay = check_sample_time(sample_time), _domain(domain), check_delay(delay)
        num, den = _coefficients("num", num), _coefficients("den", den)
        if den[0] == 0:
            raise ModelError("den", f"leading coefficient (highest power) is zero in {den.tolist()}; "
                                    "drop leading zeros so that den[0] != 0")
        nonzero = np.flatnonzero(num)
        if nonzero.size == 0:
            raise ModelError("num", "all coefficients are zero: the output would not depend on the input")
        num = num[nonzero[0]:]
        if num.size > den.size:
            raise ModelError("num", f"improper transfer function: numerator degree {num.size - 1} > denominator "
                                    f"degree {den.size - 1}; a causal plant needs len(num) <= len(den)")
        if den.size == 1:  # a pure gain: no state
            A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), num[0] / den[0]
        else:
            A, B, C, D = tf2ss(num, den)
        if domain == "continuous":
            A, B = zoh(A, B, T)
        A, B, C = _balanced(A, B, C)
        return cls(*_with_delay(A, B, C, float(np.squeeze(D)), delay), T)

    @classmethod
    def from_state_space(cls, A, B, C, D, sample_time: float, domain: str = "discrete",
                         delay: int = 0) -> DiscreteLTI:
        """Plant (A, B, C, D) with ``delay`` extra input samples; continuous models are ZOH-discretised.

        Parameters
        ----------
        A : array_like, shape (n, n), n >= 1
        B : array_like, shape (n, 1) or (n,)
        C : array_like, shape (1, n) or (n,)
        D : float or array_like of shape (1, 1) / (1,)
        sample_time : float
            T [s].
        domain : {"discrete", "continuous"}
        delay : int
            Extra pure input delay [samples], >= 0.
        """
        T, domain, delay = check_sample_time(sample_time), _domain(domain), check_delay(delay)
        A = _real_array("A", A)
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
            raise ModelError("A", f"expected a square n x n matrix (list of n rows of n numbers), got shape {A.shape}")
        if not np.all(np.isfinite(A)):
            raise ModelError("A", "entries must be finite (no NaN or inf)")
        n = A.shape[0]
        B, C = _vector("B", B, (n, 1)), _vector("C", C, (1, n))
        D = _real_array("D", D)
        if D.size != 1 or not np.isfinite(D).all():
            raise ModelError("D", f"expected one finite number (SISO), got {D.tolist()}")
        if domain == "continuous":
            A, B = zoh(A, B, T)
        return cls(*_with_delay(A, B, C, float(D.reshape(())), delay), T)

    @classmethod
    def from_impulse_response(cls, h, sample_time: float, delay: int = 0, order: int | None = None) -> DiscreteLTI:
        """Plant given by its impulse response h(0), h(1), ... (kept exactly; zero beyond the given samples).

        The state-space realisation is the ERA (Ho-Kalman) realisation of h(1), h(2), ... with
        D = h(0) (``ilc_core.pulse.era.era``).

        Parameters
        ----------
        h : sequence of float
            Markov parameters [output units / input units], at least one sample, not all zero.
        sample_time : float
            T [s].
        delay : int
            Extra pure input delay [samples] in front of h, >= 0.
        order : int, optional
            ERA state order; None picks the smallest order <= 40 whose realisation reproduces h to
            1e-6 relative (ModelError when none does: then give the order).
        """
        T, delay = check_sample_time(sample_time), check_delay(delay)
        h = _real_array("h", h)
        if h.ndim != 1 or h.size == 0 or not np.all(np.isfinite(h)):
            raise ModelError("h", f"expected a non-empty 1-D sequence of finite numbers, got shape {h.shape}")
        if not np.any(h):
            raise ModelError("h", "all samples are zero: the output would not depend on the input")
        if order is not None and (isinstance(order, bool) or not isinstance(order, numbers.Integral) or order < 1):
            raise ModelError("order", f"expected a positive integer (ERA state order) or None, got {order!r}")
        A, B, C, fit = _era_realisation(h, order)
        A, B, C, D = _with_delay(A, B, C, float(h[0]), delay)
        return cls(A, B, C, D, T, markov=np.concatenate([np.zeros(delay), h]), realisation_fit=fit)

    # --- structure ---------------------------------------------------------------------------
    @property
    def order(self) -> int:
        """Number of states n (delay states included)."""
        return self.A.shape[0]

    @property
    def relative_degree(self) -> int:
        """m: index of the first nonzero Markov parameter [samples], delay included."""
        return self._relative_degree

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (of the realisation for impulse-response models), sorted."""
        return np.sort_complex(np.linalg.eigvals(self.A).astype(complex))

    def zeros(self) -> np.ndarray:
        """Finite invariant zeros of (A, B, C, D), sorted (the transmission zeros for a minimal realisation).

        They are the finite generalised eigenvalues of the Rosenbrock pencil [[A - zI, B], [C, D]],
        whose determinant det(zI - A) P(z) has degree n - m: the n - m most finite ones are kept.
        """
        n, count = self.order, self.order - self.relative_degree
        if count <= 0:
            return np.zeros(0, dtype=complex)
        pencil = np.block([[self.A, self.B], [self.C, np.array([[self.D]])]])
        mass = np.zeros((n + 1, n + 1))
        mass[:n, :n] = np.eye(n)
        (alpha, beta) = eig(pencil, mass, right=False, homogeneous_eigvals=True)
        finiteness = np.abs(beta) / np.maximum(np.hypot(np.abs(alpha), np.abs(beta)), 1e-300)
        keep = np.argsort(-finiteness, kind="stable")[:count]
        return np.sort_complex(alpha[keep] / beta[keep])

    @property
    def is_stable(self) -> bool:
        """All poles strictly inside the unit circle."""
        return bool(np.all(np.abs(self.poles()) < 1.0))

    @property
    def dc_gain(self) -> float:
        """P(1) [output units / input units]; inf for a pole at z = 1."""
        value = self.frequency_response(0.0)[0]
        return float(value.real) if np.isfinite(value) else math.inf

    # --- responses ---------------------------------------------------------------------------
    def impulse_response(self, n: int) -> np.ndarray:
        """h(0..n-1): D, C B, C A B, ... (the exact ``markov``, zero-padded, when given)."""
        n = int(n)
        h = np.zeros(n)
        if self.markov is not None:
            k = min(n, self.markov.size)
            h[:k] = self.markov[:k]
            return h
        if n:
            h[0] = self.D
        x = self.B[:, 0].copy()
        for k in range(1, n):
            h[k] = self.C[0] @ x
            x = self.A @ x
        return h

    def frequency_response(self, theta) -> np.ndarray:
        """P(e^{j theta}) = C (e^{j theta} I - A)^{-1} B + D at theta [rad/sample] (complex; inf at a pole).

        For impulse-response models the exact sum_i h(i) e^{-j theta i} of the given samples.
        """
        theta = np.atleast_1d(np.asarray(theta, dtype=np.float64))
        if not np.all(np.isfinite(theta)):
            raise ModelError("theta", "frequencies must be finite [rad/sample]")
        if self.markov is not None:
            return _fir_response(self.markov, theta)
        z = np.exp(1j * theta)
        if self.order == 0:
            return np.full(theta.shape, complex(self.D))
        out = np.empty(theta.shape, dtype=complex)
        for i, zi in enumerate(z):
            try:
                out[i] = (self.C @ np.linalg.solve(zi * np.eye(self.order) - self.A, self.B))[0, 0] + self.D
            except np.linalg.LinAlgError:
                out[i] = complex(math.inf, 0.0)
        return out

    def simulate(self, u, x0=None) -> np.ndarray:
        """Output y(0..N-1) for the input u(0..N-1) from x(0) = x0 (None: zero state).

        Parameters
        ----------
        u : array_like, shape (N,)
            Input [input units].
        x0 : array_like, shape (n,), optional
            Initial state; not available for impulse-response models (they have no state of their own).
        """
        u = _real_array("u", u)
        if u.ndim != 1 or not np.all(np.isfinite(u)):
            raise ModelError("u", f"expected a 1-D finite input sequence, got shape {u.shape}")
        if self.markov is not None:
            if x0 is not None:
                raise ModelError("x0", "an impulse-response model starts at rest; pass x0=None")
            return toeplitz_matvec(self.impulse_response(u.size), u)
        x = np.zeros(self.order) if x0 is None else _real_array("x0", x0)
        if x.shape != (self.order,) or not np.all(np.isfinite(x)):
            raise ModelError("x0", f"expected {self.order} finite numbers (the initial state), got shape {x.shape}")
        A, b, c, d = self.A, self.B[:, 0], self.C[0], self.D
        y = np.empty(u.size)
        for k, uk in enumerate(u):
            y[k] = c @ x + d * uk
            x = A @ x + b * uk
        return y

    def aligned_state_space(self) -> StateSpace:
        """Realisation of the aligned response p(i) = h(i + m): C' = C A^m, D' = C A^(m-1) B (m >= 1)."""
        m = self.relative_degree
        if m == 0:
            return StateSpace(self.A, self.B, self.C, self.D)
        Am1 = np.linalg.matrix_power(self.A, m - 1)
        return StateSpace(self.A, self.B, self.C @ Am1 @ self.A, float((self.C @ Am1 @ self.B)[0, 0]))

    def lifted(self, n_samples: int) -> LiftedLTI:
        """The lifted N x N model (Bristow eq. 3) with its aligned StateSpace; exact h for impulse-response models."""
        m = self.relative_degree
        if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral) or n_samples <= m:
            raise ModelError("n_samples", f"a trial needs more samples than the relative degree {m}, got {n_samples!r}")
        n = int(n_samples)
        return LiftedLTI(self.impulse_response(n + m), n, m, self.sample_time, self.aligned_state_space())

    def __repr__(self) -> str:
        kind = "impulse response" if self.markov is not None else "state space"
        return (f"DiscreteLTI({kind}, order={self.order}, relative_degree={self.relative_degree}, "
                f"sample_time={self.sample_time!r})")

    def _find_relative_degree(self) -> int:
        if self.markov is not None:
            try:
                return relative_degree_of(self.markov)
            except ValueError:
                raise ModelError("markov", "all samples are zero: the output would not depend on the input") from None
        if self.D != 0.0:
            return 0
        row, b = self.C[0].copy(), self.B[:, 0]  # row = C A^(k-1)
        for k in range(1, self.order + 1):
            if abs(row @ b) > MARKOV_RTOL * np.linalg.norm(row) * np.linalg.norm(b):
                return k
            row = row @ self.A
        raise ModelError("model", "D = 0 and C A^(k-1) B = 0 for k = 1..n: the output does not depend on the input")


# --- helpers -----------------------------------------------------------------------------------
def check_sample_time(value) -> float:
    """``value`` as a finite sample time > 0 [s] or ModelError('sample_time')."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise ModelError("sample_time", f"expected a finite number > 0 [s], got {value!r}")
    return float(value)


def check_delay(value) -> int:
    """``value`` as a non-negative integer number of samples or ModelError('delay')."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ModelError("delay", f"expected a non-negative integer [samples], got {value!r}")
    return int(value)


def _domain(value) -> str:
    if value not in DOMAINS:
        raise ModelError("domain", f"expected one of {', '.join(DOMAINS)}, got {value!r}")
    return value


def _has_bool(value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return True
    return isinstance(value, (list, tuple)) and any(_has_bool(v) for v in value)


def _real_array(key: str, value) -> np.ndarray:
    """``value`` as a float64 array, or ModelError naming ``key`` (text, booleans, ragged rows)."""
    if isinstance(value, str) or _has_bool(value) or (isinstance(value, np.ndarray) and value.dtype == bool):
        raise ModelError(key, f"expected numbers, got {value!r}")
    try:
        return np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(key, f"expected numbers (rows of equal length), got {value!r}") from None


def _frozen(key: str, value, ndim: int) -> np.ndarray:
    arr = _real_array(key, value)
    if arr.ndim != ndim:
        raise ModelError(key, f"expected a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(key, "entries must be finite (no NaN or inf)")
    arr.setflags(write=False)
    return arr


def _finite_number(key: str, value) -> float:
    arr = _real_array(key, value)
    if arr.size != 1 or not np.isfinite(arr).all():
        raise ModelError(key, f"expected one finite number, got {value!r}")
    return float(arr.reshape(()))


def _coefficients(key: str, value) -> np.ndarray:
    arr = np.atleast_1d(_real_array(key, value))
    if arr.ndim != 1 or arr.size == 0:
        raise ModelError(key, f"expected a non-empty list of numbers (highest power first), got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(key, f"coefficients must be finite, got {arr.tolist()}")
    return arr


def _vector(key: str, value, shape: tuple[int, int]) -> np.ndarray:
    """``value`` of ``shape`` (or the flat list of its numbers) as a finite array of that shape."""
    arr = _real_array(key, value)
    n = shape[0] * shape[1]
    if arr.shape not in (shape, (n,)):
        raise ModelError(key, f"expected shape {shape} or a flat list of {n} numbers (SISO, {n} states), "
                              f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(key, "entries must be finite (no NaN or inf)")
    return arr.reshape(shape)


def _with_delay(A, B, C, D: float, delay: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, B, C, D) behind a shift register of ``delay`` samples: the plant sees u(k - delay).

    State [x; s_1 .. s_d]: s_1(k+1) = u(k), s_(i+1)(k+1) = s_i(k), x(k+1) = A x + B s_d, y = C x + D s_d.
    """
    A, B, C = np.asarray(A, float), np.asarray(B, float).reshape(-1, 1), np.asarray(C, float).reshape(1, -1)
    if delay == 0:
        return A, B, C, D
    n, d = A.shape[0], delay
    Ad = np.zeros((n + d, n + d))
    Ad[:n, :n] = A
    Ad[:n, n + d - 1] = B[:, 0]
    Ad[np.arange(n + 1, n + d), np.arange(n, n + d - 1)] = 1.0
    Bd = np.zeros((n + d, 1))
    Bd[n, 0] = 1.0
    Cd = np.zeros((1, n + d))
    Cd[0, :n] = C[0]
    Cd[0, n + d - 1] = D
    return Ad, Bd, Cd, 0.0


def _balanced(A, B, C) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Similarity x = S x_b with the diagonal power-of-2 S that balances A's rows and columns."""
    if A.shape[0] == 0:
        return A, B, C
    Ab, (scale, _) = matrix_balance(A, permute=False, separate=True)
    return Ab, B / scale[:, None], C * scale[None, :]


def _fir_response(h: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """sum_i h(i) e^{-j theta i}, in blocks of theta so the work array stays near 1e6 entries."""
    i = np.arange(h.size)
    block = max(1, 1_000_000 // h.size)
    return np.concatenate([np.exp(-1j * np.outer(theta[s:s + block], i)) @ h
                           for s in range(0, theta.size, block)]) if theta.size else np.zeros(0, complex)


def _era_realisation(h: np.ndarray, order: int | None):
    """(A, B, C, fit) realising h(1), h(2), ... (D = h(0) apart), fit = ||h - h_hat|| / ||h||.

    h is taken as zero beyond its samples (the exact FIR model), so it is padded with zeros to give
    ERA a Hankel matrix of at least 2 * order + 2 samples.
    """
    tail = h.copy()
    tail[0] = 0.0
    if not np.any(tail):
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), 0.0
    wanted = MAX_REALISATION_ORDER if order is None else int(order)
    y = np.concatenate([tail, np.zeros(max(0, 2 * wanted + 2 - tail.size))])
    scale = np.linalg.norm(y) / np.linalg.norm(h)
    if order is not None:
        try:
            r = era(y, int(order))
        except ValueError:
            raise ModelError("order", f"h has numerical rank below {order}: choose a lower ERA order") from None
        return r.A, r.B.reshape(-1, 1), r.C.reshape(1, -1), r.fit_error * scale
    try:
        first = era(y, 1)
    except ValueError:
        raise ModelError("h", "the first samples' Hankel matrix is zero: h is too sparse to realise") from None
    # Eckart-Young: an order-k realisation within RTOL ||h|| of y has a rank-k Hankel matrix within
    # sqrt(size) RTOL ||h|| of H0 (each sample occurs at most size times), so s[k] must be below that.
    s = first.singular_values
    bound = math.sqrt(s.size) * REALISATION_RTOL * np.linalg.norm(h)
    start = next((k for k in range(1, s.size) if s[k] <= bound), s.size)
    best = (math.inf, 0)
    for k in range(max(start, 1), MAX_REALISATION_ORDER + 1):
        try:
            r = first if k == 1 else era(y, k)
        except ValueError:  # rank of the Hankel matrix reached: higher orders cannot do better
            break
        fit = r.fit_error * scale
        if fit <= REALISATION_RTOL:
            return r.A, r.B.reshape(-1, 1), r.C.reshape(1, -1), fit
        best = min(best, (fit, k))
    why = (f"best: order {best[1]}, fit {best[0]:.3g}" if best[1] else
           f"the Hankel singular values of h stay above {bound:.3g} beyond order {MAX_REALISATION_ORDER}")
    raise ModelError("order", f"no ERA realisation of order <= {MAX_REALISATION_ORDER} reproduces h to "
                              f"{REALISATION_RTOL:g} relative ({why}); give the state order explicitly")
