r"""Hardin's (1985) relative breakage B_r.

b_p(d) = 1 - F(d) for d >= d_0 = 0.074 mm (the No. 200 sieve): the "breakage potential" of
the sizes that can still break. B_p is the area between the gradation curve and the line
d = d_0 on the usual plot against log10 d:

    B_p = integral_{d_0}^{inf} (1 - F(d)) d(log10 d).

For a measured (step) gradation this integral is exact without any grid: 1 - F(d) is the
mass fraction of particles larger than d, so

    B_p = sum_i (m_i / M) max(0, log10(d_i / d_0)).

B_t = B_p(initial) - B_p(current) and B_r = B_t / B_p(initial), 0 (no breakage) to 1.

How often against how much. A piece keeps its share of its original grain's mass through
every breakage (fragments are grown back to their parent's mass), so as long as no piece is
finer than d_0 the loss of potential is, exactly, the sum over breakage events of the
parent's mass share times the decades its fragments lost on average by mass:

    B_t = sum_events (m_parent / M) Delta_event = G <Delta>,

G = sum_i (m_i / M) g_i the mass-weighted mean generation (how many breakages the specimen's
mass went through, on average) and <Delta> = B_t / G the decades of size a breakage took off
(for one fragment pattern its Delta: FragmentConfiguration.size_reduction, 0.201 decades for
4 fragments, 0.424 for 45). B_r = G <Delta> / B_p(initial): a configuration can have more B_r
with fewer breakages only if its Delta grows faster than its G falls.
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


def mean_generation(generation, masses) -> float:
    """G = sum_i m_i g_i / sum_i m_i: the breakages the specimen's mass went through, on
    average by mass (0 before any breakage)."""
    w = np.asarray(masses, float)
    return float(np.sum(w * np.asarray(generation, float)) / w.sum())


def size_reduction(bp_initial: float, bp_current: float, generation_mean: float) -> float:
    """<Delta> = B_t / G [decades of d per breakage]; nan before any breakage."""
    if not generation_mean > 0:
        return float("nan")
    return float((bp_initial - bp_current) / generation_mean)
