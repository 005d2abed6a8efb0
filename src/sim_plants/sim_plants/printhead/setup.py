"""Setup of the printhead plant (Spiegel §5.4): truth loop at 1 ms, laws on the 2 ms PWA control model.

Trials exchanged with the learner are at the truth rate (1 ms, 1999 samples for the
default reference); each law runs on the downsampled trial and returns a zero-order-held
input (:class:`MultirateLaw`). Laws: ``ililc`` (4.19 with the PWA stable inverse, inside
5.81), ``gradient`` (5.82 in 5.81), ``ptype`` (5.85 in 5.81), ``stable-inversion``
(learning-free u = g^-1(r)), ``feedback`` (u = 0), ``newton`` (3.15 in 5.81, blows up: the
control model is non-minimum phase).

Options (``--option k=v``): ``gamma`` (gradient step), ``gain`` (P-type gain [V/m]),
``edge`` (samples masked by E), ``filter`` (false: plain law 3.7 without Q and E),
``q_gain`` ("unit" | "as-printed" low-pass b in Q, see :func:`q_filter`),
``zeros`` ("as-printed" for the +33.10 control-model zero, A26), ``terminal`` ("last" |
"beyond", A41), ``switching`` ("stable" Thm 5.3 | "unstable" Thm 5.4).
"""

from __future__ import annotations

import numpy as np

from ilc_core.inversion.pwa import PWALiftedModel, PWAStableInverse
from ilc_core.law import Law, LawError
from ilc_core.laws.filtered import LiftedPTypeLaw, ZeroPhaseFilter
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.newton import NewtonLaw
from ilc_core.laws.none import NoLearningLaw
from ilc_core.laws.stable_inversion import StableInversionLaw
from ilc_core.nonlinear.lifting import Lifting
from ilc_core.problem import number_option
from sim_plants.plant import Plant, PlantSetup
from sim_plants.printhead.models import PARAMS, TruthLoop, control_model
from sim_plants.printhead.multirate import MultirateLaw
from sim_plants.printhead.rates import downsample
from sim_plants.printhead.reference import default_reference

RATIO = int(PARAMS["rate_ratio"])
INPUT_LIMITS = (-24.0, 24.0)  # [V] motor voltage limits (surrogate: not given in the source)
_MODEL = {"zeros": "control-model zeros: corrected | as-printed (Table 5.1 erratum); default corrected"}
_INVERSE = {"switching": "switching of the stable inverse: stable (Thm 5.3) | unstable (Thm 5.4); default stable",
            "terminal": "terminal condition of the stable inverse: last | beyond; default last"}
_FILTER = {"filter": "apply the zero-phase Q = I F I F (5.80) and the edge mask: true | false; default true",
           "q_gain": "Q low-pass gain: unit (DC gain 1) | as-printed (Table 5.1 b); default unit",
           "edge": f"samples zeroed at each end of the lifted ILC output [samples]; default {PARAMS['edge_mask']}"}
LAW_OPTIONS = {  # --option KEY=VALUE accepted by make_law, per law
    "feedback": {},
    "ililc": {**_MODEL, **_INVERSE, **_FILTER},
    "stable-inversion": {**_MODEL, **_INVERSE},
    "gradient": {**_MODEL, **_FILTER, "gamma": f"gamma of (5.82) [-]; default {PARAMS['gradient_gain']}"},
    "ptype": {**_MODEL, **_FILTER, "gain": f"P of (5.85) [V/m]; default {PARAMS['ptype_gain']}"},
    "newton": {**_MODEL, **_FILTER}}


class PrintheadPlant(Plant):
    """Truth loop of one trial: feedforward u [V] at 1 ms in, measured position [m] at 1 ms out.

    ``last_true_output`` keeps the noise-free, unquantised position of the last trial.
    """

    name = "printhead"

    def __init__(self, reference, seed: int = 0, gain_error: float = 0.0, noise: bool = True):
        reference = np.asarray(reference, dtype=np.float64)
        super().__init__(PARAMS["truth"]["sample_time"], reference.size, INPUT_LIMITS, seed)
        self.reference = reference
        self.loop = TruthLoop(noise=noise, encoder=True, gain_scale=1.0 + gain_error)
        self.last_true_output = np.zeros(reference.size)

    def _simulate(self, u):
        y_true, y_meas = self.loop.simulate(self.reference, u, self.rng)
        self.last_true_output = y_true
        return y_meas


class PrintheadSetup(PlantSetup):
    name = "printhead"
    units = {"input": "V", "output": "m"}  # motor voltage, printhead position
    laws = ("ililc", "gradient", "ptype", "stable-inversion", "feedback", "newton")
    law_options = LAW_OPTIONS
    default_law = "ililc"
    sample_time = PARAMS["truth"]["sample_time"]

    def default_reference(self):
        return default_reference(PARAMS, self.sample_time)

    def truth(self, reference, seed=0, model_error=None):
        """Truth loop; ``model_error`` E scales the truth plant gain by (1 + E) (default 0: Table 5.1)."""
        err = 0.0 if model_error is None else float(model_error)
        if not np.isfinite(err) or err <= -1.0:
            raise ValueError(f"model error must be finite and > -1, got {model_error}")
        return PrintheadPlant(reference, seed=seed, gain_error=err)

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law, options)
        opts = dict(options or {})
        reference = np.asarray(reference, dtype=np.float64)
        r_slow = downsample(reference, RATIO)
        return MultirateLaw(reference, self._control_law(law, r_slow, opts), RATIO)

    @staticmethod
    def _control_law(law: str, r_slow: np.ndarray, opts: dict) -> Law:
        if law == "feedback":
            return NoLearningLaw(r_slow)
        zeros = {"as-printed": "zeros_as_printed", "corrected": "zeros"}.get(str(opts.get("zeros", "corrected")))
        if zeros is None:
            raise LawError(f"option zeros must be 'corrected' or 'as-printed', got {opts['zeros']!r}")
        model = control_model(r_slow, zeros)
        if law in ("ililc", "stable-inversion"):
            inverse = PWAStableInverse(model, switching=str(opts.get("switching", "stable")),
                                       terminal=str(opts.get("terminal", "last")))
            if law == "stable-inversion":
                return StableInversionLaw(r_slow, inverse)
        filt = {"q_filter": None, "edge": 0}
        if _flag(opts.get("filter", True)):
            filt = {"q_filter": q_filter(str(opts.get("q_gain", "unit"))),
                    "edge": int(opts.get("edge", PARAMS["edge_mask"]))}
        if law == "ililc":
            return IlilcLaw(r_slow, inverse, **filt)
        lifted = PWALiftedModel(model)
        if law == "gradient":
            return GradientLaw(r_slow, lifted, number_option(opts, "gamma", PARAMS["gradient_gain"]), **filt)
        if law == "ptype":
            return LiftedPTypeLaw(r_slow, Lifting(r_slow.size, 1), number_option(opts, "gain", PARAMS["ptype_gain"]),
                                  **filt)
        return PrintheadNewtonLaw(r_slow, lifted, **filt)


class PrintheadNewtonLaw(NewtonLaw):
    """Newton ILC (3.15) with the failure on this NMP model reported by cause."""

    def direction(self, u_l, y_l, e_l):
        try:
            return super().direction(u_l, y_l, e_l)
        except np.linalg.LinAlgError as exc:
            raise LawError("newton: the lifted Jacobian of the non-minimum-phase control model (zero -33.1) is "
                           f"numerically singular ({exc}); Newton ILC (3.15) cannot invert it, use ililc") from exc


def q_filter(gain: str = "unit") -> ZeroPhaseFilter:
    """Q = I F I F (5.80) from the control-model low-pass C^LP (5.64), poles as printed.

    ``gain='unit'`` sets b = (1 + a1 + a2) / 2 so that C^LP has unit DC gain (0.095 instead
    of the printed 0.093): with the printed b, Q has DC gain 0.958 and the fixed point of
    (5.81) keeps an error of 4 % of the feedback-only output (NRMSE 2.3e-2 even on the
    noise-free control model), so the dissertation's 3.6e-4 needs a unit-gain Q.
    ``gain='as-printed'`` keeps Table 5.1's b.
    """
    lp = PARAMS["control"]["lowpass"]
    a1, a2 = float(lp["a1"]), float(lp["a2"])
    if gain not in ("unit", "as-printed"):
        raise LawError(f"option q_gain must be 'unit' or 'as-printed', got {gain!r}")
    b = (1.0 + a1 + a2) / 2.0 if gain == "unit" else float(lp["b"])
    return ZeroPhaseFilter([b, b, 0.0], [1.0, a1, a2])


def _flag(value) -> bool:
    if isinstance(value, str):
        if value.lower() not in ("true", "false", "1", "0"):
            raise LawError(f"option filter must be true or false, got {value!r}")
        return value.lower() in ("true", "1")
    return bool(value)
