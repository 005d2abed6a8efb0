"""PWA droplet-volume model (Spiegel eq. 2.49-2.58). The dissertation reports no identified
values, so the parameters here are illustrative (a stable flow model, 0 < b_Qd < 1)."""

import numpy as np
import pytest

from sim_plants.ejet.pwa import PwaDropletParams, droplet_from_flow, simulate

T = 5e-5


@pytest.fixture
def params():
    return PwaDropletParams(T, t_c=30 * T, t_r=52 * T, approach=(1.55, -0.6, 2.0e-18), contiguity=(1.4, -0.48, 3.0e-18),
                            b_Qd=0.93, psi0=0.35, psi1=-1.0e-15, volume0=7.5e-15)


@pytest.fixture
def pulse():
    return np.where(np.arange(200) * T < 2e-3, 1150.0**2 - 525.0**2, 0.0)


def test_closed_form_equals_the_piecewise_definition(params, pulse):
    out = simulate(params, pulse)
    Q, V = out["Q"], out["volume"]
    # flow (2.56)/(2.58) with the stage decided by t
    for k in range(pulse.size - 2):
        t = k * T
        a1, a2, b = params.contiguity if params.t_c <= t < params.t_r else params.approach
        assert Q[k + 2] == pytest.approx(a1 * Q[k + 1] + a2 * Q[k] + b * pulse[k], rel=1e-12, abs=1e-30)
    assert np.allclose(np.diff(V), 0.5 * T * (Q[1:] + Q[:-1]), rtol=1e-9, atol=1e-12 * V.max())  # (2.55)
    assert np.allclose(out["droplet"], droplet_from_flow(params, Q), rtol=1e-12, atol=1e-30)


def test_droplet_volume_only_changes_in_contiguity_with_the_reset_first(params, pulse):
    out = simulate(params, pulse)
    Q, V, Vd = out["Q"], out["volume"], out["droplet"]
    kc, kr = 30, 52
    assert np.all(Vd[: kc + 1] == 0.0)  # approach: V_d(t+T) = V_d(t) (2.54)
    assert np.all(np.diff(Vd[kr:]) == 0.0)  # retraction: constant
    jump = Vd[kc + 1] - Vd[kc]
    assert jump == pytest.approx(params.psi0 * V[kc] + params.psi1 + params.b_Qd * 0.5 * T * (Q[kc + 1] + Q[kc]))
    inc = np.diff(Vd)[kc + 1 : kr]
    assert np.allclose(inc, params.b_Qd * 0.5 * T * (Q[kc + 2 : kr + 1] + Q[kc + 1 : kr]))


def test_switching_intervals_are_half_open(params, pulse):
    # moving t_c by less than one sample past a sample instant moves the reset one step later
    later = PwaDropletParams(**{**params.__dict__, "t_c": params.t_c + 0.5 * T})
    a, b = simulate(params, pulse)["droplet"], simulate(later, pulse)["droplet"]
    assert a[31] != 0 and b[31] == 0 and b[32] != 0


def test_retraction_must_follow_contiguity():
    with pytest.raises(ValueError, match="t_r >= t_c"):
        PwaDropletParams(T, t_c=10 * T, t_r=10 * T, approach=(1, 0, 0), contiguity=(1, 0, 0), b_Qd=1, psi0=0, psi1=0)
