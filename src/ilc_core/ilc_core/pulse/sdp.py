"""Shared SDP plumbing: solve with Clarabel (SCS as fallback), report status and time.

Strict LMIs M > 0 are imposed as M >= eps I in scaled design units (extraction A9); every result is
verified a posteriori by Lyapunov costs (design.py), so an inaccurate solve cannot pass unnoticed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

EPS = 1e-9
ACCEPTED = ("optimal", "optimal_inaccurate")
# faer: multi-threaded supernodal LDL, 4x faster than qdldl on the dense PSD-cone blocks that dominate
# the time (one (4n+1)(4n+2)/2 = 1225-dim cone per vertex for n = 12; ~2.4 s per interior-point iteration
# for Theorem 2 on 2 loaded cores). Tolerances 1e-6: at 1e-7/1e-8 the gap stalls near 1e-7 and Clarabel
# stops with AlmostSolved ("optimal_inaccurate"); at 1e-5 it stops two iterations early with primal and
# dual objectives agreeing but both still 1 % above the optimum (Lemma 1). The paper's LMI Lab runs at
# ~1e-2; the a-posteriori check guards the result.
CLARABEL_OPTIONS = {"direct_solve_method": "faer", "tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6}
SCS_OPTIONS = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 10_000}


@dataclass
class FilterSolution:
    """A rational pulse filter F = (A_F, B_F, C_F, D_F) in design coordinates and its LMI bound."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    gamma: float          # LMI bound on the squared H2 cost (design units)
    status: str
    seconds: float
    solver: str
    condition: float      # condition number of the matrix inverted in the recovery
    residual: float = 0.0  # largest relative LMI violation at the solver's point (lmi_residual)
    raw: dict = field(default_factory=dict)  # solver variables the filter was recovered from


class SolveError(RuntimeError):
    def __init__(self, message: str, status: str):
        super().__init__(message)
        self.status = status


def sym(M):
    """The symmetric part of a cvxpy square expression (makes >> well defined)."""
    return (M + M.T) / 2


def psd(M, eps: float = EPS):
    return sym(M) >> eps * np.eye(M.shape[0])


def lmi_residual(constraints) -> float:
    """Largest violation of ``constraints`` at the solver's point, relative to the size of their entries:
    max over constraints of residual / max(1, max |entry|) (residual = -lambda_min of an LMI, the excess
    of a scalar inequality). An inaccurate solve can report a bound its own LMIs do not satisfy."""
    worst = 0.0
    for c in constraints:
        scale = max([1.0] + [float(np.max(np.abs(a.value))) for a in c.args])
        worst = max(worst, float(np.max(c.residual)) / scale)
    return worst


def solve(problem: cp.Problem, what: str) -> tuple[str, str, float]:
    """Solve with Clarabel, then SCS if Clarabel fails; return (status, solver, seconds)."""
    t0 = time.perf_counter()
    status, solver = "not solved", ""
    for solver, opts in (("CLARABEL", CLARABEL_OPTIONS), ("SCS", SCS_OPTIONS)):
        try:
            problem.solve(solver=solver, **opts)
            status = problem.status
        except cp.error.SolverError as exc:
            status = f"solver error: {exc}"
        if status in ACCEPTED:
            break
    seconds = time.perf_counter() - t0
    if status not in ACCEPTED:
        kind = "infeasible" if status and "infeasible" in status else "failed"
        raise SolveError(f"{what} SDP {kind} (status {status!r} with {solver})", status)
    return status, solver, seconds
