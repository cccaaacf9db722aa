r"""Weibull statistics of grain crushing: survival probability, modulus, characteristic stress.

Survival probability of a grain of size d at characteristic stress sigma = F / d^2
(Weibull 1951; McDowell & Bolton 1998):

    P_s(sigma; d) = exp(-(sigma / sigma_0(d))^m),   sigma_0(d) = sigma_0 (d / d0)^b

so that ln ln(1/P_s) = m ln sigma - m ln sigma_0(d) is a straight line of slope m on
Weibull axes. :func:`weibull_fit` estimates (m, sigma_0) - and the size exponent b when the
diameters vary - by maximum likelihood; the confidence intervals come from the observed
information (the inverse Hessian of the negative log-likelihood at the optimum), on log
scale for m and sigma_0 (they are positive). For one size and n grains the standard error
of m is about 0.78 m / sqrt(n).

:func:`survival_points` gives the empirical points for the Weibull plot: the i-th smallest
of n stresses has P_s = 1 - (i - 0.5) / n (Hazen's plotting position).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats


@dataclass
class WeibullFit:
    modulus: float               # m
    scale: float                 # sigma_0 at d0 [Pa]
    size_exponent: float         # b in sigma_0(d) = sigma_0 (d/d0)^b (nan: one size)
    modulus_ci: tuple[float, float]
    scale_ci: tuple[float, float]
    size_exponent_ci: tuple[float, float]
    d0: float
    n: int
    confidence: float

    def scale_at(self, d) -> np.ndarray:
        b = 0.0 if not np.isfinite(self.size_exponent) else self.size_exponent
        return self.scale * (np.asarray(d, float) / self.d0) ** b


def _negative_log_likelihood(theta, ln_s, ln_d):
    ln_m, ln_s0 = theta[0], theta[1]
    b = theta[2] if len(theta) > 2 else 0.0
    m = np.exp(ln_m)
    ln_lam = ln_s0 + b * ln_d
    z = m * (ln_s - ln_lam)
    return -float(np.sum(ln_m - ln_lam + (m - 1.0) * (ln_s - ln_lam) - np.exp(z)))


def _hessian(f, x, h=1e-4):
    n = len(x)
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            e_i, e_j = np.eye(n)[i] * h, np.eye(n)[j] * h
            out[i, j] = (f(x + e_i + e_j) - f(x + e_i - e_j) - f(x - e_i + e_j) + f(x - e_i - e_j)) / (4 * h * h)
    return out


def weibull_fit(stress, diameter=None, d0: float | None = None,
                confidence: float = 0.95) -> WeibullFit:
    """Maximum-likelihood Weibull fit of ``stress`` [Pa]; with ``diameter`` [m] (not all equal)
    also the size exponent b of sigma_0(d) = sigma_0 (d/d0)^b. ``d0`` defaults to the
    geometric mean diameter (then sigma_0 and b are least correlated)."""
    s = np.asarray(stress, float)
    s = s[np.isfinite(s) & (s > 0)] if diameter is None else s
    if diameter is None:
        d = np.ones_like(s)
    else:
        d = np.asarray(diameter, float)
        ok = np.isfinite(s) & (s > 0) & np.isfinite(d) & (d > 0)
        s, d = s[ok], d[ok]
    n = len(s)
    if n < 3:
        raise ValueError(f"a Weibull fit needs at least 3 broken grains, got {n}")
    d0 = float(np.exp(np.mean(np.log(d)))) if d0 is None else float(d0)
    ln_s, ln_d = np.log(s), np.log(d / d0)
    sized = diameter is not None and np.ptp(ln_d) > 1e-9
    m0 = max(1.2 / np.std(ln_s), 0.5) if np.std(ln_s) > 0 else 10.0
    theta0 = [np.log(m0), np.mean(ln_s)] + ([0.0] if sized else [])
    f = lambda t: _negative_log_likelihood(t, ln_s, ln_d)   # noqa: E731
    res = optimize.minimize(f, theta0, method="Nelder-Mead",
                            options=dict(xatol=1e-10, fatol=1e-12, maxiter=20000, maxfev=40000))
    theta = res.x
    cov = np.linalg.inv(_hessian(f, theta))
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    z = stats.norm.ppf(0.5 + confidence / 2)
    m, s0 = np.exp(theta[0]), np.exp(theta[1])
    b = theta[2] if sized else np.nan
    return WeibullFit(modulus=float(m), scale=float(s0), size_exponent=float(b),
                      modulus_ci=(float(m * np.exp(-z * se[0])), float(m * np.exp(z * se[0]))),
                      scale_ci=(float(s0 * np.exp(-z * se[1])), float(s0 * np.exp(z * se[1]))),
                      size_exponent_ci=((float(b - z * se[2]), float(b + z * se[2])) if sized
                                        else (np.nan, np.nan)),
                      d0=d0, n=n, confidence=confidence)


def survival_points(stress) -> tuple[np.ndarray, np.ndarray]:
    """(sorted stresses, survival probability P_s = 1 - (i - 0.5)/n) for a Weibull plot."""
    s = np.sort(np.asarray(stress, float))
    n = len(s)
    return s, 1.0 - (np.arange(1, n + 1) - 0.5) / n


def weibull_axes(stress, survival) -> tuple[np.ndarray, np.ndarray]:
    """(ln sigma, ln ln(1/P_s)): the coordinates in which a Weibull law is a straight line."""
    return np.log(np.asarray(stress, float)), np.log(np.log(1.0 / np.asarray(survival, float)))
