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

from pycrush.breakage.hook import BreakageHook
from pycrush.config import config_from_dict
from pycrush.run import make_driver
from pycrush.run.driver import Driver
from pycrush.protocols import make_protocol


def load(path: Path):
    data = tomllib.loads(path.read_text())
    data.pop("study", None)
    return config_from_dict(data, source=str(path))


class TimedBreakage(BreakageHook):
    """The breakage hook with its parts timed: extraction (contact ends), criterion,
    replacement, ramp updates, pre-screen."""

    def __init__(self, cfg):
        super().__init__(cfg)
        self.stats = dict(extract=0.0, assess=0.0, checks=0, full_checks=0, ends=0, replace=0.0,
                          events=0, ramps=0.0, screen=0.0, screens=0)
        assess = self.criterion.assess

        def timed_assess(ends, ignore=None):
            t0 = time.perf_counter()
            out = assess(ends, ignore)
            self.stats["assess"] += time.perf_counter() - t0
            self.stats["full_checks"] += 1
            self.stats["ends"] += len(ends)
            return out
        self.criterion.assess = timed_assess

    def _timed(self, key, fn, *a):
        t0 = time.perf_counter()
        out = fn(*a)
        self.stats[key] += time.perf_counter() - t0
        return out

    def _ends(self, ctx):
        return self._timed("extract", super()._ends, ctx)

    def _update_ramps(self, ctx):
        return self._timed("ramps", super()._update_ramps, ctx)

    def _screened_out(self, ctx):
        self.stats["screens"] += 1
        return self._timed("screen", super()._screened_out, ctx)

    def _check(self, ctx):
        t0 = time.perf_counter()
        e0, a0 = self.stats["extract"], self.stats["assess"]
        n = super()._check(ctx)
        self.stats["checks"] += 1
        if n:
            spent = time.perf_counter() - t0 - (self.stats["extract"] - e0) - (self.stats["assess"] - a0)
            self.stats["replace"] += spent
            self.stats["events"] += n
        return n


def timed_compression(cfg, specimen: Path, out: Path):
    out.mkdir(parents=True, exist_ok=True)
    driver = Driver(cfg, out, make_protocol(cfg), progress=False)
    timed = None
    if cfg.breakage.enabled:        # swap the plain breakage hook for the timed one
        timed = TimedBreakage(cfg)
        driver.hooks[0] = timed
    t0 = time.perf_counter()
    driver.run(start_from=specimen)
    wall = time.perf_counter() - t0
    comp = driver.protocol.stage_reports["compress"]
    stats = dict(timed.stats) if timed else {}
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
    make_driver(base, spec_dir, progress=False).run(stop_after="consolidate")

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
