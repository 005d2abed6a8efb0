"""The files `ilc pulse design|request|sweep` read: uncertainty vertices and a y_ref reference."""

from __future__ import annotations

import numpy as np

from ilc_nodes.cli.common import CommandError


def read_vertices(path) -> np.ndarray:
    """Rows [Delta1, Delta2] from a .csv or .npy file; CommandError naming the problem."""
    try:
        data = np.load(path) if str(path).endswith(".npy") else np.loadtxt(path, delimiter=",", ndmin=2,
                                                                          comments="#")
    except (OSError, ValueError) as exc:
        raise CommandError(f"cannot read --vertices {path}: {exc}") from None
    data = np.atleast_2d(np.asarray(data, dtype=float))
    if data.ndim != 2 or data.shape[1] != 2 or data.shape[0] < 1:
        raise CommandError(f"--vertices {path}: expected rows of 2 values [Delta1, Delta2], got shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise CommandError(f"--vertices {path}: non-finite values")
    return data


def read_reference(path):
    """A y_ref file (load_reference); CommandError naming the problem."""
    from ilc_core.reference import load_reference

    try:
        return load_reference(path)
    except (OSError, ValueError) as exc:
        raise CommandError(f"cannot read --reference {path}: {exc}") from None
