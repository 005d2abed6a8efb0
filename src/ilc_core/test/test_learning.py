"""ilc_core's own tests (colcon test): a law learns on its lifted model; an LTI model's poles and gain."""

import numpy as np

from ilc_core.laws.norm_optimal import NormOptimalLaw
from ilc_core.lifted.model import LiftedLTI
from ilc_core.lti.system import DiscreteLTI


def test_norm_optimal_ilc_error_falls_every_trial_on_its_own_model():
    """Trials 0-3 (after that the error sits at the floor of the unreachable first sample)."""
    n = 200
    model = LiftedLTI.from_transfer_function([0.0, 0.1], [1.0, -0.9], n, 1e-3)  # first-order lag, DC gain 1
    r = np.sin(np.linspace(0, np.pi, n)) ** 2
    law = NormOptimalLaw(r, model, 1.0, 0.0, 1e-3)
    u, errors = law.initial_input(), []
    for _ in range(4):
        y = model.apply(u)
        errors.append(np.linalg.norm(r - y))
        u = law.update(u, y)
    assert all(b < a for a, b in zip(errors, errors[1:])) and errors[-1] < 1e-3 * errors[0]


def test_lti_model_poles_and_dc_gain():
    sys = DiscreteLTI.from_transfer_function([0.1], [1.0, -0.9], 1e-3)
    assert np.allclose(sys.poles(), [0.9]) and np.isclose(sys.dc_gain, 1.0)
