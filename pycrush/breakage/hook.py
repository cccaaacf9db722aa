"""The breakage hook: between chunks of a loading stage it (1) ramps up the radii of growing
fragments (:mod:`.batches`), (2) every check interval evaluates the criterion, replaces
broken particles and, by default, holds the walls while they grow (:mod:`.hold`), and (3)
keeps the event and check logs; loading mass scaling is :mod:`.loading_masses`.

It sees a :class:`pycrush.run.hooks.StageContext` (engine, container, clock, loading power,
energy book) and nothing of the protocol, so every protocol shares it unchanged.

MPI: each rank assesses its own contact ends (pair partners may be ghosts); only the
candidates (id, ratio, force, limit, other) are exchanged, so communication grows with
the number of breaking particles, not with the number of contacts. Every rank then makes
the same decisions from the same gathered candidates and parent data, and issues the same
delete/create commands with the same explicit ids.
"""
from __future__ import annotations

import math

import numpy as np

from ..schema import Config
from ..fragments import load_pattern, study_configuration
from ..mechanics import effective_modulus
from ..run.hooks import Hook, StageContext
from ..state import contact_ends
from .criterion import CRITERIA, worst_per_particle
from .batches import GrowingBatches
from .hold import IncrementalHold, StaticHold
from .loading_masses import LoadingMasses
from .replacement import (clear_of_neighbours, contract_fragments, largest_clear_sphere,
                          plan_replacement)
from .strength import particle_strengths

EVENT_UNITS = {"step": "", "time": "s", "displacement": "m", "stress_vertical": "Pa",
               "parent_id": "", "generation": "",
               "parent_diameter": "m", "force": "N", "force_limit": "N", "ratio": "",
               "contact": "0 particle, -1 bottom, -2 top, -3 side", "other_id": "",
               "fragments": "", "first_fragment_id": "",
               "in_hold": "1: found by a check during a hold (static_solve)"}
CHECK_UNITS = {"check_step": "", "check_time": "s", "broken": "", "ratio_max": "",
               "ke_before": "J", "ke_after_ramp": "J", "ke_bound": "J",
               "hold_time": "s (quasi_static: walls held for the batch's growth and relaxation)",
               "relax_time": "s", "unbalanced_ratio": "at the end of the relaxation",
               "fragments_moved_inside": "fragments of parents contracted into the container "
                                         "or clear of their neighbours",
               "contraction_min": "smallest factor k by which a parent's fragment pattern was "
                                  "contracted (1: none)",
               "screened": "1: the pre-screen ended the check (ratio_max is then an upper bound)",
               "in_hold": "1: a check during a hold (static_solve)",
               "hold_steps": "static_solve: steps of the hold that began here (growth + relaxation)",
               "relax_steps": "static_solve: steps of that hold after the last ramp ended",
               "hold_end": "static_solve: 1 static (halt rule met), 2 step cap reached",
               "stiffened": "static_solve: particles of that hold whose mass was raised to keep "
                            "them stable with their contacts' stiffness",
               "hold_moving": "static_solve with hold_region_radii > 0: particles that moved in "
                              "that hold (every other one frozen); 0: the whole specimen moved",
               "loading_stiffened": "with loading mass scaling: particles whose inertial mass is "
                                    "above their size rule after this check, to keep them "
                                    "stable with their contacts' stiffness at the loading step"}


class DecisionMismatch(RuntimeError):
    """The ranks' breakage decision differs from the global assessment (a bug, never physics)."""


class BreakageHook(Hook):
    name = "breakage"
    units = {**EVENT_UNITS, **CHECK_UNITS}

    def __init__(self, cfg: Config):
        b = cfg.breakage
        self.cfg = cfg
        self.b = b
        # a bad pattern file fails here, before any file is written
        self.fragments = load_pattern(b.pattern_file) if b.pattern_file \
            else study_configuration(b.configuration)
        self.criterion = CRITERIA["russell_wood"](
            effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio),
            b.comminution_limit * cfg.specimen.d_min, b.area_radius)
        self.rng = np.random.default_rng(b.seed)
        self.density = cfg.simulation_density
        self.events: list[dict] = []
        self.checks: list[dict] = []
        self.batches = GrowingBatches(b)  # new fragments, growing or just grown
        self.next_check = 0.0             # simulated time of the next check [s]
        self.next_id = 1
        self.mass_min = self.mass_total0 = self.radius_min0 = 0.0
        self._floor: float | None = None  # the criterion's force floor, until particles change
        self.hold = StaticHold(self)
        self._in_hold = False
        self.neighbor_skin = cfg.numerics.neighbor_skin_fraction * cfg.specimen.d_min
        self.loading = LoadingMasses(cfg, self.hold)

    # ------------------------------------------------------------- strength
    def strengths(self, diameter: np.ndarray) -> np.ndarray:
        b = self.b
        return particle_strengths(diameter, b.strength, b.reference_diameter, b.weibull_modulus,
                                  b.strength_distribution, self.rng)

    # ------------------------------------------------------------- hook API
    def begin(self, ctx: StageContext) -> None:
        """A loading stage starts: every particle gets its strength; nothing grows yet."""
        engine = ctx.engine
        self.batches = GrowingBatches(self.b)
        self.next_check = ctx.time + self.b.check_interval_s
        self._floor = None
        p = engine.particles()
        engine.set_per_atom(p.id, strength=self.strengths(2 * p.radius))
        self.next_id = int(p.id.max()) + 1
        self.mass_min = float(p.physical_mass.min())
        self.mass_total0 = float(p.physical_mass.sum())
        self.radius_min0 = self._mass_radius(self.mass_min)

    def steps_wanted(self, ctx: StageContext) -> int:
        """Steps until the next check, or the next ramp update while fragments grow (both in
        simulated time, so the time step does not change what a check interval means)."""
        due = [self.next_check] + ([self.batches.next_update] if self.growing else [])
        return max(1, math.ceil((min(due) - ctx.time) / ctx.dt - 1e-9))

    @property
    def growing(self) -> list[dict]:
        return self.batches.growing

    def loading_mass(self, mass: np.ndarray) -> np.ndarray:
        """Inertial masses of new fragments while loading (:class:`LoadingMasses`)."""
        return self.loading.of_size(mass)

    def _mass_radius(self, mass: float) -> float:
        return float((3 * mass / (4 * np.pi * self.density)) ** (1 / 3))

    def radius_min(self, ctx: StageContext) -> float:
        """Radius that sets the time step: that of the lightest particle at nominal density.

        A growing fragment already carries its final mass, so its stiffness-to-mass ratio is
        below that of the final sphere; the final (mass-equivalent) radius is the safe one.
        With adaptive_timestep off the step stays that of the initial specimen.
        """
        if not self.b.adaptive_timestep:
            return self.radius_min0
        # (with mass scaling no particle is below the scaling diameter's step)
        return max(self._mass_radius(self.mass_min), 0.5 * self.loading.d_scale)

    def after_chunk(self, ctx: StageContext, steps: int) -> None:
        now = ctx.time + 1e-9 * ctx.dt        # (a time reached to round-off counts)
        if self.growing and now >= self.batches.next_update:
            self._update_ramps(ctx)
            self.batches.next_update = ctx.time + self.b.ramp_update_interval_s
        if now >= self.next_check:
            self.next_check = ctx.time + self.b.check_interval_s
            # (not "+= self._check(ctx)": a hold inside the check adds its own events to the
            # counter, which that statement would overwrite with the value read before)
            row = len(self.checks)
            found = self._check(ctx)
            ctx.counters["events"] += found
            if self.loading.omega_dt > 0 and row < len(self.checks):
                self.checks[row]["loading_stiffened"] = self.loading.stabilize(ctx)

    def _update_ramps(self, ctx: StageContext) -> None:
        if self.batches.update_ramps(ctx):
            self._floor = None     # a batch that finished may break from now on

    # ------------------------------------------------------------- check
    def _ends(self, ctx: StageContext):
        particles, owned, contacts = ctx.engine.local_view()
        return contact_ends(contacts, particles, ctx.container.wall_curvature(), owned)

    def assess_global(self, ctx: StageContext):
        """The same criterion on the gathered contact table (what one rank would decide)."""
        p = ctx.engine.particles()
        ends = contact_ends(ctx.engine.contacts(), p, ctx.container.wall_curvature())
        return self.criterion.assess(ends, self._ignored(ends))

    def _ignored(self, ends):
        """Contact ends the criterion must not count: with sibling_contacts = "ignore", those
        between fragments of the same parent (the overlap the expansion made between them)."""
        if self.b.sibling_contacts != "ignore":
            return None
        return (ends.parent > 0) & (ends.parent == ends.parent_other)

    def _candidates(self, ctx: StageContext):
        ends = self._ends(ctx)
        a = self.criterion.assess(ends, self._ignored(ends))
        br = a.breaking
        local = (a.id[br], a.ratio[br], a.force[br], a.force_limit[br], a.other[br])
        ratio_max = float(a.ratio[a.eligible].max()) if a.eligible.any() else 0.0
        work = self.batches.growth_increment(ends)
        parts = ctx.engine.allgather((local, ratio_max, work))
        ratio_max = max(p[1] for p in parts)
        self.batches.book(ctx, np.sum([p[2] for p in parts], axis=0))
        ids, ratio, force, flim, other = (np.concatenate([p[0][k] for p in parts]) for k in range(5))
        if len(ids) == 0:
            return ids, ratio, force, flim, other, ratio_max
        # one row per particle: the largest ratio over ranks (a pair may be seen on two)
        sel = worst_per_particle(ids, ratio)
        return ids[sel], ratio[sel], force[sel], flim[sel], other[sel], ratio_max

    def _screened_out(self, ctx: StageContext) -> float | None:
        """The pre-screen: with no fragment growing, one LAMMPS-side maximum of the contact
        forces decides whether any contact can break; below the criterion's force floor the
        check ends there (returns max F / floor >= the largest F / F_lim; None: full check)."""
        # (during a static-solve hold the growing fragments are not eligible, and their contact
        # forces only raise the maximum: the screen stays a valid bound)
        busy = (self.growing and not self._in_hold) or self.batches.ended
        if not self.b.prescreen or busy or self.b.verify_decisions:
            return None
        if self._floor is None:
            self._floor = self.criterion.force_floor(ctx.engine.particles())
        bound = ctx.engine.max_contact_force() / self._floor
        return bound if bound < 1.0 else None

    @staticmethod
    def _blank_check(ctx: StageContext) -> dict:
        return dict(check_step=ctx.step, check_time=ctx.time, broken=0, ratio_max=0.0,
                    ke_before=np.nan, ke_after_ramp=np.nan, ke_bound=np.nan, hold_time=0.0,
                    relax_time=0.0, unbalanced_ratio=np.nan, fragments_moved_inside=0, screened=0,
                    in_hold=0, hold_steps=0, relax_steps=0, hold_end=0, stiffened=0,
                    loading_stiffened=0, contraction_min=1.0, hold_moving=0)

    def _assess(self, ctx: StageContext):
        """One check: its row in the checks table and, if particles break, their
        (ids, ratio, force, limit, other); None when nothing breaks."""
        screened = self._screened_out(ctx)
        if screened is not None:
            self.checks.append(dict(self._blank_check(ctx), ratio_max=screened, screened=1,
                                    in_hold=int(self._in_hold)))
            return None
        ids, ratio, force, flim, other, ratio_max = self._candidates(ctx)
        if self.b.verify_decisions:
            g = self.assess_global(ctx)
            expected = np.sort(g.id[g.breaking])
            if not np.array_equal(expected, ids):
                raise DecisionMismatch(f"step {ctx.step}: distributed breakage decision "
                                       f"{ids.tolist()} differs from the global one {expected.tolist()}")
        row = dict(self._blank_check(ctx), broken=len(ids), ratio_max=ratio_max,
                   in_hold=int(self._in_hold))
        self.checks.append(row)
        self.batches.evaluate_ended(ctx)
        if len(ids) == 0:
            return None
        return row, (ids, ratio, force, flim, other)

    def _check(self, ctx: StageContext) -> int:
        found = self._assess(ctx)
        if found is None:
            return 0
        self._replace(ctx, *found)
        n = len(found[1][0])
        if not ctx.expands_fragments:
            pass                       # the protocol ends the stage here: nothing to hold
        elif self.b.expansion == "quasi_static":
            IncrementalHold(self).solve(ctx)
        elif self.b.expansion == "static_solve":
            self._in_hold = True
            try:
                batches = self.hold.solve(ctx, list(self.growing))
            finally:
                self._in_hold = False
            self.batches.all_grown(batches)
            self._floor = None
        return n

    def book_growth_now(self, ctx: StageContext) -> None:
        """Book the growth work of every batch up to now (a hold ends; checks screened out
        during it booked none)."""
        self.batches.book(ctx, np.sum(ctx.engine.allgather(
            self.batches.growth_increment(self._ends(ctx))), axis=0))

    def assess_in_hold(self, ctx: StageContext):
        """A breakage check during a static-solve hold (every particle that is not part of
        the hold may break): what breaks, for :meth:`replace_in_hold` (None: nothing).
        The two are apart so that the hold can raise masses in between, from the same read
        of the contacts (a mass changes no force, so the decision is the same either way)."""
        return self._assess(ctx)

    def replace_in_hold(self, ctx: StageContext, found) -> list[dict]:
        """Replace what :meth:`assess_in_hold` found; returns the new batches, whose
        fragments join the hold."""
        if found is None:
            return []
        batch = self._replace(ctx, *found)
        ctx.counters["events"] += len(found[1][0])
        return [batch]

    def _replace(self, ctx: StageContext, row: dict, found) -> dict:
        """Replace the breaking particles by fragments (created at their inscribed radii,
        growing); log the events; returns the new batch."""
        engine = ctx.engine
        ids, ratio, force, flim, other = found
        row["ke_before"] = engine.kinetic_energy()
        # the state at breakage, before the replacement changes the forces
        load = ctx.loading_state()
        parents = engine.particles(ids)          # sorted by id, like ids
        # (the physical masses: the inertial ones may be scaled, in a hold or for loading)
        plan = plan_replacement(self.fragments, parents.id, parents.position, parents.radius,
                                parents.physical_mass, parents.velocity, parents.omega,
                                parents.generation, self.next_id, self.rng)
        self.next_id += len(plan.ids)
        centre, k = ctx.container.fit_inside(parents.position, parents.radius)
        everyone = engine.particles()
        k = np.minimum(k, clear_of_neighbours(centre, parents.id, parents.radius, everyone.id,
                                              everyone.position, everyone.radius))
        centre, k = largest_clear_sphere(parents.position, parents.id, parents.radius, centre, k,
                                         everyone.id, everyone.position, everyone.radius,
                                         ctx.container.clearance())
        moved = contract_fragments(plan, parents.position, centre, k)
        row["fragments_moved_inside"] = int(moved.sum())
        row["contraction_min"] = float(k.min())
        engine.delete_particles(parents.id)
        engine.create_particles(plan.ids, plan.position, plan.radius_start,
                                self.loading.of_size(plan.mass),
                                velocity=plan.velocity, generation=plan.generation,
                                parent=plan.parent_of, strength=self.strengths(2 * plan.radius_final),
                                growing=np.ones(len(plan.ids), np.int64),
                                true_mass=plan.mass if self.loading.d_scale > 0
                                else np.zeros(len(plan.ids)))
        engine.set_per_atom(plan.ids, omega=plan.omega)
        self.mass_min = min(self.mass_min, float(plan.mass.min()))
        self._floor = None
        batch = dict(ids=plan.ids, r0=plan.radius_start, r1=plan.radius_final,
                     start=ctx.time, check=row, work=0.0, growth_before=ctx.energy.growth_work,
                     centres=np.asarray(centre, float).reshape(-1, 3),   # (where a hold that
                     radii=np.asarray(parents.radius, float))            # moves a region looks)
        self.batches.add(batch, ctx.time)
        m = self.fragments.count
        for k, pid in enumerate(parents.id):
            self.events.append(dict(
                step=ctx.step, time=ctx.time, displacement=load["displacement"],
                stress_vertical=load["stress_vertical"], parent_id=int(pid),
                generation=int(parents.generation[k]), parent_diameter=2 * float(parents.radius[k]),
                force=float(force[k]), force_limit=float(flim[k]), ratio=float(ratio[k]),
                contact=int(min(other[k], 0)), other_id=int(other[k]), fragments=m,
                first_fragment_id=int(plan.ids[k * m]), in_hold=int(self._in_hold)))
        return batch

    # ------------------------------------------------------------- checkpoints
    def get_state(self) -> dict:
        """Everything needed to continue exactly as an uninterrupted run (JSON-ready)."""
        return dict(rng=self.rng.bit_generator.state, next_id=self.next_id, mass_min=self.mass_min,
                    mass_total0=self.mass_total0, radius_min0=self.radius_min0,
                    next_check=self.next_check, events=_columns(self.events),
                    checks=_columns(self.checks), **self.batches.get_state(self.checks))

    def set_state(self, st: dict) -> None:
        self.rng.bit_generator.state = st["rng"]
        self.next_id, self.mass_min = st["next_id"], st["mass_min"]
        self.mass_total0, self.radius_min0 = st["mass_total0"], st["radius_min0"]
        self.next_check = st["next_check"]
        self.events, self.checks = _rows(st["events"]), _rows(st["checks"])
        for row in self.checks:
            # counters a checkpoint of an older pycrush has not got: nothing of the kind
            # happened in that run, so 0 is their value
            for key in ("stiffened", "loading_stiffened", "hold_moving"):
                row.setdefault(key, 0)
            row.setdefault("contraction_min", np.nan)   # not recorded then
        self.batches.set_state(st, self.checks)
        self._floor = None

    # ------------------------------------------------------------- output
    def tables(self) -> dict[str, dict[str, np.ndarray]]:
        out = {}
        if self.events:
            out["events"] = {k: np.array([e[k] for e in self.events]) for k in EVENT_UNITS}
        if self.checks:
            out["checks"] = {k: np.array([c[k] for c in self.checks]) for k in CHECK_UNITS}
        return out


def _columns(rows: list[dict]) -> dict | list:
    """Rows of equal keys as {key: [values]} for the checkpoint (the keys once, not once a
    row: checkpoint.json of a paper-scale run was 2.1 MB by 12 % strain, mostly check rows);
    rows with other key sets as they are."""
    if not rows or any(r.keys() != rows[0].keys() for r in rows):
        return list(rows)
    return {"columns": {k: [r[k] for r in rows] for k in rows[0]}}


def _rows(state: dict | list) -> list[dict]:
    """The inverse of :func:`_columns` (and a checkpoint written before it: a list)."""
    if isinstance(state, dict):
        cols = state["columns"]
        keys = list(cols)
        return [dict(zip(keys, values)) for values in zip(*(cols[k] for k in keys))]
    return [dict(r) for r in state]

