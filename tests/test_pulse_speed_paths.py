"""The numerics that let the package's interior-point method (ilc_core.pulse.ipm) answer the feasible
half-size polytope itself (issue 15): the Schur solve's regularisation relative to each diagonal entry and
its refinement while it gains, checked against dense solves; and the order-8 designs on the half-size
polytope against the results recorded before the change (docs/pulse.md, Reproduction: Theorem 1 certified
14.41, synthesis 19.73, grid 13.43; Theorem 2 certified 13.39, grid 11.38, where Clarabel had to answer the
synthesis and its point was not strictly feasible). Speed itself is measured in bench/bench_pulse.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from ilc_core.pulse import ipm
from ilc_core.pulse.analysis import LMI_MARGIN
from sim_plants.inkjet import channel


def _badly_scaled_system(seed: int, scales: np.ndarray):
    """An arrow-structured Schur system (2 PSD blocks with private variables, shared ones) whose variables are
    scaled by ``scales``: M = S M0 S with M0 well conditioned, as near the optimum where the variables' Schur
    entries differ by decades."""
    rng = np.random.default_rng(seed)
    n, private, shared = 4, 3, 4
    m = 2 * private + shared
    rows, cols, vals, row = [], [], [], 0
    t = n * (n + 1) // 2
    for k in range(2):
        for j in [*range(k * private, (k + 1) * private), *range(2 * private, m)]:
            for r in rng.choice(t, size=4, replace=False):
                rows.append(row + r)
                cols.append(j)
                vals.append(rng.standard_normal() * scales[j])
        row += t
    A = sp.csr_matrix((vals, (rows, cols)), shape=(row, m))
    blocks = [ipm._PSDBlock(n, np.arange(k * t, (k + 1) * t), A) for k in range(2)]
    system = ipm._SchurSystem(blocks, sp.csc_matrix((0, m)), m)
    Ws = [(lambda G: G @ G.T + np.eye(n))(rng.standard_normal((n, n))) for _ in blocks]
    system.assemble(Ws, np.zeros(0), ipm.REGULARISATION)
    M = np.zeros((m, m))
    for blk, W in zip(blocks, Ws):
        M[np.ix_(blk.cols, blk.cols)] += blk.schur(W)
    return system, M


@pytest.mark.parametrize("seed", [0, 1])
def test_schur_solve_is_accurate_on_badly_scaled_variables(seed):
    """Variables scaled from 1e-6 to 1e6 (Schur diagonal 1e-12 .. 1e12): the solve of M x = r has a residual at
    rounding level and equals the dense solve of the equilibrated system. A shift of 1e-13 times the largest
    diagonal entry (the former regularisation) is 0.1 here, 1e11 times the smallest diagonal entry."""
    scales = np.logspace(-6, 6, 10)[np.random.default_rng(seed + 10).permutation(10)]
    system, M = _badly_scaled_system(seed, scales)
    assert system.private[0].size and system.shared.size
    d = 1 / np.sqrt(np.diag(M))
    assert np.linalg.cond(d[:, None] * M * d[None, :]) < 1e8          # well conditioned once equilibrated
    r = np.random.default_rng(seed + 20).standard_normal(M.shape[0]) * np.diag(M) ** 0.5
    x = system.solve(r)
    expected = d * np.linalg.solve(d[:, None] * M * d[None, :], d * r)
    assert np.linalg.norm(M @ x - r) <= 1e-12 * np.linalg.norm(r)
    assert np.allclose(x / d, expected / d, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected / d)))


def test_refinement_stops_when_it_no_longer_gains():
    """An exactly factored system needs no refinement step: the first solve is already at rounding level, and the
    answer is the dense solve (the loop must not make it worse)."""
    system, M = _badly_scaled_system(3, np.ones(10))
    r = np.random.default_rng(4).standard_normal(M.shape[0])
    x = system.solve(r)
    assert np.allclose(x, np.linalg.solve(M, r), rtol=1e-10, atol=1e-12)


def _half_design(method: str) -> dict:
    from ilc_core.pulse.design import run_design
    from ilc_core.pulse.request import PulseRequest

    vnum, vden = channel.vertex_models(0.5 * channel.vertices())
    return run_design(PulseRequest(method=method, plant_preset="khalate2012", vertex_numerators=vnum.tolist(),
                                   vertex_denominators=vden.tolist()).validate())


@pytest.mark.slow
def test_order8_theorem2_on_the_half_size_polytope_answered_by_the_ipm():
    """Feasible polytope, order-8 reference: the own method answers the synthesis (before: it stalled at gap 3e-4
    and Clarabel answered with a point that was not strictly feasible), its point is strictly feasible, so the
    synthesis bound is quoted; the certified bound of the returned samples is the recorded 13.39 and covers the
    grid; the filter bound lies below the synthesis bound (full slack, one more degree of freedom)."""
    r = _half_design("robust-pdlf")
    cert = r["certificate"]
    assert r["details"]["solver"] == "IPM" and r["solver_status"] == "optimal"
    assert cert["synthesis_lmi_margin"] > LMI_MARGIN and cert["synthesis_bound"] is not None
    assert r["gamma_upper"] == pytest.approx(13.39, abs=0.005)
    assert r["grid_worst_case"] == pytest.approx(11.38, abs=0.005)
    assert r["grid_worst_case"] <= r["gamma_upper"]
    assert cert["filter_bound"] <= cert["synthesis_bound"] * (1 + ipm.TOL_GAP)
    assert cert["synthesis_bound"] <= r["gamma_upper"] * (1 + 1e-3)


@pytest.mark.slow
def test_order8_theorem1_on_the_half_size_polytope_is_certified():
    """Theorem 1 (quadratically stable polytope) at order 8 on the own method: the recorded 14.41 certified,
    19.73 synthesis, grid 13.43 (below both)."""
    r = _half_design("robust-common")
    cert = r["certificate"]
    assert r["details"]["solver"] == "IPM" and r["details"]["analysis_solver"] == "IPM"
    assert r["gamma_upper"] == pytest.approx(14.41, abs=0.005)
    assert cert["synthesis_bound"] == pytest.approx(19.73, abs=0.005)
    assert r["grid_worst_case"] == pytest.approx(13.43, abs=0.005) and r["grid_worst_case"] <= r["gamma_upper"]


def _analysis_data(seed: int, n: int = 4, vertices: int = 3):
    from ilc_core.pulse.analysis import _conic_data

    rng = np.random.default_rng(seed)
    A0 = rng.standard_normal((n, n))
    A0 *= 0.9 / np.max(np.abs(np.linalg.eigvals(A0)))
    A = np.array([A0 * (1 - 0.02 * v) for v in range(vertices)])
    return _conic_data(A, rng.standard_normal((vertices, n)), rng.standard_normal(n), 1e-7), vertices, 2 * n + 1


def test_solve_conic_falls_back_to_clarabel_with_the_same_optimum(monkeypatch):
    """The analysis LMI data (SCS layout, assembled without cvxpy) solved by the IPM and, with the IPM limited to
    no iteration, by Clarabel after the row permutation to its triangle order: the same optimal W within the
    tolerances (IPM gap 2e-4, Clarabel 1e-6), and Clarabel's point satisfies every cone of the SCS data to its
    feasibility tolerance (1e-6 relative; 10x allowed)."""
    from ilc_core.pulse.sdp import CLARABEL_OPTIONS, solve_conic

    (A, b, c), V, N = _analysis_data(7)
    x_ipm, _, solver, _ = solve_conic(A, b, c, V, [N] * V, "test")
    assert solver == "IPM"
    monkeypatch.setattr(ipm, "MAX_ITER", 0)
    x_cl, status, solver, _ = solve_conic(A, b, c, V, [N] * V, "test")
    assert solver == "CLARABEL" and status.startswith("optimal")
    assert c @ x_cl == pytest.approx(c @ x_ipm, rel=ipm.TOL_GAP)
    s = b - A @ x_cl
    tol = 10 * CLARABEL_OPTIONS["tol_feas"]
    assert np.all(s[:V] >= -tol * max(1.0, np.max(np.abs(s[:V]))))
    for k in range(V):
        blk = ipm._PSDBlock(N, V + k * N * (N + 1) // 2 + np.arange(N * (N + 1) // 2), sp.csr_matrix(A))
        S = blk.mat(s[blk.rows])
        assert np.linalg.eigvalsh(S)[0] >= -tol * max(1.0, np.linalg.norm(S, 2))


def test_solve_conic_reports_an_infeasible_problem():
    """t I >= I and t I <= -I: neither solver finds a point; a SolveError naming the problem, no traceback."""
    from ilc_core.pulse.sdp import SolveError, solve_conic

    n = 3
    i, j = np.array([(i, j) for j in range(n) for i in range(j, n)]).T
    diag = (i == j).astype(float)
    A = sp.csr_matrix(np.r_[-diag, diag][:, None])          # s = [t I - I; -I - t I] (svec)
    b = np.r_[-diag, -diag]
    with pytest.raises(SolveError, match="infeasible test SDP|test SDP failed"):
        solve_conic(A, b, np.array([1.0]), 0, [n, n], "infeasible test")
