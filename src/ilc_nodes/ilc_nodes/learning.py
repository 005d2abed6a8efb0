"""The learner's logic, ROS-free: validate a trial, supervise, update the law, persist.

``LearnerCore.process`` turns one received trial into an ``Outcome`` (the feedforward for the
next trial and the LearningStatus fields) or a rejection with a reason. The learner node only
converts messages and publishes. State (law state, supervisor, current feedforward, next
trial index) is written atomically to ``state_file`` after every update, *before* anything is
published, so a learner killed at any point resumes with the feedforward it last computed.
"""

from __future__ import annotations

import logging
import math
import pathlib
import time
from dataclasses import dataclass

import numpy as np
from ilc_topics.validation import trial_problem

from ilc_core.law import LawError
from ilc_core.metrics import trial_metrics
from ilc_core.persist import load_state, save_state
from ilc_core.problem import ControlProblem
from ilc_core.supervisor import STATE_HELD, Supervisor

log = logging.getLogger(__name__)


def load_problem(model: str = "", model_file: str = "") -> ControlProblem:
    """The learner's control problem: a plant description file (needs ilc_core alone) or a built-in
    plant by name (its setup in sim_plants; default lag)."""
    if model_file:
        if model:
            raise ValueError(f"set either model ({model!r}) or model_file ({model_file!r}), not both")
        from ilc_core.description.problem import DescribedProblem

        return DescribedProblem.from_file(model_file)
    from sim_plants.registry import get_setup  # built-in plants only: a file model never loads the simulators

    return get_setup(model or "lag")


@dataclass
class Outcome:
    accepted: bool
    reason: str = ""              # why a trial was rejected (accepted=False)
    duplicate: bool = False       # rejected only because it was processed already (e.g. after a restart)
    trial: int = -1               # trial just processed
    feedforward: np.ndarray | None = None
    feedforward_trial: int = -1   # trial the feedforward is for
    metrics: dict | None = None
    update_seconds: float = 0.0
    state: int = 0
    message: str = ""


class LearnerCore:
    """One law on one plant's control model, its divergence guard and its persistent state.

    The published feedforward is clipped to the problem's input limits and to |u| <= max_input.
    """

    def __init__(self, problem: ControlProblem, law: str = "", options: dict | None = None,
                 reference_file: str = "", max_input: float = math.inf, supervisor: Supervisor | None = None,
                 state_file: str = ""):
        self.setup = problem
        self.model = problem.name
        self.law_name = law or problem.default_law
        problem.check_law(self.law_name)
        self.options = dict(options or {})
        self.reference = problem.reference(reference_file or None)
        if not max_input > 0:
            raise ValueError(f"max_input must be > 0, got {max_input}")
        lo, hi = problem.input_limits
        self.input_bounds = (max(lo, -max_input), min(hi, max_input))
        self.supervisor = supervisor or Supervisor()
        self.state_file = pathlib.Path(state_file) if state_file else None
        self.resumed = False
        self.reset()
        if self.state_file is not None and self.state_file.exists():
            self._resume()

    # --- lifecycle ------------------------------------------------------------------------
    def reset(self) -> None:
        """A fresh law and supervisor; the next feedforward is the law's initial input."""
        self.law = self.setup.make_law(self.law_name, self.reference, self.options)
        self.supervisor.reset()
        self.feedforward = self._limit(self.law.initial_input())
        self.next_trial = 0 if not hasattr(self, "next_trial") else self.next_trial

    def _resume(self) -> None:
        state = load_state(self.state_file)
        if str(state.get("model")) != self.model or str(state.get("law")) != self.law_name:
            raise ValueError(f"state file {self.state_file} is for {state.get('model')}/{state.get('law')}, "
                             f"not {self.model}/{self.law_name}; remove it or choose another state_file")
        ff = np.asarray(state["feedforward"], dtype=np.float64)
        if ff.size != self.reference.size:
            raise ValueError(f"state file {self.state_file} has N={ff.size}, the reference has {self.reference.size}")
        law_state = {k[4:]: v for k, v in state.items() if k.startswith("law_")}
        law_state["law"] = self.law_name
        self.law.set_state(law_state)
        self.supervisor.set_state(state)
        self.feedforward = ff
        self.next_trial = int(state["next_trial"])
        self.resumed = True

    def save(self) -> None:
        if self.state_file is None:
            return
        state = {"model": self.model, "law": self.law_name, "next_trial": self.next_trial,
                 "feedforward": self.feedforward}
        state.update({"law_" + k: v for k, v in self.law.get_state().items() if k != "law"})
        state.update(self.supervisor.get_state())
        save_state(self.state_file, state)

    def hold(self, on: bool) -> None:
        self.supervisor.hold(on)
        self.save()

    def _limit(self, u) -> np.ndarray:
        return np.clip(np.asarray(u, dtype=np.float64), *self.input_bounds)

    def _new_law_message(self, before: str) -> str:
        """What the law reported in this update (e.g. an accepted or refused Q switch), if new."""
        after = getattr(self.law, "message", "")
        return after if after != before else ""

    # --- one trial -----------------------------------------------------------------------
    def process(self, trial: int, plant: str, r: np.ndarray, u: np.ndarray, y: np.ndarray) -> Outcome:
        problem = trial_problem(self.model, self.reference, plant, r, u, y)
        if problem:
            return Outcome(False, reason=f"trial {trial} rejected: {problem}", trial=trial)
        if trial < self.next_trial:
            return Outcome(False, reason=f"trial {trial} already processed (next expected {self.next_trial})",
                           trial=trial, duplicate=True)
        with np.errstate(over="ignore", invalid="ignore"):
            metrics = trial_metrics(self.reference, y)
        if not all(math.isfinite(v) for v in metrics.values()):
            return Outcome(False, reason=f"trial {trial} rejected: its error metrics overflow (output samples up to "
                                         f"{np.max(np.abs(y)):.3g}); the last good feedforward stays in force",
                           trial=trial)
        decision = self.supervisor.observe(trial, u, metrics["nrmse"])
        state, message, dt = decision.state, decision.message, 0.0
        if decision.learn:
            t0 = time.perf_counter()
            law_message = getattr(self.law, "message", "")
            try:
                u_next = self.law.update(u, y)
                message = _join(message, self._new_law_message(law_message))
            except (LawError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
                u_next = self.feedforward
                state, message = STATE_HELD, f"update failed, last good feedforward kept: {exc}"
            dt = time.perf_counter() - t0
        else:
            u_next = self.feedforward if decision.feedforward is None else decision.feedforward
        self.feedforward = self._limit(u_next)
        self.next_trial = trial + 1
        self.save()
        return Outcome(True, trial=trial, feedforward=self.feedforward, feedforward_trial=self.next_trial,
                       metrics=metrics, update_seconds=dt, state=state, message=message)


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)
