"""The relative-degree shift between full-length trial signals and lifted vectors.

Trials hold n samples k = 0..n-1 (the Law convention; Spiegel's N is n-1). With relative
degree mu, input u(k) first acts on y(k+mu), so the lifted vectors are (eq. 3.9, 3.10, 3.13)

    u_l = [u(0), ..., u(n-1-mu)],   y_l = [y(mu), ..., y(n-1)],   both of length M = n - mu.

This class is the only place where that shift is done.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_core.law import LawError


class RelativeDegreeError(LawError):
    """The relative degree of a model could not be found or is out of range."""


@dataclass(frozen=True)
class Lifting:
    """Shift of one trial of ``n_samples`` samples for relative degree ``mu``."""

    n_samples: int
    mu: int

    def __post_init__(self):
        if not 0 <= self.mu < self.n_samples:
            raise RelativeDegreeError(f"relative degree {self.mu} out of range for a trial of {self.n_samples} samples")

    @property
    def size(self) -> int:
        """Lifted length M = n - mu."""
        return self.n_samples - self.mu

    def input(self, u) -> np.ndarray:
        """Lifted input u(0..n-1-mu) of a full-length input (a copy)."""
        return np.array(u[: self.size], dtype=np.float64)

    def output(self, y) -> np.ndarray:
        """Lifted output y(mu..n-1) of a full-length output or reference (a copy)."""
        return np.array(y[self.mu :], dtype=np.float64)

    def full_input(self, u_lifted, tail=None) -> np.ndarray:
        """Full-length input from a lifted one; the last mu samples (which cannot act on
        this trial's output) are ``tail`` (default 0)."""
        out = np.zeros(self.n_samples)
        out[: self.size] = u_lifted
        if tail is not None:
            out[self.size :] = np.asarray(tail, dtype=np.float64)[-self.mu :] if self.mu else []
        return out

    def full_output(self, y_lifted, head=None) -> np.ndarray:
        """Full-length output from a lifted one; the first mu samples are ``head`` (default 0)."""
        out = np.zeros(self.n_samples)
        out[self.mu :] = y_lifted
        if head is not None and self.mu:
            out[: self.mu] = np.asarray(head, dtype=np.float64)[: self.mu]
        return out
