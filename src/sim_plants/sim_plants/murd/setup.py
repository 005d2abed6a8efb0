"""Setups of the mu-RD surrogate: one per axis ("murd-x", "murd-y", "murd-z") and all three ("murd").

Law options (``make_law(law, reference, options)``, ``./ilc experiment ... --option key=value``);
defaults are the ``laws`` block of params.yaml, overridden per axis by ``axes.<axis>.laws``:

* ptype:         gain (default kp)
* pd:            kp, kd, q_hz (fixed causal Gaussian Q bandwidth [Hz]; 0 = no Q; default omega0_hz)
* norm-optimal:  weight_error, weight_input, weight_change, q_hz (fixed non-causal Gaussian robustness Q
  [Hz]; 0 = none; default norm_optimal_q_hz)
* adaptive-q, adaptive-q-noncausal: kp, kd, omega0_hz, omega_min_hz, omega_max_hz, width, dwell, level,
  level_fraction, sten_half_width, smoothing_time, pseudo_half_width, sign_at_zero, certificate
  (see ilc_core.laws.adaptive_q); the law name sets causal / non-causal.
"""

from __future__ import annotations

import math
import pathlib
import time

import numpy as np
import yaml

from ilc_core.law import Law, LawError
from ilc_core.laws.adaptive_q import AdaptiveQConfig, AdaptiveQLaw
from ilc_core.laws.none import NoLearningLaw
from ilc_core.laws.norm_optimal import NormOptimalLaw
from ilc_core.laws.pd import PDTypeLaw
from ilc_core.laws.ptype import PTypeLaw
from ilc_core.metrics import max_abs, rms, trial_metrics
from ilc_core.problem import number_option
from ilc_core.qfilter import TimeVaryingQ, default_width
from sim_plants.murd.axis import AxisPlant, control_model
from sim_plants.murd.contour import ContourMetric
from sim_plants.murd.path import reference_path
from sim_plants.plant import PlantSetup

PARAMS = yaml.safe_load(pathlib.Path(__file__).with_name("params.yaml").read_text())
SAMPLE_TIME = float(PARAMS["sample_time"])
AXES = ("x", "y", "z")
LAWS = ("none", "ptype", "pd", "norm-optimal", "adaptive-q", "adaptive-q-noncausal")
_ADAPTIVE_KEYS = {"kp", "kd", "omega0_hz", "omega_min_hz", "omega_max_hz", "width", "dwell", "level",
                  "level_fraction", "sten_half_width", "smoothing_time", "pseudo_half_width", "sign_at_zero",
                  "certificate"}


def _help(law: str, key: str) -> str:
    """What option ``key`` of ``law`` sets, with its default from params.yaml (per-axis overrides apply)."""
    meaning = {"gain": "P-type learning gain [-]",
               "kp": "proportional learning gain, l_e(0) = kp + kd (eq. 8) [-]",
               "kd": "difference gain, l_e(1) = -kd (eq. 8) [-]",
               "q_hz": "bandwidth of the fixed Gaussian Q (eq. 11) [Hz]; 0 = no Q",
               "weight_error": "q_e, weight of ||e||^2 [1/m^2]", "weight_input": "r, weight of ||u||^2 [1/m^2]",
               "weight_change": "s, weight of ||u - u_j||^2 [1/m^2]"}.get(key, f"AdaptiveQConfig {key} (eq. 12-16)")
    source = {("ptype", "gain"): "kp", ("pd", "q_hz"): "omega0_hz",
              ("norm-optimal", "q_hz"): "norm_optimal_q_hz"}.get((law, key), key)
    return f"{meaning}; default {PARAMS['laws'].get(source)} ({source} in params.yaml)"


LAW_OPTIONS = {law: {k: _help(law, k) for k in sorted(keys)} for law, keys in {
    "none": set(), "ptype": {"gain"}, "pd": {"kp", "kd", "q_hz"},
    "norm-optimal": {"weight_error", "weight_input", "weight_change", "q_hz"},
    "adaptive-q": _ADAPTIVE_KEYS, "adaptive-q-noncausal": _ADAPTIVE_KEYS}.items()}


def default_path() -> np.ndarray:
    """The default 3-D reference path (N x 3) [m]."""
    return reference_path(PARAMS["path"], SAMPLE_TIME)


def law_options(axis: str, law: str, options: dict | None) -> dict:
    """Defaults (params.yaml) merged with per-axis overrides and the caller's options; unknown keys rejected."""
    allowed = LAW_OPTIONS[law]
    unknown = sorted(set(options or {}) - set(allowed))
    if unknown:
        raise LawError(f"unknown option(s) {', '.join(unknown)} for law {law!r} on plant 'murd-{axis}'; {law} takes: "
                       f"{', '.join(allowed) or 'no options'}")
    return {**PARAMS["laws"], **PARAMS["axes"][axis].get("laws", {}), **(options or {})}


def build_law(axis: str, law: str, reference, options: dict | None = None) -> Law:
    """A law for one axis built on its control model (lifted ZOH closed loop)."""
    reference = np.asarray(reference, dtype=np.float64)
    opts = law_options(axis, law, options)
    if law == "none":
        return NoLearningLaw(reference)
    model = control_model(PARAMS["axes"][axis], reference.size, SAMPLE_TIME)
    kp, kd = number_option(opts, "kp", None), number_option(opts, "kd", None)
    if law == "ptype":
        return PTypeLaw(reference, gain=number_option(opts, "gain", kp), relative_degree=model.relative_degree)
    if law == "pd":
        q = fixed_q(number_option(opts, "q_hz", opts["omega0_hz"]), reference.size, causal=True)
        return PDTypeLaw(reference, model, kp, kd, q)
    if law == "norm-optimal":
        q = fixed_q(number_option(opts, "q_hz", opts["norm_optimal_q_hz"]), reference.size, causal=False)
        weights = (number_option(opts, key, None) for key in ("weight_error", "weight_input", "weight_change"))
        return NormOptimalLaw(reference, model, *weights, q)
    cfg = {k: v for k, v in opts.items() if k in _ADAPTIVE_KEYS - {"kp", "kd"}}
    config = AdaptiveQConfig.from_options({**cfg, "causal": law == "adaptive-q"})
    return AdaptiveQLaw(reference, model, kp, kd, config)


def fixed_q(hz: float, n: int, causal: bool) -> TimeVaryingQ | None:
    """Constant-bandwidth Gaussian Q (eq. 11) at ``hz`` [Hz]; None for hz <= 0 (Q = I)."""
    if hz <= 0:
        return None
    omega = 2 * math.pi * hz
    return TimeVaryingQ(omega, SAMPLE_TIME, default_width(SAMPLE_TIME, omega), causal, n_samples=n)


def axis_truth(axis: str, reference, seed: int = 0, model_error: float | None = None) -> AxisPlant:
    err = PARAMS["model_error"] if model_error is None else float(model_error)
    if not (math.isfinite(err) and err > -1):
        raise ValueError(f"model error must be a finite number > -1, got {err}")
    return AxisPlant(f"murd-{axis}", PARAMS["axes"][axis], np.asarray(reference, dtype=np.float64), SAMPLE_TIME,
                     1.0 + err, seed)


class MurdAxisSetup(PlantSetup):
    """One mu-RD axis (surrogate, see params.yaml)."""

    units = {"input": "m", "output": "m"}  # position command offset, measured axis position
    axis = "x"
    laws = LAWS
    law_options = LAW_OPTIONS
    default_law = "adaptive-q"
    sample_time = SAMPLE_TIME

    def default_reference(self) -> np.ndarray:
        return default_path()[:, AXES.index(self.axis)].copy()

    def truth(self, reference, seed=0, model_error=None) -> AxisPlant:
        return axis_truth(self.axis, reference, seed, model_error)

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law)
        return build_law(self.axis, law, reference, options)


class MurdXSetup(MurdAxisSetup):
    name, axis = "murd-x", "x"


class MurdYSetup(MurdAxisSetup):
    name, axis = "murd-y", "y"


class MurdZSetup(MurdAxisSetup):
    name, axis = "murd-z", "z"


class MurdSetup(PlantSetup):
    """All three axes, each with its own law instance; rows add per-axis metrics and the contour error."""

    name = "murd"
    units = {"input": "m", "output": "m"}  # position command offset, measured axis position
    laws = LAWS
    law_options = LAW_OPTIONS
    default_law = "adaptive-q"
    sample_time = SAMPLE_TIME

    def default_reference(self) -> np.ndarray:
        return default_path()

    def reference(self, path=None) -> np.ndarray:
        """The N x 3 path [m]; a file must hold three columns x, y, z (.csv) or an (N, 3) array (.npy)."""
        if path is None:
            return self.default_reference()
        path = str(path)
        data = np.load(path) if path.endswith(".npy") else np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        data = np.asarray(data, dtype=np.float64)
        if data.ndim != 2 or data.shape[1] != 3 or not np.all(np.isfinite(data)):
            raise ValueError(f"murd reference {path} must be a finite N x 3 array (x, y, z) [m], got {data.shape}")
        return data

    def truth(self, reference, seed=0, model_error=None):
        raise ValueError("the murd setup runs three axes; use murd-x, murd-y or murd-z for one plant")

    def make_law(self, law, reference, options=None):
        raise ValueError("the murd setup runs three axes; use murd-x, murd-y or murd-z for one law")

    def run_experiment(self, law, trials, seed=0, model_error=None, reference_path=None, options=None) -> dict:
        """Trials of the three axes with the same law name, options and seed; per-trial contour error."""
        from sim_plants.trial_loop import report_trial

        if trials < 1:
            raise ValueError(f"trials must be >= 1, got {trials}")
        self.check_law(law)
        path = self.reference(reference_path)
        learners = [build_law(a, law, path[:, i], options) for i, a in enumerate(AXES)]
        plants = [axis_truth(a, path[:, i], seed, model_error) for i, a in enumerate(AXES)]
        contour = ContourMetric(path)
        inputs = [learner.initial_input() for learner in learners]
        rows, update_seconds = [], []
        for j in range(trials):
            results = [plant.run_trial(u) for plant, u in zip(plants, inputs)]
            actual = np.column_stack([r.output for r in results])
            rows.append(trial_row(j, path, actual, contour))
            t0 = time.perf_counter()
            inputs = [learner.update(r.input, r.output) for learner, r in zip(learners, results)]
            update_seconds.append(time.perf_counter() - t0)
            report_trial(j + 1, trials, rows[-1])
        return {"law": law, "trials": rows, "update_seconds": update_seconds,
                "table1_um": {"initial": table1_um(rows[0]), "final": table1_um(rows[-1])},
                "switches": {a: learner.get_state().get("switch_trials", np.zeros(0)).tolist()
                             for a, learner in zip(AXES, learners)},
                "certificates": {a: certificate_history(learner) for a, learner in zip(AXES, learners)}}


def certificate_history(learner: Law) -> dict:
    """Per adaptation attempt: accepted?, the certificate's value (NaN for "none"), and the law's last message."""
    state = learner.get_state()
    return {"accepted": np.asarray(state.get("switch_accepted", []), dtype=bool).tolist(),
            "value": [None if not math.isfinite(v) else v for v in state.get("switch_certificate", [])],
            "message": str(state.get("message", ""))}


def trial_row(trial: int, path: np.ndarray, actual: np.ndarray, contour: ContourMetric) -> dict:
    """Metrics of one 3-axis trial [m]: Euclidean error (nrmse, rms, max_abs), per axis, contour error."""
    e = np.linalg.norm(path - actual, axis=1)
    scale = rms(np.linalg.norm(path, axis=1))
    row = {"trial": trial, "nrmse": rms(e) / scale if scale > 0 else rms(e), "rms": rms(e), "max_abs": max_abs(e)}
    for i, a in enumerate(AXES):
        m = trial_metrics(path[:, i], actual[:, i])
        row[f"{a}_rms"], row[f"{a}_max_abs"] = m["rms"], m["max_abs"]
    row["contour_error"] = contour.max_error(actual)
    return row


def table1_um(row: dict) -> dict:
    """A row in the units and columns of Bristow Table 1 (um)."""
    keys = ("x_max_abs", "x_rms", "y_max_abs", "y_rms", "contour_error")
    return {k: 1e6 * row[k] for k in keys}
