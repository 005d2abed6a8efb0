"""The loop of trials: a truth plant and a law, trial after trial, with per-trial metrics.

This is the loop that the ROS graph runs across processes (plant node -> learner node);
both call the same Plant.run_trial and Law.update, so the numbers agree. sim_plants.experiment
runs it for a plant by name (`./ilc experiment`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextvars import ContextVar

import numpy as np

from ilc_core.law import Law
from ilc_core.metrics import trial_metrics

# Called after every trial of an offline experiment with (trials done, trials asked, the trial's row);
# the command line sets it to show progress, library users may too. Unset: nothing is reported.
TRIAL_PROGRESS: ContextVar[Callable[[int, int, dict], None] | None] = ContextVar("trial_progress", default=None)


def report_trial(done: int, total: int, row: dict) -> None:
    """Tell the TRIAL_PROGRESS callback (if any) that trial ``done`` of ``total`` finished with ``row``."""
    callback = TRIAL_PROGRESS.get()
    if callback is not None:
        callback(done, total, row)


class ExperimentError(ValueError):
    """A trial or an update failed mid-experiment; the message says which and what came before."""


def _stopped(exc: Exception, where: str, learner: Law, rows: list) -> ExperimentError:
    done = ", ".join(f"{r['nrmse']:.3g}" for r in rows) or "none"
    return ExperimentError(f"{where} ({learner.name}): {exc} [NRMSE of the completed trials: {done}]")


def run_trials(truth, learner: Law, reference, trials: int) -> dict:
    """Run ``trials`` trials of ``truth`` (a sim_plants.plant.Plant) under ``learner``: per-trial metrics,
    update times.

    Raises
    ------
    ExperimentError
        If a trial (e.g. the truth leaving its valid range under a blown-up feedforward) or an
        update (a law refusing its input) fails; the message names the trial, the law and
        the NRMSE of the trials completed so far.
    """
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    u = learner.initial_input()
    rows, update_seconds = [], []
    for j in range(trials):
        try:
            result = truth.run_trial(u)
        except ValueError as exc:
            raise _stopped(exc, f"trial {j} of {truth.name}", learner, rows) from exc
        rows.append({"trial": j, **trial_metrics(reference, result.output),
                     "max_abs_input": float(np.max(np.abs(result.input)))})
        t0 = time.perf_counter()
        try:
            u = learner.update(result.input, result.output)
        except ValueError as exc:
            raise _stopped(exc, f"update after trial {j}", learner, rows) from exc
        update_seconds.append(time.perf_counter() - t0)
        report_trial(j + 1, trials, rows[-1])
    return {"law": learner.name, "trials": rows, "update_seconds": update_seconds}
