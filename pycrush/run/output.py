"""The output hook: at every snapshot target, the protocol's row of numbers, one atom dump
and one contact file; the rows become a table of ``results.h5``."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from ..io.contacts import write_contacts
from .hooks import Hook, Snapshot, StageContext


class OutputHook(Hook):
    """Parameters
    ----------
    run_dir : the run folder (files go to ``snapshots/``).
    table : name of the results.h5 group of the rows (e.g. ``compression``).
    row : ``row(ctx, snap) -> dict``: the protocol's measurements at a snapshot.
    units : column -> unit of the rows.
    """
    name = "output"

    def __init__(self, run_dir: Path, table: str, row: Callable[[StageContext, Snapshot], dict],
                 units: dict[str, str]):
        self.run_dir = Path(run_dir)
        self.table = table
        self.row = row
        self.units = dict(units)
        self.rows: list[dict] = []

    def at_snapshot(self, ctx: StageContext, snap: Snapshot) -> None:
        row = self.row(ctx, snap)
        missing = set(self.units) - set(row)
        if missing:
            raise KeyError(f"snapshot row lacks {sorted(missing)}")
        self.rows.append(row)
        folder = self.run_dir / "snapshots"
        ctx.engine.write_atom_dump(folder / f"atoms.{snap.index:04d}.lammpstrj", step=ctx.step)
        if ctx.engine.rank == 0:
            write_contacts(folder / f"contacts.{snap.index:04d}.txt", snap.contacts, ctx.step, ctx.time)

    def tables(self) -> dict[str, dict[str, np.ndarray]]:
        if not self.rows:
            return {}
        return {self.table: {k: np.array([r[k] for r in self.rows]) for k in self.units}}

    def get_state(self) -> dict:
        return dict(rows=self.rows)

    def set_state(self, state: dict) -> None:
        self.rows = [dict(r) for r in state["rows"]]
