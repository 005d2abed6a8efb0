"""Identification routines of Spiegel Ch. 2, for fitting the e-jet models to camera data.

- :func:`grid_search_buildup`: c_rI, c_dE by the mean build-up flow RMS error (eq. 2.44).
- :func:`fit_flow_jetting` / :func:`flow_continuous`: least squares of eq. 2.24 and the pole /
  final-value conversion (2.25)-(2.27).
- :func:`fit_meniscus_jetting` / :func:`meniscus_continuous`: the constrained least squares
  (2.45)-(2.46) and the conversion (2.29).
- :func:`identify_delay`, :func:`equilibrium_position`: d and h_eq (Sec. 2.2.2.2).
- :func:`fit_pwa_flow`, :func:`fit_droplet_gain`, :func:`fit_reset`, :func:`switch_times`:
  the PWA droplet model's parameters (Sec. 2.3.2.3).
All quantities in SI units; inputs are squared-voltage signals [V^2].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.truth import TruthSimulator


@dataclass(frozen=True)
class BuildupExperiment:
    """One recorded trial for the build-up grid search (eq. 2.44).

    V2 : squared voltage per sample [V^2]; Q : measured flow [m^3/s]; buildup : boolean
    mask of the samples K_p1 in build-up (from the video).
    """

    V2: np.ndarray
    Q: np.ndarray
    buildup: np.ndarray


def grid_search_buildup(params: EjetParams, experiments: Sequence[BuildupExperiment], c_rI_values,
                        c_dE_values) -> dict:
    """Grid search of (c_rI, c_dE) minimising Err of eq. 2.44 (RK4 at params.yaml's step).

    Each candidate is simulated over the samples up to the last build-up sample of each
    experiment. Candidates whose simulation leaves the model's validity get Err = inf (the
    hatched region of Fig. 2.5).

    Returns
    -------
    dict
        ``c_rI``, ``c_dE`` of the minimum, ``error`` (Err there, m^3/s) and ``errors``
        (len(c_rI_values) x len(c_dE_values) array).
    """
    c_rI_values, c_dE_values = np.asarray(c_rI_values, float), np.asarray(c_dE_values, float)
    errors = np.full((c_rI_values.size, c_dE_values.size), np.inf)
    for i, c_rI in enumerate(c_rI_values):
        for j, c_dE in enumerate(c_dE_values):
            candidate = params.replace(c_rI=float(c_rI), c_dE=float(c_dE))
            rms = []
            for exp in experiments:
                n = int(np.flatnonzero(exp.buildup)[-1]) + 1
                try:
                    Q_sim = TruthSimulator(candidate, max(n, 2)).simulate(exp.V2[: max(n, 2)]).Q[:n]
                except ValueError:
                    rms = [np.inf]
                    break
                mask = exp.buildup[:n]
                rms.append(np.sqrt(np.mean((exp.Q[:n][mask] - Q_sim[mask]) ** 2)))
            errors[i, j] = np.mean(rms)
    i, j = np.unravel_index(np.argmin(errors), errors.shape)
    return {"c_rI": float(c_rI_values[i]), "c_dE": float(c_dE_values[j]), "error": float(errors[i, j]),
            "errors": errors}


def _lstsq(A, b):
    """Least squares with column scaling (flows ~1e-12 m^3/s next to inputs ~1e6 V^2)."""
    A, b = np.asarray(A, float), np.asarray(b, float)
    if A.shape[0] < A.shape[1]:
        raise ValueError(f"least squares needs at least {A.shape[1]} samples, got {A.shape[0]}")
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    return np.linalg.lstsq(A / scale, b, rcond=None)[0] / scale


def fit_flow_jetting(dQ_trials, u_trials) -> tuple[float, float, float]:
    """(a~_Q1, a~_Q0, b~_Q) of dQ(k+2) = a~_Q1 dQ(k+1) + a~_Q0 dQ(k) + b~_Q u(k) (eq. 2.24).

    ``dQ_trials``, ``u_trials``: sequences of per-trial jetting segments of dQ = Q - Q_f and
    u = V^2 - V_h^2, sampled at T_s.
    """
    rows, rhs = [], []
    for dQ, u in zip(dQ_trials, u_trials):
        dQ, u = np.asarray(dQ, float), np.asarray(u, float)
        rows.append(np.column_stack([dQ[1:-1], dQ[:-2], u[:-2]]))
        rhs.append(dQ[2:])
    a1, a0, b = _lstsq(np.vstack(rows), np.concatenate(rhs))
    return float(a1), float(a0), float(b)


def flow_continuous(a1_d, a0_d, b_d, sample_time) -> tuple[float, float, float]:
    """(a_Q1, a_Q0, b_Q) of eq. 2.23 by pole matching (2.25)-(2.26) and final value (2.27)."""
    p_z = np.roots([1.0, -a1_d, -a0_d]).astype(complex)  # z^2 = a1 z + a0
    if np.any(np.abs(p_z) >= 1.0) or np.any((p_z.imag == 0) & (p_z.real <= 0)):
        raise ValueError(f"discrete poles {p_z} have no stable continuous equivalent (eq. 2.25)")
    p_s = np.log(p_z) / sample_time  # (2.25)
    a_Q1 = float(np.real(p_s.sum()))
    a_Q0 = float(np.real(-p_s.prod()))  # (2.26)
    b_Q = b_d * a_Q0 / (a1_d + a0_d - 1.0)  # (2.27)
    return a_Q1, a_Q0, float(b_Q)


def fit_meniscus_jetting(dh_trials, u_delayed_trials, h_N, h_star, V_h, V_l) -> tuple[float, float]:
    """(a~_h0, b~_h) of dh(k+1) = a~_h0 dh(k) + b~_h u(k-d) (eq. 2.28) by least squares subject
    to the final-value constraint h(t -> inf) >= 0.95 h* (2.45), written as (2.46):

        [h_N - 0.95 h*, V_h^2 - V_l^2] [a~_h0; b~_h] <= h_N - 0.95 h*.

    With one linear inequality the QP is solved exactly: the unconstrained minimiser if it
    is feasible, else the minimiser on the constraint line (KKT). ``u_delayed_trials`` are
    the per-trial segments of u(k - d) aligned with ``dh_trials``.
    """
    A = np.vstack([np.column_stack([np.asarray(dh, float)[:-1], np.asarray(ud, float)[:-1]])
                   for dh, ud in zip(dh_trials, u_delayed_trials)])
    b = np.concatenate([np.asarray(dh, float)[1:] for dh in dh_trials])
    g = np.array([h_N - 0.95 * h_star, V_h**2 - V_l**2])
    c = h_N - 0.95 * h_star
    theta = _lstsq(A, b)
    if g @ theta > c:
        S = np.diag(1.0 / np.linalg.norm(A, axis=0))  # theta = S phi, scaled KKT system
        As, gs = A @ S, g @ S
        kkt = np.block([[As.T @ As, gs[:, None]], [gs[None, :], np.zeros((1, 1))]])
        theta = S @ np.linalg.solve(kkt, np.concatenate([As.T @ b, [c]]))[:2]
    return float(theta[0]), float(theta[1])


def meniscus_continuous(a_d, b_d, sample_time) -> tuple[float, float]:
    """(a_h0, b_h) of eq. 2.30 from (a~_h0, b~_h) by eq. 2.29."""
    if not 0.0 < a_d < 1.0:
        raise ValueError(f"a~_h0 = {a_d} has no stable continuous equivalent (needs 0 < a~_h0 < 1)")
    a_h0 = np.log(a_d) / sample_time
    return float(a_h0), float(b_d * a_h0 / (a_d - 1.0))


def identify_delay(dh_trials, V_trials, V_l, tol) -> int:
    """d = median over trials of the number of jetting samples with V = V_l and |dh| <= tol."""
    counts = [int(np.count_nonzero(np.isclose(V, V_l) & (np.abs(dh) <= tol)))
              for dh, V in zip(map(np.asarray, dh_trials), map(np.asarray, V_trials))]
    return int(np.median(counts))


def equilibrium_position(h0_trials) -> float:
    """h_eq = mean of the measured h(0) over the training trials [m]."""
    return float(np.mean(np.asarray(h0_trials, float)))


def switch_times(first_contiguity_times, first_retraction_times) -> tuple[float, float]:
    """(t_c, t_r): medians of the first contiguity / retraction frame times (Sec. 2.3.2.3)."""
    return float(np.median(first_contiguity_times)), float(np.median(first_retraction_times))


def fit_pwa_flow(Q_trials, u_trials, masks) -> tuple[float, float, float]:
    """(a_1, a_2, b) of Q(t+2T) = a_1 Q(t+T) + a_2 Q(t) + b u(t) (eq. 2.56) on the steps t
    selected by ``masks`` (one boolean array per trial over t = 0..n-3: the stage at t)."""
    rows, rhs = [], []
    for Q, u, m in zip(Q_trials, u_trials, masks):
        Q, u, m = np.asarray(Q, float), np.asarray(u, float), np.asarray(m, bool)[: len(Q) - 2]
        rows.append(np.column_stack([Q[1:-1], Q[:-2], u[:-2]])[m])
        rhs.append(Q[2:][m])
    a1, a2, b = _lstsq(np.vstack(rows), np.concatenate(rhs))
    return float(a1), float(a2), float(b)


def fit_droplet_gain(Q_trials, Vd_trials, masks, sample_time) -> float:
    """b_Qd of V_d(t+T) = V_d(t) + b_Qd T/2 (Q(t+T) + Q(t)) (eq. 2.52) on contiguity steps t
    after the first (``masks`` over t = 0..n-2)."""
    x, y = [], []
    for Q, Vd, m in zip(Q_trials, Vd_trials, masks):
        Q, Vd, m = np.asarray(Q, float), np.asarray(Vd, float), np.asarray(m, bool)[: len(Q) - 1]
        x.append((0.5 * sample_time * (Q[1:] + Q[:-1]))[m])
        y.append(np.diff(Vd)[m])
    return float(_lstsq(np.concatenate(x)[:, None], np.concatenate(y))[0])


def fit_reset(V_trials, Vd_trials, Q_trials, first_indices, b_Qd, sample_time) -> tuple[float, float]:
    """(psi_0, psi_1) of the reset V_d+ = V_d- + psi_0 V- + psi_1 (eq. 2.53), from the first
    contiguity step k of each trial (eq. 2.54, second case)."""
    rows, rhs = [], []
    for V, Vd, Q, k in zip(V_trials, Vd_trials, Q_trials, first_indices):
        vol = 0.5 * sample_time * (Q[k + 1] + Q[k])
        rows.append([V[k], 1.0])
        rhs.append(Vd[k + 1] - Vd[k] - b_Qd * vol)
    psi0, psi1 = _lstsq(np.array(rows), np.array(rhs))
    return float(psi0), float(psi1)
