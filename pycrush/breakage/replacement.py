r"""Replacement planning: parents -> fragments (pure numpy).

Mass is conserved exactly: fragment j of a parent of mass M gets
m_j = M r_j^3 / sum_k r_k^3, so the fragments' masses add up to M to round-off, and the
final radii s r_j R (s = phi^(-1/3)) give exactly the parent's volume. Fragments are
created at their inscribed radii r_j R (no mutual overlap) and carry their final mass
from the start, so mass and momentum are conserved at every step, not only after the ramp.

Velocity: every fragment starts with the parent's linear velocity (linear momentum is
conserved exactly) and the parent's angular velocity (its spin). The orbital term
omega x (x_j - X) of a rigid rotation is left out: under quasi-static loading it is
negligible, and adding it would not conserve angular momentum either, since the
fragments' moment of inertia differs from the parent's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fragments import FragmentConfiguration, place_fragments


@dataclass
class ReplacementPlan:
    parent_id: np.ndarray           # (n,)
    ids: np.ndarray                 # (n*m,) new atom ids
    position: np.ndarray            # (n*m, 3)
    radius_start: np.ndarray        # (n*m,) inscribed radii
    radius_final: np.ndarray        # (n*m,) s x inscribed
    mass: np.ndarray                # (n*m,)
    velocity: np.ndarray            # (n*m, 3)
    omega: np.ndarray               # (n*m, 3)
    generation: np.ndarray          # (n*m,)
    parent_of: np.ndarray           # (n*m,) parent id of each fragment


def plan_replacement(config: FragmentConfiguration, parent_id, position, radius, mass,
                     velocity, omega, generation, next_id: int,
                     rng: np.random.Generator) -> ReplacementPlan:
    """Fragments of every parent, each parent with its own random orientation.

    New ids are next_id, next_id + 1, ... in parent order (deterministic, so every MPI rank
    computes the same plan from the same inputs).
    """
    parent_id = np.asarray(parent_id, np.int64)
    n, m = len(parent_id), config.count
    centres, r_start, idx = place_fragments(config, position, radius, rng)
    weights = config.radii ** 3 / np.sum(config.radii ** 3)
    frag_mass = (np.asarray(mass, float)[:, None] * weights[None, :]).reshape(n * m)
    return ReplacementPlan(
        parent_id=parent_id,
        ids=np.arange(next_id, next_id + n * m, dtype=np.int64),
        position=centres, radius_start=r_start,
        radius_final=r_start * config.expansion_factor, mass=frag_mass,
        velocity=np.asarray(velocity, float)[idx], omega=np.asarray(omega, float)[idx],
        generation=np.asarray(generation, np.int64)[idx] + 1, parent_of=parent_id[idx])


def ramp_radius(radius_start, radius_final, age, duration):
    """Linear radius ramp-up: r(t) = r0 + (r1 - r0) min(1, t / T) (age and T in one unit)."""
    f = np.clip(np.asarray(age, float) / duration, 0.0, 1.0)
    return radius_start + (radius_final - radius_start) * f


CLEAR_FLOOR = 1e-3    # a contraction never below this (a centre inside a neighbour)
ROOM_SEARCH_BELOW = 0.5   # contractions about the centre below this are searched for more room


def clear_of_neighbours(centre, parent_id, radius, ids, positions, radii) -> np.ndarray:
    """Contraction factor k <= 1 per parent so that the sphere of radius k R about ``centre``
    touches no other particle: k = min(1, min_j (|centre - x_j| - r_j) / R) over every
    particle j but the parent itself (``ids``, ``positions``, ``radii``: all particles; a
    parent breaking in the same batch counts with its whole sphere, so two neighbouring
    parents' fragments cannot overlap either).

    Why: a loaded parent overlaps each neighbour by its contact's delta, and with the
    softened DEM contact at the forces of the criterion delta is 10-40 % of R (a grain at
    1,200 N between like grains: 0.39 mm of 1 mm). Fragments of the pattern that lie in that
    overlap would start deep inside the neighbour; 45-fragment pieces there are smaller than
    delta, and were shot out at 20-37 m/s, which lost a particle from a paper-scale run."""
    centre = np.atleast_2d(np.asarray(centre, float))
    parent_id = np.asarray(parent_id, np.int64)
    radius = np.asarray(radius, float)
    ids = np.asarray(ids, np.int64)
    positions = np.asarray(positions, float).reshape(-1, 3)
    radii = np.asarray(radii, float)
    k = np.ones(len(parent_id))
    for n, (c, pid, r) in enumerate(zip(centre, parent_id, radius)):
        gap = np.linalg.norm(positions - c, axis=1) - radii
        gap = gap[ids != pid]
        if len(gap):
            k[n] = np.clip(gap.min() / r, CLEAR_FLOOR, 1.0)
    return k


def _room(c, centre, radius, near_x, near_r, clearance) -> float:
    """Radius of the largest sphere about ``c`` inside the parent (``centre``, ``radius``),
    clear of the particles ``near_x``, ``near_r`` and of the walls (``clearance``)."""
    u = c - centre
    room = radius - math.sqrt(u @ u)
    if len(near_r):
        v = near_x - c
        room = min(room, float((np.sqrt(np.einsum("ij,ij->i", v, v)) - near_r).min()))
    return min(room, float(clearance(c[None, :])[0]))


def largest_clear_sphere(centre, parent_id, radius, start, k_start, ids, positions, radii,
                         clearance) -> tuple[np.ndarray, np.ndarray]:
    """The largest sphere inside each parent that touches no other particle and no wall, as
    (its centre, its radius / R), for every parent whose sphere given as ``start``,
    ``k_start`` (the container's ``fit_inside`` contracted by :func:`clear_of_neighbours`)
    is below ``ROOM_SEARCH_BELOW`` of its radius; never smaller than that sphere.

    Why: :func:`clear_of_neighbours` contracts the pattern about a fixed centre, so a parent
    pressed deep into one neighbour got a pattern as small as its gap to it. At paper scale a
    354 um fragment pressed 1.08 of its radius into a 2.3 mm grain (its centre inside it) had
    its four fragments started at 0.16 um, 1/1,100 of their final radius; with the inertia of
    such a sphere (I ~ m r^2 at the mass of the final size) their sibling contacts spun them
    to 5e7 rad/s within the hold's first run (docs/paper-scale.md, twenty-second session). The
    room inside the parent lies away from the intruder: moving the centre away from the
    deepest one by (R - gap) / 2 gives R' = (R + gap) / 2 (exact with one intruder; 0.46 R
    there), and a Nelder-Mead search from the best start refines it among several. Only
    parents with less than half their radius are searched: there the start is at least
    1.5x smaller than the room (one intruder), while a parent 0.2 R into a neighbour, the
    common case, would gain 0.9 against 0.8 R at a shift of its fragments' centre by 0.1 R
    and about 4 ms of Python.
    ``clearance(points)``: distance of points from the walls, inside positive
    (``Container.clearance()``).
    Deterministic: every MPI rank computes the same from the same particles."""
    from scipy.optimize import minimize
    centre = np.atleast_2d(np.asarray(centre, float))
    start = np.atleast_2d(np.asarray(start, float)).copy()
    radius = np.asarray(radius, float)
    k = np.asarray(k_start, float).copy()
    ids = np.asarray(ids, np.int64)
    positions = np.asarray(positions, float).reshape(-1, 3)
    radii = np.asarray(radii, float)
    for n, (c0, pid, r) in enumerate(zip(centre, np.asarray(parent_id, np.int64), radius)):
        if k[n] >= ROOM_SEARCH_BELOW:
            continue
        gap = np.linalg.norm(positions - c0, axis=1) - radii
        # only particles closer than 2R to the centre can bound a sphere inside the parent
        near = (ids != pid) & (gap < 2.0 * r)
        x, rr, g = positions[near], radii[near], gap[near]
        best_c, best = start[n], k[n] * r
        candidates = []
        if len(g):
            j = int(np.argmin(g))
            d = np.linalg.norm(c0 - x[j])
            if d > 0:
                candidates.append(c0 + 0.5 * (r - g[j]) * (c0 - x[j]) / d)
        for c in candidates:
            room = _room(c, c0, r, x, rr, clearance)
            if room > best:
                best_c, best = c, room
        scale = 0.1 * r
        simplex = best_c + np.vstack([np.zeros(3), scale * np.eye(3)])
        res = minimize(lambda c: -_room(c, c0, r, x, rr, clearance), best_c,
                       method="Nelder-Mead",
                       options=dict(initial_simplex=simplex, xatol=1e-4 * r, fatol=1e-5 * r,
                                    maxiter=600))
        if -res.fun > best:
            best_c, best = np.asarray(res.x, float), float(-res.fun)
        start[n], k[n] = best_c, np.clip(best / r, CLEAR_FLOOR, 1.0)
    return start, k


def contract_fragments(plan: ReplacementPlan, parent_centre, new_centre, k) -> np.ndarray:
    """Move each parent's fragments into its contracted sphere (in place); returns the mask
    of fragments whose parent was contracted. ``new_centre``, ``k``: the container's
    ``fit_inside`` of the parents (pycrush.protocols.container)."""
    parent_centre = np.asarray(parent_centre, float)
    order = {int(p): n for n, p in enumerate(plan.parent_id)}
    idx = np.array([order[int(p)] for p in plan.parent_of])
    kk = np.asarray(k)[idx]
    plan.position = new_centre[idx] + kk[:, None] * (plan.position - parent_centre[idx])
    plan.radius_start = plan.radius_start * kk
    return kk < 1.0
