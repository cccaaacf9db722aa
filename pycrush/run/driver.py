"""The driver: one loop for every protocol.

It owns the engine's lifetime, the stage sequence (with ``stop_after``), checkpoints and
resume, and the loading loop (pycrush.run.loading: a loading stage advances a coordinate
towards snapshot targets in chunks, the hooks between chunks, a snapshot and a checkpoint at
every target). A protocol (pycrush.protocols) says what its stages do; it never copies
this loop.
"""
from __future__ import annotations

import json
import sys
import time as wallclock
from functools import partial
from pathlib import Path

from .. import __version__
from ..schema import Config, to_toml
from ..io.atomic import write_text
from ..io.store import write_results
from ..machine import describe
from ..mechanics import rayleigh_timestep
from .checkpoint import (CheckpointError, per_atom_columns, read_checkpoint,
                         restart_name, to_json, write_checkpoint)
from .containment import ReturnEscaped
from .guards import GuardsHook, RunFailed  # noqa: F401 - RunFailed is part of the API
from .hooks import EnergyBook, Hook, StageContext
from .loading import Loading, LoadingStages  # noqa: F401 - Loading is part of the API
from .output import OutputHook


def stable_timestep(cfg: Config, radius_min: float) -> float:
    """``[numerics].timestep_safety`` x the Rayleigh step of a sphere of ``radius_min`` [s]."""
    m = cfg.material
    return float(cfg.numerics.timestep_safety *
                 rayleigh_timestep(radius_min, cfg.simulation_density, m.shear_modulus, m.poisson_ratio))


class Driver(LoadingStages):
    """One run of ``protocol`` with configuration ``cfg`` in ``run_dir`` (which must exist).

    Parameters
    ----------
    engine_factory : ``f(run_dir, comm, append_log=...) -> Engine`` (default LAMMPS).
    hooks : extra hooks (after breakage, before guards and output).
    """

    def __init__(self, cfg: Config, run_dir: str | Path, protocol, engine_factory=None,
                 comm=None, progress: bool = True, hooks: list[Hook] | None = None):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.protocol = protocol
        self.comm = comm
        self.rank = comm.Get_rank() if comm is not None else 0
        self.progress_enabled = progress and self.rank == 0
        if engine_factory is None:
            from ..engine.lammps import LammpsEngine
            engine_factory = partial(LammpsEngine, threads=cfg.numerics.omp_threads,
                                     balance=cfg.numerics.mpi_balance_threshold,
                                     contact_reads=cfg.numerics.contact_reads)
        self._factory = engine_factory
        self.engine = None
        self.container = None
        self.hooks: list[Hook] = []
        if cfg.breakage.enabled:
            from ..breakage.hook import BreakageHook
            self.hooks.append(BreakageHook(cfg))   # a bad pattern file fails here, before any file
        self.hooks += protocol.hooks() + list(hooks or [])
        self.guards = GuardsHook(cfg.compression.chunk_steps, cfg.numerics.kinetic_energy_limit)
        self.output = OutputHook(self.run_dir, protocol.table, protocol.snapshot_row,
                                 protocol.snapshot_units)
        self.hooks += [self.guards, self.output]
        self.warnings: list[str] = []
        self.counters = {"events": 0}
        self.energy = EnergyBook()
        self.atom_steps = 0
        # wall time inside LAMMPS' run and run calls of the loading stages, over every process
        # of the run (a resumed run's own engine counts only its part); nan: a checkpoint
        # written before they were kept
        self.lammps_seconds = 0.0
        self.lammps_runs = 0
        self.loading_elapsed = 0.0     # wall time of the loading stage in earlier processes
        self._loading_t0: float | None = None
        self.t_start = wallclock.monotonic()
        self.complete = False
        self.lammps_version = 0
        self.ctx: StageContext | None = None
        self._radius_cache: float | None = None
        self.checkpoint_part = 0       # checkpoints written since the last snapshot

    # ------------------------------------------------------------------ helpers
    @property
    def is_root(self) -> bool:
        return self.rank == 0

    def hook(self, name: str) -> Hook | None:
        return next((h for h in self.hooks if h.name == name), None)

    def warn(self, message: str) -> None:
        """A warning: on stderr, in log.lammps and in summary.json (the run goes on)."""
        self.warnings.append(message)
        if self.is_root:
            print(f"\npycrush: warning: {message}", file=sys.stderr)
        if self.engine is not None:
            self.engine.log_note(f"pycrush warning: {message}")

    def timestep_for(self, radius_min: float) -> float:
        return stable_timestep(self.cfg, radius_min)

    def set_timestep(self, dt: float) -> None:
        if abs(dt - self.engine.timestep) > 1e-12 * dt:
            self.engine.set_timestep(dt)

    def context(self) -> StageContext:
        if self.ctx is None:
            self.ctx = StageContext(engine=self.engine, container=self.container, cfg=self.cfg,
                                    run_dir=self.run_dir, energy=self.energy, warn=self.warn,
                                    loading_state=self.protocol.loading_state,
                                    counters=self.counters, stable_timestep=self.timestep_for,
                                    expands_fragments=self.protocol.expands_fragments)
        return self.ctx

    # ------------------------------------------------------------------ run
    def run(self, stop_after: str | None = None, start_from: str | Path | None = None) -> dict:
        """Run the protocol's stages up to ``stop_after`` (default: all); returns the summary.

        ``start_from``: a folder with a checkpoint: this run folder (resume), or another
        run's folder whose checkpoint this run continues from (e.g. a consolidated specimen).
        """
        stages = self.protocol.stages
        if stop_after is not None and stop_after not in stages:
            raise ValueError(f"stop_after must be one of {stages}")
        self.protocol.rendered_inputs()   # template errors before any file is written
        state = read_checkpoint(start_from) if start_from is not None else None
        resuming = state is not None and Path(start_from).resolve() == self.run_dir.resolve()
        if self.is_root:
            if not resuming:
                write_text(self.run_dir / "config.toml", to_toml(self.cfg))
            (self.run_dir / "snapshots").mkdir(exist_ok=True)
        with self._factory(self.run_dir, self.comm, append_log=resuming) as engine:
            self.engine = engine
            if self.cfg.numerics.return_escaped_max > 0:
                engine.after_run.append(ReturnEscaped(self, self.cfg.numerics.return_escaped_max))
            engine.check_styles()
            self.lammps_version = engine.version
            try:
                if state is None:
                    self.container = self.protocol.setup(self)
                    todo = stages
                else:
                    self.container = self.restore(state, Path(start_from), resuming)
                    todo = stages[stages.index(state["stage"]) + (0 if state["stage"] in
                                                                  self.protocol.loading_stages else 1):]
                for stage in todo:
                    resume = state if (state is not None and state["stage"] == stage) else None
                    self.protocol.run_stage(stage, self, resume)
                    self.write_results()
                    if stage in self.protocol.checkpoint_after:
                        self.checkpoint(stage)
                    if stage == stop_after:
                        break
                self.complete = stop_after is None or stop_after == stages[-1]
            finally:
                self.write_results()
                self.engine = None
                self.ctx = None
        return self.summary()

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self, stage: str, snapshot: int | None = None, part: int = 0) -> None:
        """Write a restart file and the state of driver, protocol and hooks; then continue
        from that very restart: an uninterrupted run then follows exactly the path of a run
        resumed from this checkpoint. ``part`` > 0: the part-th checkpoint after snapshot
        ``snapshot``, inside the interval to the next one."""
        engine = self.engine
        self.checkpoint_part = part
        restart = restart_name(stage, snapshot, part)
        engine.write_restart(self.run_dir / restart)
        loading = stage in self.protocol.loading_stages
        state = dict(stage=stage, snapshot=snapshot, part=part, restart=restart,
                     per_atom=per_atom_columns(),
                     dt=engine.timestep,
                     time=engine.time, step=engine.step, walls=engine.wall_state(),
                     simulation_density=self.cfg.simulation_density,
                     protocol=self.protocol.get_state(),
                     driver=dict(atom_steps=self.atom_steps, lammps_seconds=self.lammps_seconds,
                                 lammps_runs=self.lammps_runs, warnings=self.warnings,
                                 counters=self.counters, energy=self.energy.get_state(),
                                 loading_elapsed=self.loading_wall_time()) if loading else None,
                     hooks={h.name: h.get_state() for h in self.hooks} if loading else None)
        if self.is_root:
            write_checkpoint(self.run_dir, state)
        engine.barrier()
        if self.cfg.compression.reload_at_checkpoint:
            self.protocol.reload(self, self.run_dir / restart, state)

    def restore(self, state: dict, folder: Path, resuming: bool):
        """Take over a checkpoint's state (resume, or continue another run's checkpoint)."""
        self.protocol.set_state(state["protocol"])
        self.checkpoint_part = state.get("part", 0)
        if state["driver"] is not None:
            d = state["driver"]
            self.atom_steps, self.warnings = d["atom_steps"], list(d["warnings"])
            self.lammps_seconds = d.get("lammps_seconds", float("nan"))
            self.lammps_runs = d.get("lammps_runs", float("nan"))
            self.counters.update(d["counters"])
            self.energy.set_state(d["energy"])
            self.loading_elapsed = d["loading_elapsed"]
            for h in self.hooks:
                if h.name in state["hooks"]:
                    h.set_state(state["hooks"][h.name])
        container = self.protocol.reload(self, folder / state["restart"], state)
        # a checkpoint written with another [numerics].density_scaling: rescale every mass
        # (positions, radii and contacts are the checkpoint's; only inertia changes)
        ratio = self.cfg.simulation_density / state["simulation_density"]
        if abs(ratio - 1.0) > 1e-12:
            if state["stage"] in self.protocol.loading_stages:
                raise CheckpointError(f"{folder}: checkpoint written with simulation density "
                                      f"{state['simulation_density']:g} kg/m3; this configuration "
                                      f"has {self.cfg.simulation_density:g} ([numerics]."
                                      f"density_scaling changed during a loading stage)")
            p = self.engine.particles()
            self.engine.set_per_atom(p.id, mass=p.mass * ratio, true_mass=p.true_mass * ratio)
            self.protocol.rescale_mass(ratio)
        if self.is_root and not resuming:
            write_text(self.run_dir / "specimen.json", json.dumps(
                dict(source=str(folder.resolve()), restart=state["restart"]), indent=2))
        return container

    # ------------------------------------------------------------------ output
    def write_results(self) -> None:
        if not self.is_root:
            return
        tables, units = {}, {}
        for h in self.hooks:
            tables.update(h.tables())
            units.update(h.units)
        attrs = {f"stages/{k}": v for k, v in self.protocol.stage_reports.items()}
        attrs["run"] = dict(pycrush_version=__version__, seed=self.cfg.run.seed,
                            protocol=self.protocol.name, lammps_version=self.lammps_version,
                            mpi_ranks=self.comm.Get_size() if self.comm is not None else 1,
                            mass_initial=self.protocol.mass_initial or 0.0, machine=describe())
        write_results(self.run_dir / "results.h5", tables, units, attrs)
        write_text(self.run_dir / "summary.json", to_json(self.summary(), indent=2))

    def summary(self) -> dict:
        return dict(name=self.cfg.run.name, protocol=self.protocol.name, run_dir=str(self.run_dir),
                    complete=self.complete, stages=self.protocol.stage_reports,
                    snapshots=len(self.output.rows), events=self.counters["events"],
                    returned=self.counters.get("returned", 0),
                    warnings=list(self.warnings), wall_time=wallclock.monotonic() - self.t_start)
