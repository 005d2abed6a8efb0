"""Progress on stderr for anything slower than ~2 s, only when stderr is a terminal (never with --json)."""

from __future__ import annotations

import contextlib
import sys
import threading
import time

DELAY = 2.0  # [s] quiet for stages shorter than this


def wanted(as_json: bool = False) -> bool:
    return sys.stderr.isatty() and not as_json


@contextlib.contextmanager
def stage(program: str, text: str, as_json: bool = False):
    """Announce ``program: text ...`` once the stage has taken DELAY, and its duration when it ends."""
    if not wanted(as_json):
        yield
        return
    start = time.monotonic()
    shown = threading.Event()

    def announce():
        shown.set()
        print(f"{program}: {text} ...", file=sys.stderr, flush=True)

    timer = threading.Timer(DELAY, announce)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        if shown.is_set():
            print(f"{program}: {text}: done in {time.monotonic() - start:.1f} s", file=sys.stderr, flush=True)


class Counter:
    """``program: what k/K ...`` rewritten in place on a terminal once DELAY has passed; ``done()`` ends the line."""

    def __init__(self, program: str, what: str, as_json: bool = False):
        self.program, self.what = program, what
        self.on = wanted(as_json)
        self.start = time.monotonic()
        self.shown = False

    def __call__(self, done: int, total: int, detail: str = "") -> None:
        if not self.on or time.monotonic() - self.start < DELAY:
            return
        self.shown = True
        print(f"\r{self.program}: {self.what} {done}/{total}" + (f", {detail}" if detail else "") + "\033[K",
              end="", file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.shown:
            print(f" ({time.monotonic() - self.start:.1f} s)", file=sys.stderr, flush=True)
            self.shown = False
