"""The loading loop of the driver: a loading stage advances a coordinate (a plate
displacement) at a known rate towards snapshot targets, in chunks; the time step is the
stable one, lowered so that the coordinate lands exactly on every target; between chunks
the hooks run (breakage, guards, output, in that order); at every target a snapshot and a
checkpoint, and between targets the checkpoints of ``Loading.checkpoint_every``.

:class:`LoadingStages` is a part of :class:`pycrush.run.driver.Driver` (its attributes are
the driver's: engine, hooks, output, counters, the clock); it lives here so that each file
holds one job.
"""
from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass
from typing import Callable

from ..io.atomic import write_text
from ..progress import Progress
from .checkpoint import PROGRESS, STOP, StoppedAtCheckpoint, to_json
from .hooks import EnergyBook, Snapshot, StageContext


@dataclass
class Loading:
    """A loading stage, as the protocol describes it to the driver.

    coordinate : ``() -> float``, the loading coordinate now (e.g. the plates' displacement) [m]
    rate : d coordinate / dt while loading [m/s]
    targets : coordinate of every snapshot; ``targets[0]`` is the start (snapshot 0)
    tolerance : a target is reached when less than this remains [m]
    chunk_steps : chunk length when no hook asks for less; also the progress cadence
    progress : ``() -> dict`` of fields for the progress line (None: no progress line)
    checkpoint_every : coordinate between checkpoints inside a snapshot interval (0: only at
        snapshots). Marks are counted from the interval's start, so where they fall depends on
        the trajectory alone, never on the clock: an uninterrupted run and one resumed from
        any of its checkpoints take the same path.
    """
    name: str
    coordinate: Callable[[], float]
    rate: float
    targets: list[float]
    tolerance: float
    chunk_steps: int
    progress: Callable[[], dict] | None = None
    checkpoint_every: float = 0.0

    def next_mark(self, k: int) -> float:
        """The coordinate of the next checkpoint inside the interval to ``targets[k]``
        (``inf`` if none is left before the target)."""
        if self.checkpoint_every <= 0.0:
            return math.inf
        lo, every = self.targets[k - 1], self.checkpoint_every
        mark = lo + (math.floor((self.coordinate() - lo) / every + 1e-9) + 1) * every
        return mark if mark < self.targets[k] - self.tolerance else math.inf


class LoadingStages:
    """Loading stages of the driver (begin, resume, advance to the targets, snapshots)."""

    def begin_loading(self, loading: Loading, snapshot: bool = True) -> StageContext:
        """Start a loading stage fresh: a new energy book, every hook's ``begin``, and (unless
        ``snapshot`` is False) the first snapshot and its checkpoint."""
        self.energy.set_state(EnergyBook().get_state())
        ctx = self.context()
        self._loading_t0 = self._loading_t0 or wallclock.monotonic()
        for h in self.hooks:
            h.begin(ctx)
        if snapshot:
            self.checkpoint(loading.name, self.snapshot())
        return ctx

    def set_container(self, container) -> None:
        """The protocol made a new scene (its walls re-created): hooks see it from now on."""
        self.container = container
        self.ctx = None

    def resume_loading(self) -> StageContext:
        self._loading_t0 = self._loading_t0 or wallclock.monotonic()
        return self.context()

    def advance(self, loading: Loading, start: int) -> int:
        """Advance ``loading`` to its targets from ``targets[start]`` on, with a snapshot and a
        checkpoint at each; returns the index of the last snapshot. A hook's ``finished``
        ends the stage early (with a snapshot there)."""
        ctx = self.context()
        engine = self.engine
        prog = Progress(loading.name, self.progress_enabled and loading.progress is not None,
                        label=self.cfg.run.name,
                        sink=self._write_progress if self.is_root and loading.progress else None)
        prog.start_fraction(loading.coordinate() / max(loading.targets[-1], 1e-300))
        # progress.json at once (a resumed run's says where it starts), and rewritten every
        # 30 s while runs go on between two updates, i.e. while the plates are held (a file
        # write after a run, nothing read from the engine: the trajectory is untouched)
        prog.heartbeat("starting", force=True)
        beat = lambda: prog.heartbeat("plates held, fragments relaxing")  # noqa: E731
        engine.after_run.append(beat)
        # the chunks' own LAMMPS output stays out of log.lammps; a line per snapshot goes in
        engine.quiet_log(True)
        try:
            return self._advance(loading, start, ctx, prog)
        finally:
            engine.quiet_log(False)
            engine.after_run.remove(beat)

    def _advance(self, loading: Loading, start: int, ctx, prog) -> int:
        engine = self.engine
        since_progress = 0
        index = len(self.output.rows) - 1
        for k in range(start, len(loading.targets)):
            finished = False
            mark = loading.next_mark(k)
            while True:
                rem = loading.targets[k] - loading.coordinate()
                if rem <= loading.tolerance:
                    break
                radii = [r for r in (h.radius_min(ctx) for h in self.hooks) if r is not None]
                dt_max = self.timestep_for(min(radii) if radii else self._radius_min_cached())
                n_steps = max(1, math.ceil(rem / (loading.rate * dt_max) - 1e-9))
                # a time step that lands the coordinate exactly on the target
                self.set_timestep(rem / (loading.rate * n_steps))
                wanted = [w for w in (h.steps_wanted(ctx) for h in self.hooks) if w is not None]
                # never longer than chunk_steps: the guards sample the walls' work per chunk
                steps = min(min(wanted + [loading.chunk_steps]), n_steps)
                before = engine.atom_steps
                seconds, calls = engine.run_seconds, engine.run_calls
                engine.run(steps)
                for h in self.hooks:
                    h.after_chunk(ctx, steps)
                # what the hooks ran too (the held expansion stops the loading and runs)
                self.atom_steps += engine.atom_steps - before
                self.lammps_seconds += engine.run_seconds - seconds
                self.lammps_runs += engine.run_calls - calls
                since_progress += steps
                if since_progress >= loading.chunk_steps:
                    since_progress = 0
                    if loading.progress is not None:
                        prog.update(loading.coordinate() / loading.targets[-1], **loading.progress())
                if any(h.finished(ctx) for h in self.hooks):
                    finished = True
                    break
                if loading.coordinate() >= mark and \
                        loading.targets[k] - loading.coordinate() > loading.tolerance:
                    # between snapshots: a restart and the state, no dumps (a run stopped by
                    # a time limit loses at most this part of an interval)
                    self.checkpoint(loading.name, index, part=self.checkpoint_part + 1)
                    self._stop_if_asked(loading, index)
                    ctx = self.context()
                    mark = loading.next_mark(k)
            index = self.snapshot()
            engine.log_note(f"pycrush: snapshot {index} at step {engine.step}, time "
                            f"{engine.time:.6g} s, {engine.natoms} particles, "
                            f"{self.counters['events']} breakage events")
            self.checkpoint(loading.name, index)
            if finished:
                break
            if k < len(loading.targets) - 1:
                self._stop_if_asked(loading, index)
        if loading.progress is not None:
            prog.report(loading.coordinate() / max(loading.targets[-1], 1e-300), **loading.progress())
        self._radius_cache = None
        return index

    def _stop_if_asked(self, loading: Loading, index: int) -> None:
        """After a checkpoint: end the run there if its folder has a STOP file (removed, so
        that --resume goes on). Every rank decides alike (rank 0 looks)."""
        asked = self.is_root and (self.run_dir / STOP).is_file()
        if not any(self.engine.allgather(asked)):
            return
        if self.is_root:
            (self.run_dir / STOP).unlink(missing_ok=True)
        where = f"snapshot {index}" + (f" + checkpoint {self.checkpoint_part}"
                                       if self.checkpoint_part else "")
        raise StoppedAtCheckpoint(
            f"stopped as asked ({STOP} in the run folder) at its checkpoint of stage "
            f"{loading.name}, {where}, step {self.engine.step}")

    def _write_progress(self, line: dict) -> None:
        """progress.json: how far the running stage is (fraction of its coordinate, the
        progress fields, ETA from the recent rate), rewritten every 30 s; what a study shows
        of its running runs, and what a user reads of a run started with -q or on SLURM."""
        line = dict(line, run=self.cfg.run.name, updated=wallclock.time())
        write_text(self.run_dir / PROGRESS, to_json(line, indent=1))

    def _radius_min_cached(self) -> float:
        """Smallest radius present, read once per stage when no hook changes the particles."""
        if self._radius_cache is None:
            self._radius_cache = float(self.engine.particles().radius.min())
        return self._radius_cache

    def snapshot(self) -> int:
        """Snapshot number len(rows so far): read particles and contacts once (contacts
        first: after a breakage they are recomputed), then every hook's ``at_snapshot``
        (guards before output). Returns its index."""
        index = len(self.output.rows)
        contacts = self.engine.contacts()
        snap = Snapshot(index=index, particles=self.engine.particles(), contacts=contacts,
                        wall_time=wallclock.monotonic() - self.t_start)
        for h in self.hooks:
            h.at_snapshot(self.context(), snap)
        self.write_results()
        return index

    def loading_wall_time(self) -> float:
        running = wallclock.monotonic() - self._loading_t0 if self._loading_t0 is not None else 0.0
        return self.loading_elapsed + running
