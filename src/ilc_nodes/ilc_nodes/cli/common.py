"""Helpers shared by the CLI commands: JSON/table output and the not-built notice."""

from __future__ import annotations

import json
import sys


class CommandError(Exception):
    """A user-facing error: printed as 'ilc: <message>' with exit code 2."""


def emit(obj: dict, as_json: bool, table=None) -> None:
    """Print ``obj`` as one JSON object (--json) or as the human table ``table(obj)``."""
    if as_json:
        json.dump(obj, sys.stdout, allow_nan=False, default=_jsonable)
        sys.stdout.write("\n")
    else:
        print(table(obj) if table else json.dumps(obj, indent=2, default=_jsonable))


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def not_built(what: str, issue: int):
    def run(args):
        raise CommandError(f"'{what}' is not built yet (tracked in issue #{issue})")

    return run
