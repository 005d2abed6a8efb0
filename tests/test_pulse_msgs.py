"""DesignPulse.Request (the real rosidl message) -> PulseRequest: vertex reshaping and its errors; the Response
fields of DesignPulse.srv against design_pulse's result and the CLI's JSON."""

from __future__ import annotations

import math
import pathlib
import types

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


def srv_response_fields() -> dict:
    """Name -> type of the Response part of ilc_msgs/srv/DesignPulse.srv, read from the file itself."""
    text = (pathlib.Path(__file__).resolve().parents[1] / "src/ilc_msgs/srv/DesignPulse.srv").read_text()
    fields = {}
    for line in text.split("---")[1].splitlines():
        line = line.split("#")[0].strip()
        if line:
            kind, name = line.split()
            fields[name] = kind
    return fields


def blank_response():
    """A plain object with the srv's Response fields at their ROS defaults (fill_response works on any object)."""
    defaults = {"bool": False, "string": "", "float64": 0.0, "float64[]": []}
    return types.SimpleNamespace(**{name: defaults[kind] for name, kind in srv_response_fields().items()})


@pytest.mark.parametrize("fields", [dict(method="fir", reference_order=2), dict(method="robust-common"),
                                    dict(method="nope")])
def test_service_json_equals_offline_json(fields):
    """Every Response field design_pulse returns is declared in DesignPulse.srv and survives fill_response ->
    response_dict unchanged: `ilc pulse request --json` prints what `ilc pulse design --json` prints (null for an
    absent bound, the certificate as an object), for a design, the Theorem 1 refusal and an invalid request."""
    from ilc_core.pulse.request import RESPONSE_FIELDS, PulseRequest, design_pulse
    from ilc_nodes.cli.pulse import response_json
    from ilc_nodes.pulse_msgs import fill_response, response_dict

    assert set(srv_response_fields()) == set(RESPONSE_FIELDS)
    result = design_pulse(PulseRequest(plant_preset="khalate2012", **fields), cache=False)
    msg = fill_response(result, blank_response())
    assert set(vars(msg)) == set(srv_response_fields())
    assert response_dict(msg) == response_json(result)
    assert fields["method"] != "fir" or (math.isnan(msg.gamma_upper) and msg.grid_worst_case > 0)


def test_oversized_message_fields_refused_before_conversion():
    """Issue 13 item 13: string and array bounds are checked on the message itself, before anything is copied,
    and the reason never quotes the oversized value."""
    cases = [(dict(method="nominal", plant_preset="p" * 1_000_000), "plant_preset has 1000000 characters"),
             (dict(method="nominal", plant_preset="khalate2012", reference=[0.0] * 200_000),
              "reference has 200000 samples; at most 100000"),
             (dict(method="nominal", plant_preset="khalate2012", vertex_count=1000, vertex_numerators=[0.0] * 10,
                   vertex_denominators=[1.0] * 10), "vertex_count is 1000; at most 16"),
             (dict(method="nominal", numerator=[0.0] * 30, denominator=[1.0] * 30, sample_time=1e-6),
              "numerator has 30 coefficients; channel order is at most 20")]
    for fields, reason in cases:
        with pytest.raises(PulseRequestError) as info:
            to_pulse_request(request(**fields))
        assert reason in str(info.value) and len(str(info.value)) < 200
