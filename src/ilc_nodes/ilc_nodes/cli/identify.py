"""`ilc identify SOURCE -o model.yaml [--order n] [--length m]`: a plant model from recorded trials.

SOURCE is a trial log (a bag directory or .mcap written by trial_logger, or a log directory holding
one bag) or a CSV file with a header naming the columns ``u`` and ``y`` (or ``input``, ``output`` as
`ilc log export` writes them), optionally ``trial`` (several trials), ``reference`` / ``r`` and ``t``
[s] (the sample time when --sample-time is not given). Every trial is taken to start at rest.

The Markov parameters are estimated on every trial but the validation one (ilc_core.identification:
TC-kernel regularised least squares by default) and, with --order, realised by ERA. The model
written is the one fitted without the validation trial, so the VAF reported is that model's.
Output: a plant description file (ilc_core.description.dump_description, so it loads back) with
``type: state_space`` (--order) or ``type: impulse_response``, ``file: <stem>_h.npy`` and the ERA
``order`` whose realisation scores best on the validation trial (state-space laws need one; the
noisy h is never reproduced to the loader's automatic 1e-6), and ``reference: {file: <stem>_ref.csv}``
(the recorded reference, the CSV's reference column or --reference).
"""

from __future__ import annotations

import csv
import pathlib
from dataclasses import dataclass

import numpy as np

from ilc_nodes.cli.common import CommandError, emit
from ilc_nodes.cli.progress import stage

DEFAULT_MAX_LENGTH = 200
CSV_COLUMNS = {"u": ("u", "input"), "y": ("y", "output"), "trial": ("trial",), "reference": ("reference", "r"),
               "t": ("t",)}


def register(sub) -> None:
    text = "estimate a plant model (impulse response, optionally state space) from recorded trials"
    p = sub.add_parser("identify", help=text, description=text + ". SOURCE: a trial_logger bag (directory or "
                       ".mcap) or a CSV with a header naming u and y (or input, output), optionally trial, "
                       "reference and t [s]. Every trial is taken to start at rest; the model is fitted on all "
                       "trials but the validation one and scored on it (VAF %).")
    p.add_argument("source", help="bag directory / .mcap of trial_logger, or a CSV with columns u,y[,trial]")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.yaml", help="plant description file to write")
    p.add_argument("--order", type=int, default=None, help="ERA state-space order (default: impulse response only)")
    p.add_argument("--length", type=int, default=None,
                   help=f"number of Markov parameters m (default min(N/4, {DEFAULT_MAX_LENGTH}))")
    p.add_argument("--validation", type=int, default=None, metavar="K",
                   help="trial index held out for validation (default: the last)")
    p.add_argument("--plant", default=None, help="plant name or Trial topic in a bag with several")
    p.add_argument("--sample-time", type=float, default=None, metavar="T",
                   help="sample time [s] of a CSV source (default: from its t column)")
    p.add_argument("--reference", default=None, metavar="FILE",
                   help="reference for the description file (.csv/.npy), instead of the recorded one; "
                        "needed for a CSV without a reference column")
    p.add_argument("--regularisation", default="auto", metavar="auto|WEIGHT",
                   help="'auto' (TC kernel, marginal likelihood; default) or a ridge weight >= 0 (0 = least squares)")
    p.add_argument("--input-unit", default=None, help="input unit for the file's units block, e.g. V")
    p.add_argument("--output-unit", default=None, help="output unit for the file's units block, e.g. m")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


@dataclass
class Recording:
    """Trials read from a source: (index, u, y) each, sample time [s], the reference if recorded."""

    name: str
    sample_time: float
    trials: list[tuple[int, np.ndarray, np.ndarray]]
    reference: np.ndarray | None


# --- sources --------------------------------------------------------------------------------------
def read_bag_trials(path: pathlib.Path, plant: str | None) -> Recording:
    """Trials of one plant in a trial_logger bag (read up to its last complete chunk)."""
    from ilc_nodes import logview

    try:
        data = logview.load(path)
    except (OSError, ValueError) as exc:
        raise CommandError(str(exc)) from exc
    result = data["result"]
    if not result.topics and result.error:
        raise CommandError(f"{path} is not an MCAP file ({result.error})")
    topics = {t: msgs for t, msgs in data["trials"].items() if msgs}
    if not topics:
        raise CommandError(f"{path} has no {logview.TRIAL} messages (topics: {', '.join(result.topics) or 'none'})")
    choices = ", ".join(f"{msgs[0].plant} on {t}" for t, msgs in topics.items())
    if plant is not None:
        topics = {t: m for t, m in topics.items() if plant in (m[0].plant, t, t.strip("/"))}
        if not topics:
            raise CommandError(f"no trials of plant {plant!r} in {path} (it has {choices})")
    if len(topics) > 1:
        raise CommandError(f"{path} has trials of several plants ({choices}): choose one with --plant")
    msgs = next(iter(topics.values()))
    times = {float(m.sample_time) for m in msgs}
    if len(times) > 1 or not min(times) > 0:
        raise CommandError(f"the trials in {path} carry sample times {sorted(times)} s: expected one value > 0")
    trials = []
    for m in msgs:
        r, u, y = logview.signals(m)
        trials.append((int(m.trial), u.copy(), y.copy()))
    return Recording(msgs[0].plant or "identified", times.pop(), trials, logview.signals(msgs[-1])[0].copy())


def _csv_columns(path: pathlib.Path, header: list[str]) -> dict[str, int]:
    names = [h.strip().lower() for h in header]
    cols = {}
    for key, aliases in CSV_COLUMNS.items():
        found = [i for i, n in enumerate(names) if n in aliases]
        if len(found) > 1:
            raise CommandError(f"{path}: the header names column {key} twice ({', '.join(aliases)})")
        if found:
            cols[key] = found[0]
    if "u" not in cols or "y" not in cols:
        raise CommandError(f"{path}: the header must name the columns u and y (or input, output); "
                           f"found {', '.join(header) or 'nothing'}")
    return cols


def _csv_table(path: pathlib.Path) -> tuple[dict[str, int], list[tuple[int, list[str]]]]:
    """Column map and the data rows with their row numbers in the file."""
    try:
        with open(path, newline="") as fh:
            rows = [(i, row) for i, row in enumerate(csv.reader(fh), start=1)
                    if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise CommandError(f"cannot read {path}: {exc}") from exc
    if len(rows) < 2:
        raise CommandError(f"{path}: expected a header row (u,y[,trial]) and data rows")
    cols = _csv_columns(path, rows[0][1])
    width = max(cols.values()) + 1
    table = []
    for i, row in rows[1:]:
        if len(row) < width:
            raise CommandError(f"{path}: row {i} has {len(row)} columns, expected {width}")
        table.append((i, row))
    return cols, table


def read_csv_trials(path: pathlib.Path, sample_time: float | None) -> Recording:
    """Trials of a CSV file (columns u, y, optional trial, reference, t)."""
    cols, table = _csv_table(path)
    values = {}
    for key, c in cols.items():
        column = np.empty(len(table))
        for k, (i, row) in enumerate(table):
            try:
                column[k] = float(row[c])
            except ValueError:
                raise CommandError(f"{path}: row {i} column {key} is not a number: {row[c]!r}") from None
        values[key] = column
    index = values.get("trial", np.zeros(len(table)))
    if np.any(index != np.round(index)):
        raise CommandError(f"{path}: the trial column must hold integers")
    trials, reference = [], None
    for k in sorted(set(index.astype(int).tolist())):
        rows = index == k
        trials.append((k, values["u"][rows], values["y"][rows]))
        if "reference" in values:
            reference = values["reference"][rows]
    return Recording(path.stem, _csv_sample_time(path, sample_time, values.get("t"), index), trials, reference)


def _csv_sample_time(path, sample_time, t, index) -> float:
    if sample_time is not None:
        if not (np.isfinite(sample_time) and sample_time > 0):
            raise CommandError(f"--sample-time must be > 0 s, got {sample_time}")
        return float(sample_time)
    if t is None:
        raise CommandError(f"{path} has no t column: give the sample time with --sample-time")
    first = t[index == index[0]]
    steps = np.diff(first)
    if steps.size == 0 or not steps[0] > 0 or np.max(np.abs(steps - steps[0])) > 1e-6 * steps[0]:
        raise CommandError(f"{path}: the t column is not uniformly increasing; give --sample-time")
    return float(np.mean(steps))


def read_source(source: str, plant: str | None, sample_time: float | None) -> Recording:
    path = pathlib.Path(source)
    if not path.exists():
        raise CommandError(f"{path} does not exist")
    if path.suffix.lower() == ".csv":
        if plant is not None:
            raise CommandError("--plant selects a plant in a bag; a CSV file holds one")
        return read_csv_trials(path, sample_time)
    if sample_time is not None:
        raise CommandError("--sample-time is for CSV sources: the trials of a bag carry their sample time")
    return read_bag_trials(path, plant)


# --- identification -------------------------------------------------------------------------------
def split_trials(rec: Recording, validation: int | None):
    """(fitting trials [(index, u, y)], held-out (u, y), held-out index); CommandError for < 2 trials."""
    indices = [k for k, _, _ in rec.trials]
    if len(indices) < 2:
        raise CommandError(f"the source holds {len(indices)} trial(s): identification needs at least 2 "
                           "(one to fit, one to validate)")
    held = indices[-1] if validation is None else validation
    if held not in indices:
        raise CommandError(f"--validation {held}: no such trial (the source has {_ranges(indices)})")
    for k, u, y in rec.trials:
        if u.size != y.size:
            raise CommandError(f"trial {k}: the input has {u.size} samples and the output {y.size}")
        for name, x in (("input", u), ("output", y)):
            bad = np.flatnonzero(~np.isfinite(x))
            if bad.size:
                raise CommandError(f"trial {k}: the {name} has {bad.size} non-finite sample(s), first at k={bad[0]}")
    fit = [(k, u, y) for k, u, y in rec.trials if k != held]
    return fit, next((u, y) for k, u, y in rec.trials if k == held), held


def _ranges(indices: list[int]) -> str:
    return f"trials {indices[0]}..{indices[-1]}" if indices == list(range(indices[0], indices[-1] + 1)) \
        else "trials " + ", ".join(map(str, indices))


def _regularisation(text: str):
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise CommandError(f"--regularisation must be 'auto' or a number >= 0, got {text!r}") from None


def identify(split, sample_time: float, length: int | None, order: int | None, regularisation="auto") -> dict:
    """Fit on the fitting trials of ``split`` (``split_trials``), score on the held-out one.

    Returns {'estimate', 'model' (state space with --order, else None), 'order' (given, or chosen by
    held-out VAF for the impulse response's realisation), 'vaf' [%], 'fit' (indices), 'validation'}.
    """
    from ilc_core.identification import choose_order, estimate_markov, realise, vaf

    fit, (u_val, y_val), held = split
    shortest = min(u.size for _, u, _ in fit)
    m = min(shortest // 4, DEFAULT_MAX_LENGTH) if length is None else length
    if m < 1:
        raise CommandError(f"--length must be >= 1 (the fitting trials have {shortest} samples)")
    if m > shortest:
        raise CommandError(f"--length {m} exceeds the {shortest} samples of the shortest fitting trial")
    samples = sum(u.size for _, u, _ in fit)
    with stage("ilc identify", f"estimating {m} Markov parameters from {len(fit)} trials ({samples} samples)"):
        try:
            est = estimate_markov([(u, y) for _, u, y in fit], m, regularisation)
        except ValueError as exc:
            raise CommandError(str(exc)) from exc
    model = None
    try:
        if order is not None:
            try:
                model = realise(est.h, order, sample_time)
            except ValueError as exc:
                raise CommandError(f"--order {order}: {exc}") from exc
            score = vaf(y_val, model.predict(u_val))
        else:
            score = vaf(y_val, est.predict(u_val))
            order = choose_order(est.h, u_val, y_val, sample_time)[0]
    except ValueError as exc:
        raise CommandError(f"validation trial {held}: {exc}") from exc
    return {"estimate": est, "model": model, "order": order, "vaf": score, "fit": [k for k, _, _ in fit],
            "validation": held}


# --- output ---------------------------------------------------------------------------------------
def reference_for(rec: Recording, reference: str | None) -> np.ndarray:
    """The reference of the description file: --reference FILE, else the recorded one."""
    from ilc_core.reference import load_reference

    if reference is not None:
        try:
            return load_reference(reference)
        except (OSError, ValueError) as exc:
            raise CommandError(f"--reference: {exc}") from exc
    if rec.reference is None:
        raise CommandError("the source has no reference (a CSV without a reference column) and a description "
                           "file needs one: give --reference FILE (.csv or .npy)")
    return rec.reference


def write_description(output: pathlib.Path, rec: Recording, result: dict, reference: np.ndarray,
                      units: dict | None):
    """Write the plant description file with its .npy / reference files; ({role: path}, loaded description)."""
    from ilc_core.description import DescriptionError, dump_description

    stem, model = output.stem, result["model"]
    files = {"model": output, "reference": output.parent / f"{stem}_ref.csv"}
    arrays = {files["reference"].name: reference}
    if model is None:
        files["impulse_response"] = output.parent / f"{stem}_h.npy"
        arrays[files["impulse_response"].name] = result["estimate"].h
        block = {"type": "impulse_response", "file": files["impulse_response"].name, "order": result["order"]}
    else:
        block = {"type": "state_space", "domain": "discrete", "A": model.A, "B": model.B, "C": model.C, "D": model.D}
    output.parent.mkdir(parents=True, exist_ok=True)
    try:
        loaded = dump_description(output, rec.name, rec.sample_time, block, {"file": files["reference"].name},
                                  units=units, arrays=arrays)
    except (DescriptionError, OSError) as exc:
        raise CommandError(f"cannot write the description: {exc}") from exc
    return files, loaded


def _table(obj: dict) -> str:
    reg = obj["regularisation"]
    lines = [f"identified {obj['name']}: trials {', '.join(map(str, obj['trials_used']))} fitted, "
             f"trial {obj['validation_trial']} held out",
             f"  {obj['length']} Markov parameters, regularisation {reg['method']}"
             + (f" (decay {reg['decay']:.4g})" if reg["method"] == "tc" else f" (weight {reg['weight']:.3g})")
             + f", noise std {np.sqrt(reg['noise_variance']):.3g}, dead time {reg['dead_time']} sample(s)"]
    kind = "state space" if obj["model_type"] == "state_space" else "ERA realisation (for state-space laws)"
    lines.append(f"  {kind} of order {obj['order']}, largest |pole| {obj['max_pole_abs']:.4f}"
                 + ("  WARNING: unstable realisation" if obj["max_pole_abs"] >= 1 else ""))
    lines.append(f"  VAF on trial {obj['validation_trial']}: {obj['vaf_percent']:.2f} %")
    lines.append("wrote " + ", ".join(obj["files"].values()))
    return "\n".join(lines)


def run(args) -> None:
    units = {k: v for k, v in (("input", args.input_unit), ("output", args.output_unit)) if v is not None}
    regularisation = _regularisation(args.regularisation)
    with stage("ilc identify", f"reading {args.source}"):
        rec = read_source(args.source, args.plant, args.sample_time)
    split = split_trials(rec, args.validation)
    reference = reference_for(rec, args.reference)
    result = identify(split, rec.sample_time, args.length, args.order, regularisation)
    files, description = write_description(pathlib.Path(args.output), rec, result, reference, units or None)
    system = description.model  # as a learner will load it
    emit({"output": str(args.output), "name": rec.name,
          "model_type": "impulse_response" if result["model"] is None else "state_space",
          "length": result["estimate"].length, "order": result["order"], "vaf_percent": result["vaf"],
          "trials_used": result["fit"], "validation_trial": result["validation"],
          "regularisation": result["estimate"].summary(), "sample_time": rec.sample_time,
          "relative_degree": system.relative_degree, "max_pole_abs": float(np.max(np.abs(system.poles()))),
          "files": {k: str(v) for k, v in files.items()}}, args.json, _table)
