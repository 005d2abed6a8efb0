"""`ilc pulse request ...`: the `pulse design` options, answered by the live design_pulse service.

``run(args)`` is called by ilc_nodes.cli.pulse (which declares the options). It reads the same
attributes as `pulse design` (method, preset/plant_preset, reference FILE, reference_order,
pulse_length, voltage_limit, vertices FILE, sample_time, numerator/denominator), plus ``timeout`` [s],
``service`` (default /design_pulse) and ``json``. Output: the same JSON object as `pulse design`.
"""

from __future__ import annotations

import os

from ilc_nodes.cli.common import CommandError, emit


def _get(args, *names, default=None):
    for n in names:
        v = getattr(args, n, None)
        if v is not None:
            return v
    return default


def build_request(args):
    from ilc_msgs.srv import DesignPulse

    req = DesignPulse.Request()
    req.method = str(_get(args, "method", default="robust-pdlf"))
    req.plant_preset = str(_get(args, "preset", "plant_preset", default=""))
    req.numerator = [float(x) for x in _get(args, "numerator", default=[]) or []]
    req.denominator = [float(x) for x in _get(args, "denominator", default=[]) or []]
    req.sample_time = float(_get(args, "sample_time", default=0.0))
    req.reference_order = int(_get(args, "reference_order", default=0))
    req.pulse_length = int(_get(args, "pulse_length", default=0))
    req.voltage_limit = float(_get(args, "voltage_limit", default=0.0))
    vertices = _get(args, "vertices", default=None)
    if vertices:
        from ilc_nodes.cli.pulse_files import read_vertices
        from sim_plants.inkjet.channel import vertex_models

        vnum, vden = vertex_models(read_vertices(vertices))
        req.vertex_count = vnum.shape[0]
        req.vertex_numerators, req.vertex_denominators = vnum.ravel().tolist(), vden.ravel().tolist()
    ref = _get(args, "reference", default=None)
    if ref:
        from ilc_nodes.cli.pulse_files import read_reference

        req.reference = read_reference(ref).tolist()
    return req


def table(obj: dict) -> str:
    if not obj["success"]:
        return f"design_pulse failed: {obj['message']}"
    w = obj["waveform"]

    def g(key):
        return "n/a" if obj.get(key) is None else f"{obj[key]:.6g}"

    def costs(key):
        return ", ".join(f"{c:.6g}" for c in obj[key])

    cert = obj.get("certificate") or {}
    lines = [f"{obj['message']}",
             f"waveform: {len(w)} samples, T = {obj['sample_time']:g} s, max |u| = {max(map(abs, w), default=0):.4g} V",
             f"certified: gamma upper {g('gamma_upper')}  nominal bound {g('nominal_bound')}  "
             f"({cert.get('kind', 'none')}{': ' + cert['covers'] if 'covers' in cert else ''})",
             f"grid worst case (gamma lower) {g('grid_worst_case')}",
             f"against the realised reference (fit error {g('reference_fit_error')}): nominal {g('nominal_cost')}, "
             f"no pulse {g('no_pulse_cost')}, vertices {costs('vertex_costs')}",
             f"against the reference samples: nominal {g('nominal_cost_samples')}, no pulse "
             f"{g('no_pulse_cost_samples')}, vertices {costs('vertex_costs_samples')}",
             f"solver {obj['status']}, {g('solve_seconds')} s{' (cached)' if obj.get('cached') else ''}"]
    return "\n".join(lines)


def run(args):
    from ilc_msgs.srv import DesignPulse
    from ilc_nodes.monitor import Monitor
    from ilc_nodes.pulse_msgs import response_dict

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    req = build_request(args)
    service = str(_get(args, "service", default="/design_pulse"))
    timeout = float(_get(args, "timeout", default=120.0))
    mon = Monitor(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0), "ilc_pulse_request")
    try:
        resp = mon.call(DesignPulse, service, req, timeout=timeout)
    except TimeoutError as exc:
        raise CommandError(f"{exc} (is the pulse server running? `./ilc run pulse_server`)") from exc
    finally:
        mon.close()
    obj = response_dict(resp)
    emit(obj, bool(_get(args, "json", default=False)), table)
    if not obj["success"]:
        raise CommandError(f"design_pulse failed: {obj['message']}")
