"""Model checks of a DiscreteLTI plant: P-type monotone-convergence gain, a model report, the laws that apply.

P-type ILC u_{j+1}(k) = u_j(k) + gamma e_j(k + m) acts on the *aligned* plant p(i) = h(i + m)
(Bristow eq. 1-3), so the trial-to-trial error map is I - gamma P with P the N x N lower-triangular
Toeplitz matrix of p(0..N-1). That matrix is a compression of the Toeplitz operator of the symbol
P_N(e^{j theta}) = sum_{i<N} p(i) e^{-j theta i}, hence

    ||I - gamma P||_2 <= max_theta |1 - gamma P_N(e^{j theta})|,

and the frequency-domain condition |1 - gamma P_N| < 1 on [0, pi] is sufficient for monotone
convergence of the error 2-norm: the check |1 - e^{j theta} L(e^{j theta}) P(e^{j theta})| of the
Bristow extraction (section 2.3) with L = gamma and the one-sample lead generalised to m. Since
|1 - gamma P|^2 = 1 - 2 gamma Re P + gamma^2 |P|^2, it holds for 0 < gamma < min 2 Re P / |P|^2
exactly when Re P > 0 at every theta.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ilc_core.lti.system import DiscreteLTI, ModelError

LAWS = ("none", "ptype", "pd", "norm-optimal", "constrained", "gradient", "ililc", "stable-inversion", "adaptive-q")
MODEL_FREE_LAWS = ("none", "ptype", "pd")       # need the relative degree at most
GROWTH_SENSITIVE_LAWS = ("norm-optimal", "constrained", "gradient")  # lifted model over a trial: no growing modes
INVERSION_LAWS = ("ililc", "stable-inversion")  # the stable inverse of ilc_core.inversion.lti
UNIT_CIRCLE_TOL = 1e-6   # a zero or pole with | |z| - 1 | below this is on the unit circle
MIN_GRID = 4096          # fewest FFT points of the P-type frequency grid over [0, 2 pi)


class Applicability(NamedTuple):
    """Laws that apply to a model, and a one-line reason for each one that does not."""

    applicable: tuple[str, ...]
    reasons: dict[str, str]


def ptype_monotone(system: DiscreteLTI, n_samples: int) -> dict:
    """Monotone-convergence check of P-type ILC on the aligned plant of an N-sample trial.

    Parameters
    ----------
    system : DiscreteLTI
        The plant.
    n_samples : int
        Trial length N (> relative degree); the symbol uses the aligned p(0..N-1).

    Returns
    -------
    dict
        ``monotone_possible`` (Re P > 0 at every grid theta), ``gamma_max`` = min 2 Re P / |P|^2
        [input units / output units] or None, ``gamma_recommended`` = gamma_max / 2 or None,
        ``contraction`` = max |1 - gamma_recommended P| (the error-norm factor bound per trial) or
        None; when it fails, ``failing_band_hz`` = [lowest, highest] frequency [Hz] with Re P <= 0
        and ``failing_fraction`` of the grid there; ``relative_degree``, ``n_samples``,
        ``grid_points``, ``message``.
    """
    lifted = system.lifted(n_samples)
    size = max(MIN_GRID, 1 << math.ceil(math.log2(8 * lifted.markov.size)))
    P = np.fft.rfft(lifted.markov, size)  # P_N(e^{j theta_k}), theta_k = 2 pi k / size, k = 0..size/2
    theta = 2.0 * np.pi * np.arange(P.size) / size
    positive = P.real > 0
    result = {"n_samples": lifted.n_samples, "relative_degree": lifted.relative_degree, "grid_points": int(P.size),
              "monotone_possible": bool(np.all(positive)), "gamma_max": None, "gamma_recommended": None,
              "contraction": None, "failing_band_hz": None, "failing_fraction": 0.0}
    if result["monotone_possible"]:
        gamma_max = float(np.min(2.0 * P.real / np.abs(P) ** 2))
        gamma = gamma_max / 2.0
        result.update(gamma_max=gamma_max, gamma_recommended=gamma,
                      contraction=float(np.max(np.abs(1.0 - gamma * P))),
                      message=f"monotone for 0 < gamma < {gamma_max:.6g}; recommended gamma = {gamma:.6g}")
        return result
    failing = theta[~positive] / (2 * np.pi * system.sample_time)
    band = [float(failing[0]), float(failing[-1])]
    fraction = float(np.mean(~positive))
    result.update(failing_band_hz=band, failing_fraction=fraction,
                  message=f"Re P(e^{{j theta}}) <= 0 between {band[0]:.4g} and {band[1]:.4g} Hz "
                          f"({100 * fraction:.3g} % of 0..Nyquist): no P-type gain converges monotonically"
                          + _sign_hint(P))
    return result


def model_report(system: DiscreteLTI) -> dict:
    """JSON-ready summary: poles, zeros (flagged non-minimum-phase when |z| >= 1), relative degree, DC gain.

    Returns
    -------
    dict
        ``order``, ``sample_time`` [s], ``relative_degree`` [samples], ``dc_gain`` (P(1) [output / input
        units], None for a pole at z = 1), ``stable``, ``minimum_phase``, ``poles`` (re, im, abs,
        frequency_hz and damping of the equivalent continuous pole), ``zeros`` (re, im, abs,
        non_minimum_phase), ``model`` ("state_space" or "impulse_response") and, for impulse-response
        models, ``realisation_fit`` (relative ERA fit).
    """
    zeros = system.zeros()
    dc = system.dc_gain
    report = {
        "model": "impulse_response" if system.markov is not None else "state_space",
        "order": system.order,
        "sample_time": system.sample_time,
        "relative_degree": system.relative_degree,
        "dc_gain": dc if math.isfinite(dc) else None,
        "stable": system.is_stable,
        "minimum_phase": bool(np.all(np.abs(zeros) < 1.0)),
        "poles": [_pole_entry(p, system.sample_time) for p in system.poles()],
        "zeros": [{**_complex_entry(z), "non_minimum_phase": bool(abs(z) >= 1.0)} for z in zeros],
    }
    if system.markov is not None:
        report["realisation_fit"] = system.realisation_fit
    return report


def applicable_laws(system: DiscreteLTI, n_samples: int | None = None) -> Applicability:
    """The laws of ``LAWS`` that apply to ``system`` (and to an N-sample trial when ``n_samples`` is given).

    Rules: every law needs N > relative degree; "none", "ptype", "pd" need nothing else; the
    model-based "norm-optimal", "constrained", "gradient" need no pole outside the unit circle (a
    growing mode makes the lifted model ill-conditioned over a trial); "adaptive-q" designs its
    Q-filter from the frequency response and needs a stable model; "ililc" and "stable-inversion"
    use the stable inverse of Spiegel eq. 4.38-4.42 (biproper models too, relative degree 0), which needs
    zeros off the unit circle.
    """
    reasons: dict[str, str] = {}
    m = system.relative_degree
    short = n_samples is not None and not n_samples > m
    poles = system.poles()
    growing = poles[np.abs(poles) > 1.0 + UNIT_CIRCLE_TOL]
    not_inside = poles[np.abs(poles) >= 1.0]
    zeros = system.zeros()
    on_circle = zeros[np.abs(np.abs(zeros) - 1.0) <= UNIT_CIRCLE_TOL]
    for law in LAWS:
        if short:
            reasons[law] = f"the trial of {n_samples} samples is not longer than the relative degree {m}"
        elif law in GROWTH_SENSITIVE_LAWS and growing.size:
            reasons[law] = f"needs a model without growing modes; poles outside the unit circle: {_numbers(growing)}"
        elif law == "adaptive-q" and not_inside.size:
            reasons[law] = f"needs a stable model; poles on or outside the unit circle: {_numbers(not_inside)}"
        elif law in INVERSION_LAWS and on_circle.size:
            reasons[law] = f"stable inversion needs zeros off the unit circle; zeros on it: {_numbers(on_circle)}"
    return Applicability(tuple(law for law in LAWS if law not in reasons), reasons)


def check_law(system: DiscreteLTI, law: str, n_samples: int | None = None) -> None:
    """ModelError naming the law and the reason when ``law`` does not apply to ``system``."""
    if law not in LAWS:
        raise ModelError("law", f"unknown law {law!r}; choose one of {', '.join(LAWS)}")
    reason = applicable_laws(system, n_samples).reasons.get(law)
    if reason:
        raise ModelError("law", f"{law} does not apply to this model: {reason}")


def bode(system: DiscreteLTI, freqs_hz) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude |P| [output / input units] and unwrapped phase [deg] at frequencies f [Hz], 0 <= f <= 1 / (2T).

    The plant's own response P(e^{j 2 pi f T}) (delay and relative degree included, not aligned).
    """
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=np.float64))
    nyquist = 0.5 / system.sample_time
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(f > nyquist * (1 + 1e-12)):
        raise ModelError("freqs_hz", f"expected finite frequencies in [0, {nyquist:.6g}] Hz (Nyquist)")
    P = system.frequency_response(2.0 * np.pi * f * system.sample_time)
    return np.abs(P), np.degrees(np.unwrap(np.angle(P)))


def _sign_hint(P: np.ndarray) -> str:
    return " (Re P < 0 at every frequency: the plant inverts; negate the gain)" if np.all(P.real < 0) else ""


def _complex_entry(z: complex) -> dict:
    return {"re": float(z.real), "im": float(z.imag), "abs": float(abs(z))}


def _pole_entry(p: complex, T: float) -> dict:
    """A pole with the natural frequency [Hz] and damping of s = ln(p) / T (None for p = 0)."""
    entry = _complex_entry(p)
    if abs(p) > 0:
        s = np.log(complex(p)) / T
        entry["frequency_hz"] = float(abs(s) / (2 * np.pi))
        entry["damping"] = float(-s.real / abs(s)) if abs(s) > 0 else 1.0
    else:
        entry["frequency_hz"], entry["damping"] = None, None
    return entry


def _numbers(values: np.ndarray) -> str:
    return ", ".join(f"{v.real:.6g}" if abs(v.imag) < 1e-12 else f"{v.real:.6g}{v.imag:+.6g}j" for v in values)
