r"""Probability densities of contact quantities.

- Normalised normal contact force f_n / <f_n> (Liu et al. 1995): histogram with bins of
  width 0.05 starting at 0, normalised so that sum(pdf * 0.05) = 1.
- Coordination number Z of each particle: number of particle-particle contacts (walls not
  counted by default); the PDF over integers sums to 1. Rattlers (Z = 0) are included.
- Rose diagrams: contact normals projected on the vertical x-z plane (which contains the
  loading axis z): theta = atan2(n_z, n_x), 90 degrees = vertical. For an isotropic fabric
  the projected angle is uniform (the elevation angle atan2(n_z, |n_h|) would not be: its
  density goes as cos(theta), a spurious horizontal peak). A normal and its opposite are the
  same contact direction, so each contact is counted at theta and theta + 180 degrees.
  Per angular bin: the share of contacts and the mean normal force.
"""
from __future__ import annotations

import numpy as np

from ..state import ContactTable

FORCE_BIN = 0.05


def force_pdf(normal_force, bin_width: float = FORCE_BIN):
    f = np.asarray(normal_force, float)
    f = f[f > 0]
    x = f / f.mean()
    edges = np.arange(0.0, x.max() + bin_width, bin_width)
    if len(edges) < 2:
        edges = np.array([0.0, bin_width])
    counts, edges = np.histogram(x, bins=edges)
    pdf = counts / (len(x) * bin_width)
    return 0.5 * (edges[1:] + edges[:-1]), pdf, edges


def coordination_numbers(particle_ids, contacts: ContactTable, include_walls: bool = False):
    ids = np.asarray(particle_ids, np.int64)
    z = np.zeros(len(ids), np.int64)
    sel = np.ones(len(contacts), bool) if include_walls else contacts.id2 >= 0
    np.add.at(z, np.searchsorted(ids, contacts.id1[sel]), 1)
    pair = sel & (contacts.id2 >= 0)
    np.add.at(z, np.searchsorted(ids, contacts.id2[pair]), 1)
    return z


def coordination_pdf(z):
    z = np.asarray(z, np.int64)
    counts = np.bincount(z)
    return np.arange(len(counts)), counts / counts.sum()


def rose(contacts: ContactTable, bins: int = 36, include_walls: bool = False):
    """Angular histogram on [0, 2 pi): (bin centres [rad], share of contacts, mean f_n [N])."""
    sel = np.ones(len(contacts), bool) if include_walls else contacts.id2 >= 0
    n, f = contacts.normal[sel], contacts.normal_force[sel]
    theta = np.arctan2(n[:, 2], n[:, 0])
    angles = np.concatenate([theta, theta + np.pi]) % (2 * np.pi)
    forces = np.tile(f, 2)
    edges = np.linspace(0, 2 * np.pi, bins + 1)
    counts, _ = np.histogram(angles, edges)
    fsum, _ = np.histogram(angles, edges, weights=forces)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_f = np.where(counts > 0, fsum / counts, 0.0)
    share = counts / max(len(angles), 1)
    return 0.5 * (edges[1:] + edges[:-1]), share, mean_f
