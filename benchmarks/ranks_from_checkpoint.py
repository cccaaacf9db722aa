"""MPI at the particle counts a paper-scale run reaches late: continue one run's checkpoint
for a fixed wall time on 1 rank, then on 2, and compare what each got done.

    .venv/bin/python benchmarks/ranks_from_checkpoint.py RUN_DIR [--seconds 300] [--ranks 1 2]
                                                          [--balance 1.05 0] [--out DIR]

RUN_DIR is a run folder with a checkpoint in the loading stage (e.g. one of
``benchmarks/paper_scale.py``'s runs, stopped with ``--minutes``). Each rank count gets its own
copy of it and continues it, breakage and holds as configured, for ``--seconds`` of wall
time (a hook ends the stage then, so the tables are written), and reports: steps (held and
moving), atom-steps per second, events, plate displacement gained, particles, and the
share of the wall time outside LAMMPS' ``run``. Trajectories differ between rank counts
(chaos), so the events and strain gained are not expected to agree run by run; the
throughput (atom-steps/s) is what compares. ``--balance T ...`` runs every rank count above
1 once per value of ``[numerics].mpi_balance_threshold`` (0: LAMMPS' even cuts throughout),
so the load balancing is measured side by side. Not a test; run on demand on an idle machine.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path


def child(run_dir: Path, seconds: float, report: Path, balance: float | None = None) -> int:
    """One continuation (under mpiexec when ranks > 1)."""
    from pycrush.config import load_config
    from pycrush.engine import mpi_world
    from pycrush.protocols import make_protocol
    from pycrush.run.driver import Driver
    from pycrush.run.hooks import Hook

    class Budget(Hook):
        name = "wall_budget"

        # the clock starts after the first chunk: reading the checkpoint (and the hold its
        # first check may start) are not part of the throughput
        def __init__(self):
            self.t0 = None
            self.first = None
            self.rows = []

        def after_chunk(self, ctx, steps):
            if self.t0 is None:
                self.t0 = time.perf_counter()
            state = ctx.loading_state()
            row = dict(wall=time.perf_counter() - self.t0, step=ctx.engine.step,
                       natoms=ctx.engine.natoms, atom_steps=ctx.engine.atom_steps,
                       run_seconds=getattr(ctx.engine, "run_seconds", float("nan")),
                       displacement=state["displacement"], events=ctx.counters["events"])
            if self.first is None:
                self.first = row
            self.rows.append(row)

        def finished(self, ctx):
            return self.t0 is not None and time.perf_counter() - self.t0 > seconds

    comm = mpi_world()
    cfg = load_config(run_dir / "config.toml")
    if balance is not None:
        import dataclasses
        cfg = dataclasses.replace(cfg, numerics=dataclasses.replace(
            cfg.numerics, mpi_balance_threshold=balance))
    budget = Budget()
    driver = Driver(cfg, run_dir, make_protocol(cfg), comm=comm, progress=False, hooks=[budget])
    t0 = time.perf_counter()
    driver.run(start_from=run_dir)
    wall = time.perf_counter() - t0
    if comm is None or comm.Get_rank() == 0:
        first, last = budget.first, budget.rows[-1]
        out = dict(ranks=1 if comm is None else comm.Get_size(), wall_s=wall,
                   balance=cfg.numerics.mpi_balance_threshold,
                   rebalances=driver.protocol.stage_reports.get("compress", {}).get("rebalances"),
                   loop_wall_s=last["wall"] - first["wall"],
                   steps=last["step"] - first["step"],
                   atom_steps=last["atom_steps"] - first["atom_steps"],
                   displacement_mm=1e3 * (last["displacement"] - first["displacement"]),
                   events=last["events"] - first["events"],
                   particles_start=first["natoms"], particles_end=last["natoms"],
                   lammps_run_s=last["run_seconds"] - first["run_seconds"])
        # (everything between the first and the last chunk that was not inside LAMMPS' run:
        # checks, replacements, hold bookkeeping, contact gathers; on rank 0)
        out["outside_lammps"] = 1.0 - out["lammps_run_s"] / max(out["loop_wall_s"], 1e-9)
        out["atom_steps_per_s"] = out["atom_steps"] / max(out["loop_wall_s"], 1e-9)
        report.write_text(json.dumps(out, indent=1, default=float))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--seconds", type=float, default=300.0)
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    p.add_argument("--balance", type=float, nargs="+", default=None,
                   help="[numerics].mpi_balance_threshold values for the runs on > 1 rank")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    p.add_argument("--balance-threshold", type=float, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child is not None:
        return child(args.run_dir, args.seconds, args.child, args.balance_threshold)
    out = args.out or Path(f"/tmp/pycrush-ranks-{int(time.time())}")
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    plan = [(n, b) for n in args.ranks for b in (args.balance if n > 1 and args.balance else [None])]
    for n, b in plan:
        tag = f"ranks_{n}" + ("" if b is None else f"_balance_{b:g}")
        work = out / tag
        if work.exists():
            shutil.rmtree(work)
        shutil.copytree(args.run_dir, work)
        report = out / f"{tag}.json"
        cmd = [sys.executable, __file__, str(work), "--seconds", str(args.seconds), "--child", str(report)]
        if b is not None:
            cmd += ["--balance-threshold", str(b)]
        if n > 1:
            cmd = [str(Path(sys.executable).parent / "mpiexec"), "-n", str(n)] + cmd
        subprocess.run(cmd, check=True)
        rows.append(json.loads(report.read_text()))
        print(json.dumps(rows[-1]))
    base = rows[0]["atom_steps_per_s"]
    print("| ranks | balance threshold (rebalances) | particles | steps | atom-steps/s | speed-up | "
          "displacement [mm] | events | outside LAMMPS |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        share = r["outside_lammps"]
        bal = "–" if r["ranks"] == 1 else f"{r['balance']:g} ({r['rebalances']})"
        print(f"| {r['ranks']} | {bal} | {r['particles_start']:,} -> {r['particles_end']:,} | {r['steps']:,} | "
              f"{r['atom_steps_per_s']:.3g} | {r['atom_steps_per_s'] / base:.2f} | "
              f"{r['displacement_mm']:.3f} | {r['events']} | "
              f"{'–' if share is None else f'{100 * share:.0f} %'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
