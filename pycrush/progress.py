"""One-line progress display with stage, strain, stress and ETA (stderr, rank 0 only)."""
from __future__ import annotations

import sys
import time


def _fmt_seconds(s: float) -> str:
    if s != s or s < 0 or s > 1e7:
        return "--:--"
    m, s = divmod(int(s + 0.5), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """Progress of one stage: ``update(fraction, **fields)`` redraws at most every 0.5 s.

    On a terminal the line is redrawn in place; otherwise (CI, log files) a line is printed
    every ``every_s`` seconds so logs stay readable.
    """

    def __init__(self, stage: str, enabled: bool = True, stream=None, every_s: float = 10.0,
                 label: str = ""):
        self.stage = stage
        self.label = f"{label}: " if label else ""
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s = 0.5 if self.tty else every_s
        self.t0 = time.monotonic()
        self._last = -1e9
        self._line = ""

    def update(self, fraction: float, force: bool = False, **fields) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < self.every_s:
            return
        self._last = now
        elapsed = now - self.t0
        eta = elapsed * (1 - fraction) / fraction if fraction > 1e-6 else float("nan")
        width = 20
        filled = int(round(width * min(max(fraction, 0.0), 1.0)))
        bar = "#" * filled + "-" * (width - filled)
        extra = " | ".join(f"{k} {v}" for k, v in fields.items())
        line = f"{self.label}[{self.stage:<11}] [{bar}] {100 * fraction:5.1f}% | {extra} | ETA {_fmt_seconds(eta)}"
        if self.tty:
            self.stream.write("\r" + line.ljust(len(self._line)))
        else:
            self.stream.write(line + "\n")
        self._line = line
        self.stream.flush()

    def done(self, message: str) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + " " * len(self._line) + "\r")
        self.stream.write(f"{self.label}[{self.stage:<11}] {message} ({_fmt_seconds(time.monotonic() - self.t0)})\n")
        self.stream.flush()
