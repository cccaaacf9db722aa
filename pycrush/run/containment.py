"""Particles shot through a wall: put back inside, counted, or the run stops.

A particle whose centre has passed one of LAMMPS' region walls (``fix wall/gran/region``) is
not held by it any more: a plate then exerts no force on it, the cylinder pushes it outwards
(docs/lammps-pitfalls.md 23), and it flies on until it leaves the simulation box, which ends
the run ("Lost atoms"). At paper
scale this happens to single small fragments: the elastic energy a breaking grain's contacts
release is taken up by its neighbours, and a piece of a few tens of micrometres hit that way
near a wall carries more energy than a Hertz contact can absorb before its overlap exceeds its
radius (docs/paper-scale.md, 2026-12-18 and 2026-12-19: 45 and 9 fragments).

After every engine run, :class:`ReturnEscaped` finds such particles and puts each back where
it touches the wall from inside, at rest (no energy is added), and books it: a warning, the
run's ``counters["returned"]``, and the summary. More than ``[numerics].return_escaped_max``
at once (50; at paper scale 7 pieces of one 21-fragment breakage next to the top plate went
through it in one run) is a blow-up, not stray fragments, and stops the run as before (0:
every escape does). A run in which nothing escapes is not touched; the look costs one reading
of the particles, 2.5 ms at 15,500 particles against 980 ms for a 101-step run (0.3 %).
"""
from __future__ import annotations

import numpy as np

from .guards import REMEDY, RunFailed


class ReturnEscaped:
    def __init__(self, driver, max_at_once: int):
        self.driver = driver
        self.max_at_once = int(max_at_once)

    def __call__(self) -> None:
        d = self.driver
        container, engine = d.container, d.engine
        if container is None or engine is None or not engine.natoms:
            return
        p = engine.particles()
        out = container.outside(p.position) & np.all(np.isfinite(p.position), axis=1)
        if not out.any():
            return
        ids, x, r = p.id[out], p.position[out], p.radius[out]
        speed = np.linalg.norm(p.velocity[out], axis=1)
        where = container.describe_position(x[0])
        if len(ids) > self.max_at_once:
            raise RunFailed(f"{len(ids)} particles passed the container's walls at once at step "
                            f"{engine.step} (particle {int(ids[0])}: {where}; at most "
                            f"[numerics].return_escaped_max = {self.max_at_once} are put back): "
                            f"numerical blow-up; {REMEDY}")
        inside = container.touching_inside(x, r)
        zero = np.zeros((len(ids), 3))
        engine.set_per_atom(ids, position=inside, velocity=zero, omega=zero)
        d.counters["returned"] = d.counters.get("returned", 0) + len(ids)
        d.warn(f"particle {int(ids[0])} (radius {r[0] * 1e6:.0f} um, {speed[0]:.3g} m/s) passed "
               f"a wall at step {engine.step} ({where}): put back touching it, at rest"
               + (f"; with {len(ids) - 1} more" if len(ids) > 1 else "")
               + f" ({d.counters['returned']} in this run so far)")
