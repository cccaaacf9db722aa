r"""Hardin's (1985) relative breakage B_r.

b_p(d) = 1 - F(d) for d >= d_0 = 0.074 mm (the No. 200 sieve): the "breakage potential" of
the sizes that can still break. B_p is the area between the gradation curve and the line
d = d_0 on the usual plot against log10 d:

    B_p = integral_{d_0}^{inf} (1 - F(d)) d(log10 d).

For a measured (step) gradation this integral is exact without any grid: 1 - F(d) is the
mass fraction of particles larger than d, so

    B_p = sum_i (m_i / M) max(0, log10(d_i / d_0)).

B_t = B_p(initial) - B_p(current) and B_r = B_t / B_p(initial), 0 (no breakage) to 1.
"""
from __future__ import annotations

import numpy as np

HARDIN_LIMIT = 0.074e-3   # m


def breakage_potential(diameters, masses, d0: float = HARDIN_LIMIT) -> float:
    w = np.asarray(masses, float)
    w = w / w.sum()
    return float(np.sum(w * np.maximum(0.0, np.log10(np.asarray(diameters, float) / d0))))


def relative_breakage(bp_initial: float, bp_current: float) -> float:
    return float((bp_initial - bp_current) / bp_initial)
