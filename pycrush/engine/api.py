"""The engine contract: the only surface of the mechanics that the rest of pycrush uses.

An engine owns the particles, their contacts, the walls and the clock; pycrush decides
between its runs. :class:`pycrush.engine.lammps.LammpsEngine` is LAMMPS; :class:`pycrush
.engine.fake.FakeEngine` is a small numpy engine for logic tests. An engine knows no test
protocol and no breakage: walls are things with a *name*, a scalar *position* (a plate's
height, a cylinder's radius) that moves at a set *velocity*, and a force on the particles;
particles carry the per-atom values of :data:`pycrush.state.PARTICLE_PROPERTIES`.

Arrays returned are global (gathered over MPI ranks) copies sorted by id, except
:meth:`Engine.local_view`, which is what one rank holds.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping, Protocol, runtime_checkable

import numpy as np

from ..state import ContactTable, ParticleState


class EngineError(RuntimeError):
    """The engine refused a command or the simulation failed (one line, from the engine)."""


class LostAtomsError(EngineError):
    """A particle left the simulation box (escaped the walls)."""


class NonFiniteError(EngineError):
    """NaN or infinite coordinates (the integration blew up)."""


def one_line_error(exc: Exception) -> str:
    """An engine's exception message on one line (LAMMPS adds a "For more information" line)."""
    lines = [x.strip() for x in str(exc).strip().splitlines() if x.strip()]
    return "; ".join(x for x in lines if not x.startswith("For more information")) or "error"


@runtime_checkable
class Engine(Protocol):
    rank: int
    nprocs: int
    run_seconds: float        # wall time spent advancing the mechanics (benchmarks)
    run_calls: int
    atom_steps: int           # sum of particles x steps over every run (throughput)
    rebalances: int           # MPI sub-domain rebalances (0 on one rank)

    # ---- lifecycle and input
    def close(self) -> None: ...
    def __enter__(self) -> "Engine": ...
    def __exit__(self, *exc) -> None: ...
    def commands(self, text: str, source: str = "") -> None:
        """Run an input text (rendered templates); ``source`` names it in errors."""
    def log_note(self, text: str) -> None: ...
    def quiet_log(self, quiet: bool) -> None:
        """While ``quiet``, the engine's own output of each run stays out of its log."""

    # ---- clock
    @property
    def step(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def timestep(self) -> float: ...
    def set_timestep(self, dt: float) -> None: ...
    def restart_clock(self, step: int, time: float) -> None: ...
    after_run: list   # callables, each called after every run (the driver's containment)

    def run(self, steps: int) -> int:
        """Advance ``steps`` steps, fewer if a halt condition is met; returns the steps run;
        then calls every callable in ``after_run``."""

    # ---- static solves (a held expansion): growth and halting inside the engine
    def start_growth(self, ids: np.ndarray, radius_final: np.ndarray, duration: float,
                     profile: str = "linear", rebuild_after: float = 0.0) -> None:
        """Grow ``ids`` every step from their radii now to ``radius_final``, the ramp ending
        ``duration`` seconds of simulated time from now, along ``profile`` (linear in time,
        or another of pycrush.mechanics.RAMP_PROFILES); masses unchanged. ``rebuild_after``
        [m]: contacts are found again (neighbour lists) whenever a radius has grown by this
        much since they last were, so the caller need not keep one run's growth below the
        skin; 0: at the start of every run only."""
    def stop_growth(self, ids: np.ndarray | None = None) -> None:
        """End the ramps of ``ids`` (None: all); radii stay where they are."""
    def set_halt(self, ids: np.ndarray, ratio_below: float, speed_below: float,
                 every: int) -> None:
        """From the next run on, stop at the first check (every ``every`` steps) where the
        mean |net force| of ``ids`` over the mean normal force of their contacts (with
        particles and walls) is below ``ratio_below`` and none of them without a particle
        contact (in flight) is faster than ``speed_below`` [m/s]. Before each of those runs, particles of ``ids`` without
        a particle contact are brought to rest (rattlers kicked by the growth)."""
    def clear_halt(self) -> None: ...
    def halt_measure(self) -> tuple[float, float]:
        """The halt rule's values after the last run: (unbalanced ratio, largest speed of a
        particle in flight [m/s]). While a halt is set, runs end on steps the rule checks."""
    def can_freeze(self) -> bool:
        """Whether :meth:`freeze_except` is available here (LAMMPS: its plugin builds; where
        it does not, a warning says so once and the caller moves everything)."""
    def freeze_except(self, ids: np.ndarray, skin: float | None = None) -> None:
        """From the next run on, only particles ``ids`` move: every other one is set at rest
        now (velocity and spin 0) and kept there, and the engine may skip the contacts
        between two of them (they cannot change); their contact forces are still reported.
        ``skin`` [m]: a neighbour skin for the freeze (None: the input's), back at
        :meth:`unfreeze`. Called again, it replaces the moving set."""
    def unfreeze(self) -> None:
        """Every particle moves again (the frozen ones from rest)."""
    def frozen_pairs_kept(self) -> float:
        """Share of the pair computations still made while frozen (1.0 when not)."""

    # ---- what is there
    @property
    def natoms(self) -> int: ...
    def particles(self, ids: np.ndarray | None = None) -> ParticleState: ...
    def contacts(self) -> ContactTable: ...
    def local_view(self) -> tuple[ParticleState, np.ndarray, ContactTable]:
        """This rank's contacts, and its particles (own and ghost) with the mask of its own."""
    def kinetic_energy(self) -> float: ...
    def max_contact_force(self) -> float: ...
    def forces(self, ids: np.ndarray) -> np.ndarray:
        """Net force on each particle ``ids`` from the last step [N], (n, 3), in id order."""

    # ---- walls
    def define_walls(self, codes: Mapping[str, int]) -> None: ...
    def walls_near_only(self, margin: float, speed: float) -> bool:
        """From the next run on, compute wall contacts only for particles within ``margin``
        [m] of touching a wall (renewed often enough for walls up to ``speed`` [m/s]): the
        same forces, cheaper. Returns whether it applies (False: every particle, as before)."""
    def near_walls_share(self) -> float:
        """Share of the particles the wall contacts were computed for (1.0: every one)."""
    def wall_position(self, name: str) -> float: ...
    def wall_velocity(self, name: str) -> float: ...
    def set_wall_velocity(self, name: str, velocity: float) -> None: ...
    def wall_force(self, name: str) -> np.ndarray:
        """Total force of the wall on the particles [N], (3,)."""
    def wall_normal_force(self, name: str) -> float:
        """Sum of the normal (compressive) forces of the wall's contacts [N]."""
    def wall_state(self) -> dict: ...
    def set_wall_state(self, state: dict) -> None: ...

    # ---- changing particles
    def create_particles(self, ids: np.ndarray, position: np.ndarray, radius: np.ndarray,
                         mass: np.ndarray, **values) -> None: ...
    def delete_particles(self, ids: Iterable[int]) -> None: ...
    def set_per_atom(self, ids: np.ndarray, **values) -> None: ...

    # ---- files and communication
    def write_atom_dump(self, path: str | Path, step: int) -> None: ...
    def write_restart(self, path: str | Path) -> None: ...
    def clear(self) -> None: ...
    def allgather(self, obj) -> list: ...
    def barrier(self) -> None: ...
