r"""Size-dependent particle strength (Weibull statistics, McDowell & de Bono 2013).

    sigma_lim(d) = sigma_lim0 (d / d0)^(-3/m)                         (docs/method.md eq. 2)

Default (the paper): every particle has this strength of its size. Option ``"weibull"``:
each particle draws its own strength from a Weibull distribution of modulus m whose MEAN
follows the size law, i.e. scale lambda(d) = sigma_lim(d) / Gamma(1 + 1/m), so that both
options give the same mean strength at every size.
"""
from __future__ import annotations

import numpy as np
from scipy.special import gamma

DISTRIBUTIONS = ("size_mean", "weibull")


def size_strength(diameter, sigma0: float, d0: float, m: float) -> np.ndarray:
    """sigma_lim(d) = sigma0 (d/d0)^(-3/m)  [Pa]; diameter and d0 in the same unit."""
    return sigma0 * (np.asarray(diameter, float) / d0) ** (-3.0 / m)


def particle_strengths(diameter, sigma0: float, d0: float, m: float,
                       distribution: str = "size_mean",
                       rng: np.random.Generator | None = None) -> np.ndarray:
    """Strength of each particle [Pa], deterministic or Weibull-distributed (mean = size law)."""
    mean = size_strength(diameter, sigma0, d0, m)
    if distribution == "size_mean":
        return mean
    if distribution == "weibull":
        if rng is None:
            raise ValueError("a Weibull draw needs a seeded generator")
        scale = mean / gamma(1.0 + 1.0 / m)
        return scale * rng.weibull(m, size=np.shape(mean))
    raise ValueError(f"distribution must be one of {DISTRIBUTIONS}")
