"""What the driver shows a hook, and what a hook may do between chunks.

A hook is called by :class:`pycrush.run.driver.Driver` during a loading stage (the part of
a protocol that advances in chunks towards snapshot targets): breakage, guards and output
are hooks; a protocol adds its own the same way. A hook sees a :class:`StageContext` - the
engine, the container, the clock, the loading power, the energy book - never the protocol.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:
    from ..schema import Config
    from ..engine.api import Engine
    from ..protocols.container import Container
    from ..state import ContactTable, ParticleState


@dataclass
class EnergyBook:
    """Energy fed into the specimen since the start of the loading stage [J].

    ``wall_work``: work of the walls (trapezoidal rule on the loading power between guard
    checks); ``growth_work``: work of growing fragments (booked by the breakage hook);
    ``start_kinetic``, ``start_elastic``: kinetic and Hertz elastic energy at the start.
    A kinetic energy above their sum (times a factor) is a numerical blow-up.
    """
    wall_work: float = 0.0
    growth_work: float = 0.0
    start_kinetic: float = 0.0
    start_elastic: float = 0.0
    last_power: float = 0.0
    last_time: float = 0.0

    def book_walls(self, power: float, time: float) -> None:
        self.wall_work += 0.5 * (power + self.last_power) * (time - self.last_time)
        self.last_power, self.last_time = power, time

    @property
    def available(self) -> float:
        return self.wall_work + self.growth_work + self.start_kinetic + self.start_elastic

    def get_state(self) -> dict:
        return dict(self.__dict__)

    def set_state(self, state: dict) -> None:
        self.__dict__.update(state)


@dataclass
class Snapshot:
    """What a snapshot target sees: particles and contacts read once, for every hook."""
    index: int
    particles: "ParticleState"
    contacts: "ContactTable"
    wall_time: float = 0.0       # seconds since the run (this process) began


@dataclass
class StageContext:
    """The world of a hook during one loading stage.

    Attributes
    ----------
    engine, container : the mechanics and the walls around the specimen.
    cfg : the run's configuration (a hook reads its own section).
    run_dir : the run folder.
    energy : the energy book of this stage.
    warn : ``warn(message)``: stderr, log.lammps and summary.json; the run goes on.
    loading_state : ``() -> dict``: the protocol's loading coordinates now
                    (``displacement`` [m], ``stress_vertical`` [Pa]) for event rows.
    counters : totals hooks add to (``events``), shown in progress and snapshot rows.
    stable_timestep : ``(radius) -> dt``: the run's stable time step for a sphere of that
                      radius (a hook that runs the engine itself, between chunks, needs it).
    expands_fragments : False when the protocol ends the stage at a breakage (no held
                        expansion is needed: a single-grain test).
    """
    engine: "Engine"
    container: "Container"
    cfg: "Config"
    run_dir: Path
    energy: EnergyBook
    warn: Callable[[str], None]
    loading_state: Callable[[], dict]
    counters: dict = field(default_factory=lambda: {"events": 0})
    stable_timestep: Callable[[float], float] | None = None
    expands_fragments: bool = True

    @property
    def step(self) -> int:
        return self.engine.step

    @property
    def time(self) -> float:
        return self.engine.time

    @property
    def dt(self) -> float:
        return self.engine.timestep

    def loading_power(self) -> float:
        """Power the walls feed into the specimen now [W] (their normal forces times their
        inward speeds)."""
        return self.container.power()


class Hook:
    """Base class: every method is optional. ``name`` keys the hook's checkpoint state."""
    name = "hook"

    def begin(self, ctx: StageContext) -> None:
        """A loading stage starts fresh (not on resume)."""

    def steps_wanted(self, ctx: StageContext) -> int | None:
        """Most steps the next chunk may have before this hook must act (None: no limit)."""
        return None

    def radius_min(self, ctx: StageContext) -> float | None:
        """Radius that sets the stable time step, if this hook changed the particles."""
        return None

    def after_chunk(self, ctx: StageContext, steps: int) -> None:
        """``steps`` steps have just run."""

    def at_snapshot(self, ctx: StageContext, snap: Snapshot) -> None:
        """A snapshot target is reached (before the checkpoint)."""

    def finished(self, ctx: StageContext) -> bool:
        """True to end the loading stage before its last target (e.g. the grain broke)."""
        return False

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        pass

    def tables(self) -> dict[str, dict[str, np.ndarray]]:
        """Tables for results.h5 (group -> column -> array)."""
        return {}

    units: dict[str, str] = {}
