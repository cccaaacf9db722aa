"""Numpy-only containers for particles and contacts (SI units), shared by engine and analysis.

Wall contacts are rows of :class:`ContactTable` whose ``id2`` is a negative wall code, so
every measurement sees particle-particle and particle-wall contacts through one table. The
codes are the data model's (they are written into every contact file): a container names
its walls with them.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Mapping

import numpy as np

#: id2 of a contact with a wall (contact files, event logs).
WALL_BOTTOM, WALL_TOP, WALL_SIDE = -1, -2, -3

#: Per-atom values pycrush keeps besides position, velocity, radius and mass: field of
#: :class:`ParticleState` -> (LAMMPS per-atom name, dtype). The engine reads and writes
#: exactly these; templates/state.lmp declares them (fix property/atom).
PARTICLE_PROPERTIES: dict[str, tuple[str, type]] = {
    "generation": ("i_generation", np.int64),
    "parent": ("i_parent", np.int64),
    "strength": ("d_strength", np.float64),
    "growing": ("i_growing", np.int64),
    # the physical mass where the inertial mass (LAMMPS' rmass) is scaled for a stable step
    # ([numerics].mass_scaling_fraction); 0 where they are the same
    "true_mass": ("d_true_mass", np.float64),
}


def positions_in_sorted(sorted_ids: np.ndarray, values: np.ndarray,
                        cache: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Where each of ``values`` is in the sorted, unique ``sorted_ids``, and whether it is
    there (where not, the position is 0). Ids are dense integers (LAMMPS atom ids), so a
    table id -> position answers a contact table's 40,000 lookups in a tenth of what binary
    searches take (1 ms each at 13,000 particles, 4 % of a region hold's wall time); few
    values, or ids spread far wider than their number, take the binary search. ``cache``: a
    dict to keep the table in, for ids that do not change."""
    values = np.asarray(values, np.int64)
    n = len(sorted_ids)
    if n == 0 or len(values) == 0:
        return np.zeros(len(values), np.int64), np.zeros(len(values), bool)
    lo, hi = int(sorted_ids[0]), int(sorted_ids[-1])
    if len(values) < 64 or hi - lo >= 4 * n + 4096:
        k = np.minimum(np.searchsorted(sorted_ids, values), n - 1)
        found = sorted_ids[k] == values
        return np.where(found, k, 0), found
    table = cache.get("_row_table") if cache is not None else None
    if table is None or table[0] is not sorted_ids:
        rows = np.full(hi - lo + 1, -1, np.int64)
        rows[sorted_ids - lo] = np.arange(n)
        table = (sorted_ids, rows)
        if cache is not None:
            cache["_row_table"] = table
    rows = table[1]
    at = values - lo
    inside = (at >= 0) & (at < len(rows))
    k = np.where(inside, rows[np.where(inside, at, 0)], -1)
    found = k >= 0
    return np.where(found, k, 0), found


@dataclass
class ParticleState:
    """Per-particle arrays, sorted by id.

    Attributes
    ----------
    id : (N,) int64
    position, velocity, omega : (N, 3) float64   [m], [m/s], [rad/s]
    radius, mass : (N,) float64                  [m], [kg]
    generation, parent, growing : (N,) int64     breakage generation (0 = original), parent id
                                                 (0 = none), 1 while a fragment still grows
    strength : (N,) float64                      [Pa] (0 where not assigned)
    true_mass : (N,) float64                     [kg] the physical mass where ``mass`` (the
                                                 inertial one) is scaled, else 0: use
                                                 :attr:`physical_mass`
    """
    id: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    generation: np.ndarray
    parent: np.ndarray
    strength: np.ndarray
    growing: np.ndarray
    true_mass: np.ndarray | None = None

    def __post_init__(self):
        if self.true_mass is None:
            self.true_mass = np.zeros(len(self.id))

    def __len__(self) -> int:
        return len(self.id)

    @property
    def physical_mass(self) -> np.ndarray:
        """The particles' physical masses [kg] (what gradations, void ratio and mass
        conservation use); ``mass`` is the inertial one LAMMPS integrates with."""
        return np.where(self.true_mass > 0, self.true_mass, self.mass)

    @property
    def volume(self) -> np.ndarray:
        return 4.0 / 3.0 * np.pi * self.radius ** 3

    def sorted(self) -> "ParticleState":
        order = np.argsort(self.id, kind="stable")
        return self.take(order)

    def take(self, rows) -> "ParticleState":
        """The particles at ``rows`` (indices or a boolean mask), every field alike."""
        return ParticleState(**{f.name: getattr(self, f.name)[rows] for f in fields(self)})

    def rows(self, ids) -> np.ndarray:
        """Row of each id (ids must all be present; the state is sorted by id)."""
        ids = np.asarray(ids, np.int64)
        # (a read-only state, the engine's shared read, keeps its id -> row table)
        cache = None if self.id.flags.writeable else self.__dict__
        k, found = positions_in_sorted(self.id, ids, cache)
        if not found.all():
            raise KeyError(f"particle id {int(ids[~found][0])} is not in this particle state")
        return k

    @classmethod
    def empty(cls) -> "ParticleState":
        z3, z = np.zeros((0, 3)), np.zeros(0)
        zi = np.zeros(0, np.int64)
        return cls(zi, z3, z3.copy(), z3.copy(), z, z.copy(), zi, zi.copy(), z.copy(), zi.copy())


@dataclass
class ContactTable:
    """Contacts with a positive normal force.

    Attributes
    ----------
    id1 : (M,) int64        particle id
    id2 : (M,) int64        other particle id, or a negative wall code
    normal_force : (M,) float64   [N], >= 0 (compressive)
    normal : (M, 3) float64       unit normal pointing from the other body to particle id1
    point : (M, 3) float64        contact point [m] (middle of the overlap); the branch vector
                                  of a particle is ``point - centre``
    """
    id1: np.ndarray
    id2: np.ndarray
    normal_force: np.ndarray
    normal: np.ndarray
    point: np.ndarray

    def __len__(self) -> int:
        return len(self.id1)

    FIELDS = ("id1", "id2", "normal_force", "normal", "point")

    @classmethod
    def empty(cls) -> "ContactTable":
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0),
                   np.zeros((0, 3)), np.zeros((0, 3)))

    @classmethod
    def concatenate(cls, tables: list["ContactTable"]) -> "ContactTable":
        tables = [t for t in tables if len(t)]
        if not tables:
            return cls.empty()
        return cls(*(np.concatenate([getattr(t, k) for t in tables])
                     for k in cls.FIELDS))


@dataclass
class ContactEnds:
    """Contacts seen from each particle: one row per (particle, contact).

    A particle-particle contact gives two rows (one from each side, each with its own radius,
    strength and partner), a wall contact one. ``r_other`` is the partner's radius of
    curvature [m]: the other particle's radius, ``inf`` for a flat wall, ``-Rc`` for the
    concave inside of a cylinder of radius Rc, so that R* = 1 / (1/R + 1/r_other) for all.
    ``owned``: the particle belongs to this MPI rank (sums over ranks count each end once).
    """
    pid: np.ndarray
    other: np.ndarray
    force: np.ndarray
    r_particle: np.ndarray
    r_other: np.ndarray
    strength: np.ndarray
    growing: np.ndarray
    parent: np.ndarray
    parent_other: np.ndarray
    owned: np.ndarray

    def __len__(self) -> int:
        return len(self.pid)


def contact_ends(contacts: ContactTable, particles: ParticleState,
                 wall_curvature: Mapping[int, float], owned: np.ndarray | None = None) -> ContactEnds:
    """Both ends of every contact, with what the breakage criterion needs of each particle.

    ``particles`` must hold every id that appears in ``contacts`` (a rank's own and ghost
    atoms, or everything); ``wall_curvature`` maps each wall code to its radius of curvature
    seen from inside (``inf`` flat, ``-Rc`` concave); ``owned`` (per row of ``particles``):
    which particles this rank owns (default all).
    """
    pair = contacts.id2 >= 0
    k1 = particles.rows(contacts.id1)
    k2 = particles.rows(contacts.id2[pair])
    own = np.ones(len(particles), bool) if owned is None else np.asarray(owned, bool)
    walls = contacts.id2[~pair]
    unknown = set(np.unique(walls).tolist()) - set(wall_curvature)
    if unknown:
        raise KeyError(f"contact with wall code {sorted(unknown)[0]}, which the container does not name")
    r_wall = np.array([wall_curvature[int(c)] for c in walls], float)
    ka = np.concatenate([k1[pair], k2, k1[~pair]])
    other = np.concatenate([contacts.id2[pair], contacts.id1[pair], walls])
    r_other = np.concatenate([particles.radius[k2], particles.radius[k1[pair]], r_wall])
    parent_other = np.concatenate([particles.parent[k2], particles.parent[k1[pair]],
                                   np.zeros(len(walls), np.int64)])
    force = np.concatenate([contacts.normal_force[pair], contacts.normal_force[pair],
                            contacts.normal_force[~pair]])
    return ContactEnds(pid=particles.id[ka], other=other.astype(np.int64), force=force,
                       r_particle=particles.radius[ka], r_other=r_other,
                       strength=particles.strength[ka], growing=particles.growing[ka],
                       parent=particles.parent[ka], parent_other=parent_other, owned=own[ka])
