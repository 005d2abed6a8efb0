"""A lifted LTI model as a LiftedMap (ilc_core.nonlinear.lifted), with O(N log N) products.

The lifted map of a LiftedLTI takes the lifted input u_l = u(0..M-1) to the lifted output
y_l = y(m..N-1), M = N - m (the shift of ilc_core.nonlinear.Lifting). It is the M x M
lower-triangular Toeplitz matrix of the aligned Markov parameters p(0..M-1) (Bristow eq. 3),
so value, jvp and vjp are one FFT convolution each (the transform of p is computed once):

    y_l = T u_l,      jvp(v) = T v,      vjp(w) = T^T w = J T J w   (J reverses the samples).

Laws written for lifted maps (GradientLaw, NewtonLaw, ...) then run on any LTI model without
an N x N matrix.
"""

from __future__ import annotations

import numpy as np
from scipy import fft

from ilc_core.lifted.model import LiftedLTI
from ilc_core.lifted.toeplitz import dense_toeplitz
from ilc_core.nonlinear.lifted import LiftedMap
from ilc_core.nonlinear.lifting import Lifting


class ToeplitzLiftedMap(LiftedMap):
    """u_l -> y_l of a LiftedLTI (linear, zero initial state) with FFT products.

    Parameters
    ----------
    model : LiftedLTI
        The lifted plant; its relative degree m sets the lifting (M = N - m).
    name : str
        Used in error messages.
    """

    def __init__(self, model: LiftedLTI, name: str = "lifted LTI model"):
        super().__init__(Lifting(model.n_samples, model.relative_degree))
        self.name = name
        self.column = np.array(model.markov[: self.size], dtype=np.float64)  # p(0..M-1)
        self._length = fft.next_fast_len(2 * self.size - 1, real=True)
        self._spectrum = fft.rfft(self.column, self._length)

    def _product(self, x: np.ndarray) -> np.ndarray:
        """T x by one zero-padded FFT convolution, O(M log M)."""
        return fft.irfft(self._spectrum * fft.rfft(x, self._length), self._length)[: self.size]

    def _value(self, x):
        return self._product(x)

    def _jvp(self, x, v):
        return self._product(v)

    def _vjp(self, x, w):
        return self._product(w[::-1])[::-1]

    def _jacobian(self, x):
        return dense_toeplitz(self.column, self.size)
