"""On-disk cache of pulse designs, keyed by a hash of the full request.

Layout: one JSON file per design, ``<dir>/<sha256>.json``, where the hash covers every request
field plus CACHE_VERSION (bump it when the numerics change). Writers create a private temporary
file in the same directory and ``os.replace`` it into place, which is atomic on POSIX: readers
see either no file or a complete one, concurrent writers of the same key just replace equal
content, and a crash leaves at most a stray ``*.tmp``. Unreadable entries count as misses.
Directory: $ILC_CACHE_DIR, else ~/.cache/ilc-ros/pulse.
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import tempfile

CACHE_VERSION = 2  # 2: certified bounds of the returned samples, certificate, costs against the samples


def cache_dir() -> pathlib.Path:
    env = os.environ.get("ILC_CACHE_DIR")
    return pathlib.Path(env) if env else pathlib.Path.home() / ".cache" / "ilc-ros" / "pulse"


def request_key(request) -> str:
    """sha256 hex digest of the canonical JSON of all request fields."""
    payload = {"version": CACHE_VERSION, "request": request.canonical()}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def load(key: str) -> dict | None:
    """The stored response of ``key``, or None (missing or unreadable)."""
    path = cache_dir() / f"{key}.json"
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("key") == key else None


def store(key: str, response: dict) -> None:
    """Write ``response`` atomically under ``key``; an unwritable cache is silently skipped."""
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{key}.", suffix=".tmp", dir=folder)
    except OSError:
        return
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump({**response, "key": key}, fh, allow_nan=False)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, folder / f"{key}.json")
    except (OSError, ValueError):
        pathlib.Path(tmp).unlink(missing_ok=True)
