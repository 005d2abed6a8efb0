"""Closed-form hybrid control model of the e-jet ejection and its explicit lifted inverse.

A discrete-time piecewise-defined model (Spiegel Def. 3.1) of the automaton of Sec. 2.2 at the
control rate T_s, written in closed form with the Heaviside selectors of ilc_core.hybrid
(Thm 3.1, eq. 3.4-3.6) so that lifting and CasADi differentiation work across locations.

State x = [h, Q, q, V, s, w_1..w_d] in absolute output coordinates: meniscus position h [m],
flow Q [m^3/s], q = dQ/dt [m^3/s^2], fluid volume outside the nozzle V [m^3], a latch s (1
once jetting happened, Remark 3.3: the location memory of eq. 2.40 as an extra state) and the
input delay buffer w_i = u(k-i) of eq. 2.30. Input u = V^2 - V_l^2 [V^2]. Output y = V.

Locations from delta = H([h - h*, s - 1/2]) (hyperplanes of eq. 3.3): build-up (1, 0),
jetting (0, 0) or (0, 1), relaxation (1, 1). Discretisation: forward Euler (as the
dissertation's Ch. 3/4 control models) except the jetting flow, updated semi-implicitly
(q first, then Q with the new q) so that u(k) reaches Q(k+1) in every location; then the
output V has relative degree 2 everywhere (V(k+2) = V(k+1) + T_s Q(k+1)). In absolute
coordinates the reset (2.43) is the identity on h and Q; q carries dQ/dt of f1 into jetting
(the reset's [0 1 0] f1 term) and is overwritten in relaxation (the reset's zeroing).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ilc_core.hybrid import closed_form
from ilc_core.nonlinear import CasadiLiftedMap, CasadiLiftedModel, Lifting
from sim_plants.ejet import physics as ph
from sim_plants.ejet.params import EjetParams

# Hyperplanes on z = [h, s] and the signatures of each location (Thm 3.1, Remark 3.2).
_P = [[1.0, 0.0], [0.0, 1.0]]
_LOCATIONS = ([[1, 0]], [[0, 0], [0, 1]], [[1, 1]])  # build-up, jetting, relaxation
_V2_FLOOR = 1.0  # [V^2] added to V^2 so that sqrt(V^2) stays differentiable at V = 0 (u = -V_l^2)
_E2_FLOOR = 1.0  # [V^2/m^2] the inverse's floor on the required E^2 (infeasible outputs)


class EjetControlModel:
    """The closed-form hybrid model at sample time ``T_s`` for ``n_samples`` per trial.

    Attributes
    ----------
    step : casadi.Function
        (x, u, p) -> x_next (p is an unused 1-vector, the ilc_core step signature).
    output : casadi.Function
        x -> V (volume outside the nozzle).
    x0 : numpy.ndarray
        Initial state (eq. 2.22): h_eq, no flow, V(0) = -pi/2 r_M^2 h_eq.
    """

    def __init__(self, params: EjetParams, sample_time: float, n_samples: int):
        self.params, self.T_s, self.n_samples = params, float(sample_time), int(n_samples)
        self.d = int(params.delay)
        self.n_x = 5 + self.d
        x, u, pp = ca.SX.sym("x", self.n_x), ca.SX.sym("u"), ca.SX.sym("p")
        self._select = closed_form(
            [lambda *a: a[0], lambda *a: a[1], lambda *a: a[2]], _P, [params.h_star, 0.5], _LOCATIONS,
            lambda *a: ca.vertcat(a[3][0], a[3][4]))
        self.step = ca.Function("ejet_model_step", [x, u, pp], [self._next(x, u)])
        self.output = ca.Function("ejet_model_output", [x], [x[3]])
        self.location = ca.Function("ejet_model_location", [x], [self._select(1, 2, 3, x)])
        self.x0 = np.zeros(self.n_x)
        self.x0[0], self.x0[3] = params.h_eq, params.volume_eq

    # --- location dynamics -----------------------------------------------------------------
    def _physics(self, x, u, c_dE, latch):
        """Build-up (c_dE < 1, latch 0) or relaxation (c_dE = 1, latch 1), eq. 2.20, Euler."""
        p, T = self.params, self.T_s
        h, Q, V = x[0], x[1], x[3]
        F = ph.flow_acceleration(p, h, Q, ca.fmax(u + p.V_l**2, 0.0) + _V2_FLOOR, c_dE)
        return ca.vertcat(h + T * ph.meniscus_velocity(p, Q), Q + T * F, F, V + T * Q, latch, self._shift(x, u))

    def _jetting(self, x, u):
        """Jetting LTI (eq. 2.31) around (h_N, Q_f), input V^2 - V_h^2; flow semi-implicit."""
        p, T = self.params, self.T_s
        h, Q, q, V = x[0], x[1], x[2], x[3]
        u2 = u + p.V_l**2 - p.V_h**2
        u2_d = (x[4 + self.d] if self.d else u) + p.V_l**2 - p.V_h**2  # u(k - d) (eq. 2.30)
        q_n = q + T * (p.a_Q1 * q + p.a_Q0 * (Q - p.Q_f) + p.b_Q * u2)
        h_n = h + T * (p.a_h0 * (h - p.h_N) + p.b_h * u2_d)
        return ca.vertcat(h_n, Q + T * q_n, q_n, V + T * Q, 1.0, self._shift(x, u))

    def _shift(self, x, u):
        return ca.vertcat(u, x[5 : 4 + self.d]) if self.d else ca.SX(0, 1)

    def _next(self, x, u):
        p = self.params
        return self._select(self._physics(x, u, p.c_dE, 0.0), self._jetting(x, u), self._physics(x, u, 1.0, 1.0),
                            x)

    # --- explicit inverse step -------------------------------------------------------------
    def _input_for_flow(self, x, Q_next):
        """u(k) that gives the flow Q(k+1) = Q_next from state x(k), per location."""
        p, T = self.params, self.T_s
        h, Q, q = x[0], x[1], x[2]

        def physics(c_dE):
            P = ph.pressures(p, h, Q, 0.0, c_dE)
            P_E = (Q_next - Q) / T / p.flow_inertance - (P["gravity"] + P["viscous"] + P["surface_tension"])
            E = ca.sqrt(ca.fmax(2 * P_E / p.epsilon, _E2_FLOOR))
            E_eq = ph.field_equilibrium(p)
            E_t = (E - p.c_Eeq * E_eq) / c_dE + E_eq  # invert eq. 2.14
            V = ca.fmax(E_t * ph.curvature_radius(p, h) * ca.log(ph.log_argument(p, h)) / 2, 0.0)  # invert 2.13
            return V**2 - _V2_FLOOR - p.V_l**2  # undo the forward model's floor

        q_n = (Q_next - Q) / T
        u2 = ((q_n - q) / T - p.a_Q1 * q - p.a_Q0 * (Q - p.Q_f)) / p.b_Q
        return self._select(physics(p.c_dE), u2 - p.V_l**2 + p.V_h**2, physics(1.0), x)

    def inverse_step(self) -> ca.Function:
        """(x(k), y(k+2)) -> (x(k+1), u(k)): the model inverse for relative degree 2."""
        x, y = ca.SX.sym("x", self.n_x), ca.SX.sym("y")
        V_next = x[3] + self.T_s * x[1]  # V(k+1), fixed by the state
        u = self._input_for_flow(x, (y - V_next) / self.T_s)
        return ca.Function("ejet_inverse_step", [x, y], [self._next(x, u), u])

    # --- lifted objects --------------------------------------------------------------------
    def lifted_model(self) -> CasadiLiftedModel:
        """Lifted model u(0..n-3) -> V(2..n-1) (eq. 3.11) with AD Jacobian products."""
        # mu = 2 by construction (see the module docstring; tested): find_relative_degree's
        # absolute tolerance (1e-12) is far above dV(2)/du(0) ~ 1e-21 m^3/V^2 in SI units.
        return CasadiLiftedModel(self.step, self.output, self.x0, self.n_samples,
                                 params=np.zeros((self.n_samples - 1, 1)), relative_degree=2,
                                 name="e-jet control model")

    def lifted_inverse(self) -> CasadiLiftedMap:
        """Explicit causal lifted inverse V(2..n-1) -> u(0..n-3) (for ILILC, eq. 4.19).

        The model's inverse has no unstable internal dynamics (the jetting flow poles and
        the meniscus integrator), so plain causal inversion is already a stable inverse.
        """
        lifting = Lifting(self.n_samples, 2)
        y = ca.MX.sym("y", lifting.size)
        scan = self.inverse_step().mapaccum("ejet_inverse", lifting.size)
        _, u = scan(ca.DM(self.x0), y.T)
        return CasadiLiftedMap(lifting, y, u.T, name="e-jet lifted inverse")
