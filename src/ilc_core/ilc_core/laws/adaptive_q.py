"""Adaptive time-frequency Q-filter ILC (Bristow & Alleyne, eq. 5, 8-15, Theorem 3).

PD-type learning (eq. 5, 8) through a time-varying Gaussian Q whose bandwidth profile Omega(k)
is adapted every ``dwell`` trials (the dwell time / iteration-scale separation, 15 in the paper)
from the error of the last trial of the dwell window (extraction §3.4 item 4):

    W (12) -> F (13), S (14) -> Omega_{i+1} (15) -> Q_{i+1} (9, 11) -> certificate -> switch.

The new Q is used from the update computed from the trial that triggered the adaptation on
(extraction §3.6 convention). A switch that fails the configured certificate is refused, the
old Q stays in force, and ``message`` says why. Options (SI units; also accepted by
``AdaptiveQConfig.from_options`` with ``_hz`` keys in Hz):

====================  ===========================================================================
omega0                initial constant bandwidth Omega_0 [rad/s]
omega_min, omega_max  clipping range of Omega [rad/s], 0 <= min <= max <= pi/T
width                 M taps per side; default ceil(4 sqrt(ln 4) / (T max(omega_min, omega0/2)))
causal                one-sided (True) or two-sided non-causal (False) Gaussian
dwell                 trials between Q switches (15)
level / level_fraction  c of eq. (13) absolute [error unit^2], or as a fraction of max W of the
                      first adapted error (then frozen)
sten_half_width       N_S of eq. (14) [samples]
smoothing_time        standard deviation of the zero-phase Gaussian L(q) [s]
pseudo_half_width     None = literal WVD (lag over the whole trial); int = pseudo-WVD half-width
sign_at_zero          value of sgn(0) in (15) (-1 explores upward, 0 literal)
certificate           None (auto: "eigenvalue" if causal, else "none") | "none" | "eigenvalue" (eq. 7/10) |
                      "direct" (||A^n||_2 < 1, n = dwell, on the model) | "lyapunov" (Lemma 1:
                      n* = ln kappa / ln(1/gamma) <= dwell; small N only)
====================  ===========================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ilc_core.law import LawError
from ilc_core.laws.pd import PDTypeLaw
from ilc_core.lifted import LiftedLTI
from ilc_core.qfilter import TimeVaryingQ, default_width, validate_bandwidth
from ilc_core.qfilter.adaptation import short_time_error_norm, update_bandwidth
from ilc_core.qfilter.certificates import (
    IterationOperator,
    eigenvalue_margin,
    lyapunov_certificate,
    power_norm,
    spectral_radius,
)
from ilc_core.qfilter.wvd import bounding_function, max_distribution

CERTIFICATES = ("none", "eigenvalue", "direct", "lyapunov")
DENSE_LIMIT = 1500  # largest N for certificates that need dense matrices


@dataclass
class AdaptiveQConfig:
    """Parameters of the adaptive Q (see the module table)."""

    omega0: float = 2 * math.pi * 5.0
    omega_min: float = 2 * math.pi * 5.0
    omega_max: float = 2 * math.pi * 100.0
    width: int | None = None
    causal: bool = True
    dwell: int = 15
    level: float | None = None
    level_fraction: float = 0.05
    sten_half_width: int = 40
    smoothing_time: float = 0.02
    pseudo_half_width: int | None = None
    sign_at_zero: float = -1.0
    certificate: str | None = None  # None: "eigenvalue" for causal Q, "none" for non-causal (no theorem covers it)

    @classmethod
    def from_options(cls, options: dict | None) -> AdaptiveQConfig:
        """Build from a flat options dict; ``*_hz`` keys (omega0_hz, ...) are converted to rad/s."""
        names = {f.name for f in fields(cls)}
        values = {}
        for key, value in (options or {}).items():
            if key.endswith("_hz") and key[:-3] in ("omega0", "omega_min", "omega_max"):
                values[key[:-3]] = 2 * math.pi * float(value)
            elif key in names:
                values[key] = value
        return cls(**values)

    def validated(self, sample_time: float) -> AdaptiveQConfig:
        top = math.pi / sample_time
        if not 0 <= self.omega_min <= self.omega_max <= top * (1 + 1e-12):
            raise LawError(f"bandwidth range Omega_min={self.omega_min:.6g}, Omega_max={self.omega_max:.6g} rad/s "
                           f"must satisfy 0 <= min <= max <= pi/T = {top:.6g}")
        if not self.omega_min <= self.omega0 <= self.omega_max:
            raise LawError(f"initial bandwidth Omega_0={self.omega0:.6g} rad/s outside [Omega_min, Omega_max]")
        if int(self.dwell) < 1:
            raise LawError(f"dwell time must be >= 1 trial, got {self.dwell}")
        certificate = self.certificate or ("eigenvalue" if self.causal else "none")
        if certificate not in CERTIFICATES:
            raise LawError(f"certificate {certificate!r} unknown; choose one of {', '.join(CERTIFICATES)}")
        if self.level is None and not self.level_fraction > 0:
            raise LawError(f"level fraction must be > 0, got {self.level_fraction}")
        width = self.width or default_width(sample_time, max(self.omega_min, 0.5 * self.omega0))
        return AdaptiveQConfig(**{**self.__dict__, "width": int(width), "dwell": int(self.dwell),
                                  "causal": bool(self.causal), "certificate": certificate})


class AdaptiveQLaw(PDTypeLaw):
    """PD-type ILC with the adaptive time-varying Q of eq. (12)-(15) and a dwell time.

    Parameters
    ----------
    reference : array_like
        r, length N.
    model : LiftedLTI
        Control model (alignment, p(0), certificates).
    kp, kd : float
        PD learning gains (eq. 8).
    config : AdaptiveQConfig
    """

    def __init__(self, reference, model: LiftedLTI, kp: float, kd: float, config: AdaptiveQConfig | None = None):
        super().__init__(reference, model, kp, kd)
        self.config = (config or AdaptiveQConfig()).validated(model.sample_time)
        self.name = "adaptive-q" if self.config.causal else "adaptive-q-noncausal"
        if self.config.certificate in ("lyapunov",) or (self.config.certificate == "eigenvalue"
                                                        and not self.config.causal):
            if self.n_samples > DENSE_LIMIT:
                raise LawError(f"certificate {self.config.certificate!r} with this Q needs dense matrices; "
                               f"N={self.n_samples} > {DENSE_LIMIT}")
        self.message = ""
        self._reset_adaptation()

    # --- adaptation state --------------------------------------------------------------------
    def _reset_adaptation(self) -> None:
        n = self.n_samples
        self.omega = np.full(n, float(self.config.omega0))
        self.omega_prev = self.omega.copy()
        self.sten_prev = np.zeros(0)
        self.level = math.nan if self.config.level is None else float(self.config.level)
        self.since_switch = 0
        self.switch_trials = np.zeros(0, dtype=np.int64)
        self.switch_accepted = np.zeros(0, dtype=bool)
        self.switch_certificate = np.zeros(0)
        self.q = self._build_q(self.omega)

    def _build_q(self, omega) -> TimeVaryingQ:
        return TimeVaryingQ(omega, self.model.sample_time, self.config.width, self.config.causal)

    @property
    def switches(self) -> int:
        """Number of accepted Q switches."""
        return int(np.count_nonzero(self.switch_accepted))

    def set_state(self, state: dict) -> None:
        """Load a state; on any error (LawError naming the quantity) the law's state is unchanged."""
        snapshot = self.get_state()
        try:
            super().set_state(state)
        except Exception:
            super().set_state(snapshot)
            raise

    def _extra_state(self) -> dict:
        return {"omega": self.omega, "omega_prev": self.omega_prev, "sten_prev": self.sten_prev,
                "level": self.level, "since_switch": self.since_switch, "switch_trials": self.switch_trials,
                "switch_accepted": self.switch_accepted, "switch_certificate": self.switch_certificate,
                "message": self.message}

    def _load_extra_state(self, state: dict) -> None:
        n = self.n_samples
        if "omega" not in state:
            self._reset_adaptation()
            return
        omega = validate_bandwidth(state["omega"], n, self.model.sample_time)
        omega_prev = validate_bandwidth(state["omega_prev"], n, self.model.sample_time)
        sten_prev = np.asarray(state["sten_prev"], dtype=np.float64).ravel()
        if sten_prev.size not in (0, n):
            raise LawError(f"state sten_prev has {sten_prev.size} samples, expected 0 or {n}")
        trials = np.asarray(state["switch_trials"], dtype=np.int64).ravel()
        accepted = np.asarray(state["switch_accepted"], dtype=bool).ravel()
        cert = np.asarray(state["switch_certificate"], dtype=np.float64).ravel()
        if not trials.size == accepted.size == cert.size:
            raise LawError("state switch history arrays have different lengths")
        q = self._build_q(omega) if not np.array_equal(omega, self.omega) else self.q
        self.omega, self.omega_prev, self.sten_prev, self.q = omega.copy(), omega_prev.copy(), sten_prev.copy(), q
        self.level = float(state["level"])
        self.since_switch = int(state["since_switch"])
        self.switch_trials, self.switch_accepted, self.switch_certificate = trials.copy(), accepted.copy(), cert.copy()
        self.message = str(state.get("message", ""))

    # --- certificates ------------------------------------------------------------------------
    def certify(self, q: TimeVaryingQ) -> tuple[bool, float, str]:
        """(passed, value, description) of the configured certificate for a candidate Q."""
        kind, le0, p0 = self.config.certificate, self.learning_column[0], self.model.markov[0]
        op = IterationOperator(q, self.learning_column, self.model)
        if kind == "none":
            return True, math.nan, "no certificate"
        if kind == "eigenvalue":
            rho = eigenvalue_margin(q.diagonal(), le0, p0) if q.causal else spectral_radius(op.matrix())
            return rho < 1.0, rho, f"spectral radius of Q(I - L_e P) = {rho:.6g} (eq. 7/10)"
        if kind == "direct":
            norm = power_norm(op, self.config.dwell, tol=1e-4)
            return norm < 1.0, norm, f"||A^{self.config.dwell}||_2 = {norm:.6g} on the model"
        try:
            cert = lyapunov_certificate(op.matrix())
        except ValueError as exc:
            return False, math.inf, str(exc)
        nbar = cert.dwell_bound
        return nbar <= self.config.dwell, nbar, (f"Lyapunov gamma={cert.gamma:.6g}, kappa={cert.kappa:.6g}: "
                                                 f"dwell bound {nbar:.6g} vs dwell {self.config.dwell}")

    # --- one adaptation step (eq. 12-15) ------------------------------------------------------
    def propose_bandwidth(self, e_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(Omega_{i+1}, S_i, c) from the aligned error of the last trial of the dwell window."""
        cfg, t = self.config, self.model.sample_time
        level = self.level
        if not math.isfinite(level):
            level = cfg.level_fraction * max_distribution(e_hat, cfg.pseudo_half_width)
        bound = bounding_function(e_hat, level, t, cfg.pseudo_half_width)  # eq. (12)-(13)
        sten = short_time_error_norm(e_hat, cfg.sten_half_width)  # eq. (14)
        first = self.sten_prev.size == 0
        omega_next, _ = update_bandwidth(self.omega, self.omega_prev, sten, self.sten_prev, bound, first=first,
                                         sigma_samples=cfg.smoothing_time / t, omega_min=cfg.omega_min,
                                         omega_max=cfg.omega_max, sign_at_zero=cfg.sign_at_zero)  # eq. (15)
        return omega_next, sten, level

    def _adapt(self, e_hat: np.ndarray) -> None:
        omega_next, sten, level = self.propose_bandwidth(e_hat)
        q_next = self._build_q(omega_next)  # eq. (9), (11)
        passed, value, text = self.certify(q_next)
        self.level = level
        self.switch_trials = np.append(self.switch_trials, self.trial)
        self.switch_accepted = np.append(self.switch_accepted, passed)
        self.switch_certificate = np.append(self.switch_certificate, value)
        if passed:
            self.omega_prev, self.omega, self.sten_prev, self.q = self.omega, omega_next, sten, q_next
            self.message = f"trial {self.trial}: Q switch {self.switches} accepted ({text})"
        else:
            self.message = f"trial {self.trial}: Q switch refused, certificate {self.config.certificate} fails ({text})"

    def _update(self, u, y):
        self.since_switch += 1
        if self.since_switch >= self.config.dwell:
            self._adapt(self.model.align(self.error(y)))
            self.since_switch = 0
        return self.q.apply(self.learning_step(u, y))  # eq. (5)
