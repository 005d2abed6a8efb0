"""Divergence guard of a learner (ROS-free): best feedforward, hold/rollback, convergence.

The supervisor watches one error figure per trial (the learner uses the NRMSE of e = r - y)
and decides, before the law is updated, whether the learner keeps learning, holds its
feedforward (``~/hold``), or rolls back to the best feedforward seen so far because the error
grew for ``patience`` trials in a row and is more than ``growth_tolerance`` above the best.
A divergence latches until ``reset()``. State codes are those of ilc_msgs/LearningStatus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STATE_LEARNING = 0
STATE_CONVERGED = 1
STATE_DIVERGING = 2
STATE_HELD = 3
STATE_NAMES = {STATE_LEARNING: "learning", STATE_CONVERGED: "converged",
               STATE_DIVERGING: "diverging", STATE_HELD: "held"}


@dataclass
class Decision:
    """What to do after one trial.

    learn: update the law; feedforward: the input to apply instead of the law's (None = keep
    the current one when not learning); state: a STATE_* code; message: why.
    """

    state: int
    learn: bool
    feedforward: np.ndarray | None = None
    message: str = ""


class Supervisor:
    """Divergence guard and convergence detector over a sequence of per-trial errors."""

    def __init__(self, patience: int = 3, growth_tolerance: float = 0.05,
                 converge_tolerance: float = 1e-3, converge_patience: int = 3, enabled: bool = True):
        if patience < 1 or converge_patience < 1:
            raise ValueError("patience and converge_patience must be >= 1")
        if not (growth_tolerance >= 0 and converge_tolerance >= 0):
            raise ValueError("tolerances must be >= 0")
        self.patience = int(patience)
        self.growth_tolerance = float(growth_tolerance)
        self.converge_tolerance = float(converge_tolerance)
        self.converge_patience = int(converge_patience)
        self.enabled = bool(enabled)
        self.reset()

    def reset(self) -> None:
        """Forget the history, the best feedforward, a latched divergence and a hold."""
        self.best_error = math.inf
        self.best_trial = -1
        self.best_input: np.ndarray | None = None
        self.previous_error = math.nan
        self.growth_streak = 0
        self.flat_streak = 0
        self.diverged = False
        self.held = False

    def hold(self, on: bool) -> None:
        self.held = bool(on)

    def observe(self, trial: int, applied_input, error: float) -> Decision:
        """Record the error of ``trial`` (run with ``applied_input``) and decide what to do."""
        error = float(error)
        if not math.isfinite(error) or error < 0:
            raise ValueError(f"error figure must be finite and >= 0, got {error}")
        applied_input = np.asarray(applied_input, dtype=np.float64)
        if error < self.best_error:
            self.best_error, self.best_trial, self.best_input = error, int(trial), applied_input.copy()
        prev = self.previous_error
        self.previous_error = error
        if math.isfinite(prev):
            self.growth_streak = self.growth_streak + 1 if error > prev else 0
            flat = abs(prev - error) <= self.converge_tolerance * max(prev, 1e-300)
            self.flat_streak = self.flat_streak + 1 if flat else 0

        if self.enabled and not self.diverged and self.growth_streak >= self.patience \
                and error > self.best_error * (1 + self.growth_tolerance):
            self.diverged = True
            return Decision(STATE_DIVERGING, False, self.best_input.copy(),
                            f"error grew for {self.growth_streak} trials (now {error:.4g}, best {self.best_error:.4g}"
                            f" at trial {self.best_trial}); rolled back to the best feedforward and holding")
        if self.diverged:
            return Decision(STATE_DIVERGING, False, self.best_input.copy(),
                            f"diverged earlier; holding the best feedforward (trial {self.best_trial}) until reset")
        if self.held:
            return Decision(STATE_HELD, False, None, "learning held (~/hold)")
        if self.flat_streak >= self.converge_patience:
            return Decision(STATE_CONVERGED, True, None,
                            f"error changed by <= {self.converge_tolerance:g} relative for {self.flat_streak} trials")
        return Decision(STATE_LEARNING, True, None, "")

    # --- state (flat dict of arrays/scalars, for ilc_core.persist) ----------------------
    def get_state(self, prefix: str = "supervisor_") -> dict:
        state = {"best_error": self.best_error, "best_trial": self.best_trial,
                 "previous_error": self.previous_error, "growth_streak": self.growth_streak,
                 "flat_streak": self.flat_streak, "diverged": self.diverged, "held": self.held}
        if self.best_input is not None:
            state["best_input"] = self.best_input.copy()
        return {prefix + k: v for k, v in state.items()}

    def set_state(self, state: dict, prefix: str = "supervisor_", n: int | None = None) -> None:
        """Load a state written by ``get_state``; ``n``: the trial length best_input must have.

        Raises ValueError naming the field when a value is missing, of the wrong kind or out of
        range (the supervisor is then reset, never half loaded).
        """
        s = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
        self.reset()
        if not s:
            return
        try:
            self._load(s, n)
        except ValueError:
            self.reset()
            raise

    def _load(self, s: dict, n: int | None) -> None:
        missing = sorted({"best_error", "best_trial", "previous_error", "growth_streak", "flat_streak",
                          "diverged", "held"} - set(s))
        if missing:
            raise ValueError(f"supervisor state lacks {', '.join(missing)}")
        self.best_trial = _count(s, "best_trial", lowest=-1)
        self.best_error = _number(s, "best_error", allow_inf=self.best_trial == -1)
        previous = _number(s, "previous_error", allow_nan=True)
        self.previous_error = previous
        self.growth_streak = _count(s, "growth_streak")
        self.flat_streak = _count(s, "flat_streak")
        self.diverged = _flag(s, "diverged")
        self.held = _flag(s, "held")
        if "best_input" in s:
            best = np.asarray(s["best_input"])
            if best.dtype.kind not in "fi" or best.ndim != 1 or (n is not None and best.size != n):
                raise ValueError(f"best_input must be {n if n is not None else 'N'} numbers, got {best.dtype} "
                                 f"shape {best.shape}")
            if not np.all(np.isfinite(best)):
                raise ValueError("best_input has non-finite samples")
            self.best_input = best.astype(np.float64)
        if (self.best_input is None) != (self.best_trial == -1) or (self.diverged and self.best_input is None):
            raise ValueError("best_trial, best_input and diverged disagree (a best trial needs its input)")


def _number(s: dict, key: str, allow_inf: bool = False, allow_nan: bool = False) -> float:
    """A float field >= 0 (inf / NaN only where allowed), else ValueError naming it."""
    value = s[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key} must be a number, got {type(value).__name__}")
    value = float(value)
    if math.isnan(value) and allow_nan:
        return value
    if not (value >= 0 and (math.isfinite(value) or (allow_inf and value == math.inf))):
        raise ValueError(f"{key} must be finite and >= 0, got {value!r}")
    return value


def _count(s: dict, key: str, lowest: int = 0) -> int:
    value = s[key]
    if isinstance(value, bool) or not isinstance(value, int) or not lowest <= value < 2**31:
        raise ValueError(f"{key} must be an integer in [{lowest}, 2^31), got {value!r}")
    return value


def _flag(s: dict, key: str) -> bool:
    if not isinstance(s[key], bool):
        raise ValueError(f"{key} must be a bool, got {s[key]!r}")
    return s[key]
