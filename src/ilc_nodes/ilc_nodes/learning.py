"""The learner's logic, ROS-free: validate a trial, order it, supervise, update the law, persist.

``LearnerCore.process`` turns one received trial into an ``Outcome`` (the feedforward for the
next trial and the LearningStatus fields) or a rejection with a reason. The learner node only
converts messages and publishes. State (law state, supervisor, current feedforward, next
trial index, fingerprints of the last trials) is written atomically to ``state_file`` after every
``save_every``-th update (default: every one), *before* anything is published, and by ``flush``
at a stop. A learner killed at any point resumes with the feedforward of its last save; the
trials it learnt since (fewer than ``save_every`` <= the Trial topic's history depth) come again
from the plant's transient-local history and are learnt again, to the same feedforward. The
state file is written once at start-up too: a folder that is read-only or full is an error naming
the path then, not at the first trial; a write that fails later is reported in the Outcome
(``save_error``) and learning goes on.

Trial index rule (``next_trial`` = the trial the published feedforward is for):

- ``0 <= k <= 2^31 - 2`` (so that ``next_trial`` stays in [0, 2^31)); other indices are refused.
- ``k == next_trial``: learnt from. ``next_trial < k <= next_trial + max_trial_jump``: learnt
  from, the missing trials are named in the message.
- ``k > next_trial + max_trial_jump``: refused (a forged index 1000 or 2^31 - 2 changes nothing
  and is never saved), unless the trial before it that was refused this way was ``k - 1``: two
  consecutive trials show the plant really is there, and the learner follows its numbering.
- ``k < next_trial``: a byte-identical copy of one of the last ``RECENT_TRIALS`` processed trials
  (same index, header stamp, input and output; e.g. transient-local history redelivered to a
  restarted learner) is ignored as already processed; any other trial means the plant's numbering
  restarted (e.g. a plant that starts at 0): it is learnt from and the learner follows the plant's
  numbering, so no real trial is ignored.
"""

from __future__ import annotations

import hashlib
import math
import pathlib
import time
from dataclasses import dataclass

import numpy as np
from ilc_topics.validation import trial_header_problem, trial_problem

from ilc_core.law import LawError
from ilc_core.metrics import trial_metrics
from ilc_core.persist import StateFileError, load_state, save_state
from ilc_core.problem import ControlProblem
from ilc_core.supervisor import STATE_HELD, Supervisor

TRIAL_LIMIT = 2**31          # next_trial lies in [0, TRIAL_LIMIT); trials 0 .. TRIAL_LIMIT - 2 are learnt from
DEFAULT_MAX_TRIAL_JUMP = 10  # the Trial topic's history depth (ilc_topics.qos.TRIAL_QOS)
RECENT_TRIALS = 16           # fingerprints kept to recognise redelivered trials (>= the history depth)
MAX_SAVE_EVERY = DEFAULT_MAX_TRIAL_JUMP  # unsaved trials stay within the Trial history a restart redelivers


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


def input_bounds(problem: ControlProblem, reference: np.ndarray, max_input: float) -> tuple[float, float]:
    """Bounds [input units] of a published feedforward: the problem's input limits (a built-in plant whose
    control problem states none: its truth plant's saturation), narrowed to |u| <= ``max_input``."""
    if not max_input > 0:
        raise ValueError(f"max_input must be > 0, got {max_input}")
    lo, hi = problem.input_limits
    if math.isinf(lo) and math.isinf(hi) and hasattr(problem, "truth"):
        lo, hi = problem.truth(reference).input_limits
    return max(lo, -max_input), min(hi, max_input)


def trial_fingerprint(trial: int, stamp_ns: int, u: np.ndarray, y: np.ndarray) -> int:
    """64-bit digest of a trial's index, header stamp [ns], input and output (recognises exact copies)."""
    h = hashlib.blake2b(np.array([trial, stamp_ns], dtype=np.int64).tobytes(), digest_size=8)
    h.update(np.ascontiguousarray(u, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(y, dtype=np.float64).tobytes())
    return int.from_bytes(h.digest(), "little", signed=True)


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
    renumbered: bool = False      # the learner followed the plant's numbering backwards or far ahead
    save_error: str = ""          # the state file could not be written (learning went on)


class LearnerCore:
    """One law on one plant's control model, its divergence guard and its persistent state.

    The published feedforward is clipped to ``input_bounds`` (the plant's input limits and
    |u| <= max_input [input units]). See the module docstring for the trial index rule.
    """

    def __init__(self, problem: ControlProblem, law: str = "", options: dict | None = None,
                 reference_file: str = "", max_input: float = math.inf, supervisor: Supervisor | None = None,
                 state_file: str = "", max_trial_jump: int = DEFAULT_MAX_TRIAL_JUMP, save_every: int = 1):
        self.setup = problem
        self.model = problem.name
        self.sample_time = float(problem.sample_time)
        self.law_name = law or problem.default_law
        self.options = dict(options or {})
        problem.check_law(self.law_name, self.options)
        self.reference = problem.reference(reference_file or None)
        self.input_bounds = input_bounds(problem, self.reference, max_input)
        if not 0 <= max_trial_jump < TRIAL_LIMIT:
            raise ValueError(f"max_trial_jump must be in [0, 2^31), got {max_trial_jump}")
        self.max_trial_jump = int(max_trial_jump)
        if not 1 <= save_every <= MAX_SAVE_EVERY:
            raise ValueError(f"save_every must be in [1, {MAX_SAVE_EVERY}] (the Trial history depth), got {save_every}")
        self.save_every = int(save_every)
        self.unsaved = 0  # trials learnt since the state file was last written
        self.supervisor = supervisor or Supervisor()
        self.state_file = pathlib.Path(state_file) if state_file else None
        self.resumed = False
        self.next_trial = 0
        self.recent: list[int] = []     # fingerprints of the last processed trials, oldest first
        self._far_ahead: int | None = None  # the last trial refused for jumping too far ahead
        self.reset()
        if self.state_file is not None:
            self._open_state_file()

    # --- lifecycle ------------------------------------------------------------------------
    def reset(self) -> None:
        """A fresh law and supervisor; the next feedforward is the law's initial input."""
        self.law = self.setup.make_law(self.law_name, self.reference, self.options)
        self.supervisor.reset()
        self.feedforward = self._limit(self.law.initial_input())
        if not np.all(np.isfinite(self.feedforward)):
            raise ValueError(f"law {self.law_name} gives a non-finite initial input")

    def _open_state_file(self) -> None:
        """Resume from an existing state file, then write it once (probe: read-only or full folder)."""
        if self.state_file.exists() or self.state_file.is_symlink():
            self._resume()
        reason = self.save()
        if reason:
            raise StateFileError(f"{reason} (checked at start-up)")

    def _resume(self) -> None:
        state = load_state(self.state_file)
        try:
            self._load(state)
        except (LawError, ValueError, TypeError) as exc:
            raise StateFileError(f"state file {self.state_file}: {exc}; remove it or choose another state_file") \
                from None
        self.resumed = True

    def _load(self, state: dict) -> None:
        """Every field of a state checked (kind, shape N, finite, range), else ValueError naming it."""
        missing = [k for k in ("model", "law", "next_trial", "feedforward") if k not in state]
        if missing:
            raise ValueError(f"lacks {', '.join(missing)}")
        if state["model"] != self.model or state["law"] != self.law_name:
            raise ValueError(f"is for {state['model']}/{state['law']}, not {self.model}/{self.law_name}")
        self.next_trial = _index("next_trial", state["next_trial"], 0, TRIAL_LIMIT)
        self.feedforward = self._stored_input(state["feedforward"])
        self.recent = _fingerprints(state.get("recent_fingerprints", np.zeros(0, dtype=np.int64)))
        law_state = {k[4:]: v for k, v in state.items() if k.startswith("law_")}
        _index("law_trial", law_state.get("trial", 0), 0, TRIAL_LIMIT)
        law_state["law"] = self.law_name
        self.law.set_state(law_state)
        self.supervisor.set_state(state, n=self.reference.size)

    def _stored_input(self, value) -> np.ndarray:
        u = np.asarray(value)
        n = self.reference.size
        if u.dtype.kind != "f" or u.shape != (n,):
            raise ValueError(f"feedforward must be {n} float samples, got {u.dtype} shape {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError(f"feedforward has {np.count_nonzero(~np.isfinite(u))} non-finite sample(s)")
        lo, hi = self.input_bounds
        if np.any(u < lo) or np.any(u > hi):
            raise ValueError(f"feedforward reaches {u.min():.3g} .. {u.max():.3g}, outside the input bounds "
                             f"[{lo:g}, {hi:g}]")
        return u.astype(np.float64)

    def save(self) -> str:
        """Write the state file; '' when written (or no state file), else the one-line reason."""
        if self.state_file is None:
            return ""
        state = {"model": self.model, "law": self.law_name, "next_trial": self.next_trial,
                 "feedforward": self.feedforward, "recent_fingerprints": np.array(self.recent, dtype=np.int64)}
        state.update({"law_" + k: v for k, v in self.law.get_state().items() if k != "law"})
        state.update(self.supervisor.get_state())
        try:
            save_state(self.state_file, state)
        except OSError as exc:
            return f"state file {self.state_file} cannot be written: {exc.strerror or exc}"
        self.unsaved = 0
        return ""

    def flush(self) -> str:
        """Write the trials learnt since the last save (at a stop); '' when nothing was pending or written."""
        return self.save() if self.unsaved else ""

    def hold(self, on: bool) -> str:
        """Hold (or resume) learning; the state file's write error, if any (see ``save``)."""
        self.supervisor.hold(on)
        return self.save()

    def _limit(self, u) -> np.ndarray:
        return np.clip(np.asarray(u, dtype=np.float64), *self.input_bounds)

    def _new_law_message(self, before: str) -> str:
        """What the law reported in this update (e.g. an accepted or refused Q switch), if new."""
        after = getattr(self.law, "message", "")
        return after if after != before else ""

    # --- one trial -----------------------------------------------------------------------
    def screen(self, trial: int, plant: str, sample_time: float, lengths: dict[str, int]) -> Outcome | None:
        """The rejection of a Trial judged from its index, plant name, sample time [s] and array lengths
        alone (before its arrays are copied), or None."""
        problem = _index_problem(trial) or trial_header_problem(self.model, self.reference.size, self.sample_time,
                                                                plant, sample_time, lengths)
        return Outcome(False, reason=f"trial {trial} rejected: {problem}", trial=trial) if problem else None

    def process(self, trial: int, plant: str, sample_time: float, r: np.ndarray, u: np.ndarray, y: np.ndarray,
                stamp_ns: int = 0) -> Outcome:
        """Learn from one trial (index ``trial``, ``sample_time`` [s], header stamp ``stamp_ns`` [ns])."""
        problem = _index_problem(trial) or trial_problem(self.model, self.reference, self.sample_time, plant,
                                                         sample_time, r, u, y)
        if problem:
            return Outcome(False, reason=f"trial {trial} rejected: {problem}", trial=trial)
        fingerprint = trial_fingerprint(trial, stamp_ns, u, y)
        kind, note = self._order(trial, fingerprint)
        if kind == "duplicate":
            return Outcome(False, reason=note, trial=trial, duplicate=True)
        if kind == "refused":
            return Outcome(False, reason=note, trial=trial)
        with np.errstate(over="ignore", invalid="ignore"):
            metrics = trial_metrics(self.reference, y)
        if not all(math.isfinite(v) for v in metrics.values()):
            return Outcome(False, reason=f"trial {trial} rejected: its error metrics overflow (output samples up to "
                                         f"{np.max(np.abs(y)):.3g}); the last good feedforward stays in force",
                           trial=trial)
        out = self._learn(trial, u, y, metrics)
        out.message, out.renumbered = _join(note, out.message), kind == "renumbered"
        self._far_ahead = None
        self.recent = (self.recent + [fingerprint])[-RECENT_TRIALS:]
        self.next_trial = trial + 1
        out.feedforward_trial = self.next_trial
        self.unsaved += 1
        out.save_error = self.save() if self.unsaved >= self.save_every else ""
        return out

    def _order(self, trial: int, fingerprint: int) -> tuple[str, str]:
        """Where ``trial`` stands against next_trial (module docstring): (kind, note); kind is one of
        next, skip, renumbered (learnt from), duplicate, refused (not)."""
        expected = self.next_trial
        if trial == expected:
            return "next", ""
        if trial < expected:
            if fingerprint in self.recent:
                return "duplicate", f"trial {trial} already processed (next expected {expected})"
            return "renumbered", (f"trial {trial} is behind the expected {expected} and not a copy of a processed "
                                  "trial (plant restarted?): following the plant's numbering")
        if trial - expected <= self.max_trial_jump:
            missing = f"trial {expected}" if trial == expected + 1 else f"trials {expected}..{trial - 1}"
            return "skip", f"{missing} not received"
        if self._far_ahead == trial - 1:
            return "renumbered", (f"trials {trial - 1} and {trial} both lie more than max_trial_jump "
                                  f"{self.max_trial_jump} ahead of {expected}: following the plant's numbering")
        self._far_ahead = trial
        return "refused", (f"trial {trial} rejected: {trial - expected} ahead of the expected trial {expected} "
                           f"(max_trial_jump {self.max_trial_jump}); followed only if trial {trial + 1} comes next")

    def _learn(self, trial: int, u: np.ndarray, y: np.ndarray, metrics: dict) -> Outcome:
        """Supervise and update the law on a valid, ordered trial; sets the feedforward for the next one."""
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
        return Outcome(True, trial=trial, feedforward=self.feedforward, metrics=metrics, update_seconds=dt,
                       state=state, message=message)


def _index_problem(trial: int) -> str:
    if not 0 <= trial <= TRIAL_LIMIT - 2:
        return f"trial index {trial} is outside 0 .. {TRIAL_LIMIT - 2}"
    return ""


def _index(name: str, value, lowest: int, limit: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lowest <= value < limit:
        raise ValueError(f"{name} must be an integer in [{lowest}, {limit}), got {value!r}")
    return value


def _fingerprints(value) -> list[int]:
    a = np.asarray(value)
    if a.dtype != np.int64 or a.ndim != 1 or a.size > RECENT_TRIALS:
        raise ValueError(f"recent_fingerprints must be at most {RECENT_TRIALS} int64 values, got {a.dtype} "
                         f"shape {a.shape}")
    return [int(v) for v in a]


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)
