"""Shared pictures: NRMSE per trial on a log scale, with markers for stale, held and diverging trials.

One drawing for `ilc experiment --plot`, `ilc monitor --plot` and `ilc log plot`, so the three agree.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

NRMSE_LABEL = "NRMSE = RMS(r - y) / max|r|"  # ilc_core.metrics
# marker, colour and legend text of each trial mark
MARKS = {"stale": ("v", "tab:orange", "stale (feedforward late)"),
         "held": ("s", "tab:gray", "held"),
         "diverging": ("x", "tab:red", "diverging (guard)")}


@dataclass
class Series:
    """One curve: NRMSE per trial, and the trials carrying each mark (keys of MARKS)."""

    label: str
    trials: list[int]
    nrmse: list[float]
    marks: dict[str, list[int]] = field(default_factory=dict)


def agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_nrmse(ax, series: list[Series], title: str = "") -> None:
    """NRMSE per trial (log scale) of every series, trial marks drawn on their curve."""
    from matplotlib.ticker import MaxNLocator

    marked = set()
    for s in series:
        values = [v if math.isfinite(v) and v > 0 else math.nan for v in s.nrmse]
        line, = ax.semilogy(s.trials, values, "o-", ms=3, lw=1.2, label=s.label)
        at = dict(zip(s.trials, values))
        for mark, trials in s.marks.items():
            pts = [(k, at[k]) for k in trials if k in at and math.isfinite(at[k])]
            if not pts:
                continue
            marker, colour, text = MARKS[mark]
            ax.plot(*zip(*pts), marker, color=colour, ms=8, mew=1.5, ls="none",
                    label=None if mark in marked else text)
            marked.add(mark)
    ax.set_xlabel("trial")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(NRMSE_LABEL)
    if title:
        ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def save(fig, path) -> str:
    """Write ``fig`` to ``path`` atomically (a viewer reloading it never sees half a PNG)."""
    plt = agg()
    path = os.fspath(path)
    tmp = f"{path}.tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def nrmse_png(path, series: list[Series], title: str = "") -> str:
    plt = agg()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    draw_nrmse(ax, series, title)
    return save(fig, path)


# SI prefixes for axes: the data in [1, 1000) of the prefixed unit (3 mm, not 0.003 m)
_PREFIXES = ((1e-9, "n"), (1e-6, "µ"), (1e-3, "m"), (1.0, ""), (1e3, "k"))
_PREFIXABLE = {"m", "s", "V", "m/s", "A", "N", "Hz"}  # compound powers (V^2, m^3) keep their unit


def si_scale(max_abs: float, unit: str) -> tuple[float, str]:
    """(factor, unit label) that shows data of magnitude ``max_abs`` [unit] in a prefixed unit, e.g. (1e3, "mm")."""
    if unit not in _PREFIXABLE or not math.isfinite(max_abs) or max_abs <= 0:
        return 1.0, unit
    scale, prefix = next(((s, p) for s, p in reversed(_PREFIXES) if max_abs >= s), _PREFIXES[0])
    return 1.0 / scale, prefix + unit


def axis_label(name: str, values, unit: str) -> tuple[float, str]:
    """(factor, "name [prefixed unit]") for plotting ``values`` [unit]; "name" alone when the unit is unknown."""
    import numpy as np

    if not unit:
        return 1.0, name
    factor, shown = si_scale(float(np.max(np.abs(values))) if np.size(values) else 0.0, unit)
    return factor, f"{name} [{shown}]"
