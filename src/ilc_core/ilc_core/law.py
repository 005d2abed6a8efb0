"""The common interface of every learning law.

A law is built once from a problem (model, reference, options); heavy one-time work
happens in its constructor. Per trial it maps the applied input and the measured output to
the next input: ``u_next = law.update(u, y)``. Its state is a flat dict of numpy arrays and
scalars so that the learner node can persist it and resume after a restart.

All lifted signals are 1-D float64 arrays holding one trial, samples k = 0..N-1, with the
same length N as the reference. A law that needs a relative-degree shift does it itself.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class LawError(ValueError):
    """Raised for input a law rejects (wrong length, non-finite samples, bad options).

    The law's state is unchanged when this is raised from ``update``.
    """


def as_trial_vector(name: str, values, n: int | None = None) -> np.ndarray:
    """Return ``values`` as a finite 1-D float64 array of length ``n`` or raise LawError."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise LawError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise LawError(f"{name} has {arr.size} samples, expected {n}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise LawError(f"{name} has {bad.size} non-finite sample(s), first at k={bad[0]}")
    return arr


class Law(ABC):
    """Base class of learning laws: validation, rollback on failure, state round trip.

    Subclasses set ``name`` and ``reference`` and implement ``_update`` (and, where they
    carry adaptation state, ``_extra_state`` / ``_load_extra_state``).
    """

    name: str = "law"

    def __init__(self, reference):
        self.reference = as_trial_vector("reference", reference)
        self.trial = 0  # number of updates done so far

    @property
    def n_samples(self) -> int:
        return self.reference.size

    def initial_input(self) -> np.ndarray:
        """Feedforward for the first trial (zeros unless the law knows better)."""
        return np.zeros(self.n_samples)

    def error(self, y) -> np.ndarray:
        """Tracking error e = r - y of one trial (the one sign convention of the project)."""
        return self.reference - y

    def update(self, u, y) -> np.ndarray:
        """Return the input for the next trial from the applied input u and measured output y.

        Raises LawError (state unchanged) for bad input or a non-finite result.
        """
        u = as_trial_vector("input u", u, self.n_samples)
        y = as_trial_vector("output y", y, self.n_samples)
        snapshot = self.get_state()
        try:
            u_next = np.asarray(self._update(u, y), dtype=np.float64)
            if u_next.shape != (self.n_samples,) or not np.all(np.isfinite(u_next)):
                raise LawError(f"{self.name} produced a non-finite or mis-sized input")
        except Exception:
            self.set_state(snapshot)
            raise
        self.trial += 1
        return u_next

    @abstractmethod
    def _update(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Law-specific update; inputs are validated, finite and of length N."""

    # --- state -----------------------------------------------------------------------------
    def get_state(self) -> dict:
        state = {"law": self.name, "trial": self.trial}
        state.update(self._extra_state())
        return {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v) for k, v in state.items()}

    def set_state(self, state: dict) -> None:
        if str(state.get("law", self.name)) != self.name:
            raise LawError(f"state is for law {state.get('law')!r}, not {self.name!r}")
        self.trial = int(state.get("trial", 0))
        self._load_extra_state(state)

    def _extra_state(self) -> dict:
        return {}

    def _load_extra_state(self, state: dict) -> None:
        pass
