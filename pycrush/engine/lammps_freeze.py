"""A hold that moves only a neighbourhood: every other particle frozen, its pairs skipped.

A static-solve hold costs whole-specimen steps although only the particles around the
breaking grains take part (82 % of a paper-scale run's atom-steps were holds: docs/paper-
scale.md). Integrating only part of the specimen saves little, because the pair style
still computes every pair (docs/lammps-pitfalls.md); ``neigh_modify exclude`` would skip
pairs but erases their tangential history. So, while :meth:`LammpsFreeze.freeze_except`
holds:

- every particle outside the given ids is frozen: velocity and spin set to zero and kept
  there (``fix freeze`` zeroes its force and torque after the walls have added theirs), and
  the integrator (the input's ``fix pc_nve``) is given again on the moving ones only;
- the pycrush plugin ``fix skip/frozen/pairs`` (pycrush/engine/plugins) hands the pair style
  only the neighbour-list rows that involve a moving particle. A pair of two frozen
  particles is then either skipped, its history untouched, or (in the row of a frozen
  particle that has a moving neighbour) computed with zero relative motion, which leaves
  its history as it was. So the moving particles see exactly the forces of a full
  computation with the rest at rest (tested bit for bit), at the cost of their pairs only.

The frozen particles' contact forces are still what LAMMPS reports for them (``compute
pair/local`` evaluates every pair), so a breakage check during the hold judges them too.
What the caller decides is what to move and what the frozen particles' velocities are
afterwards (pycrush/breakage/hold.py keeps and restores them).

The walls, too, are the frozen particles' cost (at 33,000 particles the fixes, the three
wall fixes above all, were 72 % of a region hold's step: docs/lammps-pitfalls.md 22). With
``[numerics].walls_near_only`` and every wall at rest, the wall fixes act on the moving
particles near a wall only (group pc_walls_off, which the plugin ``fix near/walls`` leaves
out of pc_walls, holds the frozen ones).
A frozen particle at rest against a wall at rest has the same wall force at every step of
the hold (its overlap, its tangential history and a zero relative velocity do not change),
so :class:`FrozenWalls` reads the frozen particles' wall contacts once, after the first run
of the freeze (whose every step had them at rest), keeps the walls to the moving particles
from the next run on, and the engine's wall reads add them (contact rows, wall forces, the
largest contact force) until the first run after the hold. Left out of the wall fixes,
their wall contact histories are not touched, which is what a computation with zero
relative motion leaves them; when the hold ends the wall fixes act on them again. The same
run to the bit as with the walls on every particle (tests/engine/test_walls_near_only.py).
"""
from __future__ import annotations

import numpy as np

from .api import EngineError
from .lammps_read import _warn_once
from .lammps_solve import id_group_commands

SKIP_STYLE = "skip/frozen/pairs"


class Freeze:
    def __init__(self, engine):
        self.e = engine
        self.active = False
        self.moving = np.zeros(0, np.int64)
        self.walls = FrozenWalls(engine)
        self.integrator: str | None = None   # the input's own "fix pc_nve ..." line
        self.neighbor: str | None = None     # its "neighbor SKIN STYLE" line
        self.neigh_modify: str | None = None     # and its "neigh_modify ..." line
        self.skin: float | None = None       # the skin a freeze set [m] (None: the input's)
        self._own = False                    # (issuing our own versions of them)

    def note(self, cmd: str) -> None:
        """Every command the engine sends: the input's integrator and neighbour lines are
        kept (a freeze gives them again, changed, and then the input's own back)."""
        if self._own:
            return
        words = cmd.split()
        if words[:2] == ["fix", "pc_nve"]:
            self.integrator = cmd
        elif words[:1] == ["neighbor"]:
            self.neighbor, self.skin = cmd, None
        elif words[:1] == ["neigh_modify"]:
            self.neigh_modify = cmd

    def _own_command(self, line: str) -> None:
        self._own = True
        try:
            self.e.command(line)
        finally:
            self._own = False

    def _integrate(self, line: str | None) -> None:
        """(Re)define the integrator fix pc_nve by ``line``: LAMMPS replaces a fix given
        again with its ID and style in place (its position among the fixes kept)."""
        if line is not None:
            self._own_command(line)

    def _skin(self, skin: float | None) -> None:
        """The neighbour skin [m] from the next run on (None: the input's), and the near-
        walls margin widened in proportion where it is larger. A rebuild of the lists costs
        every particle's candidates while a region hold moves a few, and LAMMPS rebuilds
        whenever one particle has moved half the skin: at 13,000 particles builds were a
        third of a region step (docs/lammps-pitfalls.md 22). The caller keeps what a radius
        may grow within a run tied to the input's skin."""
        if skin == self.skin or self.neighbor is None:
            return
        words = self.neighbor.split()
        self._own_command(self.neighbor if skin is None else
                          " ".join([words[0], repr(float(skin))] + words[2:]))
        if self.neigh_modify is not None:
            # 'neighbor ... multi' sets the size classes back to one per atom type, so the
            # input's collection/interval (and the rest of its neigh_modify) comes again:
            # without it a run stopped at "Atom cutoff exceeds interval cutoffs"
            self._own_command(self.neigh_modify)
        near = getattr(self.e, "_near_walls", None)
        if near is not None:
            scale = 1.0 if skin is None else max(1.0, float(skin) / float(words[1]))
            self.e.command(f"fix_modify pc_near_walls margin {near[0] * scale!r}")
        self.skin = skin
        self.e.mark_dirty()

    def set(self, ids, skin: float | None = None) -> None:
        self.clear(skin_too=False)
        e = self.e
        e.load_plugin(SKIP_STYLE)
        ids = np.unique(np.asarray(ids, np.int64))
        e.record(f"{len(ids)} particles move in this hold (group pc_move); every other one "
                 f"is frozen (velocity and spin 0, fix freeze) and its pairs with frozen "
                 f"particles are skipped (fix {SKIP_STYLE}, a pycrush plugin)")
        for cmd in id_group_commands("pc_move", ids):
            e.command(cmd, record=False)
        for cmd in ("group pc_frozen subtract all pc_move",
                    "velocity pc_frozen set 0.0 0.0 0.0",
                    "set group pc_frozen omega 0.0 0.0 0.0",
                    "fix pc_freeze pc_frozen freeze",
                    f"fix pc_skip pc_move {SKIP_STYLE}"):
            e.command(cmd)
        if self.integrator is not None:
            # a frozen particle has zero velocity, spin, force and torque: integrating it
            # changes nothing, to the bit, at an O(N) cost every step (0.45 ms a step at
            # 33,000 particles, 40 % of a region step's fix work: docs/lammps-pitfalls.md 22)
            words = self.integrator.split()
            self._integrate(" ".join(words[:2] + ["pc_move"] + words[3:]))
        self._skin(skin)
        self.active, self.moving = True, ids
        self.walls.take(ids)
        e.mark_dirty()       # the plugin takes its rows from the next neighbour build

    def clear(self, skin_too: bool = True) -> None:
        if skin_too:
            self._skin(None)
        if not self.active:
            return
        self.walls.release()
        self._integrate(self.integrator)
        for cmd in ("unfix pc_skip", "unfix pc_freeze", "group pc_frozen delete",
                    "group pc_move delete"):
            self.e.command(cmd)
        self.active, self.moving = False, np.zeros(0, np.int64)
        self.e.mark_dirty()

    def kept_share(self) -> float:
        """Share of the pair style's neighbour-list rows computed at the last build, over
        every rank (1.0 when nothing is frozen). Collective under MPI: every rank calls it."""
        if not self.active:
            return 1.0
        lm = self.e._lm
        return float(self.e.lmp.numpy.extract_fix("pc_skip", lm.LMP_STYLE_GLOBAL,
                                                  lm.LMP_TYPE_SCALAR))


class FrozenWalls:
    """The frozen particles' wall contacts during a freeze, read once at rest (see the
    module docstring). ``rows[wall]``: (id, fx, fy, fz, px, py, pz) like the wall fix's own
    contact rows, over every rank; ``fn[wall]``: their normal forces as LAMMPS' variable
    pc_fn_<wall> gives them; ``fn_max``: the largest."""

    def __init__(self, engine):
        self.e = engine
        self.pending: np.ndarray | None = None     # the moving ids of a freeze not yet read
        self.rows: dict[str, np.ndarray] = {}
        self.fn: dict[str, np.ndarray] = {}       # their normal forces
        self.fn_max = 0.0
        self.live = False       # the wall fixes' arrays still hold the frozen rows too
        self.released = False   # the walls act on them again from the next run on
        self.captured = 0       # frozen wall contacts taken so far (tests, benchmarks)

    @property
    def taken(self) -> bool:
        return bool(self.rows)

    def take(self, moving: np.ndarray) -> None:
        """After the freeze commands, with walls_near_only: the first run of the freeze keeps
        the walls on every particle near one; after it (:meth:`after_run`) the frozen
        particles' wall contacts are read and the walls kept to the moving ones."""
        near = getattr(self.e, "_near_walls", None)
        if near is not None and self.e._walls:
            self.pending = np.asarray(moving, np.int64)

    def after_run(self) -> None:
        """After a run whose every step had the frozen particles at rest: their wall
        contacts are those of every later step of the freeze, as long as no wall moves
        (its first run sets up: the freeze's fixes are new)."""
        e, moving = self.e, self.pending
        if moving is None:
            return
        self.pending = None
        if any(e.wall_velocity(w) != 0.0 for w in e._walls):
            return
        for w in e._walls:
            rows = e._wall_contacts(w)
            n = e._nlocal()
            # each contact's normal force as LAMMPS' own variable gives it (pc_fn_<wall>)
            fn_atom, local = self._fn_atoms(w, n), e._atom("id", n, dtype=np.float64)
            order = np.argsort(local, kind="stable")
            fn = fn_atom[order[np.searchsorted(local[order], rows[:, 0])]] if len(rows) else \
                np.zeros(0)
            rows, fn = e._gather(rows), e._gather(fn)
            frozen = ~np.isin(rows[:, 0].astype(np.int64), moving)
            self.rows[w], self.fn[w] = rows[frozen], fn[frozen]
            self.captured += int(frozen.sum())
        self._totals()
        self.live = True          # until the next force computation, with the walls kept
        # out of the wall fixes' group now (not by redefining the plugin fix, which would
        # need a setup: a 'pre yes' re-caps every sliding contact, which changes the run),
        # and kept out by the plugin until release()
        for cmd in ("group pc_walls_off union pc_frozen",
                    "group pc_walls_kept subtract pc_walls pc_frozen", "group pc_walls clear",
                    "group pc_walls union pc_walls_kept", "group pc_walls_kept delete"):
            e.command(cmd)

    def _totals(self) -> None:
        self.fn_max = max([float(f.max()) for f in self.fn.values() if len(f)] + [0.0])

    def forget(self, ids) -> None:
        """Particles ``ids`` were deleted (a frozen parent broke during the hold)."""
        if not self.taken:
            return
        ids = np.asarray(ids, np.int64)
        for w, r in self.rows.items():
            keep = ~np.isin(r[:, 0].astype(np.int64), ids)
            self.rows[w], self.fn[w] = r[keep], self.fn[w][keep]
        self._totals()

    def release(self) -> None:
        """The wall fixes act on every particle near a wall again (their histories as they
        were) from the next run on; called when the freeze ends or a wall is set moving.
        Until that run the wall fixes' arrays still lack the frozen particles' contacts, so
        the reads go on adding them (a read in between, e.g. the loading's mass scaling
        right after a hold, would miss them)."""
        self.pending = None
        if not self.taken or self.released:
            return
        self.released = True
        self.e.command("group pc_walls_off clear")
        self.e.mark_dirty()           # (the plugin puts them back into pc_walls at setup)

    def after_command(self, cmd: str) -> None:
        if not cmd.startswith("run"):
            return
        if self.released:             # that force computation had every particle again
            self.rows, self.fn, self.fn_max = {}, {}, 0.0
            self.released = False
        self.live = False             # (or it left the frozen rows out)

    # ---------------------------------------------------------------- the engine's reads
    def add_rows(self, name: str, rows: np.ndarray, local_ids: np.ndarray,
                 local_index: np.ndarray) -> np.ndarray:
        """This rank's wall contact rows ``rows`` (at the own-atom indices ``local_index``)
        with the frozen ones this rank owns, in the order of the local atoms (as the wall
        fix's own array would give them)."""
        extra = self.rows.get(name)
        if extra is None or not len(extra) or self.live:
            return rows
        mine, at = self._kept_at(name, local_ids)
        if not len(mine):
            return rows
        index = np.concatenate([local_index, mine])
        return np.concatenate([rows, extra[at]])[np.argsort(index, kind="stable")]

    def _kept_at(self, name: str, local_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The local atoms with a kept contact on wall ``name`` (their indices in
        ``local_ids``) and where each one's row is in ``rows[name]``."""
        frozen = self.rows[name][:, 0]
        mine = np.nonzero(np.isin(local_ids, frozen))[0]
        order = np.argsort(frozen, kind="stable")
        return mine, order[np.searchsorted(frozen[order], local_ids[mine])]

    def _fn_atoms(self, name: str, n: int) -> np.ndarray:
        lm = self.e._lm
        if not n:
            return np.zeros(0)
        return np.array(self.e.lmp.numpy.extract_variable(f"pc_fn_{name}", "all",
                                                          lm.LMP_VAR_ATOM)[:n], float)

    def add_sums(self, name: str, values: np.ndarray) -> np.ndarray:
        """The pc_wall_<name> compute's (fx, fy, fz, fn) with the frozen particles' part.
        Summed as that compute sums (atom by atom in local order, then over the ranks), with
        the kept contacts in their atoms' places: the part LAMMPS summed plus the kept part
        differed from the all-walls sum in the last bit (a plate stress read in a hold)."""
        if self.rows.get(name) is None or self.live:
            return values
        e, lm = self.e, self.e._lm
        n = e._nlocal()
        per_atom = np.zeros((n, 4))
        arr = e.lmp.numpy.extract_fix(f"wall_{name}", lm.LMP_STYLE_ATOM, lm.LMP_TYPE_ARRAY)
        if n and arr is not None:
            per_atom[:, :3] = arr[:n, 1:4]
            per_atom[:, 3] = self._fn_atoms(name, n)
        mine, at = self._kept_at(name, e._atom("id", n, dtype=np.float64))
        if len(mine):
            per_atom[mine, :3], per_atom[mine, 3] = self.rows[name][at, 1:4], self.fn[name][at]
        # (cumsum adds one value after the other, as the compute's loop: a sum's order
        # decides its last bit)
        local = np.cumsum(per_atom, axis=0)[-1] if n else np.zeros(4)
        parts = e.allgather(local)
        total = parts[0]
        for part in parts[1:]:
            total = total + part
        return total

    def add_max(self, fn_max: float) -> float:
        return fn_max if self.live or not self.taken else max(fn_max, self.fn_max)


class LammpsFreeze:
    """The engine's methods (a mixin of LammpsEngine; ``self.freeze`` is made in its
    __init__ and again by clear())."""

    def can_freeze(self) -> bool:
        """Whether :meth:`freeze_except` is available: its plugin is loaded, or can be built
        and loaded now. Where it cannot (no C++ compiler), one warning per process says so
        and holds move the whole specimen. Decided once per engine."""
        if getattr(self, "_can_freeze", None) is None:
            try:
                self.load_plugin(SKIP_STYLE)
                self._can_freeze = True
            except EngineError as exc:
                _warn_once(f"pycrush: warning: holds move the whole specimen "
                           f"([breakage].hold_region_radii is not applied): {exc}", self.rank)
                self._can_freeze = False
        return self._can_freeze

    def freeze_except(self, ids, skin: float | None = None) -> None:
        """From the next run on, only particles ``ids`` move; every other one is at rest
        (velocity and spin set to 0 now) and its pairs with other frozen ones are not
        computed; ``skin`` [m]: the neighbour skin until :meth:`unfreeze` (None: the
        input's). Called again, it replaces the moving set."""
        self.freeze.set(ids, skin)

    def unfreeze(self) -> None:
        """Every particle moves again (the frozen ones from rest: set their velocities)."""
        self.freeze.clear()

    def frozen_pairs_kept(self) -> float:
        """Share of the neighbour-list rows the pair style computed (1.0 unfrozen); every
        rank must call it (a sum over ranks)."""
        return self.freeze.kept_share()
