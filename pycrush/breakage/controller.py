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

import sys

import numpy as np

from ..config import Config
from ..fragments import load_pattern, study_configuration
from .criterion import Assessment, assess, effective_modulus
from .replacement import confine_to_cylinder, plan_replacement, ramp_radius
from .strength import particle_strengths

EVENT_UNITS = {"step": "", "time": "s", "displacement": "m", "stress_vertical": "Pa",
               "parent_id": "", "generation": "",
               "parent_diameter": "m", "force": "N", "force_limit": "N", "ratio": "",
               "contact": "0 particle, -1 bottom, -2 top, -3 side", "other_id": "",
               "fragments": "", "first_fragment_id": ""}
CHECK_UNITS = {"check_step": "", "check_time": "s", "broken": "", "ratio_max": "",
               "ke_before": "J", "ke_after_ramp": "J", "ke_bound": "J",
               "fragments_moved_inside": ""}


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
        still = []
        for batch in self.growing:
            age = step - batch["start"]
            r = ramp_radius(batch["r0"], batch["r1"], age, self.b.ramp_steps)
            done = age >= self.b.ramp_steps
            session.set_per_atom(batch["ids"], radius=r,
                                 growing=np.zeros(len(r), np.int64) if done else None)
            if done:
                ke = session.kinetic_energy()
                bound = self.b.ramp_energy_factor * self.ramp_work(test)
                batch["check"]["ke_after_ramp"] = ke
                batch["check"]["ke_bound"] = bound
                if ke > bound:
                    msg = (f"step {step}: kinetic energy after a fragment ramp-up is {ke:.3g} J, "
                           f"above {self.b.ramp_energy_factor:g} x the plate work of one ramp "
                           f"({bound:.3g} J): the ramp may be too short "
                           f"([breakage].ramp_steps = {self.b.ramp_steps})")
                    self.warnings.append(msg)
                    if test.is_root:
                        print(f"\npycrush: warning: {msg}", file=sys.stderr)
            else:
                still.append(batch)
        self.growing = still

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
    def assess_local(self, session) -> Assessment:
        ends = session.local_contact_ends()
        return assess(ends["pid"], ends["other"], ends["force"], ends["r_particle"],
                      ends["r_other"], ends["strength"], ends["growing"], e_star=self.e_star,
                      cylinder_radius=self.cfg.specimen.radius, d_limit=self.d_limit,
                      area_radius=self.b.area_radius)

    def assess_global(self, session) -> Assessment:
        """The same criterion on the gathered contact table (what one rank would decide)."""
        p = session.particles()
        c = session.contacts(p)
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
        a = self.assess_local(session)
        br = a.breaking
        local = (a.id[br], a.ratio[br], a.force[br], a.force_limit[br], a.other[br])
        ratio_max = float(a.ratio[a.eligible].max()) if a.eligible.any() else 0.0
        parts = session.allgather((local, ratio_max))
        ratio_max = max(p[1] for p in parts)
        cat = [np.concatenate([p[0][k] for p in parts]) for k in range(5)]
        ids, ratio, force, flim, other = cat
        if len(ids) == 0:
            return ids, ratio, force, flim, other, ratio_max
        # one row per particle: the largest ratio over ranks (a pair may be seen on two)
        order = np.lexsort((ratio, ids))
        last = np.r_[ids[order][1:] != ids[order][:-1], True]
        sel = order[last]
        return ids[sel], ratio[sel], force[sel], flim[sel], other[sel], ratio_max

    def _check(self, test) -> int:
        session = test.session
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
                   ke_bound=np.nan, fragments_moved_inside=0)
        self.checks.append(row)
        self.last_ratio_max = ratio_max
        if len(ids) == 0:
            return 0
        row["ke_before"] = session.kinetic_energy()
        parents = session.particles_by_id(ids)   # sorted by id, like ids
        plan = plan_replacement(self.fragments, parents.id, parents.position, parents.radius,
                                parents.mass, parents.velocity, parents.omega,
                                parents.generation, self.next_id, self.rng)
        self.next_id += len(plan.ids)
        plan.position, moved = confine_to_cylinder(plan.position, plan.radius_start,
                                                   self.cfg.specimen.radius,
                                                   test.plate_z("bottom"), test.plate_z("top"))
        row["fragments_moved_inside"] = int(moved.sum())
        session.delete_particles(parents.id)
        session.create_particles(plan.ids, plan.position, plan.radius_start, plan.mass,
                                 velocity=plan.velocity, generation=plan.generation,
                                 parent=plan.parent_of, strength=self.strengths(2 * plan.radius_final),
                                 growing=np.ones(len(plan.ids), np.int64))
        session.set_per_atom(plan.ids, omega=plan.omega)
        self.mass_min = min(self.mass_min, float(plan.mass.min()))
        self.growing.append(dict(ids=plan.ids, r0=plan.radius_start, r1=plan.radius_final,
                                 start=session.step, check=row))
        m = self.fragments.count
        disp = test.displacement()
        stress = float(np.mean(test.plate_stresses()))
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
                    checks=self.checks, warnings=self.warnings,
                    growing=[dict(ids=b["ids"].tolist(), r0=b["r0"].tolist(), r1=b["r1"].tolist(),
                                  start=b["start"], check=self.checks.index(b["check"]))
                             for b in self.growing])

    def set_state(self, st: dict) -> None:
        self.rng.bit_generator.state = st["rng"]
        self.next_id, self.mass_min = st["next_id"], st["mass_min"]
        self.mass_total0, self.radius_min0 = st["mass_total0"], st["radius_min0"]
        self.steps_since_check = st["steps_since_check"]
        self.events = [dict(e) for e in st["events"]]
        self.checks = [dict(c) for c in st["checks"]]
        self.warnings = list(st["warnings"])
        self.growing = [dict(ids=np.array(b["ids"], np.int64), r0=np.array(b["r0"]),
                             r1=np.array(b["r1"]), start=b["start"], check=self.checks[b["check"]])
                        for b in st["growing"]]

    # ------------------------------------------------------------- output
    def tables(self) -> dict[str, dict[str, np.ndarray]]:
        out = {}
        if self.events:
            out["events"] = {k: np.array([e[k] for e in self.events]) for k in EVENT_UNITS}
        if self.checks:
            out["checks"] = {k: np.array([c[k] for c in self.checks]) for k in CHECK_UNITS}
        return out

    units = {**EVENT_UNITS, **CHECK_UNITS}
