"""DesignPulse request/response <-> ilc_core.pulse.request (ROS-free: works on any object with the fields)."""

from __future__ import annotations

import json
import math

import numpy as np

REQUEST_FIELDS = ("method", "plant_preset", "numerator", "denominator", "vertex_count", "vertex_numerators",
                  "vertex_denominators", "sample_time", "reference", "reference_order", "pulse_length",
                  "voltage_limit")
ARRAY_RESPONSE_FIELDS = ("waveform", "vertex_costs", "vertex_costs_samples")
FLOAT_RESPONSE_FIELDS = ("sample_time", "gamma_upper", "gamma_lower", "grid_worst_case", "nominal_bound",
                         "nominal_cost", "no_pulse_cost", "nominal_cost_samples", "no_pulse_cost_samples",
                         "reference_fit_error", "solve_seconds")


def to_pulse_request(msg):
    """A PulseRequest from a DesignPulse.Request (flat row-major vertices reshaped by vertex_count)."""
    from ilc_core.pulse.request import MAX_VERTICES, PulseRequest, PulseRequestError, check_sizes

    check_sizes(msg)  # string and array bounds before anything is copied
    vcount = int(msg.vertex_count)
    if vcount > MAX_VERTICES:
        raise PulseRequestError(f"vertex_count is {vcount}; at most {MAX_VERTICES} vertices are accepted")
    vnum, vden = list(msg.vertex_numerators), list(msg.vertex_denominators)
    if vcount:
        # with an explicit model the row width is known; with a preset the designer checks it
        for name, flat, width in (("vertex_numerators", vnum, len(msg.numerator)),
                                  ("vertex_denominators", vden, len(msg.denominator))):
            if width and len(flat) != vcount * width:
                raise PulseRequestError(f"{name} has {len(flat)} values, expected vertex_count x {width} = "
                                        f"{vcount * width}")
            if not width and (not flat or len(flat) % vcount):
                raise PulseRequestError(f"{name} has {len(flat)} values, not a multiple of vertex_count {vcount}")
        vnum = np.asarray(vnum, dtype=float).reshape(vcount, -1).tolist()
        vden = np.asarray(vden, dtype=float).reshape(vcount, -1).tolist()
    elif vnum or vden:
        raise PulseRequestError("vertex_numerators/vertex_denominators given but vertex_count is 0")
    return PulseRequest(method=str(msg.method), plant_preset=str(msg.plant_preset), numerator=list(msg.numerator),
                        denominator=list(msg.denominator), vertex_numerators=vnum, vertex_denominators=vden,
                        sample_time=float(msg.sample_time), reference=list(msg.reference),
                        reference_order=int(msg.reference_order), pulse_length=int(msg.pulse_length),
                        voltage_limit=float(msg.voltage_limit))


def fill_response(result: dict, response):
    """Copy a design_pulse result dict into a DesignPulse.Response: None (absent) numbers become NaN, the
    certificate dict its JSON text ("" when None)."""
    response.success = bool(result.get("success", False))
    response.message = str(result.get("message", ""))
    for name in ARRAY_RESPONSE_FIELDS:
        setattr(response, name, [float(x) for x in result.get(name) or []])
    for name in FLOAT_RESPONSE_FIELDS:
        v = result.get(name)
        setattr(response, name, float(v) if v is not None else math.nan)
    certificate = result.get("certificate")
    response.certificate = json.dumps(certificate, allow_nan=False) if certificate is not None else ""
    response.cached = bool(result.get("cached", False))
    response.solver_status = str(result.get("solver_status", ""))
    return response


def response_dict(response) -> dict:
    """A DesignPulse.Response as the JSON object of `ilc pulse design --json` (lists, floats, NaN -> null, the
    certificate parsed back into an object)."""
    out = {"success": bool(response.success), "message": response.message, "cached": bool(response.cached),
           "certificate": json.loads(response.certificate) if response.certificate else None,
           "status": response.solver_status, "solver_status": response.solver_status}
    out.update({name: list(getattr(response, name)) for name in ARRAY_RESPONSE_FIELDS})
    for name in FLOAT_RESPONSE_FIELDS:
        v = float(getattr(response, name))
        out[name] = v if math.isfinite(v) else None
    return out
