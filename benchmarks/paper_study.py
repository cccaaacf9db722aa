"""The paper-scale study put together from runs made on different machines and days.

    .venv/bin/python benchmarks/paper_study.py add RUN_DIR... [--code REV]
    .venv/bin/python benchmarks/paper_study.py claims [--doc NAME]
    .venv/bin/python benchmarks/paper_study.py figures [--doc NAME]

A run of ``pycrush study inputs/self_organization.toml`` takes 2-5 hours on one core, the
study of 8 runs more than a working session, and a machine that is not kept loses its study
folder (docs/paper-scale.md). So the study's runs are made a few at a time, and what the
study report needs of each run, its headline numbers (the ones `pycrush study` puts in
report.md and study.h5: pycrush.analysis.report.headline) and its generation tables, is kept
as one row of the committed table ``docs/paper-scale-study-runs.csv``:

- ``add RUN_DIR...`` analyses each finished run folder (a study's runs/<variant>/seed-<N>, or
  any run of the study file) and writes its row, replacing an earlier row of the same
  configuration and breakage seed; the row records the machine, LAMMPS version, pycrush
  revision (``--code``, e.g. the commit the run's checkout was at), wall time and date.
  With the row it writes docs/paper-scale-study/<variant>_seed-<N>.json: the run's analysis
  without its particle and contact tables (series, gradations, generation tables, the dense
  compression record, the snapshots' roses and PDFs; numbers to 7 significant digits), a
  few tens of kB, which is all the study's figures draw.
- ``claims`` groups the rows by configuration and checks the paper's claims exactly as the
  study report does (pycrush/study/claims.py: Welch's t-test at 95 % on 4 against 45
  fragments), with the per-configuration means ± standard errors and every row; with
  ``--doc NAME`` into docs/paper-scale-study-<NAME>.md.
- ``figures`` draws the study report's figures (pycrush.study.report.study_figures: ensemble
  bands per configuration, and the first seed of each overlaid) from those files; with
  ``--doc NAME`` into docs/paper-scale-study-<NAME>/ (PNG).

Runs compressed from another packing than the study's own go to a table of their own
(``--table``, ``--analyses``; ``claims --specimen TEXT`` says what their one specimen is):
docs/paper-scale-study-one-specimen.csv holds the runs on 45/seed 2's packing.

Rows whose run folder was not kept (runs made before this script) were copied from the tables
of docs/paper-comparison.md by hand; their ``source`` column says so, and numbers the doc did
not give are empty.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE))

TABLE = HERE / "docs" / "paper-scale-study-runs.csv"
ANALYSES = HERE / "docs" / "paper-scale-study"      # one compact analysis per run (JSON)
# what the figures read of a snapshot (its particle and contact tables are most of the bytes)
SNAPSHOT_KEEP = ("coordination", "coordination_pdf", "force_pdf", "force_pdf_x", "rose_mean_force",
                 "rose_share", "rose_theta")
# what a row keeps besides the headline numbers
META = ("configuration", "breakage_seed", "specimen_seed", "source", "code", "machine", "date",
        "wall_time_min", "lammps_run_time_s", "alpha_range_mm", "mass_percent_by_generation",
        "particles_by_generation", "events_by_generation")


def _ints(values) -> str:
    return " ".join(str(int(round(float(v)))) for v in values)


def row_of(run_dir: Path, code: str, analyses: Path = ANALYSES) -> dict:
    """One run folder's row (analysed first where it has not been); its compact analysis goes
    to ``analyses``."""
    from pycrush.analysis.report import headline
    from pycrush.analysis.run import analyze_run, load_analysis
    from pycrush.config import load_config
    from pycrush.study.report import _ran_on
    cfg = load_config(run_dir / "config.toml")
    summary = json.loads((run_dir / "summary.json").read_text())
    if not summary.get("complete"):
        raise SystemExit(f"{run_dir}: the run is not complete (summary.json); finish it first")
    analyze_run(run_dir, progress=False)
    a = load_analysis(run_dir)
    head = headline(a, summary)
    analyses.mkdir(parents=True, exist_ok=True)
    (analyses / f"{variant_of(cfg.breakage.configuration, cfg.breakage.seed)}.json").write_text(
        json.dumps(compact_analysis(a), separators=(",", ":")))
    g, e = a["generations"], a["events_per_generation"]
    comp = summary.get("stages", {}).get("compress", {})
    row = dict(configuration=int(cfg.breakage.configuration), breakage_seed=int(cfg.breakage.seed),
               specimen_seed=int(cfg.run.seed), source=f"run folder ({run_dir.name})", code=code,
               machine=_ran_on(run_dir / "results.h5"),
               date=datetime.date.today().isoformat(),
               wall_time_min=round(float(comp.get("wall_time", np.nan)) / 60, 1),
               # the loading's LAMMPS time over every process of the run (resumes included)
               lammps_run_time_s=round(float(comp.get("lammps_run_time", np.nan)), 1),
               mass_percent_by_generation=" ".join(f"{v:.1f}" for v in g["mass_percent"]),
               particles_by_generation=_ints(g["number"]),
               events_by_generation=_ints(e["events"]))
    for k, v in head.items():
        if k not in row and k != "wall_time_s":
            row[k] = v if isinstance(v, str) else float(v)
    return row


def compact_analysis(a: dict) -> dict:
    """An analysis (pycrush.analysis.run.load_analysis) as JSON-able lists, without the
    snapshots' particle and contact tables."""
    def lists(group):
        return {k: _seven(np.asarray(v)) for k, v in group.items()}
    out = {g: lists(a[g]) for g in ("series", "gradation", "generations", "events_per_generation",
                                    "record") if g in a}
    out["attrs"] = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in a["attrs"].items()}
    out["snapshots"] = [lists({k: v for k, v in snap.items() if k in SNAPSHOT_KEEP})
                        for snap in a["snapshots"]]
    return out


def _seven(v: np.ndarray):
    """As a list, floats to 7 significant digits (what a figure or a mean can show; the
    files stay a few tens of kB)."""
    if v.dtype.kind != "f":
        return v.tolist()
    return np.array([float(f"{x:.7g}") for x in v.ravel()]).reshape(v.shape).tolist()


def expand_analysis(d: dict) -> dict:
    """:func:`compact_analysis` back as numpy arrays (what the plotting functions read)."""
    def arrays(group):
        return {k: np.asarray(v) for k, v in group.items()}
    a = {g: arrays(d[g]) for g in ("series", "gradation", "generations", "events_per_generation",
                                   "record") if g in d}
    a["attrs"], a["protocol"] = dict(d["attrs"]), "oedometer"
    a["snapshots"] = [arrays(s) for s in d["snapshots"]]
    return a


def variant_of(configuration, seed) -> str:
    return f"configuration-{int(configuration)}_seed-{int(seed)}"


def read_table(path: Path = TABLE) -> list[dict]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def write_table(rows: list[dict], path: Path = TABLE) -> None:
    keys = list(META)
    for r in rows:
        keys += [k for k in r if k not in keys]
    rows = sorted(rows, key=lambda r: (int(r["configuration"]), int(r["breakage_seed"])))
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k, "")) for k in keys})


def _cell(v):
    if isinstance(v, float):
        return "" if not np.isfinite(v) else repr(v)      # exact: claims from the table = the report's
    return v


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return np.nan


def generation_mean_of(mass_percent: str) -> float:
    """G = sum_g g m_g / 100 from a row's "mass % by generation" cell (nan if empty)."""
    from pycrush.analysis.breakage_index import mean_generation
    m = [float(v) for v in str(mass_percent).split()]
    return mean_generation(np.arange(len(m)), m) if m else np.nan


def claims_doc(rows: list[dict], specimen: str = "", table: Path = TABLE) -> str:
    """The claims page of ``rows``. ``specimen``: what the one specimen of every row is, for a
    table whose runs were all compressed from one packing other than the study's own (the
    page's opening then says that instead of "the one specimen the study prepares")."""
    from pycrush.analysis.ensemble import CONFIDENCE, mean_se, mean_se_text
    from pycrush.study import claims
    by_n: dict[int, list[dict]] = {}
    for r in rows:
        h = {k: _num(v) for k, v in r.items() if k not in META}
        # G from the generation table where the row predates the headline's G (transcribed
        # rows: mass % to 0.1 %, so G to about 0.005), and B_r / G = <Delta> / B_p0
        if not np.isfinite(h.get("generation_mean_final", np.nan)):
            h["generation_mean_final"] = generation_mean_of(r.get("mass_percent_by_generation", ""))
        h["relative_breakage_per_generation"] = h.get("relative_breakage", np.nan) / h["generation_mean_final"]
        by_n.setdefault(int(r["configuration"]), []).append(h)
    order = sorted(by_n)
    other = [r for r in rows if "packing" in str(r.get("source", ""))]
    lines = ["# The paper-scale study, run by run", "",
             f"Written by `benchmarks/paper_study.py claims` on {datetime.date.today().isoformat()} "
             f"from {_shown(table)} ({len(rows)} runs: "
             + ", ".join(f"{len(by_n[n])} with {n} fragments" for n in order) + "). "
             "Every run is `inputs/self_organization.toml` (845 grains, the paper's table), "
             + (f"breakage seeds on one specimen: {specimen}" if specimen else
                "breakage seeds on the one specimen the study prepares"
                + (f" except {len(other)} run(s) on other packings of the same file (a specimen "
                   f"prepared on another number of ranks or another CPU: their source column), "
                   f"whose scatter includes the specimen's" if other else ""))
             + "; the table's columns say where and with which code each run was made. "
             "docs/paper-comparison.md discusses them.", ""]
    if len(order) >= 2:
        table_rows = claims.evaluate(by_n)
        lines += ["## The paper's claims", "",
                  f"As the study report checks them: the change from {order[0]} to {order[-1]} "
                  f"fragments, Welch's two-sided t-test at {100 * CONFIDENCE:.0f} % (a "
                  "configuration with one run has no standard error: its verdict is the sign "
                  "alone, marked so). The trend verdict needs no standard error: Jonckheere-"
                  "Terpstra's test of the order through every configuration on every run, "
                  "exact and two-sided (pycrush.analysis.ensemble.trend); with n runs its "
                  "smallest possible p is 2 over the number of ways to share them out among "
                  "the configurations.", "", claims.claims_table(table_rows, order), ""]
    keys = ["alpha", "alpha_r2", "relative_breakage", "p_y_MPa", "onset_stress_MPa",
            "compression_index", "p_mean_after_yield_MPa", "events", "particles",
            "stress_final_MPa", "anisotropy_final", "contacts_final", "normal_force_mean_N",
            "coordination_final", "coordination_peak", "generation_max", "returned",
            "alpha_crushable", "alpha_crushable_r2", "rattler_share_final",
            "coordination_peak_crushable", "generation_mean_final", "size_reduction_final",
            "relative_breakage_per_generation"]
    from pycrush.analysis.report import HEADLINE_NAMES
    names = {**HEADLINE_NAMES,
             "relative_breakage_per_generation": "B_r / G (= decades per breakage / B_p initial)"}

    def pm(values):
        m, se, n = mean_se(values)
        return mean_se_text(m, se if n > 1 else np.nan)
    lines += ["## Means ± standard errors per configuration", "",
              "| quantity | " + " | ".join(f"{n} (n = {len(by_n[n])})" for n in order) + " |",
              "|---|" + "---|" * len(order)]
    for k in keys:
        lines.append(f"| {names.get(k, k)} | "
                     + " | ".join(pm([h.get(k, np.nan) for h in by_n[n]]) for n in order) + " |")
    lines += ["", "## Every run", "",
              "| configuration | seed | wall [min] | events | particles | B_r | alpha (range mm, r²) | "
              "p_y [MPa] | mass % by generation | source | code | machine |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    def num(r, key, fmt):
        # the table keeps full precision; the page shows what the numbers resolve
        v = r.get(key)
        return "–" if v in (None, "") else format(float(v), fmt)

    for r in sorted(rows, key=lambda r: (int(r["configuration"]), int(r["breakage_seed"]))):
        lines.append("| " + " | ".join([
            r["configuration"], r["breakage_seed"], num(r, "wall_time_min", ".1f"),
            num(r, "events", ".0f"), num(r, "particles", ".0f"), num(r, "relative_breakage", ".4f"),
            f"{num(r, 'alpha', '.3f')} ({r.get('alpha_range_mm', '')}, {num(r, 'alpha_r2', '.3f')})",
            num(r, "p_y_MPa", ".2f"), r.get("mass_percent_by_generation", ""), r["source"],
            r.get("code", ""), r.get("machine", "")]) + " |")
    return "\n".join(lines) + "\n"


def _shown(path: Path) -> str:
    """A path as the page shows it: inside the repository, relative to it."""
    path = Path(path).resolve()
    return str(path.relative_to(HERE)) if path.is_relative_to(HERE) else path.name


def figures(rows: list[dict], out: Path, analyses: Path = ANALYSES) -> list[Path]:
    """The study report's figures from the runs' compact analyses (PNG only)."""
    from pycrush.study.report import study_figures
    by_variant: dict[str, list[dict]] = {}
    for r in sorted(rows, key=lambda r: (int(r["configuration"]), int(r["breakage_seed"]))):
        path = analyses / f"{variant_of(r['configuration'], r['breakage_seed'])}.json"
        if path.is_file():
            by_variant.setdefault(f"configuration-{r['configuration']}", []).append(
                expand_analysis(json.loads(path.read_text())))
    if not by_variant:
        raise SystemExit(f"no compact analysis in {analyses}: `add` the run folders first")
    written = study_figures(by_variant, out)
    for p in written:
        if p.suffix == ".pdf":
            p.unlink()
    return [p for p in written if p.suffix == ".png"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("add", help="add finished run folders' rows to the table")
    a.add_argument("runs", nargs="+", type=Path)
    a.add_argument("--code", default="", help="the pycrush revision the runs were made with")
    a.add_argument("--table", type=Path, default=TABLE)
    a.add_argument("--analyses", type=Path, default=ANALYSES)
    c = sub.add_parser("claims", help="the claims and per-configuration means from the table")
    c.add_argument("--table", type=Path, default=TABLE)
    c.add_argument("--doc", help="write docs/paper-scale-study-<DOC>.md")
    c.add_argument("--specimen", default="", help="what the one specimen of every row is, where "
                   "the table's runs share a packing that is not the study's own")
    f = sub.add_parser("figures", help="the study report's figures from the runs' compact analyses")
    f.add_argument("--table", type=Path, default=TABLE)
    f.add_argument("--analyses", type=Path, default=ANALYSES)
    f.add_argument("--doc", help="write docs/paper-scale-study-<DOC>/ (default: ./paper-study-figures)")
    args = ap.parse_args(argv)
    rows = read_table(args.table)
    if args.cmd == "add":
        for d in args.runs:
            new = row_of(d, args.code, args.analyses)
            rows = [r for r in rows if (int(r["configuration"]), int(r["breakage_seed"])) !=
                    (new["configuration"], new["breakage_seed"])] + [new]
            print(f"{d}: {new['configuration']} fragments, seed {new['breakage_seed']}: "
                  f"{int(new['events'])} events, B_r {new['relative_breakage']:.3f}")
        write_table(rows, args.table)
        print(f"wrote {args.table}")
        return
    if args.cmd == "figures":
        out = HERE / "docs" / f"paper-scale-study-{args.doc}" if args.doc else Path("paper-study-figures")
        for p in figures(rows, out, args.analyses):
            print(f"wrote {p}")
        return
    text = claims_doc(rows, args.specimen, args.table)
    if args.doc:
        out = HERE / "docs" / f"paper-scale-study-{args.doc}.md"
        out.write_text(text)
        print(f"wrote {out}")
    else:
        print(text)


if __name__ == "__main__":
    main()
