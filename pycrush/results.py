"""Results from Python: open a run or a study folder, get the tables the report uses.

    from pycrush.results import open_results
    run = open_results("runs/small")          # a run folder (analysed on first use)
    run.snapshots["stress_vertical"]           # numpy array, one value per snapshot
    run.snapshots.unit("stress_vertical")      # 'Pa'
    run.record, run.events                     # the dense compression record, the breakages
    study = open_results("runs/study")         # a study folder
    study.runs["p_y_MPa"], study.runs["variant"]
    study.run("configuration-4", seed=1)       # that run's RunResults

Every table is a :class:`Table`: a read-only mapping of column name -> 1-D numpy array
(snapshot tables may hold 2-D arrays), every column with its unit (SI unless the column
name says otherwise, e.g. ``p_y_MPa``; '' for a number without unit). Nothing here writes
into a run folder except the analysis of a run that has none yet (``pycrush analyze``
does the same).
"""
from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

__all__ = ["Table", "RunResults", "StudyResults", "open_results", "ResultsError"]


class ResultsError(ValueError):
    """The folder is not a run or a study folder pycrush wrote (one line, naming it)."""


class Table(Mapping):
    """Columns (arrays) with their units; :attr:`rows` is their common length (None where
    they differ, as in :attr:`RunResults.gradation`: sizes against snapshots x sizes)."""

    def __init__(self, name: str, columns: Mapping[str, np.ndarray], units: Mapping[str, str]):
        self.name = name
        self._columns = {k: np.asarray(v) for k, v in columns.items()}
        self.units = {k: str(units.get(k, "")) for k in self._columns}

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self._columns[key]
        except KeyError:
            raise KeyError(f"table {self.name!r} has no column {key!r}; columns: "
                           f"{', '.join(self._columns)}") from None

    def __iter__(self):
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)

    @property
    def rows(self) -> int | None:
        lengths = {len(v) for v in self._columns.values() if v.ndim}
        return lengths.pop() if len(lengths) == 1 else (0 if not lengths else None)

    def unit(self, column: str) -> str:
        self[column]                      # (the one-line error for a wrong name)
        return self.units[column]

    def __repr__(self) -> str:
        cols = ", ".join(f"{k} [{u}]" if u else k for k, u in self.units.items())
        if self.rows is None:
            cols = ", ".join(f"{k} {self._columns[k].shape}" + (f" [{u}]" if u else "")
                             for k, u in self.units.items())
            return f"<Table {self.name!r}: {cols}>"
        return f"<Table {self.name!r}: {self.rows} rows; {cols}>"


def _h5_table(path: Path, group: str) -> Table:
    with h5py.File(path, "r") as h5:
        if group not in h5:
            return Table(group, {}, {})
        g = h5[group]
        cols = {k: g[k][()] for k in g if isinstance(g[k], h5py.Dataset)}
        units = {k: g[k].attrs.get("unit", "") for k in cols}
    return Table(group, cols, {k: u.decode() if isinstance(u, bytes) else u for k, u in units.items()})


class RunResults:
    """One run folder: its configuration, summary and tables (see the module docstring)."""

    def __init__(self, path: str | Path, analyze: bool = True):
        self.path = Path(path)
        results = self.path / "results.h5"
        if not results.is_file() or not (self.path / "config.toml").is_file():
            raise ResultsError(f"{self.path}: not a pycrush run folder (no results.h5 and "
                               f"config.toml); a run writes them, e.g. pycrush run inputs/small.toml")
        self.config = tomllib.loads((self.path / "config.toml").read_text())
        summary = self.path / "summary.json"
        self.summary = json.loads(summary.read_text()) if summary.is_file() else {}
        self._results = results
        self._analysis = self.path / "analysis.h5"
        stale = (not self._analysis.is_file()
                 or self._analysis.stat().st_mtime < results.stat().st_mtime)
        if stale and analyze:
            from .analysis.run import analyze_run
            analyze_run(self.path, progress=False)
        self._cache: dict[str, object] = {}

    def __repr__(self) -> str:
        return (f"<RunResults {self.path}: {self.snapshots.rows} snapshots, "
                f"{self.summary.get('events', 0)} events, complete: {self.summary.get('complete')}>")

    @property
    def protocol(self) -> str:
        return self.config.get("protocol", {}).get("name", "oedometer")

    # ------------------------------------------------------------------ tables
    def _analysis_file(self) -> Path:
        if not self._analysis.is_file():
            raise ResultsError(f"{self.path}: not analysed yet (run pycrush analyze {self.path}, "
                               f"or open it with analyze=True)")
        return self._analysis

    @property
    def snapshots(self) -> Table:
        """One row per snapshot: every quantity of the analysis series (strain, void_ratio,
        stress_vertical, relative_breakage, alpha, fabric, coordination, ...)."""
        if "snapshots" not in self._cache:
            if self.protocol != "oedometer":
                raise ResultsError(f"{self.path}: a {self.protocol} run has no snapshot series; "
                                   f"see .table('grains')")
            t = _h5_table(self._analysis_file(), "series")
            self._cache["snapshots"] = Table("snapshots", t, t.units)
        return self._cache["snapshots"]

    @property
    def record(self) -> Table:
        """The dense compression record (every record_interval_mm and at snapshots)."""
        return self.table("record")

    @property
    def events(self) -> Table:
        """One row per breakage event (parent, force, limit, fragments, generation, ...)."""
        return self.table("events")

    @property
    def checks(self) -> Table:
        """One row per breakage check (and how each hold ended)."""
        return self.table("checks")

    @property
    def gradation(self) -> Table:
        """The gradations: ``sizes`` [m] and per snapshot (rows of 2-D arrays)
        ``number_exceeding`` and ``fraction_finer`` (by mass)."""
        return self._analysis_group("gradation")

    @property
    def generations(self) -> Table:
        """Mass share and particle count per generation at every snapshot."""
        return self._analysis_group("generations")

    def table(self, name: str) -> Table:
        """A table of results.h5 (``compression``, ``record``, ``events``, ``checks``, for a
        single-grain run ``grains``)."""
        if name not in self._cache:
            with h5py.File(self._results, "r") as h5:
                present = [k for k in h5 if isinstance(h5[k], h5py.Group) and len(h5[k])]
            if name not in present:
                raise ResultsError(f"{self.path}: no table {name!r} in results.h5; tables: "
                                   f"{', '.join(present)}")
            self._cache[name] = _h5_table(self._results, name)
        return self._cache[name]

    def _analysis_group(self, name: str) -> Table:
        if name not in self._cache:
            self._cache[name] = _h5_table(self._analysis_file(), name)
        return self._cache[name]

    def particles(self, snapshot: int = -1) -> Table:
        """The particles of one snapshot (default the last): id, diameter, mass, generation,
        parent, position, velocity."""
        return self._snapshot_group(snapshot, "particles")

    def contacts(self, snapshot: int = -1) -> Table:
        """The particle-particle contacts of one snapshot: id1, id2, normal_force, normal,
        point, branch."""
        return self._snapshot_group(snapshot, "contacts")

    def _snapshot_group(self, snapshot: int, sub: str) -> Table:
        with h5py.File(self._analysis_file(), "r") as h5:
            keys = sorted(h5["snapshots"].keys())
            try:
                key = keys[snapshot]
            except IndexError:
                raise ResultsError(f"{self.path}: snapshot {snapshot} out of range: the run has "
                                   f"{len(keys)} snapshots (0-{len(keys) - 1})") from None
        return _h5_table(self._analysis_file(), f"snapshots/{key}/{sub}")

    @property
    def headline(self) -> dict:
        """The report's headline numbers (alpha, B_r, p_y_MPa, events, C_c, ...)."""
        from .analysis.report import headline
        from .analysis.run import load_analysis
        return headline(load_analysis(self._analysis_file()), self.summary)


_UNIT_SUFFIX = re.compile(r"_(MPa|kPa|Pa|mm|m|s|N)$")


class StudyResults:
    """A study folder (``pycrush study``): one row per finished run in :attr:`runs`."""

    def __init__(self, path: str | Path, analyze: bool = True):
        self.path = Path(path)
        self.run_dirs = sorted(d for d in (self.path / "runs").glob("*/seed-*")
                               if (d / "results.h5").is_file())
        if not self.run_dirs:
            raise ResultsError(f"{self.path}: not a pycrush study folder with finished runs "
                               f"(no runs/<variant>/seed-<n>/results.h5)")
        self._analyze = analyze
        self._runs: Table | None = None

    def __repr__(self) -> str:
        return f"<StudyResults {self.path}: {len(self.run_dirs)} runs>"

    def run(self, variant: str, seed: int = 1) -> RunResults:
        d = self.path / "runs" / variant / f"seed-{seed}"
        if d not in self.run_dirs:
            have = ", ".join(f"{p.parent.name}/{p.name}" for p in self.run_dirs)
            raise ResultsError(f"{self.path}: no finished run {variant}/seed-{seed}; runs: {have}")
        return RunResults(d, analyze=self._analyze)

    @property
    def runs(self) -> Table:
        """variant, seed and every headline number of each run (units from the names:
        ``p_y_MPa`` in MPa, ``wall_time_s`` in s; the rest without unit)."""
        if self._runs is None:
            rows = []
            for d in self.run_dirs:
                head = RunResults(d, analyze=self._analyze).headline
                rows.append(dict(variant=d.parent.name, seed=int(d.name.split("-")[1]), **head))
            keys = list(rows[0])
            cols = {k: np.array([r.get(k, np.nan) for r in rows]) for k in keys}
            units = {}
            for k in keys:
                m = _UNIT_SUFFIX.search(k)
                units[k] = m.group(1) if m else ""
            self._runs = Table("runs", cols, units)
        return self._runs


def open_results(path: str | Path, analyze: bool = True) -> RunResults | StudyResults:
    """A run folder (results.h5) as :class:`RunResults`, a study folder (runs/<variant>/
    seed-<n>/) as :class:`StudyResults`. ``analyze``: build a missing or stale analysis.h5
    (as ``pycrush analyze``) instead of refusing."""
    path = Path(path)
    if not path.is_dir():
        raise ResultsError(f"{path}: no such folder")
    if (path / "results.h5").is_file():
        return RunResults(path, analyze=analyze)
    if (path / "runs").is_dir():
        return StudyResults(path, analyze=analyze)
    raise ResultsError(f"{path}: neither a run folder (results.h5) nor a study folder (runs/)")
