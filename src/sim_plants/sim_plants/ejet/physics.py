"""Build-up / relaxation physics of the e-jet meniscus (Spiegel eq. 2.6-2.21).

Every function accepts floats or CasADi symbols (it uses casadi.log/sqrt, which return
floats for float arguments), so the truth simulator, the control model and the tests share
one implementation. The field correction follows eq. 2.14-2.16 literally, not the printed
eq. 2.21 (errata A1): E = c_Eeq E_t,eq + c_dE (E_t - E_t,eq), E_t,eq = E_t(h_eq, V_l).
"""

from __future__ import annotations

import casadi as ca

from sim_plants.ejet.params import EjetParams


def curvature_radius(p: EjetParams, h):
    """Tip radius of curvature of the paraboloid meniscus, R = r_M^2 / (-2 h) (eq. 2.12) [m]."""
    return p.r_M**2 / (-2.0 * h)


def log_argument(p: EjetParams, h):
    """2 (h - h_N) / R = 4 h (h_N - h) / r_M^2, the argument of the log in eq. 2.13 [-].

    The paraboloid field model needs it > 1 (a positive field) and h < 0.
    """
    return 4.0 * h * (p.h_N - h) / p.r_M**2


def field_theoretical(p: EjetParams, h, V):
    """Unadjusted tip field of a paraboloid facing a plane, E_t (eq. 2.13) [V/m]."""
    R = curvature_radius(p, h)
    return 2.0 * V / (R * ca.log(log_argument(p, h)))


def field_equilibrium(p: EjetParams) -> float:
    """E_t,eq = E_t(h_eq, V_l) (eq. 2.15) [V/m]."""
    return field_theoretical(p, p.h_eq, p.V_l)


def field(p: EjetParams, h, V, c_dE, E_eq=None):
    """Adjusted field E = c_Eeq E_t,eq + c_dE (E_t - E_t,eq) (eq. 2.14-2.16) [V/m].

    ``E_eq`` is E_t,eq [V/m] where the caller has it already (the truth step takes it as a parameter
    instead of recomputing a log every step); None computes it from p.
    """
    E_eq = field_equilibrium(p) if E_eq is None else E_eq
    return p.c_Eeq * E_eq + c_dE * (field_theoretical(p, h, V) - E_eq)


def pressures(p: EjetParams, h, Q, V, c_dE, E_eq=None) -> dict:
    """The four pressures at the nozzle outlet (eq. 2.7-2.10) [Pa]; ``E_eq`` as in :func:`field`."""
    return {
        "gravity": p.rho * p.g * p.L,  # (2.7)
        "viscous": -p.viscous_resistance * Q,  # (2.8)
        "surface_tension": -2.0 * p.gamma / curvature_radius(p, h),  # (2.9) with (2.12): 4 gamma h / r_M^2
        "electric": 0.5 * p.epsilon * field(p, h, V, c_dE, E_eq) ** 2,  # (2.10)
    }


def flow_acceleration(p: EjetParams, h, Q, V2, c_dE, E_eq=None):
    """dQ/dt of build-up (c_dE < 1) or relaxation (c_dE = 1), eq. 2.6 / 2.20 [m^3/s^2].

    ``V2`` is the squared voltage V^2 [V^2] (the input of eq. 2.5 in these locations); ``E_eq`` as in
    :func:`field`.
    """
    P = pressures(p, h, Q, ca.sqrt(V2), c_dE, E_eq)
    return p.flow_inertance * (P["gravity"] + P["viscous"] + P["surface_tension"] + P["electric"])


def meniscus_velocity(p: EjetParams, Q):
    """dh/dt = -2 Q / (pi r_M^2) (eq. 2.18) [m/s]."""
    return p.meniscus_rate * Q
