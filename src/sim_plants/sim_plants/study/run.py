"""One study task on a worker: build (once per worker thread) the law, run its trials on the task's truth model.

Laws are built once per (plant, law, options) in each worker thread and returned to their state just after
construction before every task (``Law.set_state``), so a task sees exactly a freshly built law: its row does not
depend on which tasks the worker ran before (the determinism a rescheduled task relies on).
"""

from __future__ import annotations

import json
import threading
import time

from ilc_core import metrics
from ilc_core.study.aggregate import task_statistics
from ilc_core.study.tasks import Task
from sim_plants.plant import PlantSetup

_LOCAL = threading.local()  # per worker thread: {"setups": {...}, "laws": {...}}


def build_setup(plant: str | None, model_file: str | None = None, truth_file: str | None = None) -> PlantSetup:
    """The setup of a built-in plant or of a plant description file (and its truth file)."""
    if plant is not None:
        from sim_plants.registry import get_setup

        return get_setup(plant)
    from sim_plants.described.setup import DescribedSetup

    return DescribedSetup(model_file, truth_file)


def _cache() -> dict:
    if not hasattr(_LOCAL, "cache"):
        _LOCAL.cache = {"setups": {}, "laws": {}}
    return _LOCAL.cache


def _setup_and_law(task: Task):
    cache = _cache()
    where = (task.plant, task.model_file, task.truth_file)
    if where not in cache["setups"]:
        setup = build_setup(*where)
        cache["setups"][where] = (setup, setup.default_reference())
    setup, reference = cache["setups"][where]
    key = (where, task.law, json.dumps(task.options, sort_keys=True))
    if key not in cache["laws"]:
        law = setup.make_law(task.law, reference, task.options)
        cache["laws"][key] = (law, law.get_state())
    law, fresh = cache["laws"][key]
    law.set_state(fresh)
    return setup, reference, law


def run_trials(truth, law, reference, trials: int) -> tuple[list[float], str, float]:
    """NRMSE of each trial from u_0 = law.initial_input() (eq. 3.7), why the run stopped early ("" if it did
    not), and the seconds spent in law updates. No update follows the last trial (nothing would use it)."""
    nrmse, update_s = [], 0.0
    u = law.initial_input()
    for j in range(trials):
        try:
            result = truth.run_trial(u)
        except ValueError as exc:  # the truth left its valid range
            return nrmse, f"trial {j}: {exc}", update_s
        nrmse.append(metrics.nrmse(reference, result.output))  # eq. 4.59
        if j == trials - 1:
            break
        t0 = time.perf_counter()
        try:
            u = law.update(result.input, result.output)
        except ValueError as exc:  # LawError: the law refused (e.g. the stable inverse's angle guard)
            return nrmse, f"update after trial {j}: {exc}", update_s
        update_s += time.perf_counter() - t0
    return nrmse, "", update_s


def run_task(task: Task) -> dict:
    """The result row of ``task`` (ilc_core.study.results.FIELDS).

    A run stopped by the plant or the law (a pendulum leaving its valid range, a law refusing a blown-up
    input) is a result, not a failure: converged False, ``error`` says why. A bad spec (unknown plant, law or
    option) raises ValueError / KeyError.
    """
    start = time.perf_counter()
    setup, reference, law = _setup_and_law(task)
    truth = setup.truth(reference, seed=task.truth_seed, model_error=task.model_error)
    nrmse, error, update_s = run_trials(truth, law, reference, task.trials)
    stats = task_statistics(nrmse, task.tolerance, task.trials)
    return {"task_id": task.task_id, "task_hash": task.task_hash, "plant": setup.name, "law": task.law,
            "seed": task.seed, "bin": task.bin, "model": task.model, "model_error": task.model_error,
            "truth_seed": task.truth_seed, "trials": task.trials, "converged": stats.converged,
            "first_converged_trial": stats.first_converged_trial, "rate": stats.rate, "rate_sd": stats.rate_sd,
            "rate_count": stats.rate_count, "final_nrmse": stats.final_nrmse, "error": error,
            "update_s": update_s, "wall_s": time.perf_counter() - start}
