"""The held expansions: the static solve (``[breakage].expansion = "static_solve"``, the
default) and, at the end, the former incremental hold (``"quasi_static"``).

While the plates are held, the growth of new fragments and the relaxation after it are a
numerical solve for the static state the fragments reach inside their neighbourhood, not
material behaviour: what matters is the static equilibrium it ends in, not the path of
inertia. So, as PFC's "local time steps" do (density scaling for static solutions):

1. The walls stop and the time step becomes that of the original grains; every particle
   lighter than the lightest original grain gets the mass that makes it stable at that
   step (m x (r_ref / r_m)^2, r_m its mass radius; rotational inertia follows the mass).
   That rule of size alone is not enough: a Hertz contact stiffens with its overlap, and the
   fragments, grown back to their parent's mass, overlap their siblings by up to a fifth of
   their radius. So after every run of the hold each particle's mass is also raised, where
   needed, to the one that keeps its stiffest mode (from the normal forces of its contacts
   now, :func:`contact_stiffness`) at omega dt <= ``hold_stable_omega_dt``
   (:func:`stable_masses`).
   Without it, 1 % of the holds ran to the step cap in a limit cycle at the integrator's
   stability limit (docs/convergence-static_solve.md, "Holds that never ended").
2. Every fragment of the batch grows continuously, every step, from its inscribed radius
   to its final one inside LAMMPS (``Engine.start_growth``), over ``hold_ramp_steps``
   steps: no increments, so no overlap jumps between tangent siblings.
3. Then LAMMPS runs until the fragments and the particles touching them are static
   (``Engine.set_halt``: unbalanced ratio below ``hold_tolerance`` and none of them faster
   than ``hold_speed_m_s``), at most ``hold_max_steps`` steps (the cap; its share is in
   the checks table).
4. Breakage checks go on at the check interval for every particle that is not part of a
   growing batch: a neighbour loaded past its strength by the growth breaks when it gets
   there (not at the first check after the hold, up to twice its strength), and its
   fragments join the hold (their ramp starts then; the halt waits for them).
5. The true masses come back exactly, the walls go on, the fragments may break from now on.

With ``hold_region_radii`` k > 0 only a region moves in the hold: every particle within k
parent radii of a breaking parent's surface (and the fragments, and whatever the halt rule
looks at); the rest is frozen at rest and its contacts among themselves are not computed
(``Engine.freeze_except``), so a hold costs the region's contacts instead of the specimen's.
A batch that breaks off during the hold adds its own region. The frozen particles' contact
forces are still checked. After the hold the particles that stayed frozen get back the
velocities and spins they had before it: outside the region the hold took no time.

Every fragment of a hold counts as growing until the hold ends: the paper exempts fragments
from breakage while the internal cycle removes their internal stress.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..mechanics import RAMP_PROFILES, effective_modulus, ramp_fraction, ramp_time_fraction
from ..run.hooks import StageContext
from ..state import positions_in_sorted
from .replacement import ramp_radius

if TYPE_CHECKING:
    from .hook import BreakageHook

HALT_EVERY = 10           # steps between the halt rule's evaluations inside LAMMPS
END_TOLERANCE, END_CAP = 1, 2
NO_CONTACT_RATIO = 1e100    # the rule's ratio with no contact in the group (its scale is 1e-300)


def hold_masses(mass: np.ndarray, density: float, r_ref: float) -> np.ndarray:
    """Masses that make every particle stable at the Rayleigh step of a sphere of radius
    ``r_ref``: the Rayleigh step is proportional to r sqrt(rho), so a particle of mass
    radius r_m < r_ref gets the density rho (r_ref / r_m)^2; heavier ones keep theirs."""
    mass = np.asarray(mass, float)
    r_m = (3.0 * mass / (4.0 * np.pi * density)) ** (1.0 / 3.0)
    return mass * np.maximum(1.0, (r_ref / r_m) ** 2)


def contact_stiffness(ids: np.ndarray, radius: np.ndarray, contacts, youngs_star: float) -> np.ndarray:
    """Sum of the Hertz normal stiffnesses of each particle's contacts [N/m], from their normal
    forces: k_n = dF/d(overlap) = 2 E* a, with the contact radius a = (3 F R* / (4 E*))^(1/3)
    of the same law (pair granular hertz/material; gran/hertz/history has the same stiffness).
    ``ids`` sorted, ``radius`` theirs; walls count as flat (R* = R: for the side wall's concave
    inside this underestimates a by (1 - R/Rc)^(1/3), a few %)."""
    ids = np.asarray(ids, np.int64)
    k = np.zeros(len(ids))
    if not len(contacts) or not len(ids):
        return k
    pair = contacts.id2 > 0
    i1, ok1 = _index(ids, contacts.id1)
    i2, ok2 = _index(ids, np.where(pair, contacts.id2, contacts.id1))
    keep = ok1 & ok2
    i1, i2, pair, force = i1[keep], i2[keep], pair[keep], contacts.normal_force[keep]
    r1 = radius[i1]
    r_star = np.where(pair, r1 * radius[i2] / (r1 + radius[i2]), r1)
    kn = 2.0 * youngs_star * np.cbrt(3.0 * np.maximum(force, 0.0) * r_star / (4.0 * youngs_star))
    np.add.at(k, i1, kn)
    np.add.at(k, i2[pair], kn[pair])
    return k


def _index(ids: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions of ``values`` in the sorted ``ids``, and which of them are there."""
    return positions_in_sorted(ids, values)


def rotation_factor(poisson_ratio: float) -> float:
    """How much stiffer than its translation a sphere's rotation is, per unit of normal
    stiffness: omega_rot^2 = sum k_t r^2 / (0.4 m r^2) = 2.5 kappa sum k_n / m with Mindlin's
    k_t / k_n = kappa = 2 (1 - nu) / (2 - nu) (0.82 at nu = 0.3); at least 1 (translation)."""
    return max(1.0, 2.5 * 2.0 * (1.0 - poisson_ratio) / (2.0 - poisson_ratio))


def stable_masses(mass: np.ndarray, stiffness: np.ndarray, dt: float, rot_factor: float,
                  omega_dt: float) -> np.ndarray:
    """The masses, raised where needed so that the bound omega^2 = 2 rot_factor sum k_n / m of
    each particle's stiffest mode (the factor 2: its neighbours' coupling, Gershgorin's bound
    for neighbours of like stiffness per mass) gives omega dt <= ``omega_dt``."""
    need = 2.0 * rot_factor * np.asarray(stiffness, float) * dt * dt / (omega_dt * omega_dt)
    return np.maximum(np.asarray(mass, float), need)


def motion_after_mass_change(velocity: np.ndarray, omega: np.ndarray, mass_before: np.ndarray,
                             mass_after: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and spins of particles whose inertial mass changes, chosen so that the change
    adds no kinetic energy. A mass that rises keeps its momentum and, as LAMMPS' rotational
    inertia 0.4 m r^2 follows the mass, its angular momentum: velocity and spin fall by
    m_before / m_after, and so does the kinetic energy. A mass that falls keeps its velocity
    and spin (its momentum kept would raise the energy by m_before / m_after). Before
    2026-12-24 the spin was never rescaled, so every mass raised by stiffen() raised its
    rotational energy in proportion, and the hold's size rule raised both energies."""
    shrink = np.minimum(1.0, np.asarray(mass_before, float) / np.asarray(mass_after, float))
    return np.asarray(velocity) * shrink[:, None], np.asarray(omega) * shrink[:, None]


def keep_angular_momentum(engine, batches: list[dict], now: float) -> None:
    """Growth keeps each growing fragment's angular momentum. LAMMPS grows a radius (fix adapt
    diameter, mass no) with the spin as it was, so the rotational inertia 0.4 m r^2, the
    angular momentum and the rotational energy rose with r^2: x16 for a fragment grown from
    its inscribed radius to 4x that (2026-12-24, paper scale: four sibling fragments spinning
    at 5e7 rad/s went from 6 to 60 J each while they grew, 224 J with the specimen's). So
    after every run each growing fragment's spin becomes omega (r_before / r_now)^2, r_before
    its radius at the last correction (``batch["r_spin"]``, set at the start of its ramp;
    None once the ramp has ended and the last correction is made). One read of the growing
    fragments per run."""
    live = [bt for bt in batches if bt.get("r_spin") is not None]
    if not live:
        return
    ids = np.concatenate([bt["ids"] for bt in live])
    before = np.concatenate([bt["r_spin"] for bt in live])
    p = engine.particles(ids)
    k = p.rows(ids)
    radius, omega = p.radius[k], p.omega[k]
    factor = (before / radius) ** 2
    change = factor < 1.0
    if change.any():
        engine.set_per_atom(ids[change], omega=omega[change] * factor[change, None])
    for bt, r in zip(live, np.split(radius, np.cumsum([len(bt["ids"]) for bt in live])[:-1])):
        bt["r_spin"] = None if bt.get("ramp_done") else r
        bt["ramp_done"] = bt["hold_t1"] <= now


def stiffen(engine, youngs_star: float, rot_factor: float, dt: float,
            omega_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Raise, inside LAMMPS, the inertial mass of every particle whose contacts as they are now
    make it unstable at step ``dt`` (:func:`stable_masses`); momentum and angular momentum are
    kept (:func:`motion_after_mass_change`), so no energy is added, and the physical mass
    goes to true_mass. Returns the ids raised and their masses before."""
    none = np.zeros(0, np.int64), np.zeros(0)
    c = engine.contacts()
    if not len(c):
        return none
    ids = np.unique(np.concatenate([c.id1, c.id2[c.id2 > 0]]))
    everyone = engine.particles()          # (the read the contacts were made from)
    p = everyone.take(everyone.rows(ids))
    k = contact_stiffness(p.id, p.radius, c, youngs_star)
    m = stable_masses(p.mass, k, dt, rot_factor, omega_dt)
    change = m > p.mass * (1.0 + 1e-12)
    if not change.any():
        return none
    velocity, omega = motion_after_mass_change(p.velocity[change], p.omega[change],
                                               p.mass[change], m[change])
    engine.set_per_atom(p.id[change], mass=m[change], true_mass=p.physical_mass[change],
                        velocity=velocity, omega=omega)
    return p.id[change], p.mass[change]


class StaticHold:
    """One hold at a time, run by the breakage hook when a check breaks particles."""

    def __init__(self, hook: "BreakageHook"):
        self.hook = hook
        self.b = hook.b
        self.saved: dict[int, float] = {}       # inertial masses before the hold scaled them
        self.scaled_total = 0                   # particle-holds with a scaled mass (tests)
        self.stiffened: set[int] = set()        # particles raised by stable_masses, this hold
        m = hook.cfg.material
        self.youngs_star = effective_modulus(m.youngs_modulus, m.poisson_ratio)
        self.rot_factor = rotation_factor(m.poisson_ratio)
        # [breakage].hold_stable_omega_dt, 0.8 by default: velocity Verlet is stable below
        # omega dt = 2, and with the contact damping of restitution 0.5 (damping ratio 0.21)
        # below 2 (sqrt(1 + 0.21^2) - 0.21) = 1.62; stable_masses' bound is an upper one (it
        # adds the neighbours' coupling as if they were pinned against the particle), and
        # the most loaded original grains reach about 0.7 at the hold's step. Fragments held
        # in a limit cycle had 1.6.
        self.omega_dt = self.b.hold_stable_omega_dt
        self.moving = np.zeros(0, np.int64)     # hold_region_radii > 0: who moves in this hold
        # and the neighbour skin while it moves (None: the loading's), [numerics].region_hold_
        # skin_factor; what a radius grows in a run stays bound by the loading's (_chunk)
        n = hook.cfg.numerics
        self.region_skin = n.region_hold_skin_factor * n.neighbor_skin_fraction * \
            hook.cfg.specimen.d_min if n.region_hold_skin_factor != 1.0 else None
        self._paused = None                     # (ids, velocity, omega) frozen at its start

    # ------------------------------------------------------------------ masses
    def _scale(self, ctx: StageContext, ids: np.ndarray | None = None) -> None:
        """Hold masses for ``ids`` (None: every particle), from their physical masses; the
        inertial masses they had are kept to come back, and the physical mass is written to
        each scaled particle's true_mass (so a parent breaking during the hold hands on its
        physical mass, not its hold mass). Momentum and angular momentum are kept, so the
        scaling adds no kinetic energy (it raised it by the mass ratio before 2026-12-24)."""
        if not self.b.hold_mass_scaling:
            return
        engine = ctx.engine
        p = engine.particles(ids)
        physical = p.physical_mass
        scaled = np.maximum(hold_masses(physical, self.hook.density, self.hook.radius_min0), p.mass)
        change = scaled != p.mass
        if not change.any():
            return
        for i, m in zip(p.id[change], p.mass[change]):
            self.saved.setdefault(int(i), float(m))
        velocity, omega = motion_after_mass_change(p.velocity[change], p.omega[change],
                                                   p.mass[change], scaled[change])
        engine.set_per_atom(p.id[change], mass=scaled[change], true_mass=physical[change],
                            velocity=velocity, omega=omega)
        self.scaled_total += int(change.sum())

    @property
    def _stabilizing(self) -> bool:
        return self.b.hold_mass_scaling and self.omega_dt > 0.0

    def _stabilize(self, ctx: StageContext, dt: float) -> None:
        """Raise the mass of every particle whose contacts, as they are now, make it unstable
        at the hold's step (:func:`stable_masses`); momentum and angular momentum are kept
        (velocity and spin fall in proportion), so no energy is added. Masses only rise
        within a hold."""
        if not self._stabilizing:
            return
        ids, before = stiffen(ctx.engine, self.youngs_star, self.rot_factor, dt, self.omega_dt)
        for i, m0 in zip(ids, before):
            self.saved.setdefault(int(i), float(m0))
        self.stiffened.update(int(i) for i in ids)

    def _restore(self, ctx: StageContext) -> None:
        """The inertial masses of before the hold, bit for bit (they only fall here, so the
        velocities and spins stay: no kinetic energy added)."""
        if not self.saved:
            return
        ids = np.fromiter(self.saved, np.int64)
        ids = ids[np.isin(ids, ctx.engine.particles(ids).id)]   # broken ones are gone
        ctx.engine.set_per_atom(ids, mass=np.array([self.saved[int(i)] for i in ids]))
        self.saved = {}

    # ------------------------------------------------------------------ the solve
    def _chunk(self, ctx: StageContext, dt: float, check_steps: int, batches: list[dict]) -> int:
        """Steps of the next run: the check interval, shorter while fragments grow so that
        no radius grows by more than ``hold_growth_per_run`` of the neighbour skin within one
        run (growing radii never trigger a neighbour rebuild by themselves: the engine builds
        the lists again whenever a radius has grown that much, or at each run's start where
        it cannot; a pair of growing particles closes by twice that, the rest of the skin
        covers their motion).
        A check follows every run, so this also sets how often particles are checked while
        fragments grow: at 0.25 instead of 0.125, 18 % fewer breakages were found in holds
        (docs/convergence-static_solve.md). A linear ramp
        grows at one rate; along another profile the bound follows the growth the profile
        makes from now on (ease_out: short runs first, longer ones as it slows), so that it
        needs as many runs as a linear ramp of the same length, not those of its peak rate."""
        growing = [bt for bt in batches if bt["hold_t1"] > ctx.time]
        if not growing:
            return check_steps
        bound = self.b.hold_growth_per_run * self.hook.neighbor_skin   # [m] in one run
        profile = self.b.hold_ramp_profile
        if profile == "linear":
            rate = max(bt["rate"] for bt in growing)
            if rate <= 0.0:
                return check_steps
            return max(1, min(check_steps, int(bound / (rate * dt))))
        steps = check_steps
        for bt in growing:
            span = bt["hold_t1"] - bt["hold_t0"]
            u0 = (ctx.time - bt["hold_t0"]) / span
            y1 = ramp_fraction(u0, profile) + bound / max(bt["dr"], 1e-300)
            u1 = 1.0 if y1 >= 1.0 else float(ramp_time_fraction(y1, profile))
            steps = min(steps, int((u1 - u0) * span / dt))
        return max(1, steps)

    def solve(self, ctx: StageContext, batches: list[dict]) -> list[dict]:
        """Hold the walls and solve for the static state of ``batches`` (and of every batch
        that breaks off meanwhile; all of them are returned); see the module docstring."""
        hook, b, engine = self.hook, self.b, ctx.engine
        held = {w: engine.wall_velocity(w) for w in ctx.container.walls}
        for w in held:
            engine.set_wall_velocity(w, 0.0)
        dt = b.hold_timestep_factor * ctx.stable_timestep(hook.radius_min0)
        engine.set_timestep(dt)
        self._scale(ctx)
        self.stiffened = set()
        ramp = b.hold_ramp_steps * dt
        check_steps = max(1, math.ceil(b.check_interval_s / dt - 1e-9))
        t0, steps, relax_steps, ended = ctx.time, 0, 0, 0
        in_hold = list(batches)
        for batch in in_hold:
            self._start(ctx, batch, ramp)
        growing_ids = np.concatenate([bt["ids"] for bt in in_hold])
        self._move(ctx, in_hold)
        halting = False
        while True:
            want = self._chunk(ctx, dt, check_steps, in_hold)
            if halting:
                want = min(want, b.hold_max_steps - relax_steps)
            ran = engine.run(want)
            steps += ran
            if halting:
                relax_steps += ran
            # one read of the contacts per run, shared by the breakage check (its pre-screen
            # included) and the masses; the check decides before masses change (they change
            # no force) and the masses are raised before any replacement, as always
            self._update_radii(ctx, in_hold)
            if self._stabilizing:
                engine.contacts()
            found = hook.assess_in_hold(ctx)
            self._stabilize(ctx, dt)
            new = hook.replace_in_hold(ctx, found)
            keep_angular_momentum(engine, in_hold, ctx.time)
            if new:
                for batch in new:
                    self._scale(ctx, batch["ids"])
                    self._start(ctx, batch, ramp)
                in_hold += new
                growing_ids = np.concatenate([growing_ids] + [bt["ids"] for bt in new])
                self._move(ctx, new)
                if halting:
                    engine.clear_halt()
                    halting = False
                continue
            grown = all(bt["hold_t1"] <= ctx.time + 1e-6 * dt for bt in in_hold)
            if not halting and grown:
                self._finish_growth(ctx, in_hold)
                members = self._neighbourhood(ctx, growing_ids)
                self._move(ctx, [], members)
                engine.set_halt(members, b.hold_tolerance, b.hold_speed_m_s, HALT_EVERY)
                halting, relax_steps = True, 0
                continue
            if halting:
                ratio, speed = engine.halt_measure()
                if ratio < b.hold_tolerance and speed < b.hold_speed_m_s:
                    ended = END_TOLERANCE
                    break
                if relax_steps >= b.hold_max_steps:
                    ended = END_CAP
                    break
                if ratio > NO_CONTACT_RATIO:
                    # a force on the group but no contact inside it: a member now touches a
                    # particle that was not in the neighbourhood when it was taken (a
                    # fragment that flew off and landed). Take the neighbourhood again;
                    # left alone such holds ran to the cap (2 of 173 at paper scale)
                    members = self._neighbourhood(ctx, growing_ids)
                    self._move(ctx, [], members)
                    engine.set_halt(members, b.hold_tolerance, b.hold_speed_m_s, HALT_EVERY)
        engine.clear_halt()
        hook.book_growth_now(ctx)
        self._restore(ctx)
        moved = self._thaw(ctx)
        engine.set_per_atom(growing_ids, growing=np.zeros(len(growing_ids), np.int64))
        for w, v in held.items():
            engine.set_wall_velocity(w, v)
        # the hold is booked on the check that began it (batches found during it have their
        # own rows, marked in_hold)
        batches[0]["check"].update(hold_time=ctx.time - t0, relax_time=relax_steps * dt,
                                   unbalanced_ratio=ratio, hold_steps=steps,
                                   relax_steps=relax_steps, hold_end=ended,
                                   stiffened=len(self.stiffened), hold_moving=moved)
        return in_hold

    # ------------------------------------------------------------------ the region that moves
    def _move(self, ctx: StageContext, batches: list[dict], also=None) -> None:
        """With hold_region_radii k > 0: add to the particles that move in this hold those
        within k parent radii of the surface of each parent of ``batches`` (their fragments
        too) and ``also``; the first call keeps every other particle's velocity and spin."""
        k = self.b.hold_region_radii
        engine = ctx.engine
        if k <= 0.0 or not engine.can_freeze():      # (without its plugin: a warning, once)
            return
        p = engine.particles()
        add = [self.moving]
        for bt in batches:
            add.append(bt["ids"])
            for c, r in zip(bt["centres"], bt["radii"]):
                gap = np.linalg.norm(p.position - c, axis=1) - p.radius    # to each surface
                add.append(p.id[gap < (1.0 + k) * r])
        if also is not None:
            add.append(np.asarray(also, np.int64))
        moving = np.unique(np.concatenate(add).astype(np.int64))
        if len(moving) == len(self.moving):
            return                      # (unique and a superset: nothing added)
        if self._paused is None:
            frozen = ~np.isin(p.id, moving)
            self._paused = (p.id[frozen], p.velocity[frozen].copy(), p.omega[frozen].copy())
        self.moving = moving
        engine.freeze_except(moving, skin=self.region_skin)

    def _thaw(self, ctx: StageContext) -> int:
        """After the hold (masses restored): everything moves again, and the particles that
        stayed frozen throughout get back their velocities and spins of before the hold.
        Returns how many particles moved in it (0: the whole specimen)."""
        if self._paused is None:
            return 0
        ids, velocity, omega = self._paused
        ctx.engine.unfreeze()
        now = ctx.engine.particles().id
        keep = ~np.isin(ids, self.moving) & np.isin(ids, now)     # broken ones are gone
        if keep.any():
            ctx.engine.set_per_atom(ids[keep], velocity=velocity[keep], omega=omega[keep])
        moved = len(self.moving)
        self.moving, self._paused = np.zeros(0, np.int64), None
        return moved

    def _start(self, ctx: StageContext, batch: dict, ramp: float) -> None:
        batch["hold_t0"], batch["hold_t1"] = ctx.time, ctx.time + ramp
        profile = self.b.hold_ramp_profile
        # the largest radius change and rate (linear) of the batch bound the runs: _chunk
        batch["dr"] = float(np.max(batch["r1"] - batch["r0"]))
        batch["rate"] = batch["dr"] / ramp * RAMP_PROFILES[profile][1]
        batch["r_spin"], batch["ramp_done"] = np.array(batch["r0"], float), False
        # (the lists are built again whenever a radius has grown what _chunk lets one run
        # grow, so a ramp's runs need no setup of their own)
        ctx.engine.start_growth(batch["ids"], batch["r1"], ramp, profile=profile,
                                rebuild_after=self.b.hold_growth_per_run * self.hook.neighbor_skin)

    @staticmethod
    def _update_radii(ctx: StageContext, batches: list[dict]) -> None:
        """Where each ramp is now (for the growth-work book of the next full check)."""
        for bt in batches:
            u = min(1.0, (ctx.time - bt["hold_t0"]) / max(bt["hold_t1"] - bt["hold_t0"], 1e-300))
            profile = ctx.cfg.breakage.hold_ramp_profile
            bt["r_set"] = bt["r0"] + (bt["r1"] - bt["r0"]) * (u if profile == "linear" else
                                                              ramp_fraction(u, profile))

    @staticmethod
    def _finish_growth(ctx: StageContext, batches: list[dict]) -> None:
        """Every ramp has ended: the exact final radii (the ramp's own product r x factor
        may differ from r_final in the last bits), ramps removed."""
        ctx.engine.stop_growth()
        for bt in batches:
            ctx.engine.set_per_atom(bt["ids"], radius=bt["r1"])
            bt["r_set"] = bt["r1"]

    @staticmethod
    def _neighbourhood(ctx: StageContext, ids: np.ndarray) -> np.ndarray:
        """The fragments and every particle touching them now."""
        c = ctx.engine.contacts()
        touching = np.isin(c.id1, ids) | np.isin(c.id2, ids)
        members = np.union1d(ids, np.concatenate([c.id1[touching], c.id2[touching]]))
        return members[members > 0]


class IncrementalHold:
    """The former held expansion (``expansion = "quasi_static"``): increments of radius set
    from Python, each relaxed by chunks of runs until the unbalanced ratio, gathered into
    Python, is below relax_tolerance or relax_max_s has passed (most increments ended on the
    time limit). Kept to compare with the static solve (benchmarks/hold.py)."""

    def __init__(self, hook: "BreakageHook"):
        self.hook = hook
        self.b = hook.b

    def solve(self, ctx: StageContext) -> None:
        """The paper's "internal cycle": the walls are held while the new fragments grow to
        their final radii in expansion_increments equal steps of radius, each followed by
        relaxation cycles until the mean unbalanced force of the fragments and the particles
        touching them is below relax_tolerance x their mean contact force (or relax_max_s has
        passed); then the walls go on as before. The fragments cannot break meanwhile."""
        engine, b, hook = ctx.engine, self.b, self.hook
        held = {w: engine.wall_velocity(w) for w in ctx.container.walls}
        for w in held:
            engine.set_wall_velocity(w, 0.0)
        # the new fragments set a smaller stable step: use it from now on
        dt = min(ctx.dt, ctx.stable_timestep(hook.radius_min(ctx)))
        if dt < ctx.dt:
            engine.set_timestep(dt)
        chunk = max(1, math.ceil(b.ramp_update_interval_s / dt))
        batches = list(hook.batches.growing)
        ids = np.concatenate([batch["ids"] for batch in batches])
        t0, ratios, relax = ctx.time, [], 0.0
        for k in range(1, b.expansion_increments + 1):
            radii = np.concatenate([ramp_radius(bt["r0"], bt["r1"], k, b.expansion_increments)
                                    for bt in batches])
            engine.set_per_atom(ids, radius=radii)
            t_relax, ratio = ctx.time, np.inf
            while ctx.time - t_relax < b.relax_max_s and ratio >= b.relax_tolerance:
                engine.run(chunk)
                ratio = self.unbalanced_ratio(ctx, ids)
            ratios.append(ratio)
            relax = max(relax, ctx.time - t_relax)
        for batch in batches:
            batch["r_set"] = batch["r1"]
            batch["check"]["relax_time"] = relax
            batch["check"]["unbalanced_ratio"] = max(ratios)
            batch["check"]["hold_time"] = ctx.time - t0
        engine.set_per_atom(ids, growing=np.zeros(len(ids), np.int64))
        hook.batches.all_grown(batches)
        hook._floor = None
        for w, v in held.items():
            engine.set_wall_velocity(w, v)

    @staticmethod
    def unbalanced_ratio(ctx: StageContext, ids) -> float:
        """Mean |net force| / mean normal contact force over the particles ``ids`` and every
        particle touching them (PFC's mean unbalanced-force ratio, on that set)."""
        c = ctx.engine.contacts()
        touching = np.isin(c.id1, ids) | np.isin(c.id2, ids)
        members = np.union1d(ids, np.concatenate([c.id1[touching], c.id2[touching]]))
        members = members[members > 0]
        f = ctx.engine.forces(members)
        mean_contact = float(np.mean(c.normal_force[touching])) if touching.any() else 0.0
        if mean_contact <= 0:
            return 0.0
        return float(np.mean(np.linalg.norm(f, axis=1)) / mean_contact)
