"""Shared pictures: NRMSE per trial on a log scale, with markers for stale, held and diverging trials.

One drawing for `ilc experiment --plot`, `ilc monitor --png` and `ilc log plot`, so the three agree.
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
