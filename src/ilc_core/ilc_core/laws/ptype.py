"""P-type ILC on the lifted error: u_{j+1} = u_j + L e_j, with the relative-degree shift.

With relative degree mu, input sample k acts on output sample k + mu, so
u_{j+1}(k) = u_j(k) + gain * e_j(k + mu) for k <= N-1-mu; the last mu inputs keep their
value (they cannot influence this trial's output). Bristow eq. (5) with L = kp; Spiegel
eq. (5.85) for mu = 1.
"""

import numpy as np

from ilc_core.law import Law, LawError


class PTypeLaw(Law):
    name = "ptype"

    def __init__(self, reference, gain: float, relative_degree: int = 1):
        super().__init__(reference)
        if not np.isfinite(gain):
            raise LawError(f"P-type gain must be finite, got {gain}")
        if not 0 <= relative_degree < self.n_samples:
            raise LawError(f"relative degree {relative_degree} out of range for N={self.n_samples}")
        self.gain = float(gain)
        self.mu = int(relative_degree)

    def _update(self, u, y):
        e = self.error(y)
        u_next = u.copy()
        u_next[: self.n_samples - self.mu] += self.gain * e[self.mu :]
        return u_next
