"""The run folder's record of LAMMPS input (``lammps_input.lmp``), kept small.

Every command pycrush sends is written, in order, so a user sees what LAMMPS ran. A breaking
run sends tens of thousands of identical chunk runs (``run 100 pre no post no``) and, during
held expansions, the same few ramp and halt commands around each of them: a paper-scale run's
record reached 1.9 MB in 52 minutes. So identical run lines in a row are written once with
their count, and commands marked as bookkeeping (the per-run ramp definitions) are described
by one comment where they begin (see pycrush/engine/lammps_solve.py).
"""
from __future__ import annotations

from pathlib import Path


class InputRecord:
    def __init__(self, path: Path | None, append: bool = False):
        self._fh = open(path, "a" if append else "w") if path is not None else None
        self._run_line, self._run_count = "", 0

    def write(self, line: str) -> None:
        if self._fh is None:
            return
        self._flush_runs()
        self._fh.write(line + "\n")
        self._fh.flush()

    def run(self, line: str) -> None:
        """A run command: counted while the same line repeats."""
        if self._fh is None:
            return
        if line != self._run_line:
            self._flush_runs()
            self._run_line = line
        self._run_count += 1

    def _flush_runs(self) -> None:
        if self._run_count:
            times = f"  # pycrush: {self._run_count} times in a row" if self._run_count > 1 else ""
            self._fh.write(self._run_line + times + "\n")
            self._fh.flush()
        self._run_line, self._run_count = "", 0

    def close(self) -> None:
        if self._fh is not None:
            self._flush_runs()
            self._fh.close()
            self._fh = None
