"""Prior-art discrete ILC law of Spiegel Appendix A, eq. A.2 (Jang et al. [13]):

    u+(k) = u(k) + L (gamma1 e(k+1) + gamma0 e(k)),   L = 0.5 (C B)^-1  (A.4)

(Saab [14]: gamma1 = 1, gamma0 = -1; Wang [15]: gamma1 = 1, gamma0 = 0; Sun & Wang [16]:
gamma1 = 1, gamma0 free). It meets the published condition |1 - L gamma1 C B| < 1 (CA.1) yet
diverges on NMP plants, which is the point of the appendix. The last input sample, whose
e(k+1) lies outside the trial, is kept.
"""

from __future__ import annotations

import numpy as np

from ilc_core.law import Law, LawError


class PriorArtLaw(Law):
    """Eq. A.2 with a constant learning gain ``gain`` = L (input units per output unit)."""

    name = "prior-art"

    def __init__(self, reference, gain: float, gamma1: float = 1.0, gamma0: float = 0.0):
        super().__init__(reference)
        if not all(np.isfinite([gain, gamma1, gamma0])):
            raise LawError("prior-art law gains must be finite")
        self.gain, self.gamma1, self.gamma0 = float(gain), float(gamma1), float(gamma0)

    def _update(self, u, y):
        e = self.error(y)
        u_next = u.copy()
        u_next[:-1] += self.gain * (self.gamma1 * e[1:] + self.gamma0 * e[:-1])  # eq. A.2
        return u_next
