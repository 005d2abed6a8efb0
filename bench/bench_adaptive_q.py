"""Speed figures of the adaptive Q-filter ILC (issue 3): prints one JSON object.

* trial_update_ms:        one AdaptiveQLaw.update without a switch (validation, L_e, banded Q) at N = 20000
* adaptation_step_s:      pseudo-WVD + F + S + Omega update + new Q + eigenvalue certificate at N = 20000
* literal_wvd_s:          literal (full-lag) WVD -> bounding function at N = 5000
* peak memory (tracemalloc) of each step, next to N*M*8 and N^2*8 bytes for scale
* norm_optimal_update_ms: Riccati-solved norm-optimal update at N = 20000 (for comparison)
"""

from __future__ import annotations

import json
import math
import time
import tracemalloc

import numpy as np

from ilc_core.laws.adaptive_q import AdaptiveQConfig, AdaptiveQLaw
from ilc_core.laws.norm_optimal import NormOptimalLaw
from ilc_core.qfilter.wvd import bounding_function
from sim_plants.murd.axis import control_model
from sim_plants.murd.setup import PARAMS

T = PARAMS["sample_time"]


def timed(fn, repeat: int) -> tuple[float, float]:
    """(median seconds of ``repeat`` calls, peak traced bytes of one more call)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return float(np.median(times)), float(peak)


def signals(n: int, seed: int = 0):
    t = np.arange(n) * T
    r = 1e-3 * np.sin(2 * math.pi * 0.5 * t) ** 2
    y = r - 2e-5 * np.sin(2 * math.pi * 3 * t) - 1e-6 * np.random.default_rng(seed).standard_normal(n)
    return r, y


def main() -> None:
    n = 20000
    model = control_model(PARAMS["axes"]["x"], n, T)
    r, y = signals(n)
    cfg = AdaptiveQConfig(dwell=10**9, pseudo_half_width=200)
    law = AdaptiveQLaw(r, model, 0.5, 2.0, cfg)
    u = np.zeros(n)
    law.update(u, y)  # warm-up
    update_s, update_mem = timed(lambda: law.update(u, y), 20)
    e_hat = model.align(r - y)

    def adapt():
        law._adapt(e_hat)

    adapt_s, adapt_mem = timed(adapt, 3)
    e5 = signals(5000)[1] - signals(5000)[0]
    literal_s, literal_mem = timed(lambda: bounding_function(e5, 1e-12, T), 3)
    no = NormOptimalLaw(r, model, 1.0, 0.0, 0.1)
    no_s, _ = timed(lambda: no.update(u, y), 3)
    width = law.config.width
    print(json.dumps({
        "n_samples": n, "filter_width_M": width,
        "trial_update_ms": 1e3 * update_s, "trial_update_peak_mb": update_mem / 1e6,
        "adaptation_step_s": adapt_s, "adaptation_peak_mb": adapt_mem / 1e6,
        "literal_wvd_n5000_s": literal_s, "literal_wvd_peak_mb": literal_mem / 1e6,
        "band_storage_mb_N_M": n * (width + 1) * 8 / 1e6, "dense_N2_mb": n * n * 8 / 1e6,
        "norm_optimal_update_ms": 1e3 * no_s,
    }))


if __name__ == "__main__":
    main()
