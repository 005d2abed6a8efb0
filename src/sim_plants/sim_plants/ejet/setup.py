"""Plant setup "ejet": one trial = one ejection; the learner shapes the voltage waveform.

Input u = V^2 - V_l^2 [V^2] (eq. 2.57), saturated by the plant to the supply range
(params.yaml simulation.supply_voltage) and reported per trial. Output: the fluid volume
outside the nozzle V(t) = V(0) + int Q [m^3] (eq. 2.17 in build-up), measured at T_s = 50 us
with camera noise drawn from the plant's own generator. The truth integrates the automaton at
100 ns (truth.py); the learning laws use the closed-form hybrid control model at T_s
(control.py). Reference: the nominal truth's volume under the nominal DoD pulse (1150 V,
2 ms); every law starts from that pulse. Default model error: the truth's viscosity is
mu (1 - e) and its jetting flow Q_f (1 + e), e = 0.12.
"""

from __future__ import annotations

import time

import numpy as np

from ilc_core.law import Law, LawError
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.newton import NewtonLaw
from ilc_core.laws.none import NoLearningLaw
from ilc_core.metrics import trial_metrics
from ilc_core.problem import number_option
from sim_plants.ejet.control import EjetControlModel
from sim_plants.ejet.params import EjetParams, load_yaml
from sim_plants.ejet.truth import EjetValidityError, TruthSimulator
from sim_plants.plant import Plant, PlantSetup

SIM = load_yaml()["simulation"]
LEARN = load_yaml()["learning"]


def supply_limits(params: EjetParams) -> tuple[float, float]:
    """Range of u = V^2 - V_l^2 for the supply voltages [V_min, V_max] [V^2]."""
    v_min, v_max = SIM["supply_voltage"]
    return v_min**2 - params.V_l**2, v_max**2 - params.V_l**2


def nominal_pulse(params: EjetParams, n_samples: int) -> np.ndarray:
    """u of the DoD pulse V = V_h for 0 <= t < T_p, V_l otherwise (Sec. 2.1) [V^2]."""
    t = np.arange(n_samples) * SIM["sample_time"]
    pulse = SIM["pulse"]
    return np.where(t < pulse["T_p"], pulse["V_h"] ** 2 - params.V_l**2, 0.0)


def truth_parameters(params: EjetParams, model_error: float) -> EjetParams:
    """Truth parameters: viscosity mu (1 - e) and jetting flow Q_f (1 + e) (params.yaml)."""
    e = float(model_error)
    if not np.isfinite(e) or not -1.0 < e < 1.0:
        raise ValueError(f"model error must be in (-1, 1), got {model_error}")
    return params.replace(mu=params.mu * (1 - e), Q_f=params.Q_f * (1 + e))


class EjetPlant(Plant):
    """Truth e-jet ejection: RK4 automaton at 100 ns, volume measured at T_s with noise."""

    name = "ejet"

    def __init__(self, params: EjetParams, n_samples: int, seed: int = 0):
        super().__init__(SIM["sample_time"], n_samples, supply_limits(params), seed)
        self.params = params
        self.simulator = TruthSimulator(params, n_samples, SIM["sample_time"], SIM["rk4_step"])
        self.noise = float(SIM["volume_noise"])
        self.last_trajectory = None

    def _simulate(self, u):
        traj = self.simulator.simulate(u + self.params.V_l**2)
        self.last_trajectory = traj
        return traj.volume + self.noise * self.rng.standard_normal(self.n_samples)


class _StartFromPulse:
    """Mixin: the first trial applies the nominal DoD pulse instead of u = 0 (no ejection)."""

    u0: np.ndarray

    def initial_input(self):
        return self.u0.copy()


class _StepLength:
    """Mixin: a step length alpha in (0, 1] on the law's direction, L = alpha L_law.

    The lifted Jacobian of the closed-form model is blind to how the input moves the
    switching times (the selectors' derivative is 0 almost everywhere), and in the truth a
    build-up change moves the jetting window; the full Newton step (alpha = 1) overshoots.
    """

    step_length: float = 1.0

    def direction(self, u_l, y_l, e_l):
        return self.step_length * super().direction(u_l, y_l, e_l)


class EjetNewtonLaw(_StepLength, _StartFromPulse, NewtonLaw):
    pass


class EjetIlilcLaw(_StepLength, _StartFromPulse, IlilcLaw):
    pass


class EjetGradientLaw(_StartFromPulse, GradientLaw):
    pass


class EjetNoLearningLaw(_StartFromPulse, NoLearningLaw):
    pass


class EjetSetup(PlantSetup):
    name = "ejet"
    units = {"input": "V^2", "output": "m^3"}  # u = V^2 - V_l^2 (eq. 2.57), volume outside the nozzle
    laws = ("newton", "ililc", "gradient", "none")
    law_options = {"none": {},
                   "newton": {"step": f"step length alpha of damped Newton ILC [-]; default {LEARN['newton_step']}"},
                   "ililc": {"step": f"step length of ILILC [-]; default {LEARN['ililc_step']}"},
                   "gradient": {"gamma": "step size [(input unit / output unit)^2]; default "
                                         f"{LEARN['gradient_step']} / ||J(u_0)||_2^2"}}
    default_law = "newton"
    sample_time = SIM["sample_time"]

    def __init__(self):
        self.params = EjetParams.from_file()
        self.n_samples = int(round(SIM["duration"] / SIM["sample_time"])) + 1  # t = 0 .. 14.65 ms inclusive

    def default_reference(self):
        """Volume of the nominal truth (no model error, no noise) under the nominal pulse."""
        sim = TruthSimulator(self.params, self.n_samples)
        return sim.simulate(nominal_pulse(self.params, self.n_samples) + self.params.V_l**2).volume

    def truth(self, reference, seed=0, model_error=None):
        e = LEARN["model_error"] if model_error is None else model_error
        return EjetPlant(truth_parameters(self.params, e), np.asarray(reference).size, seed)

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law, options)
        options = dict(options or {})
        reference = np.asarray(reference, dtype=np.float64)
        model = EjetControlModel(self.params, SIM["sample_time"], reference.size)
        u0 = nominal_pulse(self.params, reference.size)
        if law == "none":
            learner = EjetNoLearningLaw(reference)
        elif law == "newton":
            learner = EjetNewtonLaw(reference, model.lifted_model())
            learner.step_length = _step_option(options, LEARN["newton_step"])
        elif law == "ililc":
            learner = EjetIlilcLaw(reference, model.lifted_inverse())
            learner.step_length = _step_option(options, LEARN["ililc_step"])
        else:
            lifted = model.lifted_model()
            sigma = np.linalg.norm(lifted.jacobian(lifted.lifting.input(u0)), 2)
            gamma = number_option(options, "gamma", LEARN["gradient_step"] / sigma**2, pop=True)
            learner = EjetGradientLaw(reference, lifted, gamma=gamma)
        learner.u0 = u0
        return learner

    def run_experiment(self, law, trials, seed=0, model_error=None, reference_path=None, options=None):
        """As sim_plants.trial_loop.run_trials, plus per-trial saturation and deposited volume.

        If the truth leaves the model's validity (EjetValidityError) the experiment stops
        there; the completed trials are returned with ``"stopped"`` giving the reason.
        """
        from sim_plants.trial_loop import report_trial

        if trials < 1:
            raise ValueError(f"trials must be >= 1, got {trials}")
        reference = self.reference(reference_path)
        learner = self.make_law(law, reference, options)
        truth = self.truth(reference, seed=seed, model_error=model_error)
        u, rows, update_seconds = learner.initial_input(), [], []
        result = {"law": learner.name, "trials": rows, "update_seconds": update_seconds}
        for j in range(trials):
            try:
                trial = truth.run_trial(u)
            except EjetValidityError as exc:
                result["stopped"] = f"trial {j}: {exc}"
                break
            rows.append({"trial": j, **trial_metrics(reference, trial.output),
                         "saturated_samples": trial.saturated_samples,
                         "deposited_volume": truth.last_trajectory.deposited_volume})
            t0 = time.perf_counter()
            u = learner.update(trial.input, trial.output)
            update_seconds.append(time.perf_counter() - t0)
            report_trial(j + 1, trials, rows[-1])
        return result


def _step_option(options: dict, default: float) -> float:
    step = number_option(options, "step", default, pop=True)
    if not 0.0 < step <= 1.0:
        raise LawError(f"step length must be in (0, 1], got {step}")
    return step
