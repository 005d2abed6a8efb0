"""The one cache folder of ilc-ros: $ILC_CACHE_DIR, else $XDG_CACHE_HOME/ilc-ros, else ~/.cache/ilc-ros.

Each kind of cached artefact has its own sub-folder (pulse designs: pulse/, compiled truth loops: truth/).
"""

from __future__ import annotations

import os
import pathlib


def cache_root() -> pathlib.Path:
    env = os.environ.get("ILC_CACHE_DIR")
    if env:
        return pathlib.Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "ilc-ros"


def cache_dir(kind: str) -> pathlib.Path:
    """The sub-folder of ``kind`` (e.g. "pulse", "truth"); created by whoever writes into it."""
    return cache_root() / kind
