"""Orchestration of one pulse design: reference, model, synthesis, truncation, verification.

All synthesis runs in the scaled, balanced design coordinates of model.py; results are converted to
physical units (V, (m/s)^2) here and nowhere else. A design is returned only after it is verified:
the solver's point satisfies its LMIs (relative violation <= LMI_RTOL), the filter is Schur stable,
its Lyapunov costs at every vertex and on the masked grid (grid.py) do not exceed the LMI bound
(relative tolerance CERT_RTOL for solver accuracy), and the truncated waveform's costs are evaluated
exactly (h2.waveform_costs) and checked against the same bound.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import block_diag

from ilc_core.pulse.fir import minimax_fir, quadratic_cost
from ilc_core.pulse.grid import polytope_grid
from ilc_core.pulse.h2 import generator_costs, spectral_radius, waveform_costs
from ilc_core.pulse.lmi_common import common_lyapunov
from ilc_core.pulse.lmi_pdlf import parameter_dependent
from ilc_core.pulse.model import DesignModel, build_model
from ilc_core.pulse.reference import ReferenceError, realise, surrogate_samples
from ilc_core.pulse.sdp import FilterSolution, SolveError
from ilc_core.pulse.waveform import truncate

CERT_RTOL = 1e-3        # bound check tolerance (relative), for solver accuracy
LMI_RTOL = 1e-5         # largest relative LMI violation accepted at the solver's point (sdp.lmi_residual)
COLLAPSE_RTOL = 0.02    # gamma_UB within 2 % of ||H_ref||^2: the design collapsed to "no pulse"
FIR_ROUNDS = 8          # exchange rounds of the FIR minimax


class DesignError(RuntimeError):
    """A design that failed or did not verify; ``status`` is the solver status if any."""

    def __init__(self, message: str, status: str = ""):
        super().__init__(message)
        self.status = status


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


def filter_generator(model: DesignModel, sol: FilterSolution):
    """(A_z, B_z, C_u, D_u, C_r) of z = [x_F; x_R] for h2.generator_costs (design units)."""
    nf, nr = sol.A.shape[0], model.A_R.shape[0]
    return (block_diag(sol.A, model.A_R), np.concatenate([sol.B, model.B_R]),
            np.concatenate([sol.C, np.zeros(nr)]), sol.D, np.concatenate([np.zeros(nf), model.C_R]))


def synthesise(method: str, model: DesignModel) -> FilterSolution:
    """Lemma 1, Theorem 1 or Theorem 2 in design units."""
    if method == "nominal":
        return common_lyapunov([model.augmented(model.A_S0, model.B_S0)], "Lemma 1")
    vertices = [model.augmented(model.A_S[i], model.B_S[i]) for i in range(model.A_S.shape[0])]
    if method == "robust-common":
        return common_lyapunov(vertices, "Theorem 1")
    return parameter_dependent(vertices)


def run_design(req, realisation=None) -> dict:
    """Design and verify the pulse of a ResolvedRequest; Response fields plus a ``details`` dict.

    ``realisation``: the state-space realisation of the vertex TFs (model.build_model; None = observer
    canonical, what the service uses)."""
    reference = reference_for(req)
    model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators, reference,
                        realisation)
    grid = polytope_grid(req.vertex_numerators, req.vertex_denominators, req.grid_points)
    m1 = req.denominator.size
    A_g, B_g = model.plants(grid.coefficients[:, :m1], grid.coefficients[:, m1:])
    A_n, B_n = model.A_S0[None], model.B_S0[None]
    scale = model.ref_norm_sq  # physical cost = scale * design cost
    ref = (model.A_R, model.B_R, model.C_R)
    try:
        if req.method == "fir":
            return _fir(req, model, grid, A_g, B_g, A_n, B_n, reference)
        sol = synthesise(req.method, model)
    except SolveError as exc:
        raise DesignError(str(exc), exc.status) from None
    if not sol.residual <= LMI_RTOL:
        raise DesignError(f"{req.method}: the {sol.solver} solution ({sol.status}) violates its own LMIs by "
                          f"{sol.residual:.2g} (relative, > {LMI_RTOL:g}): the bound {sol.gamma * scale:.6g} is not "
                          "certified", sol.status)
    radius = spectral_radius(sol.A)
    if not np.all(np.isfinite(sol.A)) or radius >= 1.0:
        raise DesignError(f"{req.method}: the recovered filter is not Schur stable (pole modulus {radius:.6f}, "
                          f"condition {sol.condition:.3g})", sol.status)
    gen = filter_generator(model, sol)
    f_grid = generator_costs(gen, A_g, B_g, model.C_S) * scale
    f_nom = float(generator_costs(gen, A_n, B_n, model.C_S)[0] * scale)
    gamma = sol.gamma * scale
    checked = np.array([f_nom]) if req.method == "nominal" else f_grid
    _check_bound(req.method, "filter", checked, gamma)

    u = model.input_scale
    wave = truncate(sol.A, sol.B, u * sol.C, u * sol.D, req.pulse_length)
    w_grid = waveform_costs(wave.samples / u, ref, A_g, B_g, model.C_S) * scale
    w_nom = float(waveform_costs(wave.samples / u, ref, A_n, B_n, model.C_S)[0] * scale)
    _check_bound(req.method, f"waveform truncated to {req.pulse_length} samples (increase pulse_length)",
                 np.array([w_nom]) if req.method == "nominal" else w_grid, gamma)
    peak = float(np.max(np.abs(wave.samples)))
    if req.voltage_limit and peak > req.voltage_limit:
        raise DesignError(f"{req.method}: the pulse peaks at {peak:.4g} V > voltage_limit {req.voltage_limit:.4g} V; "
                          "use method 'fir' for a voltage-bounded pulse", sol.status)
    details = {"filter": {"A": sol.A, "B": sol.B, "C": u * sol.C, "D": u * sol.D, "order": sol.A.shape[0],
                          "pole_radius": radius, "recovery_condition": sol.condition},
               "filter_costs": {"nominal": f_nom, "vertices": f_grid[: grid.n_vertices].tolist(),
                                "grid_worst": float(np.max(f_grid))},
               "tail_energy": wave.tail_energy, "tail_fraction": wave.tail_fraction, "solver": sol.solver}
    return _result(req, model, grid, reference, wave.samples, w_grid, w_nom, gamma, sol.status, sol.seconds, details)


def _check_bound(method: str, what: str, costs: np.ndarray, gamma: float) -> None:
    worst = float(np.max(costs))
    if not np.isfinite(worst) or worst > gamma * (1 + CERT_RTOL) + 1e-12:
        raise DesignError(f"{method}: certificate not verified for the {what}: cost {worst:.6g} > bound {gamma:.6g}")


def _fir(req, model, grid, A_g, B_g, A_n, B_n, reference) -> dict:
    """Exchange-method minimax FIR (fir.py) in design units, voltage bound |u| <= voltage_limit."""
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
        costs = waveform_costs(beta, ref, A_g, B_g, model.C_S)
        worst = int(np.argmax(costs))
        if costs[worst] <= value * (1 + CERT_RTOL) or worst in active:
            break
        active.append(worst)
    scale = model.ref_norm_sq
    w_grid = costs * scale
    w_nom = float(waveform_costs(beta, ref, A_n, B_n, model.C_S)[0] * scale)
    if bound is not None:
        beta = np.clip(beta, -bound, bound)  # solver-accuracy overshoot only
    details = {"design_points": len(active), "design_value": value * scale, "solver": "CLARABEL",
               "note": "no LMI certificate for FIR pulses; gamma_upper is the dense-grid worst case"}
    return _result(req, model, grid, reference, beta * u, w_grid, w_nom, float(np.max(w_grid)), status, seconds,
                   details)


def _result(req, model, grid, reference, waveform, w_grid, w_nom, gamma, status, seconds, details) -> dict:
    no_pulse = model.ref_norm_sq  # u = 0: e = -y_ref for every model
    gamma_lower = float(np.max(w_grid))
    collapsed = gamma >= no_pulse * (1 - COLLAPSE_RTOL)
    worst = int(np.argmax(w_grid))
    vertex_costs = w_grid[: grid.n_vertices]
    peak = float(np.max(np.abs(waveform)))
    msg = [f"{req.method}: gamma_upper {gamma:.6g}, gamma_lower {gamma_lower:.6g} on {grid.size} grid points "
           f"({grid.kind}), nominal {w_nom:.6g}, no pulse {no_pulse:.6g}, max |u| {peak:.4g} V"]
    if req.method == "nominal":
        msg.append("gamma_upper (Lemma 1) bounds the nominal cost only")
    if collapsed:
        msg.append("robust design collapsed to the no-pulse bound (gamma_upper ~ ||H_ref||^2)")
    if reference.surrogate:
        msg.append(f"surrogate reference (ERA order {req.reference_order}, fit error {reference.fit_error:.3g})")
    else:
        msg.append(f"reference realised by ERA order {req.reference_order}, fit error {reference.fit_error:.3g}")
    details.update({"collapsed": bool(collapsed), "grid_size": grid.size, "grid_kind": grid.kind,
                    "worst_index": worst, "worst_is_vertex": worst < grid.n_vertices,
                    "worst_coordinates": grid.coordinates[worst].tolist(), "max_abs_u": peak,
                    "reference_fit_error": reference.fit_error, "reference_norm_sq": reference.norm_sq,
                    "surrogate_reference": reference.surrogate, "reference_samples": reference.samples})
    return {"success": True, "message": "; ".join(msg), "waveform": np.asarray(waveform, dtype=float).tolist(),
            "sample_time": req.sample_time, "gamma_upper": float(gamma), "gamma_lower": gamma_lower,
            "nominal_cost": w_nom, "vertex_costs": [float(v) for v in vertex_costs], "no_pulse_cost": float(no_pulse),
            "solver_status": status, "solve_seconds": float(seconds), "details": details}
