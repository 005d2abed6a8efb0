"""Trial references: reading them from files (the one reader every command and node uses)."""

from __future__ import annotations

import numpy as np

from ilc_core.law import as_trial_vector


def load_reference(path) -> np.ndarray:
    """Read a reference from a 1-D (or one-column) .npy file or a one-column (or last-column) .csv file."""
    path = str(path)
    if path.endswith(".npy"):
        data = np.load(path)
        if data.ndim == 2 and data.shape[1] == 1:
            data = data[:, 0]
        if data.ndim != 1:
            raise ValueError(f"reference in {path} must be 1-D or a single column, got shape {data.shape}")
    elif path.endswith(".csv"):
        data = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        data = data[:, -1]
    else:
        raise ValueError(f"reference file must be .csv or .npy: {path}")
    return as_trial_vector(f"reference from {path}", data)
