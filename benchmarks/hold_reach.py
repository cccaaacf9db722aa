"""How far a hold reaches: the particles that move while the plates are held.

    .venv/bin/python benchmarks/hold_reach.py RUN_DIR [--holds 5] [--idle-steps N] [--out FILE.json]

RUN_DIR is a run folder with a checkpoint in the loading stage (a paper-scale run stopped
part-way, or a study's run). A copy of it continues as configured until ``--holds`` holds of
the static-solve expansion have ended; for each, the positions of every particle at the
hold's start and end (ids present at both) give how many moved by more than 0.1, 1 and 10 um
(the specimen's grains are millimetres), against the particles in the specimen, the
fragments the hold grew and the steps it took. Every step of a hold today integrates and
computes the forces of the whole specimen; the share that moves bounds what a hold of only
the particles the breakage touches could save. ``--idle-steps N`` instead holds the plates
for N steps at the first chunk with nothing growing (breakage off for them), the same
measure: what moves because the plates stopped, not because fragments grew. Not a test; run
on demand.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np


class Enough(Exception):
    pass


def _moved(p0, p1) -> dict:
    common, i0, i1 = np.intersect1d(p0.id, p1.id, return_indices=True)
    moved = np.linalg.norm(p1.position[i1] - p0.position[i0], axis=1)
    return {f"moved_over_{t}um": int(np.count_nonzero(moved > t * 1e-6)) for t in (0.1, 1, 10)}


def idle_hold(run_dir: Path, steps: int) -> dict:
    """Plates held for ``steps`` steps at the hold's step, nothing growing, from RUN_DIR's
    checkpoint (the first chunk of loading runs first)."""
    from pycrush.config import load_config
    from pycrush.protocols import make_protocol
    from pycrush.run.driver import Driver
    from pycrush.run.hooks import Hook
    got = {}

    class Idle(Hook):
        name = "idle_hold"

        def after_chunk(self, ctx, n):
            e = ctx.engine
            for w in ctx.container.walls:
                e.set_wall_velocity(w, 0.0)
            p0 = e.particles()
            e.run(steps)
            got.update(particles=int(e.natoms), steps=steps, **_moved(p0, e.particles()))
            raise Enough

    work = Path(tempfile.mkdtemp(prefix="pycrush-reach-")) / "run"
    shutil.copytree(run_dir, work)
    cfg = load_config(work / "config.toml")
    try:
        Driver(cfg, work, make_protocol(cfg), progress=False, hooks=[Idle()]).run(start_from=work)
    except Enough:
        pass
    finally:
        shutil.rmtree(work.parent, ignore_errors=True)
    return dict(run=str(run_dir), idle_hold=got)


def measure(run_dir: Path, holds: int) -> dict:
    from pycrush.breakage.hold import StaticHold
    from pycrush.config import load_config
    from pycrush.protocols import make_protocol
    from pycrush.run.driver import Driver

    rows = []
    solve = StaticHold.solve

    def watched(self, ctx, batches):
        e = ctx.engine
        p0, s0 = e.particles(), e.step
        out = solve(self, ctx, batches)
        p1 = e.particles()
        grown = sum(len(b["ids"]) for b in out)
        rows.append(dict(particles=int(len(p1)), fragments_grown=int(grown), steps=int(e.step - s0),
                         **_moved(p0, p1)))
        if len(rows) >= holds:
            raise Enough
        return out

    work = Path(tempfile.mkdtemp(prefix="pycrush-reach-")) / "run"
    shutil.copytree(run_dir, work)
    cfg = load_config(work / "config.toml")
    StaticHold.solve = watched
    try:
        Driver(cfg, work, make_protocol(cfg), progress=False).run(start_from=work)
    except Enough:
        pass
    finally:
        StaticHold.solve = solve
        shutil.rmtree(work.parent, ignore_errors=True)
    share = {k: float(np.median([r[k] / r["particles"] for r in rows]))
             for k in rows[0] if k.startswith("moved")} if rows else {}
    return dict(run=str(run_dir), holds=rows, median_share_moved=share)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--holds", type=int, default=5)
    p.add_argument("--idle-steps", type=int, default=0)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    res = idle_hold(args.run_dir, args.idle_steps) if args.idle_steps else measure(args.run_dir, args.holds)
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
