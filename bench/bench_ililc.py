"""Speed figures of ilc_core's lifted models, stable inverses and laws; prints ONE JSON object.

- printhead: ILILC (PWA stable inverse JVP) and gradient (PWA model VJP) updates of the 2 ms
  control-rate laws (5.81), 999 lifted samples, on trials recorded from a learning run of the
  truth loop (each update sees a new (u, y), as in the loop); new code against the PWA module
  of commit BASELINE (loaded from git) in the same run, with their largest relative difference.
- cart-pendulum ILILC (Picard inverse JVP) and gradient (model VJP) per-trial updates at
  n = 401 (Table 4.1), n ~ 1000 and n = 100 001: compiled CasADi functions against the virtual machine
  (ILC_COMPILE=0, the previous code path) in the same run, with the one-time build, the first
  update (compilation, or the SX expansion for n <= 4000) and the largest relative difference.
- msd_synthesis_s: Ch. 3 MSD, 949-sample lifted model + its dense Jacobian, from scratch
  (dissertation: 29 s with CasADi; target <= 2 s).
- Newton (dense Jacobian + inverse) per-trial time and memory up to the largest n tried.
Times are medians of several updates [s]. Memory: the process's peak RSS (MiB) after each stage.
Compiled libraries go to ILC_CACHE_DIR (set it to an empty folder to measure cold compilation).
"""

from __future__ import annotations

import importlib.util
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from ilc_core.inversion.pwa import PWALiftedModel, PWAStableInverse
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.newton import NewtonLaw
from sim_plants.cart_pendulum.setup import CartPendulumSetup, rest_to_rest
from sim_plants.msd.setup import MsdSetup
from sim_plants.printhead.models import PARAMS, control_model
from sim_plants.printhead.rates import downsample
from sim_plants.printhead.setup import PrintheadSetup, q_filter

BASELINE = "3d338f1"  # main before the issue-15 learner work
ROOT = pathlib.Path(__file__).resolve().parents[1]


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def median_time(fn, calls) -> float:
    """Median seconds of fn(*args) over the argument tuples ``calls``."""
    times = []
    for args in calls:
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def relative_difference(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def baseline_pwa():
    """The PWA module of commit BASELINE, imported under another name (None without git)."""
    try:
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{BASELINE}:src/ilc_core/ilc_core/inversion/pwa.py"],
                              check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = pathlib.Path(tempfile.mkdtemp()) / "pwa_baseline.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("pwa_baseline", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["pwa_baseline"] = module
    spec.loader.exec_module(module)
    return module


def printhead_trials(trials: int = 10):
    """Control-rate reference and (u, y) pairs of a seeded ILILC learning run of the truth loop."""
    setup = PrintheadSetup()
    r = setup.default_reference()
    truth, law = setup.truth(r, seed=0), setup.make_law("ililc", r)
    u, pairs = law.initial_input(), []
    for _ in range(trials):
        res = truth.run_trial(u)
        pairs.append((downsample(res.input, 2), downsample(res.output, 2)))
        u = law.update(res.input, res.output)
    return downsample(r, 2), pairs


def printhead_laws(module, r):
    model = control_model(r)
    if module is not None:  # the same model in the baseline module's class
        model = module.PWAModel(A=model.A, B=model.B, C=model.C, F=model.F, P=model.P, beta=model.beta,
                                signatures=model.signatures, G=model.G)
        inverse, lifted = module.PWAStableInverse(model), module.PWALiftedModel(model)
    else:
        inverse, lifted = PWAStableInverse(model), PWALiftedModel(model)
    return {"ililc": IlilcLaw(r, inverse, q_filter(), PARAMS["edge_mask"]),
            "gradient": GradientLaw(r, lifted, PARAMS["gradient_gain"], q_filter(), PARAMS["edge_mask"])}


def printhead(repeats: int = 5) -> dict:
    r, pairs = printhead_trials()
    old = baseline_pwa()
    new_laws, old_laws = printhead_laws(None, r), (printhead_laws(old, r) if old else None)
    out = {"n_lifted": r.size - 1, "baseline_commit": BASELINE if old else None}
    for name, law in new_laws.items():
        row = {"update_s": median_time(law.update, pairs * repeats)}
        if old_laws:
            base = old_laws[name]
            row["baseline_update_s"] = median_time(base.update, pairs * repeats)
            row["speedup"] = row["baseline_update_s"] / row["update_s"]
            row["max_relative_difference"] = max(relative_difference(law.update(*p), base.update(*p)) for p in pairs)
        out[name] = row
    return out


def cart_reference(n: int) -> np.ndarray:
    """The cart-pendulum surrogate move, repeated to fill n samples."""
    one = rest_to_rest(400, 40, 100, 60, 0.3)
    return np.resize(one, n)


def msd_synthesis() -> float:
    t0 = time.perf_counter()
    model = MsdSetup().control_model(951)
    model.jacobian(np.zeros(model.size))
    return time.perf_counter() - t0


def cart_laws(n: int) -> tuple[dict, dict]:
    """(laws, build seconds) of ILILC and gradient on the cart-pendulum at n samples."""
    setup, r = CartPendulumSetup(), cart_reference(n)
    t0 = time.perf_counter()
    ililc = IlilcLaw(r, setup.inverse(r))
    t1 = time.perf_counter()
    gradient = GradientLaw(r, setup.control_model(r), 1.1)
    return {"ililc": ililc, "gradient": gradient}, {"ililc": t1 - t0, "gradient": time.perf_counter() - t1}


def cart_updates(n: int, repeat: int, compile_: bool) -> dict:
    os.environ["ILC_COMPILE"] = "1" if compile_ else "0"
    try:
        laws, build = cart_laws(n)
        r = laws["ililc"].reference
        y = r + 1e-4 * np.random.default_rng(0).standard_normal(n)
        u = np.zeros(n)
        out = {}
        for name, law in laws.items():
            t0 = time.perf_counter()
            u_next = law.update(u, y)
            first = time.perf_counter() - t0
            out[name] = {"update_s": median_time(law.update, [(u, y)] * repeat), "build_s": build[name],
                         "first_update_s": first, "u_next": u_next}
        return out
    finally:
        del os.environ["ILC_COMPILE"]


def cart(n: int, repeat: int) -> dict:
    fast, slow = cart_updates(n, repeat, True), cart_updates(n, repeat, False)
    out = {"n": n}
    for name in fast:
        f, s = fast[name], slow[name]
        out[name] = {"update_s": f["update_s"], "baseline_update_s": s["update_s"],
                     "speedup": s["update_s"] / f["update_s"], "build_s": f["build_s"],
                     "first_update_s": f["first_update_s"], "baseline_first_update_s": s["first_update_s"],
                     "max_relative_difference": relative_difference(f["u_next"], s["u_next"])}
    out["peak_rss_mib"] = peak_mib()
    return out


def dense_newton(n: int) -> dict:
    setup = CartPendulumSetup()
    r = cart_reference(n)
    law = NewtonLaw(r, setup.control_model(r), track_condition=False)
    y = r.copy()
    t = median_time(lambda: law.direction(np.zeros(n - 2), y[2:], r[2:] - y[2:]), [()] * 2)
    return {"n": n, "newton_update_s": t, "peak_rss_mib": peak_mib(), "matrix_mib": 2 * 8 * (n - 2) ** 2 / 2**20}


def main():
    out = {"baseline_rss_mib": peak_mib()}
    out["printhead"] = printhead()
    out["msd_synthesis_s"], out["msd_synthesis_dissertation_s"] = msd_synthesis(), 29.0
    small = [cart(401, 30), cart(1001, 20)]  # 401: the Table 4.1 trial of the Table 4.2 study
    out["dense_newton"] = [dense_newton(n) for n in (1001, 2001, 4001)]
    out["cart_pendulum"] = [*small, cart(100_001, 3)]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
