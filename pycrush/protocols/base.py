"""What a test protocol is: its stages, its container, its templates, what it measures.

A protocol describes; the driver (pycrush.run.driver) runs. A new protocol is one module in
this package (a subclass of :class:`Protocol`, registered in ``pycrush.protocols.PROTOCOLS``)
plus its templates. The breakage hook, the criterion, the fragments, the guards and the
output are shared unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..schema import Config
from ..templates import RenderedInput, render
from .container import Cylinder
from .contact_law import contact_law


@dataclass(frozen=True)
class NoParameters:
    """A protocol without keys of its own in ``[protocol]``."""


class Protocol:
    """Base class.

    Class attributes
    ----------------
    name : the ``[protocol].name`` that selects it.
    stages : the stages in order; ``loading_stages`` those run by the driver's loading loop
    (they take snapshots and checkpoint at each); ``checkpoint_after`` other stages followed
    by a checkpoint (a consolidated specimen other runs can start from).
    table : results.h5 group of the snapshot rows; ``snapshot_units``: their columns.
    Parameters : frozen dataclass of the protocol's own ``[protocol]`` keys (declared with
    ``pycrush.config._spec``: type, unit, range), found in ``cfg.protocol.params``.
    """
    Parameters = NoParameters
    name = ""
    stages: tuple[str, ...] = ()
    loading_stages: tuple[str, ...] = ()
    # whether the loading goes on after a breakage, so that fragments must grow back to the
    # parent's volume (a single-grain test ends its grain's stage at the breakage instead)
    expands_fragments: bool = True
    checkpoint_after: tuple[str, ...] = ()
    table = "loading"
    snapshot_units: dict[str, str] = {}

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.stage_reports: dict[str, dict] = {}
        self.mass_initial: float | None = None
        self.container = None

    # ---- templates
    def render(self, names: list[str], values: dict) -> RenderedInput:
        return render(names, values, self.cfg.run.templates or None)

    def contact_law(self, friction: float):
        return contact_law(self.cfg, friction)

    def inputs(self, **state) -> dict[str, tuple[list[str], dict]]:
        """Template names and values of every input this protocol sends, by purpose."""
        raise NotImplementedError

    def rendered_inputs(self) -> dict[str, RenderedInput]:
        """Every input rendered with this configuration (validates the templates before a
        run starts: a missing or unused placeholder is an error naming it)."""
        return {k: self.render(names, values) for k, (names, values) in self.inputs().items()}

    def hooks(self) -> list:
        """Hooks of this protocol's own (run after breakage, before guards and output)."""
        return []

    def neighbor_skin(self) -> float:
        return self.cfg.numerics.neighbor_skin_fraction * self.cfg.specimen.d_min

    def neighbor_style(self, particles: int = 0) -> str:
        """bin or multi for a specimen of ``particles`` ([numerics].neighbor_style; auto: multi
        above neighbor_multi_above, decided where the templates are rendered, i.e. at the
        start and at every reload; the same pairs either way, in another order)."""
        n = self.cfg.numerics
        if n.neighbor_style == "auto":
            return "multi" if particles > n.neighbor_multi_above else "bin"
        return n.neighbor_style

    def neighbor_values(self, particles: int = 0) -> dict:
        """Template values of state.lmp's neighbour settings: the skin [m], the binning style
        and, for ``multi``, the size collections (``neigh_modify collection/interval``: LAMMPS
        sorts each particle by its diameter into the first class whose bound is not smaller;
        a particle above the last bound stops the run with LAMMPS' error, so the last bound is
        1.1 x the largest grain - no fragment is larger than its parent)."""
        style = self.neighbor_style(particles)
        values = dict(neighbor_skin=self.neighbor_skin(), neighbor_style=style,
                      neighbor_collections="")
        if style == "multi":
            top = 1.1 * self.cfg.specimen.d_max
            bounds = " ".join(repr(top / 2 ** k) for k in (2, 1, 0))
            values["neighbor_collections"] = f" collection/interval 3 {bounds}"
        return values

    # ---- life cycle (driver calls)
    def setup(self, driver):
        """Fresh start: system input, walls; returns the container."""
        raise NotImplementedError

    def send(self, driver, purpose: str, **state) -> None:
        """Render the input ``purpose`` of :meth:`inputs` and send it to the engine."""
        names, values = self.inputs(**state)[purpose]
        driver.engine.commands(self.render(names, values))

    def make_container(self, engine):
        return Cylinder(engine)

    def reload(self, driver, restart, state: dict):
        """Continue from a restart file: clear the engine, send the reload input with every
        wall re-created where it is now (a moving region starts from its creation), restore
        the clock and the walls' motion. Returns the container."""
        engine = driver.engine
        # the particles now (0 for an engine that has none yet, a resume: bin until the next
        # reload for neighbor_style = auto)
        particles = engine.natoms
        engine.clear()
        now = {w: v["x0"] + v["v"] * (state["time"] - v["t0"]) for w, v in state["walls"].items()}
        self.send(driver, "reload", timestep=state["dt"], restart_file=str(restart),
                  walls=Cylinder.template_values(now), particles=particles)
        engine.restart_clock(state["step"], state["time"])
        self.container = self.make_container(engine)
        self.define_walls(engine)
        engine.set_wall_state(state["walls"])
        driver.set_container(self.container)
        return self.container

    def define_walls(self, engine) -> None:
        """The container's walls to the engine, and (``[numerics].walls_near_only``) the wall
        fixes kept to the particles near them: within 1.25 neighbour skins of touching, which
        covers half a skin of motion between neighbour builds, a quarter of growth within a
        run (hold_growth_per_run <= 0.25) and the quarter a wall may travel before the group
        is renewed (at the fastest plate or servo speed of this configuration)."""
        engine.define_walls(self.container.walls)
        if self.cfg.numerics.walls_near_only:
            speed = max(self.cfg.compression.plate_speed_m_s,
                        self.cfg.consolidation.servo_speed_max_m_s)
            engine.walls_near_only(1.25 * self.neighbor_skin(), speed)

    def run_stage(self, stage: str, driver, resume: dict | None) -> None:
        """Run ``stage`` (a method of that name taking the driver and the checkpoint state
        to resume from, None for a fresh start)."""
        getattr(self, stage)(driver, resume)

    def loading_state(self) -> dict:
        """``displacement`` [m] and ``stress_vertical`` [Pa] now (event rows)."""
        raise NotImplementedError

    def snapshot_row(self, ctx, snap) -> dict:
        raise NotImplementedError

    # ---- state
    def get_state(self) -> dict:
        return dict(stage_reports=self.stage_reports, mass_initial=self.mass_initial)

    def set_state(self, state: dict) -> None:
        self.stage_reports = dict(state["stage_reports"])
        self.mass_initial = state["mass_initial"]

    def rescale_mass(self, ratio: float) -> None:
        """Masses were scaled by ``ratio`` (another [numerics].density_scaling)."""
        if self.mass_initial:
            self.mass_initial *= ratio


def servo_speed(stress: float, target: float, gain: float, v_max: float) -> float:
    """Servo-controlled wall: v = gain v_max (sigma - target) / target, clipped to +-v_max
    (positive: the wall unloads the specimen)."""
    v = gain * v_max * (stress - target) / target
    return float(min(max(v, -v_max), v_max))


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
