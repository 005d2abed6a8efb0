"""On-disk cache of pulse designs, keyed by a hash of the full request.

Layout: one JSON file per design, ``<dir>/<sha256>.json``, where the hash covers every request
field plus CACHE_VERSION (bump it when the numerics change). Writers create a private temporary
file in the same directory and ``os.replace`` it into place, which is atomic on POSIX: readers
see either no file or a complete one, concurrent writers of the same key just replace equal
content, and a crash leaves at most a stray ``*.tmp``. Unreadable entries count as misses.
Directory: $ILC_CACHE_DIR, else ~/.cache/ilc-ros/pulse. After each store the directory is pruned to
``max_bytes`` (default MAX_BYTES), oldest entries (by modification time) first; stray temporary files older
than STALE_TMP_SECONDS go too.
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import tempfile
import time

MAX_BYTES = 256e6          # [bytes] default size cap of the cache directory
STALE_TMP_SECONDS = 3600   # [s] a *.tmp this old is left over from a crashed writer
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


def store(key: str, response: dict, max_bytes: float | None = None) -> None:
    """Write ``response`` atomically under ``key``, then prune to ``max_bytes`` (default MAX_BYTES); an
    unwritable cache is silently skipped."""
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
        return
    prune(MAX_BYTES if max_bytes is None else max_bytes, keep=key)


def prune(max_bytes: float, keep: str | None = None) -> int:
    """Delete the oldest entries until the cache holds at most ``max_bytes`` (entry ``keep`` stays); the
    number of files deleted."""
    entries, total, removed = [], 0, 0
    now = time.time()
    for path in cache_dir().glob("*"):
        try:
            st = path.stat()
        except OSError:
            continue  # deleted by a concurrent pruner
        if path.suffix == ".tmp":
            if now - st.st_mtime > STALE_TMP_SECONDS:
                path.unlink(missing_ok=True)
                removed += 1
            continue
        if path.suffix == ".json":
            entries.append((st.st_mtime, path, st.st_size))
            total += st.st_size
    for _, path, size in sorted(entries):
        if total <= max_bytes:
            break
        if path.stem == keep:
            continue
        path.unlink(missing_ok=True)
        total -= size
        removed += 1
    return removed
