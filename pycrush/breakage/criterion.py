r"""The F_max breakage criterion of Russell & Wood (2009) with a Hertz contact area.

A particle breaks when one of its contacts carries a normal force F with

    F >= sigma_lim pi a^2,     a = (3 F R* / (4 E*))^(1/3)                (docs/method.md eq. 1)

Since a depends on F, the inequality has a closed form: F^(1/3) >= sigma pi (3 R*/(4 E*))^(2/3),

    F_lim = (9 pi^3 / 16) sigma_lim^3 R*^2 / E*^2,    a_lim / R* = (3 pi sigma_lim / (4 E*)),

and the ratio F / F_lim >= 1 is the criterion. E* is the *grain* modulus that sets the real
contact area (1/E* = 2 (1 - nu^2)/E for like materials), kept separate from the softened DEM
contact stiffness (see docs/breakage.md for why). R* = 1/(1/R + 1/r_other) per contact end:
the other particle's radius, a flat plate (R* = R), or the concave side wall (r_other = -Rc,
R* = R Rc / (Rc - R)); the container supplies the walls' curvature.

With ``area_radius = "particle"`` every contact uses the particle's own radius R instead
(the convention of a grain crushed between platens).

A criterion is a class with ``assess(ends)`` and ``force_floor(particles)`` (a lower bound
of the limit force of every particle that may break, for the pre-screen): a new criterion
is a new class here, registered in :data:`CRITERIA`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mechanics import effective_modulus, effective_radius  # noqa: F401 - re-exported
from ..state import ContactEnds, ParticleState

AREA_RADIUS = ("contact", "particle")


def hertz_contact_radius(force, r_star, e_star):
    """a = (3 F R* / (4 E*))^(1/3)  [m]."""
    return (3.0 * np.asarray(force) * r_star / (4.0 * e_star)) ** (1.0 / 3.0)


def limit_force(strength, r_star, e_star):
    """F_lim = (9 pi^3/16) sigma^3 R*^2 / E*^2 [N]: the force at which F = sigma pi a(F)^2."""
    return 9.0 * np.pi ** 3 / 16.0 * np.asarray(strength) ** 3 * np.asarray(r_star) ** 2 / e_star ** 2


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

    @classmethod
    def empty(cls) -> "Assessment":
        z = np.zeros(0)
        return cls(np.zeros(0, np.int64), z, z, z, np.zeros(0, np.int64), np.zeros(0, bool))


def worst_per_particle(pid, ratio) -> np.ndarray:
    """Row of each particle's largest ratio (one row per distinct pid, sorted by pid; of rows
    with equal largest ratios, the last).

    Particle ids are small integers, so the maxima go into an array indexed by id: 2 ms for
    the 100,000 contact ends of a 21,000-particle specimen, against 25 ms for the sort by
    (pid, ratio) that gives the same rows (kept for ids spread too thinly, and for NaN)."""
    pid, ratio = np.asarray(pid, np.int64), np.asarray(ratio, float)
    if len(pid) == 0:
        return np.zeros(0, np.int64)
    lo = int(pid.min())
    span = int(pid.max()) - lo + 1
    if span > 8 * len(pid) + 1_000_000 or np.isnan(ratio).any():
        order = np.lexsort((ratio, pid))
        last = np.r_[pid[order][1:] != pid[order][:-1], True]
        return order[last]
    k = pid - lo
    best = np.full(span, -np.inf)
    np.maximum.at(best, k, ratio)
    rows = np.nonzero(ratio == best[k])[0]
    last = np.full(span, -1, np.int64)
    np.maximum.at(last, k[rows], rows)
    return last[last >= 0]


class RussellWood:
    """F >= sigma_lim(d) pi a^2 with a Hertz contact radius (Russell & Wood 2009).

    Parameters
    ----------
    e_star : grain modulus E* in the contact area [Pa].
    d_limit : comminution limit: smaller particles never break [m].
    area_radius : "particle" (R of the particle at every contact) or "contact" (R*).
    """
    name = "russell_wood"

    def __init__(self, e_star: float, d_limit: float, area_radius: str = "particle"):
        if area_radius not in AREA_RADIUS:
            raise ValueError(f"area_radius must be one of {AREA_RADIUS}")
        self.e_star, self.d_limit, self.area_radius = e_star, d_limit, area_radius

    def r_star(self, r_particle, r_other):
        r = np.asarray(r_particle, float)
        return r.copy() if self.area_radius == "particle" else effective_radius(r, r_other)

    def assess(self, ends: ContactEnds, ignore: np.ndarray | None = None) -> Assessment:
        """Evaluate the criterion on contact ends (pycrush.state.contact_ends).

        Rows of particles that may not break (growing fragments, d < d_limit) are assessed
        and flagged not eligible; ``ignore`` (per end) drops contacts from F_max.
        """
        if ignore is not None and np.any(ignore):
            keep = ~np.asarray(ignore, bool)
            ends = ContactEnds(**{k: v[keep] for k, v in ends.__dict__.items()})
        if len(ends) == 0:
            return Assessment.empty()
        force = np.maximum(np.asarray(ends.force, float), 0.0)
        strength = np.asarray(ends.strength, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            f_lim = np.where(strength > 0, limit_force(strength, self.r_star(ends.r_particle, ends.r_other),
                                                       self.e_star), np.inf)
            ratio = np.where(np.isfinite(f_lim), force / f_lim, 0.0)
        sel = worst_per_particle(ends.pid, ratio)
        eligible = (np.asarray(ends.growing)[sel] == 0) & \
            (2.0 * np.asarray(ends.r_particle)[sel] >= self.d_limit)
        return Assessment(np.asarray(ends.pid, np.int64)[sel], ratio[sel], force[sel], f_lim[sel],
                          np.asarray(ends.other)[sel], eligible)

    def force_floor(self, particles: ParticleState) -> float:
        """A lower bound of F_lim over every particle that may break [N]: no contact force
        below it can break anything (the pre-screen). Any contact's R* is >= R r_min /
        (R + r_min) with the smallest partner (plates give R, the concave side wall more)."""
        p = particles
        ok = (p.growing == 0) & (2 * p.radius >= self.d_limit) & (p.strength > 0)
        if not ok.any():
            return np.inf
        r = p.radius[ok]
        if self.area_radius == "contact":
            r = r * p.radius.min() / (r + p.radius.min())
        return float(np.min(limit_force(p.strength[ok], r, self.e_star)))


CRITERIA = {"russell_wood": RussellWood}
