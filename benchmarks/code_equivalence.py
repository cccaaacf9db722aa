"""Does a change of code that should change only round-off change the physics? The same
ensemble with this working tree and with another revision, side by side.

    .venv/bin/python benchmarks/code_equivalence.py CONFIG --against REV [--this REV2]
                     [--configuration N] [--seeds 12] [--jobs 1] [--out DIR] [--doc NAME]

A change that only reorders sums (one read of the contacts instead of two, longer runs
between neighbour rebuilds) changes a chaotic DEM trajectory from its first differing bit
on, so two runs are never compared state by state: both trees run the same ensemble
(breakage seeds 1..N on one prepared specimen, made by this tree), and the table gives the
change of each ensemble mean (this tree minus REV), its standard error and Welch's p, as
benchmarks/convergence.py does for a parameter. Runs alternate between the trees seed by
seed, so that both meet the same load on the machine and the wall-time ratio is fair.
REV (and REV2, with ``--this``: then the working tree may change while the ensemble runs)
is checked out with ``git worktree`` under the work folder; its runs get that tree first on
their path (the subprocess' working folder and PYTHONPATH). The analysis of every run is
this tree's. Not a test; run on demand and record the table in docs/.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from convergence import KEYS, cell, expansion_of, lammps_version, step_counts, t_critical
from ensemble import fmt, load_base, run_variants, summarize, welch_difference

ROOT = Path(__file__).resolve().parent.parent


def checkout(rev: str, where: Path) -> str:
    """A worktree of ``rev`` at ``where`` (kept for reuse); returns its commit."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", rev], check=True,
                            capture_output=True, text=True).stdout.strip()
    if not (where / "pycrush").is_dir():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(where),
                        commit], check=True, capture_output=True)
    return commit


def run_with_tree(tree: Path | None, *args):
    """run_variants with ``tree``'s pycrush first on the runs' path (None: this tree)."""
    if tree is None:
        return run_variants(*args)
    cwd, path = os.getcwd(), os.environ.get("PYTHONPATH")
    os.chdir(tree)
    os.environ["PYTHONPATH"] = str(tree)
    try:
        return run_variants(*args)
    finally:
        os.chdir(cwd)
        if path is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = path


def in_hold_events(work: Path, name: str, seeds: int) -> tuple[list[int], np.ndarray]:
    """Per run, the breakages found during holds; pooled, their F / F_lim at detection."""
    import h5py
    counts, ratios = [], []
    for seed in range(1, seeds + 1):
        path = work / f"{name}_{seed}" / "results.h5"
        if not path.is_file():
            continue
        with h5py.File(path, "r") as f:
            if "events" not in f:
                counts.append(0)
                continue
            held = f["events/in_hold"][()] == 1
            counts.append(int(held.sum()))
            ratios.append(f["events/ratio"][()][held])
    return counts, np.concatenate(ratios) if ratios else np.zeros(0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config")
    p.add_argument("--against", required=True, metavar="REV", help="the revision to compare with")
    p.add_argument("--this", default=None, metavar="REV2",
                   help="a revision instead of the working tree (checked out like REV)")
    p.add_argument("--configuration", type=int, default=None,
                   help="fragments per breakage (a study file: its first value otherwise)")
    p.add_argument("--seeds", type=int, default=12)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--out", default=None)
    p.add_argument("--doc", metavar="NAME", help="write docs/code-equivalence-<NAME>.md")
    args = p.parse_args(argv)
    base = load_base(args.config, args.configuration)
    base.setdefault("breakage", {})["enabled"] = True
    work = Path(args.out or tempfile.mkdtemp(prefix="pycrush-code-equivalence-")).resolve()
    work.mkdir(parents=True, exist_ok=True)
    commit = checkout(args.against, work / "tree")
    this_tree = None
    if args.this:
        checkout(args.this, work / "tree-this")
        this_tree = work / "tree-this"
    results = {}
    for seed in range(1, args.seeds + 1):      # alternate: the same load for both trees
        results.update(run_with_tree(this_tree, base, {"this": {}}, seed, work, args.jobs))
        results.update(run_with_tree(work / "tree", base, {"rev": {}}, seed, work, args.jobs))
    ref, new = summarize(results, "rev"), summarize(results, "this")
    this_root = this_tree or ROOT
    head = subprocess.run(["git", "-C", str(this_root), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(this_root), "status", "--porcelain", "pycrush"],
                           capture_output=True, text=True).stdout.strip()
    header = (f"Code equivalence on {args.config} (configuration {base['breakage'].get('configuration')}): "
              f"this tree ({head}{' with uncommitted changes' if dirty else ''}) against "
              f"{args.against} ({commit[:7]}), ensembles of {args.seeds} breakage seeds on one "
              f"specimen, the trees alternating seed by seed; measured {datetime.date.today()} "
              f"on {platform.node()} ({platform.machine()}, {os.cpu_count()} cores), lammps "
              f"{lammps_version()}, expansion = {expansion_of(base)}. Change of the ensemble "
              f"mean (this minus {args.against}), ± its standard error, and Welch's two-sided p; "
              f"* marks a change resolved at 95 % (with {args.seeds} seeds a side about "
              f"{t_critical(args.seeds):.2g} standard errors).")
    lines = [header, "", "| tree | runs | " + " | ".join(KEYS) + " | mean log10 σ_v at same e | "
             "steps held / loading [k] | wall time [s] |", "|---|---|" + "---|" * (len(KEYS) + 3)]
    lines.append(f"| {args.against} (absolute) | {ref['runs']} | " + " | ".join(fmt(*ref[k]) for k in KEYS)
                 + " | " + fmt(*ref["log_stress_mean"][:2]) + " | " + step_counts(work, "rev", args.seeds)
                 + " | " + fmt(*ref["wall_time"]) + " |")
    out = {}
    cells = []
    for k in KEYS + ("log_stress_mean",):
        out[k] = welch_difference(ref, new, k)
        cells.append(cell(*out[k]))
    ratio = np.array([results[("this", s)]["wall_time"] / results[("rev", s)]["wall_time"]
                      for s in range(1, args.seeds + 1)
                      if "failed" not in results[("this", s)] and "failed" not in results[("rev", s)]])
    out["wall_ratio"] = (float(np.exp(np.mean(np.log(ratio)))),
                         float(np.std(np.log(ratio), ddof=1) / len(ratio) ** 0.5) if len(ratio) > 1 else np.nan)
    lines.append(f"| this (change) | {new['runs']} | " + " | ".join(cells) + " | "
                 + step_counts(work, "this", args.seeds) + " | " + fmt(*new["wall_time"])
                 + f" (x {out['wall_ratio'][0]:.3f} per seed, geometric mean) |")
    from scipy import stats
    held = {side: in_hold_events(work, side, args.seeds) for side in ("rev", "this")}
    (n_ref, r_ref), (n_new, r_new) = held["rev"], held["this"]
    t = stats.ttest_ind(n_new, n_ref, equal_var=False) if min(len(n_ref), len(n_new)) > 1 else None
    out["in_hold_events"] = (float(np.mean(n_new) - np.mean(n_ref)),
                             float(np.hypot(np.std(n_ref, ddof=1) / len(n_ref) ** 0.5,
                                            np.std(n_new, ddof=1) / len(n_new) ** 0.5)),
                             float(t.pvalue) if t is not None else np.nan)
    q = (lambda r: f"{np.median(r):.3f} / {np.percentile(r, 90):.3f}" if len(r) else "–")
    lines += ["", f"Breakages found during holds, per run: {args.against} {np.mean(n_ref):.1f}, this "
              f"{np.mean(n_new):.1f} ({cell(*out['in_hold_events'])}); their F / F_lim at detection, "
              f"median / p90 over all runs: {args.against} {q(r_ref)}, this {q(r_new)}."]
    text = "\n".join(lines)
    print(text)
    (work / "code_equivalence.json").write_text(json.dumps(dict(config=args.config, against=commit,
                                                                seeds=args.seeds, differences=out),
                                                           indent=1, default=float))
    if args.doc:
        (ROOT / "docs" / f"code-equivalence-{args.doc}.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
