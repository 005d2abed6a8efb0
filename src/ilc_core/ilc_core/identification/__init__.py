"""Identification of SISO LTI plants from recorded trials (ROS-free).

``estimate_markov(trials, length, regularisation)`` estimates the impulse response by regularised
least squares over all trials (TC-kernel empirical Bayes by default), ``vaf`` scores a prediction
on a held-out trial, ``realise`` turns the Markov parameters into a state-space model through the
project's ERA. Typical use::

    est = estimate_markov([(u0, y0), (u1, y1)], length=200)
    print(vaf(y2, est.predict(u2)))          # % on a trial not used for fitting
    ss = realise(est.h, order=3, sample_time=1e-3)
"""

from ilc_core.identification.markov import (
    MarkovEstimate,
    StateSpaceModel,
    estimate_markov,
    normal_equations,
    realise,
    vaf,
)

__all__ = ["MarkovEstimate", "StateSpaceModel", "estimate_markov", "normal_equations", "realise", "vaf"]
