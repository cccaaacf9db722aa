r"""Average particle stress (Love-Weber): sigma_ij^p = (1/V_p) sum_c f_i^c l_j^c.

f^c is the force on particle p at contact c and l^c the branch vector from the particle's
centre to the contact point; wall contacts are included. pycrush's contact files hold the
normal force only; for spheres the tangential force is perpendicular to l, so the mean
stress p = (s_xx + s_yy + s_zz)/3 is exact, while the off-diagonal terms lack the
tangential part (a few per cent in compression).

Averages over particles: the plain mean of p over particles (each particle counts once, as
in docs/method.md) and the volume-weighted mean sum V_p p_p / sum V_p (the mean stress in the
solid).
"""
from __future__ import annotations

import numpy as np

from ..state import ContactTable, ParticleState


def particle_stress_tensors(particles: ParticleState, contacts: ContactTable) -> np.ndarray:
    """(N, 3, 3) stress tensor of every particle [Pa] (compression positive)."""
    ids = particles.id
    n = len(ids)
    sig = np.zeros((n, 3, 3))
    if len(contacts) == 0:
        return sig
    k1 = np.searchsorted(ids, contacts.id1)
    f1 = contacts.normal_force[:, None] * contacts.normal       # force on id1
    l1 = contacts.point - particles.position[k1]
    # compression positive: minus the tensile-positive Love-Weber sum
    np.add.at(sig, k1, -np.einsum("ci,cj->cij", f1, l1))
    pair = contacts.id2 >= 0
    k2 = np.searchsorted(ids, contacts.id2[pair])
    l2 = contacts.point[pair] - particles.position[k2]
    np.add.at(sig, k2, -np.einsum("ci,cj->cij", -f1[pair], l2))
    return sig / particles.volume[:, None, None]


def mean_particle_stress(particles: ParticleState, contacts: ContactTable) -> dict:
    """p of every particle and its averages (plain and volume-weighted) [Pa]."""
    sig = particle_stress_tensors(particles, contacts)
    p = np.trace(sig, axis1=1, axis2=2) / 3.0
    v = particles.volume
    return dict(p=p, mean=float(p.mean()) if len(p) else np.nan,
                volume_weighted=float(np.sum(v * p) / np.sum(v)) if len(p) else np.nan)
