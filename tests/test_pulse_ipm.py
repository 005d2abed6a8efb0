"""The package's interior-point method (ilc_core.pulse.ipm) against Clarabel and against its own algebra.

Problems are built with cvxpy and handed to both solvers through the same SCS-layout data that sdp.solve
uses; the robust designs themselves are checked in test_pulse_design.py (which now run on this method).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from ilc_core.pulse import ipm
from ilc_core.pulse.sdp import CLARABEL_OPTIONS, lmi_margin, psd, solve


def _lmi_problem(seed: int, blocks: int = 3, n: int = 5, private: int = 3, shared: int = 4):
    """min t + 0.1 sum_k tr P_k s.t. per block k: t I + sum_j y_j S_kj + E P_k E' - F0_k >= 0, tr P_k <= c_k,
    |y| <= 2: bounded and strictly feasible, with Theorem 2's structure (t and y shared by all blocks, each
    P_k in one LMI and one LP row only)."""
    rng = np.random.default_rng(seed)
    t = cp.Variable()
    y = cp.Variable(shared)
    cons = []
    objective = t
    for _ in range(blocks):
        P = cp.Variable((private, private), symmetric=True)
        S = [(lambda M: M + M.T)(rng.standard_normal((n, n))) for _ in range(shared)]
        F0 = (lambda M: M + M.T)(rng.standard_normal((n, n)))
        embed = np.zeros((n, private))
        embed[:private, :private] = np.eye(private)
        lhs = t * np.eye(n) + sum(y[j] * S[j] for j in range(shared)) + embed @ P @ embed.T - F0
        cons += [psd(lhs), cp.trace(P) <= 1 + rng.random()]
        objective = objective + 0.1 * cp.trace(P)
    cons += [cp.norm(y, "inf") <= 2]
    return cp.Problem(cp.Minimize(objective), cons)


def _data(problem):
    data, chain, inverse = problem.get_problem_data(cp.SCS)
    dims = data["dims"]
    assert dims.zero == 0 and not dims.soc
    return data, dims, chain, inverse


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ipm_matches_clarabel_on_random_lmi_problems(seed):
    problem = _lmi_problem(seed)
    data, dims, _, _ = _data(problem)
    result = ipm.solve(data["A"], data["b"], data["c"], dims.nonneg, dims.psd)
    assert result.converged and result.gap < ipm.TOL_GAP, result.status
    problem.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
    ours = float(data["c"] @ result.x)
    assert ours == pytest.approx(problem.value, rel=ipm.TOL_GAP, abs=1e-7)
    # the slack is the LMI at x and lies in the cone: x is a feasible point
    assert np.allclose(result.s, data["b"] - data["A"] @ result.x, atol=1e-7)
    row = dims.nonneg
    assert np.all(result.s[:row] >= -1e-9)
    for n in dims.psd:
        t = n * (n + 1) // 2
        blk = ipm._PSDBlock(n, np.arange(row, row + t), sp.csr_matrix(data["A"]))
        assert np.linalg.eigvalsh(blk.mat(result.s[row:row + t]))[0] >= -1e-9
        row += t


def test_sdp_solve_takes_the_ipm_and_unpacks_a_feasible_point():
    problem = _lmi_problem(3)
    status, solver, _ = solve(problem, "random LMI")
    assert solver == "IPM" and status == "optimal"
    assert lmi_margin(problem.constraints) > 0  # the unpacked point satisfies its LMIs strictly
    value = problem.value
    problem.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
    assert value == pytest.approx(problem.value, rel=ipm.TOL_GAP)


def test_schur_block_equals_trace_formula():
    """M_ij = tr(B_i W B_j W) for the block's matrices B_j = mat(column j)."""
    rng = np.random.default_rng(4)
    n, m = 4, 6
    t = n * (n + 1) // 2
    A = sp.csr_matrix(rng.standard_normal((t, m)) * (rng.random((t, m)) < 0.4))
    blk = ipm._PSDBlock(n, np.arange(t), A)
    blk.use_columns(blk.cols)
    G = rng.standard_normal((n, n))
    W = G @ G.T + np.eye(n)
    B = [blk.mat(A[:, j].toarray().ravel()) for j in blk.cols]
    expected = np.array([[np.trace(Bi @ W @ Bj @ W) for Bj in B] for Bi in B])
    assert np.allclose(blk.schur(W), expected, rtol=1e-12, atol=1e-12)


def test_arrow_solve_equals_dense_solve():
    """The private/shared elimination solves the same system as a dense solve of the assembled M."""
    problem = _lmi_problem(5)
    data, dims, _, _ = _data(problem)
    A = sp.csr_matrix(data["A"])
    m, row, blocks = A.shape[1], dims.nonneg, []
    for n in dims.psd:
        blocks.append(ipm._PSDBlock(n, np.arange(row, row + n * (n + 1) // 2), A))
        row += n * (n + 1) // 2
    A_lp = A[np.arange(dims.nonneg), :].tocsc()
    system = ipm._SchurSystem(blocks, A_lp, m)
    assert sum(p.size for p in system.private) > 0 and system.shared.size > 0
    rng = np.random.default_rng(6)
    Ws = [(lambda G: G @ G.T + np.eye(blk.n))(rng.standard_normal((blk.n, blk.n))) for blk in blocks]
    weights = rng.random(dims.nonneg) + 0.5
    system.assemble(Ws, weights, 0.0)
    M = (A_lp.T @ sp.diags(weights) @ A_lp).toarray()
    for blk, W in zip(blocks, Ws):
        M[np.ix_(blk.cols, blk.cols)] += blk.schur(W)
    r = rng.standard_normal(m)
    assert np.allclose(system.matvec(r), M @ r, rtol=1e-10, atol=1e-10)
    assert np.allclose(system.solve(r), np.linalg.solve(M, r), rtol=1e-8, atol=1e-10)


def test_infeasible_problem_is_reported_not_raised():
    """t I >= I and t I <= -I: no point; the method must say 'failed' (sdp.solve then asks Clarabel)."""
    t = cp.Variable()
    problem = cp.Problem(cp.Minimize(t), [psd(t * np.eye(3) - np.eye(3)), psd(-np.eye(3) - t * np.eye(3))])
    data, dims, _, _ = _data(problem)
    result = ipm.solve(data["A"], data["b"], data["c"], dims.nonneg, dims.psd)
    assert not result.converged and result.status.startswith("failed")
