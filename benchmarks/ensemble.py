"""Ensembles for the benchmarks: one prepared specimen, variants x breakage seeds, metrics,
mean and standard error, differences between variants with their standard error.

A random packing's run is chaotic: one run is not a reference. Every benchmark here compares
ensembles over breakage seeds (the same specimen, other fragment orientations), and calls a
difference resolved only when it exceeds twice its standard error.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

PYCRUSH = [sys.executable, "-m", "pycrush.cli"]
METRICS = ("events", "rebreaks", "age_median", "sibling_share", "B_r", "alpha", "p_y_MPa",
           "e_start", "e_final", "particles", "wall_time")


def load_base(path: str, configuration: int | None = None, expansion: str | None = None) -> dict:
    """A run configuration as a dict; a study file's [study] table is dropped (breakage on,
    as a study turns it on), ``configuration`` / ``expansion`` set [breakage] keys."""
    base = tomllib.loads(Path(path).read_text())
    study = base.pop("study", None)
    b = base.setdefault("breakage", {})
    if study is not None:
        b.setdefault("enabled", True)
        if configuration is None and "breakage.configuration" in study.get("vary", {}):
            configuration = study["vary"]["breakage.configuration"][0]
    if configuration is not None:
        b["configuration"] = configuration
    if expansion is not None:
        b["expansion"] = expansion
    return base


def merged(base: dict, changes: dict) -> dict:
    """``base`` with ``changes`` ({section: {key: value}}) applied; a value "xF" multiplies
    the base's value by F."""
    out = json.loads(json.dumps(base))
    for section, values in changes.items():
        sec = out.setdefault(section, {})
        for k, v in values.items():
            if isinstance(v, str) and v.startswith("x"):
                from pycrush.config import SECTIONS
                default = SECTIONS[section].__dataclass_fields__[k].default
                v = float(v[1:]) * sec.get(k, default)
                if isinstance(default, int) and not isinstance(default, bool):
                    v = max(1, int(round(v)))
            sec[k] = v
    return out


def prepare_specimen(base: dict, work: Path) -> Path:
    import tomli_w
    specimen = work / "specimen"
    if not (specimen / "checkpoint.json").is_file():
        (work / "specimen.toml").write_text(tomli_w.dumps(base))
        subprocess.run(PYCRUSH + ["run", str(work / "specimen.toml"), "-o", str(specimen),
                                  "--overwrite", "-q", "--stop-after", "consolidate"], check=True)
    return specimen


def rebreak_stats(events: dict, ramp: float) -> dict:
    """Age at re-break (in ramp durations) and the share of re-breaks limited by a sibling."""
    born, family = {}, {}
    for t, f0, m, pid in zip(events["time"], events["first_fragment_id"], events["fragments"],
                             events["parent_id"]):
        for f in range(int(f0), int(f0) + int(m)):
            born[f], family[f] = float(t), int(pid)
    ages, sibling = [], []
    for t, pid, other in zip(events["time"], events["parent_id"], events["other_id"]):
        if int(pid) in born:
            ages.append((float(t) - born[int(pid)]) / ramp)
            sibling.append(int(other) > 0 and family.get(int(other)) == family[int(pid)])
    ages = np.array(ages)
    return dict(rebreaks=len(ages),
                age_p10=float(np.percentile(ages, 10)) if len(ages) else np.nan,
                age_median=float(np.median(ages)) if len(ages) else np.nan,
                within_two_ramps=float(np.mean(ages <= 2.0)) if len(ages) else np.nan,
                sibling_share=float(np.mean(sibling)) if sibling else np.nan)


def metrics(run_dir: Path, wall: float) -> dict:
    from pycrush.analysis.report import yield_stress_of
    from pycrush.analysis.run import analyze_run, load_analysis
    from pycrush.io.store import read_table
    analyze_run(run_dir, progress=False)
    a = load_analysis(run_dir)
    s = a["series"]
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    try:
        ev = read_table(run_dir / "results.h5", "events")
    except KeyError:
        ev = {k: np.zeros(0) for k in ("time", "first_fragment_id", "fragments", "parent_id",
                                       "other_id", "generation")}
    row = dict(events=int(len(ev["time"])),
               per_generation=np.bincount(ev["generation"].astype(int)).tolist() if len(ev["time"]) else [],
               B_r=float(s["relative_breakage"][-1]), alpha=float(s["alpha"][-1]),
               alpha_r2=float(s["alpha_r2"][-1]), p_y_MPa=yield_stress_of(a) / 1e6,
               e_start=float(s["void_ratio"][0]), e_final=float(s["void_ratio"][-1]),
               e_curve=s["void_ratio"].tolist(), stress_curve=(s["stress_vertical"] / 1e6).tolist(),
               B_r_curve=s["relative_breakage"].tolist(),
               particles=int(s["particles"][-1]), wall_time=wall,
               max_generation=int(ev["generation"].max()) + 1 if len(ev["time"]) else 0)
    row.update(rebreak_stats(ev, cfg["breakage"]["ramp_duration_s"]))
    return row


def run_one(toml: Path, out: Path, specimen: Path) -> dict:
    t0 = time.perf_counter()
    res = subprocess.run(PYCRUSH + ["run", str(toml), "-o", str(out), "--overwrite", "-q",
                                    "--from-specimen", str(specimen)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        lines = res.stderr.strip().splitlines()
        return dict(failed=lines[-1][:300] if lines else f"exit {res.returncode}", wall_time=wall)
    return metrics(out, wall)


def run_variants(base: dict, variants: dict, seeds: int, work: Path, jobs: int = 2,
                 say=print) -> dict:
    """{(variant, seed): metrics}; finished runs found in ``work`` (a benchmark.json) are
    reused. ``seeds``: per variant, or {variant: seeds}."""
    import tomli_w
    work.mkdir(parents=True, exist_ok=True)
    specimen = prepare_specimen(base, work)
    tasks = []
    for name, changes in variants.items():
        n_seeds = seeds.get(name, max(seeds.values())) if isinstance(seeds, dict) else seeds
        for seed in range(1, n_seeds + 1):
            out = work / f"{name}_{seed}"
            done = out / "benchmark.json"
            if done.is_file():
                tasks.append((name, seed, None, out))
                continue
            data = merged(base, changes)
            data.setdefault("breakage", {})["seed"] = seed
            toml = work / f"{name}_{seed}.toml"
            toml.write_text(tomli_w.dumps(data))
            tasks.append((name, seed, toml, out))

    def task(item):
        name, seed, toml, out = item
        if toml is None:
            return json.loads((out / "benchmark.json").read_text())
        row = run_one(toml, out, specimen)
        if "failed" not in row:
            (out / "benchmark.json").write_text(json.dumps(row))
        say(f"# {name} seed {seed}: " + ", ".join(f"{k} {row[k]:.4g}" if isinstance(row[k], float)
                                                    else f"{k} {row[k]}" for k in row
                                                    if k in METRICS or k == "failed"))
        return row

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        rows = list(pool.map(task, tasks))
    return {(name, seed): row for (name, seed, _, _), row in zip(tasks, rows)}


def mean_se(values) -> tuple[float, float]:
    """(mean, standard error) of the finite values: the study's own estimator, so that a
    benchmark and a study report agree (round-off included)."""
    from pycrush.analysis.ensemble import mean_se as study_mean_se
    return study_mean_se(values)[:2]


def summarize(results: dict, name: str, keys=METRICS) -> dict:
    rows = [r for (n, _), r in results.items() if n == name and "failed" not in r]
    out = {k: mean_se([r[k] for r in rows]) for k in keys}
    # how many finite values each mean rests on (Welch's t needs them)
    out["counts"] = {k: int(np.isfinite(np.asarray([r[k] for r in rows], float)).sum())
                     for k in keys}
    # the e-log sigma curve: the plates' displacement fixes e at every snapshot (mass is
    # conserved), so two curves differ in the stress reached at the same e: compare
    # log10(sigma_v) snapshot by snapshot (the consolidation point left out)
    curves = [np.log10(np.array(r["stress_curve"][1:])) for r in rows]
    if curves and len({len(c) for c in curves}) == 1:
        c = np.array(curves)
        out["log_stress_curve"] = (c.mean(axis=0), c.std(axis=0, ddof=1) / len(c) ** 0.5
                                   if len(c) > 1 else np.full(c.shape[1], np.nan))
        # one number per run for the whole curve, so that its difference has an honest
        # standard error (the largest difference over ten snapshots is picked from noise and
        # exceeds two of its standard errors far more often than 5 % of the time)
        out["log_stress_mean"] = mean_se(c.mean(axis=1))
        out["counts"]["log_stress_mean"] = len(c)
    out["runs"] = len(rows)
    out["failed"] = [r["failed"] for (n, _), r in results.items() if n == name and "failed" in r]
    return out


def difference(a: dict, b: dict, key: str) -> tuple[float, float]:
    """(b - a, its standard error) of the ensemble means."""
    (ma, sa), (mb, sb) = a[key], b[key]
    return mb - ma, float(np.hypot(sa, sb))


def welch_difference(a: dict, b: dict, key: str) -> tuple[float, float, float]:
    """(b - a, its standard error, Welch's two-sided p) of two summaries' means: the test the
    study reports use (pycrush.analysis.ensemble.welch), so that a benchmark's verdict and a
    report's agree; p is nan where a side has fewer than two values."""
    from pycrush.analysis.ensemble import welch
    (ma, sa), (mb, sb) = a[key], b[key]
    w = welch((ma, sa, a["counts"].get(key, 0)), (mb, sb, b["counts"].get(key, 0)))
    return w["d"], w["se"], w["p"]


def curve_difference(a: dict, b: dict) -> tuple[float, float]:
    """The largest |difference| of the mean e-log sigma curves, as log10 of the stress at the
    same void ratio (same snapshot), and the standard error at that snapshot: descriptive
    only, being the largest of many (use ``log_stress_mean`` to decide)."""
    key = "log_stress_curve"
    if key not in a or key not in b or len(a[key][0]) != len(b[key][0]):
        return np.nan, np.nan
    d = b[key][0] - a[key][0]
    se = np.hypot(a[key][1], b[key][1])
    k = int(np.nanargmax(np.abs(d)))
    return float(d[k]), float(se[k])


def fmt(m: float, se: float, digits: int = 3) -> str:
    if not np.isfinite(m):
        return "–"
    return f"{m:.{digits}g} ± {se:.2g}" if np.isfinite(se) else f"{m:.{digits}g}"
