"""Invert-linearize ILC (ILILC), Spiegel eq. 4.19: L_l = d g^-1 / d y (y_l).

The learning matrix is the Jacobian of a stable lifted inverse evaluated at the measured
output; it is applied as one JVP of the inverse (O(n), no N x N matrix).
"""

from __future__ import annotations

from ilc_core.laws.filtered import LiftedLaw, ZeroPhaseFilter
from ilc_core.nonlinear.lifted import LiftedMap


class IlilcLaw(LiftedLaw):
    """u_l+ = u_l + (d g^-1/d y)(y_l) e_l (eq. 3.7 with 4.19), or inside (5.81).

    Parameters
    ----------
    reference : array_like
        Full-length reference.
    inverse : LiftedMap
        Stable lifted inverse y_l -> u_l (Picard, LTI or PWA stable inversion).
    q_filter, edge :
        Optional filtered form (5.81), see :class:`LiftedLaw`.
    """

    name = "ililc"

    def __init__(self, reference, inverse: LiftedMap, q_filter: ZeroPhaseFilter | None = None, edge: int = 0):
        super().__init__(reference, inverse.lifting, q_filter, edge)
        self.inverse = inverse

    def direction(self, u_l, y_l, e_l):
        return self.inverse.jvp(y_l, e_l)  # eq. 4.19, evaluated at the measured output (A21)
