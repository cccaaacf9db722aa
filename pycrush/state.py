"""Numpy-only containers for particles and contacts (SI units), shared by engine and analysis.

Wall contacts are rows of :class:`ContactTable` whose ``id2`` is a negative wall code
(:data:`WALL_CODES`), so every measurement sees particle-particle and particle-wall
contacts through one table.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: id2 of a contact with a wall.
WALL_BOTTOM, WALL_TOP, WALL_SIDE = -1, -2, -3
WALL_CODES = {"bottom": WALL_BOTTOM, "top": WALL_TOP, "side": WALL_SIDE}
WALL_NAMES = {v: k for k, v in WALL_CODES.items()}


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

    def __len__(self) -> int:
        return len(self.id)

    @property
    def volume(self) -> np.ndarray:
        return 4.0 / 3.0 * np.pi * self.radius ** 3

    def sorted(self) -> "ParticleState":
        order = np.argsort(self.id, kind="stable")
        return ParticleState(**{k: v[order] for k, v in self.__dict__.items()})


@dataclass
class ContactTable:
    """Contacts with a positive normal force.

    Attributes
    ----------
    id1 : (M,) int64        particle id
    id2 : (M,) int64        other particle id, or a negative wall code (WALL_CODES)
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

    @property
    def is_wall(self) -> np.ndarray:
        return self.id2 < 0
