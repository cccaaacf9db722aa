"""Specimen geometry: particle sizes and their random placement in a cylinder (pure numpy)."""
from __future__ import annotations

import numpy as np

from ..mechanics import sphere_volume


class PackingError(ValueError):
    pass


def sample_diameters(d_min: float, d_max: float, solid_volume: float,
                     rng: np.random.Generator, max_tries: int = 1000) -> np.ndarray:
    """Diameters uniform BY NUMBER in [d_min, d_max] whose spheres total ``solid_volume``.

    Diameters are drawn until the remaining volume is less than one largest sphere; the last
    diameter is then chosen to fill the remainder exactly, and the draw is repeated (with the
    same generator) until that last diameter also lies in [d_min, d_max]. The solid volume,
    and so the void ratio, is therefore exact to round-off, and every diameter is in range.
    """
    if not 0 < d_min <= d_max:
        raise PackingError(f"need 0 < d_min <= d_max, got {d_min}, {d_max}")
    v_min, v_max = sphere_volume(d_min / 2), sphere_volume(d_max / 2)
    if solid_volume < v_min:
        raise PackingError("the solid volume is smaller than one particle")
    mean_v = np.pi / 6 * (d_max ** 4 - d_min ** 4) / (4 * (d_max - d_min)) if d_max > d_min \
        else v_min
    for _ in range(max_tries):
        n_guess = int(solid_volume / mean_v * 1.2) + 10
        d = rng.uniform(d_min, d_max, n_guess)
        cum = np.cumsum(sphere_volume(d / 2))
        # keep the draws while the remainder is still at least one largest sphere
        k = int(np.searchsorted(cum, solid_volume - v_max, side="right"))
        d = d[:k]
        rest = solid_volume - (cum[k - 1] if k else 0.0)
        # the remainder is split over one or two spheres so that the last lies in range
        for extra in (1, 2):
            d_last = 2 * (3 * rest / extra / (4 * np.pi)) ** (1 / 3)
            if d_min <= d_last <= d_max:
                return np.concatenate([d, np.full(extra, d_last)])
    raise PackingError("could not draw diameters that fill the solid volume exactly")


def place_in_cylinder(radii: np.ndarray, cylinder_radius: float, z_low: float, z_high: float,
                      rng: np.random.Generator, attempts: int = 2000) -> np.ndarray:
    """Random sequential placement of non-overlapping spheres inside a closed cylinder.

    Largest spheres first; each is tried at up to ``attempts`` uniformly random positions.
    Works for solid fractions up to about 0.3 (the caller starts growth from small radii).

    Returns
    -------
    (N, 3) centres in the input order.
    """
    radii = np.asarray(radii, float)
    order = np.argsort(-radii)
    centres = np.zeros((len(radii), 3))
    placed = np.zeros((len(radii), 3))
    placed_r = np.zeros(len(radii))
    count = 0
    for idx in order:
        r = radii[idx]
        rmax = cylinder_radius - r
        if rmax <= 0 or z_high - z_low < 2 * r:
            raise PackingError(f"a sphere of radius {r:g} m does not fit in the cylinder")
        batch = 64
        for _ in range(0, attempts, batch):
            # uniform in the disc: radius ~ sqrt(U)
            rho = rmax * np.sqrt(rng.random(batch))
            phi = 2 * np.pi * rng.random(batch)
            cand = np.column_stack([rho * np.cos(phi), rho * np.sin(phi),
                                    rng.uniform(z_low + r, z_high - r, batch)])
            if count:
                d2 = ((cand[:, None, :] - placed[None, :count, :]) ** 2).sum(-1)
                ok = np.all(d2 >= (placed_r[None, :count] + r) ** 2, axis=1)
            else:
                ok = np.ones(batch, bool)
            hit = np.flatnonzero(ok)
            if len(hit):
                centres[idx] = cand[hit[0]]
                placed[count], placed_r[count] = cand[hit[0]], r
                count += 1
                break
        else:
            raise PackingError(f"random placement failed after {attempts} attempts "
                               f"({count} of {len(radii)} placed): start from smaller radii")
    return centres
