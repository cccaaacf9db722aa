"""One-line progress display with stage, strain, stress and ETA (stderr, rank 0 only)."""
from __future__ import annotations

import sys
import time
from collections import deque


def _fmt_seconds(s: float) -> str:
    if s != s or s < 0 or s > 1e7:
        return "--:--"
    m, s = divmod(int(s + 0.5), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """Progress of one stage: ``update(fraction, **fields)`` redraws at most every 0.5 s.

    On a terminal the line is redrawn in place; otherwise (CI, log files) a line is printed
    every ``every_s`` seconds so logs stay readable. The bar never moves backwards. The ETA
    comes from the *recent* rate (the last quarter of the elapsed time, at least 20 s): a
    breaking run slows down as its particles multiply, so the average rate since the start
    would promise far too early an end.
    """

    def __init__(self, stage: str, enabled: bool = True, stream=None, every_s: float = 10.0,
                 label: str = "", clock=time.monotonic, sink=None, sink_every_s: float = 30.0):
        """``sink``: ``sink(dict)`` every ``sink_every_s`` seconds, shown or not (stage,
        fraction, fields, eta_s, elapsed_s): a run started with -q under a study still tells
        how far it is (pycrush.run.driver writes it to progress.json)."""
        self.sink, self.sink_every_s = sink, sink_every_s
        self._last_sink = -1e9
        self._fields: dict = {}       # the last fields given (what a heartbeat repeats)
        self._last_update = clock()   # when update() was last called
        self.stage = stage
        self.label = f"{label}: " if label else ""
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s = 0.5 if self.tty else every_s
        self.clock = clock
        self.t0 = clock()
        self._last = -1e9
        self._line = ""
        self.fraction = 0.0
        self._samples: deque[tuple[float, float]] = deque([(self.t0, 0.0)])

    def start_fraction(self, fraction: float) -> None:
        """A resumed stage starts part-way: its ETA counts from there."""
        self.fraction = max(0.0, min(fraction, 1.0))
        self._samples = deque([(self.clock(), self.fraction)])

    def eta(self, now: float) -> float:
        elapsed = now - self.t0
        window = max(20.0, 0.25 * elapsed)
        while len(self._samples) > 2 and self._samples[1][0] < now - window:
            self._samples.popleft()
        t_old, f_old = self._samples[0]
        rate = (self.fraction - f_old) / (now - t_old) if now > t_old else 0.0
        return (1.0 - self.fraction) / rate if rate > 0 else float("nan")

    def update(self, fraction: float, force: bool = False, **fields) -> None:
        if not (self.enabled or self.sink):
            return
        self.fraction = max(self.fraction, min(max(fraction, 0.0), 1.0))
        now = self.clock()
        self._samples.append((now, self.fraction))
        if len(self._samples) > 2000:       # thin out: the rate needs few samples
            self._samples = deque(list(self._samples)[::2])
        self._fields, self._last_update = dict(fields), now
        if self.sink is not None and now - self._last_sink >= self.sink_every_s:
            self._to_sink(now, fields)
        if not self.enabled:
            return
        if not force and now - self._last < self.every_s:
            return
        self._last = now
        width = 20
        filled = int(round(width * self.fraction))
        bar = "#" * filled + "-" * (width - filled)
        extra = " | ".join(f"{k} {v}" for k, v in fields.items())
        line = (f"{self.label}[{self.stage:<11}] [{bar}] {100 * self.fraction:5.1f}% | {extra} | "
                f"ETA {_fmt_seconds(self.eta(now))}")
        if self.tty:
            self.stream.write("\r" + line.ljust(len(self._line)))
        else:
            self.stream.write(line + "\n")
        self._line = line
        self.stream.flush()

    def _to_sink(self, now: float, fields: dict, note: str = "") -> None:
        self._last_sink = now
        eta = self.eta(now)
        line = dict(stage=self.stage, fraction=self.fraction, fields=dict(fields),
                    eta_s=eta if eta == eta else None, elapsed_s=now - self.t0)
        self.sink(dict(line, note=note) if note else line)

    def heartbeat(self, note: str, force: bool = False) -> None:
        """The sink with the last fields and ``note`` once no update has come for
        ``sink_every_s`` and the sink was last given anything that long ago (or ``force``):
        between two updates a stage can spend many minutes (a paper-scale breakage cascade
        holds the plates for 10 and more), and a progress.json that stops being rewritten
        reads like a run that hangs. While updates come, they feed the sink themselves."""
        if self.sink is None:
            return
        now = self.clock()
        quiet = min(now - self._last_sink, now - self._last_update)
        if force or quiet >= self.sink_every_s:
            self._to_sink(now, self._fields, note)

    def report(self, fraction: float, **fields) -> None:
        """The sink now, whatever its interval (the end of a stage), without a display line."""
        if self.sink is not None:
            self.fraction = max(self.fraction, min(max(fraction, 0.0), 1.0))
            self._to_sink(self.clock(), fields)

    def done(self, message: str) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + " " * len(self._line) + "\r")
        self.stream.write(f"{self.label}[{self.stage:<11}] {message} ({_fmt_seconds(self.clock() - self.t0)})\n")
        self.stream.flush()
