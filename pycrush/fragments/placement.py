"""Random orientation and placement of fragment sets in parent particles (vectorised)."""
from __future__ import annotations

import numpy as np

from .apollonian import FragmentConfiguration


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` rotation matrices (n, 3, 3) uniformly distributed on SO(3) (Haar measure).

    A unit quaternion with i.i.d. normal components is uniform on S^3, and the double cover
    S^3 -> SO(3) maps the uniform measure to the Haar measure (Shoemake 1992).
    """
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def place_fragments(config: FragmentConfiguration, parent_centres: np.ndarray,
                    parent_radii: np.ndarray, rng: np.random.Generator,
                    rotations: np.ndarray | None = None):
    """Fragments of every parent: rotated (each parent its own random rotation), scaled to
    the parent's radius and moved to its centre.

    Returns
    -------
    centres : (n*m, 3) [m]; radii : (n*m,) inscribed radii [m] (multiply by
    ``config.expansion_factor`` for the final radii); parent_index : (n*m,) row of the
    parent in the inputs. Fragments of parent i are rows i*m .. i*m+m-1.
    """
    parent_centres = np.asarray(parent_centres, float).reshape(-1, 3)
    parent_radii = np.asarray(parent_radii, float).reshape(-1)
    n, m = len(parent_radii), config.count
    if rotations is None:
        rotations = random_rotations(n, rng)
    local = np.einsum("nij,mj->nmi", rotations, config.centres)       # (n, m, 3)
    centres = parent_centres[:, None, :] + parent_radii[:, None, None] * local
    radii = parent_radii[:, None] * config.radii[None, :]
    return centres.reshape(n * m, 3), radii.reshape(n * m), np.repeat(np.arange(n), m)
