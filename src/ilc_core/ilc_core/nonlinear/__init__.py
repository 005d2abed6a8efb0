"""Lifted (one-trial) models and inverses of SISO discrete-time systems.

- :class:`Lifting` does the relative-degree shift u(0..N-1-mu) <-> y(mu..N-1) in one place.
- :class:`LiftedMap` is the interface laws use: value, jvp, vjp, dense jacobian.
- :class:`CasadiLiftedModel` lifts a (time-varying, nonlinear, closed-form hybrid) state
  recursion with CasADi (Spiegel eq. 3.8-3.14) and finds the relative degree.
"""

from ilc_core.nonlinear.lifted import CasadiLiftedMap, LiftedMap, LinearLiftedMap
from ilc_core.nonlinear.lifting import Lifting, RelativeDegreeError
from ilc_core.nonlinear.model import CasadiLiftedModel, find_relative_degree

__all__ = [
    "CasadiLiftedMap",
    "CasadiLiftedModel",
    "LiftedMap",
    "Lifting",
    "LinearLiftedMap",
    "RelativeDegreeError",
    "find_relative_degree",
]
