"""A progress bar for long work on a file."""

from __future__ import annotations

import sys
import time


class Progress:
    """A progress bar on a terminal's stderr, shown only once the work takes more than a
    second, redrawn at most ten times a second."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.t0 = time.monotonic()
        self.last = 0.0
        self.shown = False
        self.enabled = sys.stderr.isatty()

    def __call__(self, frac: float) -> None:
        now = time.monotonic()
        if not self.enabled or now - self.t0 < 1.0 or now - self.last < 0.1:
            return
        self.shown, self.last = True, now
        self._draw(min(1.0, frac))

    def _draw(self, frac: float) -> None:
        bar = "#" * int(30 * frac)
        print(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%", end="", file=sys.stderr,
              flush=True)

    def close(self) -> None:
        if self.shown:
            self._draw(1.0)
            print(file=sys.stderr, flush=True)
