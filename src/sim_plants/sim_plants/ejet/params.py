"""Parameters of the e-jet models (params.yaml) and the quantities derived from them.

Derived in closed form: the critical meniscus position h* (eq. 2.38-2.42), the field
correction c_Eeq (eq. 2.16) and the continuous jetting coefficients (eq. 2.23, 2.30) from
the surrogate poles, DC gains and final-value margin of params.yaml.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from dataclasses import dataclass

import yaml

PARAMS_FILE = pathlib.Path(__file__).with_name("params.yaml")


def load_yaml() -> dict:
    return yaml.safe_load(PARAMS_FILE.read_text())


def critical_meniscus(gamma, h_N, r_M, xi_star, C, V_star) -> dict:
    """Critical meniscus position h* from Yarin's critical hyperbola (eq. 2.38-2.42).

    Returns a dict with alpha (2.39), beta (2.42), h_star (2.41), h_c_star (2.38) and the
    focal distance a from (2.37), all in m. With Table 2.1 and h_N = -150 um (errata A2):
    alpha = 87.86 um, beta = 24.80 um, h* = -27.16 um.
    """
    s = 1.0 - xi_star**2
    alpha = 2 * math.pi * gamma * h_N**2 * s * math.log((1 + xi_star) / (1 - xi_star)) ** 2 / (C * V_star) ** 2
    beta = math.sqrt(s * (alpha**2 * s - r_M**2 * xi_star**2))  # (2.42)
    h_star = alpha - beta / s - math.sqrt(2 * alpha * (alpha * s - beta) / s)  # (2.41)
    h_c = math.sqrt(alpha**2 + 2 * alpha * h_star) - alpha  # (2.38)
    a = (h_star - h_c) / xi_star  # (2.37)
    return {"alpha": alpha, "beta": beta, "h_star": h_star, "h_c_star": h_c, "a": a}


def xi_of_critical(a, h_c, r_M) -> float:
    """xi of the hyperbola through the nozzle edge (eq. 2.36); a check of (2.41)."""
    return (math.sqrt(r_M**2 + (a - h_c) ** 2) - math.sqrt(r_M**2 + (-a - h_c) ** 2)) / (2 * a)


@dataclass(frozen=True)
class EjetParams:
    """Physical, jetting and simulation parameters (SI units; see params.yaml)."""

    r_I0: float
    r_M: float
    L: float
    h_N: float
    rho: float
    mu: float
    gamma: float
    V_l: float
    epsilon: float
    g: float
    c_rI: float
    c_dE: float
    h_eq: float
    xi_star: float
    C_statvolt: float
    V_star: float
    V_h: float
    Q_f: float
    poles_Q: tuple
    G_Q: float
    tau_h: float
    h_final_margin: float
    delay: int

    @classmethod
    def from_file(cls, **overrides) -> EjetParams:
        data = load_yaml()
        values = {**data["physics"], **data["jetting"]}
        values["poles_Q"] = tuple(values["poles_Q"])
        values.update(overrides)
        return cls(**values)

    def replace(self, **changes) -> EjetParams:
        return dataclasses.replace(self, **changes)

    # --- derived ---------------------------------------------------------------------------
    @property
    def r_I(self) -> float:
        """Effective shaft radius r_I = c_rI r_I0 (eq. 2.11) [m]."""
        return self.c_rI * self.r_I0

    @property
    def flow_inertance(self) -> float:
        """pi r_I0^2 / (rho L) of eq. 2.6 [m^4 s^-2 Pa^-1 ... = m^3/s^2 per Pa]."""
        return math.pi * self.r_I0**2 / (self.rho * self.L)

    @property
    def viscous_resistance(self) -> float:
        """8 mu L / (pi r_I^4) of eq. 2.8 [Pa s / m^3]."""
        return 8 * self.mu * self.L / (math.pi * self.r_I**4)

    @property
    def meniscus_rate(self) -> float:
        """-2 / (pi r_M^2) of eq. 2.18 [1/m^2]: dh/dt = meniscus_rate * Q."""
        return -2.0 / (math.pi * self.r_M**2)

    @property
    def critical(self) -> dict:
        return critical_meniscus(self.gamma, self.h_N, self.r_M, self.xi_star, self.C_statvolt, self.V_star)

    @property
    def h_star(self) -> float:
        """Critical meniscus position h* (eq. 2.41) [m]."""
        return self.critical["h_star"]

    @property
    def c_Eeq(self) -> float:
        """Equilibrium field correction (eq. 2.16) [-]."""
        h, r_M = self.h_eq, self.r_M
        num = r_M * math.log(4 * h * (self.h_N - h) / r_M**2) * math.sqrt(-self.g * self.L * self.rho * r_M**2
                                                                           - 4 * self.gamma * h)
        return -num / (2 * math.sqrt(2 * self.epsilon) * h * self.V_l)

    @property
    def a_Q1(self) -> float:
        return float(sum(self.poles_Q))  # (2.26)

    @property
    def a_Q0(self) -> float:
        return float(-self.poles_Q[0] * self.poles_Q[1])  # (2.26)

    @property
    def b_Q(self) -> float:
        return -self.G_Q * self.a_Q0  # (2.48)

    @property
    def a_h0(self) -> float:
        return -1.0 / self.tau_h  # (2.47)

    @property
    def G_h(self) -> float:
        """DC gain of the meniscus jetting model (2.48), set so that at V_l the final value is
        h_N + margin (h* - h_N), above h* (the constraint 2.45 with margin)."""
        return self.h_final_margin * (self.h_star - self.h_N) / (self.V_l**2 - self.V_h**2)

    @property
    def b_h(self) -> float:
        return -self.G_h * self.a_h0  # (2.48)

    @property
    def volume_eq(self) -> float:
        """Meniscus volume at h_eq, -pi/2 r_M^2 h_eq (eq. 2.17) [m^3]."""
        return -0.5 * math.pi * self.r_M**2 * self.h_eq
