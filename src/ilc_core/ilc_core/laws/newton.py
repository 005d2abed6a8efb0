"""Newton ILC (NILC), Spiegel eq. 3.15: L_l = (d g / d u (u_l))^-1.

Dense by nature: the model's N x N Jacobian is built and inverted every trial with a plain
inverse (no pseudo-inverse, no regularisation: the dissertation uses none, extraction A40),
so NMP models blow up exactly as in Ch. 4. ``solver="triangular"`` uses forward
substitution instead, exact for the lower-triangular Jacobian of a causal model and O(N^2)
instead of O(N^3), with no regularisation either. ``last_condition`` keeps the 2-norm
condition number of the last Jacobian for diagnosis.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ilc_core.law import LawError
from ilc_core.laws.filtered import LiftedLaw, ZeroPhaseFilter
from ilc_core.nonlinear.lifted import LiftedMap


class NewtonLaw(LiftedLaw):
    """u_l+ = u_l + J(u_l)^-1 e_l (eq. 3.7 with 3.15)."""

    name = "newton"

    def __init__(self, reference, model: LiftedMap, q_filter: ZeroPhaseFilter | None = None, edge: int = 0,
                 track_condition: bool = True, solver: str = "inverse"):
        super().__init__(reference, model.lifting, q_filter, edge)
        if solver not in ("inverse", "triangular"):
            raise LawError(f"Newton solver must be 'inverse' or 'triangular', got {solver!r}")
        self.model, self.track_condition, self.solver = model, bool(track_condition), solver
        self.last_condition = float("nan")

    def direction(self, u_l, y_l, e_l):
        J = self.model.jacobian(u_l)
        if self.track_condition:
            self.last_condition = float(np.linalg.cond(J))
        with np.errstate(all="ignore"):  # non-finite results are refused by Law.update
            if self.solver == "triangular":
                return sla.solve_triangular(J, e_l, lower=True, check_finite=False)
            return np.linalg.inv(J) @ e_l  # eq. 3.15 (A40)
