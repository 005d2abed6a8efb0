"""Learning-free stable inversion (Spiegel Sec. 5.4): u = g^-1(r) every trial."""

from __future__ import annotations

from ilc_core.law import Law, LawError
from ilc_core.nonlinear.lifted import LiftedMap


class StableInversionLaw(Law):
    """Feedforward from the stable inverse of the reference, the same every trial."""

    name = "stable-inversion"

    def __init__(self, reference, inverse: LiftedMap):
        super().__init__(reference)
        if inverse.lifting.n_samples != self.n_samples:
            raise LawError(f"inverse trial length {inverse.lifting.n_samples} differs from the reference's "
                           f"{self.n_samples}")
        self.inverse = inverse
        lift = inverse.lifting
        self._u = lift.full_input(inverse.value(lift.output(self.reference)))

    def initial_input(self):
        return self._u.copy()

    def _update(self, u, y):
        return self._u.copy()
