"""Markov parameters (impulse response) of a SISO plant from recorded trials; VAF; ERA realisation.

Model of each trial (zero initial state: every trial starts at rest, u(k) = 0 for k < 0)::

    y(k) = sum_{i=0}^{m-1} h(i) u(k - i) + v(k),      v white measurement noise,

stacked over all trials as y = Phi h + v with the Toeplitz regressor Phi[k, i] = u(k - i). The
N x m regressor is never formed: the normal equations R = Phi^T Phi, b = Phi^T y come from FFT
correlations, R being the pre-windowed covariance R[i, j] = r_uu(|i - j|) minus the trial's last
samples (R[i+1, j+1] = R[i, j] - u(N-1-i) u(N-1-j)). Trials may have different lengths; each
needs at least m samples.

Regularisation (Tikhonov):

* a float alpha >= 0: ridge, h = (R + alpha I)^-1 b; 0 is plain least squares (needs R regular).
* ``"auto"``: empirical Bayes with the TC ("tuned/correlated") kernel of Chen, Ohlsson & Ljung,
  "On the estimation of transfer functions, regularizations and Gaussian processes - Revisited",
  Automatica 48(8), 2012: prior h ~ N(0, c K), K[i, j] = lambda^max(i, j) (a stable, smooth impulse
  response decaying like lambda^k); h is the posterior mean h = (R + sigma^2 / c K^-1)^-1 b, and
  (c, lambda, sigma^2) maximise the marginal likelihood of the measured outputs. sigma^2 is
  profiled out analytically, sigma^2 / c and lambda are searched (grid, then Brent), all in m x m
  form: per lambda one symmetric eigendecomposition, O(m^3) (about 15 of them). The noise level is
  learnt from the data, so the weight follows the noise without user tuning; the prior knows that
  a stable response decays, which ridge (an identity prior, however its weight is chosen, e.g. by
  generalised cross-validation) does not. Data that are noise-free to rounding (the regularised
  residual reaches eps y^T y) have their evidence maximum at sigma^2 -> 0, the least-squares limit:
  that is returned (reported as ridge, weight 0) when R is regular.

Dead time: the leading taps that are indistinguishable from zero (|h(i)| <= 3 std(i), the 99.7 %
band of their posterior / least-squares standard deviation) are set to exactly zero, so that the
model's relative degree is the plant's and not 0 by noise (laws shift by it). The run stops at the
first significant tap; when no tap is significant nothing is zeroed.

The state-space realisation (``realise``) reuses the project's ERA (``ilc_core.pulse.era``), whose
convention is strictly proper (y(0) = 0): h(0) goes into D. ``choose_order`` picks the smallest
order whose realisation predicts a held-out trial (nearly) as well as the best one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
from scipy.optimize import minimize_scalar
from scipy.signal import fftconvolve

from ilc_core.lifted import toeplitz_matvec
from ilc_core.pulse.era import era, pulse_response

_EPS = np.finfo(np.float64).eps
# search range of the TC decay: x = log10(1 - lambda), lambda from 0.11 to 0.9999
_DECAY_GRID = np.linspace(-4.0, -0.05, 8)
_RATIO_DECADES = (-16.0, 8.0)  # sigma^2 / c searched over these decades around the largest eigenvalue of F^T R F


@dataclass(frozen=True)
class MarkovEstimate:
    """Estimated impulse response.

    Attributes
    ----------
    h : np.ndarray
        h(0..m-1) [output unit / input unit], leading ``dead_time`` taps exactly zero.
    std : np.ndarray
        Standard deviation of each tap (posterior for tc, least squares / ridge otherwise), same unit.
    method : str
        ``"tc"`` (regularisation="auto") or ``"ridge"`` (a given weight; 0 = least squares).
    hyperparameters : dict
        tc: ``decay`` lambda, ``scale`` c [output unit^2 / input unit^2]; ridge: ``weight`` alpha.
    noise_variance : float
        sigma^2 estimate [output unit^2].
    n_samples : int
        Equations used (samples of all trials).
    dead_time : int
        Leading taps set to zero as not significant [samples].
    """

    h: np.ndarray
    std: np.ndarray
    method: str
    hyperparameters: dict = field(default_factory=dict)
    noise_variance: float = 0.0
    n_samples: int = 0
    dead_time: int = 0

    @property
    def length(self) -> int:
        return int(self.h.size)

    def predict(self, u) -> np.ndarray:
        """y_hat(k) = sum_i h(i) u(k - i) of one trial from rest."""
        return toeplitz_matvec(self.h, u)

    def summary(self) -> dict:
        """{'method', hyperparameters..., 'noise_variance', 'dead_time'} (JSON-ready)."""
        return {"method": self.method, **self.hyperparameters, "noise_variance": self.noise_variance,
                "dead_time": self.dead_time}


@dataclass(frozen=True)
class StateSpaceModel:
    """Discrete realisation x(k+1) = A x + B u, y = C x + D u of an impulse response.

    Attributes
    ----------
    A : (n, n) array;  B : (n, 1) array;  C : (1, n) array;  D : float
    sample_time : float
        T [s].
    hankel_singular_values : np.ndarray
        Of the ERA Hankel matrix (all of them: their fall-off shows the order).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    sample_time: float
    hankel_singular_values: np.ndarray

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    def impulse_response(self, n: int) -> np.ndarray:
        """h(0) = D, h(k) = C A^(k-1) B, k = 1..n-1."""
        h = pulse_response(self.A, self.B[:, 0], self.C[0], n)
        h[0] = self.D
        return h

    def predict(self, u) -> np.ndarray:
        """Output of one trial from rest (zero initial state)."""
        u = np.asarray(u, dtype=np.float64)
        return toeplitz_matvec(self.impulse_response(u.size), u)


# --- validation -----------------------------------------------------------------------------------
def _check_trials(trials, length: int) -> list[tuple[np.ndarray, np.ndarray]]:
    if isinstance(length, bool) or not isinstance(length, int | np.integer) or length < 1:
        raise ValueError(f"length (number of Markov parameters) must be an integer >= 1, got {length!r}")
    trials = list(trials)
    if not trials:
        raise ValueError("no trials given: need at least one (u, y) pair")
    out = []
    for j, pair in enumerate(trials):
        try:
            u, y = (np.asarray(x, dtype=np.float64) for x in pair)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"trial {j}: expected a pair (u, y) of numeric 1-D arrays ({exc})") from exc
        for name, x in (("u", u), ("y", y)):
            if x.ndim != 1:
                raise ValueError(f"trial {j}: {name} must be 1-D, got shape {x.shape}")
            bad = np.flatnonzero(~np.isfinite(x))
            if bad.size:
                raise ValueError(f"trial {j}: {name} has {bad.size} non-finite sample(s), first at k={bad[0]}")
        if u.size != y.size:
            raise ValueError(f"trial {j}: u has {u.size} samples and y {y.size}: they must be equal")
        if u.size < length:
            raise ValueError(f"trial {j} has {u.size} samples, fewer than the {length} Markov parameters "
                             f"asked for (length)")
        out.append((u, y))
    if not any(np.any(u) for u, _ in out):
        raise ValueError("the inputs u are identically zero: the Markov parameters are not identifiable")
    return out


def _regularisation(value):
    if isinstance(value, str):
        if value != "auto":
            raise ValueError(f"regularisation must be 'auto' or a ridge weight >= 0, got {value!r}")
        return value
    try:
        alpha = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"regularisation must be 'auto' or a ridge weight >= 0, got {value!r}") from None
    if not np.isfinite(alpha) or alpha < 0:
        raise ValueError(f"ridge weight must be finite and >= 0, got {alpha}")
    return alpha


# --- normal equations -----------------------------------------------------------------------------
def normal_equations(u, y, length: int) -> tuple[np.ndarray, np.ndarray]:
    """R = Phi^T Phi (m x m) and b = Phi^T y of one trial, Phi[k, i] = u(k - i), in O(N log N + m^2).

    Parameters
    ----------
    u, y : np.ndarray
        Input and output of one trial from rest, N >= m samples.
    length : int
        m.
    """
    n, m = u.size, length
    corr_uu = fftconvolve(u, u[::-1])  # [n-1+d] = sum_t u(t) u(t-d)
    corr_yu = fftconvolve(y, u[::-1])  # [n-1+i] = sum_k y(k) u(k-i)
    b = corr_yu[n - 1:n - 1 + m].copy()
    r = corr_uu[n - 1:n - 1 + m]
    tail = u[::-1][:m]  # u(N-1), u(N-2), ...
    R = np.empty((m, m))
    R[0] = r
    for i in range(m - 1):  # R[i+1, j+1] = R[i, j] - u(N-1-i) u(N-1-j), j >= i
        R[i + 1, i + 1:] = R[i, i:m - 1] - tail[i] * tail[i:m - 1]
    return np.triu(R) + np.triu(R, 1).T, b


def _stacked(trials, length: int) -> tuple[np.ndarray, np.ndarray, float, int]:
    R, b, yy, n = np.zeros((length, length)), np.zeros(length), 0.0, 0
    for u, y in trials:
        Rj, bj = normal_equations(u, y, length)
        R += Rj
        b += bj
        yy += float(y @ y)
        n += y.size
    return R, b, yy, n


# --- ridge ----------------------------------------------------------------------------------------
def _ridge(R, b, yy, n, alpha: float) -> MarkovEstimate:
    m = b.size
    try:
        inverse = scipy.linalg.cho_solve(scipy.linalg.cho_factor(R + alpha * np.eye(m)), np.eye(m))
    except np.linalg.LinAlgError:
        raise ValueError(f"the inputs do not excite all {m} Markov parameters (rank-deficient regressor); "
                         "use regularisation='auto' or a ridge weight > 0") from None
    h = inverse @ b
    sigma2 = float(max(yy - 2 * h @ b + h @ R @ h, 0.0) / max(n - m, 1))
    variance = sigma2 * np.einsum("ij,ji->i", inverse @ R, inverse)  # cov = sigma^2 A R A, A = (R + alpha I)^-1
    return MarkovEstimate(h, np.sqrt(np.maximum(variance, 0.0)), "ridge", {"weight": alpha}, sigma2, n)


# --- TC kernel, empirical Bayes ---------------------------------------------------------------------
def _tc_factor_scales(decay: float, m: int) -> np.ndarray:
    """s with K = U diag(s^2) U^T, U[i, k] = 1 for k >= i: the TC kernel lambda^max(i, j) as a sum of
    independent increments (variance lambda^k (1 - lambda), the last one lambda^(m-1))."""
    powers = decay ** np.arange(m)
    var = powers * (1.0 - decay)
    var[-1] = powers[-1]
    return np.sqrt(var)


class _TcEvidence:
    """-2 log marginal likelihood of the TC prior, sigma^2 profiled out, in m x m form.

    With F = U diag(s) (K = F F^T), M = F^T R F = s (U^T R U) s, z = V^T F^T b (M = V diag(mu) V^T) and
    gamma = sigma^2 / c:  Q = y^T y - sum z^2 / (mu + gamma) (the regularised residual),
    log det(I + c Phi K Phi^T / sigma^2) = sum log(1 + mu / gamma), sigma^2 = Q / N, and
    -2 log L = N log(Q / N) + sum log(1 + mu / gamma) + const.
    The best point seen so far is kept (``best``), so the winner needs no second decomposition.
    """

    def __init__(self, R, b, yy, n):
        self.G = np.cumsum(np.cumsum(R, axis=0), axis=1)  # U^T R U
        self.g = np.cumsum(b)                              # U^T b
        self.yy, self.n = yy, n
        self.floor = max(_EPS * yy, np.finfo(np.float64).tiny)  # Q at rounding level (noise-free data)
        self.best: dict = {"cost": np.inf}

    def residual(self, log_ratio: float, mu, z) -> float:
        """Q(gamma), never below the rounding floor."""
        return max(self.yy - float(np.sum(z * z / (mu + np.exp(log_ratio)))), self.floor)

    def cost(self, log_ratio: float, mu, z) -> float:
        q = self.residual(log_ratio, mu, z)
        return self.n * np.log(q / self.n) + float(np.sum(np.log1p(mu / np.exp(log_ratio))))

    def best_ratio(self, mu, z) -> tuple[float, float]:
        """(log gamma, cost) minimising the cost for one decay: grid in decades, then bounded Brent."""
        top = max(float(mu[-1]), np.finfo(np.float64).tiny)
        grid = np.log(top) + np.log(10.0) * np.arange(_RATIO_DECADES[0], _RATIO_DECADES[1] + 0.5, 1.0)
        costs = [self.cost(t, mu, z) for t in grid]
        i = int(np.argmin(costs))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        res = minimize_scalar(self.cost, bounds=(lo, hi), args=(mu, z), method="bounded",
                              options={"xatol": 1e-3})
        return (float(res.x), float(res.fun)) if res.fun < costs[i] else (float(grid[i]), float(costs[i]))

    def profile(self, x: float) -> float:
        """Cost at decay lambda = 1 - 10^x with the best ratio (one eigendecomposition)."""
        decay = 1.0 - 10.0 ** x
        s = _tc_factor_scales(decay, self.g.size)
        mu, V = np.linalg.eigh(s[:, None] * self.G * s[None, :])
        mu = np.maximum(mu, 0.0)
        z = V.T @ (s * self.g)
        log_ratio, cost = self.best_ratio(mu, z)
        if cost < self.best["cost"]:
            self.best = {"cost": cost, "decay": decay, "log_ratio": log_ratio, "s": s, "mu": mu, "V": V, "z": z}
        return cost


def _tc(R, b, yy, n) -> MarkovEstimate:
    ev = _TcEvidence(R, b, yy, n)
    costs = [ev.profile(x) for x in _DECAY_GRID]
    i = int(np.argmin(costs))
    lo, hi = _DECAY_GRID[max(i - 1, 0)], _DECAY_GRID[min(i + 1, _DECAY_GRID.size - 1)]
    minimize_scalar(ev.profile, bounds=(lo, hi), method="bounded", options={"xatol": 0.05})
    best = ev.best
    if ev.residual(best["log_ratio"], best["mu"], best["z"]) <= ev.floor:
        # noise-free to rounding: the evidence grows without bound as gamma -> 0, whose limit is least squares
        try:
            return _ridge(R, b, yy, n, 0.0)
        except ValueError:
            pass  # R singular: keep the regularised solution at the rounding floor
    gamma = np.exp(best["log_ratio"])
    FV = _upper_sum(best["s"][:, None] * best["V"])  # F V, F = U diag(s)
    h = FV @ (best["z"] / (best["mu"] + gamma))        # posterior mean F (M + gamma I)^-1 F^T b
    sigma2 = ev.residual(best["log_ratio"], best["mu"], best["z"]) / n
    std = np.sqrt(sigma2 * np.sum(FV * FV / (best["mu"] + gamma)[None, :], axis=1))  # sigma^2 F (M + gamma I)^-1 F^T
    return MarkovEstimate(h, std, "tc", {"decay": float(best["decay"]), "scale": float(sigma2 / gamma)},
                          float(sigma2), n)


def _upper_sum(x: np.ndarray) -> np.ndarray:
    """U x with U[i, k] = 1 for k >= i: sums from each row to the last."""
    return np.cumsum(x[::-1], axis=0)[::-1]


def _dead_time(est: MarkovEstimate, band: float = 3.0) -> MarkovEstimate:
    """Zero the leading taps with |h| <= band * std (stopping at the first significant one)."""
    significant = np.flatnonzero(np.abs(est.h) > band * est.std)
    if significant.size == 0 or significant[0] == 0:
        return est
    h = est.h.copy()
    h[: significant[0]] = 0.0
    return replace(est, h=h, dead_time=int(significant[0]))


# --- public API -----------------------------------------------------------------------------------
def estimate_markov(trials, length: int, regularisation="auto") -> MarkovEstimate:
    """Markov parameters h(0..length-1) from recorded trials by regularised least squares.

    Parameters
    ----------
    trials : list of (u, y)
        Input [input unit] and measured output [output unit] of each trial, 1-D, equal length within a
        trial (trials may differ), each trial from rest, at least ``length`` samples.
    length : int
        m, number of Markov parameters.
    regularisation : "auto" or float
        "auto": TC kernel with marginal-likelihood hyperparameters (module docstring); a float:
        ridge weight alpha >= 0 [input unit^2] (0 = plain least squares).

    Raises
    ------
    ValueError
        Bad shapes, non-finite samples, a trial shorter than ``length``, zero input, a bad
        ``regularisation``, or (least squares) inputs that do not excite every parameter.
    """
    trials = _check_trials(trials, length)
    weight = _regularisation(regularisation)
    R, b, yy, n = _stacked(trials, int(length))
    return _dead_time(_tc(R, b, yy, n) if weight == "auto" else _ridge(R, b, yy, n, weight))


def vaf(y, y_hat) -> float:
    """Variance accounted for, 100 (1 - var(y - y_hat) / var(y)) [%]; 100 = perfect, may be negative."""
    y = np.asarray(y, dtype=np.float64)
    y_hat = np.asarray(y_hat, dtype=np.float64)
    if y.shape != y_hat.shape:
        raise ValueError(f"VAF needs y and y_hat of equal shape, got {y.shape} and {y_hat.shape}")
    var = float(np.var(y))
    if not var > 0:
        raise ValueError("VAF is undefined: the measured output has zero variance")
    return 100.0 * (1.0 - float(np.var(y - y_hat)) / var)


def realise(h, order: int, sample_time: float) -> StateSpaceModel:
    """Order-``order`` state-space realisation of h(0..m-1) by ERA (``ilc_core.pulse.era``), D = h(0).

    Parameters
    ----------
    h : array_like
        Markov parameters [output unit / input unit]; ERA uses h(1..), so m >= 2 order + 2.
    order : int
        State dimension n >= 1.
    sample_time : float
        T [s], > 0.
    """
    h = np.asarray(h, dtype=np.float64)
    if h.ndim != 1 or not np.all(np.isfinite(h)):
        raise ValueError("realise needs a finite 1-D impulse response")
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 1:
        raise ValueError(f"order must be an integer >= 1, got {order!r}")
    if not (np.isfinite(sample_time) and sample_time > 0):
        raise ValueError(f"sample_time must be finite and > 0 s, got {sample_time!r}")
    if (h.size - 2) // 2 < order:
        raise ValueError(f"{h.size} Markov parameters are too few for an order-{order} realisation "
                         f"(need at least {2 * order + 2}): raise the length or lower the order")
    try:
        r = era(h, int(order))
    except ValueError:
        raise ValueError(f"the Markov parameters have numerical rank below {order}: lower the order") from None
    return StateSpaceModel(r.A, r.B[:, None].copy(), r.C[None, :].copy(), float(h[0]), float(sample_time),
                           r.singular_values)


def choose_order(h, u, y, sample_time: float, max_order: int = 20, tolerance: float = 0.1) -> tuple[int, dict]:
    """The smallest ERA order whose realisation's VAF on a held-out trial (u, y) is within ``tolerance``
    percentage points of the best order up to ``max_order``.

    Returns
    -------
    (order, {order: VAF [%]}) over the orders tried (those the Markov parameters allow).
    """
    h = np.asarray(h, dtype=np.float64)
    scores = {}
    for n in range(1, min(int(max_order), (h.size - 2) // 2) + 1):
        try:
            scores[n] = vaf(y, realise(h, n, sample_time).predict(u))
        except ValueError:  # rank of the Hankel matrix reached
            break
    if not scores:
        raise ValueError(f"{h.size} Markov parameters are too few for a state-space realisation (need 4)")
    best = max(scores.values())
    return min(n for n, v in scores.items() if v >= best - tolerance), scores

