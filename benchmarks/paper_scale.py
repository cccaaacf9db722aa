"""The paper's specimen at the default: what a run costs, and where the time goes.

    .venv/bin/python benchmarks/paper_scale.py [--configurations 4 9 21 45] [--ranks 1 2]
                                               [--strain 0.25] [--minutes M] [--jobs 1]
                                               [--set SECTION.KEY=VALUE] [--out DIR] [--doc NAME]
    .venv/bin/python benchmarks/paper_scale.py --measure RUN_DIR... [--doc NAME]

From one prepared specimen of ``inputs/self_organization.toml`` (845 grains, D 60 x H 15 mm,
the paper's table), one compression per fragment configuration and rank count at the default
(breakage seed 1: a cost measurement, not an ensemble). Per run: wall time, steps with the
plates held against moving, atom-steps per second, the share of wall time outside LAMMPS'
``run`` (the Python layer), the share of holds ended on the tolerance, events, particles, run
folder size; particles, time step and wall time against strain are plotted. ``--ranks 1 2``
runs each configuration on 1 and on 2 MPI ranks (``mpiexec -n 2``: LAMMPS' own domain
decomposition) and reports the speed-up measured in the same invocation. ``--strain`` stops the
compression early (the displacement is that fraction of the specimen's nominal height), for a
measurement of where the time goes that fits a working session; the table says how far each run
went; ``--minutes M`` stops a compression after M minutes of wall time and reports it to its
last snapshot (marked "stopped": where a configuration cannot reach the strain in a session,
the table still says how far it got and at what time step). ``--jobs 2`` runs two
compressions at once (one per core, as a study with ``--jobs 2`` does; the table says so,
since two runs share the memory bus). ``--set numerics.mass_scaling_fraction=1`` measures a
speed knob (every run of the invocation gets it; the table header says so).

``--measure RUN_DIR...`` measures finished run folders instead (the runs of ``pycrush study
inputs/self_organization.toml``, whose wall times are those of the study). Every row also
splits the loading's atom-steps (particles x steps) into held and moving, and gives the
moving ones' cost at the run's throughput: the wall time the run would take if its holds
were free, a floor no faster hold can go below.

With --doc NAME it writes docs/paper-scale-<NAME>.md (the table, date, machine) and
docs/paper-scale-<NAME>.png; docs/paper-scale.md explains them. Finished runs are kept in --out
(one JSON each), so the same invocation again only renders.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import signal
import subprocess
import sys
import time
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ensemble import load_base, prepare_specimen

HERE = Path(__file__).resolve().parent.parent


def run(toml: Path, out: Path, specimen: Path, ranks: int, minutes: float | None) -> tuple[float, bool]:
    """Wall time of one compression and whether it finished; a run still going after
    ``minutes`` is interrupted (as Ctrl-C does: its tables keep every snapshot so far)."""
    cmd = [sys.executable, "-m", "pycrush.cli", "run", str(toml), "-o", str(out), "--overwrite",
           "-q", "--from-specimen", str(specimen)]
    if ranks > 1:
        cmd = [str(Path(sys.executable).parent / "mpiexec"), "-n", str(ranks)] + cmd
    t0 = time.perf_counter()
    with open(out.parent / f"{out.name}.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        try:
            rc = proc.wait(timeout=None if minutes is None else 60.0 * minutes)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            return time.perf_counter() - t0, False
    if rc != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {rc}); see {out.parent / (out.name + '.log')}")
    return time.perf_counter() - t0, True


def measure(out: Path, wall: float, finished: bool = True) -> dict:
    """What one run cost, from its run folder. A run stopped before its end is measured to
    its last snapshot (wall time to it; atom-steps/s and the Python share need the run's
    own summary, so they are nan)."""
    from pycrush.io.store import read_table
    summary = json.loads((out / "summary.json").read_text())
    h5 = out / "results.h5"
    c, ch = read_table(h5, "compression"), read_table(h5, "checks")
    if not finished:
        keep = ch["check_time"] <= c["time"][-1] * (1 + 1e-12)
        ch = {k: v[keep] for k, v in ch.items()}
    steps = float(c["step"][-1] - c["step"][0])
    hold = ch["hold_steps"] > 0
    held = float(ch["hold_steps"].sum())
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    comp = summary["stages"].get("compress", {}) if finished else {}
    atoms_held, atoms_moving = atom_steps(read_table(h5, "record"), ch)
    throughput = comp.get("atom_steps_per_s", np.nan)
    return dict(wall=wall if finished else float(c["wall_time"][-1] - c["wall_time"][0]),
                finished=finished, events=int(c["events"][-1]), particles=int(c["particles"][-1]),
                strain_reached=float(c["strain"][-1]), steps=steps, held=held, moving=steps - held,
                holds=int(hold.sum()), capped=int(np.sum(ch["hold_end"][hold] == 2)),
                on_tolerance=float(np.mean(ch["hold_end"][hold] == 1)) if hold.any() else np.nan,
                atom_steps_per_s=throughput, atom_steps_held=atoms_held,
                atom_steps_moving=atoms_moving,
                # what the plate travel alone costs at this throughput: the run's wall time if
                # its holds were free (a floor no hold can lower)
                moving_floor_min=atoms_moving / throughput / 60.0,
                # (the LAMMPS time of every process of the run: a resumed run's "since start"
                # is its last process only, which made a run resumed twice read 40 %)
                outside_lammps=(1.0 - comp.get("lammps_run_time", np.nan) / comp["wall_time"])
                if comp else np.nan,
                strain=c["strain"].tolist(), n=c["particles"].tolist(), dt=c["timestep"].tolist(),
                wall_at=(c["wall_time"] - c["wall_time"][0]).tolist(), folder_mb=size / 1e6)


def atom_steps(record: dict, checks: dict, every: int = 100) -> tuple[float, float]:
    """Particle-steps of the loading with the plates held and moving: the particle count of
    the dense record interpolated to every ``every``-th step, a step held when it lies in a
    hold (a check's ``hold_steps`` from its ``check_step``)."""
    s, n = record["step"].astype(float), record["particles"].astype(float)
    steps = np.arange(s[0], s[-1], float(every))
    count = np.interp(steps, s, n)
    held = np.zeros(len(steps), bool)
    for start, length in zip(checks["check_step"], checks["hold_steps"]):
        if length > 0:
            held[(steps >= start) & (steps < start + length)] = True
    return float(count[held].sum() * every), float(count[~held].sum() * every)


def parse_settings(items: list[str]) -> dict:
    """``section.key=value`` (value as TOML: 1, 0.5, true, "text") -> {section: {key: value}}."""
    import tomllib
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not section or not name:
            raise SystemExit(f"paper_scale.py: --set {item!r}: expected section.key=value")
        try:
            v = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            v = value.strip()
        out.setdefault(section, {})[name] = v
    return out


def configure(path: str, configuration: int, strain: float | None, settings: dict | None = None) -> dict:
    data = load_base(path, configuration)
    for section, values in (settings or {}).items():
        data.setdefault(section, {}).update(values)
    if strain is not None:
        comp = data.setdefault("compression", {})
        comp["displacement_mm"] = strain * data["specimen"]["height_mm"]
    return data


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(HERE / "inputs/self_organization.toml"))
    p.add_argument("--configurations", type=int, nargs="*", default=[4, 9, 21, 45])
    p.add_argument("--ranks", type=int, nargs="*", default=[1])
    p.add_argument("--strain", type=float, default=None,
                   help="compress to this strain of the nominal height (default: the file's "
                        "displacement)")
    p.add_argument("--jobs", type=int, default=1, help="compressions run at once")
    p.add_argument("--minutes", type=float, default=None,
                   help="stop a compression after this wall time and report it to its last "
                        "snapshot (default: no limit)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="change a key of every run (e.g. numerics.mass_scaling_fraction=1); "
                        "the runs and the table say so")
    p.add_argument("--out", default=None)
    p.add_argument("--doc", metavar="NAME", help="write docs/paper-scale-<NAME>.md and .png")
    p.add_argument("--measure", nargs="+", metavar="RUN_DIR",
                   help="measure finished run folders (a study's configuration-C/seed-S runs) "
                        "instead of running; wall times from their summaries")
    args = p.parse_args(argv)
    if args.measure:
        return measure_folders([Path(d) for d in args.measure], args)
    if args.strain is not None and not 0.0 < args.strain <= 0.5:
        p.error(f"--strain: {args.strain} is outside (0, 0.5]")
    import tomli_w
    work = Path(args.out or tempfile.mkdtemp(prefix="pycrush-paper-"))
    work.mkdir(parents=True, exist_ok=True)
    specimen = prepare_specimen(load_base(args.config, 4), work)
    settings = parse_settings(args.set)
    tag = "" if args.strain is None else f"_e{round(1000 * args.strain)}"
    tag += "".join(f"_{sec}.{k}-{v}" for sec, kv in sorted(settings.items()) for k, v in sorted(kv.items()))

    def one(case):
        c, ranks = case
        name = f"c{c}_r{ranks}{tag}"
        out, done = work / name, work / f"{name}.json"
        if done.is_file():
            return case, json.loads(done.read_text())
        toml = work / f"{name}.toml"
        toml.write_text(tomli_w.dumps(configure(args.config, c, args.strain, settings)))
        row = measure(out, *run(toml, out, specimen, ranks, args.minutes))
        done.write_text(json.dumps(row))
        print(f"# {c} fragments, {ranks} rank(s): {row['wall']:.0f} s to "
              f"{'' if row['finished'] else 'its last snapshot at '}"
              f"{100 * row['strain_reached']:.1f} % strain, {row['events']} events, "
              f"{row['particles']} particles, held {row['held']:.3g} / moving "
              f"{row['moving']:.3g} steps, {row['atom_steps_per_s']:.3g} atom-steps/s, "
              f"{100 * row['outside_lammps']:.0f} % outside LAMMPS" if np.isfinite(row['outside_lammps'])
              else "(time outside LAMMPS not kept by that run)", flush=True)
        return case, row

    cases = [(c, r) for c in args.configurations for r in args.ranks]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = dict(pool.map(one, cases))
    return publish(rows, args)


def measure_folders(folders: list[Path], args) -> int:
    """The table for runs made elsewhere (``pycrush study``): one row per folder, keyed by
    its configuration and seed; nothing is run."""
    import tomllib
    rows = {}
    for d in folders:
        cfg = tomllib.loads((d / "config.toml").read_text())
        c, seed = cfg["breakage"]["configuration"], cfg["breakage"].get("seed", 1)
        comp = json.loads((d / "summary.json").read_text())["stages"]["compress"]
        key = (c, f"1, seed {seed}")
        rows[key if key not in rows else (c, f"1, {d.name}")] = measure(d, comp["wall_time"])
    args.source = ", ".join(str(d) for d in folders)
    return publish(rows, args)


def publish(rows: dict, args) -> int:
    text = render(rows, args)
    print(text)
    if args.doc:
        (HERE / f"docs/paper-scale-{args.doc}.md").write_text(text)
        plot(rows, HERE / f"docs/paper-scale-{args.doc}.png")
    return 0


def render(rows: dict, args) -> str:
    machine = f"{platform.machine()}, {os.cpu_count()} cores"
    how = ("to the file's displacement" if args.strain is None
           else f"to {100 * args.strain:g} % strain (nominal height)")
    lines = ["# The paper's specimen at the default: cost per configuration", "",
             f"`benchmarks/paper_scale.py` on {datetime.date.today()}, {machine}; compressed {how}; "
             + (f"runs of a study, measured from their folders ({getattr(args, 'source')})"
                if getattr(args, "source", None) else
                f"one run per configuration and rank count (breakage seed 1: costs, not an "
                f"ensemble); {args.jobs} compression(s) at a time")
             + (f"; changed from the default: {', '.join(args.set)}" if args.set else "") + ".", "",
             "| fragments | ranks | strain reached | wall [min] | events | particles | steps held "
             "| steps moving | holds (capped) | holds on tolerance | atom-steps/s | outside LAMMPS "
             "| run folder [MB] | held share of atom-steps | wall if holds were free [min] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (c, ranks), r in rows.items():
        stopped = "" if r.get("finished", True) else " (stopped)"
        lines.append(f"| {c} | {ranks} | {100 * r['strain_reached']:.1f} %{stopped} | {r['wall'] / 60:.1f} | "
                     f"{r['events']} | {r['particles']} | {r['held']:.3g} | {r['moving']:.3g} | "
                     f"{r['holds']} ({r['capped']}) | {100 * r['on_tolerance']:.0f} % | "
                     f"{r['atom_steps_per_s']:.3g} | "
                     + (f"{100 * r['outside_lammps']:.0f} % | " if np.isfinite(r['outside_lammps']) else "– | ")
                     + f"{r['folder_mb']:.0f} | {_held_share(r)} | {r.get('moving_floor_min', np.nan):.1f} |")
    for c in dict.fromkeys(c for c, _ in rows):
        one = rows.get((c, 1))
        for ranks in sorted({r for cc, r in rows if cc == c and isinstance(r, int) and r > 1}):
            if one is not None:
                lines.append(f"\n{c} fragments, {ranks} ranks against 1: wall {one['wall'] / rows[(c, ranks)]['wall']:.2f}x"
                             f" faster (events {rows[(c, ranks)]['events']} vs {one['events']}: the "
                             f"trajectories differ, a decomposition changes round-off).")
    return "\n".join(lines) + "\n"


def _held_share(r: dict) -> str:
    held, moving = r.get("atom_steps_held", np.nan), r.get("atom_steps_moving", np.nan)
    return f"{100 * held / (held + moving):.0f} %"


def plot(rows: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b, w) = plt.subplots(1, 3, figsize=(12, 3.5))
    for (c, ranks), r in rows.items():
        label = (f"{c} fragments, {ranks} rank{'s' if ranks > 1 else ''}" if isinstance(ranks, int)
                 else f"{c} fragments, {ranks.partition(', ')[2]}")
        a.plot(r["strain"], r["n"], marker="o", label=label)
        b.plot(r["strain"], r["dt"], marker="o")
        w.plot(r["strain"], np.array(r["wall_at"]) / 60, marker="o")
    a.set_ylabel("particles")
    a.set_yscale("log")
    a.legend(fontsize=7)
    b.set_ylabel("loading time step [s]")
    b.set_yscale("log")
    w.set_ylabel("wall time of the compression [min]")
    for ax in (a, b, w):
        ax.set_xlabel("strain [-]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    raise SystemExit(main())
