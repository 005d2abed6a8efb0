"""Gradient ILC, Spiegel eq. 4.47: u_l+ = u_l + gamma (d g / d u)(u_l)^T e_l.

Applied as one VJP (reverse-mode AD) of the lifted model, O(n) per trial.
"""

from __future__ import annotations

import numpy as np

from ilc_core.law import LawError
from ilc_core.laws.filtered import LiftedLaw, ZeroPhaseFilter
from ilc_core.nonlinear.lifted import LiftedMap


class GradientLaw(LiftedLaw):
    """Gradient descent on e^T e / 2 through the model (eq. 4.46-4.47; in 5.81 via 5.82).

    ``gamma`` is the step size (Ch. 4: 1.1; Ch. 5: 4255), in input^2 / output^2 units.
    """

    name = "gradient"

    def __init__(self, reference, model: LiftedMap, gamma: float, q_filter: ZeroPhaseFilter | None = None,
                 edge: int = 0):
        super().__init__(reference, model.lifting, q_filter, edge)
        if not np.isfinite(gamma) or gamma <= 0:
            raise LawError(f"gradient step gamma must be finite and > 0, got {gamma}")
        self.model, self.gamma = model, float(gamma)

    def direction(self, u_l, y_l, e_l):
        return self.gamma * self.model.vjp(u_l, e_l)  # eq. 4.47
