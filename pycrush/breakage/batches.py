"""The batches of new fragments, from their creation to the check after their growth ended.

A batch is the fragments of one check's breakages: their ids, inscribed (``r0``) and final
(``r1``) radii, the simulated time it began and its row of the checks table. While it grows
its radii are set by the concurrent ramp (:meth:`GrowingBatches.update_ramps`) or by a hold;
once its growth has ended it waits in ``ended`` for the next check, which compares the
specimen's kinetic energy with the energy fed in during its growth and books its growth work
(radius gained x contact force, a conservative budget).
"""
from __future__ import annotations

import numpy as np

from ..run.hooks import StageContext
from .replacement import ramp_radius


class GrowingBatches:
    def __init__(self, b):
        self.b = b                        # the [breakage] table
        self.growing: list[dict] = []     # batches still growing
        self.ended: list[dict] = []       # batches whose growth ended since the last check
        self.next_update = 0.0            # simulated time of the next ramp update [s]

    def add(self, batch: dict, now: float) -> None:
        if not self.growing:
            self.next_update = now + self.b.ramp_update_interval_s
        self.growing.append(batch)

    def all_grown(self, batches: list[dict]) -> None:
        """A hold grew every growing batch (and those found during it) to its final radii."""
        self.ended += batches
        self.growing = []

    def update_ramps(self, ctx: StageContext) -> bool:
        """The concurrent ramp: every growing batch to its radii of now, in one call (one per
        batch cost 16 % of a breaking run); returns whether a batch finished (it may break
        from now on)."""
        still, ids, radii, finished = [], [], [], []
        for batch in self.growing:
            age = ctx.time - batch["start"]
            r = ramp_radius(batch["r0"], batch["r1"], age, self.b.ramp_duration_s)
            done = age >= self.b.ramp_duration_s * (1 - 1e-9)
            ids.append(batch["ids"])
            radii.append(r)
            batch["r_set"] = r
            (self.ended if done else still).append(batch)
            if done:
                finished.append(batch["ids"])
        if ids:
            ctx.engine.set_per_atom(np.concatenate(ids), radius=np.concatenate(radii))
        if finished:
            done_ids = np.concatenate(finished)
            ctx.engine.set_per_atom(done_ids, growing=np.zeros(len(done_ids), np.int64))
        self.growing = still
        return bool(finished)

    def growth_increment(self, ends) -> np.ndarray:
        """This rank's growth work per batch since the last check [J] (growing, then ended).

        For every fragment: the radius gained since the last check times the sum of its normal
        contact forces now. Forces rise as a fragment grows, so the end-of-interval force
        over-estimates the work: a conservative energy budget. Only ends of particles this rank
        owns count, so the sum over ranks counts every contact end once."""
        batches = self.growing + self.ended
        if not batches:
            return np.zeros(0)
        mine = ends.owned
        ids, force = ends.pid[mine], ends.force[mine]
        dr = []
        for batch in batches:
            r_set = batch.get("r_set", batch["r0"])
            dr.append(r_set - batch.get("r_done", batch["r0"]))
            batch["r_done"] = r_set
        # every batch at once (a fragment is in one batch only): one sort, one search
        frag = np.concatenate([b["ids"] for b in batches])
        owner = np.repeat(np.arange(len(batches)), [len(b["ids"]) for b in batches])
        order = np.argsort(frag)
        k = np.clip(np.searchsorted(frag[order], ids), 0, len(order) - 1)
        hit = frag[order][k] == ids
        f_sum = np.bincount(order[k[hit]], weights=force[hit], minlength=len(frag))
        return np.bincount(owner, weights=np.concatenate(dr) * f_sum, minlength=len(batches))

    def book(self, ctx: StageContext, work: np.ndarray) -> None:
        for batch, w in zip(self.growing + self.ended, work):
            batch["work"] = batch.get("work", 0.0) + float(w)
        ctx.energy.growth_work += float(np.sum(work))

    def evaluate_ended(self, ctx: StageContext) -> None:
        """Kinetic energy after each ramp that ended since the last check, against the energy
        fed in during that ramp: the walls' work over the ramp and the growth work."""
        if not self.ended:
            return
        ke = ctx.engine.kinetic_energy()
        wall_work = ctx.loading_power() * self.b.ramp_duration_s
        over = []
        for batch in self.ended:
            # the specimen's kinetic energy is global: compare it with everything fed in during
            # this ramp, by the walls and by every batch growing meanwhile
            growth = ctx.energy.growth_work - batch.get("growth_before", 0.0)
            bound = self.b.ramp_energy_factor * (wall_work + growth)
            batch["check"]["ke_after_ramp"] = ke
            batch["check"]["ke_bound"] = bound
            if ke > bound:
                over.append((bound, growth))
        if over:
            # one line per check, however many ramps ended at it (the energy is the specimen's),
            # against the largest of their bounds, naming the ramp key of this expansion
            bound, growth = max(over)
            key = ("hold_ramp_steps", self.b.hold_ramp_steps) if self.b.expansion == "static_solve" \
                else ("ramp_duration_s", self.b.ramp_duration_s)
            ctx.warn(f"step {ctx.step}: kinetic energy after {len(over)} fragment ramp-up(s) is "
                     f"{ke:.3g} J, above {self.b.ramp_energy_factor:g} x the energy fed in during "
                     f"the ramp (wall work {wall_work:.3g} J + growth work {growth:.3g} J, the "
                     f"largest of them): the ramp may be too short, or the hold unstable "
                     f"([breakage].{key[0]} = {key[1]:g}); {where_the_energy_is(ctx.engine)}")
        self.ended = []

    # ------------------------------------------------------------- checkpoints
    def get_state(self, checks: list[dict]) -> dict:
        return dict(next_update=self.next_update,
                    growing=[_batch_state(b, checks) for b in self.growing],
                    ended=[_batch_state(b, checks) for b in self.ended])

    def set_state(self, st: dict, checks: list[dict]) -> None:
        self.next_update = st["next_update"]
        self.growing = [_batch_from_state(b, checks) for b in st["growing"]]
        self.ended = [_batch_from_state(b, checks) for b in st["ended"]]


def _batch_state(b: dict, checks: list[dict]) -> dict:
    return dict(ids=b["ids"].tolist(), r0=b["r0"].tolist(), r1=b["r1"].tolist(),
                r_set=np.asarray(b.get("r_set", b["r0"])).tolist(),
                r_done=np.asarray(b.get("r_done", b["r0"])).tolist(), work=b.get("work", 0.0),
                growth_before=b.get("growth_before", 0.0),
                start=b["start"], check=checks.index(b["check"]))


def _batch_from_state(b: dict, checks: list[dict]) -> dict:
    return dict(ids=np.array(b["ids"], np.int64), r0=np.array(b["r0"]), r1=np.array(b["r1"]),
                r_set=np.array(b["r_set"]), r_done=np.array(b["r_done"]), work=b["work"],
                growth_before=b["growth_before"], start=b["start"], check=checks[b["check"]])


def where_the_energy_is(engine) -> str:
    """Where the kinetic energy is, for a warning: its rotational share, how many particles
    hold 90 % of it, and the particle that holds most (what found the 2026-12-24 paper-scale
    instability: four fragments of one parent spinning at 5e7 rad/s held all 224 J)."""
    p = engine.particles()
    if not len(p):
        return "no particle"
    trans = 0.5 * p.mass * (p.velocity ** 2).sum(1)
    rot = 0.5 * 0.4 * p.mass * p.radius ** 2 * (p.omega ** 2).sum(1)
    k = trans + rot
    total = float(k.sum())
    if total <= 0.0:
        return "every particle at rest"
    order = np.argsort(-k)
    held = int(np.searchsorted(np.cumsum(k[order]), 0.9 * total) + 1)
    i = order[0]
    return (f"{100 * rot.sum() / total:.0f} % of it rotational, 90 % in {held} particle(s); "
            f"the most in particle {p.id[i]} (radius {1e6 * p.radius[i]:.0f} um, "
            f"{np.linalg.norm(p.velocity[i]):.3g} m/s, {np.linalg.norm(p.omega[i]):.3g} rad/s, "
            f"{k[i]:.3g} J)")
