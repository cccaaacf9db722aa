r"""The F_max breakage criterion of Russell & Wood (2009) with a Hertz contact area.

A particle breaks when one of its contacts carries a normal force F with

    F >= sigma_lim pi a^2,     a = (3 F R* / (4 E*))^(1/3)                (docs/method.md eq. 1)

Since a depends on F, the inequality has a closed form: F^(1/3) >= sigma pi (3 R*/(4 E*))^(2/3),

    F_lim = (9 pi^3 / 16) sigma_lim^3 R*^2 / E*^2,    a_lim / R* = (3 pi sigma_lim / (4 E*)),

and the ratio F / F_lim >= 1 is the criterion. E* is the *grain* modulus that sets the real
contact area (1/E* = 2 (1 - nu^2)/E for like materials), kept separate from the softened DEM
contact stiffness (see docs/breakage.md for why). R* per contact:

- particle-particle: R1 R2 / (R1 + R2)
- flat plate:        R
- side wall (concave, radius Rc, the particle inside): 1/R* = 1/R - 1/Rc, R* = R Rc / (Rc - R)

With ``area_radius = "particle"`` every contact uses the particle's own radius R instead
(the convention of a grain crushed between platens).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..state import WALL_SIDE

AREA_RADIUS = ("contact", "particle")


def effective_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """E* for two bodies of the same material: E / (2 (1 - nu^2))  [Pa]."""
    return youngs_modulus / (2.0 * (1.0 - poisson_ratio ** 2))


def hertz_contact_radius(force, r_star, e_star):
    """a = (3 F R* / (4 E*))^(1/3)  [m]."""
    return (3.0 * np.asarray(force) * r_star / (4.0 * e_star)) ** (1.0 / 3.0)


def limit_force(strength, r_star, e_star):
    """F_lim = (9 pi^3/16) sigma^3 R*^2 / E*^2 [N]: the force at which F = sigma pi a(F)^2."""
    return 9.0 * np.pi ** 3 / 16.0 * np.asarray(strength) ** 3 * np.asarray(r_star) ** 2 / e_star ** 2


def effective_radius(r_particle, r_other, other_id, cylinder_radius: float,
                     area_radius: str = "contact"):
    """R* of each contact seen from the particle of radius ``r_particle``.

    r_other is ignored for walls (other_id < 0): plates give R, the side wall R Rc/(Rc - R).
    """
    r = np.asarray(r_particle, float)
    if area_radius == "particle":
        return r.copy()
    if area_radius != "contact":
        raise ValueError(f"area_radius must be one of {AREA_RADIUS}")
    other_id = np.asarray(other_id)
    ro = np.asarray(r_other, float)
    out = np.where(other_id >= 0, r * ro / np.where(other_id >= 0, r + ro, 1.0), r)
    side = other_id == WALL_SIDE
    out = np.where(side, r * cylinder_radius / (cylinder_radius - r), out)
    return out


@dataclass
class Assessment:
    """Per particle: its worst contact. Arrays of length n (unique particle ids, sorted)."""
    id: np.ndarray
    ratio: np.ndarray          # F / F_lim of the worst contact
    force: np.ndarray          # F of that contact [N]
    force_limit: np.ndarray    # F_lim of that contact [N]
    other: np.ndarray          # other particle id, or wall code (< 0)
    eligible: np.ndarray       # may break (not growing, d >= d_limit)

    @property
    def breaking(self) -> np.ndarray:
        return self.eligible & (self.ratio >= 1.0)


def assess(pid, other, force, r_particle, r_other, strength, growing, *,
           e_star: float, cylinder_radius: float, d_limit: float,
           area_radius: str = "contact") -> Assessment:
    """Evaluate the criterion on contact *ends*: one row per (particle, contact).

    A particle-particle contact enters twice (once from each side, each with its own
    strength and R*); a wall contact once. Rows of particles that may not break (growing
    fragments, d < d_limit) are still assessed, and flagged not eligible.

    Parameters
    ----------
    pid, other : (k,) ids of the particle and of the other body (wall code if < 0)
    force : (k,) normal force [N] (negative values count as 0)
    r_particle, r_other : (k,) radii [m] (r_other unused for walls)
    strength : (k,) strength of the particle [Pa]; growing : (k,) 1 while growing
    """
    pid = np.asarray(pid, np.int64)
    if len(pid) == 0:
        z = np.zeros(0)
        return Assessment(np.zeros(0, np.int64), z, z, z, np.zeros(0, np.int64), np.zeros(0, bool))
    force = np.maximum(np.asarray(force, float), 0.0)
    r_star = effective_radius(r_particle, r_other, other, cylinder_radius, area_radius)
    strength = np.asarray(strength, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        f_lim = np.where(strength > 0, limit_force(strength, r_star, e_star), np.inf)
        ratio = np.where(np.isfinite(f_lim), force / f_lim, 0.0)
    # worst row per particle: sort by (pid, ratio) and keep the last of each pid
    order = np.lexsort((ratio, pid))
    last = np.r_[pid[order][1:] != pid[order][:-1], True]
    sel = order[last]
    eligible = (np.asarray(growing)[sel] == 0) & (2.0 * np.asarray(r_particle)[sel] >= d_limit)
    return Assessment(pid[sel], ratio[sel], force[sel], f_lim[sel], np.asarray(other)[sel], eligible)
