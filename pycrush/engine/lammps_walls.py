"""Walls in LAMMPS: their measurements (forces through the wall fixes' contact arrays) and
their motion (internal variables ``W_x0``, ``W_v``, ``W_t0`` of each wall W).

Part of :class:`pycrush.engine.lammps.LammpsEngine` (a mixin).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from .api import EngineError
from .lammps_read import _warn_once

NEAR_WALLS = "near/walls"


class LammpsWalls:
    def define_walls(self, codes: Mapping[str, int]) -> None:
        """Walls to measure, by name (fix ``wall_<name>`` on region ``<name>``), with the
        contact code of each."""
        missing = [w for w in codes if not self.lmp.has_id("fix", f"wall_{w}")]
        if missing:
            raise EngineError(f"no fix wall_{missing[0]}: the wall templates must define a "
                              f"fix wall_<name> for every wall of the container ({', '.join(codes)})")
        self._walls = dict(codes)
        self._near_walls = None        # (a new input: no near/walls fix in it yet)
        self._define_measurements()

    def _wall_sums(self, name: str) -> np.ndarray:
        """(fx, fy, fz, normal force) summed over the contacts with wall ``name`` (a frozen
        particle's too: lammps_freeze.FrozenWalls)."""
        return self.freeze.walls.add_sums(name, self._global(f"pc_wall_{name}", vector=True))

    def wall_force(self, name: str) -> np.ndarray:
        return self._wall_sums(name)[:3]

    def wall_normal_force(self, name: str) -> float:
        return float(self._wall_sums(name)[3])

    def _variable(self, name: str) -> float:
        return float(self.lmp.extract_variable(name))

    def _set_variable(self, name: str, value: float) -> None:
        self.record(f"variable {name} = {value!r}")
        self.lmp.set_internal_variable(name, float(value))
        self._version += 1

    def wall_position(self, name: str) -> float:
        return self._variable(f"{name}_x")

    def wall_velocity(self, name: str) -> float:
        return self._variable(f"{name}_v")

    def set_wall_velocity(self, name: str, velocity: float) -> None:
        """Continue the wall from where it is now at ``velocity`` (no position jump)."""
        x, t = self.wall_position(name), self.time
        self._set_variable(f"{name}_x0", x)
        self._set_variable(f"{name}_t0", t)
        self._set_variable(f"{name}_v", velocity)
        if velocity != 0.0:      # frozen particles' wall forces are constant only at rest
            self.freeze.walls.release()
        near = getattr(self, "_near_walls", None)
        if near is not None and abs(velocity) > near[1]:
            self._define_near_walls(near[0], 2.0 * abs(velocity))  # (renewed more often)

    # ------------------------------------------------------------------ walls near only
    def walls_near_only(self, margin: float, speed: float) -> bool:
        """From the next run on, the wall fixes look only at the particles that could touch
        their wall before they are looked at again (group pc_walls, renewed by the pycrush
        plugin ``fix near/walls`` at every run's start, after every neighbour build and
        whenever a wall can have travelled a quarter of ``margin``), instead of every
        particle at every step: the same forces and contact histories to the bit, without
        the far particles' cost (1.03-1.08x at 33,000 particles: docs/lammps-pitfalls.md
        22). ``margin`` [m] must exceed what a particle moves between neighbour builds (half
        the skin), what a growing radius gains in one run (pycrush: at most a quarter of the
        skin) and the quarter of it a wall may travel between renewals: pycrush passes 1.25
        skins. ``speed`` [m/s]: the fastest a wall is expected to move (a faster one, set
        later, renews the group more often). Returns False, with one warning, where the
        plugin cannot be built (every particle stays in pc_walls)."""
        try:
            self.load_plugin(NEAR_WALLS)
        except EngineError as exc:
            _warn_once(f"pycrush: warning: the wall fixes look at every particle "
                       f"([numerics].walls_near_only is not applied): {exc}", self.rank)
            return False
        self._define_near_walls(float(margin), max(float(speed), 1e-9))
        return True

    def _define_near_walls(self, margin: float, speed: float) -> None:
        """(Re)define the plugin fix: pc_walls = the particles near a wall, less those in
        group pc_walls_off (the frozen particles of a region hold whose wall contacts are
        kept: lammps_freeze.FrozenWalls; empty otherwise)."""
        if getattr(self, "_near_walls", None) is not None:
            self.command("unfix pc_near_walls")
        if not self.lmp.has_id("group", "pc_walls_off"):
            self.command("group pc_walls_off empty")
        interval = 0.25 * margin / speed       # [s] for a wall to travel a quarter of margin
        self.command(f"fix pc_near_walls all {NEAR_WALLS} pc_walls {margin!r} {interval!r} "
                     f"{' '.join(self._walls)} exclude pc_walls_off")
        self._near_walls = (margin, speed)
        self.mark_dirty()

    def near_walls_share(self) -> float:
        """Share of the particles the wall fixes looked at, at the last renewal (1.0 when
        every one); collective under MPI."""
        if getattr(self, "_near_walls", None) is None:
            return 1.0
        lm = self._lm
        return float(self.lmp.numpy.extract_fix("pc_near_walls", lm.LMP_STYLE_GLOBAL,
                                                lm.LMP_TYPE_SCALAR))

    def wall_state(self) -> dict:
        return {w: {k: self._variable(f"{w}_{k}") for k in ("x0", "v", "t0")} for w in self._walls}

    def set_wall_state(self, state: dict) -> None:
        for w, values in state.items():
            for k, v in values.items():
                self._set_variable(f"{w}_{k}", v)

