"""The common interface of simulated plants and of plant setups.

A Plant runs one trial: it takes the feedforward input u (length N), saturates it to its
input limits and, where it has one, its slew-rate limit (the one place where plant-side
saturation happens), and returns the applied
input and the measured output. Its noise comes from its own numpy Generator seeded at
construction, so the same seed gives the same sequence of trials offline and through ROS.

A PlantSetup is a built-in plant's ControlProblem (reference, laws on its control model;
ilc_core.problem) plus its truth plant (optionally with model error).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ilc_core.law import as_trial_vector
from ilc_core.problem import ControlProblem
from sim_plants.trial_loop import run_trials


@dataclass(frozen=True)
class TrialResult:
    """One trial: the input actually applied (after saturation) and the measured output."""

    input: np.ndarray
    output: np.ndarray
    saturated_samples: int = 0


class Plant(ABC):
    """A truth simulation of one process, run trial after trial."""

    name: str = "plant"

    def __init__(self, sample_time: float, n_samples: int, input_limits=(-np.inf, np.inf), seed: int = 0,
                 rate_limit: float | None = None):
        if not sample_time > 0:
            raise ValueError(f"sample_time must be > 0 s, got {sample_time}")
        if rate_limit is not None and not rate_limit > 0:
            raise ValueError(f"rate_limit must be > 0 input units per sample, got {rate_limit}")
        self.sample_time = float(sample_time)
        self.n_samples = int(n_samples)
        self.input_limits = (float(input_limits[0]), float(input_limits[1]))
        self.rate_limit = None if rate_limit is None else float(rate_limit)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def run_trial(self, u) -> TrialResult:
        u = as_trial_vector("input u", u, self.n_samples)
        lo, hi = self.input_limits
        u_applied = np.clip(u, lo, hi)
        if self.rate_limit is not None:
            u_applied = slew_limited(u_applied, self.rate_limit)
        saturated = int(np.count_nonzero(u_applied != u))
        y = np.asarray(self._simulate(u_applied), dtype=np.float64)
        return TrialResult(u_applied, y, saturated)

    @abstractmethod
    def _simulate(self, u: np.ndarray) -> np.ndarray:
        """Output of one trial for the (saturated) input u; may draw noise from self.rng."""


def slew_limited(u: np.ndarray, rate: float) -> np.ndarray:
    """u with |u(k+1) - u(k)| <= rate: each sample moves at most ``rate`` from the applied one before it
    (an actuator's slew limit; the first sample is free)."""
    out = u.copy()
    for k in range(1, out.size):
        out[k] = min(max(out[k], out[k - 1] - rate), out[k - 1] + rate)
    return out


class PlantSetup(ControlProblem):
    """A built-in plant: its control problem (reference, laws) plus a truth simulation."""

    @abstractmethod
    def truth(self, reference: np.ndarray, seed: int = 0, model_error: float | None = None) -> Plant:
        """The truth simulation for trials of the reference's length."""

    def run_experiment(self, law: str, trials: int, seed: int = 0, model_error=None,
                       reference_path=None, options: dict | None = None) -> dict:
        """Offline experiment (sim_plants.trial_loop.run_trials); setups with several axes override it."""
        reference = self.reference(reference_path)
        learner = self.make_law(law, reference, options)
        truth = self.truth(reference, seed=seed, model_error=model_error)
        return run_trials(truth, learner, reference, trials)
