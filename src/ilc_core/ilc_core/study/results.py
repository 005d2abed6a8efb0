"""The tidy result table of a study: one CSV row per task, appended as tasks finish (so an interrupted study
keeps what it finished and resumes from it), read back with types.

Floats are written with ``repr`` (17 significant digits), so a row read back equals the row written.
Columns: see ``FIELDS``; ``wall_s`` and ``update_s`` are the only ones that depend on where the task ran.
"""

from __future__ import annotations

import csv
import math
import pathlib

# column -> type; "" stands for None (first_converged_trial of a run that did not converge)
FIELDS = {
    "task_id": str, "task_hash": str, "plant": str, "law": str, "seed": int, "bin": int, "model": int,
    "model_error": float,        # ||e_theta||_2 of the truth model [-] (eq. 4.58)
    "truth_seed": int, "trials": int,
    "converged": bool, "first_converged_trial": int,
    "rate": float,               # mean of NRMSE_l / NRMSE_(l-1), l = 1..l* (eq. 4.60) [-]
    "rate_sd": float, "rate_count": int,
    "final_nrmse": float,        # RMS(e) / max|r| of the last trial run (eq. 4.59) [-]
    "error": str,                # why the run stopped early ("" when it ran every trial)
    "update_s": float,           # law updates of the task [s]
    "wall_s": float,             # the whole task on its worker [s]
}


class ResultsError(ValueError):
    """A result file that is not a study's table: ``<file>: <what is wrong>``."""


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _value(kind, text: str):
    if text == "" and kind is not str:
        return None
    if kind is bool:
        if text not in ("True", "False"):
            raise ValueError(f"expected True or False, got {text!r}")
        return text == "True"
    return kind(text)


def open_table(path) -> tuple:
    """Open ``path`` for appending rows (writing the header when it is new or empty): (file, csv writer)."""
    path = pathlib.Path(path)
    fresh = not path.exists() or path.stat().st_size == 0
    handle = path.open("a", newline="")
    writer = csv.DictWriter(handle, fieldnames=list(FIELDS))
    if fresh:
        writer.writeheader()
        handle.flush()
    return handle, writer


def append_row(handle, writer, row: dict) -> None:
    """Write one task's row and flush it to the file (a killed study loses no finished task)."""
    writer.writerow({k: _text(row.get(k)) for k in FIELDS})
    handle.flush()


def read_rows(path) -> list[dict]:
    """Every complete row of a result table, typed; a torn last line (a study killed mid-write) is skipped."""
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ResultsError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]
    reader = csv.DictReader(lines)
    if not lines:
        return []
    if reader.fieldnames != list(FIELDS):
        raise ResultsError(f"{path}: not a study result table (expected the columns {', '.join(FIELDS)})")
    rows = []
    for number, raw in enumerate(reader, start=2):
        try:
            rows.append({k: _value(kind, raw[k]) for k, kind in FIELDS.items()})
        except (TypeError, ValueError) as exc:
            raise ResultsError(f"{path}: line {number}: {exc}") from None
    return rows


def finite_or_none(x):
    """JSON-safe number: NaN and infinities become None."""
    return x if isinstance(x, (int, bool)) or (isinstance(x, float) and math.isfinite(x)) else None
