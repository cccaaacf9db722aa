"""Growth ramps and halting inside LAMMPS: the two mechanisms of a static solve.

A held expansion is a numerical solve, not material behaviour, so it should run inside
LAMMPS' own loop instead of being stepped from Python (a hold of 48 steps per ``run`` call
and a ratio gathered into Python every 10 steps was 90 % of a paper-scale run):

- :class:`GrowthRamp` grows particles continuously, every step, with ``fix adapt ... atom
  diameter``. That fix takes one equal-style variable per group, scales each atom's radius
  *at setup* by it, and resets that reference at every ``run ... pre yes``
  (docs/lammps-pitfalls.md). So the ramp is redefined before every run from the radii of
  that moment: each particle's rate r' / r in this run is (r_final - r_now) / r_now / (time
  left), and particles of equal rate share one group and one variable; the growth is linear
  in radius and continuous across runs, and ends exactly on r_final.
  Growing radii never trigger a neighbour-list rebuild by themselves. With a rebuild
  bound (``rebuild_after``, the caller's growth per run) and the pycrush plugin ``fix
  rebuild/on/growth``, a linear ramp's plan lasts over the runs that follow, `pre no`, as
  one run would go on, and the plugin has LAMMPS build the lists at the step where a radius
  would grow past the bound, or a particle's move plus growth past half the skin, since the
  last build (docs/lammps-pitfalls.md 30); the plan is made again from the radii of the
  moment at every
  setup that something else asks for (atoms or radii changed, a fix defined). Without the
  plugin (no compiler), along other profiles, or where the rates had to be binned, each
  run starts with ``pre yes`` (a full neighbour build) and the caller keeps the growth of
  one run below the skin. The groups are those of one plan: particles that grow at the
  same relative rate in it (one batch, mostly), so LAMMPS' 32 groups limit one plan, never
  a hold. The fixes are removed before atoms are created or deleted (a fix adapt still
  defined when atoms were deleted crashed LAMMPS) and whenever the plan ends.
- :class:`Halt` ends a run on a condition computed inside LAMMPS (``fix halt``): the mean
  unbalanced force of a group of particles over the mean normal force of their contacts
  below a tolerance AND no particle of the group without a pair contact faster than a
  speed (a particle in flight has no contact force, so the ratio alone takes flight for
  equilibrium). Particles in contact are not guarded by speed: frictional spheres without
  rolling resistance keep rolling modes that carry no force (a whole confined layer kept
  turning at 2.4 mm/s with the unbalanced ratio at 1e-3), and a balanced state is static
  in the sense the solve needs. Particles without a pair contact are brought to rest before
  each run of the relaxation (see :meth:`Halt.before_run`).
"""
from __future__ import annotations

import numpy as np

from ..mechanics import ramp_fraction
from .api import EngineError
from .lammps_read import _warn_once

REBUILD_STYLE = "rebuild/on/growth"
MAX_RAMP_GROUPS = 12      # LAMMPS has 32 groups; the templates and pycrush use a few


def id_ranges(ids) -> list[str]:
    """The distinct ``ids`` as LAMMPS id arguments: runs of consecutive ids as ``A:B``, single
    ones as they are, in increasing order."""
    ids = np.unique(np.asarray(ids, np.int64))
    if not len(ids):
        return []
    cut = np.flatnonzero(np.diff(ids) != 1) + 1
    first, last = ids[np.r_[0, cut]], ids[np.r_[cut, len(ids)] - 1]
    return [str(a) if a == b else f"{a}:{b}" for a, b in zip(first.tolist(), last.tolist())]


def id_group_commands(name: str, ids) -> list[str]:
    """``group NAME id ...`` in lines of at most 500 arguments (LAMMPS line length), runs of
    consecutive ids as ranges: LAMMPS compares every argument with every local atom, so a
    line of 500 ids cost about 5 ms at 11,000 particles (a region hold's moving set, given
    again each time it grows: 3.9 s of a 150-s region continuation, 1.2 s as ranges;
    docs/lammps-pitfalls.md 31); a batch's fragments have consecutive ids."""
    args = id_ranges(ids)
    return [f"group {name} id {' '.join(args[k:k + 500])}" for k in range(0, len(args), 500)]


def ramp_classes(rate: np.ndarray, span: np.ndarray, max_groups: int = MAX_RAMP_GROUPS):
    """Particles -> ramp groups of one run: (labels, group rate, group span).

    ``rate``: each particle's relative growth rate in this run (dr/dt / r, 1/s); ``span``: how
    long it grows in this run [s] (its ramp may end before the run does). Equal values share
    a group exactly. Where more than ``max_groups`` groups would be needed (many batches of
    different ages in one hold), rates are binned in log space, the bin growing tenfold until
    they fit: a particle then grows at its bin's mean rate in this run, and the next run plans
    again from the radius it reached (the error does not accumulate); a ramp's last run ends
    on its exact final radius (:meth:`GrowthRamp.after_run`)."""
    rate, span = np.asarray(rate, float), np.asarray(span, float)
    width = 1e-12
    while True:
        keys = np.stack([np.round(np.log(np.maximum(rate, 1e-300)) / width), span], axis=1)
        uniq, labels = np.unique(keys, axis=0, return_inverse=True)
        if len(uniq) <= max_groups or width > 10.0:
            break
        width *= 10.0
    labels = labels.ravel()
    g_rate = np.array([np.mean(rate[labels == g]) for g in range(len(uniq))])
    return labels, g_rate, uniq[:, 1]


class GrowthRamp:
    """Radius ramps of some particles, inside LAMMPS (see the module docstring): linear in
    time, or along a profile of pycrush.mechanics.RAMP_PROFILES planned run by run."""

    def __init__(self, engine):
        self.e = engine
        self.ids = np.zeros(0, np.int64)
        self.r_final = np.zeros(0)
        self.t_end = np.zeros(0)
        self.r_start = np.zeros(0)     # (profiles other than linear: where and when each
        self.t_start = np.zeros(0)     # ramp began)
        self.profile = "linear"
        self.rebuild_after = 0.0       # [m] growth between neighbour builds (0: a setup a run)
        self._groups = 0               # ramp groups defined in LAMMPS now
        self._lasting = False          # and their plan goes on over 'pre no' runs
        self._rebuild = None           # the plugin fix's bound now (None: not defined)

    @property
    def active(self) -> bool:
        return len(self.ids) > 0

    def start(self, ids, radius_final, duration: float, profile: str = "linear",
              rebuild_after: float = 0.0) -> None:
        """Add particles ``ids`` growing from their radius now to ``radius_final``, ending
        ``duration`` seconds of simulated time from now, along ``profile``
        (pycrush.mechanics.RAMP_PROFILES; one profile for all ramps at a time). Particles
        already ramping keep their own end. ``rebuild_after`` [m]: the neighbour lists are
        built again whenever a radius has grown by this much (0: at every run's setup)."""
        if self.active and profile != self.profile:
            raise ValueError(f"a {profile} ramp while {self.profile} ramps are running")
        self.profile = profile
        self.rebuild_after = float(rebuild_after)
        self.drop()                      # (a plan with these particles is made at the next run)
        ids = np.asarray(ids, np.int64)
        keep = ~np.isin(self.ids, ids)
        self.ids = np.concatenate([self.ids[keep], ids])
        self.r_final = np.concatenate([self.r_final[keep], np.asarray(radius_final, float)])
        self.t_end = np.concatenate([self.t_end[keep], np.full(len(ids), self.e.time + duration)])
        if profile != "linear":          # (a linear ramp plans from the radius now alone)
            order = np.argsort(ids)
            r_now = np.empty(len(ids))
            r_now[order] = self.e.particles(ids[order]).radius
            self.r_start = np.concatenate([self.r_start[keep], r_now])
            self.t_start = np.concatenate([self.t_start[keep], np.full(len(ids), self.e.time)])
        self.e.record(f"{len(ids)} particles (ids {ids.min()}..{ids.max()}) grow "
                      + ("linearly" if profile == "linear" else f"along the {profile} profile")
                      + f" to their final radii by time {self.e.time + duration!r}: a fix adapt "
                      f"per group of equal rate (pc_ramp*), planned at a setup and removed after "
                      f"the run" + (f" or, with the lists built again whenever a radius has grown "
                                    f"{self.rebuild_after!r} m (fix pc_regrow), when the plan ends"
                                    if self.rebuild_after > 0.0 else ""))

    def remove(self, ids) -> None:
        """Stop ramping ``ids`` (their radius stays where it is)."""
        keep = ~np.isin(self.ids, np.asarray(ids, np.int64))
        self.ids, self.r_final, self.t_end = self.ids[keep], self.r_final[keep], self.t_end[keep]
        if self.profile != "linear":
            self.r_start, self.t_start = self.r_start[keep], self.t_start[keep]
        if not keep.all():
            self.drop()                  # (the plan had them)

    def stop(self) -> None:
        self.remove(self.ids)

    # ---------------------------------------------------------------- LAMMPS side
    def before_run(self, steps: int) -> None:
        """Plan the growth from the radii of now (called before every run), unless the plan
        of the last setup goes on: a lasting plan and nothing that asks for a setup since."""
        if not self.active:
            return
        if self._groups and self._lasting and not self.e._dirty:
            return
        self.drop()
        now, dt = float(self.e.time), float(self.e.timestep)
        run = steps * dt
        order = np.argsort(self.ids)
        ids, r_final, t_end = self.ids[order], self.r_final[order], self.t_end[order]
        r_now = self.e.particles(ids).radius
        left = np.maximum(t_end - now, dt)                  # the rest of each ramp [s]
        lasting = self.profile == "linear" and self.rebuild_after > 0.0 and self._rebuilds()
        if self.profile == "linear":
            rate = np.maximum(r_final - r_now, 0.0) / r_now / left
            span = left if lasting else np.minimum(left, run)
        else:   # this run's segment: from the radius now to the profile's at the run's end
            r0, t0 = self.r_start[order], self.t_start[order]
            span = np.minimum(left, run)
            u = (now + span - t0) / np.maximum(t_end - t0, 1e-300)
            target = r0 + (r_final - r0) * ramp_fraction(u, self.profile)
            rate = np.maximum(target - r_now, 0.0) / r_now / span
        labels, g_rate, g_span = ramp_classes(rate, span)
        # (rates binned coarser than round-off are planned again at the next run: their
        # error does not last)
        self._lasting = lasting and bool(np.all(np.abs(g_rate[labels] - rate) <= 1e-9 * rate))
        for g in range(len(g_rate)):
            name = f"pc_ramp{g}"
            for cmd in id_group_commands(name, ids[labels == g]):
                self.e.command(cmd, record=False)
            q, te = float(g_rate[g]), float(g_span[g])
            # s(t) = 1 + q (t - now) until the group's ramp (or this run) ends, then constant
            self.e.command(f"variable {name} equal 1.0+{q!r}*ternary(time-{now!r}<{te!r},"
                           f"time-{now!r},{te!r})", record=False)
            self.e.command(f"fix {name} {name} adapt 1 atom diameter v_{name} "
                           f"scale yes mass no reset no", record=False)
        self._groups = len(g_rate)
        self._bound(self.rebuild_after if self._lasting else 0.0)
        self.e.mark_dirty()      # the fixes act from the next setup on: 'pre yes'

    def after_run(self) -> None:
        """After a run: the fixes of a plan for one run are removed (every run defines its
        own); ramps that have ended get their exact final radii and are dropped (the plan
        with them)."""
        if self._groups and not self._lasting:
            self.drop()
        if not self.active:
            return
        done = self.t_end <= self.e.time + 1e-6 * self.e.timestep
        if done.any():
            self.e.set_per_atom(self.ids[done], radius=self.r_final[done])
            self.remove(self.ids[done])

    def drop(self) -> None:
        """Remove the ramp's fixes and groups now (before atoms are created or deleted: a fix
        adapt still defined then crashed LAMMPS); the next run plans again."""
        for g in range(self._groups):
            self.e.command(f"unfix pc_ramp{g}", record=False)
            self.e.command(f"group pc_ramp{g} delete", record=False)
        if self._groups:
            # LAMMPS keeps pointers to a fix in its per-stage lists until the next setup: a
            # 'run pre no' after an unfix segfaulted (a ramp that ended at a run's end, with
            # no other change before the next run)
            self.e.mark_dirty()
        self._groups, self._lasting = 0, False
        if not self.active:
            self._bound(0.0)

    def _rebuilds(self) -> bool:
        """Whether the plugin that rebuilds the lists on growth is there (loaded now, once
        per engine; without a compiler every run sets up, with one warning per process)."""
        if self._rebuild is not None:
            return True
        if getattr(self, "_no_plugin", False):
            return False
        try:
            self.e.load_plugin(REBUILD_STYLE)
        except EngineError as exc:
            _warn_once(f"pycrush: warning: every run of a growth ramp sets up (its neighbour "
                       f"lists are built again at each run's start): {exc}", self.e.rank)
            self._no_plugin = True
            return False
        self.e.command(f"fix pc_regrow all {REBUILD_STYLE} 0.0")
        self.e.mark_dirty()
        self._rebuild = 0.0
        return True

    def _bound(self, bound: float) -> None:
        if self._rebuild is not None and bound != self._rebuild:
            self.e.command(f"fix_modify pc_regrow bound {bound!r}", record=False)
            self._rebuild = bound

    def rebuilds_asked(self) -> int:
        """Neighbour builds the plugin has asked for so far (0 without it)."""
        if self._rebuild is None:
            return 0
        lm = self.e._lm
        return int(self.e.lmp.numpy.extract_fix("pc_regrow", lm.LMP_STYLE_GLOBAL,
                                                lm.LMP_TYPE_SCALAR))


class Halt:
    """End runs early when a group of particles is static (``fix halt``)."""

    def __init__(self, engine):
        self.e = engine
        self.active = False
        self._settled_once = False   # the dynamic group is set up by the first run

    def set(self, ids, ratio_below: float, speed_below: float, every: int) -> None:
        """From the next run on, stop at the first check (every ``every`` steps) where the
        unbalanced-force ratio of particles ``ids`` is below ``ratio_below`` and none of them
        without a pair contact moves faster than ``speed_below`` [m/s]."""
        self.clear()
        self.e.record("until the halt rule is cleared, particles of pc_hold without a pair "
                      "contact are brought to rest before every run (velocity pc_free set 0 0 0)")
        for cmd in id_group_commands("pc_hold", ids):
            self.e.command(cmd)
        # the plugin's computes read a copy of the pair style's list (LAMMPS' own built
        # theirs after every re-neighbouring: most of a held step at paper scale)
        pair_style, contact_atom = self.e.contact_styles()
        pairs, = self.e.pair_compute_commands("pc_hold_pl", "pc_hold", "force")
        force = "c_pc_hold_pl" if pair_style == "pair/local" else "c_pc_hold_pl[1]"
        for cmd in (
                "variable pc_fnet atom sqrt(fx^2+fy^2+fz^2)",
                # speed of particles without any pair contact (a particle in flight)
                f"compute pc_hold_z pc_hold {contact_atom}",
                "variable pc_free atom c_pc_hold_z<0.5",
                "variable pc_speed atom sqrt(vx^2+vy^2+vz^2)*v_pc_free",
                f"group pc_free dynamic pc_hold var pc_free every {int(every)}",
                "compute pc_hold_f pc_hold reduce ave v_pc_fnet",
                "compute pc_hold_v pc_hold reduce max v_pc_speed",
                pairs,
                # the force scale: the mean normal force of every contact of the group, the
                # walls' included (a grain broken against a plate left groups whose few
                # pair contacts made the ratio large or, with none, 1e295, and 1-2 % of
                # the holds ran to the step cap: a third of all held steps)
                f"compute pc_hold_fs pc_hold reduce sumabs {force} inputs local",
                f"compute pc_hold_fa pc_hold reduce aveabs {force} inputs local",
                *self._wall_force_commands(),
                "variable pc_fc equal (c_pc_hold_fs+c_pc_hold_w[1])/"
                "(c_pc_hold_fs/(c_pc_hold_fa+1e-300)+c_pc_hold_w[2]+1e-300)",
                "variable pc_ubr equal c_pc_hold_f/(v_pc_fc+1e-300)",
                f"variable pc_static equal (v_pc_ubr<{float(ratio_below)!r})&&"
                f"(c_pc_hold_v<{float(speed_below)!r})",
                f"fix pc_halt all halt {int(every)} v_pc_static > 0.5 error continue message no"):
            self.e.command(cmd)
        self.active, self.every = True, int(every)
        self.e.mark_dirty()

    def _wall_force_commands(self) -> list[str]:
        """Per-atom |normal force| and number of wall contacts, summed over the group into
        c_pc_hold_w[1] and [2] (the engine's pc_fn_<wall> variables; zeros without walls)."""
        walls = list(self.e._walls)
        fn = "+".join(f"abs(v_pc_fn_{w})" for w in walls) or "0.0"
        n = "+".join(f"(f_wall_{w}[1]>0.5)" for w in walls) or "0.0"
        return [f"variable pc_wfn atom {fn}", f"variable pc_wn atom {n}",
                "compute pc_hold_w pc_hold reduce sum v_pc_wfn v_pc_wn"]

    def align(self, steps: int) -> int:
        """Steps that make the run end on a step the halt rule evaluates (LAMMPS' counter a
        multiple of ``every``), so that its values can be read afterwards."""
        if not self.active:
            return steps
        now = int(self.e.lmp.get_thermo("step"))
        return max(1, -(-(now + steps) // self.every) * self.every - now)

    def measure(self) -> tuple[float, float]:
        """(unbalanced ratio, largest speed of a particle in flight [m/s]) of the group at
        the end of the last run (which :meth:`align` made a step of the rule)."""
        lm = self.e._lm
        ratio = float(self.e.lmp.extract_variable("pc_ubr"))
        speed = float(self.e.lmp.numpy.extract_compute("pc_hold_v", lm.LMP_STYLE_GLOBAL,
                                                       lm.LMP_TYPE_SCALAR))
        return ratio, speed

    def before_run(self) -> None:
        """Bring the group's particles without a pair contact to rest: in a static solve a
        particle in flight is a rattler kicked by the growth (it carries no load, and any
        place in its cage is static); left flying, it bounced for tens of thousands of steps
        with the rest of the neighbourhood long static."""
        if self.active and self._settled_once:
            self.e.command("velocity pc_free set 0.0 0.0 0.0", record=False)
        self._settled_once = self.active

    def clear(self) -> None:
        self._settled_once = False
        if not self.active:
            return
        for cmd in ("unfix pc_halt", "group pc_free delete", "variable pc_ubr delete",
                    "variable pc_fc delete", "uncompute pc_hold_w", "variable pc_wn delete",
                    "variable pc_wfn delete", "uncompute pc_hold_fa", "uncompute pc_hold_fs",
                    "uncompute pc_hold_pl", "uncompute pc_hold_v", "uncompute pc_hold_f",
                    "uncompute pc_hold_z", "variable pc_free delete", "variable pc_speed delete",
                    "variable pc_static delete", "group pc_hold delete"):
            self.e.command(cmd)
        self.active = False
        self.e.mark_dirty()


class LammpsSolve:
    """The static-solve hold's side of :class:`~pycrush.engine.lammps.LammpsEngine`: one growth
    ramp and one halt rule per instance (``self.ramp``, ``self.halt``, made in its __init__)."""

    def start_growth(self, ids, radius_final, duration: float, profile: str = "linear",
                     rebuild_after: float = 0.0) -> None:
        """Grow ``ids`` from their radii now to ``radius_final`` within ``duration`` seconds
        of simulated time, every step, inside LAMMPS (masses unchanged), along ``profile``
        (linear in time, or pycrush.mechanics.RAMP_PROFILES' others); ``rebuild_after`` [m]
        see :meth:`GrowthRamp.start`."""
        self.ramp.start(ids, radius_final, duration, profile, rebuild_after)

    def stop_growth(self, ids=None) -> None:
        """End the ramps of ``ids`` (default: all); radii stay where they are."""
        self.ramp.stop() if ids is None else self.ramp.remove(ids)

    def set_halt(self, ids, ratio_below: float, speed_below: float, every: int) -> None:
        """End following runs when particles ``ids`` are static (see lammps_solve.Halt)."""
        self.halt.set(ids, ratio_below, speed_below, every)

    def clear_halt(self) -> None:
        self.halt.clear()

    def halt_measure(self) -> tuple[float, float]:
        """The halt rule's (unbalanced ratio, largest speed in flight [m/s]) after the last run."""
        return self.halt.measure()
