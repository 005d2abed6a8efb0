"""Lifted model of a SISO time-varying nonlinear state recursion (Spiegel eq. 3.8-3.14).

    x(k+1) = f(x(k), u(k), p(k)),   y(k) = h(x(k)),   x(0) = x0,

with p(k) known per-step parameters (the reference entering through feedback, the time
index, ...). The lifted model maps u_l = u(0..n-1-mu) to y_l = y(mu..n-1) (eq. 3.11-3.12).
The recursion is a CasADi ``mapaccum``, so the graph, its JVP and its VJP are O(n). The
dense Jacobian (Newton ILC, test oracle) is the lifted linearisation (eq. 4.13-4.18): the
per-step Jacobians A(k), B(k), C(k+1) come from one mapped CasADi call and all M impulse
responses are propagated together, O(n^2 n_x) flops without a symbolic N x N graph.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ilc_core.nonlinear.lifted import CasadiLiftedMap, as_sx
from ilc_core.nonlinear.lifting import Lifting, RelativeDegreeError


def _step_with_output(step: ca.Function, output: ca.Function) -> ca.Function:
    x = ca.MX.sym("x", step.size1_in(0))
    u = ca.MX.sym("u", 1)
    p = ca.MX.sym("p", step.size1_in(2))
    xn = step(x, u, p)
    return ca.Function("step_y", [x, u, p], [xn, output(xn)])


def _check_step(step: ca.Function, output: ca.Function, x0: np.ndarray) -> None:
    if step.n_in() != 3 or step.n_out() != 1:
        raise ValueError("step must be a casadi.Function (x, u, p) -> x_next")
    if step.size1_in(0) != x0.size or step.size1_out(0) != x0.size or step.size1_in(1) != 1:
        raise ValueError(f"step must map (x[{x0.size}], u[1], p) -> x_next[{x0.size}]")
    if output.n_in() != 1 or output.size1_in(0) != x0.size or output.numel_out(0) != 1:
        raise ValueError(f"output must be a casadi.Function x[{x0.size}] -> y[1]")


def find_relative_degree(step: ca.Function, output: ca.Function, x0, params=None, max_degree: int | None = None,
                         tol: float = 1e-12) -> int:
    """Smallest mu >= 1 with d y(mu) / d u(0) != 0 (eq. 3.9-3.10: the Jacobian's diagonal).

    The derivative is evaluated from x0 at u = 0 and at three pseudo-random input sequences, so
    a dependence that is only structural (e.g. u in a selector's argument with a zero
    coefficient, whose derivative is 0 almost everywhere) does not count.

    Raises
    ------
    RelativeDegreeError
        If no such mu <= max_degree (default n_x + 1) exists, or the derivative vanishes at
        the nominal point u = 0 but not elsewhere (the model is singular there).
    """
    x0 = np.asarray(x0, dtype=np.float64).ravel()
    n_p = step.size1_in(2)
    max_degree = x0.size + 1 if max_degree is None else int(max_degree)
    params = np.zeros((max_degree, n_p)) if params is None else np.asarray(params, dtype=np.float64)
    u = [ca.MX.sym(f"u{k}") for k in range(max_degree)]
    points = [np.zeros(max_degree), *np.random.default_rng(0).standard_normal((3, max_degree))]
    x = ca.MX(ca.DM(x0))
    for mu in range(1, min(max_degree, params.shape[0]) + 1):
        x = step(x, u[mu - 1], ca.DM(params[mu - 1]))
        y = output(x)
        if not ca.depends_on(y, u[0]):
            continue
        d = ca.Function("d", u, [ca.jacobian(y, u[0])])
        dy = np.array([float(d(*pt)) for pt in points])
        if not np.all(np.isfinite(dy)):
            raise RelativeDegreeError(f"d y({mu})/d u(0) is not finite near the nominal point")
        if abs(dy[0]) > tol:
            return mu
        if np.any(np.abs(dy[1:]) > tol):
            raise RelativeDegreeError(f"d y({mu})/d u(0) = 0 at the nominal point u = 0 but not elsewhere: "
                                      "the model is singular there")
    if params.shape[0] < max_degree:
        raise RelativeDegreeError(f"no relative degree <= {params.shape[0]} within the {params.shape[0]} step(s) "
                                  "given: the trial is too short to find it")
    raise RelativeDegreeError(f"no relative degree <= {max_degree}: the output never depends on the input")


class CasadiLiftedModel(CasadiLiftedMap):
    """Lifted model u_l -> y_l of a state recursion, with O(n) JVP/VJP and a dense Jacobian.

    Parameters
    ----------
    step : casadi.Function
        (x[n_x], u[1], p[n_p]) -> x_next[n_x]; may be a closed-form hybrid map.
    output : casadi.Function
        x[n_x] -> y[1] (eq. 3.8b).
    x0 : array_like, shape (n_x,)
        Initial state, the same every trial (A3.2).
    n_samples : int
        Samples per trial n (k = 0..n-1).
    params : array_like, shape (n-1, n_p), optional
        p(k) for the steps k = 0..n-2 (zeros by default).
    relative_degree : int, optional
        mu; found by :func:`find_relative_degree` when omitted.
    """

    def __init__(self, step: ca.Function, output: ca.Function, x0, n_samples: int, params=None,
                 relative_degree: int | None = None, name: str = "lifted model"):
        x0 = np.asarray(x0, dtype=np.float64).ravel()
        _check_step(step, output, x0)
        n_steps = int(n_samples) - 1
        n_p = step.size1_in(2)
        params = np.zeros((n_steps, n_p)) if params is None else np.asarray(params, dtype=np.float64)
        if params.shape != (n_steps, n_p):
            raise ValueError(f"params must have shape ({n_steps}, {n_p}), got {params.shape}")
        if not np.all(np.isfinite(params)) or not np.all(np.isfinite(x0)):
            raise ValueError("params and x0 must be finite")
        mu = find_relative_degree(step, output, x0, params) if relative_degree is None else int(relative_degree)
        lifting = Lifting(int(n_samples), mu)
        self.step, self.output, self.x0, self.params = step, output, x0, params
        u_l = ca.MX.sym("u", lifting.size)
        sim = as_sx(_step_with_output(step, output)).mapaccum("sim", n_steps)
        u_seq = ca.vertcat(u_l, ca.MX.zeros(n_steps - lifting.size))  # u(n-mu..n-2) act after the trial
        _, y_seq = sim(ca.DM(x0), u_seq.T, ca.DM(params.T))  # y(1..n-1)
        super().__init__(lifting, u_l, y_seq[mu - 1 :].T, name=name)
        self._lin = self._linearisation_map(step, output, n_steps)
        self._u_seq = lambda u: np.concatenate([u, np.zeros(n_steps - lifting.size)])

    @staticmethod
    def _linearisation_map(step, output, n_steps):
        """mapaccum of (x, u, p) -> (x_next, df/dx, df/du, dh/dx at x_next) (eq. 4.15)."""
        x, u = ca.MX.sym("x", step.size1_in(0)), ca.MX.sym("u", 1)
        p = ca.MX.sym("p", step.size1_in(2))
        xn = step(x, u, p)
        dh = ca.Function("dh", [x], [ca.jacobian(output(x), x)])
        lin = ca.Function("lin", [x, u, p], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u), dh(xn)])
        return as_sx(lin).mapaccum("lin_sim", n_steps)

    def _jacobian(self, u_l):
        """Dense lifted Jacobian by the linearised recursion (eq. 4.16-4.18), numerator layout."""
        nx, mu, M = self.x0.size, self.lifting.mu, self.lifting.size
        _, A, B, C = self._lin(ca.DM(self.x0), self._u_seq(u_l)[None, :], ca.DM(self.params.T))
        A = np.asarray(A).reshape(nx, -1, nx).transpose(1, 0, 2)  # (steps, nx, nx)
        B, C = np.asarray(B).T, np.asarray(C).reshape(-1, nx)  # (steps, nx), (steps, nx)
        J = np.zeros((M, M))
        S = np.zeros((nx, M))  # d x(k) / d u_l
        for k in range(A.shape[0]):  # step k: x(k+1) = f(x(k), u(k)), y(k+1) = h(x(k+1))
            S = A[k] @ S
            if k < M:
                S[:, k] += B[k]
            if k + 1 >= mu:
                J[k + 1 - mu] = C[k] @ S
        return J

    def simulate(self, u) -> np.ndarray:
        """Full-length model output y(0..n-1) for a full-length input (y(k<mu) from x0)."""
        u = np.asarray(u, dtype=np.float64)
        return self.lifting.full_output(self.value(self.lifting.input(u)), head=self._free_head())

    def _free_head(self):
        x, head = ca.DM(self.x0), [float(self.output(ca.DM(self.x0)))]
        for k in range(self.lifting.mu - 1):
            x = self.step(x, 0.0, ca.DM(self.params[k]))
            head.append(float(self.output(x)))
        return np.array(head)
