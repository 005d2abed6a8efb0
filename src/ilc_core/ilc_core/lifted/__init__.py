"""Lifted (trial-domain) models of SISO LTI systems.

A trial of N samples is a 1-D float64 vector. For a discrete plant with impulse response
h(0), h(1), ... and relative degree m (h(0..m-1) = 0, h(m) != 0), input sample k first
acts on output sample k + m. Bristow eq. (1)-(3) (m = 1) write this as

    y(k) = sum_{tau} p(k - tau) u(tau - 1),   p(i) = h(i + m)   (the *aligned* Markov parameters),

and stack u = [u(0..N-1)] against y = [y(m..N-1+m)] so that the lifted plant is the N x N
lower-triangular Toeplitz matrix P with P[a, b] = p(a - b) (errata of eq. 3: one length N).

The alignment is done here, and only here:

* ``LiftedLTI.align(e)``   trial-indexed signal -> aligned vector, e_hat(k) = e(k + m), with the
  last m entries (outputs beyond the trial) set to zero;
* ``LiftedLTI.apply(u)``   aligned output P u (fast lower-triangular Toeplitz product);
* ``LiftedLTI.simulate(u)`` trial-indexed output y(k) = sum_i h(k - i) u(i) (zero initial state).

Typical use::

    model = LiftedLTI.from_transfer_function(num, den, n_samples)   # descending powers of z
    e_hat = model.align(r - y)         # what a learning law works on
    y_hat = model.apply(u)             # lifted P u, same alignment

``toeplitz_matvec`` / ``toeplitz_rmatvec`` are the O(N log N) products with a lower-triangular
Toeplitz matrix given by its first column; ``StateSpace`` is the aligned realisation used by
Riccati-type solvers (ilc_core.laws.norm_optimal).
"""

from ilc_core.lifted.model import LiftedLTI, StateSpace
from ilc_core.lifted.toeplitz import dense_toeplitz, toeplitz_matvec, toeplitz_rmatvec

__all__ = ["LiftedLTI", "StateSpace", "dense_toeplitz", "toeplitz_matvec", "toeplitz_rmatvec"]
