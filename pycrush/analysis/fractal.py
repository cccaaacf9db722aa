r"""Fractal dimension of a gradation (Turcotte 1986) and Einav's fractal limit (Einav 2007).

N(D > d) = k d^(-alpha): alpha is minus the slope of log N(D > d) against log d, fitted by
least squares on log-log axes. Which points enter the fit changes alpha (on the small sample
the same final gradation gave 2.26 to 2.77), so it is a choice (``fit=``), stated with every
alpha together with its range, number of points and r^2:

- ``"paper"`` (default): the paper's - one power law through the whole number gradation,
  over every size present, with the counting function N(D >= d) taken at every particle
  (the empirical gradation, point for point: the fine sizes, being the most numerous, carry
  the most weight);
- ``"sizes"``: every distinct size present, one point each;
- ``"even"``: sizes spaced evenly in log d (20 per decade) over the whole range, each part of
  the range counting alike (this weights the steep end at the largest grains, where the
  initial gradation stops, and gave r^2 = 0.83 on the small sample);
- ``"fragments"``: distinct sizes below the smallest initial diameter only (where every
  particle is a fragment);
- ``"crushable"``: every particle at or above the comminution limit ``d_limit`` only (the
  sizes that can still break). Below the limit pieces pile up without breaking again, so
  their counting function is nearly flat (a 9-fragment paper-scale run: local alpha 0.07
  below 0.2 mm, where 56 % of its particles lie below the 0.625 mm limit), and the whole-range
  fit bends down with their share: r^2 0.81 for the whole range against 0.96 above the limit.

The caller may also fix the range [d_lo, d_hi]. Fewer than 3 points gives alpha = nan.

Einav's fractal limit gradation by mass, between d_m and d_M:

    F(d) = (d^(3 - alpha) - d_m^(3 - alpha)) / (d_M^(3 - alpha) - d_m^(3 - alpha)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


#: Fractal dimension of the ultimate gradation of crushed granular materials that Einav (2007)
#: adopts for his limit gradation (measured ultimate gradations of crushed sands lie near 2.5).
EINAV_ULTIMATE_ALPHA = 2.5


@dataclass
class FractalFit:
    alpha: float
    log10_k: float
    r2: float
    d_lo: float
    d_hi: float
    points: int


FITS = ("paper", "sizes", "even", "fragments", "crushable")
POINTS_PER_DECADE = 20


def fractal_dimension(diameters, fit: str = "paper", d_initial_min: float | None = None,
                      d_lo: float | None = None, d_hi: float | None = None,
                      d_limit: float | None = None) -> FractalFit:
    """alpha of N(D >= d) = k d^(-alpha); ``d_initial_min`` bounds the ``"fragments"`` fit,
    ``d_limit`` (the comminution limit [m]) the ``"crushable"`` one (nan without it)."""
    if fit not in FITS:
        raise ValueError(f"fit must be one of {FITS}")
    d = np.sort(np.asarray(diameters, float))
    if fit == "fragments":
        d_hi = d_initial_min if d_hi is None else d_hi
    if fit == "crushable":
        if d_limit is None or not len(d):
            return FractalFit(np.nan, np.nan, np.nan, np.nan, np.nan, 0)
        d_lo = d_limit if d_lo is None else max(d_lo, d_limit)
    d_lo = d[0] if d_lo is None else d_lo
    d_hi = d[-1] if d_hi is None else d_hi
    if fit == "even":
        n_points = max(3, int(np.ceil(POINTS_PER_DECADE * np.log10(d_hi / d_lo)))) if d_hi > d_lo else 0
        sizes = np.geomspace(d_lo, d_hi, n_points) if n_points else np.zeros(0)
    elif fit in ("paper", "crushable"):
        sizes = d[(d >= d_lo) & (d <= d_hi)]
    else:
        sizes = np.unique(d[(d >= d_lo) & (d < d_hi if fit == "fragments" else d <= d_hi)])
    if len(np.unique(sizes)) < 3:
        return FractalFit(np.nan, np.nan, np.nan, d_lo, d_hi, len(sizes))
    # N(D >= d) at each point: the point sits on the step of the counting function
    n = len(d) - np.searchsorted(d, sizes, side="left")
    x, y = np.log10(sizes), np.log10(n)
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    r2 = 1 - resid.var() / y.var() if y.var() > 0 else np.nan
    return FractalFit(float(-slope), float(intercept), float(r2), float(d_lo), float(d_hi), len(sizes))


def einav_gradation(sizes, alpha: float, d_min: float, d_max: float) -> np.ndarray:
    """Einav's fractal limit F(d) (mass fraction finer), clipped to [0, 1]."""
    e = 3.0 - alpha
    s = np.clip(np.asarray(sizes, float), d_min, d_max)
    if abs(e) < 1e-12:   # alpha = 3: F = log(d/d_m) / log(d_M/d_m)
        return np.log(s / d_min) / np.log(d_max / d_min)
    return (s ** e - d_min ** e) / (d_max ** e - d_min ** e)
