"""Newton ILC (NILC), Spiegel eq. 3.15: L_l = (d g / d u (u_l))^-1.

Dense by nature: the model's N x N Jacobian is built and inverted every trial with a plain
inverse (no pseudo-inverse, no regularisation: the dissertation uses none, extraction A40),
so NMP models blow up exactly as in Ch. 4. ``last_condition`` keeps the 2-norm condition
number of the last Jacobian for diagnosis.
"""

from __future__ import annotations

import numpy as np

from ilc_core.laws.filtered import LiftedLaw, ZeroPhaseFilter
from ilc_core.nonlinear.lifted import LiftedMap


class NewtonLaw(LiftedLaw):
    """u_l+ = u_l + J(u_l)^-1 e_l (eq. 3.7 with 3.15)."""

    name = "newton"

    def __init__(self, reference, model: LiftedMap, q_filter: ZeroPhaseFilter | None = None, edge: int = 0,
                 track_condition: bool = True):
        super().__init__(reference, model.lifting, q_filter, edge)
        self.model, self.track_condition = model, bool(track_condition)
        self.last_condition = float("nan")

    def direction(self, u_l, y_l, e_l):
        J = self.model.jacobian(u_l)
        if self.track_condition:
            self.last_condition = float(np.linalg.cond(J))
        with np.errstate(all="ignore"):
            return np.linalg.inv(J) @ e_l  # eq. 3.15; non-finite results are refused by Law.update
