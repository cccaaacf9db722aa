"""Walls in LAMMPS: their measurements (forces through the wall fixes' contact arrays) and
their motion (internal variables ``W_x0``, ``W_v``, ``W_t0`` of each wall W).

Part of :class:`pycrush.engine.lammps.LammpsEngine` (a mixin).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from .api import EngineError


class LammpsWalls:
    def define_walls(self, codes: Mapping[str, int]) -> None:
        """Walls to measure, by name (fix ``wall_<name>``), with the contact code of each."""
        missing = [w for w in codes if not self.lmp.has_id("fix", f"wall_{w}")]
        if missing:
            raise EngineError(f"no fix wall_{missing[0]}: the wall templates must define a "
                              f"fix wall_<name> for every wall of the container ({', '.join(codes)})")
        self._walls = dict(codes)
        self._define_measurements()

    def wall_force(self, name: str) -> np.ndarray:
        return self._global(f"pc_wall_{name}", vector=True)[:3]

    def wall_normal_force(self, name: str) -> float:
        return float(self._global(f"pc_wall_{name}", vector=True)[3])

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

    def wall_state(self) -> dict:
        return {w: {k: self._variable(f"{w}_{k}") for k in ("x0", "v", "t0")} for w in self._walls}

    def set_wall_state(self, state: dict) -> None:
        for w, values in state.items():
            for k, v in values.items():
                self._set_variable(f"{w}_{k}", v)

