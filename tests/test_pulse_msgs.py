"""DesignPulse.Request (the real rosidl message) -> PulseRequest: vertex reshaping and its errors."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_core.pulse.presets import get_preset
from ilc_core.pulse.request import PulseRequestError
from ilc_nodes.pulse_msgs import to_pulse_request


def request(**fields):
    from ilc_msgs.srv import DesignPulse

    req = DesignPulse.Request()
    for k, v in fields.items():
        setattr(req, k, v)
    return req


def preset_vertices():
    p = get_preset("khalate2012")
    return np.asarray(p["vertex_numerators"], float), np.asarray(p["vertex_denominators"], float)


def test_preset_with_its_own_vertices_resolves_like_the_preset():
    vnum, vden = preset_vertices()
    msg = request(method="fir", plant_preset="khalate2012", vertex_count=len(vden),
                  vertex_numerators=vnum.ravel().tolist(), vertex_denominators=vden.ravel().tolist())
    got = to_pulse_request(msg).validate()
    ref = to_pulse_request(request(method="fir", plant_preset="khalate2012")).validate()
    np.testing.assert_array_equal(got.vertex_denominators, ref.vertex_denominators)
    np.testing.assert_array_equal(got.vertex_numerators, ref.vertex_numerators)


def test_vertex_values_that_do_not_fit_vertex_count_are_refused():
    vnum, vden = preset_vertices()
    with pytest.raises(PulseRequestError, match="not a multiple of vertex_count 3"):
        to_pulse_request(request(plant_preset="khalate2012", vertex_count=3,
                                 vertex_numerators=vnum.ravel().tolist(), vertex_denominators=vden.ravel().tolist()))
    with pytest.raises(PulseRequestError, match="expected vertex_count x 5"):
        to_pulse_request(request(numerator=[0.0, 1.0, 0.5, 0.1, 0.0], denominator=[1.0, 0.1, 0.1, 0.1, 0.1],
                                 vertex_count=2, vertex_numerators=[1.0] * 9, vertex_denominators=[1.0] * 10))
    with pytest.raises(PulseRequestError, match="vertex_count is 0"):
        to_pulse_request(request(plant_preset="khalate2012", vertex_denominators=[1.0]))
