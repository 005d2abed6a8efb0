"""The common interface of simulated plants and of plant setups.

A Plant runs one trial: it takes the feedforward input u (length N), saturates it to its
input limits (the one place where plant-side saturation happens), and returns the applied
input and the measured output. Its noise comes from its own numpy Generator seeded at
construction, so the same seed gives the same sequence of trials offline and through ROS.

A PlantSetup bundles what an experiment needs: the reference, a truth plant (optionally
with model error), and the learning laws that make sense for it, built on its control model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ilc_core.law import Law, LawError, as_trial_vector


@dataclass(frozen=True)
class TrialResult:
    """One trial: the input actually applied (after saturation) and the measured output."""

    input: np.ndarray
    output: np.ndarray
    saturated_samples: int = 0


class Plant(ABC):
    """A truth simulation of one process, run trial after trial."""

    name: str = "plant"

    def __init__(self, sample_time: float, n_samples: int, input_limits=(-np.inf, np.inf), seed: int = 0):
        if not sample_time > 0:
            raise ValueError(f"sample_time must be > 0 s, got {sample_time}")
        self.sample_time = float(sample_time)
        self.n_samples = int(n_samples)
        self.input_limits = (float(input_limits[0]), float(input_limits[1]))
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def run_trial(self, u) -> TrialResult:
        u = as_trial_vector("input u", u, self.n_samples)
        lo, hi = self.input_limits
        u_applied = np.clip(u, lo, hi)
        saturated = int(np.count_nonzero(u_applied != u))
        y = np.asarray(self._simulate(u_applied), dtype=np.float64)
        return TrialResult(u_applied, y, saturated)

    @abstractmethod
    def _simulate(self, u: np.ndarray) -> np.ndarray:
        """Output of one trial for the (saturated) input u; may draw noise from self.rng."""


class PlantSetup(ABC):
    """What an experiment on one plant needs: reference, truth plant, laws."""

    name: str = "plant"
    laws: tuple[str, ...] = ()
    default_law: str = "none"
    sample_time: float = 1.0

    def reference(self, path=None) -> np.ndarray:
        """The trial reference r (length N); from a .csv/.npy file when ``path`` is given."""
        if path is None:
            return self.default_reference()
        return load_reference(path)

    @abstractmethod
    def default_reference(self) -> np.ndarray:
        """The plant's documented default reference."""

    @abstractmethod
    def truth(self, reference: np.ndarray, seed: int = 0, model_error: float | None = None) -> Plant:
        """The truth simulation for trials of the reference's length."""

    @abstractmethod
    def make_law(self, law: str, reference: np.ndarray, options: dict | None = None) -> Law:
        """A learning law built on this plant's control model."""

    def run_experiment(self, law: str, trials: int, seed: int = 0, model_error=None,
                       reference_path=None, options: dict | None = None) -> dict:
        """Offline experiment (see sim_plants.experiment); setups with several axes override it."""
        from sim_plants.experiment import run_trials

        reference = self.reference(reference_path)
        learner = self.make_law(law, reference, options)
        truth = self.truth(reference, seed=seed, model_error=model_error)
        return run_trials(truth, learner, reference, trials)

    def check_law(self, law: str) -> None:
        if law not in self.laws:
            raise LawError(f"law {law!r} is not available for plant {self.name!r}; "
                           f"choose one of {', '.join(self.laws)}")


def load_reference(path) -> np.ndarray:
    """Read a reference from a 1-D (or one-column) .npy file or a one-column (or last-column) .csv file."""
    path = str(path)
    if path.endswith(".npy"):
        data = np.load(path)
        if data.ndim == 2 and data.shape[1] == 1:
            data = data[:, 0]
        if data.ndim != 1:
            raise ValueError(f"reference in {path} must be 1-D or a single column, got shape {data.shape}")
    elif path.endswith(".csv"):
        data = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        data = data[:, -1]
    else:
        raise ValueError(f"reference file must be .csv or .npy: {path}")
    return as_trial_vector(f"reference from {path}", data)


def check_options(what: str, options: dict, known) -> None:
    """LawError naming the option keys of ``options`` that are not in ``known`` (``what``: plant [law])."""
    unknown = set(options) - set(known)
    if unknown:
        raise LawError(f"unknown {what} option(s) {sorted(unknown)}; known: {sorted(known)}")


def number_option(options: dict, key: str, default, pop: bool = False) -> float:
    """Law option ``key`` as a float (``default`` when absent); LawError naming the key otherwise."""
    value = options.pop(key, default) if pop else options.get(key, default)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise LawError(f"law option {key!r} must be a number, got {value!r}") from None
