r"""Gradation (particle size distribution) by number and by mass.

By number:  N(D > d) = number of particles with diameter D > d.
By mass:    F(d) = sum_{D_i <= d} m_i / sum_i m_i   (fraction finer, 0..1).
"""
from __future__ import annotations

import numpy as np


def number_exceeding(diameters, sizes) -> np.ndarray:
    """N(D > d) at each d in ``sizes``."""
    d = np.sort(np.asarray(diameters, float))
    return len(d) - np.searchsorted(d, np.asarray(sizes, float), side="right")


def fraction_finer(diameters, masses, sizes) -> np.ndarray:
    """F(d): mass fraction of particles with D <= d, at each d in ``sizes``."""
    d = np.asarray(diameters, float)
    order = np.argsort(d)
    cum = np.concatenate([[0.0], np.cumsum(np.asarray(masses, float)[order])])
    k = np.searchsorted(d[order], np.asarray(sizes, float), side="right")
    return cum[k] / cum[-1]


def size_grid(d_small: float, d_large: float, n: int = 200) -> np.ndarray:
    """Logarithmically spaced sizes for gradation curves [m]."""
    return np.geomspace(d_small, d_large, n)
