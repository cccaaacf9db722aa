"""Breakage generations: 0 = original, 1 = fragment of an original, 2 = of a generation-1
fragment, ... Tables of the particles alive at a snapshot, and of the events."""
from __future__ import annotations

import numpy as np


def generation_table(generation, mass) -> dict:
    g = np.asarray(generation, np.int64)
    m = np.asarray(mass, float)
    n = int(g.max()) + 1 if len(g) else 0
    count = np.bincount(g, minlength=n)
    msum = np.bincount(g, weights=m, minlength=n)
    return dict(generation=np.arange(n), number=count, number_percent=100 * count / count.sum(),
                mass_percent=100 * msum / msum.sum())


def event_table(event_generation) -> dict:
    """Breakage events per generation of the particle that broke."""
    g = np.asarray(event_generation, np.int64)
    n = int(g.max()) + 1 if len(g) else 1
    return dict(generation=np.arange(n), events=np.bincount(g, minlength=n), total=int(len(g)))
