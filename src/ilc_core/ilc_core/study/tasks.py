"""A study as independent tasks: one law on one truth model for all its trials.

The truth model of (seed, bin, model) is drawn from a Generator seeded by exactly those three numbers, so every
law of the study meets the same truth models (the set C of eq. 4.60 compares laws on equal models) and a task's
result depends only on its own definition: rerunning it on another worker gives the same row.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from ilc_core.study.spec import StudySpec


@dataclass(frozen=True)
class Task:
    """One task of a study (a plain picklable record; ``task_hash`` fingerprints everything but the id).

    ``model_error`` is the truth's relative error norm ||e_theta||_2 [-] (eq. 4.58), ``truth_seed`` seeds the
    truth plant (error direction and noise), ``tolerance`` is the NRMSE convergence threshold [-].
    """

    task_id: str
    plant: str | None
    model_file: str | None
    truth_file: str | None
    law: str
    options: dict = field(hash=False)
    seed: int
    bin: int
    model: int
    model_error: float
    truth_seed: int
    trials: int
    tolerance: float

    @property
    def task_hash(self) -> str:
        body = {k: v for k, v in asdict(self).items() if k != "task_id"}
        return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]


def truth_draw(spec: StudySpec, seed: int, bin_index: int, model: int) -> tuple[float, int]:
    """(||e_theta||_2 uniform in bin ``bin_index`` of the spec's range, the truth plant's seed)."""
    rng = np.random.default_rng([seed, bin_index, model])
    lo, hi = spec.error_range
    width = (hi - lo) / spec.bins
    norm = lo + width * (bin_index + rng.uniform())  # 20 equal bins of ||e||_2 (Sec. 4.4.3)
    return float(min(norm, hi)), int(rng.integers(2**31))


def task_list(spec: StudySpec) -> list[Task]:
    """Every task of the study: seeds x bins x models x laws, truth models shared across laws."""
    tasks = []
    for seed in spec.seeds:
        for b in range(spec.bins):
            for m in range(spec.models_per_bin):
                norm, truth_seed = truth_draw(spec, seed, b, m)
                for law, options in spec.laws:
                    tasks.append(Task(f"{law}-s{seed}-b{b:02d}-m{m:03d}", spec.plant, spec.model_file,
                                      spec.truth_file, law, dict(options), seed, b, m, norm, truth_seed,
                                      spec.trials, spec.tolerance))
    return tasks
