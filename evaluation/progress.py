"""A plain-text progress bar with ETA on stderr (no dependencies)."""
from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """Counts work units (generated frames) over a whole run and prints a bar with an ETA.

    ``update(done)`` sets the absolute count; ``label`` says what is running. On a terminal the
    bar redraws in place (at most 5 times a second); otherwise one line every ``every_s`` seconds.
    ``quiet`` prints nothing.
    """

    def __init__(self, total: int, prefix: str = "evaluate", unit: str = "frames", stream=None, every_s: float = 10.0,
                 quiet: bool = False, width: int = 24):
        self.total = max(int(total), 1)
        self.prefix, self.unit, self.width, self.quiet = prefix, unit, width, quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s = 0.2 if self.tty else every_s
        self.t0 = time.monotonic()
        self.done, self.label, self._last = 0, "", -1e9

    def line(self) -> str:
        frac = min(self.done / self.total, 1.0)
        el = time.monotonic() - self.t0
        eta = el / frac * (1 - frac) if frac > 0 else float("nan")
        fill = int(round(frac * self.width))
        eta_s = _clock(eta) if eta == eta else "?"
        return (f"{self.prefix}: [{'#' * fill}{'.' * (self.width - fill)}] {100 * frac:3.0f}% "
                f"{self.done}/{self.total} {self.unit}, {_clock(el)} elapsed, ETA {eta_s}  {self.label}")

    def update(self, done: int, label: str | None = None, force: bool = False) -> None:
        self.done = int(done)
        if label is not None:
            self.label = label
        now = time.monotonic()
        if self.quiet or (not force and now - self._last < self.every_s):
            return
        self._last = now
        end = "\r" if self.tty else "\n"
        self.stream.write(self.line().ljust(100 if self.tty else 0) + end)
        self.stream.flush()

    def finish(self) -> None:
        self.update(self.total, force=True)
        if self.tty and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()
