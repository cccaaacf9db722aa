"""The guards hook: a run that went numerically wrong stops with one line naming the cause.

Every ``[compression].chunk_steps`` steps (and at every snapshot), in this order:
- finite: the walls' stresses and the kinetic energy are finite;
- containment: every centre is inside the container (a region wall pushes only what is
  inside it, so a grain that got past a wall would fly off unseen until it left the box);
- energy: the kinetic energy stays below ``[numerics].kinetic_energy_limit`` x the energy
  available (wall work since the stage began + fragment growth work + the kinetic and
  elastic energy at its start): more is a blow-up.
"""
from __future__ import annotations

import math

import numpy as np

from ..mechanics import effective_radius, hertz_elastic_energy
from ..state import contact_ends
from .hooks import Hook, Snapshot, StageContext


class RunFailed(RuntimeError):
    """The simulation went wrong physically (NaN, blow-up, escape) - the files so far are kept."""


REMEDY = "reduce [numerics].timestep_safety or the plate speed"


def elastic_energy(ctx: StageContext) -> float:
    """Elastic energy stored in all contacts now [J] (Hertz: 2/5 F delta per contact)."""
    p, c = ctx.engine.particles(), ctx.engine.contacts()
    ends = contact_ends(c, p, ctx.container.wall_curvature())
    # one end per contact: contact_ends lists pairs from side 1, pairs from side 2, walls
    n_pair = int(np.sum(c.id2 >= 0))
    one = np.r_[np.arange(n_pair), np.arange(2 * n_pair, len(ends))]
    m = ctx.cfg.material
    return hertz_elastic_energy(ends.force[one], effective_radius(ends.r_particle[one], ends.r_other[one]),
                                m.youngs_modulus, m.poisson_ratio)


class GuardsHook(Hook):
    name = "guards"

    def __init__(self, every_steps: int, kinetic_energy_limit: float):
        self.every = every_steps
        self.limit = kinetic_energy_limit
        self.since = 0

    def begin(self, ctx: StageContext) -> None:
        e = ctx.energy
        e.last_power, e.last_time = ctx.loading_power(), ctx.time
        e.start_kinetic = ctx.engine.kinetic_energy()
        e.start_elastic = elastic_energy(ctx)

    def after_chunk(self, ctx: StageContext, steps: int) -> None:
        self.since += steps
        if self.since >= self.every:
            self.since = 0
            self.check(ctx)

    def at_snapshot(self, ctx: StageContext, snap: Snapshot) -> None:
        stresses = ctx.container.stresses()
        self.finite(ctx, *stresses.values(), ctx.engine.kinetic_energy())
        self.contained(ctx, snap.particles)

    def check(self, ctx: StageContext, particles=None) -> None:
        stresses = ctx.container.stresses()
        self.finite(ctx, *stresses.values(), ctx.engine.kinetic_energy())
        particles = particles if particles is not None else ctx.engine.particles()
        # an escaped grain is the clearer diagnosis of a blow-up: before the energy
        self.contained(ctx, particles)
        self.energy(ctx, float(particles.mass.sum()))

    @staticmethod
    def finite(ctx: StageContext, *values: float) -> None:
        if not all(math.isfinite(v) for v in values):
            raise RunFailed(f"step {ctx.step}: NaN or infinite stress/energy (numerical "
                            f"blow-up); {REMEDY}")

    def energy(self, ctx: StageContext, mass: float) -> None:
        """The kinetic energy against what was fed in. The wall work is sampled at the
        guard's checks, so a grain struck by a wall between two samples would look like
        energy from nowhere: what a wall moving at v can give by collisions, 1/2 M (2 v)^2
        (an elastic bounce leaves at twice the wall's speed), is added as an allowance (for
        0.01 m/s plates and a gram of grains, 2e-7 J; blow-ups are many orders larger)."""
        e = ctx.energy
        e.book_walls(ctx.loading_power(), ctx.time)
        ke = ctx.engine.kinetic_energy()
        v_wall = max((abs(ctx.engine.wall_velocity(w)) for w in ctx.container.walls), default=0.0)
        collisions = 0.5 * mass * (2.0 * v_wall) ** 2
        limit = self.limit * (e.available + collisions)
        if not ke <= limit:      # NaN too
            load = ctx.loading_state()
            raise RunFailed(f"kinetic energy {ke:.3g} J exceeds {self.limit:g} x the energy "
                            f"available ({limit:.3g} J: wall work {e.wall_work:.3g} J, fragment "
                            f"growth work {e.growth_work:.3g} J, kinetic and elastic energy at the "
                            f"start {e.start_kinetic + e.start_elastic:.3g} J, wall collisions "
                            f"{collisions:.3g} J): numerical blow-up at displacement "
                            f"{load['displacement'] * 1e3:.4f} mm; {REMEDY}, or lengthen "
                            f"[breakage].ramp_duration_s")

    @staticmethod
    def contained(ctx: StageContext, particles) -> None:
        x = particles.position
        if not np.all(np.isfinite(x)):
            bad = particles.id[~np.all(np.isfinite(x), axis=1)]
            raise RunFailed(f"particle {int(bad[0])} has a NaN or infinite position "
                            f"({len(bad)} particles) at step {ctx.step}: numerical blow-up; {REMEDY}")
        out = ctx.container.outside(x)
        if out.any():
            k = int(np.argmax(out))
            raise RunFailed(f"particle {int(particles.id[k])} escaped the container at step "
                            f"{ctx.step} ({ctx.container.describe_position(x[k])}; "
                            f"{int(out.sum())} outside): {REMEDY}")

    def get_state(self) -> dict:
        return dict(since=self.since)

    def set_state(self, state: dict) -> None:
        self.since = state["since"]
