"""Drop-on-demand (DoD) frequency simulation of the inkjet channel (the paper's motivation, Sec. I).

A printhead fires one actuation pulse u per drop; at DoD frequency f the pulses are P = round(1 / (f Ts))
samples apart, so the channel is driven by the train sum_j u(k - j P). The channel is linear, so the
meniscus velocity of the train is the superposition of single-pulse responses: drop j sees its own
response plus the residual oscillation left by the drops before it. The velocity at ejection of drop j
is taken at k = j P + k_e, with k_e the sample of the peak of y_ref (the designed ejection instant;
k_e = 41, 10.25 us for the surrogate reference). A pulse whose residual oscillation has died out before
the next drop gives the same ejection velocity at every f; the spread of the ejection velocities over a
sweep of f (and over the drops of each train) measures how far it is from that. The paper gives no
drop-velocity numbers (extraction 0, item 5), so nothing here is compared with the source.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from sim_plants.inkjet.channel import PARAMS, SAMPLE_TIME, transfer_function


@dataclass(frozen=True)
class SweepResult:
    frequencies: np.ndarray   # (F,) [Hz]
    periods: np.ndarray       # (F,) [samples] between pulses
    velocities: np.ndarray    # (F, drops) ejection velocity of each drop [m/s]
    single: float             # ejection velocity of an isolated drop [m/s]

    @property
    def spread(self) -> float:
        """max - min of all ejection velocities over the sweep [m/s]."""
        return float(np.ptp(self.velocities))

    @property
    def relative_spread(self) -> float:
        """spread / |isolated-drop velocity|."""
        return self.spread / abs(self.single)


def period_samples(frequency: float, sample_time: float = SAMPLE_TIME) -> int:
    """Samples between pulses at DoD frequency ``frequency`` [Hz]."""
    if not frequency > 0 or not np.isfinite(frequency):
        raise ValueError(f"DoD frequency must be a finite value > 0 Hz, got {frequency}")
    period = int(round(1.0 / (frequency * sample_time)))
    if period < 1:
        raise ValueError(f"DoD frequency {frequency:g} Hz is above the sample rate {1 / sample_time:g} Hz")
    return period


def ejection_velocities(pulse, numerator, denominator, period: int, drops: int, eject: int) -> np.ndarray:
    """Meniscus velocity at the ejection instant j * period + eject of each of ``drops`` pulses [m/s]."""
    pulse = np.asarray(pulse, dtype=float)
    last = (drops - 1) * period
    train = np.zeros(last + max(pulse.size, eject + 1))
    for j in range(drops):
        train[j * period: j * period + pulse.size] += pulse
    y = lfilter(numerator, denominator, train)
    return y[np.arange(drops) * period + eject]


def sweep(pulse, numerator, denominator, frequencies, eject: int, drops: int | None = None,
          sample_time: float = SAMPLE_TIME) -> SweepResult:
    """Ejection velocities of a pulse train at each DoD frequency for the channel numerator/denominator."""
    drops = int(PARAMS["dod"]["drops"] if drops is None else drops)
    if drops < 1:
        raise ValueError(f"drops must be >= 1, got {drops}")
    freqs = np.asarray(frequencies, dtype=float)
    periods = np.array([period_samples(f, sample_time) for f in freqs])
    v = np.array([ejection_velocities(pulse, numerator, denominator, p, drops, eject) for p in periods])
    single = float(ejection_velocities(pulse, numerator, denominator, 1, 1, eject)[0])
    return SweepResult(freqs, periods, v, single)


def default_frequencies() -> np.ndarray:
    start, stop, count = PARAMS["dod"]["sweep"]
    return np.linspace(float(start), float(stop), int(count))


def eject_sample(reference) -> int:
    """k_e: the sample of the peak of y_ref (the designed ejection instant)."""
    return int(np.argmax(np.asarray(reference, dtype=float)))


def compare(pulses: dict, deltas, frequencies, eject: int, drops: int | None = None) -> dict:
    """Sweep every pulse over every channel model H(q, Delta) (rows of ``deltas``); a JSON-able summary.

    Per pulse and model: the isolated-drop velocity, the spread (max - min) of the ejection velocities over
    the sweep and all drops [m/s], and that spread relative to the model's isolated-drop velocity.
    ``worst_spread`` / ``worst_relative_spread`` are the largest over the models. The absolute spread is the
    figure for pulses that track the same y_ref; the relative one is invariant to scaling the pulse.
    """
    out = {}
    for name, pulse in pulses.items():
        models = []
        for delta in np.atleast_2d(np.asarray(deltas, dtype=float)):
            num, den = transfer_function(delta)
            s = sweep(pulse, num, den, frequencies, eject, drops)
            models.append({"delta": delta.tolist(), "single_velocity": s.single, "spread": s.spread,
                           "relative_spread": s.relative_spread, "velocities": s.velocities.tolist()})
        out[name] = {"max_abs_u": float(np.max(np.abs(pulse))), "models": models,
                     "worst_spread": max(m["spread"] for m in models),
                     "worst_relative_spread": max(m["relative_spread"] for m in models)}
    return out
