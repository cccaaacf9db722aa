"""Is the default converged? Halve and double each numerical parameter, as ensembles.

    .venv/bin/python benchmarks/convergence.py [CONFIG] [--seeds 3] [--jobs 2] [--out DIR]

From the default configuration, one variant per parameter and factor: the fragment ramp
duration, the breakage check interval and the time-step safety factor (and, with the
quasi-static expansion, its relaxation tolerance) each x 0.5 and x 2. Every variant is an
ensemble over breakage seeds on the same prepared specimen. For B_r, alpha, the number of
events, p_y and the e-log sigma curve (its largest difference at any snapshot) the table
gives the change of the ensemble mean against the default and its standard error; a
parameter is converged when every change is within two standard errors.
Writes convergence.json and, with --doc, docs/convergence-table.md and docs/convergence.png.
"""
from __future__ import annotations

import argparse
import datetime
import json
import platform
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from ensemble import curve_difference, difference, fmt, run_variants, summarize

KEYS = ("B_r", "alpha", "events", "p_y_MPa")


def variants_for(base: dict) -> dict:
    v = {"default": {}}
    for factor, tag in ((0.5, "half"), (2.0, "double")):
        v[f"ramp_{tag}"] = {"breakage": {"ramp_duration_s": f"x{factor}"}}
        v[f"check_{tag}"] = {"breakage": {"check_interval_s": f"x{factor}"}}
        v[f"timestep_{tag}"] = {"numerics": {"timestep_safety": f"x{factor}"}}
        if base.get("breakage", {}).get("expansion", "") == "quasi_static":
            v[f"relax_{tag}"] = {"breakage": {"relax_tolerance": f"x{factor}"}}
    return v


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default="inputs/small.toml")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default=None)
    p.add_argument("--only", nargs="*", help="run only these variants")
    p.add_argument("--doc", action="store_true", help="write docs/convergence-table.md and .png")
    args = p.parse_args(argv)
    base = tomllib.loads(Path(args.config).read_text())
    base.setdefault("breakage", {})["enabled"] = True
    variants = variants_for(base)
    if args.only:
        variants = {k: v for k, v in variants.items() if k in args.only or k == "default"}
    work = Path(args.out or tempfile.mkdtemp(prefix="pycrush-convergence-"))
    results = run_variants(base, variants, args.seeds, work, args.jobs)
    ref = summarize(results, "default")
    header = (f"Convergence of {args.config}: ensembles of {args.seeds} breakage seeds on one "
              f"specimen, measured {datetime.date.today()} on {platform.node()} "
              f"({platform.machine()}, 2 cores). Change of the ensemble mean against the "
              f"default, ± its standard error; * marks a change beyond two standard errors.")
    lines = [header, "", "| variant | runs | " + " | ".join(f"Δ {k}" for k in KEYS) +
             " | max Δe (curve) | wall time [s] |", "|---|---|" + "---|" * (len(KEYS) + 2)]
    lines.append(f"| default (absolute) | {ref['runs']} | " +
                 " | ".join(fmt(*ref[k]) for k in KEYS) + " | – | " + fmt(*ref["wall_time"]) + " |")
    out = {}
    for name in variants:
        if name == "default":
            continue
        s = summarize(results, name)
        cells = []
        out[name] = {}
        for k in KEYS:
            d, se = difference(ref, s, k)
            out[name][k] = (d, se)
            flag = "*" if np.isfinite(se) and abs(d) > 2 * se else ""
            cells.append(fmt(d, se) + flag)
        d, se = curve_difference(ref, s)
        out[name]["e_curve"] = (d, se)
        cells.append(fmt(d, se) + ("*" if np.isfinite(se) and abs(d) > 2 * se else ""))
        lines.append(f"| {name} | {s['runs']} | " + " | ".join(cells) + " | " + fmt(*s["wall_time"]) + " |")
    text = "\n".join(lines)
    print(text)
    (work / "convergence.json").write_text(json.dumps(dict(config=args.config, seeds=args.seeds,
                                                           differences=out), indent=1, default=float))
    if args.doc:
        Path("docs/convergence-table.md").write_text(text + "\n")
        plot(results, variants, Path("docs/convergence.png"))
    return 0


def plot(results, variants, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for name in variants:
        rows = [r for (n, _), r in results.items() if n == name and "failed" not in r]
        if not rows:
            continue
        s = np.mean([r["stress_curve"] for r in rows], axis=0)
        e = np.mean([r["e_curve"] for r in rows], axis=0)
        b = np.mean([r["B_r_curve"] for r in rows], axis=0)
        style = dict(lw=2.2, color="k") if name == "default" else dict(lw=1)
        axes[0].semilogx(s[1:], e[1:], label=name, **style)
        axes[1].semilogx(s[1:], b[1:], label=name, **style)
    axes[0].set_xlabel("vertical stress [MPa]"); axes[0].set_ylabel("void ratio e (mean)")
    axes[1].set_xlabel("vertical stress [MPa]"); axes[1].set_ylabel("B_r (mean)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    raise SystemExit(main())
