"""A hold that moves only a neighbourhood: every other particle frozen, its pairs skipped.

A static-solve hold costs whole-specimen steps although only the particles around the
breaking grains take part (82 % of a paper-scale run's atom-steps were holds: docs/paper-
scale.md). Integrating only part of the specimen saves little, because the pair style
still computes every pair (docs/lammps-pitfalls.md); ``neigh_modify exclude`` would skip
pairs but erases their tangential history. So, while :meth:`LammpsFreeze.freeze_except`
holds:

- every particle outside the given ids is frozen: velocity and spin set to zero and kept
  there (``fix freeze`` zeroes its force and torque after the walls have added theirs);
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

    def set(self, ids) -> None:
        self.clear()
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
        self.active, self.moving = True, ids
        e.mark_dirty()       # the plugin takes its rows from the next neighbour build

    def clear(self) -> None:
        if not self.active:
            return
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

    def freeze_except(self, ids) -> None:
        """From the next run on, only particles ``ids`` move; every other one is at rest
        (velocity and spin set to 0 now) and its pairs with other frozen ones are not
        computed. Called again, it replaces the moving set."""
        self.freeze.set(ids)

    def unfreeze(self) -> None:
        """Every particle moves again (the frozen ones from rest: set their velocities)."""
        self.freeze.clear()

    def frozen_pairs_kept(self) -> float:
        """Share of the neighbour-list rows the pair style computed (1.0 unfrozen); every
        rank must call it (a sum over ranks)."""
        return self.freeze.kept_share()
