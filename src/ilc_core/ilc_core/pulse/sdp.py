"""Shared SDP plumbing: solve with the package's interior-point method (ipm.py) where the problem is
an LMI problem, else or on its failure with Clarabel (SCS as last fallback); report status and time.
solve() takes a cvxpy problem (Lemma 1 and Theorem 1); solve_conic() data already in SCS's layout (Theorem 2,
lmi_pdlf.py, and the analysis LMIs of analysis.py, assembled without cvxpy), with the same chain except the
SCS step.

Strict LMIs M > 0 are imposed as M >= eps I in scaled design units (extraction A9). A synthesis point is a
bound only if its LMIs hold strictly at the solver's point (lmi_margin > 0 with a margin, design.py); the
number reported for a pulse is always the fixed-filter analysis of analysis.py, so an inaccurate solve
cannot pass unnoticed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ilc_core.pulse import ipm

EPS = 1e-9
ACCEPTED = ("optimal", "optimal_inaccurate")
# Clarabel (the fallback of ipm.py) with faer: multi-threaded supernodal LDL, 4x faster than qdldl on the
# dense PSD-cone blocks that dominate the time (one (4n+1)(4n+2)/2 = 1225-dim cone per vertex for n = 12;
# ~2.4 s per interior-point iteration for Theorem 2 on 2 loaded cores). Tolerances 1e-6: at 1e-7/1e-8 the
# gap stalls near 1e-7 and Clarabel stops with AlmostSolved ("optimal_inaccurate"); at 1e-5 it stops two
# iterations early with primal and dual objectives agreeing but both still 1 % above the optimum (Lemma 1).
# The paper's LMI Lab runs at ~1e-2; the strict check (lmi_margin) and the analysis of analysis.py guard the result.
CLARABEL_OPTIONS = {"direct_solve_method": "faer", "tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6}
# Second attempt when Clarabel fails at full accuracy (Theorem 1 at n = 12 ends in NumericalError near
# the optimum while Q - Z turns ill-conditioned): a 1e-3 gap, close to the paper's LMI Lab accuracy
# (~1e-2), with feasibility still 1e-5; the status says so, and its point is a bound only if strictly feasible.
CLARABEL_RELAXED = {"direct_solve_method": "faer", "tol_gap_abs": 1e-3, "tol_gap_rel": 1e-3, "tol_feas": 1e-5}
SCS_OPTIONS = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 10_000}
# Clarabel's statuses in cvxpy's words (as solve() reports them)
CLARABEL_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate", "PrimalInfeasible": "infeasible",
                   "AlmostPrimalInfeasible": "infeasible_inaccurate", "DualInfeasible": "unbounded",
                   "AlmostDualInfeasible": "unbounded_inaccurate"}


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
    margin: float = 0.0   # smallest relative eigenvalue of its LMIs at the solver's point (lmi_margin)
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


def matrix_margin(M: np.ndarray) -> float:
    """lambda_min(M) / max(1, ||M||_2) of a symmetric M: > 0 means M > 0, relative to its size."""
    return float(np.linalg.eigvalsh(M)[0]) / max(1.0, float(np.linalg.norm(M, 2)))


def lmi_margin(constraints) -> float:
    """Smallest matrix_margin of the LMIs among ``constraints`` at the solver's point, M the matrix of psd()
    (its EPS I added back); a solver's point may violate the LMIs it reports as solved."""
    worst = np.inf
    for c in constraints:
        if isinstance(c, cp.constraints.PSD):
            M = c.args[0].value
            worst = min(worst, matrix_margin((M + M.T) / 2 + EPS * np.eye(M.shape[0])))
    return worst


def svec_position(row: np.ndarray, col: np.ndarray, n: int):
    """Index of entry (row, col), row >= col, in SCS's svec of an n x n symmetric matrix (lower triangle by
    columns), and its weight (1 on the diagonal, sqrt 2 off it)."""
    return col * n - col * (col - 1) // 2 + row - col, np.where(row == col, 1.0, np.sqrt(2.0))


def lmi_constants(V: int, N: int, eps: float) -> np.ndarray:
    """b of V linear rows (0) followed by V PSD blocks of order N, each M_i - eps I whose constant part is -1 in
    its last diagonal entry (the -1 of 2 Ld - 1 in analysis.py, of 2 L33 - 1 in lmi_pdlf.py), SCS layout."""
    b = np.zeros(V + V * N * (N + 1) // 2)
    diag, _ = svec_position(np.arange(N), np.arange(N), N)
    const = np.full(N, -eps)
    const[-1] -= 1.0
    for v in range(V):
        b[V + v * N * (N + 1) // 2 + diag] = const
    return b


def solve(problem: cp.Problem, what: str) -> tuple[str, str, float]:
    """Solve with ipm.py, then Clarabel, Clarabel at a 1e-3 gap, then SCS; return (status, solver, seconds).

    A status from a fallback attempt is suffixed with it, e.g. "optimal (gap 1e-3)"."""
    t0 = time.perf_counter()
    status = _solve_ipm(problem)
    if status is not None:
        return status, "IPM", time.perf_counter() - t0
    status, solver = "not solved", ""
    attempts = (("CLARABEL", CLARABEL_OPTIONS, ""), ("CLARABEL", CLARABEL_RELAXED, " (gap 1e-3)"),
                ("SCS", SCS_OPTIONS, " (SCS fallback)"))
    for solver, opts, note in attempts:
        try:
            problem.solve(solver=solver, **opts)
            status = problem.status
        except cp.error.SolverError as exc:
            status = f"solver error: {exc}"
        if status in ACCEPTED:
            status += note
            break
    seconds = time.perf_counter() - t0
    if not status.startswith(ACCEPTED):
        kind = "infeasible" if status and "infeasible" in status else "failed"
        raise SolveError(f"{what} SDP {kind} (status {status!r} with {solver})", status)
    return status, solver, seconds


def solve_conic(A, b: np.ndarray, c: np.ndarray, nonneg: int, psd: list[int], what: str):
    """min c'x s.t. b - A x in R^nonneg_+ x S^psd_+ (SCS layout, ipm.py's doc) without cvxpy: ipm.py, then
    Clarabel, then Clarabel at a 1e-3 gap (as solve()); returns (x, status, solver, seconds), SolveError if none."""
    t0 = time.perf_counter()
    result = ipm.solve(A, b, c, nonneg, psd)
    if result.converged:
        return result.x, result.status, "IPM", time.perf_counter() - t0
    import clarabel

    order = np.concatenate([np.arange(nonneg)] + _upper_rows(nonneg, psd))
    cones = [clarabel.NonnegativeConeT(nonneg)] + [clarabel.PSDTriangleConeT(n) for n in psd]
    A_c, b_c = sp.csc_matrix(sp.csr_matrix(A)[order]), np.asarray(b, dtype=float)[order]
    status = "not solved"
    for options, note in ((CLARABEL_OPTIONS, ""), (CLARABEL_RELAXED, " (gap 1e-3)")):
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for key, value in options.items():
            setattr(settings, key, value)
        solution = clarabel.DefaultSolver(sp.csc_matrix((c.size, c.size)), np.asarray(c, dtype=float), A_c, b_c,
                                          cones, settings).solve()
        status = CLARABEL_STATUS.get(str(solution.status), str(solution.status))
        if status in ACCEPTED:
            return np.asarray(solution.x), status + note, "CLARABEL", time.perf_counter() - t0
    kind = "infeasible" if "infeasible" in status else "failed"
    raise SolveError(f"{what} SDP {kind} (status {status!r} with CLARABEL; {result.status} with IPM)", status)


def _upper_rows(offset: int, psd: list[int]) -> list[np.ndarray]:
    """Per PSD block, the SCS rows (lower triangle by columns) in Clarabel's order (upper triangle by columns):
    entry (i, j), i <= j, of the symmetric matrix is SCS's (j, i); both scale off-diagonals by sqrt 2."""
    out = []
    for n in psd:
        i, j = np.triu_indices(n)
        order = np.lexsort((i, j))                       # by column j, then row i
        lo_row, lo_col = j[order], i[order]              # the same entry in the lower triangle
        out.append(offset + lo_col * n - lo_col * (lo_col - 1) // 2 + lo_row - lo_col)
        offset += n * (n + 1) // 2
    return out


def _solve_ipm(problem: cp.Problem) -> str | None:
    """ipm.solve on cvxpy's SCS-layout data of an LMI problem (nonnegative and PSD cones only); the
    solution is unpacked into the problem's variables. None when it does not apply or does not converge."""
    if not any(isinstance(c, cp.constraints.PSD) for c in problem.constraints):
        return None  # e.g. the FIR minimax (second-order cones): not compiled for nothing
    data, chain, inverse = problem.get_problem_data(cp.SCS)
    dims = data["dims"]
    if dims.zero or dims.soc or dims.exp or dims.p3d or dims.pnd or not dims.psd:
        return None
    result = ipm.solve(data["A"], data["b"], data["c"], dims.nonneg, dims.psd)
    if not result.converged:
        return None
    info = {"status_val": 1, "solve_time": 1e3 * result.seconds, "setup_time": 0.0, "iter": result.iterations,
            "pobj": float(data["c"] @ result.x)}
    problem.unpack_results({"x": result.x, "y": result.z, "s": result.s, "info": info}, chain, inverse)
    return result.status
