"""Stable inversion: bounded, non-causal inverses of models with unstable zero dynamics.

- :mod:`~ilc_core.inversion.decouple`: stable/unstable decoupling by ordered real Schur
  form + Sylvester equation (extraction A18), shared by every inverse.
- :mod:`~ilc_core.inversion.lti`: LTI stable inversion (Spiegel eq. 4.38-4.42).
- :mod:`~ilc_core.inversion.picard`: nonlinear stable inversion by finite-horizon Picard
  iteration (eq. 4.21, 4.43-4.45, Procedure 4.1).
- ``pwa``: PWA stable inversion (Cor. 5.2.1, Thm 5.3/5.4), owned by the printhead work.

Every inverse is a :class:`ilc_core.nonlinear.LiftedMap` from the lifted output y(mu..n-1)
to the lifted input u(0..n-1-mu).
"""

from ilc_core.inversion.decouple import Dichotomy, InversionError, dichotomy
from ilc_core.inversion.lti import LtiStableInverse, lti_inverse_system
from ilc_core.inversion.picard import PicardStableInverse

__all__ = ["Dichotomy", "InversionError", "LtiStableInverse", "PicardStableInverse", "dichotomy",
           "lti_inverse_system"]
