"""Speed figures of ilc_core's lifted models, stable inverses and laws; prints ONE JSON object.

- msd_synthesis_s: Ch. 3 MSD, 949-sample lifted model + its dense Jacobian, from scratch
  (dissertation: 29 s with CasADi; target <= 2 s).
- cart-pendulum ILILC (Picard inverse JVP) and gradient (model VJP) per-trial updates at
  n ~ 1000 and n = 100 000 (target <= 10 ms and <= 1 s), with the one-time build times and
  the first update (which expands the CasADi functions to SX for n <= 4000).
- Newton (dense Jacobian + inverse) per-trial time and memory up to the largest n tried.
Memory: the process's peak RSS (MiB) after each stage; stages run in order of growing memory,
so each figure is that stage's peak (``baseline_rss_mib`` is the peak before any stage).
"""

from __future__ import annotations

import json
import resource
import time

import numpy as np

from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.newton import NewtonLaw
from sim_plants.cart_pendulum.setup import CartPendulumSetup, rest_to_rest
from sim_plants.msd.setup import MsdSetup


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def timed(fn, repeat=1):
    """(first call s, mean of ``repeat`` further calls s); the first includes one-time work."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return first, (time.perf_counter() - t0) / repeat


def cart_reference(n: int) -> np.ndarray:
    """The cart-pendulum surrogate move, repeated to fill n samples."""
    one = rest_to_rest(400, 40, 100, 60, 0.3)
    return np.resize(one, n)


def msd_synthesis() -> float:
    t0 = time.perf_counter()
    model = MsdSetup().control_model(951)
    model.jacobian(np.zeros(model.size))
    return time.perf_counter() - t0


def per_trial(n: int, repeat: int) -> dict:
    setup = CartPendulumSetup()
    r = cart_reference(n)
    t0 = time.perf_counter()
    ililc = IlilcLaw(r, setup.inverse(r))
    build_ililc = time.perf_counter() - t0
    t0 = time.perf_counter()
    gradient = GradientLaw(r, setup.control_model(r), 1.1)
    build_gradient = time.perf_counter() - t0
    y = r + 1e-4 * np.random.default_rng(0).standard_normal(n)
    u = np.zeros(n)
    first_ililc, t_ililc = timed(lambda: ililc.update(u, y), repeat)
    first_grad, t_grad = timed(lambda: gradient.update(u, y), repeat)
    return {"n": n, "ililc_update_s": t_ililc, "gradient_update_s": t_grad, "ililc_build_s": build_ililc,
            "gradient_build_s": build_gradient, "ililc_first_update_s": first_ililc,
            "gradient_first_update_s": first_grad, "peak_rss_mib": peak_mib()}


def dense_newton(n: int) -> dict:
    setup = CartPendulumSetup()
    r = cart_reference(n)
    law = NewtonLaw(r, setup.control_model(r), track_condition=False)
    y = r.copy()
    _, t = timed(lambda: law.direction(np.zeros(n - 2), y[2:], r[2:] - y[2:]))
    return {"n": n, "newton_update_s": t, "peak_rss_mib": peak_mib(),
            "matrix_mib": 2 * 8 * (n - 2) ** 2 / 2**20}


def main():
    out = {"baseline_rss_mib": peak_mib()}
    out["msd_synthesis_s"], out["msd_synthesis_dissertation_s"] = msd_synthesis(), 29.0
    small = per_trial(1001, 20)
    out["dense_newton"] = [dense_newton(n) for n in (1001, 2001, 4001)]
    out["per_trial"] = [small, per_trial(100_001, 2)]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
