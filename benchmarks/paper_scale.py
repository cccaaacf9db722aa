"""The paper's specimen at the default: what a run costs, and where the time goes.

    .venv/bin/python benchmarks/paper_scale.py [--configurations 4 9 21 45] [--ranks 1]
                                               [--out DIR] [--doc]

From one prepared specimen of ``inputs/self_organization.toml`` (845 grains, D 60 x H 15 mm,
the paper's table), one compression per fragment configuration at the default (breakage
seed 1: a cost measurement, not an ensemble). Per run: wall time, steps with the plates held
against moving, atom-steps per second, the share of wall time outside LAMMPS' ``run`` (the
Python layer), the share of holds ended on the tolerance, events, particles, run folder size;
particles and time step against strain are plotted. ``--ranks 2`` runs each under
``mpiexec -n 2`` (LAMMPS' own domain decomposition).

With --doc it writes docs/paper-scale.md (table, date, machine) and docs/paper-scale.png.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ensemble import load_base, prepare_specimen

HERE = Path(__file__).resolve().parent.parent


def run(toml: Path, out: Path, specimen: Path, ranks: int) -> float:
    cmd = [sys.executable, "-m", "pycrush.cli", "run", str(toml), "-o", str(out), "--overwrite",
           "-q", "--from-specimen", str(specimen)]
    if ranks > 1:
        cmd = [str(Path(sys.executable).parent / "mpiexec"), "-n", str(ranks)] + cmd
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def measure(out: Path, wall: float) -> dict:
    from pycrush.io.store import read_table
    summary = json.loads((out / "summary.json").read_text())
    comp = summary["stages"]["compress"]
    h5 = out / "results.h5"
    c, ch = read_table(h5, "compression"), read_table(h5, "checks")
    steps = float(c["step"][-1] - c["step"][0])
    held = float(ch["hold_steps"].sum()) if "hold_steps" in ch else np.nan
    holds = ch["hold_steps"] > 0 if "hold_steps" in ch else np.zeros(0, bool)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    return dict(wall=wall, events=int(summary["events"]), particles=int(c["particles"][-1]),
                steps=steps, held=held, moving=steps - held, holds=int(holds.sum()),
                on_tolerance=float(np.mean(ch["hold_end"][holds] == 1)) if holds.any() else np.nan,
                atom_steps_per_s=comp["atom_steps_per_s"],
                outside_lammps=1.0 - comp["lammps_run_time_since_start"] / comp["wall_time"],
                strain=c["strain"].tolist(), n=c["particles"].tolist(), dt=c["timestep"].tolist(),
                folder_mb=size / 1e6)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(HERE / "inputs/self_organization.toml"))
    p.add_argument("--configurations", type=int, nargs="*", default=[4, 9, 21, 45])
    p.add_argument("--ranks", type=int, default=1)
    p.add_argument("--out", default=None)
    p.add_argument("--doc", action="store_true")
    args = p.parse_args(argv)
    import tomli_w
    work = Path(args.out or tempfile.mkdtemp(prefix="pycrush-paper-"))
    work.mkdir(parents=True, exist_ok=True)
    base = load_base(args.config, 4)
    specimen = prepare_specimen(base, work)
    rows = {}
    for c in args.configurations:
        data = load_base(args.config, c)
        toml = work / f"c{c}_r{args.ranks}.toml"
        toml.write_text(tomli_w.dumps(data))
        out = work / f"c{c}_r{args.ranks}"
        done = out / "paper_scale.json"
        if done.is_file():
            rows[c] = json.loads(done.read_text())
        else:
            rows[c] = measure(out, run(toml, out, specimen, args.ranks))
            done.write_text(json.dumps(rows[c]))
        r = rows[c]
        print(f"# {c} fragments, {args.ranks} rank(s): {r['wall']:.0f} s, {r['events']} events, "
              f"{r['particles']} particles, held {r['held']:.3g} / moving {r['moving']:.3g} steps, "
              f"{r['atom_steps_per_s']:.3g} atom-steps/s, {100 * r['outside_lammps']:.0f} % outside LAMMPS",
              flush=True)
    text = render(rows, args)
    print(text)
    if args.doc:
        (HERE / "docs/paper-scale.md").write_text(text)
        plot(rows, HERE / "docs/paper-scale.png")
    return 0


def render(rows: dict, args) -> str:
    machine = f"{platform.machine()}, {os.cpu_count()} cores"
    lines = ["# The paper's specimen at the default: cost per configuration", "",
             f"`benchmarks/paper_scale.py` on {datetime.date.today()}, {machine}, {args.ranks} "
             f"MPI rank(s); one run per configuration (breakage seed 1: costs, not an ensemble).", "",
             "| fragments | wall [min] | events | particles | steps held | steps moving | holds "
             "on tolerance | atom-steps/s | outside LAMMPS | run folder [MB] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for c, r in rows.items():
        lines.append(f"| {c} | {r['wall'] / 60:.1f} | {r['events']} | {r['particles']} | "
                     f"{r['held']:.3g} | {r['moving']:.3g} | {100 * r['on_tolerance']:.0f} % | "
                     f"{r['atom_steps_per_s']:.3g} | {100 * r['outside_lammps']:.0f} % | "
                     f"{r['folder_mb']:.0f} |")
    return "\n".join(lines) + "\n"


def plot(rows: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    for c, r in rows.items():
        a.plot(r["strain"], r["n"], marker="o", label=f"{c} fragments")
        b.plot(r["strain"], r["dt"], marker="o")
    a.set_xlabel("strain [-]")
    a.set_ylabel("particles")
    a.set_yscale("log")
    a.legend()
    b.set_xlabel("strain [-]")
    b.set_ylabel("loading time step [s]")
    b.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    raise SystemExit(main())
