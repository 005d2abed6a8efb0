"""Convergence statistics of a Monte Carlo study (Spiegel Sec. 4.4.3, eq. 4.59-4.60, Table 4.2).

A run converges when there is a trial l* with NRMSE_l < tolerance for every l >= l*. Its transient ratios are
NRMSE_l / NRMSE_(l-1) for l in [1, l*] (eq. 4.60). The mean transient convergence rate R of a law pools those
ratios over the set C of truth models on which every law of the study converges (extraction A23), and its SD
is that of the pooled ratios (population SD, ddof = 0, so that per-task means and SDs combine exactly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TaskStatistics:
    """One run's convergence figures.

    ``first_converged_trial`` is l* (None when the run does not converge); ``rate`` and ``rate_sd`` are the mean
    and population SD of its ``rate_count`` = l* transient ratios (NaN when l* is None or 0); ``final_nrmse`` is
    the last trial's NRMSE [-].
    """

    converged: bool
    first_converged_trial: int | None
    rate: float
    rate_sd: float
    rate_count: int
    final_nrmse: float


def first_converged_trial(nrmse, tolerance: float) -> int | None:
    """l*: the first trial from which every NRMSE is below ``tolerance`` (Sec. 4.4.3), or None."""
    below = np.asarray(nrmse, dtype=float) < tolerance  # NaN compares False: a blown-up trial never converges
    if below.size == 0 or not below[-1]:
        return None
    above = np.flatnonzero(~below)
    return int(above[-1] + 1) if above.size else 0


def task_statistics(nrmse, tolerance: float, trials: int) -> TaskStatistics:
    """Statistics of a run's NRMSE per trial; a run stopped early (fewer than ``trials`` values) did not converge."""
    values = np.asarray(nrmse, dtype=float)
    final = float(values[-1]) if values.size else math.nan
    star = first_converged_trial(values, tolerance) if values.size == trials else None
    if not star:
        return TaskStatistics(star is not None, star, math.nan, math.nan, 0, final)
    ratios = values[1:star + 1] / values[:star]  # eq. 4.60, l = 1..l*
    return TaskStatistics(True, star, float(np.mean(ratios)), float(np.std(ratios)), int(star), final)


def pooled(counts, means, sds) -> tuple[float, float, int]:
    """Mean and population SD of the union of groups given by their sizes, means and population SDs."""
    n = np.asarray(counts, dtype=float)
    total = float(n.sum())
    if total == 0:
        return math.nan, math.nan, 0
    m, s = np.asarray(means, dtype=float)[n > 0], np.asarray(sds, dtype=float)[n > 0]
    n = n[n > 0]
    mean = float(np.sum(n * m) / total)
    var = float(np.sum(n * (s**2 + (m - mean) ** 2)) / total)  # within + between groups
    return mean, math.sqrt(max(var, 0.0)), int(total)


def unique_rows(rows) -> list[dict]:
    """Rows with each task_id once (the first seen): a task rerun after a worker loss is counted once."""
    seen, out = set(), []
    for row in rows:
        if row["task_id"] not in seen:
            seen.add(row["task_id"])
            out.append(row)
    return out


def common_models(rows, laws) -> set[tuple[int, int, int]]:
    """The set C of eq. 4.60: the (seed, bin, model) truth models on which every law in ``laws`` converged."""
    converged: dict[tuple, set] = {}
    for r in rows:
        if r["converged"]:
            converged.setdefault((r["seed"], r["bin"], r["model"]), set()).add(r["law"])
    return {key for key, done in converged.items() if set(laws) <= done}


def summarise(rows, laws) -> dict:
    """Per law: tasks, convergence fraction, R = mean +- SD of the pooled ratios over C (eq. 4.60), mean l* on C.

    ``rows`` are result rows (keys task_id, law, seed, bin, model, converged, first_converged_trial, rate,
    rate_sd, rate_count); ``laws`` the study's law names (C needs every one of them to converge on a model).
    """
    rows = [r for r in unique_rows(rows) if r["law"] in laws]
    common = common_models(rows, laws)
    out = {"models": len({(r["seed"], r["bin"], r["model"]) for r in rows}), "common_converged": len(common),
           "laws": {}}
    for law in laws:
        mine = [r for r in rows if r["law"] == law]
        in_c = [r for r in mine if (r["seed"], r["bin"], r["model"]) in common]
        mean, sd, count = pooled([r["rate_count"] for r in in_c], [r["rate"] for r in in_c],
                                 [r["rate_sd"] for r in in_c])
        converged = sum(bool(r["converged"]) for r in mine)
        out["laws"][law] = {
            "tasks": len(mine), "converged": converged,
            "converged_fraction": converged / len(mine) if mine else math.nan,
            "rate_mean": mean, "rate_sd": sd, "rate_ratios": count,
            "mean_first_converged_trial": (float(np.mean([r["first_converged_trial"] for r in in_c]))
                                           if in_c else math.nan)}
    return out
