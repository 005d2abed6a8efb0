"""Speed of one law update on a user's third-order LTI model (issue 11): prints one JSON object.

The model is the ZOH (T = 1 ms) of a unity position loop around 100 / (s (0.01 s + 1)(0.002 s + 1)),
the laws are built by ilc_core.description.laws.build_law with their model-derived defaults, and
each update is timed after one trial of the truth (the model with a 10 % gain error):

* update_seconds[law][N]: median of ``REPEAT`` updates at N = 2000 and 10 000 samples for
  constrained with active limits (box at 90 % of the unconstrained optimum's peak, rate limit at
  60 % of its steepest step), constrained without limits, norm-optimal, ililc, gradient, ptype;
* build_seconds[law][N]: one construction (factorisation, Riccati gains, FFTs, designs);
* qp_iterations[N]: Clarabel iterations of the active-limit updates.
"""

from __future__ import annotations

import json
import statistics
import time

import numpy as np
from scipy.signal import cont2discrete, lfilter

from ilc_core.description.laws import build_law
from ilc_core.lti import DiscreteLTI

T = 1e-3
AXIS = ([100.0], [2e-5, 0.012, 1.0, 100.0])
SIZES = (2000, 10000)
REPEAT = 5
LAWS = ("constrained", "norm-optimal", "ililc", "gradient", "ptype")


def reference(n: int) -> np.ndarray:
    k = np.arange(n)
    s = np.clip((k - 0.15 * n) / (0.55 * n), 0, 1)
    return 1e-3 * np.sin(np.pi * s) ** 2


def active_limits(system: DiscreteLTI, r: np.ndarray) -> dict:
    """Limits that bind on the first update: from the unconstrained optimum of that update."""
    free = build_law(system, r, "norm-optimal").update(np.zeros(r.size), np.zeros(r.size))
    return {"input_limits": (-0.1 * free.max(), 0.9 * free.max()), "rate_limit": 0.6 * np.max(np.abs(np.diff(free)))}


def measure(system: DiscreteLTI, truth, r: np.ndarray, law: str, limits: dict) -> tuple[float, float, list]:
    start = time.perf_counter()
    learner = build_law(system, r, law, **limits)
    build = time.perf_counter() - start
    u = learner.initial_input()
    y = truth(u)
    times, iterations = [], []
    for _ in range(REPEAT):
        state = learner.get_state()
        start = time.perf_counter()
        learner.update(u, y)
        times.append(time.perf_counter() - start)
        learner.set_state(state)  # the same update again
        iterations.append(getattr(learner, "last_solve", {}).get("iterations"))
    return statistics.median(times), build, iterations


def main() -> None:
    system = DiscreteLTI.from_transfer_function(*AXIS, T, domain="continuous")
    num, den, _ = cont2discrete(AXIS, T, "zoh")

    def truth(u):
        return 1.1 * lfilter(num.ravel(), den, u)

    update, build, iterations = {}, {}, {}
    for n in SIZES:
        r = reference(n)
        cases = {"constrained (active limits)": ("constrained", active_limits(system, r))}
        cases.update({law: (law, {}) for law in LAWS})
        for name, (law, limits) in cases.items():
            seconds, built, its = measure(system, truth, r, law, limits)
            update.setdefault(name, {})[str(n)] = seconds
            build.setdefault(name, {})[str(n)] = built
            if name == "constrained (active limits)":
                iterations[str(n)] = its
    print(json.dumps({"model": "ZOH of 100 / (s (0.01 s + 1)(0.002 s + 1)) in a unity loop, T = 1 ms, order 3",
                      "repeat": REPEAT, "update_seconds": update, "build_seconds": build,
                      "qp_iterations": iterations}, indent=1))


if __name__ == "__main__":
    main()
