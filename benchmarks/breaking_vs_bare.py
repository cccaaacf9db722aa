"""Breaking throughput against a bare continuation of the state it reached, in one process.

    .venv/bin/python benchmarks/breaking_vs_bare.py RUN_DIR [--seconds 150] [--bare-seconds 60]

RUN_DIR is a run folder with a checkpoint in the loading stage (a paper-scale run stopped
part-way, e.g. by ``benchmarks/paper_scale.py --minutes``, or a study's run). A copy of it
continues for ``--seconds`` of wall time as configured (checks, breakage, holds); then, in
the same process and from the state reached, the same LAMMPS instance runs the loading on
without the breakage layer (plain ``run`` calls of ``[compression].chunk_steps``, plates
moving, no check, no hold) for ``--bare-seconds``. Both throughputs are atom-steps per
second of wall time; their ratio is what the breakage layer (Python, contact extraction,
LAMMPS re-setups after each change, holds' bookkeeping) leaves of LAMMPS' own speed at that
particle count. The throughput of the breaking part counts held steps like moving ones (a
hold is LAMMPS stepping the whole specimen). Not a test; run on demand on an idle machine.
"""
from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path


def measure(run_dir: Path, seconds: float, bare_seconds: float) -> dict:
    from pycrush.config import load_config
    from pycrush.protocols import make_protocol
    from pycrush.run.driver import Driver
    from pycrush.run.hooks import Hook

    class Budget(Hook):
        name = "wall_budget"

        def __init__(self, chunk: int):
            self.chunk = chunk
            self.t0 = self.first = self.last = self.bare = None

        def _row(self, ctx):
            e = ctx.engine
            return dict(wall=time.perf_counter(), atom_steps=e.atom_steps, step=e.step,
                        natoms=e.natoms, run_seconds=e.run_seconds, events=ctx.counters["events"])

        def after_chunk(self, ctx, steps):
            # the clock starts after the first chunk: reading the checkpoint is not part of it
            if self.t0 is None:
                self.t0 = time.perf_counter()
                self.first = self._row(ctx)

        def finished(self, ctx):
            if self.t0 is None or time.perf_counter() - self.t0 < seconds:
                return False
            self.last = self._row(ctx)
            e = ctx.engine
            start = self._row(ctx)
            while time.perf_counter() - start["wall"] < bare_seconds:
                e.run(self.chunk)
            self.bare = self._row(ctx)
            self.bare_start = start
            return True

    cfg = load_config(run_dir / "config.toml")
    budget = Budget(cfg.compression.chunk_steps)
    driver = Driver(cfg, run_dir, make_protocol(cfg), progress=False, hooks=[budget])
    driver.run(start_from=run_dir)
    f, l, s, b = budget.first, budget.last, budget.bare_start, budget.bare
    breaking = (l["atom_steps"] - f["atom_steps"]) / (l["wall"] - f["wall"])
    bare = (b["atom_steps"] - s["atom_steps"]) / (b["wall"] - s["wall"])
    return dict(run=str(run_dir), breaking_wall_s=l["wall"] - f["wall"], bare_wall_s=b["wall"] - s["wall"],
                particles_start=f["natoms"], particles_end=l["natoms"],
                events=l["events"] - f["events"], breaking_steps=l["step"] - f["step"],
                bare_steps=b["step"] - s["step"],
                breaking_outside_lammps=1 - (l["run_seconds"] - f["run_seconds"]) / (l["wall"] - f["wall"]),
                breaking_atom_steps_per_s=breaking, bare_atom_steps_per_s=bare,
                ratio=breaking / bare)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--seconds", type=float, default=150.0)
    p.add_argument("--bare-seconds", type=float, default=60.0)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    out = args.out or Path(f"/tmp/pycrush-bare-{int(time.time())}")
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(args.run_dir, out / "run")
    for old in (out / "run" / "snapshots").glob("*"):
        old.unlink()
    res = measure(out / "run", args.seconds, args.bare_seconds)
    print(json.dumps(res, indent=1, default=float))
    (out / "breaking_vs_bare.json").write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
