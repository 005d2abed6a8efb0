"""Spiegel §5.4.3-5.4.4 procedures: the truth-model runs of Table 5.2 and the gain tuning rule.

Metric (5.86): NRMSE = RMS_{k in [0, N]}(e_k) / ||r||_inf with e = r - y on the truth-rate
(1 ms) samples, y the measured position (the ILILC plateau is "determined by the noise
injected", Fig. 5.5; the same convention as Ch. 4's e = r - y - w_y), plus max |e_k|.
This is ``ilc_core.metrics.nrmse`` (the project's one NRMSE definition).

Run ``python -m sim_plants.printhead.reproduction`` to re-tune gamma and P (a few hundred
truth trials, about a minute) and print the Table 5.2 rows as JSON.
"""

from __future__ import annotations

import json

from ilc_core.metrics import trial_metrics
from sim_plants.printhead.setup import PrintheadSetup

TRIALS = 9            # 9 trials, 8 learning updates (§5.4.3)
TOLERANCE = 5e-4      # convergence tolerance of the tuning rule (§5.4.3)
TABLE_5_2 = {         # dissertation values: NRMSE, peak error [m]
    "feedback": (5.6e-3, 3.9e-3),
    "stable-inversion": (5.4e-3, 2.8e-3),
    "ptype": (3.1e-3, 2.1e-3),
    "gradient": (1.2e-3, 1.1e-3),
    "ililc": (3.6e-4, 0.34e-3),
}


def spiegel_metrics(reference, output) -> tuple[float, float]:
    """(NRMSE of eq. 5.86, peak error [m]) of one truth-rate trial."""
    m = trial_metrics(reference, output)
    return m["nrmse"], m["max_abs"]


def run_law(law: str, trials: int = TRIALS, seed: int = 0, options: dict | None = None, setup=None) -> list:
    """[(NRMSE, peak)] of each truth trial of ``law`` on the default reference, u_0 from the law."""
    setup = setup or PrintheadSetup()
    r = setup.default_reference()
    learner, truth = setup.make_law(law, r, options), setup.truth(r, seed=seed)
    u, rows = learner.initial_input(), []
    for j in range(trials):
        result = truth.run_trial(u)
        rows.append(spiegel_metrics(r, result.output))
        if j + 1 < trials:
            u = learner.update(result.input, result.output)
    return rows


def acceptable(nrmse: list[float]) -> bool:
    """Tuning rule of §5.4.3: NRMSE decreases monotonically over all trials, or drops below 5e-4
    (from the first trial below the tolerance on, later trials are not required to decrease)."""
    for a, b in zip(nrmse, nrmse[1:]):
        if a < TOLERANCE:
            return True
        if not b < a:
            return False
    return True


def tune_gain(law: str, option: str, start: int, seed: int = 0, limit: int = 10**6) -> dict:
    """Largest whole gain with ``acceptable`` NRMSE (§5.4.3): doubling then integer bisection.

    Assumes the rule holds below the returned value and fails just above it (checked at
    value + 1); returns {"gain", "evaluations"}.
    """
    cache: dict[int, bool] = {}

    def ok(g: int) -> bool:
        if g not in cache:
            try:
                cache[g] = acceptable([n for n, _ in run_law(law, seed=seed, options={option: g})])
            except ValueError:  # a law refusing a non-finite update counts as unstable
                cache[g] = False
        return cache[g]

    lo = max(1, int(start))
    while not ok(lo):
        if lo == 1:
            raise RuntimeError(f"{law}: even gain 1 violates the tuning rule")
        lo //= 2
    hi = lo * 2
    while ok(hi):
        lo, hi = hi, hi * 2
        if hi > limit:
            raise RuntimeError(f"{law}: gain above {limit} still satisfies the tuning rule")
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return {"gain": lo, "evaluations": len(cache)}


def table_5_2(seed: int = 0, options: dict | None = None) -> dict:
    """{law: {"nrmse", "peak", "history"}} of the five truth runs of §5.4.3 (final trial)."""
    out = {}
    for law in TABLE_5_2:
        rows = run_law(law, seed=seed, options=(options or {}).get(law))
        out[law] = {"nrmse": rows[-1][0], "peak": rows[-1][1], "history": [n for n, _ in rows]}
    return out


def main() -> None:
    from sim_plants.printhead.models import PARAMS

    gamma = tune_gain("gradient", "gamma", int(PARAMS["gradient_gain"]))
    ptype = tune_gain("ptype", "gain", int(PARAMS["ptype_gain"]))
    table = table_5_2(options={"gradient": {"gamma": gamma["gain"]}, "ptype": {"gain": ptype["gain"]}})
    print(json.dumps({"gamma": gamma, "P": ptype, "table_5_2": table}))


if __name__ == "__main__":
    main()
