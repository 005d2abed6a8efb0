"""Pictures and files of `ilc pulse`: the designed waveform and its response on every channel model,
the DoD sweep's ejection velocities, the waveform as CSV.

Time axes in us (the channel samples at 50 ns .. us), velocities in m/s, voltages in V.
"""

from __future__ import annotations

import csv

import numpy as np
from scipy.signal import lfilter

from ilc_nodes.cli.common import CommandError
from ilc_nodes.plots import agg, save


def responses(waveform, deltas) -> np.ndarray:
    """Meniscus velocity [m/s] of ``waveform`` on each channel model H(q, Delta) (rows of ``deltas``), from rest."""
    from sim_plants.inkjet.channel import transfer_function

    out = []
    for delta in np.atleast_2d(deltas):
        num, den = transfer_function(delta)
        out.append(lfilter(num, den, waveform))
    return np.array(out)


def model_labels(deltas) -> list[str]:
    return ["nominal" if not np.any(d) else f"Delta = ({d[0]:+.3g}, {d[1]:+.3g})" for d in np.atleast_2d(deltas)]


def design_png(path: str, obj: dict, method: str, deltas) -> str:
    """Waveform [V], velocity on every model against y_ref [m/s], tracking error per model [m/s]."""
    from sim_plants.inkjet.setup import design_reference

    u = np.asarray(obj["waveform"], dtype=float)
    t_us = np.arange(u.size) * obj["sample_time"] * 1e6
    ys = responses(u, deltas)
    ref = design_reference(u.size)
    plt = agg()
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True, constrained_layout=True)
    axes[0].plot(t_us, u, color="k", lw=1.2)
    axes[0].set_ylabel("pulse u [V]")
    bound = obj.get("gamma_upper")
    axes[0].set_title(f"{method} pulse" + (f", certified worst-case cost {bound:.3g} (m/s)^2" if bound else ""))
    axes[1].plot(t_us, ref, "k--", lw=1.5, label="y_ref")
    for y, label in zip(ys, model_labels(deltas)):
        axes[1].plot(t_us, y, lw=1, label=label)
        axes[2].plot(t_us, y - ref, lw=1, label=label)
    axes[1].set_ylabel("meniscus velocity [m/s]")
    axes[2].set_ylabel("error y - y_ref [m/s]")
    axes[2].set_xlabel("time [us]")
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[1].legend(fontsize=8)
    axes[2].legend(fontsize=8)
    return save(fig, path)


def sweep_png(path: str, obj: dict) -> str:
    """Ejection velocity [m/s] of every drop against the DoD frequency [kHz], one panel per pulse, one
    colour per channel model (a flat band = a pulse insensitive to the DoD frequency)."""
    plt = agg()
    names = list(obj["pulses"])
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 3.2 * len(names)), sharex=True, squeeze=False,
                             constrained_layout=True)
    f_khz = np.asarray(obj["frequencies"]) / 1e3
    for ax, name in zip(axes[:, 0], names):
        pulse = obj["pulses"][name]
        for k, (model, label) in enumerate(zip(pulse["models"], model_labels([m["delta"] for m in pulse["models"]]))):
            v = np.asarray(model["velocities"])  # (F, drops)
            colour = f"C{k}"
            ax.plot(np.repeat(f_khz, v.shape[1]), v.ravel(), ".", ms=2, color=colour, alpha=0.5)
            ax.plot(f_khz, v.mean(axis=1), "-", color=colour, lw=1, label=f"{label} (spread {model['spread']:.3g} m/s)")
        ax.set_title(f"{name}: worst spread {pulse['worst_spread']:.3g} m/s")
        ax.set_ylabel("ejection velocity [m/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("DoD frequency [kHz]")
    return save(fig, path)


def write_waveform_csv(path: str, obj: dict) -> str:
    """t [s], u [V] per sample: a file an arbitrary waveform generator or MATLAB reads."""
    u = np.asarray(obj["waveform"], dtype=float)
    try:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t_s", "u_V"])
            for k, value in enumerate(u):
                w.writerow([repr(float(k * obj["sample_time"])), repr(float(value))])
    except OSError as exc:
        raise CommandError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path
