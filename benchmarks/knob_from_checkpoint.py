"""A speed knob where a paper-scale run spends its time: continue one checkpoint twice, side by
side, once as it is and once with a setting changed, and compare their throughput.

    .venv/bin/python benchmarks/knob_from_checkpoint.py RUN_DIR --set SECTION.KEY=VALUE ...
                                                        [--seconds 150] [--out DIR]

RUN_DIR is a run folder with a checkpoint in the loading stage (e.g. one of
``benchmarks/paper_scale.py``'s runs, stopped with ``--minutes``). Each side gets its own copy
and continues it, breakage and holds as configured, for ``--seconds`` of wall time; the two
run at the same time, one per core, so that they share the machine alike (on a 2-core machine
nothing else should run). Trajectories differ between the two (chaos, and a knob such as
``numerics.neighbor_style`` changes sums in their last bits), so events and strain gained are
not expected to agree; the throughput (atom-steps per second of wall time) is what compares,
and the share of the wall time outside LAMMPS' ``run``. A knob that changes the physics (the
time step, the ramp) is not measured here: that is benchmarks/convergence.py's job.
``--against REV`` compares code instead: the "as_is" side runs revision REV (a git worktree
under the output folder, first on its path), the "changed" side this working tree, each with
the folder's settings (and ``--set`` on the changed side, if given); whether such a change
leaves the physics alone is benchmarks/code_equivalence.py's question.
Not a test; run on demand on an idle machine and record the ratio with date and machine.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

from paper_scale import parse_settings

HERE = Path(__file__).resolve().parent


def with_settings(config_toml: Path, settings: dict) -> None:
    """Rewrite a run folder's config.toml with ``settings`` ({section: {key: value}})."""
    from pycrush.config import config_from_dict
    from pycrush.schema import to_toml
    data = tomllib.loads(config_toml.read_text())
    for section, values in settings.items():
        data.setdefault(section, {}).update(values)
    config_toml.write_text(to_toml(config_from_dict(data, source=str(config_toml))))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--set", dest="settings", action="append", default=[], metavar="SECTION.KEY=VALUE")
    p.add_argument("--against", metavar="REV", help="run REV's code on the as_is side")
    p.add_argument("--seconds", type=float, default=150.0)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if not args.settings and not args.against:
        p.error("give --set SECTION.KEY=VALUE, --against REV, or both")
    settings = parse_settings(args.settings)
    out = args.out or Path(f"/tmp/pycrush-knob-{int(time.time())}")
    out.mkdir(parents=True, exist_ok=True)
    env_as_is, label = None, ", ".join(args.settings)
    if args.against:
        from code_equivalence import checkout
        tree = out / "tree-as-is"
        commit = checkout(args.against, tree)
        env_as_is = dict(os.environ, PYTHONPATH=str(tree))
        label = f"{commit[:7]} (as_is) against this tree" + (f", {label}" if label else "")
    procs = {}
    for side in ("as_is", "changed"):
        work = out / side
        if work.exists():
            shutil.rmtree(work)
        shutil.copytree(args.run_dir, work)
        if side == "changed":
            with_settings(work / "config.toml", settings)
        report = out / f"{side}.json"
        cmd = [sys.executable, str(HERE / "ranks_from_checkpoint.py"), str(work),
               "--seconds", str(args.seconds), "--child", str(report)]
        procs[side] = (subprocess.Popen(cmd, env=env_as_is if side == "as_is" else None), report)
    rows = {}
    for side, (proc, report) in procs.items():
        if proc.wait() != 0:
            raise SystemExit(f"knob_from_checkpoint.py: the {side} continuation failed "
                             f"(its run folder: {out / side})")
        rows[side] = json.loads(report.read_text())
    a, b = rows["as_is"], rows["changed"]
    print(f"{args.run_dir}: {label}, {args.seconds:g} s side by side")
    print("| side | particles | steps | atom-steps/s | ratio | events | outside LAMMPS |")
    print("|---|---|---|---|---|---|---|")
    for side, r in rows.items():
        print(f"| {side} | {r['particles_start']:,} -> {r['particles_end']:,} | {r['steps']:,} | "
              f"{r['atom_steps_per_s']:.3g} | {r['atom_steps_per_s'] / a['atom_steps_per_s']:.3f} | "
              f"{r['events']} | {100 * r['outside_lammps']:.0f} % |")
    (out / "knob.json").write_text(json.dumps(dict(settings=settings, against=args.against,
                                                   seconds=args.seconds,
                                                   as_is=a, changed=b), indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
