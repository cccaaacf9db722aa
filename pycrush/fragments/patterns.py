"""User-defined fragment patterns from a JSON or CSV file (x, y, z, r in parent radii).

JSON: ``{"fragments": [[x, y, z, r], ...]}`` or a bare list of rows.
CSV: a header line ``x,y,z,r`` then one row per fragment.

A pattern is valid when it has at least 2 fragments, every radius is positive, every
fragment lies inside the unit parent (|c| + r <= 1 + TOL) and no two fragments overlap
(|c_i - c_j| >= r_i + r_j - TOL), with TOL = 1e-9 parent radii.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .apollonian import FragmentConfiguration

TOL = 1e-9


class PatternError(ValueError):
    pass


def validate_pattern(centres: np.ndarray, radii: np.ndarray, source: str = "pattern") -> None:
    centres = np.asarray(centres, float)
    radii = np.asarray(radii, float)
    if centres.ndim != 2 or centres.shape[1] != 3 or len(radii) != len(centres):
        raise PatternError(f"{source}: each fragment needs x, y, z, r")
    if len(radii) < 2:
        raise PatternError(f"{source}: a pattern needs at least 2 fragments, got {len(radii)}")
    if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(radii))):
        raise PatternError(f"{source}: non-finite value")
    bad = np.flatnonzero(radii <= 0)
    if len(bad):
        raise PatternError(f"{source}: fragment {bad[0]} has radius {radii[bad[0]]:g}; must be > 0")
    reach = np.linalg.norm(centres, axis=1) + radii
    out = np.flatnonzero(reach > 1 + TOL)
    if len(out):
        i = out[0]
        raise PatternError(f"{source}: fragment {i} reaches {reach[i]:.6g} parent radii from the "
                           f"centre; must stay inside the parent (<= 1)")
    dist = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    gap = dist - (radii[:, None] + radii[None])
    np.fill_diagonal(gap, np.inf)
    i, j = np.unravel_index(np.argmin(gap), gap.shape)
    if gap[i, j] < -TOL:
        raise PatternError(f"{source}: fragments {min(i, j)} and {max(i, j)} overlap by "
                           f"{-gap[i, j]:.3g} parent radii (tolerance {TOL:g})")


def load_pattern(path: str | Path) -> FragmentConfiguration:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise PatternError(f"{path}: cannot read pattern file ({exc.strerror})") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise PatternError(f"{path}: not valid JSON ({exc})") from None
        rows = data.get("fragments") if isinstance(data, dict) else data
        if not isinstance(rows, list):
            raise PatternError(f"{path}: expected a list of [x, y, z, r] rows under 'fragments'")
    elif path.suffix.lower() == ".csv":
        reader = csv.reader(text.splitlines())
        header = [h.strip().lower() for h in next(reader, [])]
        if header != ["x", "y", "z", "r"]:
            raise PatternError(f"{path}: the first line must be the header x,y,z,r")
        rows = [r for r in reader if r and any(c.strip() for c in r)]
    else:
        raise PatternError(f"{path}: pattern files must end in .json or .csv")
    try:
        arr = np.array([[float(v) for v in row] for row in rows], float)
    except (TypeError, ValueError):
        raise PatternError(f"{path}: every row must be four numbers x, y, z, r") from None
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise PatternError(f"{path}: every row must be four numbers x, y, z, r")
    validate_pattern(arr[:, :3], arr[:, 3], str(path))
    return FragmentConfiguration(path.stem, arr[:, :3], arr[:, 3], np.zeros(len(arr), np.int64))
