"""BreakageController: the compression loop's breakage hook.

Between chunks it (1) ramps up the radii of growing fragments, (2) every
``check_interval`` steps evaluates the criterion and replaces broken particles, and
(3) keeps the event and check logs. It talks to LAMMPS only through the session API.

MPI: each rank assesses its own contact ends (pair partners may be ghosts); only the
candidates (id, ratio, force, limit, other) are exchanged, so communication grows with
the number of breaking particles, not with the number of contacts. Every rank then makes
the same decisions from the same gathered candidates and parent data, and issues the same
delete/create commands with the same explicit ids.
"""
from __future__ import annotations

import numpy as np

from ..config import Config
from ..fragments import load_pattern, study_configuration
from .criterion import Assessment, assess, effective_modulus, limit_force
from .replacement import contract_fragments, fit_in_container, plan_replacement, ramp_radius
from .strength import particle_strengths

EVENT_UNITS = {"step": "", "time": "s", "displacement": "m", "stress_vertical": "Pa",
               "parent_id": "", "generation": "",
               "parent_diameter": "m", "force": "N", "force_limit": "N", "ratio": "",
               "contact": "0 particle, -1 bottom, -2 top, -3 side", "other_id": "",
               "fragments": "", "first_fragment_id": ""}
CHECK_UNITS = {"check_step": "", "check_time": "s", "broken": "", "ratio_max": "",
               "ke_before": "J", "ke_after_ramp": "J", "ke_bound": "J",
               "fragments_moved_inside": "fragments of parents contracted into the container",
               "screened": "1: the pre-screen ended the check (ratio_max is then an upper bound)"}


class DecisionMismatch(RuntimeError):
    """The ranks' breakage decision differs from the global assessment (a bug, never physics)."""


class BreakageController:
    def __init__(self, cfg: Config):
        b = cfg.breakage
        self.cfg = cfg
        self.b = b
        self.fragments = load_pattern(b.pattern_file) if b.pattern_file \
            else study_configuration(b.configuration)
        self.rng = np.random.default_rng(b.seed)
        self.e_star = effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio)
        self.d_limit = b.comminution_limit * cfg.specimen.d_min
        self.density = cfg.simulation_density
        self.events: list[dict] = []
        self.checks: list[dict] = []
        self.growing: list[dict] = []     # batches: ids, r0, r1, start step, check row
        self.ended: list[dict] = []       # batches whose ramp ended since the last check
        self.growth_work = 0.0            # work done by fragment growth so far [J]
        self.steps_since_check = 0
        self.warnings: list[str] = []

    # ------------------------------------------------------------- strength
    def strengths(self, diameter: np.ndarray) -> np.ndarray:
        b = self.b
        return particle_strengths(diameter, b.strength, b.reference_diameter, b.weibull_modulus,
                                  b.strength_distribution, self.rng)

    # ------------------------------------------------------------- hook API
    def setup(self, test) -> None:
        session = test.session
        p = session.particles()
        session.set_per_atom(p.id, strength=self.strengths(2 * p.radius))
        self.next_id = int(p.id.max()) + 1
        self.mass_min = float(p.mass.min())
        self.mass_total0 = float(p.mass.sum())
        self.radius_min0 = self._mass_radius(self.mass_min)

    def chunk_steps(self) -> int:
        """Steps to run before the next call: short while fragments grow."""
        to_check = max(1, self.b.check_interval - self.steps_since_check)
        if self.growing:
            return min(self.b.ramp_update_every, to_check)
        return to_check

    def _mass_radius(self, mass: float) -> float:
        return float((3 * mass / (4 * np.pi * self.density)) ** (1 / 3))

    def radius_min(self, test) -> float:
        """Radius that sets the time step: that of the lightest particle at nominal density.

        A growing fragment already carries its final mass, so its stiffness-to-mass ratio is
        below that of the final sphere; the final (mass-equivalent) radius is the safe one.
        With adaptive_timestep off the step stays that of the initial specimen.
        """
        if not self.b.adaptive_timestep:
            return self.radius_min0
        return self._mass_radius(self.mass_min)

    def after_chunk(self, test, steps: int) -> int:
        self.steps_since_check += steps
        if self.growing:
            self._update_ramps(test)
        if self.steps_since_check >= self.b.check_interval:
            self.steps_since_check = 0
            return self._check(test)
        return 0

    # ------------------------------------------------------------- ramps
    def _update_ramps(self, test) -> None:
        session = test.session
        step = session.step
        still, ids, radii, finished = [], [], [], []
        for batch in self.growing:
            age = step - batch["start"]
            r = ramp_radius(batch["r0"], batch["r1"], age, self.b.ramp_steps)
            done = age >= self.b.ramp_steps
            ids.append(batch["ids"])
            radii.append(r)
            batch["r_set"] = r
            (self.ended if done else still).append(batch)
            if done:
                finished.append(batch["ids"])
                self._floor = None     # the batch may break from now on
        # one call for every growing batch (one per batch cost 16 % of a breaking run)
        if ids:
            session.set_per_atom(np.concatenate(ids), radius=np.concatenate(radii))
        if finished:
            done_ids = np.concatenate(finished)
            session.set_per_atom(done_ids, growing=np.zeros(len(done_ids), np.int64))
        self.growing = still

    def _growth_increment(self, ends: dict) -> np.ndarray:
        """This rank's growth work per batch since the last check [J] (growing, then ended).

        For every fragment: the radius gained since the last check times the sum of its normal
        contact forces now. Forces rise as a fragment grows, so the end-of-interval force
        over-estimates the work: a conservative energy budget. Only ends of particles this rank
        owns count, so the sum over ranks counts every contact end once."""
        batches = self.growing + self.ended
        mine = ends["local"]
        ids, force = ends["pid"][mine], ends["force"][mine]
        work = np.zeros(len(batches))
        for n, batch in enumerate(batches):
            r_set = batch.get("r_set", batch["r0"])
            dr = r_set - batch.get("r_done", batch["r0"])
            batch["r_done"] = r_set
            order = np.argsort(batch["ids"])
            k = np.clip(np.searchsorted(batch["ids"][order], ids), 0, len(order) - 1)
            hit = batch["ids"][order][k] == ids
            f_sum = np.bincount(order[k[hit]], weights=force[hit], minlength=len(order))
            work[n] = float(np.sum(dr * f_sum))
        return work

    def _book_growth(self, work: np.ndarray) -> None:
        for batch, w in zip(self.growing + self.ended, work):
            batch["work"] = batch.get("work", 0.0) + float(w)
        self.growth_work += float(np.sum(work))

    def _evaluate_ended_ramps(self, test) -> None:
        """Kinetic energy after each ramp that ended since the last check, against the energy
        fed in during that ramp: the plates' work over the ramp and the batch's growth work."""
        if not self.ended:
            return
        session = test.session
        ke = session.kinetic_energy()
        for batch in self.ended:
            # the specimen's kinetic energy is global: compare it with everything fed in during
            # this ramp, by the plates and by every batch growing meanwhile
            growth = self.growth_work - batch.get("growth_before", 0.0)
            bound = self.b.ramp_energy_factor * (self.ramp_work(test) + growth)
            batch["check"]["ke_after_ramp"] = ke
            batch["check"]["ke_bound"] = bound
            if ke > bound:
                msg = (f"step {session.step}: kinetic energy after a fragment ramp-up is {ke:.3g} J, "
                       f"above {self.b.ramp_energy_factor:g} x the energy fed in during the ramp "
                       f"(plate work {self.ramp_work(test):.3g} J + growth work "
                       f"{growth:.3g} J): the ramp may be too short "
                       f"([breakage].ramp_steps = {self.b.ramp_steps})")
                self.warnings.append(msg)
                test.warn(msg)
        self.ended = []

    def ramp_work(self, test) -> float:
        """Work the plates do on the specimen during one ramp [J]: sigma_v A (2 v) T_ramp.

        Quasi-static loading means the specimen's kinetic energy stays small against the work
        fed in; a ramp that leaves more kinetic energy than the loading supplies over the same
        time dominates the dynamics (too short, or too large an expansion).
        """
        sb, st = test.plate_stresses()
        return float(0.5 * (sb + st) * test.area * 2 * self.cfg.compression.plate_speed
                     * self.b.ramp_steps * test.dt)

    # ------------------------------------------------------------- check
    def assess_local(self, session, ends: dict | None = None) -> Assessment:
        if ends is None:
            ends = session.local_contact_ends()
        return assess(ends["pid"], ends["other"], ends["force"], ends["r_particle"],
                      ends["r_other"], ends["strength"], ends["growing"], e_star=self.e_star,
                      cylinder_radius=self.cfg.specimen.radius, d_limit=self.d_limit,
                      area_radius=self.b.area_radius)

    def assess_global(self, session) -> Assessment:
        """The same criterion on the gathered contact table (what one rank would decide)."""
        p = session.particles()
        c = session.contacts(p, refresh=False)    # the step the local assessment saw
        k1 = np.searchsorted(p.id, c.id1)
        pair = c.id2 >= 0
        k2 = np.searchsorted(p.id, np.where(pair, c.id2, p.id[0]))
        pid = np.concatenate([c.id1, c.id2[pair]])
        other = np.concatenate([c.id2, c.id1[pair]])
        force = np.concatenate([c.normal_force, c.normal_force[pair]])
        ka = np.concatenate([k1, k2[pair]])
        kb = np.concatenate([k2, k1[pair]])
        r_other = np.where(other >= 0, p.radius[kb], 0.0)
        return assess(pid, other, force, p.radius[ka], r_other, p.strength[ka], p.growing[ka],
                      e_star=self.e_star, cylinder_radius=self.cfg.specimen.radius,
                      d_limit=self.d_limit, area_radius=self.b.area_radius)

    def _candidates(self, session) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        ends = session.local_contact_ends()
        a = self.assess_local(session, ends)
        br = a.breaking
        local = (a.id[br], a.ratio[br], a.force[br], a.force_limit[br], a.other[br])
        ratio_max = float(a.ratio[a.eligible].max()) if a.eligible.any() else 0.0
        work = self._growth_increment(ends)
        parts = session.allgather((local, ratio_max, work))
        ratio_max = max(p[1] for p in parts)
        self._book_growth(np.sum([p[2] for p in parts], axis=0))
        cat = [np.concatenate([p[0][k] for p in parts]) for k in range(5)]
        ids, ratio, force, flim, other = cat
        if len(ids) == 0:
            return ids, ratio, force, flim, other, ratio_max
        # one row per particle: the largest ratio over ranks (a pair may be seen on two)
        order = np.lexsort((ratio, ids))
        last = np.r_[ids[order][1:] != ids[order][:-1], True]
        sel = order[last]
        return ids[sel], ratio[sel], force[sel], flim[sel], other[sel], ratio_max

    def _limit_floor(self, session) -> float:
        """A lower bound of F_lim over every particle that may break [N] (cached until the
        particles change): no contact force below it can break anything."""
        if getattr(self, "_floor", None) is None:
            p = session.particles()
            ok = (p.growing == 0) & (2 * p.radius >= self.d_limit) & (p.strength > 0)
            if not ok.any():
                self._floor = np.inf
            else:
                # R* of any contact of a particle is >= R (plates, side wall) or, seen by the
                # 'contact' convention, >= R r_min / (R + r_min) with the smallest partner
                r = p.radius[ok]
                if self.b.area_radius == "contact":
                    r = r * p.radius.min() / (r + p.radius.min())
                self._floor = float(np.min(limit_force(p.strength[ok], r, self.e_star)))
        return self._floor

    def _screened_out(self, test) -> float | None:
        """The pre-screen: with no fragment growing, one LAMMPS-side maximum of the contact
        forces decides whether any contact can break; below the floor the check ends there
        (returns the bound max F / floor >= the largest F / F_lim; None: do the full check)."""
        if not self.b.prescreen or self.growing or self.ended or self.b.verify_decisions:
            return None
        bound = test.session.max_contact_force() / self._limit_floor(test.session)
        return bound if bound < 1.0 else None

    def _check(self, test) -> int:
        session = test.session
        screened = self._screened_out(test)
        if screened is not None:
            self.checks.append(dict(check_step=session.step, check_time=session.time, broken=0,
                                    ratio_max=screened, ke_before=np.nan, ke_after_ramp=np.nan,
                                    ke_bound=np.nan, fragments_moved_inside=0, screened=1))
            return 0
        ids, ratio, force, flim, other, ratio_max = self._candidates(session)
        if self.b.verify_decisions:
            g = self.assess_global(session)
            expected = g.id[g.breaking]
            if not np.array_equal(np.sort(expected), ids):
                raise DecisionMismatch(f"step {session.step}: distributed breakage decision "
                                       f"{ids.tolist()} differs from the global one "
                                       f"{np.sort(expected).tolist()}")
            self.verified_checks = getattr(self, "verified_checks", 0) + 1
        row = dict(check_step=session.step, check_time=session.time, broken=len(ids),
                   ratio_max=ratio_max, ke_before=np.nan, ke_after_ramp=np.nan,
                   ke_bound=np.nan, fragments_moved_inside=0, screened=0)
        self.checks.append(row)
        self.last_ratio_max = ratio_max
        self._evaluate_ended_ramps(test)
        if len(ids) == 0:
            return 0
        row["ke_before"] = session.kinetic_energy()
        # the state at breakage, before the replacement changes the forces
        disp = test.displacement()
        stress = float(np.mean(test.plate_stresses()))
        parents = session.particles_by_id(ids)   # sorted by id, like ids
        plan = plan_replacement(self.fragments, parents.id, parents.position, parents.radius,
                                parents.mass, parents.velocity, parents.omega,
                                parents.generation, self.next_id, self.rng)
        self.next_id += len(plan.ids)
        centre, k = fit_in_container(parents.position, parents.radius, self.cfg.specimen.radius,
                                     test.plate_z("bottom"), test.plate_z("top"))
        moved = contract_fragments(plan, parents.position, centre, k)
        row["fragments_moved_inside"] = int(moved.sum())
        session.delete_particles(parents.id)
        session.create_particles(plan.ids, plan.position, plan.radius_start, plan.mass,
                                 velocity=plan.velocity, generation=plan.generation,
                                 parent=plan.parent_of, strength=self.strengths(2 * plan.radius_final),
                                 growing=np.ones(len(plan.ids), np.int64))
        session.set_per_atom(plan.ids, omega=plan.omega)
        self.mass_min = min(self.mass_min, float(plan.mass.min()))
        self._floor = None
        self.growing.append(dict(ids=plan.ids, r0=plan.radius_start, r1=plan.radius_final,
                                 start=session.step, check=row, work=0.0,
                                 growth_before=self.growth_work))
        m = self.fragments.count
        for k, pid in enumerate(parents.id):
            self.events.append(dict(
                step=session.step, time=session.time, displacement=disp, stress_vertical=stress,
                parent_id=int(pid),
                generation=int(parents.generation[k]), parent_diameter=2 * float(parents.radius[k]),
                force=float(force[k]), force_limit=float(flim[k]), ratio=float(ratio[k]),
                contact=int(min(other[k], 0)), other_id=int(other[k]), fragments=m,
                first_fragment_id=int(plan.ids[k * m])))
        return len(ids)

    # ------------------------------------------------------------- checkpoints
    def get_state(self) -> dict:
        """Everything needed to continue exactly as an uninterrupted run (JSON-ready)."""
        return dict(rng=self.rng.bit_generator.state, next_id=self.next_id, mass_min=self.mass_min,
                    mass_total0=self.mass_total0, radius_min0=self.radius_min0,
                    steps_since_check=self.steps_since_check, events=self.events,
                    checks=self.checks, warnings=self.warnings, growth_work=self.growth_work,
                    growing=[self._batch_state(b) for b in self.growing],
                    ended=[self._batch_state(b) for b in self.ended])

    def _batch_state(self, b: dict) -> dict:
        return dict(ids=b["ids"].tolist(), r0=b["r0"].tolist(), r1=b["r1"].tolist(),
                    r_set=np.asarray(b.get("r_set", b["r0"])).tolist(),
                    r_done=np.asarray(b.get("r_done", b["r0"])).tolist(), work=b.get("work", 0.0),
                    growth_before=b.get("growth_before", 0.0),
                    start=b["start"], check=self.checks.index(b["check"]))

    def _batch_from_state(self, b: dict) -> dict:
        return dict(ids=np.array(b["ids"], np.int64), r0=np.array(b["r0"]), r1=np.array(b["r1"]),
                    r_set=np.array(b["r_set"]), r_done=np.array(b["r_done"]), work=b["work"],
                    growth_before=b["growth_before"],
                    start=b["start"], check=self.checks[b["check"]])

    def set_state(self, st: dict) -> None:
        self.rng.bit_generator.state = st["rng"]
        self.next_id, self.mass_min = st["next_id"], st["mass_min"]
        self.mass_total0, self.radius_min0 = st["mass_total0"], st["radius_min0"]
        self.steps_since_check = st["steps_since_check"]
        self.events = [dict(e) for e in st["events"]]
        self.checks = [dict(c) for c in st["checks"]]
        self.warnings = list(st["warnings"])
        self.growth_work = st["growth_work"]
        self.growing = [self._batch_from_state(b) for b in st["growing"]]
        self.ended = [self._batch_from_state(b) for b in st["ended"]]

    # ------------------------------------------------------------- output
    def tables(self) -> dict[str, dict[str, np.ndarray]]:
        out = {}
        if self.events:
            out["events"] = {k: np.array([e[k] for e in self.events]) for k in EVENT_UNITS}
        if self.checks:
            out["checks"] = {k: np.array([c[k] for c in self.checks]) for k in CHECK_UNITS}
        return out

    units = {**EVENT_UNITS, **CHECK_UNITS}
