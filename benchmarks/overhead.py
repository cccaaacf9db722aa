"""Overhead of the breakage layer against bare LAMMPS, on one consolidated specimen.

    .venv/bin/python benchmarks/overhead.py [STUDY_OR_RUN_CONFIG] [--repeat 3]

1. prepare + consolidate the specimen once (pycrush run --stop-after consolidate);
2. compress it with breakage checks on but strengths so high that nothing breaks
   (strength_mpa = 1e7), with the pre-screen (the default) and without it (every check
   extracts all contacts and evaluates the criterion);
3. compress it again with breakage off and one LAMMPS 'run' per snapshot interval
   (the bare engine: the same number of steps, same time step, same process);
4. compress it with breakage as configured (grains break): time per check split into
   extraction (local_contact_ends), criterion (assess) and replacement (plan, contraction,
   delete, create), per 10^4 contact ends and per event, and the share of the compression
   spent outside LAMMPS' run;
5. report the ratios of wall times (median of --repeat).
Not a test: timings depend on the machine. Run on demand; record results in docs/.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
import tomllib
from pathlib import Path

from pycrush.breakage import criterion
from pycrush.breakage.controller import BreakageController
from pycrush.config import config_from_dict
from pycrush.protocol.oedometer import OedometerTest


def load(path: Path):
    data = tomllib.loads(path.read_text())
    data.pop("study", None)
    return config_from_dict(data, source=str(path))


def instrumented(cfg) -> tuple[BreakageController, dict]:
    """A controller whose check parts are timed."""
    stats = dict(extract=0.0, assess=0.0, checks=0, full_checks=0, ends=0, replace=0.0,
                 events=0, ramps=0.0, screen=0.0, screens=0)
    b = BreakageController(cfg)

    def assess_local(session, ends=None, _b=b):
        if ends is None:     # extraction is timed where _candidates calls it
            ends = session.local_contact_ends()
        t1 = time.perf_counter()
        a = criterion.assess(ends["pid"], ends["other"], ends["force"], ends["r_particle"],
                             ends["r_other"], ends["strength"], ends["growing"],
                             e_star=_b.e_star, cylinder_radius=cfg.specimen.radius,
                             d_limit=_b.d_limit, area_radius=_b.b.area_radius)
        stats["assess"] += time.perf_counter() - t1
        stats["full_checks"] += 1
        stats["ends"] += len(ends["pid"])
        return a

    original_ends = None

    def timed_candidates(session, _orig=b._candidates):
        nonlocal original_ends
        if original_ends is None:
            original_ends = session.local_contact_ends

            def ends_timed():
                t0 = time.perf_counter()
                out = original_ends()
                stats["extract"] += time.perf_counter() - t0
                return out
            session.local_contact_ends = ends_timed
        return _orig(session)

    def timed_check(test, _orig=b._check):
        t0 = time.perf_counter()
        e0, a0 = stats["extract"], stats["assess"]
        n = _orig(test)
        stats["checks"] += 1
        if n:
            spent = time.perf_counter() - t0 - (stats["extract"] - e0) - (stats["assess"] - a0)
            stats["replace"] += spent
            stats["events"] += n
        return n

    def timed_ramps(test, _orig=b._update_ramps):
        t0 = time.perf_counter()
        _orig(test)
        stats["ramps"] += time.perf_counter() - t0

    def timed_screen(test, _orig=b._screened_out):
        t0 = time.perf_counter()
        out = _orig(test)
        stats["screen"] += time.perf_counter() - t0
        stats["screens"] += 1
        return out

    b._screened_out = timed_screen
    b.assess_local = assess_local
    b._candidates = timed_candidates
    b._check = timed_check
    b._update_ramps = timed_ramps
    return b, stats


def timed_compression(cfg, specimen: Path, out: Path):
    breakage, stats = instrumented(cfg) if cfg.breakage.enabled else (None, {})
    out.mkdir(parents=True, exist_ok=True)
    test = OedometerTest(cfg, out, breakage=breakage, progress=False)
    t0 = time.perf_counter()
    test.run(start_from=specimen)
    wall = time.perf_counter() - t0
    comp = test.stage_reports["compress"]
    stats["lammps_run"] = comp["lammps_run_time_since_start"]
    stats["compress_wall"] = comp["wall_time"]
    stats["steps"] = comp["steps"]
    return wall, stats


def with_breakage(cfg, **changes):
    return dataclasses.replace(cfg, breakage=dataclasses.replace(cfg.breakage, **changes))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default="inputs/self_organization_small.toml")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    base = load(Path(args.config))
    work = Path(tempfile.mkdtemp(prefix="pycrush-bench-"))
    spec_dir = work / "specimen"
    spec_dir.mkdir()
    OedometerTest(base, spec_dir, progress=False).run(stop_after="consolidate")

    variants = {
        "checked, pre-screen on": with_breakage(base, enabled=True, strength_mpa=1e7),
        "checked, pre-screen off": with_breakage(base, enabled=True, strength_mpa=1e7, prescreen=False),
        "bare": dataclasses.replace(
            with_breakage(base, enabled=False),
            compression=dataclasses.replace(base.compression, chunk_steps=10 ** 9)),
    }
    walls = {k: [] for k in variants}
    stats = {}
    for k in range(args.repeat):
        for name, cfg in variants.items():
            w, st = timed_compression(cfg, spec_dir, work / f"{name.replace(' ', '_')}{k}")
            walls[name].append(w)
            stats[name] = st
    med = {k: statistics.median(v) for k, v in walls.items()}
    full = stats["checked, pre-screen off"]
    per_full = (full["extract"] + full["assess"]) / max(full["full_checks"], 1)
    ends_per_check = full["ends"] / max(full["full_checks"], 1)
    print(f"# breakage-layer overhead ({args.config}, median of {args.repeat})")
    print("| quantity | value |")
    print("|---|---|")
    for name in variants:
        print(f"| compression, {name} | {med[name]:.2f} s |")
    for name in ("checked, pre-screen on", "checked, pre-screen off"):
        r = med[name] / med["bare"]
        print(f"| ratio {name} / bare | {r:.3f} (overhead {100 * (r - 1):.1f} %) |")
    on = stats["checked, pre-screen on"]
    print(f"| checks | {full['checks']} (every {base.breakage.check_interval} steps); "
          f"pre-screen ended {on['checks'] - on['full_checks']} of {on['checks']} |")
    print(f"| pre-screen (one LAMMPS-side maximum) | {1e3 * on['screen'] / max(on['screens'], 1):.3f} ms "
          f"per check |")
    per_interval = med["bare"] / max(full["checks"], 1)
    print(f"| bare LAMMPS per check interval | {1e3 * per_interval:.2f} ms |")
    print(f"| cost per check / bare interval: pre-screen, full check | "
          f"{100 * on['screen'] / max(on['screens'], 1) / per_interval:.1f} %, "
          f"{100 * per_full / per_interval:.1f} % |")
    print(f"| full check: extraction | {1e3 * full['extract'] / max(full['full_checks'], 1):.3f} ms |")
    print(f"| full check: criterion | {1e3 * full['assess'] / max(full['full_checks'], 1):.3f} ms |")
    print(f"| full check per 10^4 contact ends | {1e3 * per_full * 1e4 / max(ends_per_check, 1):.3f} ms "
          f"({ends_per_check:.0f} ends per check) |")

    # grains breaking as configured (one run: the work differs, not the timing noise)
    brk = with_breakage(base, enabled=True)
    w, st = timed_compression(brk, spec_dir, work / "breaking")
    outside = st["compress_wall"] - st["lammps_run"]
    print(f"| breaking run: wall time of the compression | {st['compress_wall']:.2f} s "
          f"({st['events']} events, {st['steps']} steps) |")
    print(f"| breaking run: outside LAMMPS' run | {outside:.2f} s "
          f"({100 * outside / st['compress_wall']:.1f} %) |")
    print(f"| breaking run: full checks | {st['full_checks']} of {st['checks']}, "
          f"{1e3 * (st['extract'] + st['assess']) / max(st['full_checks'], 1):.3f} ms each |")
    print(f"| breaking run: replacement per event | {1e3 * st['replace'] / max(st['events'], 1):.3f} ms "
          f"({st['replace']:.2f} s in all) |")
    print(f"| breaking run: ramp updates (Python side) | {st['ramps']:.2f} s |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
