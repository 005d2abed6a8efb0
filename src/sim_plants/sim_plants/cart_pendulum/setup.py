"""Setup of the cart-pendulum (Ch. 4): surrogate reference, perturbed noisy truth, laws on
the Table 4.1 control model (ILILC with Picard stable inversion, gradient, Newton, ...)."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import yaml

from ilc_core.inversion import PicardStableInverse
from ilc_core.law import Law, LawError
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.newton import NewtonLaw
from ilc_core.laws.none import NoLearningLaw
from ilc_core.laws.stable_inversion import StableInversionLaw
from ilc_core.nonlinear import CasadiLiftedModel
from ilc_core.problem import number_option
from sim_plants.cart_pendulum import model as cp
from sim_plants.msd.perturb import relative_error
from sim_plants.plant import Plant, PlantSetup

PARAMS = yaml.safe_load((pathlib.Path(__file__).with_name("params.yaml")).read_text())
_M_FINAL = {"m_final": f"Picard iterations of the stable inverse (Procedure 4.1) [-]; default {PARAMS['m_final']}"}
LAW_OPTIONS = {"ililc": _M_FINAL, "stable-inversion": _M_FINAL, "newton": {}, "feedback": {},  # per law
               "gradient": {"gamma": f"gradient ILC step (Sec. 4.4.3) [-]; default {PARAMS['gradient_gamma']}"}}
TS, G = float(PARAMS["sample_time"]), float(PARAMS["gravity"])
NOMINAL = cp.CartPendulumParams.from_dict(PARAMS["control_model"])


def rest_to_rest(n_samples: int, lead: int, move: int, trail: int, amplitude: float) -> np.ndarray:
    """Minimum-jerk out-and-back move: zeros, rise, hold, return, zeros (SURROGATE of Fig. 4.2)."""
    hold = n_samples - lead - trail - 2 * move
    if hold < 0 or min(lead, move, trail) < 1:
        raise ValueError(f"reference segments do not fit in {n_samples} samples")
    s = np.arange(move + 1) / move
    rise = amplitude * (10 * s**3 - 15 * s**4 + 6 * s**5)
    r = np.concatenate([np.zeros(lead), rise, np.full(hold, amplitude), rise[::-1], np.zeros(trail - 2)])
    return r[:n_samples]


class CartPendulumPlant(Plant):
    """Truth: the recursion with perturbed parameters, force and measurement noise (A24)."""

    name = "cart-pendulum"

    def __init__(self, reference, params: cp.CartPendulumParams, seed=0, noise=True):
        super().__init__(TS, len(reference), PARAMS["input_limits"], seed)
        self.reference, self.params, self.noise = np.asarray(reference, dtype=float), params, bool(noise)

    def _simulate(self, u):
        n = self.n_samples
        sc = PARAMS["process_noise"] if self.noise else 0.0
        sy = PARAMS["measurement_noise"] if self.noise else 0.0
        X = cp.simulate(self.params, self.reference, u, TS, G, sc * self.rng.standard_normal(n))
        return X[:, 0] + sy * self.rng.standard_normal(n)  # (4.57): the ILC sees y + omega_y


class CartPendulumSetup(PlantSetup):
    name = "cart-pendulum"
    units = {"input": "m", "output": "m"}  # reference adjustment (4.56), tip position
    laws = ("ililc", "gradient", "newton", "stable-inversion", "feedback")
    law_options = LAW_OPTIONS
    default_law = "ililc"
    sample_time = TS

    def default_reference(self):
        ref = PARAMS["reference"]
        return rest_to_rest(ref["n_samples"], ref["lead_zeros"], ref["move_samples"], ref["trail_zeros"],
                            ref["amplitude"])

    def truth(self, reference, seed=0, model_error=None):
        norm = PARAMS["model_error"] if model_error is None else float(model_error)
        e = relative_error(norm, cp.N_THETA, np.random.default_rng([seed, 4]))
        return CartPendulumPlant(reference, NOMINAL.perturbed(e), seed)

    def control_model(self, reference) -> CasadiLiftedModel:
        """Lifted control model u_l -> y_l (eq. 3.11) with r(k) as the per-step parameter."""
        r = np.asarray(reference, dtype=float)
        return CasadiLiftedModel(cp.casadi_step(NOMINAL, TS, G), cp.casadi_output(), np.zeros(4), r.size,
                                 params=r[:-1, None], relative_degree=2, name="cart-pendulum model")

    def inverse(self, reference, m_final=None) -> PicardStableInverse:
        """Stable inverse by Procedure 4.1, warm-started at the feedback-only trajectory (4.43)."""
        r = np.asarray(reference, dtype=float)
        f_eta, f_u, guard = cp.casadi_inverse(NOMINAL, TS, G, math.radians(PARAMS["max_angle_deg"]))
        m_final = PARAMS["m_final"] if m_final is None else m_final
        if isinstance(m_final, bool) or not isinstance(m_final, int | np.integer) or m_final < 1:
            raise LawError(f"m_final (Picard iterations) must be a whole number >= 1, got {m_final!r}")
        M = r.size - 2
        X = cp.simulate(NOMINAL, r, np.zeros(r.size), TS, G)
        return PicardStableInverse(
            f_eta, f_u, r.size, 2, params=r[:M, None], warm_start=X[:M, 2:4],
            m_final=int(m_final), terminal="beyond", guard=guard,
            guard_message=f"pendulum angle reaches {PARAMS['max_angle_deg']} deg, near the singular angle "
                          "35.26 deg where the relative degree is lost")

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law, options)
        options = options or {}
        if law == "feedback":
            return NoLearningLaw(reference)
        if law in ("ililc", "stable-inversion"):
            inverse = self.inverse(reference, options.get("m_final"))
            return IlilcLaw(reference, inverse) if law == "ililc" else StableInversionLaw(reference, inverse)
        model = self.control_model(reference)
        if law == "gradient":
            return GradientLaw(reference, model, number_option(options, "gamma", PARAMS["gradient_gamma"]))
        return NewtonLaw(reference, model)
