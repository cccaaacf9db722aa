"""The run's HDF5 file (``results.h5``): tables with units, rewritten atomically.

Layout::

    /compression/<column>      one row per snapshot, attrs 'unit'
    /stages                    attrs: one per reported stage quantity (SI; name_unit style)
    /events/<column>           breakage events (when breakage is on)
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import h5py
import numpy as np

from .atomic import atomic_path


def write_results(path: str | Path, tables: Mapping[str, Mapping[str, np.ndarray]],
                  units: Mapping[str, str], attrs: Mapping[str, Mapping[str, object]]) -> None:
    """Write all tables at once into a fresh file that atomically replaces ``path``.

    tables: group -> column -> 1-D (or 2-D) array; units: column -> unit string;
    attrs: group -> attribute dict (groups may be attribute-only).
    """
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for group, columns in tables.items():
                g = h5.require_group(group)
                for name, values in columns.items():
                    ds = g.create_dataset(name, data=np.asarray(values))
                    ds.attrs["unit"] = units.get(name, "")
            for group, values in attrs.items():
                g = h5.require_group(group)
                for k, v in values.items():
                    g.attrs[k] = v


def read_table(path: str | Path, group: str) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as h5:
        return {k: h5[group][k][()] for k in h5[group].keys()}


def read_attrs(path: str | Path, group: str) -> dict[str, object]:
    with h5py.File(path, "r") as h5:
        return dict(h5[group].attrs)
