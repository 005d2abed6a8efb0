"""Identification of SISO LTI plants from recorded trials (ROS-free).

``estimate_markov(trials, length, regularisation)`` estimates the impulse response by regularised
least squares over all trials (TC-kernel empirical Bayes by default), ``vaf`` scores a prediction
on a held-out trial, ``realise`` turns the Markov parameters into a state-space model through the
project's ERA and ``choose_order`` picks its order by the VAF on a held-out trial. Typical use::

    est = estimate_markov([(u0, y0), (u1, y1)], length=200)
    print(vaf(y2, est.predict(u2)))          # % on a trial not used for fitting
    ss = realise(est.h, order=3, sample_time=1e-3)
    n, scores = choose_order(est.h, u2, y2, 1e-3)   # the order by held-out VAF
"""

from ilc_core.identification.markov import (
    MarkovEstimate,
    StateSpaceModel,
    choose_order,
    estimate_markov,
    normal_equations,
    realise,
    vaf,
)

__all__ = ["MarkovEstimate", "StateSpaceModel", "choose_order", "estimate_markov", "normal_equations", "realise", "vaf"]
