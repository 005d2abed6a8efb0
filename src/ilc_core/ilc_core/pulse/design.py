"""Orchestration of one pulse design: reference, model, synthesis, truncation, certificate, costs.

All synthesis runs in the scaled, balanced design coordinates of model.py; results are converted to
physical units (V, (m/s)^2) here and nowhere else. What is reported as a bound is certified for the waveform
actually returned, never taken from the synthesis solver:
* robust-common (Theorem 1) first checks that the vertex polytope is quadratically stable (quadratic.py):
  Theorem 1 is feasible exactly then, so otherwise it is refused at once, with the rate and the dual
  certificate, before any SDP;
* for the rational methods the returned samples (the filter's response cut after pulse_length samples)
  are certified by the fixed-filter analysis LMI of analysis.py (one Lyapunov matrix per vertex, full
  slack, truncation included): gamma_upper (robust methods) or nominal_bound (Lemma 1, the nominal model);
* a synthesis bound is quoted (certificate.synthesis_bound) only if its LMIs hold strictly at the solver's
  point (sdp.lmi_margin > analysis.LMI_MARGIN);
* FIR pulses have no certificate (fir.py): gamma_upper is absent, grid_worst_case is what was reached.
Costs are reported against the order-n realisation of y_ref (what the certificates cover: nominal_cost,
vertex_costs, no_pulse_cost) and against the samples given (*_samples). cvxpy (about 1.2 s to import) is
imported only when an SDP is set up, so the infeasibility answer of Theorem 1 comes within a second.
"""

from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits

from ilc_core.pulse.budget import GRID_CHUNK
from ilc_core.pulse.grid import polytope_grid
from ilc_core.pulse.h2 import sample_costs, spectral_radius, waveform_costs
from ilc_core.pulse.model import DesignModel, build_model
from ilc_core.pulse.quadratic import quadratic_stability
from ilc_core.pulse.reference import ReferenceError, realise, surrogate_samples
from ilc_core.pulse.waveform import truncate

GRID_RTOL = 1e-9        # the exact grid costs may exceed a certified bound by rounding only
COLLAPSE_RTOL = 0.02    # worst case within 2 % of ||H_ref||^2: the design collapsed to "no pulse"
FIR_RTOL = 1e-3         # FIR exchange: stop when the grid's worst case is within this of the design set's
FIR_ROUNDS = 8          # exchange rounds of the FIR minimax
SYNTHESIS = {"nominal": "Lemma 1 (eq. 16-17)", "robust-common": "Theorem 1 (eq. 19-20, common Lyapunov matrix)",
             "robust-pdlf": "Theorem 2 (corrected eq. 21-24, parameter-dependent Lyapunov matrices)"}
ANALYSIS = "fixed-filter H2 analysis LMI, one Lyapunov matrix per vertex, full slack (eq. 27), truncation included"


class DesignError(RuntimeError):
    """A design that failed or could not be certified; ``status`` is the solver status if any, ``certificate``
    what was proved instead (e.g. infeasibility), or None."""

    def __init__(self, message: str, status: str = "", certificate: dict | None = None):
        super().__init__(message)
        self.status = status
        self.certificate = certificate


def reference_for(req):
    """The realised reference of a resolved request (surrogate when no samples are given)."""
    if req.reference is None:
        samples, surrogate = surrogate_samples(req.numerator, req.denominator, req.surrogate), True
        hankel = int(req.surrogate["hankel_size"])
    else:
        samples, surrogate, hankel = req.reference, False, None
    try:
        return realise(samples, req.reference_order, hankel, surrogate)
    except ReferenceError as exc:
        raise DesignError(f"reference: {exc}") from None


def filter_generator(model: DesignModel, sol):
    """(A_z, B_z, C_u, D_u, C_r) of z = [x_F; x_R] for h2.generator_costs (design units)."""
    from scipy.linalg import block_diag

    nf, nr = sol.A.shape[0], model.A_R.shape[0]
    return (block_diag(sol.A, model.A_R), np.concatenate([sol.B, model.B_R]),
            np.concatenate([sol.C, np.zeros(nr)]), sol.D, np.concatenate([np.zeros(nf), model.C_R]))


def synthesise(method: str, model: DesignModel):
    """Lemma 1, Theorem 1 or Theorem 2 in design units (a sdp.FilterSolution)."""
    from ilc_core.pulse.lmi_common import common_lyapunov
    from ilc_core.pulse.lmi_pdlf import parameter_dependent

    if method == "nominal":
        return common_lyapunov([model.augmented(model.A_S0, model.B_S0)], "Lemma 1")
    vertices = [model.augmented(model.A_S[i], model.B_S[i]) for i in range(model.A_S.shape[0])]
    if method == "robust-common":
        return common_lyapunov(vertices, "Theorem 1")
    return parameter_dependent(vertices)


def check_quadratic_stability(model: DesignModel) -> dict:
    """The quadratic stability of the vertex plants as a certificate dict; DesignError when Theorem 1 is infeasible."""
    qs = quadratic_stability(model.A_S)
    facts = {"contraction_rate": qs.rate, "stable": qs.stable, "seconds": qs.seconds}
    if not qs.stable:
        facts.update(dual_margin=qs.dual_margin if qs.dual_margin > 0 else None, dual_dimension=qs.dual_dimension)
        raise DesignError(f"robust-common: Theorem 1 infeasible: {qs.describe()}; no filter of any order has one "
                          "Lyapunov matrix for all vertices; use method 'robust-pdlf' (Theorem 2, one Lyapunov "
                          "matrix per vertex)", "infeasible",
                          {"kind": "infeasible", "method": "robust-common", "quadratic_stability": facts,
                           "realisation": model.realisation.__name__})
    return facts


def run_design(req, realisation=None, progress=None) -> dict:
    """Design and certify the pulse of a ResolvedRequest; Response fields plus a ``details`` dict.

    ``realisation``: the state-space realisation of the vertex TFs (model.build_model; None = observer
    canonical, what the service uses). ``progress(text)``, if given, is told each stage as it ends. BLAS runs
    single-threaded: the matrices are small, and on shared cores two OpenBLAS threads are much slower
    (measured: the 120 x 120 SVD of the ERA 0.66 s vs 0.01 s)."""
    with threadpool_limits(1, user_api="blas"):
        return _run_design(req, realisation, _Stages(progress))


class _Stages:
    """Reports "<stage> (<seconds since the previous stage> s)" to a progress callable (or nothing)."""

    def __init__(self, progress):
        self.progress, self.t = progress, time.perf_counter()

    def __call__(self, text: str) -> None:
        if self.progress is not None:
            now = time.perf_counter()
            self.progress(f"{text} ({now - self.t:.2f} s)")
            self.t = now


def _run_design(req, realisation, stage) -> dict:
    reference = reference_for(req)
    stage(f"reference realised (ERA order {req.reference_order}, fit error {reference.fit_error:.3g})")
    model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators, reference,
                        realisation)
    stability = check_quadratic_stability(model) if req.method == "robust-common" else None
    grid = polytope_grid(req.vertex_numerators, req.vertex_denominators, req.grid_points)
    m1 = req.denominator.size
    A_g, B_g = model.plants(grid.coefficients[:, :m1], grid.coefficients[:, m1:])
    stage(f"model and {grid.size}-point grid built")
    if req.method == "fir":
        return _fir(req, model, grid, A_g, B_g, reference, stage)
    from ilc_core.pulse.analysis import CertificateError, certify_waveform
    from ilc_core.pulse.sdp import SolveError

    try:
        sol = synthesise(req.method, model)
    except SolveError as exc:
        raise DesignError(str(exc), exc.status) from None
    stage(f"synthesis solved ({SYNTHESIS[req.method]}, {sol.solver}, {sol.status})")
    radius = spectral_radius(sol.A)
    if not np.all(np.isfinite(sol.A)) or radius >= 1.0:
        raise DesignError(f"{req.method}: the recovered filter is not Schur stable (pole modulus {radius:.6f}, "
                          f"condition {sol.condition:.3g})", sol.status)
    u = model.input_scale
    wave = truncate(sol.A, sol.B, u * sol.C, u * sol.D, req.pulse_length)
    peak = float(np.max(np.abs(wave.samples)))
    if req.voltage_limit and peak > req.voltage_limit:
        raise DesignError(f"{req.method}: the pulse peaks at {peak:.4g} V > voltage_limit {req.voltage_limit:.4g} V; "
                          "use method 'fir' for a voltage-bounded pulse", sol.status)
    nominal = req.method == "nominal"
    A_c, B_c = (model.A_S0[None], model.B_S0[None]) if nominal else (model.A_S, model.B_S)
    try:
        # Theorem 2's synthesis point certifies its own filter (eq. 21 = the analysis LMI): tried first
        cert = certify_waveform((sol.A, sol.B, sol.C, sol.D), A_c, B_c, model.C_S, (model.A_R, model.B_R, model.C_R),
                                req.pulse_length, start=sol.raw.get("analysis_point"))
    except CertificateError as exc:
        raise DesignError(f"{req.method}: the returned pulse could not be certified: {exc}", sol.status) from None
    stage(f"returned samples certified ({cert.solver})")
    scale = model.ref_norm_sq  # physical cost = scale * design cost
    bound = cert.bound * scale
    w_grid = grid_costs(wave.samples / u, (model.A_R, model.B_R, model.C_R), A_g, B_g, model.C_S) * scale
    stage("grid costs evaluated")
    w_nom = float(waveform_costs(wave.samples / u, (model.A_R, model.B_R, model.C_R), model.A_S0[None],
                                 model.B_S0[None], model.C_S)[0] * scale)
    covered = np.array([w_nom]) if nominal else w_grid
    if not float(np.max(covered)) <= bound * (1 + GRID_RTOL):
        raise DesignError(f"{req.method}: the certificate {bound:.6g} is contradicted by the exact cost "
                          f"{float(np.max(covered)):.6g} of the returned waveform", sol.status)
    certificate = _certificate(req, model, reference, sol, cert, stability)
    details = {"filter": {"A": sol.A, "B": sol.B, "C": u * sol.C, "D": u * sol.D, "order": sol.A.shape[0],
                          "pole_radius": radius, "recovery_condition": sol.condition},
               "tail_energy": wave.tail_energy, "tail_fraction": wave.tail_fraction, "solver": sol.solver,
               "analysis_solver": cert.solver, "analysis_seconds": cert.seconds}
    return _result(req, model, grid, reference, wave.samples, w_grid, w_nom, bound, certificate, sol.status,
                   sol.seconds + cert.seconds, details)


def _certificate(req, model, reference, sol, cert, stability) -> dict:
    """What was certified, in physical units (costs (m/s)^2, norms m/s)."""
    from ilc_core.pulse.analysis import LMI_MARGIN

    scale, root = model.ref_norm_sq, float(np.sqrt(model.ref_norm_sq))
    nominal = req.method == "nominal"
    strict = sol.margin > LMI_MARGIN
    out = {"kind": "nominal" if nominal else "robust", "method": req.method,
           "covers": f"the returned {req.pulse_length} samples on "
                     f"{'the nominal model' if nominal else 'every model of the vertex polytope'}, against the "
                     f"order-{req.reference_order} realisation of y_ref",
           "bound": cert.bound * scale, "analysis": ANALYSIS, "filter_bound": cert.filter_bound * scale,
           "truncation": {"samples": req.pulse_length, "tail_input_norm": cert.tail_input * root,
                          "tail_error_norm": cert.tail_error * root, "rate": cert.rate, "exact": cert.exact_tail},
           "lmi_margin": cert.margin, "synthesis": SYNTHESIS[req.method],
           "synthesis_bound": sol.gamma * scale if strict else None, "synthesis_lmi_margin": sol.margin,
           "realisation": model.realisation.__name__, "reference_order": req.reference_order,
           "reference_fit_error": reference.fit_error}
    if stability is not None:
        out["quadratic_stability"] = stability
    return out


def grid_costs(u, ref, A_g, B_g, C_S) -> np.ndarray:
    """h2.waveform_costs over the grid in chunks of budget.GRID_CHUNK models (its Kronecker systems take
    (m n_R)^2 doubles per model: 4 GB for the whole grid at reference order 40)."""
    return np.concatenate([waveform_costs(u, ref, A_g[i:i + GRID_CHUNK], B_g[i:i + GRID_CHUNK], C_S)
                           for i in range(0, A_g.shape[0], GRID_CHUNK)])


def _fir(req, model, grid, A_g, B_g, reference, stage) -> dict:
    """Exchange-method minimax FIR (fir.py) in design units, voltage bound |u| <= voltage_limit."""
    from ilc_core.pulse.fir import minimax_fir, quadratic_cost

    u = model.input_scale
    bound = req.voltage_limit / u if req.voltage_limit else None
    n, ref = req.pulse_length, (model.A_R, model.B_R, model.C_R)
    active = list(range(grid.n_vertices))
    quad = {}
    seconds, value, status = 0.0, np.inf, ""
    for _ in range(FIR_ROUNDS):
        for i in active:
            if i not in quad:
                quad[i] = quadratic_cost(A_g[i], B_g[i], model.C_S, *ref, n)
        beta, value, status, dt = minimax_fir([quad[i] for i in active], 1.0, n, bound)
        seconds += dt
        if bound is not None:
            beta = np.clip(beta, -bound, bound)  # solver-accuracy overshoot only
        costs = grid_costs(beta, ref, A_g, B_g, model.C_S)
        stage(f"FIR minimax on {len(active)} models solved ({status}), grid worst case evaluated")
        worst = int(np.argmax(costs))
        if costs[worst] <= value * (1 + FIR_RTOL) or worst in active:
            break
        active.append(worst)
    scale = model.ref_norm_sq
    w_grid = costs * scale
    w_nom = float(waveform_costs(beta, ref, model.A_S0[None], model.B_S0[None], model.C_S)[0] * scale)
    certificate = {"kind": "none", "method": "fir",
                   "reason": "no LMI certificate for FIR pulses (fir.py); grid_worst_case is the largest cost on "
                             f"the {grid.size}-point grid, not a bound",
                   "realisation": model.realisation.__name__, "reference_order": req.reference_order,
                   "reference_fit_error": reference.fit_error}
    details = {"design_points": len(active), "design_value": value * scale, "solver": "CLARABEL"}
    return _result(req, model, grid, reference, beta * u, w_grid, w_nom, None, certificate, status, seconds, details)


def _result(req, model, grid, reference, waveform, w_grid, w_nom, bound, certificate, status, seconds,
            details) -> dict:
    """The Response fields (request.RESPONSE_FIELDS) and ``details``; ``bound`` is the certified number (None
    for FIR): gamma_upper for the robust methods, nominal_bound for Lemma 1."""
    no_pulse = model.ref_norm_sq  # u = 0: e = -y_ref for every model
    worst = int(np.argmax(w_grid))
    grid_worst = float(w_grid[worst])
    nominal = req.method == "nominal"
    gamma_upper = None if nominal else bound
    collapsed = (grid_worst if gamma_upper is None else gamma_upper) >= no_pulse * (1 - COLLAPSE_RTOL)
    peak = float(np.max(np.abs(waveform)))
    on_samples = _sample_costs(waveform / model.input_scale, reference.samples / np.sqrt(model.ref_norm_sq),
                               model, grid) * model.ref_norm_sq
    msg = [_headline(req.method, bound, grid_worst, grid, w_nom, no_pulse, peak)]
    if collapsed:
        msg.append("robust design collapsed to the no-pulse bound (worst case ~ ||H_ref||^2)")
    kind = "surrogate reference" if reference.surrogate else "reference"
    msg.append(f"{kind} realised by ERA order {req.reference_order}, fit error {reference.fit_error:.3g}; against "
               f"the {reference.samples.size} samples: nominal {on_samples[0]:.6g}, no pulse "
               f"{float(reference.samples @ reference.samples):.6g}")
    details.update({"collapsed": bool(collapsed), "grid_size": grid.size, "grid_kind": grid.kind,
                    "worst_index": worst, "worst_is_vertex": worst < grid.n_vertices,
                    "worst_coordinates": grid.coordinates[worst].tolist(), "max_abs_u": peak,
                    "reference_norm_sq": reference.norm_sq, "surrogate_reference": reference.surrogate,
                    "reference_samples": reference.samples})
    return {"success": True, "message": "; ".join(msg), "waveform": np.asarray(waveform, dtype=float).tolist(),
            "sample_time": req.sample_time, "gamma_upper": gamma_upper, "gamma_lower": grid_worst,
            "nominal_bound": bound if nominal else None, "grid_worst_case": grid_worst, "nominal_cost": w_nom,
            "vertex_costs": [float(v) for v in w_grid[: grid.n_vertices]], "no_pulse_cost": float(no_pulse),
            "nominal_cost_samples": float(on_samples[0]),
            "vertex_costs_samples": [float(v) for v in on_samples[1:]],
            "no_pulse_cost_samples": float(reference.samples @ reference.samples),
            "reference_fit_error": float(reference.fit_error), "certificate": certificate, "cached": False,
            "solver_status": status, "solve_seconds": float(seconds), "details": details}


def _sample_costs(u, samples, model, grid) -> np.ndarray:
    """Design-unit costs against the samples, nominal first, then the vertices."""
    A = np.concatenate([model.A_S0[None], model.A_S[: grid.n_vertices]])
    B = np.concatenate([model.B_S0[None], model.B_S[: grid.n_vertices]])
    return sample_costs(u, samples, A, B, model.C_S)


def _headline(method, bound, grid_worst, grid, w_nom, no_pulse, peak) -> str:
    grid_text = f"on {grid.size} grid points ({grid.kind})"
    if method == "fir":
        head = f"fir: no certificate; grid worst case {grid_worst:.6g} {grid_text} (not a bound)"
    elif method == "nominal":
        head = (f"nominal: nominal_bound {bound:.6g} (Lemma 1 filter, re-certified for the returned samples, nominal "
                f"model only); grid worst case {grid_worst:.6g} {grid_text}")
    else:
        head = (f"{method}: gamma_upper {bound:.6g} (certified for the returned samples), gamma_lower "
                f"{grid_worst:.6g} {grid_text}")
    return f"{head}, nominal {w_nom:.6g}, no pulse {no_pulse:.6g}, max |u| {peak:.4g} V"
