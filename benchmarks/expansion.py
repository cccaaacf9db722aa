"""How the fragments' expansion is treated, measured: [breakage].expansion x sibling_contacts.

    .venv/bin/python benchmarks/expansion.py [CONFIG] [--seeds 3] [--jobs 2] [--out DIR]
        [--variants NAME ...]

Every variant compresses the same prepared specimen once per breakage seed. Per variant
(mean ± standard error over the seeds): events; re-breaks of fragments, their median age
(time since birth) in ramp durations, the share whose limiting contact was a sibling (a
fragment of the same parent); B_r, alpha, p_y, e at the start and the end; wall time.
Not a test: run on demand; record results in docs/ with date and machine.
"""
from __future__ import annotations

import argparse
import datetime
import json
import platform
import tempfile
from pathlib import Path

from ensemble import load_base, METRICS, fmt, run_variants, summarize

VARIANTS = {
    "concurrent": {},
    "concurrent+ignore": {"breakage": {"sibling_contacts": "ignore"}},
    "quasi_static": {"breakage": {"expansion": "quasi_static"}},
    "quasi_static+ignore": {"breakage": {"expansion": "quasi_static", "sibling_contacts": "ignore"}},
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default="inputs/small.toml")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--configuration", type=int, default=None,
                   help="fragments per breakage (a study file: its first value otherwise)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default=None)
    p.add_argument("--variants", nargs="*", default=list(VARIANTS))
    args = p.parse_args(argv)
    base = load_base(args.config, args.configuration, getattr(args, "expansion", None))
    base.setdefault("breakage", {})["enabled"] = True
    work = Path(args.out or tempfile.mkdtemp(prefix="pycrush-expansion-"))
    results = run_variants(base, {n: VARIANTS[n] for n in args.variants}, args.seeds, work, args.jobs)
    print(f"\n# expansion variants on {args.config}, {args.seeds} breakage seeds each "
          f"({datetime.date.today()}, {platform.node()})")
    print("| variant | runs | " + " | ".join(METRICS) + " |")
    print("|---|---|" + "---|" * len(METRICS))
    table = {}
    for name in args.variants:
        s = summarize(results, name)
        table[name] = {k: s[k] for k in METRICS}
        print(f"| {name} | {s['runs']} | " + " | ".join(fmt(*s[k]) for k in METRICS) + " |"
              + (f" failed: {s['failed']}" if s["failed"] else ""))
    (work / "expansion.json").write_text(json.dumps(dict(config=args.config, seeds=args.seeds,
                                                         summary=table), indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
