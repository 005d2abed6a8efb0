"""Trial-log analysis, ROS-free apart from CDR decoding: summaries, CSV export, plots.

Works on the bags of ilc_nodes.trial_logger (read tolerantly, so a bag cut short by SIGKILL
is analysed up to its last complete chunk).
"""

from __future__ import annotations

import csv
import pathlib
from collections import defaultdict

import numpy as np

from ilc_core.metrics import trial_metrics
from ilc_core.supervisor import STATE_DIVERGING, STATE_HELD
from ilc_nodes.bag import deserializer, read_bag
from ilc_nodes.plots import Series
from sim_plants.registry import plant_units

TRIAL = "ilc_msgs/msg/Trial"
STATUS = "ilc_msgs/msg/LearningStatus"
FEEDFORWARD = "ilc_msgs/msg/Feedforward"


def load(path) -> dict:
    """{'result': ReadResult, 'trials': {topic: [msg...]}, 'status': {topic: [msg...]}, 'counts': {...},
    'duplicates': {topic: {trial: {'copies': n, 'identical': bool}}}}.

    One Trial message per trial index and topic (the first one logged): transient-local history
    can deliver a trial twice, and a restarted plant counts from 0 again. The indices that
    occurred more than once are in 'duplicates' ('identical': every copy has the same bytes).
    """
    result = read_bag(path)
    decode = deserializer()
    raw, status, counts = defaultdict(list), defaultdict(list), defaultdict(int)
    for m in result.messages:
        counts[m.topic] += 1
        if m.msgtype == TRIAL:
            raw[m.topic].append((decode(m.msgtype, m.data), m.data))
        elif m.msgtype == STATUS:
            status[m.topic].append(decode(m.msgtype, m.data))
    trials, duplicates = {}, {}
    for topic, items in raw.items():
        trials[topic], duplicates[topic] = one_per_trial(items)
    return {"result": result, "trials": trials, "status": dict(status), "counts": dict(counts),
            "duplicates": duplicates}


def one_per_trial(items) -> tuple[list, dict]:
    """(msg, cdr bytes) pairs -> (first msg of each trial index, by index; {index: {'copies', 'identical'}}
    for the indices logged more than once)."""
    by_trial: dict[int, list] = defaultdict(list)
    for msg, data in items:
        by_trial[int(msg.trial)].append((msg, data))
    first = [by_trial[k][0][0] for k in sorted(by_trial)]
    dups = {k: {"copies": len(c), "identical": all(d == c[0][1] for _, d in c)}
            for k, c in sorted(by_trial.items()) if len(c) > 1}
    return first, dups


def signals(msg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.frombuffer(msg.reference, dtype=np.float64), np.frombuffer(msg.input, dtype=np.float64),
            np.frombuffer(msg.output, dtype=np.float64))


def info(path) -> dict:
    """Summary of a bag: complete or cut short, topics and counts, per Trial topic one row of
    metrics per trial index and the duplicates merged into it ('count' extra messages, the
    'trials' indices they had, the 'differing' ones whose copies are not byte-identical)."""
    data = load(path)
    res = data["result"]
    out = {"path": str(path), "complete": res.complete, "truncated_reason": res.error,
           "message_count": len(res.messages),
           "topics": [{"topic": t, "type": mt, "count": data["counts"].get(t, 0)} for t, (mt, _) in res.topics.items()],
           "plants": []}
    for topic, msgs in data["trials"].items():
        rows = []
        for msg in msgs:
            r, u, y = signals(msg)
            rows.append({"trial": int(msg.trial), **trial_metrics(r, y), "stale": bool(msg.stale),
                         "feedforward_trial": int(msg.feedforward_trial), "n": int(r.size)})
        dups = data["duplicates"][topic]
        out["plants"].append({"topic": topic, "plant": msgs[0].plant if msgs else "", "trials": rows,
                              "duplicates": {"count": sum(d["copies"] - 1 for d in dups.values()),
                                             "trials": list(dups),
                                             "differing": [k for k, d in dups.items() if not d["identical"]]}})
    return out


def cell(x) -> str:
    """A float as a CSV cell: the shortest text that reads back to the same float (``3.04e-05``,
    ``nan``, ``inf``), never a numpy repr such as ``np.float64(3.04e-05)``."""
    return repr(float(x))


def export_csv(path, directory) -> list[str]:
    """Per Trial topic: <name>_trials.csv (metrics per trial) and <name>_signals.csv (all samples)."""
    directory = pathlib.Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    data = load(path)
    written = []
    for topic, msgs in data["trials"].items():
        stem = topic.strip("/").replace("/", "_") or "trial"
        summary = directory / f"{stem}_trials.csv"
        with open(summary, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["trial", "nrmse", "rms", "max_abs", "stale", "feedforward_trial"])
            for msg in msgs:
                r, _, y = signals(msg)
                m = trial_metrics(r, y)
                w.writerow([msg.trial, cell(m["nrmse"]), cell(m["rms"]), cell(m["max_abs"]), int(msg.stale),
                            msg.feedforward_trial])
        sig = directory / f"{stem}_signals.csv"
        with open(sig, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["trial", "k", "t", "reference", "input", "output"])
            for msg in msgs:
                r, u, y = (map(cell, x.tolist()) for x in signals(msg))
                for k, row in enumerate(zip(r, u, y)):
                    w.writerow([msg.trial, k, cell(k * msg.sample_time), *row])
        written += [str(summary), str(sig)]
    for topic, msgs in data["status"].items():
        stem = topic.strip("/").replace("/", "_")
        f = directory / f"{stem}.csv"
        with open(f, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["trial", "law", "nrmse", "error_rms", "error_max", "update_seconds", "state", "message"])
            for s in msgs:
                w.writerow([s.trial, s.law, cell(s.nrmse), cell(s.error_rms), cell(s.error_max),
                            cell(s.update_seconds), s.state, s.message])
        written.append(str(f))
    return written


def plot(path, output, trials: list[int] | None = None, topic: str | None = None) -> str:
    """PNG: error norm vs trial (log scale) for every plant, and input/output overlays of chosen trials."""
    from ilc_nodes.plots import agg, axis_label, draw_nrmse, save

    plt = agg()
    data = load(path)
    topics = [topic] if topic else sorted(data["trials"])
    if not topics or not all(data["trials"].get(t) for t in topics):
        raise ValueError(f"no Trial messages in {path}" + (f" on {topic}" if topic else ""))
    main = data["trials"][topics[0]]
    indices = [int(m.trial) for m in main]
    chosen = trials if trials else sorted({indices[0], indices[len(indices) // 2], indices[-1]})
    missing = [k for k in chosen if k not in indices]
    if missing:
        raise ValueError(f"trial(s) {missing} not in the log (it has {indices[0]}..{indices[-1]})")
    fig, axes = plt.subplots(4, 1, figsize=(9, 12.5), constrained_layout=True)
    plants = sorted({data["trials"][t][0].plant for t in topics})
    draw_nrmse(axes[0], [trial_series(t, data) for t in topics], f"error norm vs trial ({', '.join(plants)})")
    units = plant_units(main[0].plant)
    by_trial = {int(m.trial): m for m in main}
    sig = {k: signals(by_trial[k]) for k in chosen}  # (r, u, y) of each chosen trial
    r0 = sig[chosen[0]][0]
    t_axis = np.arange(r0.size) * main[0].sample_time
    ft, t_label = axis_label("time in trial", t_axis, "s")
    fy, y_label = axis_label("output", np.concatenate([r0, *(s[2] for s in sig.values())]), units.get("output", ""))
    fe, e_label = axis_label("tracking error", np.concatenate([s[0] - s[2] for s in sig.values()]),
                             units.get("output", ""))
    fu, u_label = axis_label("input", np.concatenate([s[1] for s in sig.values()]), units.get("input", ""))
    axes[1].plot(ft * t_axis, fy * r0, "k--", lw=1.5, label="reference r")
    for k, (r, u, y) in sig.items():
        axes[1].plot(ft * t_axis, fy * y, lw=1, label=f"output y, trial {k}")
        axes[2].plot(ft * t_axis, fe * (r - y), lw=1, label=f"error r - y, trial {k}")
        axes[3].plot(ft * t_axis, fu * u, lw=1, label=f"input u, trial {k}")
    axes[1].set_ylabel(y_label)
    axes[1].set_title(f"output overlays ({topics[0]})")
    axes[2].set_ylabel(e_label)
    axes[2].set_title("tracking error overlays")
    axes[3].set_ylabel(u_label)
    axes[3].set_xlabel(t_label)
    axes[3].set_title("applied input overlays")
    for a in axes[1:]:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    return save(fig, output)


def trial_series(topic: str, data: dict) -> Series:
    """NRMSE per logged trial of ``topic``; stale trials, and the trials its learner reported held or
    diverging (LearningStatus in the same namespace), marked."""
    msgs = data["trials"][topic]
    namespace = topic.rsplit("/", 1)[0]
    states = {int(s.trial): s.state for st, items in data["status"].items()
              if st.rsplit("/", 1)[0] == namespace for s in items}
    marks = {"stale": [int(m.trial) for m in msgs if m.stale],
             "held": [k for k, s in states.items() if s == STATE_HELD],
             "diverging": [k for k, s in states.items() if s == STATE_DIVERGING]}
    return Series(f"{topic} NRMSE", [int(m.trial) for m in msgs],
                  [trial_metrics(*signals(m)[::2])["nrmse"] for m in msgs], marks)


def murd_axes(data: dict) -> dict[str, list]:
    """{axis: Trial messages} of the mu-RD axis plants (murd-x, murd-y, murd-z) in a log; {} if x or y is missing."""
    axes = {}
    for msgs in data["trials"].values():
        plant = msgs[0].plant
        if plant in ("murd-x", "murd-y", "murd-z"):
            axes[plant[-1]] = msgs
    return axes if {"x", "y"} <= set(axes) else {}


def path_plot(path, output, trials: list[int] | None = None) -> str:
    """PNG of a mu-RD log: the XY path (reference and chosen trials), the maximum contour error per trial
    (Bristow Table 1's measure, sim_plants.murd.contour) and the contour error along the path; lengths in
    the SI prefix that fits them (mm, µm)."""
    from ilc_nodes.plots import agg, axis_label, save
    from sim_plants.murd.contour import ContourMetric

    axes_msgs = murd_axes(load(path))
    if not axes_msgs:
        raise ValueError(f"{path} has no mu-RD x and y axis trials (plants murd-x, murd-y)")
    names = sorted(axes_msgs)
    by_axis = {a: {int(m.trial): m for m in msgs} for a, msgs in axes_msgs.items()}
    common = sorted(set.intersection(*(set(v) for v in by_axis.values())))
    chosen = trials or sorted({common[0], common[-1]})
    missing = [k for k in chosen if k not in common]
    if missing:
        raise ValueError(f"trial(s) {missing} are not logged on every axis ({', '.join(names)})")
    ref = np.column_stack([signals(by_axis[a][common[0]])[0] for a in names])
    actual = {k: np.column_stack([signals(by_axis[a][k])[2] for a in names]) for k in common}
    contour = ContourMetric(ref)
    fp, p_unit = axis_label("", ref[:, :2], "m")
    errors = [contour.max_error(actual[k]) for k in common]
    fc, c_label = axis_label("max contour error", errors, "m")
    plt = agg()
    fig, ax = plt.subplots(3, 1, figsize=(8, 12), constrained_layout=True)
    ax[0].plot(fp * ref[:, 0], fp * ref[:, 1], "k--", lw=1.5, label="reference path")
    for k in chosen:
        ax[0].plot(fp * actual[k][:, 0], fp * actual[k][:, 1], lw=1, label=f"trial {k}")
    ax[0].set_xlabel("x" + p_unit)
    ax[0].set_ylabel("y" + p_unit)
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_title(f"mu-RD path ({'-'.join(names)} axes; contour error over {len(names)} axes)")
    ax[1].semilogy(common, [fc * e for e in errors], "o-", ms=3)
    ax[1].set_xlabel("trial")
    ax[1].set_ylabel(c_label)
    t_axis = np.arange(ref.shape[0]) * axes_msgs[names[0]][0].sample_time
    ft, t_label = axis_label("time in trial", t_axis, "s")
    along = {k: contour.distances(actual[k]) for k in chosen}
    fd, d_label = axis_label("contour error", np.concatenate(list(along.values())), "m")
    for k in chosen:
        ax[2].plot(ft * t_axis, fd * along[k], lw=1, label=f"trial {k}")
    ax[2].set_xlabel(t_label)
    ax[2].set_ylabel(d_label)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[2].legend(fontsize=8)
    return save(fig, output)
