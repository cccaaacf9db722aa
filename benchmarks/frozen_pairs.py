"""What a step costs when only part of a packing moves: the skip/frozen/pairs plugin against
the same freeze with every pair computed, side by side in one process.

    .venv/bin/python benchmarks/frozen_pairs.py [--side 20] [--steps 500] [--shares 0.05 0.125 0.25 1]
                                                [--repeat 3] [--doc NAME]

The scene: side^3 spheres of 1 mm radius on a cubic lattice, 1 % overlap with their
neighbours and with plane walls (Hertz-Mindlin, Tsuji damping, as pycrush's contact law),
kicked by seeded random velocities and run 200 steps so that the contacts carry history.
Then, for each share, the lowest layers holding that share of the particles move and the
rest is frozen (``Engine.freeze_except``), and ``--steps`` steps are timed three ways:
nothing frozen (every particle moves), the reference freeze (velocity 0, fix freeze, every
pair computed) and the plugin (pairs of two frozen particles skipped). The trajectories of
reference and plugin agree bit for bit (tests/engine/test_freeze.py); this measures only
what the plugin saves per step, not a hold: a hold also sets up each run, reads contacts
and runs Python, which the plugin does not change. ``--doc NAME`` writes the table into
docs/ as frozen-pairs-NAME.md, with the date and the machine. Not a test: timings depend
on the machine.
"""
from __future__ import annotations

import argparse
import datetime
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from pycrush.engine.lammps import LammpsEngine
from pycrush.machine import describe

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from scenes import LATTICE_LAW as LAW, loaded_lattice  # noqa: E402 - the tests' scene

R, SPACING = 1e-3, 1.98e-3


def scene(engine, side: int) -> tuple[np.ndarray, np.ndarray]:
    half = (side - 1) / 2 * SPACING + R - 0.01 * R
    box = half + 2 * R
    for cmd in ("units si", "atom_style sphere 1", "atom_modify map array", "boundary f f f",
                "comm_modify vel yes", f"region box block {-box!r} {box!r} {-box!r} {box!r} "
                f"{-box!r} {box!r} units box", "create_box 1 box",
                "fix pc_state all property/atom i_generation i_parent d_strength i_growing ghost yes",
                "pair_style granular", f"pair_coeff * * {LAW}", "fix nve all nve/sphere",
                "neighbor 2e-5 bin", "neigh_modify delay 0 every 1 check yes",
                "timestep 1e-7", "thermo_modify lost error"):
        engine.command(cmd)
    ids, pos = loaded_lattice(engine, side, R, SPACING)
    engine.run(200)
    return ids, pos


def timed(side: int, steps: int, share: float, how: str) -> tuple[float, float]:
    """Seconds for ``steps`` steps, and the share of neighbour-list rows computed."""
    with LammpsEngine(None) as e:
        ids, pos = scene(e, side)
        order = np.lexsort((pos[:, 1], pos[:, 0], pos[:, 2]))       # lowest layers first
        moving = ids[order[:max(1, int(round(share * len(ids))))]]
        if how == "plugin":
            e.freeze_except(moving)
        elif how == "reference" and len(moving) < len(ids):
            frozen = np.setdiff1d(ids, moving)
            for k in range(0, len(frozen), 500):
                e.command("group ref id " + " ".join(map(str, frozen[k:k + 500])))
            for cmd in ("velocity ref set 0.0 0.0 0.0", "set group ref omega 0.0 0.0 0.0",
                        "fix ref_freeze ref freeze"):
                e.command(cmd)
            e.mark_dirty()
        e.run(1)                     # setup outside the timing
        t = time.perf_counter()
        e.run(steps)
        seconds = time.perf_counter() - t
        return seconds, e.frozen_pairs_kept()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", type=int, default=20)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--shares", type=float, nargs="+", default=[0.05, 0.125, 0.25, 1.0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--doc", default="")
    a = ap.parse_args(argv)
    n = a.side ** 3
    rows = []
    base = statistics.median(timed(a.side, a.steps, 1.0, "none")[0] for _ in range(a.repeat))
    for share in a.shares:
        ref = statistics.median(timed(a.side, a.steps, share, "reference")[0] for _ in range(a.repeat))
        runs = [timed(a.side, a.steps, share, "plugin") for _ in range(a.repeat)]
        plug = statistics.median(r[0] for r in runs)
        rows.append((share, runs[0][1], 1e3 * base / a.steps, 1e3 * ref / a.steps,
                     1e3 * plug / a.steps, ref / plug))
        print(f"moving {share:.3f}: rows kept {runs[0][1]:.3f}, ms/step none {rows[-1][2]:.2f} "
              f"reference {rows[-1][3]:.2f} plugin {rows[-1][4]:.2f} (x{rows[-1][5]:.2f})", flush=True)
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
    lines = [f"# A step with part of the packing frozen: the skip/frozen/pairs plugin ({when})", "",
             f"`benchmarks/frozen_pairs.py --side {a.side} --steps {a.steps} --repeat {a.repeat}`: "
             f"{n:,} spheres on a loaded cubic lattice, measured {when} on {describe()}; "
             f"median of {a.repeat} runs of {a.steps} steps for each cell, one process.", "",
             "| moving share | neighbour-list rows computed | ms a step, nothing frozen | "
             "ms a step, frozen, every pair computed | ms a step, frozen, plugin | "
             "plugin speed-up over the same freeze |", "|---|---|---|---|---|---|"]
    lines += [f"| {s:.3f} | {k:.3f} | {b:.2f} | {r:.2f} | {p:.2f} | {x:.2f}x |"
              for s, k, b, r, p, x in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.doc:
        out = Path(__file__).resolve().parent.parent / "docs" / f"frozen-pairs-{a.doc}.md"
        out.write_text(text)
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
