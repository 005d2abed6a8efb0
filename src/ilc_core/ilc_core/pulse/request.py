"""Request / result API of robust actuation-pulse design (the DesignPulse service contract).

Usage (what the ROS pulse server and the CLI call)::

    from ilc_core.pulse.request import PulseRequest, PulseRequestError, design_pulse

    req = PulseRequest(method="robust-pdlf", plant_preset="khalate2012")
    req.validate()              # raises PulseRequestError(reason) for bad input
    resp = design_pulse(req)    # never raises for bad input

``PulseRequest`` mirrors ``ilc_msgs/srv/DesignPulse`` Request field by field:

=================== =========================================================================
method              "nominal" (Lemma 1) | "robust-common" (Thm 1) | "robust-pdlf" (Thm 2) | "fir"
plant_preset        named model ("khalate2012"); "" = the explicit model below
numerator           nominal channel numerator, descending powers of q (strictly proper)
denominator         nominal channel denominator, monic
vertex_numerators   V x len(numerator) (2-D, or flat row-major as in the message)
vertex_denominators V x len(denominator); V = 0 means nominal only
sample_time         [s]; 0 = the preset's
reference           y_ref samples [m/s], y_ref(0) = 0; empty = documented surrogate (reference.py)
reference_order     state order of the ERA realisation of y_ref; 0 = default (8)
pulse_length        [samples] length of the returned waveform; 0 = default
voltage_limit       [V] bound on |u| (fir: constraint; other methods: checked); 0 = none
=================== =========================================================================

``design_pulse(request, cache=True)`` returns a dict with exactly the DesignPulse Response
fields (RESPONSE_FIELDS; costs are squared H2 norms in (m/s)^2 per pulse):

=========================== ===================================================================
success, message            False: nothing else is valid; message says why
waveform [V], sample_time   the returned samples u(0..pulse_length-1) and their sample time [s]
gamma_upper                 certified bound of the worst case over the polytope for the returned
                            samples (robust-common, robust-pdlf); None otherwise
gamma_lower, grid_worst_case  the largest cost of the returned samples on the uncertainty grid (a
                            lower bound of the worst case; the same number under both names)
nominal_bound               Lemma 1 only: certified bound of the nominal cost of the returned samples
nominal_cost, vertex_costs, costs against the order-n realisation of y_ref (what the certificates
no_pulse_cost               cover); no_pulse_cost = ||H_ref||^2
nominal_cost_samples,       the same against the y_ref samples themselves (given or surrogate; zero
vertex_costs_samples,       beyond them): what the channel shows
no_pulse_cost_samples
reference_fit_error         relative L2 error of the realisation over the samples
certificate                 dict: what was certified (kind, covers, bound, analysis, LMI margin,
                            synthesis bound, truncation terms, realisation, reference order), the
                            infeasibility proof of Theorem 1, or kind "none" (fir); None if absent
cached                      served from the on-disk cache (solve_seconds is then the original's)
solver_status, solve_seconds  SDP/QP status and wall time of the design [s]
=========================== ===================================================================

On failure success=False, the waveform is empty and the numbers are None. Identical requests are
served from the on-disk cache (cache.py).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from ilc_core.pulse.presets import get_preset

METHODS = ("nominal", "robust-common", "robust-pdlf", "fir")
# Field bounds checked before anything else (no root finding, no array conversion beyond them); the size
# model of budget.py then decides whether a request within them fits the machine and the time budget.
MAX_TEXT = 64                 # [characters] method, plant_preset
MAX_MODEL_ORDER = 20          # channel order m = len(denominator) - 1 (the grid costs grow as m^4)
MAX_VERTICES = 16             # uncertainty vertices V
MAX_REFERENCE_ORDER = 40
MAX_REFERENCE_SAMPLES = 100_000
MAX_PULSE_LENGTH = 100_000
RESPONSE_FIELDS = ("success", "message", "waveform", "sample_time", "gamma_upper", "gamma_lower", "grid_worst_case",
                   "nominal_bound", "nominal_cost", "vertex_costs", "no_pulse_cost", "nominal_cost_samples",
                   "vertex_costs_samples", "no_pulse_cost_samples", "reference_fit_error", "certificate", "cached",
                   "solver_status", "solve_seconds")


class PulseRequestError(ValueError):
    """A request the designer rejects; the message is the specific reason."""


@dataclass
class PulseRequest:
    method: str = "robust-pdlf"
    plant_preset: str = ""
    numerator: list = field(default_factory=list)
    denominator: list = field(default_factory=list)
    vertex_numerators: list = field(default_factory=list)
    vertex_denominators: list = field(default_factory=list)
    sample_time: float = 0.0
    reference: list = field(default_factory=list)
    reference_order: int = 0
    pulse_length: int = 0
    voltage_limit: float = 0.0

    def validate(self) -> ResolvedRequest:
        """Check every field and return the resolved request; raise PulseRequestError otherwise."""
        return resolve(self)

    def canonical(self) -> dict:
        """A JSON-able dict of all fields (lists of floats) used as the cache key."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = np.asarray(v, dtype=float).tolist() if isinstance(v, list | tuple | np.ndarray) else v
        return out


@dataclass
class ResolvedRequest:
    """A validated request with presets and defaults filled in (arrays, SI units)."""

    method: str
    numerator: np.ndarray        # (m+1,) padded to the denominator's length
    denominator: np.ndarray      # (m+1,), monic
    vertex_numerators: np.ndarray    # (V, m+1); V >= 1 (the nominal model when none are given)
    vertex_denominators: np.ndarray  # (V, m+1)
    sample_time: float
    reference: np.ndarray | None     # samples, or None = surrogate
    surrogate: dict | None           # surrogate recipe (from the preset)
    reference_order: int
    pulse_length: int
    voltage_limit: float             # 0 = none
    grid_points: int


def shown(text: str, limit: int = 40) -> str:
    """``text`` quoted for a message, cut to ``limit`` characters with its length when longer."""
    text = str(text)
    return repr(text) if len(text) <= limit else f"{text[:limit]!r}... ({len(text)} characters)"


def check_sizes(req) -> None:
    """The field bounds (MAX_*) on any object with the request's fields, before any conversion or work."""
    for name in ("method", "plant_preset"):
        value = getattr(req, name)
        if not isinstance(value, str):
            raise PulseRequestError(f"{name} must be a string, got {type(value).__name__}")
        if len(value) > MAX_TEXT:
            raise PulseRequestError(f"{name} has {len(value)} characters; at most {MAX_TEXT} are accepted")
    for name in ("numerator", "denominator"):
        if len(getattr(req, name)) > MAX_MODEL_ORDER + 1:
            raise PulseRequestError(f"{name} has {len(getattr(req, name))} coefficients; channel order is at most "
                                    f"{MAX_MODEL_ORDER} ({MAX_MODEL_ORDER + 1} coefficients)")
    for name in ("vertex_numerators", "vertex_denominators"):
        if _flat_size(getattr(req, name)) > MAX_VERTICES * (MAX_MODEL_ORDER + 1):
            raise PulseRequestError(f"{name} has {_flat_size(getattr(req, name))} values; at most {MAX_VERTICES} "
                                    f"vertices of order <= {MAX_MODEL_ORDER} are accepted")
    if len(req.reference) > MAX_REFERENCE_SAMPLES:
        raise PulseRequestError(f"reference has {len(req.reference)} samples; at most {MAX_REFERENCE_SAMPLES} "
                                "are accepted")


def _flat_size(values) -> int:
    """Number of values of a flat or 2-D list (rows counted without converting them)."""
    if isinstance(values, np.ndarray):
        return int(values.size)
    if len(values) and isinstance(values[0], list | tuple | np.ndarray):
        return sum(len(v) for v in values)
    return len(values)


def _finite(name, values, ndim=1) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise PulseRequestError(f"{name} must be numeric") from None
    if arr.ndim > ndim:
        raise PulseRequestError(f"{name} must be a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PulseRequestError(f"{name} has non-finite values (NaN or inf)")
    return arr


def _model(num, den, label) -> tuple[np.ndarray, np.ndarray]:
    """Strictly proper, monic, Schur-stable (num, den) padded to equal length."""
    num, den = _finite(f"{label} numerator", num), _finite(f"{label} denominator", den)
    if den.size < 2:
        raise PulseRequestError(f"{label} denominator needs at least 2 coefficients (order >= 1)")
    if abs(den[0] - 1.0) > 1e-12:
        raise PulseRequestError(f"{label} denominator must be monic (leading coefficient 1), got {den[0]:g}")
    if num.size == 0 or not np.any(num != 0.0):
        raise PulseRequestError(f"{label} numerator is empty or zero")
    if num.size > den.size or (num.size == den.size and num[0] != 0.0):
        raise PulseRequestError(f"{label} model must be strictly proper (len(numerator) < len(denominator) "
                                "or a leading zero)")
    num = np.concatenate([np.zeros(den.size - num.size), num])
    radius = float(np.max(np.abs(np.roots(den))))
    if radius >= 1.0 - 1e-9:
        raise PulseRequestError(f"{label} model is not Schur stable (largest pole modulus {radius:.6f})")
    return num, den


def _vertices(vnum, vden, num, den) -> tuple[np.ndarray, np.ndarray]:
    vnum, vden = _finite("vertex_numerators", vnum, 2), _finite("vertex_denominators", vden, 2)
    if vnum.size == 0 and vden.size == 0:
        return num[None, :], den[None, :]
    m = den.size
    if vden.size % m:
        raise PulseRequestError(f"vertex_denominators has {vden.size} values, not a multiple of {m}")
    count = vden.size // m
    if vnum.size % count:
        raise PulseRequestError(f"vertex_numerators has {vnum.size} values for {count} vertices")
    vnum, vden = vnum.reshape(count, -1), vden.reshape(count, m)
    rows = [_model(vnum[i], vden[i], f"vertex {i}") for i in range(count)]
    vnum, vden = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    _check_contains(np.hstack([vnum, vden]), np.concatenate([num, den]))
    return vnum, vden


def _check_contains(points: np.ndarray, target: np.ndarray) -> None:
    """The nominal coefficients must be a convex combination of the vertices' (an LP)."""
    from scipy.optimize import linprog

    count = points.shape[0]
    scale = np.maximum(np.abs(target), 1e-12)
    a_eq = np.vstack([(points / scale).T, np.ones((1, count))])
    b_eq = np.concatenate([target / scale, [1.0]])
    # minimise the L1 residual r: A alpha - b = r+ - r-
    k = a_eq.shape[0]
    c = np.concatenate([np.zeros(count), np.ones(2 * k)])
    res = linprog(c, A_eq=np.hstack([a_eq, np.eye(k), -np.eye(k)]), b_eq=b_eq, bounds=(0, None), method="highs")
    if res.status != 0 or res.fun > 1e-7:
        raise PulseRequestError("the uncertainty vertices do not contain the nominal model (nominal coefficients "
                                "are not a convex combination of the vertices')")


def resolve(req: PulseRequest) -> ResolvedRequest:
    """Validate ``req`` and fill in presets and defaults; raise PulseRequestError with the reason."""
    check_sizes(req)
    if req.method not in METHODS:
        raise PulseRequestError(f"unknown method {shown(req.method)}; choose one of {', '.join(METHODS)}")
    explicit = len(req.numerator) > 0 or len(req.denominator) > 0
    if req.plant_preset:
        if explicit:
            raise PulseRequestError("give either plant_preset or an explicit numerator/denominator, not both")
        try:
            preset = get_preset(req.plant_preset)
        except KeyError as exc:
            raise PulseRequestError(str(exc.args[0])) from None
        num, den = preset["numerator"], preset["denominator"]
        has_v = len(req.vertex_numerators) > 0 or len(req.vertex_denominators) > 0
        vnum = req.vertex_numerators if has_v else preset["vertex_numerators"]
        vden = req.vertex_denominators if has_v else preset["vertex_denominators"]
        default_ts = preset["sample_time"]
    else:
        if not explicit:
            raise PulseRequestError("no channel model: set plant_preset or numerator and denominator")
        preset = get_preset("khalate2012")  # surrogate recipe and defaults only
        num, den, vnum, vden = req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators
        default_ts = 0.0
    num, den = _model(num, den, "nominal")
    vnum, vden = _vertices(vnum, vden, num, den)

    ts = float(req.sample_time) if np.isfinite(req.sample_time) else -1.0
    if ts < 0:
        raise PulseRequestError(f"sample_time must be >= 0 s, got {req.sample_time}")
    ts = ts or default_ts
    if ts <= 0:
        raise PulseRequestError("sample_time is required for an explicit channel model")

    order = int(req.reference_order) or int(preset["surrogate_reference"]["order"])
    if not 1 <= order <= MAX_REFERENCE_ORDER:
        raise PulseRequestError(f"reference_order must be in 1..{MAX_REFERENCE_ORDER}, got {req.reference_order}")
    ref = _finite("reference", req.reference)
    if ref.size:
        if ref.size < 2 * order + 3:
            raise PulseRequestError(f"reference has {ref.size} samples; order {order} needs >= {2 * order + 3}")
        if not np.any(ref[1:] != 0.0):
            raise PulseRequestError("reference is identically zero")
    design = preset["design"]
    default_len = design["fir_length"] if req.method == "fir" else design["pulse_length"]
    length = int(req.pulse_length) or int(default_len)
    if not 1 <= length <= MAX_PULSE_LENGTH:
        raise PulseRequestError(f"pulse_length must be in 1..{MAX_PULSE_LENGTH}, got {req.pulse_length}")
    vmax = float(req.voltage_limit)
    if not np.isfinite(vmax) or vmax < 0:
        raise PulseRequestError(f"voltage_limit must be a finite value >= 0 V (0 = none), got {req.voltage_limit}")
    return ResolvedRequest(req.method, num, den, vnum, vden, ts, ref if ref.size else None,
                           None if ref.size else dict(preset["surrogate_reference"]), order, length, vmax,
                           int(design["grid_points"]))


def failure(message: str, sample_time: float = 0.0, seconds: float = 0.0, status: str = "",
            certificate: dict | None = None) -> dict:
    """A Response dict with success=False, the reason and, if any, what was proved (e.g. infeasibility)."""
    out = dict.fromkeys(RESPONSE_FIELDS)
    out.update(success=False, message=message, waveform=[], sample_time=float(sample_time), vertex_costs=[],
               vertex_costs_samples=[], certificate=certificate, cached=False, solver_status=status,
               solve_seconds=float(seconds))
    return out


def design_pulse(request: PulseRequest, cache: bool = True, time_budget: float | None = None,
                 memory_fraction: float | None = None, progress=None, cache_max_bytes: float | None = None) -> dict:
    """Design the pulse of ``request``; a dict of the DesignPulse Response fields (see module doc).

    Bad input, unstable models, infeasible or numerically failed SDPs (Theorem 1 on a polytope that is
    not quadratically stable) and pulses that cannot be certified all give success=False with the reason;
    this function does not raise for them. Before any numerics the size model (budget.py) refuses a request
    predicted to need more than ``memory_fraction`` (default 25 %) of the available memory or, if given,
    more than ``time_budget`` [s]. With a ``time_budget`` the design runs in a worker process that is
    terminated past it (or past the memory limit). ``progress(text)`` receives the design's stages.
    ``cache_max_bytes``: the cache is pruned to it (oldest first) after a store (default cache.MAX_BYTES).
    """
    from ilc_core.pulse import budget
    from ilc_core.pulse import cache as pulse_cache

    t0 = time.perf_counter()
    try:
        resolved = request.validate()
    except PulseRequestError as exc:
        return failure(f"invalid request: {exc}", seconds=time.perf_counter() - t0)
    key = pulse_cache.request_key(request) if cache else None
    if key is not None:
        hit = pulse_cache.load(key)
        if hit is not None and all(k in hit for k in RESPONSE_FIELDS):
            return {**{k: hit[k] for k in RESPONSE_FIELDS}, "cached": True}
    fraction = budget.DEFAULT_MEMORY_FRACTION if memory_fraction is None else memory_fraction
    try:
        est = budget.check(resolved, time_budget, fraction)
        if progress is not None:
            progress(f"started: {request.method}, predicted {est.describe()}")
        if time_budget is None:
            response = design_response(resolved, progress)
        else:
            response = budget.run_bounded(design_response, (resolved,), time_budget, budget.memory_limit(fraction),
                                          progress)
    except budget.BudgetError as exc:
        return failure(str(exc), resolved.sample_time, time.perf_counter() - t0)
    response["solve_seconds"] = time.perf_counter() - t0
    if key is not None and response["success"]:
        pulse_cache.store(key, response, cache_max_bytes)
    return response


def design_response(resolved: ResolvedRequest, progress=None) -> dict:
    """run_design of a resolved request as Response fields (a failure dict for a DesignError); the function a
    worker process runs (budget.run_bounded)."""
    from ilc_core.pulse.design import DesignError, run_design  # numerics: imported only when designing

    t0 = time.perf_counter()
    try:
        result = run_design(resolved, progress=progress)
    except DesignError as exc:
        return failure(str(exc), resolved.sample_time, time.perf_counter() - t0, exc.status, exc.certificate)
    return {k: result[k] for k in RESPONSE_FIELDS}
