"""The study report: per variant the ensemble mean ± standard error of every headline number,
the differences between neighbouring variants with their standard errors (resolved or not),
curves as mean with a band, failed runs with their errors, and study.h5.

study.h5 layout::

    /runs/<column>            one row per finished run: variant, seed, the varied keys (each a
                              column named after its key), every headline number
    /series/<variant>/seed-N/<quantity>   the run's per-snapshot series (stress, e, B_r, ...)
    attrs of /                keys (the varied keys), seeds
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from ..analysis.ensemble import CONFIDENCE, PERMUTATIONS, curve_mean_se, difference, mean_se, mean_se_text, paired
from ..analysis.report import HEADLINE_NAMES, _table, headline
from ..analysis.run import analyze_run, load_analysis
from ..io.atomic import atomic_path
from . import claims
from .plan import StudyPlan

SERIES = ("stress_vertical", "void_ratio", "relative_breakage", "alpha", "p_mean",
          "fabric_deviator", "strain", "particles")


def _pm(t) -> str:
    m, se, n = t
    return mean_se_text(m, se, single=" (n = 1)")


def study_figures(analyses: dict[str, list[dict]], out: Path) -> list[Path]:
    """The study's figures from {variant: [analysis of each of its runs]} (variants in order):
    ensemble means with ± 1 standard error bands into ``out``, and the first run of every
    variant overlaid into ``out/seed-1`` (gradations, roses and PDFs do not average)."""
    from ..plotting.ensemble import write_figures as band_figures
    from ..plotting.study import write_figures as overlay_figures
    curves = {}
    for v, runs in analyses.items():
        if runs:
            curves[v] = {k: curve_mean_se([a["series"][k] for a in runs]) for k in SERIES}
            curves[v]["runs"] = len(runs)
            curves[v]["record"] = record_mean_se([a.get("record") or {} for a in runs])
    figures = band_figures(curves, out) if curves else []
    first = {v: runs[0] for v, runs in analyses.items() if runs}
    return figures + overlay_figures(first, out / "seed-1")


def write_study_report(study_dir: Path, plan: StudyPlan, failed: dict, quiet: bool = True) -> Path:
    heads, analyses, machines = {}, {}, set()
    for run in plan.runs:
        if run.name in failed:
            continue
        d = study_dir / "runs" / run.variant / f"seed-{run.seed}"
        analyze_run(d, progress=not quiet)
        a = load_analysis(d)
        analyses[run.name] = a
        heads[run.name] = headline(a, json.loads((d / "summary.json").read_text()))
        machines.add(_ran_on(d / "results.h5"))
    variants = plan.variants
    numeric = [k for k, v in next(iter(heads.values())).items() if not isinstance(v, str)]
    ens = {}
    for v in variants:
        names = [r.name for r in plan.runs if r.variant == v and r.name in heads]
        ens[v] = {k: mean_se([heads[n][k] for n in names]) for k in numeric}
        ens[v]["names"] = names
    out = study_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    figures = study_figures({v: [analyses[n] for n in ens[v]["names"]] for v in variants}, out)
    keys = [k for k in ("alpha", "relative_breakage", "p_y_MPa", "events", "particles", "e_start",
                        "e_final", "stress_final_MPa", "wall_time_s", "returned") if k in numeric]
    lines = ["# pycrush study report", "",
             f"{len(plan.runs)} runs: {len(variants)} variant(s) of {', '.join(plan.keys) or 'nothing'} "
             f"x {plan.seeds} breakage seed(s); specimen {plan.specimen_mode}. Values are ensemble "
             f"means ± standard errors over the seeds (n runs each).", "",
             "Wall times are of: " + "; ".join(sorted(machines)) + ".", "",
             "## Headline numbers per variant", "",
             _table(["variant", "n"] + [HEADLINE_NAMES.get(k, k) for k in keys],
                    [[v, len(ens[v]["names"])] + [_pm(ens[v][k]) for k in keys] for v in variants]), ""]
    if len(variants) > 1:
        per_seed = None
        if plan.specimen_mode == "per_seed":
            seed_of = {r.name: r.seed for r in plan.runs}
            per_seed = {v: {k: {seed_of[n]: heads[n][k] for n in ens[v]["names"]} for k in keys}
                        for v in variants}
        rows = neighbour_differences(variants, ens, keys, per_seed)
        how = (f"A difference (± sqrt(se_a² + se_b²)) is resolved when Welch's t-test, with "
               f"its degrees of freedom, gives a two-sided p below {1 - CONFIDENCE:.2g} "
               f"({100 * CONFIDENCE:.0f} % confidence; with 2 seeds a side the difference "
               f"must exceed 4-13 standard errors).")
        if per_seed is not None:
            how = (f"Every seed has its own specimen, compressed by every variant: a difference is "
                   f"the mean of the seed-by-seed differences (± their standard error), resolved "
                   f"when the paired t-test gives a two-sided p below {1 - CONFIDENCE:.2g} "
                   f"({100 * CONFIDENCE:.0f} % confidence).")
        lines += ["## Differences between neighbouring variants", "", how, "",
                  _table(["difference"] + [HEADLINE_NAMES.get(k, k) for k in keys], rows), ""]
    lines += generations_section(variants, ens, analyses)
    if claims.applies(plan.keys):
        lines += claims_section(plan, heads)
    if failed:
        lines += ["## Failed runs", "", _table(["run", "error"], [[n, e] for n, e in failed.items()]), ""]
    lines += ["## Every run", "",
              _table(["run"] + [HEADLINE_NAMES.get(k, k) for k in keys],
                     [[n] + [heads[n][k] for k in keys] for n in heads]), "",
              "## Figures", "", "Ensemble means with ± 1 standard error bands:", ""]
    lines += [f"![{p.stem}]({p.name})" for p in figures if p.suffix == ".png" and p.parent == out]
    lines += ["", "Seed 1 of every variant (gradations, roses, PDFs do not average):", ""]
    lines += [f"![{p.stem}](seed-1/{p.name})" for p in figures if p.suffix == ".png" and p.parent != out]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    _write_h5(out / "study.h5", plan, heads, analyses, numeric)
    return path


def _ran_on(results: Path) -> str:
    """Machine, LAMMPS version and MPI ranks a run's results.h5 records (its last part, for
    a resumed run)."""
    import h5py
    with h5py.File(results, "r") as h5:
        a = dict(h5["run"].attrs) if "run" in h5 else {}
    ranks = int(a.get("mpi_ranks", 1))
    return (f"{a.get('machine', 'machine not recorded')}, lammps {a.get('lammps_version', '?')}, "
            f"{ranks} MPI rank{'s' if ranks > 1 else ''} a run")


def record_mean_se(records: list[dict]) -> dict:
    """Row-by-row mean and standard error of the runs' dense compression records (rows at the
    same plate displacement in every run: every record_interval_mm and at each snapshot),
    truncated to the shortest; {} unless every run has one. With a shared specimen the void
    ratio is the same in every run (the plates' travel is prescribed) and the stress
    scatters, so the curve is the mean stress at each void ratio."""
    if not records or any(len(r.get("stress_vertical", ())) == 0 for r in records):
        return {}
    return {k: curve_mean_se([r[k] for r in records])
            for k in ("strain", "void_ratio", "stress_vertical")}


def _padded_mean(arrays) -> np.ndarray:
    n = max(len(a) for a in arrays)
    return np.mean([np.pad(np.asarray(a, float), (0, n - len(a))) for a in arrays], axis=0)


def generations_section(variants, ens, analyses) -> list[str]:
    """Per variant, the generation table at the end averaged over its seeds: mass %, number
    of particles, and breakage events per generation of the particle that broke."""
    rows = []
    for v in variants:
        names = ens[v]["names"]
        if not names:
            continue
        mass = _padded_mean([analyses[n]["generations"]["mass_percent"] for n in names])
        number = _padded_mean([analyses[n]["generations"]["number"] for n in names])
        events = _padded_mean([analyses[n]["events_per_generation"]["events"] for n in names])
        for g in range(max(len(mass), len(events))):
            rows.append([v, g, mass[g] if g < len(mass) else 0.0, number[g] if g < len(number) else 0.0,
                         events[g] if g < len(events) else 0.0])
    if not rows:
        return []
    return ["## Generations at the end (means over the seeds)", "",
            "Generation 0: never broken; 1: fragment of an original grain; and so on. Events: "
            "breakages of particles of that generation.", "",
            _table(["variant", "generation", "mass %", "particles", "events"], rows), ""]


def neighbour_differences(variants: list[str], ens: dict, keys: list[str],
                          per_seed: dict | None = None) -> list[list[str]]:
    """One row per pair of neighbouring variants: b - a of every key, ± its standard error,
    marked resolved at CONFIDENCE. ``ens``: {variant: {key: (mean, se, n)}}; ``per_seed``
    ({variant: {key: {seed: value}}}, where seed N of every variant compresses the same
    specimen): the difference is then taken seed by seed (paired t-test) over the seeds both
    have, so what a specimen does to both cancels."""
    rows = []
    for a, b in zip(variants[:-1], variants[1:]):
        cells = []
        for k in keys:
            if per_seed is None:
                d, se, resolved = difference(ens[a][k], ens[b][k])
            else:
                va, vb = per_seed[a][k], per_seed[b][k]
                common = sorted(set(va) & set(vb))
                w = paired([va[s] for s in common], [vb[s] for s in common])
                d, se, resolved = w["d"], w["se"], w["resolved"]
            cells.append("–" if not np.isfinite(d) else
                         mean_se_text(d, se, signed=True) + (" **resolved**" if resolved else ""))
        rows.append([f"{b} − {a}"] + cells)
    return rows


def claims_section(plan: StudyPlan, heads: dict) -> list[str]:
    """The paper's claims on the fragment configurations, as a report section."""
    by_n: dict[int, list[dict]] = {}
    seeds: dict[int, list[int]] = {}
    for run in plan.runs:
        if run.name in heads:
            n = int(run.values[claims.KEY])
            by_n.setdefault(n, []).append(heads[run.name])
            seeds.setdefault(n, []).append(run.seed)
    if len(by_n) < 2:
        return []
    order = sorted(by_n)
    per_seed = plan.specimen_mode == "per_seed"
    rows = claims.evaluate(by_n, seeds if per_seed else None)
    return ["## The paper's claims on the number of fragments", "",
            "Each claim checked on the ensemble means (± standard error) of the configurations; "
            "held / contradicted: the change from the fewest to the most fragments goes the "
            f"claimed / the other way and Welch's t-test resolves it at {100 * CONFIDENCE:.0f} % "
            "confidence (p below; pycrush/study/claims.py)"
            + ("; every seed has its own specimen, shared by the configurations, so the change "
               "is tested seed by seed (paired t-test)." if per_seed else ".")
            + " The trend verdict tests the order through every configuration on every run "
              f"(Jonckheere-Terpstra, exact or from {PERMUTATIONS:,} permutations, two-sided"
            + ("; Page's test with the specimens as blocks)." if per_seed else ")."),
            "", claims.claims_table(rows, order), ""]


def _write_h5(path: Path, plan: StudyPlan, heads: dict, analyses: dict, numeric: list) -> None:
    runs = [r for r in plan.runs if r.name in heads]
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            g = h5.create_group("runs")
            g["variant"] = np.array([r.variant for r in runs], dtype="S")
            g["seed"] = np.array([r.seed for r in runs])
            for key in plan.keys:
                values = [r.values[key] for r in runs]
                g[key] = np.array(values, dtype="S" if isinstance(values[0], str) else None)
            for k in numeric:
                g[k] = np.array([heads[r.name][k] for r in runs], float)
            for r in runs:
                s = h5.create_group(f"series/{r.variant}/seed-{r.seed}")
                for k in SERIES:
                    s[k] = np.asarray(analyses[r.name]["series"][k])
            h5.attrs["keys"] = ",".join(plan.keys)
            h5.attrs["seeds"] = plan.seeds
