"""Per-atom snapshot dumps -> ParticleState, read with MDAnalysis.

One file per snapshot (the atom count changes with breakage, and MDAnalysis refuses a
trajectory whose atom count changes). MDAnalysis shifts positions so that the box's lower
corner is the origin and assumes Angstrom; pycrush dumps are SI, so the shift is undone
from the file's own BOX BOUNDS and no unit conversion is applied.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..state import ParticleState


def _box_lower_corner(path: Path) -> np.ndarray:
    with open(path) as fh:
        for line in fh:
            if line.startswith("ITEM: BOX BOUNDS"):
                return np.array([float(next(fh).split()[0]) for _ in range(3)])
    raise ValueError(f"{path}: no BOX BOUNDS: not a LAMMPS dump")


def read_atom_dump(path: str | Path) -> ParticleState:
    """Read one pycrush snapshot dump (SI units) into a ParticleState sorted by id.

    Positions pass through MDAnalysis, which stores them as float32 (about 7 significant
    digits, 1e-10 m here); all other columns keep the dump's 10 digits.
    """
    import MDAnalysis as mda
    path = Path(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # MDAnalysis warns about missing masses/elements
        u = mda.Universe(str(path), topology_format="LAMMPSDUMP", format="LAMMPSDUMP",
                         additional_columns=True)
        ts = u.trajectory[0]
    data = dict(ts.data)
    # columns are named generation, parent, strength, growing (dumps written before
    # 2026-12-13 used LAMMPS' i_/d_ names: read those too)
    for name in ("generation", "parent", "strength", "growing", "true_mass"):
        for old in (f"i_{name}", f"d_{name}"):
            if name not in data and old in data:
                data[name] = data[old]
    missing = [c for c in ("radius", "mass", "generation", "parent") if c not in data]
    if missing:
        raise ValueError(f"{path}: dump lacks column(s) {', '.join(missing)}")
    n = u.atoms.n_atoms
    position = np.asarray(ts.positions, float) + _box_lower_corner(path)
    velocity = np.asarray(ts.velocities, float) if ts.has_velocities else np.zeros((n, 3))
    omega = np.column_stack([data[k] for k in ("omegax", "omegay", "omegaz")]) \
        if "omegax" in data else np.zeros((n, 3))
    get = lambda k, dt: np.asarray(data[k], dt) if k in data else np.zeros(n, dt)
    return ParticleState(id=np.asarray(u.atoms.ids, np.int64), position=position,
                         velocity=velocity, omega=np.asarray(omega, float),
                         radius=get("radius", float), mass=get("mass", float),
                         generation=get("generation", np.int64), parent=get("parent", np.int64),
                         strength=get("strength", float), growing=get("growing", np.int64),
                         true_mass=get("true_mass", float)).sorted()
