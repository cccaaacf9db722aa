"""How much of the specimen's stress a hold keeps, per variant of a convergence ensemble.

    .venv/bin/python benchmarks/post_hold_stress.py WORK VARIANT...

WORK is a ``benchmarks/convergence.py --out`` folder (run folders VARIANT_SEED). For every
hold of every run: the vertical stress at the next point of the dense compression record
after the hold (at most 0.011 mm of plate travel later) over the stress at the breakage that
began it (the plates are held during the hold, so the ratio is what the hold lost, plus at
most 0.01 mm of reloading). Also the unbalanced ratio at the hold's end and its relaxation
steps after the ramp. The distribution over holds depends on the trajectories, so only
ensembles compare; not a test.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pycrush.io.store import read_table


def hold_stress_ratios(h5: Path) -> tuple[list[float], list[float], list[float]]:
    ev, rec, ch = read_table(h5, "events"), read_table(h5, "record"), read_table(h5, "checks")
    holds = ch["hold_steps"] > 0
    d, sv = rec["displacement"], rec["stress_vertical"]
    kept, seen = [], set()
    for i in np.flatnonzero(ev["in_hold"] == 0):
        step = int(ev["step"][i])
        if step in seen:                  # one hold per check (its first event)
            continue
        seen.add(step)
        j = np.searchsorted(d, ev["displacement"][i] + 1e-12)
        if j < len(d) and d[j] - ev["displacement"][i] < 0.011e-3:
            kept.append(float(sv[j] / ev["stress_vertical"][i]))
    return kept, list(ch["unbalanced_ratio"][holds]), list(ch["relax_steps"][holds])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2:
        raise SystemExit(__doc__)
    work = Path(argv[0])
    print("| variant | runs | holds | stress after / before: median | p10 | unbalanced ratio at the end: median | relaxation steps: median |")
    print("|---|---|---|---|---|---|---|")
    for v in argv[1:]:
        runs = sorted(p for p in work.glob(f"{v}_*") if p.is_dir() and p.name[len(v) + 1:].isdigit()
                      and (p / "results.h5").is_file())
        kept, ratio, relax = [], [], []
        for run in runs:
            k, r, s = hold_stress_ratios(run / "results.h5")
            kept += k
            ratio += r
            relax += s
        kept = np.array(kept)
        print(f"| {v} | {len(runs)} | {len(kept)} | {np.median(kept):.3f} | {np.percentile(kept, 10):.3f} | "
              f"{np.median(ratio):.4f} | {np.median(relax):.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
