"""Overhead of the breakage layer against bare LAMMPS, on one consolidated specimen.

    .venv/bin/python benchmarks/overhead.py [STUDY_OR_RUN_CONFIG] [--repeat 3]

1. prepare + consolidate the specimen once (pycrush run --stop-after consolidate);
2. compress it with breakage checks on but strengths so high that nothing breaks
   (strength_mpa = 1e7): every check extracts contacts and evaluates the criterion;
3. compress it again with breakage off and one LAMMPS 'run' per snapshot interval
   (the bare engine: the same number of steps, same time step, same process);
4. report the ratio of wall times (median of --repeat), and the time per check split into
   extraction (local_contact_ends) and criterion (assess), per 10^4 contact ends.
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

def timed_compression(cfg, specimen: Path, out: Path, instrument: bool):
    stats = dict(extract=0.0, assess=0.0, checks=0, ends=0)
    breakage = None
    if cfg.breakage.enabled:
        breakage = BreakageController(cfg)
        if instrument:

            def assess_local(session, _b=breakage):
                t0 = time.perf_counter()
                ends = session.local_contact_ends()
                t1 = time.perf_counter()
                a = criterion.assess(ends["pid"], ends["other"], ends["force"], ends["r_particle"],
                                     ends["r_other"], ends["strength"], ends["growing"],
                                     e_star=_b.e_star, cylinder_radius=cfg.specimen.radius,
                                     d_limit=_b.d_limit, area_radius=_b.b.area_radius)
                t2 = time.perf_counter()
                stats["extract"] += t1 - t0
                stats["assess"] += t2 - t1
                stats["checks"] += 1
                stats["ends"] += len(ends["pid"])
                return a
            breakage.assess_local = assess_local
    out.mkdir(parents=True, exist_ok=True)
    test = OedometerTest(cfg, out, breakage=breakage, progress=False)
    t0 = time.perf_counter()
    test.run(start_from=specimen)
    wall = time.perf_counter() - t0
    comp = test.stage_reports["compress"]
    return wall, comp["steps"], stats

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

    checked = dataclasses.replace(base, breakage=dataclasses.replace(
        base.breakage, enabled=True, strength_mpa=1e7))
    interval_steps = 10 ** 9   # one LAMMPS run per snapshot interval
    bare = dataclasses.replace(base, breakage=dataclasses.replace(base.breakage, enabled=False),
                               compression=dataclasses.replace(base.compression,
                                                               chunk_steps=interval_steps))
    walls_checked, walls_bare, split = [], [], None
    for k in range(args.repeat):
        w, steps_c, split = timed_compression(checked, spec_dir, work / f"checked{k}", True)
        walls_checked.append(w)
        w, steps_b, _ = timed_compression(bare, spec_dir, work / f"bare{k}", False)
        walls_bare.append(w)
    wc, wb = statistics.median(walls_checked), statistics.median(walls_bare)
    per_check = (split["extract"] + split["assess"]) / max(split["checks"], 1)
    per_1e4 = 1e4 / max(split["ends"] / max(split["checks"], 1), 1)
    print(f"# breakage-layer overhead ({args.config}, {args.repeat} repeats, median)")
    print("| quantity | value |")
    print("|---|---|")
    print(f"| compression, breakage checks on (nothing breaks) | {wc:.2f} s |")
    print(f"| compression, bare (one run per snapshot interval) | {wb:.2f} s |")
    print(f"| ratio | {wc / wb:.3f} (overhead {100 * (wc / wb - 1):.1f} %) |")
    print(f"| checks | {split['checks']} (every {checked.breakage.check_interval} steps) |")
    print(f"| per check: extraction | {1e3 * split['extract'] / max(split['checks'], 1):.3f} ms |")
    print(f"| per check: criterion | {1e3 * split['assess'] / max(split['checks'], 1):.3f} ms |")
    print(f"| per check per 10^4 contact ends | {1e3 * per_check * per_1e4:.3f} ms |")
    print("| per check: replacement | not measured here (nothing breaks) |")
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
