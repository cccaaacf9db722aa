"""Creating, changing and deleting particles in LAMMPS, and re-cutting the ranks after it.

Part of :class:`pycrush.engine.lammps.LammpsEngine` (a mixin). Every rank passes the same
arrays; each sets what it owns.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

from .api import EngineError


class LammpsAtoms:
    def create_particles(self, ids: np.ndarray, position: np.ndarray, radius: np.ndarray,
                         mass: np.ndarray, velocity: np.ndarray | None = None,
                         atom_type: int = 1, **values) -> None:
        """Create particles in bulk with explicit ids (every rank passes the same arrays);
        ``values``: per-atom properties (generation=..., strength=..., omega=...)."""
        ids = np.asarray(ids, np.int64)
        n = len(ids)
        if n == 0:
            return
        position = np.asarray(position, float).reshape(n, 3)
        if np.any(~np.isfinite(position)):
            raise EngineError("create_particles: non-finite position")
        before = self.natoms
        self.ramp.drop()                 # (no fix adapt while atoms come or go)
        self.lmp.create_atoms(n, ids.tolist(), [atom_type] * n, position.ravel().tolist(),
                              None if velocity is None else np.asarray(velocity, float).ravel().tolist())
        self._version += 1
        self.record(f"created {n} particles (ids {ids.min()}..{ids.max()})")
        if self.natoms != before + n:
            raise EngineError(f"create_particles: asked for {n} particles, LAMMPS created "
                              f"{self.natoms - before} (positions outside the box?)")
        self.set_per_atom(ids, radius=radius, mass=mass, **values)
        # the wall fixes act on group pc_walls (templates/walls.lmp): new particles join it
        # (with walls_near_only its plugin takes out those far from a wall at the next run)
        self.command("group pc_walls union all")
        self._topology_changed = self._rebalance_due = True

    def set_per_atom(self, ids: np.ndarray, **values) -> None:
        """Set per-atom values of the particles ``ids`` (those owned by this rank): radius,
        mass, position, velocity, omega and the properties. A position moved across a
        sub-domain boundary is migrated at the next run's setup."""
        ids = np.asarray(ids, np.int64)
        nlocal = self._nlocal()
        local_ids = self._atom("id", nlocal, dtype=np.int64)
        local_index = np.full(len(ids), -1)
        if nlocal:
            order = np.argsort(local_ids)
            cand = order[np.clip(np.searchsorted(local_ids[order], ids), 0, nlocal - 1)]
            local_index = np.where(local_ids[cand] == ids, cand, -1)
        mine = local_index >= 0
        li = local_index[mine]
        names = dict(radius="radius", mass="rmass", position="x", velocity="v", omega="omega",
                     **{k: v[0] for k, v in self.properties.items()})
        for key, value in values.items():
            if value is None:
                continue
            if key not in names:
                raise EngineError(f"set_per_atom: unknown per-atom value {key!r}")
            if not len(li):
                continue
            arr = self.lmp.numpy.extract_atom(names[key])
            if key in ("position", "velocity", "omega"):
                arr[li] = np.asarray(value, float).reshape(len(ids), 3)[mine]
            else:
                arr[li] = np.broadcast_to(np.asarray(value), ids.shape)[mine]
        # a radius or a position needs a setup ('pre yes': lists built again; a radius grown
        # without it had no force on its new contacts, a position moved across a sub-domain
        # is migrated there). Masses, velocities, spins and pycrush's properties LAMMPS reads
        # afresh at every step, so after them the next run goes on as one run would ('pre
        # no'): a setup per run was 13 % of a region hold's LAMMPS time at 13,000 particles,
        # and a hold's every run changes masses or spins (docs/lammps-pitfalls.md 30)
        if any(values.get(k) is not None for k in ("radius", "position")):
            self._dirty = True
        self._version += 1

    def delete_particles(self, ids: Iterable[int]) -> None:
        ids = [int(i) for i in ids]
        if not ids:
            return
        self.ramp.drop()       # a fix adapt still defined when atoms were deleted crashed LAMMPS
        for k in range(0, len(ids), 500):     # chunks keep each command line short
            self.command(f"group pc_delete id {' '.join(map(str, ids[k:k + 500]))}")
        self.command("delete_atoms group pc_delete compress no")
        self.command("group pc_delete delete")
        self.freeze.walls.forget(ids)     # (a frozen parent's kept wall contacts go with it)
        self._dirty = self._topology_changed = self._rebalance_due = True

    def _rebalance(self) -> None:
        """Fragments replace grains where the specimen crushes, so the rank that holds that
        region fills up (at 29,000 particles on 2 ranks one held 16,087, 1.10 x the mean;
        re-cutting gained 2.5 % in throughput there, docs/paper-scale.md). After particles were created or deleted, the
        counts are compared here (one small allgather) and LAMMPS' own ``balance`` shifts the
        cuts only where the imbalance exceeds the threshold (so the log gets its lines only
        then); the run that follows sets up again, as after any change of atoms."""
        if not self._rebalance_due or self.nprocs == 1 or self.balance <= 0.0:
            return
        self._rebalance_due = False
        counts = self.allgather(self._nlocal())
        if max(counts) <= self.balance * sum(counts) / len(counts):
            return
        stop = max(1.0, 1.0 + 0.5 * (self.balance - 1.0))
        self.command(f"balance {self.balance:g} shift xyz 10 {stop:g}")
        self.rebalances += 1
        self._dirty = True
