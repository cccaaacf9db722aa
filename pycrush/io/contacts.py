"""Per-snapshot contact files (text, one row per compressive contact), written by pycrush.

Format (SI units), whitespace separated, after three header lines starting with '#':

    id1 id2 fn nx ny nz px py pz

``id2 < 0`` is a wall: -1 bottom plate, -2 top plate, -3 side wall. ``n`` is the unit
normal from the other body towards particle id1, ``p`` the contact point [m], fn [N].
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..state import ContactTable
from .atomic import atomic_path

HEADER = "id1 id2 fn nx ny nz px py pz"


def write_contacts(path: str | Path, table: ContactTable, step: int, time: float) -> None:
    data = np.column_stack([table.id1, table.id2, table.normal_force, table.normal, table.point]) \
        if len(table) else np.zeros((0, 9))
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            fh.write(f"# pycrush contacts step {step} time {time!r}\n")
            fh.write("# units: fn N, n unit vector, p m; id2 -1 bottom -2 top -3 side\n")
            fh.write(f"# {HEADER}\n")
            if len(table):
                np.savetxt(fh, data, fmt=["%d", "%d"] + ["%.10g"] * 7)


def read_contacts(path: str | Path) -> ContactTable:
    with open(path) as fh:
        header = [fh.readline() for _ in range(3)]
    if not header[0].startswith("# pycrush contacts") or HEADER not in header[2]:
        raise ValueError(f"{path}: not a pycrush contact file")
    data = np.loadtxt(path, comments="#", ndmin=2)
    if data.size == 0:
        return ContactTable.empty()
    return ContactTable(data[:, 0].astype(np.int64), data[:, 1].astype(np.int64), data[:, 2],
                        data[:, 3:6], data[:, 6:9])
