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


def ramp_radius(radius_start, radius_final, age_steps, ramp_steps: int):
    """Linear radius ramp-up: r(t) = r0 + (r1 - r0) min(1, t / T)."""
    f = np.clip(np.asarray(age_steps, float) / ramp_steps, 0.0, 1.0)
    return radius_start + (radius_final - radius_start) * f


def confine_to_cylinder(position, radius, cylinder_radius: float, z_bottom: float, z_top: float):
    """Move fragment centres inside the container so that each inscribed fragment is clear of
    every wall by its own radius.

    A parent pressed into a wall overlaps it by delta; a fragment of radius r < delta tangent
    to the parent's surface there would have its centre beyond the wall, where a region wall
    exerts no force, and would escape. Such a fragment is moved along the wall normal until
    it just touches the wall. Returns (new positions, boolean mask of moved fragments).
    """
    x = np.array(position, float, copy=True)
    r = np.asarray(radius, float)
    rho = np.hypot(x[:, 0], x[:, 1])
    rmax = cylinder_radius - r
    out = rho > rmax
    scale = np.where(out, rmax / np.where(rho > 0, rho, 1.0), 1.0)
    x[:, 0] *= scale
    x[:, 1] *= scale
    z = np.clip(x[:, 2], z_bottom + r, z_top - r)
    moved = out | (z != x[:, 2])
    x[:, 2] = z
    return x, moved
