"""The held expansion: the static solve (default) against the former hold, as ensembles.

    .venv/bin/python benchmarks/hold.py [CONFIG] [--seeds 4] [--jobs 2] [--out DIR]
                                        [--variants static_solve quasi_static ...] [--doc]

On one prepared specimen (default: the small study specimen, 4 fragments), each variant is
run for breakage seeds 1..N: ``static_solve`` (the default hold), ``quasi_static`` (the
former hold: increments relaxed from Python, mostly ended by ``relax_max_s``) and
``quasi_static_relax_x4`` (the same with relax_max_s x 4). Besides the outcome (events, B_r,
alpha, p_y, the e-log sigma curve) it measures what the holds do:

- held steps against loading steps, and the share of holds ended on the tolerance;
- the unbalanced ratio at the end of the holds (median, p90 over holds);
- F / F_lim at detection (median, p90), of the original grains and of all events;
- the share of re-breaks found within one check interval after the hold that made them;
- overlaps at the end of the run (p50, p99 of overlap / smaller radius, particle pairs).

Writes hold.json in the work folder and, with --doc, docs/hold-comparison.md (date, machine).
"""
from __future__ import annotations

import argparse
import datetime
import json
import platform
import tempfile
from pathlib import Path

import numpy as np

from ensemble import fmt, load_base, run_variants, summarize, welch_difference

VARIANTS = {
    "static_solve": {"breakage": {"expansion": "static_solve"}},
    "quasi_static": {"breakage": {"expansion": "quasi_static"}},
    "quasi_static_relax_x4": {"breakage": {"expansion": "quasi_static", "relax_max_s": "x4"}},
}
HOLD_KEYS = ("held_steps", "loading_steps", "held_share", "on_tolerance", "ubr_median", "ubr_p90",
             "ratio_median", "ratio_p90", "ratio_originals_median", "ratio_originals_p90",
             "rebreak_after_hold", "overlap_p50", "overlap_p99", "in_hold_events")
OUTCOME = ("events", "B_r", "alpha", "p_y_MPa", "particles", "wall_time")


def hold_metrics(run_dir: Path) -> dict:
    """What the holds of one run did (see the module docstring)."""
    import tomllib
    from pycrush.io.dumps import read_atom_dump
    from pycrush.io.store import read_table
    h5 = run_dir / "results.h5"
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    b = cfg["breakage"]
    ch, ev, comp = read_table(h5, "checks"), read_table(h5, "events"), read_table(h5, "compression")
    steps_total = float(comp["step"][-1] - comp["step"][0])
    # loading steps: each snapshot interval's displacement at the plates' closing speed, at
    # the time step of its end (the driver lands every interval on its snapshot)
    rate = 2.0 * cfg["compression"]["plate_speed_m_s"]
    loading = float(np.sum(np.diff(comp["displacement"]) / (rate * comp["timestep"][1:])))
    if b["expansion"] == "static_solve":
        start = ch["hold_steps"] > 0
        on_tol = float(np.mean(ch["hold_end"][start] == 1)) if start.any() else np.nan
        loading = steps_total - float(ch["hold_steps"].sum())        # counted exactly
    else:
        start = ch["hold_time"] > 0
        # a hold "ends on the tolerance" when no increment of it reached relax_max_s
        on_tol = float(np.mean(ch["relax_time"][start] < b["relax_max_s"] * (1 - 1e-9))) \
            if start.any() else np.nan
    held = steps_total - loading
    ubr = ch["unbalanced_ratio"][start]
    hold_end = dict(zip(ch["check_time"][start], ch["check_time"][start] + ch["hold_time"][start]))
    # fragments: the hold that made them ended when; re-breaks within a check interval after
    ended_at = {}
    for t, f0, m in zip(ev["time"], ev["first_fragment_id"], ev["fragments"]):
        span = [e for s, e in hold_end.items() if s - 1e-12 <= t <= e + 1e-12]
        for f in range(int(f0), int(f0 + m)):
            ended_at[f] = span[0] if span else float(t)
    re = [(float(t), ended_at[int(p)]) for t, p in zip(ev["time"], ev["parent_id"]) if int(p) in ended_at]
    after = [t - e <= b["check_interval_s"] * (1 + 1e-6) for t, e in re]
    originals = ev["generation"] == 0
    dumps = sorted((run_dir / "snapshots").glob("atoms.*.lammpstrj"))
    overlap = _overlaps(read_atom_dump(dumps[-1])) if dumps else np.zeros(0)
    pct = (lambda a, q: float(np.percentile(a, q)) if len(a) else np.nan)
    return dict(held_steps=held, loading_steps=loading,
                held_share=held / steps_total if steps_total else np.nan, on_tolerance=on_tol,
                ubr_median=pct(ubr, 50), ubr_p90=pct(ubr, 90),
                ratio_median=pct(ev["ratio"], 50), ratio_p90=pct(ev["ratio"], 90),
                ratio_originals_median=pct(ev["ratio"][originals], 50),
                ratio_originals_p90=pct(ev["ratio"][originals], 90),
                rebreak_after_hold=float(np.mean(after)) if after else np.nan,
                overlap_p50=pct(overlap, 50), overlap_p99=pct(overlap, 99),
                in_hold_events=float(np.sum(ev.get("in_hold", np.zeros(0)))))


def _overlaps(p) -> np.ndarray:
    """Overlap / smaller radius of every touching particle pair (brute force by rows)."""
    x, r = p.position, p.radius
    out = []
    for i in range(len(r) - 1):
        d = np.linalg.norm(x[i + 1:] - x[i], axis=1)
        ov = r[i] + r[i + 1:] - d
        touch = ov > 0
        out.append(ov[touch] / np.minimum(r[i], r[i + 1:][touch]))
    return np.concatenate(out) if out else np.zeros(0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default="inputs/self_organization_small.toml")
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--configuration", type=int, default=4)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default=None)
    p.add_argument("--variants", nargs="*", default=list(VARIANTS))
    p.add_argument("--doc", action="store_true", help="write docs/hold-comparison.md")
    args = p.parse_args(argv)
    base = load_base(args.config, args.configuration)
    work = Path(args.out or tempfile.mkdtemp(prefix="pycrush-hold-"))
    variants = {k: VARIANTS[k] for k in args.variants}
    results = run_variants(base, variants, args.seeds, work, args.jobs)
    rows = {}
    for (name, seed), row in results.items():
        if "failed" not in row:
            row.update(hold_metrics(work / f"{name}_{seed}"))
        rows.setdefault(name, []).append(row)
    summary = {name: summarize(results, name, OUTCOME + HOLD_KEYS) for name in variants}
    (work / "hold.json").write_text(json.dumps({n: {k: v for k, v in s.items()
                                                     if k != "log_stress_curve"}
                                                 for n, s in summary.items()}, default=float, indent=1))
    table = render(summary, args, base)
    print(table)
    if args.doc:
        Path("docs/hold-comparison.md").write_text(table)
    return 0


def render(summary: dict, args, base: dict) -> str:
    names = list(summary)
    ref = names[0]
    machine = f"{platform.machine()}, {platform.processor() or platform.system()}"
    lines = ["# The held expansion: static solve against the former hold",
             "",
             f"`benchmarks/hold.py` on {datetime.date.today()}, {machine}; "
             f"`{args.config}`, {args.configuration} fragments, breakage seeds 1-{args.seeds} on "
             f"one prepared specimen; mean ± standard error over seeds (runs: "
             + ", ".join(f"{n} {summary[n]['runs']}" for n in names) + ").",
             "",
             "| quantity | " + " | ".join(names) + " |",
             "|---|" + "---|" * len(names)]
    for k in OUTCOME + ("log_stress_mean",) + HOLD_KEYS:
        if k not in summary[ref]:
            continue
        lines.append(f"| {k} | " + " | ".join(fmt(*summary[n][k]) for n in names) + " |")
    lines += ["", f"Differences against {ref} (± standard error, Welch's p; resolved: p < 0.05):",
              ""]
    for n in names[1:]:
        parts = []
        for k in ("events", "B_r", "alpha", "p_y_MPa", "log_stress_mean"):
            if k in summary[n] and k in summary[ref]:
                d, se, pv = welch_difference(summary[ref], summary[n], k)
                parts.append(f"{k} {d:+.3g} ± {se:.2g}, p {pv:.2g}"
                             f"{' (resolved)' if pv < 0.05 else ''}")
        lines.append(f"- {n}: " + "; ".join(parts))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
