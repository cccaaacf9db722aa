r"""Fractal dimension of a gradation (Turcotte 1986) and Einav's fractal limit (Einav 2007).

N(D > d) = k d^(-alpha): alpha is minus the slope of log N(D > d) against log d, fitted by
least squares at every particle size inside the fit range [d_lo, d_hi].

Range: by default the fragment-dominated sizes, from the smallest particle present to the
smallest diameter of the initial specimen (below it every particle is a fragment); the
caller may pass any range. Fewer than 3 distinct sizes in range gives alpha = nan.

Einav's fractal limit gradation by mass, between d_m and d_M:

    F(d) = (d^(3 - alpha) - d_m^(3 - alpha)) / (d_M^(3 - alpha) - d_m^(3 - alpha)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gradation import number_exceeding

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


def fractal_dimension(diameters, d_lo: float | None = None, d_hi: float | None = None) -> FractalFit:
    d = np.sort(np.asarray(diameters, float))
    d_lo = d[0] if d_lo is None else d_lo
    d_hi = d[-1] if d_hi is None else d_hi
    sizes = np.unique(d[(d >= d_lo) & (d < d_hi)])
    if len(sizes) < 3:
        return FractalFit(np.nan, np.nan, np.nan, d_lo, d_hi, len(sizes))
    # N(D >= d) at each particle size: the point sits on the step of the counting function
    n = number_exceeding(d, sizes) + 1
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
