"""The fake engine's contacts, walls and static solves (mixins of
:class:`pycrush.engine.fake.FakeEngine`, split by job as the LAMMPS engine is): linear
springs with viscous damping between particles and against kinematic walls, O(N^2) (tests use
a few hundred particles at most), radius ramps and the halt rule of a static-solve hold."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..mechanics import ramp_fraction
from ..state import ContactTable
from .api import EngineError


@dataclass
class Plane:
    """A plate at height ``x`` whose particles lie on the side of ``normal`` (+1: above)."""
    normal: float = 1.0
    x0: float = 0.0
    v: float = 0.0
    t0: float = 0.0


@dataclass
class CylinderWall:
    """The inside of a cylinder about z of radius ``x``."""
    x0: float = 1.0
    v: float = 0.0
    t0: float = 0.0


class FakeSolve:
    """Radius ramps and a halt rule, as the LAMMPS engine has (pycrush/engine/lammps_solve.py)."""

    # ---- static solves: linear radius ramps and a halt rule, as the LAMMPS engine has
    def start_growth(self, ids, radius_final, duration: float, profile: str = "linear",
                     rebuild_after: float = 0.0) -> None:
        self._profile = profile
        ids = np.asarray(ids, np.int64)
        p = self.particles(ids)
        order = np.argsort(ids)
        self.stop_growth(ids)
        g = self._growth
        g["ids"] = np.concatenate([g["ids"], p.id])
        g["r0"] = np.concatenate([g["r0"], p.radius])
        g["r1"] = np.concatenate([g["r1"], np.asarray(radius_final, float)[order]])
        g["t0"] = np.concatenate([g["t0"], np.full(len(ids), self._time)])
        g["t1"] = np.concatenate([g["t1"], np.full(len(ids), self._time + duration)])

    def stop_growth(self, ids=None) -> None:
        g = self._growth
        keep = np.zeros(len(g["ids"]), bool) if ids is None else \
            ~np.isin(g["ids"], np.asarray(ids, np.int64))
        self._growth = {k: v[keep] for k, v in g.items()}

    def _grow(self) -> None:
        g = self._growth
        if len(g["ids"]):
            u = np.clip((self._time + self._dt - g["t0"]) / np.maximum(g["t1"] - g["t0"], 1e-300), 0, 1)
            f = ramp_fraction(u, self._profile)
            self.set_per_atom(g["ids"], radius=g["r0"] + (g["r1"] - g["r0"]) * f)

    def set_halt(self, ids, ratio_below: float, speed_below: float, every: int) -> None:
        self._halt = dict(ids=np.asarray(ids, np.int64), ratio=ratio_below, speed=speed_below,
                          every=int(every))

    def clear_halt(self) -> None:
        self._halt = None

    # ---- a hold that moves only a neighbourhood (pycrush/engine/lammps_freeze.py)
    def can_freeze(self) -> bool:
        return True

    def freeze_except(self, ids, skin: float | None = None) -> None:
        # (no neighbour lists here: every pair is looked at, so a skin changes nothing)
        self._moving = np.unique(np.asarray(ids, np.int64))
        frozen = ~np.isin(self.a.id, self._moving)
        self.a.velocity[frozen] = 0.0
        self.a.omega[frozen] = 0.0

    def unfreeze(self) -> None:
        self._moving = None

    def frozen_pairs_kept(self) -> float:
        """Share of pairs computed: all of them here (this engine computes every pair, and
        a frozen particle's force is zeroed after it)."""
        return 1.0

    def _zero_frozen(self) -> None:
        """Forces (and so velocities) of frozen particles held at zero, as fix freeze does."""
        if self._moving is not None and len(self.a.id):
            frozen = ~np.isin(self.a.id, self._moving)
            self.a.force[frozen] = 0.0
            self.a.velocity[frozen] = 0.0

    def halt_measure(self) -> tuple[float, float]:
        return self._halt_values()

    def _static(self) -> bool:
        ratio, speed = self._halt_values()
        return ratio < self._halt["ratio"] and speed < self._halt["speed"]

    def _halt_values(self) -> tuple[float, float]:
        h, a = self._halt, self.a
        rows = np.isin(a.id, h["ids"])
        i, j, fn, _ = self._pair_contacts
        touching = fn[rows[i] & rows[j]] if len(i) else np.zeros(0)
        # (as LAMMPS: the scale is every contact of the group, the walls' included)
        walls = [fw[rows[r]] for r, fw, _ in self._wall_contacts.values() if len(r)]
        touching = np.concatenate([np.abs(touching)] + [np.abs(w) for w in walls])
        mean_contact = float(np.mean(touching)) if len(touching) else 0.0
        ratio = float(np.mean(np.linalg.norm(a.force[rows], axis=1))) / (mean_contact + 1e-300)
        free = rows.copy()
        free[i[fn > 0]] = free[j[fn > 0]] = False       # particles without a pair contact
        speed = float(np.max(np.linalg.norm(a.velocity[free], axis=1))) if free.any() else 0.0
        return ratio, speed


class FakeContacts:
    """Forces, the contact table and the walls."""

    # ---- contacts (particle-particle O(N^2): tests use a few hundred at most)
    def _wall_normals(self, name):
        """(signed gap, unit normal from the wall to each particle, normal velocity of the
        wall along that normal) for every particle."""
        w, x = self._wall_geometry[name], self.a.position
        pos, vel = self.wall_position(name), self.wall_velocity(name)
        if isinstance(w, Plane):
            n = np.zeros_like(x)
            n[:, 2] = w.normal
            return w.normal * (x[:, 2] - pos), n, np.full(len(x), vel * w.normal)
        rho = np.hypot(x[:, 0], x[:, 1])
        n = -np.column_stack([x[:, 0], x[:, 1], np.zeros(len(x))]) / np.maximum(rho, 1e-300)[:, None]
        return pos - rho, n, np.full(len(x), -vel)

    def _pairs(self):
        a = self.a
        n = len(a.id)
        if n < 2:
            return np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros((0, 3))
        d = a.position[:, None, :] - a.position[None, :, :]
        dist = np.linalg.norm(d, axis=-1)
        overlap = a.radius[:, None] + a.radius[None, :] - dist
        i, j = np.nonzero(np.triu(overlap > 0, 1))
        return i, j, overlap[i, j], d[i, j] / dist[i, j][:, None]

    def _forces(self) -> np.ndarray:
        """Forces at the current positions and velocities; also the wall contacts of this
        step (what a reader sees until the next step, as with LAMMPS)."""
        a = self.a
        f = np.zeros_like(a.position)
        i, j, overlap, n = self._pairs()
        if len(i):
            vn = np.einsum("ij,ij->i", a.velocity[i] - a.velocity[j], n)
            fn = np.maximum(self.k * overlap - self.c * vn, 0.0)
            np.add.at(f, i, fn[:, None] * n)
            np.add.at(f, j, -fn[:, None] * n)
        self._pair_contacts = (i, j, fn if len(i) else np.zeros(0), n)
        self._wall_contacts = {}
        for name in self._codes:
            gap, n, vw = self._wall_normals(name)
            touch = gap < a.radius
            overlap = a.radius[touch] - gap[touch]
            vn = np.einsum("ij,ij->i", a.velocity[touch], n[touch]) - vw[touch]
            fn = np.maximum(self.k * overlap - self.c * vn, 0.0)
            f[touch] += fn[:, None] * n[touch]
            self._wall_contacts[name] = (np.flatnonzero(touch), fn, n[touch])
        return f

    def _refresh(self) -> None:
        """After particles were created, deleted or moved, recompute the forces first (what
        pycrush's LAMMPS engine does with 'run 0' then)."""
        if self._stale:
            self.a.force = self._forces()
            self._stale = False

    def contacts(self) -> ContactTable:
        """The contacts of the last step (reading changes nothing)."""
        self._refresh()
        a = self.a
        i, j, fn, n = self._pair_contacts
        keep = fn > 0
        d = np.linalg.norm(a.position[i] - a.position[j], axis=1) if len(i) else np.zeros(0)
        overlap = a.radius[i] + a.radius[j] - d
        tables = [ContactTable(a.id[i][keep], a.id[j][keep], fn[keep], n[keep],
                               a.position[i][keep] - n[keep] * (a.radius[i][keep] - 0.5 * overlap[keep])[:, None])]
        for name, (rows, fw, nw) in self._wall_contacts.items():
            keep = fw > 0
            point = a.position[rows][keep] - nw[keep] * a.radius[rows][keep][:, None]
            tables.append(ContactTable(a.id[rows][keep], np.full(keep.sum(), self._codes[name], np.int64),
                                       fw[keep], nw[keep], point))
        return ContactTable.concatenate(tables)

    def local_view(self):
        p = self.particles()
        return p, np.ones(len(p), bool), self.contacts()

    def forces(self, ids) -> np.ndarray:
        keep = np.isin(self.a.id, np.asarray(ids, np.int64))
        return self.a.force[keep][np.argsort(self.a.id[keep])]

    def kinetic_energy(self) -> float:
        return float(0.5 * np.sum(self.a.mass * np.sum(self.a.velocity ** 2, axis=1)))

    def max_contact_force(self) -> float:
        c = self.contacts()
        return float(c.normal_force.max()) if len(c) else 0.0

    # ---- walls
    def walls_near_only(self, margin: float, speed: float) -> bool:
        """Not applied: this engine's walls look at every particle (the same forces)."""
        return False

    def near_walls_share(self) -> float:
        return 1.0

    def define_walls(self, codes: Mapping[str, int]) -> None:
        missing = [w for w in codes if w not in self._wall_geometry]
        if missing:
            raise EngineError(f"no wall {missing[0]} in this fake engine")
        self._codes = dict(codes)
        self._stale = True

    def wall_position(self, name: str) -> float:
        w = self._wall_geometry[name]
        return w.x0 + w.v * (self._time - w.t0)

    def wall_velocity(self, name: str) -> float:
        return self._wall_geometry[name].v

    def set_wall_velocity(self, name: str, velocity: float) -> None:
        w = self._wall_geometry[name]
        w.x0, w.t0, w.v = self.wall_position(name), self._time, float(velocity)

    def wall_force(self, name: str) -> np.ndarray:
        self._refresh()
        rows, fn, n = self._wall_contacts.get(name, (np.zeros(0, int), np.zeros(0), np.zeros((0, 3))))
        return (fn[:, None] * n).sum(axis=0) if len(fn) else np.zeros(3)

    def wall_normal_force(self, name: str) -> float:
        self._refresh()
        return float(self._wall_contacts.get(name, (None, np.zeros(0), None))[1].sum())

    def wall_state(self) -> dict:
        return {n: dict(x0=w.x0, v=w.v, t0=w.t0) for n, w in self._wall_geometry.items() if n in self._codes}

    def set_wall_state(self, state: dict) -> None:
        for n, v in state.items():
            w = self._wall_geometry[n]
            w.x0, w.v, w.t0 = v["x0"], v["v"], v["t0"]
