"""Containers: the walls around a specimen, seen through the engine by wall name.

A container owns its walls' names and contact codes, their radii of curvature (for the
Hertz radius R* of a wall contact), the stresses and the power the walls apply, the
containment check, and where a broken grain's fragments may go ("fit inside").
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from ..state import WALL_BOTTOM, WALL_SIDE, WALL_TOP


class Container(Protocol):
    walls: dict[str, int]

    def wall_curvature(self) -> dict[int, float]: ...
    def stresses(self) -> dict[str, float]: ...
    def power(self) -> float: ...
    def outside(self, positions: np.ndarray) -> np.ndarray: ...
    def describe_position(self, position: np.ndarray) -> str: ...
    def touching_inside(self, positions: np.ndarray, radii: np.ndarray) -> np.ndarray: ...
    def fit_inside(self, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...
    def clearance(self): ...


class Cylinder:
    """A cylinder about z between two plates: walls ``bottom`` and ``top`` (position = the
    plate's height z) and ``side`` (position = its radius), all moved by the engine.

    Stresses are compressive-positive: plates sigma = F_z / (pi R^2), side wall
    sigma_r = sum of normal forces / (2 pi R h).
    """
    walls = {"bottom": WALL_BOTTOM, "top": WALL_TOP, "side": WALL_SIDE}

    def __init__(self, engine):
        self.engine = engine

    @staticmethod
    def template_values(positions: dict[str, float]) -> dict[str, float]:
        """Values of walls.lmp for walls at ``positions`` (name -> position)."""
        return dict(cylinder_radius=positions["side"], zbot0=positions["bottom"],
                    ztop0=positions["top"])

    # ---- geometry
    @property
    def radius(self) -> float:
        return self.engine.wall_position("side")

    @property
    def z_bottom(self) -> float:
        return self.engine.wall_position("bottom")

    @property
    def z_top(self) -> float:
        return self.engine.wall_position("top")

    @property
    def height(self) -> float:
        return self.z_top - self.z_bottom

    @property
    def area(self) -> float:
        return math.pi * self.radius ** 2

    @property
    def volume(self) -> float:
        return self.area * self.height

    def wall_curvature(self) -> dict[int, float]:
        """Radius of curvature of each wall seen from inside: plates flat (inf), the side
        wall concave (-R), so a contact's R* = 1/(1/r - 1/R) (pycrush.mechanics)."""
        return {WALL_BOTTOM: math.inf, WALL_TOP: math.inf, WALL_SIDE: -self.radius}

    # ---- loads
    def plate_stresses(self) -> tuple[float, float]:
        """Compressive stress on the (bottom, top) plate [Pa] from the last step."""
        e, area = self.engine, self.area
        return float(e.wall_force("bottom")[2]) / area, float(-e.wall_force("top")[2]) / area

    def side_stress(self) -> float:
        return self.engine.wall_normal_force("side") / (2 * math.pi * self.radius * self.height)

    def stresses(self) -> dict[str, float]:
        bottom, top = self.plate_stresses()
        return dict(bottom=bottom, top=top, vertical=0.5 * (bottom + top), side=self.side_stress())

    def power(self) -> float:
        """Power of the walls on the specimen [W]: each wall's compressive force times its
        inward speed (plates towards each other, side wall shrinking)."""
        e = self.engine
        fb, ft = (s * self.area for s in self.plate_stresses())
        p = fb * e.wall_velocity("bottom") - ft * e.wall_velocity("top")
        p -= e.wall_normal_force("side") * e.wall_velocity("side")
        return float(p)

    # ---- containment
    def outside(self, positions: np.ndarray) -> np.ndarray:
        x = np.asarray(positions, float).reshape(-1, 3)
        rho = np.hypot(x[:, 0], x[:, 1])
        return (rho > self.radius) | (x[:, 2] < self.z_bottom) | (x[:, 2] > self.z_top)

    def touching_inside(self, positions, radii) -> np.ndarray:
        """The nearest positions at which spheres of ``radii`` touch the container from inside
        (a centre beyond the side wall comes back to radius R - r at its angle, one beyond a
        plate to r from it); centres already that far inside stay where they are."""
        x = np.array(positions, float).reshape(-1, 3)
        r = np.asarray(radii, float)
        rho = np.hypot(x[:, 0], x[:, 1])
        room = np.maximum(self.radius - r, 0.0)
        scale = np.where(rho > room, room / np.where(rho > 0, rho, 1.0), 1.0)
        x[:, :2] *= scale[:, None]
        x[:, 2] = np.clip(x[:, 2], self.z_bottom + r, np.maximum(self.z_top - r, self.z_bottom + r))
        return x

    def clearance(self):
        """A function of points: each one's distance from the nearest wall (positive inside),
        the walls where they are now (read once: a search calls it hundreds of times)."""
        radius, bottom, top = self.radius, self.z_bottom, self.z_top

        def distance(points) -> np.ndarray:
            x = np.asarray(points, float).reshape(-1, 3)
            return np.minimum.reduce([radius - np.hypot(x[:, 0], x[:, 1]),
                                      x[:, 2] - bottom, top - x[:, 2]])
        return distance

    def describe_position(self, position: np.ndarray) -> str:
        x = np.asarray(position, float)
        return (f"centre at r = {math.hypot(x[0], x[1]) * 1e3:.3f} mm, z = {x[2] * 1e3:.3f} mm; "
                f"cylinder radius {self.radius * 1e3:.4g} mm, plates at {self.z_bottom * 1e3:.3f} "
                f"and {self.z_top * 1e3:.3f} mm")

    def fit_inside(self, centres, radii) -> tuple[np.ndarray, np.ndarray]:
        """For each parent pressed into a wall: the largest sphere inside both the parent and
        the container, as (new centre, contraction factor k <= 1).

        A parent pressed into a wall overlaps it by delta; its fragments near that wall would
        start inside the wall, where a region wall exerts no force if the centre is beyond
        it (they escape), and moving single fragments inwards pushes them into their
        neighbours (on a grain crushed between the plates that gave the fragments ~10x the
        growth work as kinetic energy). Contracting the whole pattern by k about the new
        centre keeps every fragment clear of its neighbours and of the walls. Parents clear
        of every wall keep k = 1.

        Per parent: along z the admissible range is [max(z - R, z_bottom), min(z + R,
        z_top)], radially [rho - R, min(rho + R, cylinder radius)]; the new centre is at the
        middle of both, and R' = min(half of each range, R - |shift|) (the last keeps it
        inside the parent).
        """
        c = np.atleast_2d(np.asarray(centres, float))
        r = np.asarray(radii, float)
        rho = np.hypot(c[:, 0], c[:, 1])
        lo = np.maximum(c[:, 2] - r, self.z_bottom)
        hi = np.minimum(c[:, 2] + r, self.z_top)
        outer = np.minimum(rho + r, self.radius)
        dz = 0.5 * (lo + hi) - c[:, 2]
        drho = 0.5 * ((rho - r) + outer) - rho
        r_new = np.minimum.reduce([0.5 * (hi - lo), 0.5 * (outer - (rho - r)), r - np.hypot(dz, drho)])
        k = np.clip(r_new / r, 0.0, 1.0)
        unit = np.where(rho[:, None] > 0, c[:, :2] / np.where(rho > 0, rho, 1.0)[:, None], 0.0)
        new = c.copy()
        new[:, :2] += drho[:, None] * unit
        new[:, 2] += dz
        inside = k >= 1.0 - 1e-12          # (a free parent's range halves to R less round-off)
        new[inside], k[inside] = c[inside], 1.0
        return new, k
