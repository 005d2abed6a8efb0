"""Trial references: the one reader of signal files every command and node uses, and a move generator.

Files: ``.npy`` (1-D, or one column) or ``.csv`` (the last column is the signal; a first row
without numbers, e.g. ``t,r``, is a header and skipped; lines starting with ``#`` and blank
lines are ignored). Generator: ``min_jerk`` (rest-to-rest minimum-jerk move, then a dwell).
"""

from __future__ import annotations

import csv
import math
import numbers

import numpy as np

from ilc_core.law import as_trial_vector


def load_reference(path) -> np.ndarray:
    """Read a reference r(0..N-1) [output units] from a .npy or .csv file (see the module docstring)."""
    return load_signal(path, "reference")


def load_signal(path, what: str = "signal") -> np.ndarray:
    """Read one finite 1-D signal from a .npy or .csv file; ValueError naming the file and the problem.

    Parameters
    ----------
    path : str or path-like
        The file (.npy: 1-D or one column; .csv: last column, optional header row).
    what : str
        What the signal is, for messages ("reference", "impulse response", ...).
    """
    path = str(path)
    if path.endswith(".npy"):
        data = _read_npy(path, what)
    elif path.endswith(".csv"):
        data = _read_csv(path)
    else:
        raise ValueError(f"{what} file must be .csv or .npy: {path}")
    return as_trial_vector(f"{what} from {path}", data)


def _read_npy(path: str, what: str) -> np.ndarray:
    try:
        data = np.load(path, allow_pickle=False)
    except ValueError as exc:  # object arrays, corrupt headers
        raise ValueError(f"{path}: not a numeric .npy array ({exc})") from None
    if data.ndim == 2 and data.shape[1] == 1:
        data = data[:, 0]
    if data.ndim != 1:
        raise ValueError(f"{what} in {path} must be 1-D or a single column, got shape {data.shape}")
    if not np.issubdtype(data.dtype, np.number) or np.issubdtype(data.dtype, np.complexfloating):
        raise ValueError(f"{path}: expected real numbers, got dtype {data.dtype}")
    return data.astype(np.float64)


def _read_csv(path: str) -> np.ndarray:
    """Last column of the numeric rows; row R / column C (1-based, R = line number) named on bad cells."""
    with open(path, newline="") as handle:
        lines = [(number, line) for number, line in enumerate(handle, start=1)
                 if line.strip() and not line.lstrip().startswith("#")]
    rows = [(number, cells) for (number, _), cells in zip(lines, csv.reader(line for _, line in lines))]
    if rows and not any(_is_number(cell) for cell in rows[0][1]):
        rows = rows[1:]  # header row, e.g. "t,r"
    if not rows:
        raise ValueError(f"{path}: no numeric rows")
    width = len(rows[0][1])
    values = np.empty(len(rows))
    for i, (number, cells) in enumerate(rows):
        if len(cells) != width:
            raise ValueError(f"{path}: row {number} has {len(cells)} columns, expected {width} like the first row")
        for column, cell in enumerate(cells, start=1):
            if not _is_number(cell):
                raise ValueError(f"{path}: row {number} column {column} is not a number: {cell.strip()!r}")
        values[i] = float(cells[-1])
    return values


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def min_jerk(stroke: float, samples: int, dwell: int = 0, lead: int = 0) -> np.ndarray:
    """Rest-to-rest minimum-jerk move: ``lead`` samples at 0, the move over ``samples``, ``dwell`` at the stroke.

    r(k) = stroke (10 s^3 - 15 s^4 + 6 s^5), s = k / (samples - 1), k = 0..samples-1 (Flash & Hogan
    1985, zero velocity and acceleration at both ends), so r = 0 at the first and r = stroke at the
    last move sample.

    Parameters
    ----------
    stroke : float
        Move length [output units] (any sign, finite).
    samples : int
        Samples of the move, >= 2.
    dwell : int
        Samples held at the stroke after the move, >= 0.
    lead : int
        Samples at rest before the move, >= 0 (room for the plant's relative degree).

    Returns
    -------
    ndarray, shape (lead + samples + dwell,)

    Raises
    ------
    ValueError
        Message ``<parameter>: expected ...`` for a bad parameter.
    """
    if isinstance(stroke, bool) or not isinstance(stroke, numbers.Real) or not math.isfinite(stroke):
        raise ValueError(f"stroke: expected a finite number [output units], got {stroke!r}")
    for key, value, least in (("samples", samples, 2), ("dwell", dwell, 0), ("lead", lead, 0)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
            raise ValueError(f"{key}: expected an integer >= {least} [samples], got {value!r}")
    s = np.arange(samples) / (samples - 1)
    move = float(stroke) * s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    return np.concatenate([np.zeros(lead), move, np.full(dwell, float(stroke))])

