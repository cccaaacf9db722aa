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
``--to-mm D`` continues both sides to the same plate travel D [mm] instead of for a wall time:
for a change meant to be exact (the same commands' effect, less overhead) the two must then be
the same run to the bit, which is checked (every column of the events, checks and
compression tables but the wall times, every snapshot file), and the wall times compare the same work.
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
    p.add_argument("--to-mm", type=float, default=None, metavar="D",
                   help="continue both sides to plate travel D [mm] (and check that they are "
                        "the same run to the bit) instead of for --seconds")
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
    if args.to_mm is not None:
        return to_travel(args, settings, out, env_as_is, label)
    procs = start_sides(args.run_dir, out, {"as_is": {}, "changed": settings}, env_as_is,
                        lambda side, work: [sys.executable, str(HERE / "ranks_from_checkpoint.py"),
                                            str(work), "--seconds", str(args.seconds),
                                            "--child", str(out / f"{side}.json")])
    rows = {}
    for side in wait_sides(procs, out):
        rows[side] = json.loads((out / f"{side}.json").read_text())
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


def start_sides(run_dir: Path, out: Path, settings: dict, env_as_is, command) -> dict:
    """A copy of ``run_dir`` per side under ``out`` with that side's ``settings``, each
    continued at once by ``command(side, folder)`` (the as_is side with ``env_as_is``)."""
    procs = {}
    for side in ("as_is", "changed"):
        work = out / side
        if work.exists():
            shutil.rmtree(work)
        shutil.copytree(run_dir, work)
        if settings[side]:
            with_settings(work / "config.toml", settings[side])
        procs[side] = subprocess.Popen(command(side, work),
                                       env=env_as_is if side == "as_is" else None)
    return procs


def wait_sides(procs: dict, out: Path) -> list[str]:
    for side, proc in procs.items():
        if proc.wait() != 0:
            raise SystemExit(f"knob_from_checkpoint.py: the {side} continuation failed "
                             f"(its run folder: {out / side})")
    return list(procs)


TABLES = ("events", "checks", "compression")
TIMING = {"wall_time"}          # columns that are the machine's, not the run's


def differences(a: Path, b: Path) -> list[str]:
    """Where two run folders are not the same run to the bit: "table.column" of their
    results.h5 (wall times left out) and snapshot files that differ; [] when none does."""
    import h5py
    import numpy as np
    out = []
    with h5py.File(a / "results.h5", "r") as ha, h5py.File(b / "results.h5", "r") as hb:
        for t in TABLES:
            if (t in ha) != (t in hb):
                out.append(t)
                continue
            if t not in ha:
                continue
            for col in sorted(set(ha[t]) | set(hb[t])):
                if col in TIMING:
                    continue
                if col not in ha[t] or col not in hb[t] or not np.array_equal(
                        ha[t][col][()], hb[t][col][()], equal_nan=True):
                    out.append(f"{t}.{col}")
    names = sorted({f.name for f in (a / "snapshots").glob("*")} |
                   {f.name for f in (b / "snapshots").glob("*")})
    for name in names:
        fa, fb = a / "snapshots" / name, b / "snapshots" / name
        if not (fa.is_file() and fb.is_file()) or fa.read_bytes() != fb.read_bytes():
            out.append(f"snapshots/{name}")
    return out


def checkpoint_travel_mm(run_dir: Path) -> float:
    """The plates' travel at the folder's checkpoint [mm]: each plate's start (the oedometer's
    z_bottom0, z_top0) to where its saved motion puts it at the checkpoint's time."""
    ck = json.loads((run_dir / "checkpoint.json").read_text())
    if ck.get("stage") != "compress":
        return 0.0
    walls, proto, now = ck["walls"], ck["protocol"], float(ck["time"])

    def at(w):
        return float(w["x0"]) + float(w["v"]) * (now - float(w["t0"]))
    return 1e3 * ((float(proto["z_top0"]) - at(walls["top"])) +
                  (at(walls["bottom"]) - float(proto["z_bottom0"])))


def to_travel(args, settings: dict, out: Path, env_as_is, label: str) -> int:
    """Both sides continued to plate travel ``args.to_mm`` [mm], side by side; their wall
    times and whether they are the same run."""
    cfg = tomllib.loads((args.run_dir / "config.toml").read_text())
    end_mm = float(cfg["compression"]["displacement_mm"])
    done_mm = checkpoint_travel_mm(args.run_dir)
    if not done_mm < args.to_mm <= end_mm:
        raise SystemExit(f"knob_from_checkpoint.py: --to-mm {args.to_mm:g} is outside "
                         f"({done_mm:.4g}, {end_mm:g}] mm (the plate travel at the folder's "
                         f"checkpoint and its [compression].displacement_mm)")
    sides = {}
    for side in ("as_is", "changed"):
        mine = {k: dict(v) for k, v in (settings if side == "changed" else {}).items()}
        mine.setdefault("compression", {})["displacement_mm"] = args.to_mm
        sides[side] = mine
    procs = start_sides(args.run_dir, out, sides, env_as_is,
                        lambda side, work: [sys.executable, "-m", "pycrush.cli", "run",
                                            str(work / "config.toml"), "-o", str(work),
                                            "--resume", "-q"])
    wall = {side: json.loads((out / side / "summary.json").read_text())["wall_time"]
            for side in wait_sides(procs, out)}
    diff = differences(out / "as_is", out / "changed")
    print(f"{args.run_dir}: {label}, both to {args.to_mm:g} mm of plate travel, side by side")
    print("| side | wall time [s] | ratio |")
    print("|---|---|---|")
    for side, w in wall.items():
        print(f"| {side} | {w:.1f} | {w / wall['as_is']:.3f} |")
    print("the same run to the bit" if not diff else
          f"NOT the same run: {', '.join(diff[:8])}{' ...' if len(diff) > 8 else ''}")
    (out / "knob.json").write_text(json.dumps(dict(settings=settings, against=args.against,
                                                   to_mm=args.to_mm, wall=wall,
                                                   differences=diff), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
