"""Atomic persistence of a law's state (a flat dict of arrays and scalars) as .npz.

``load_state`` refuses anything that is not a readable .npz of plain arrays with a
``StateFileError`` naming the file and the reason in one line (empty, truncated, random bytes,
a zip of something else, a directory or a device behind a symlink, an oversized archive); what
the fields must hold is checked by their user (the learner).
"""

from __future__ import annotations

import os
import pathlib
import stat
import tempfile
import zipfile
import zlib

import numpy as np

MAX_STATE_BYTES = 1 << 30   # largest state archive read back (uncompressed sum of its members) [bytes]
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first local header, or an empty zip


class StateFileError(ValueError):
    """A state file that cannot be read or used; the message names the file and the reason."""


def save_state(path, state: dict) -> None:
    """Write ``state`` to ``path`` atomically (temp file in the same folder, fsync, rename)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **{k: np.asarray(v) for k, v in state.items()})
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def load_state(path) -> dict:
    """Read a state written by save_state; 0-d arrays come back as Python scalars.

    Raises
    ------
    StateFileError
        If ``path`` is not a regular, readable .npz archive of plain (non-object) arrays of at most
        ``MAX_STATE_BYTES`` bytes.
    """
    path = pathlib.Path(path)
    _check_archive(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: (data[k].item() if data[k].ndim == 0 else data[k].copy()) for k in data.files}
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise StateFileError(f"state file {path}: not a readable state archive ({_one_line(exc)})") from None


def _check_archive(path: pathlib.Path) -> None:
    """StateFileError unless ``path`` looks like an .npz: a regular file, a zip header, sane member sizes."""
    try:
        info = path.stat()  # follows a symlink: a link to /dev/zero is judged by /dev/zero
        if not stat.S_ISREG(info.st_mode):
            raise StateFileError(f"state file {path}: not a regular file ({_file_kind(info.st_mode)})")
        if info.st_size == 0:
            raise StateFileError(f"state file {path}: empty file")
        with open(path, "rb") as fh:
            head = fh.read(4)
        if head not in _ZIP_MAGIC:
            raise StateFileError(f"state file {path}: not an .npz archive (starts with {head!r})")
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
    except (OSError, zipfile.BadZipFile) as exc:
        raise StateFileError(f"state file {path}: cannot be read ({_one_line(exc)})") from None
    total = sum(m.file_size for m in members)
    if total > MAX_STATE_BYTES:
        raise StateFileError(f"state file {path}: its members hold {total} bytes (at most {MAX_STATE_BYTES})")
    odd = [m.filename for m in members if not m.filename.endswith(".npy")]
    if odd:
        raise StateFileError(f"state file {path}: not a state archive (member {odd[0][:64]!r} is not an .npy array)")


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISFIFO, "a named pipe"), (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "not a file")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
