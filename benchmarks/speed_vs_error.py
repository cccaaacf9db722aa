"""Speed against error of every speed knob, on one specimen of the small sample.

    .venv/bin/python benchmarks/speed_vs_error.py [CONFIG] [--seeds 1,2,3] [--jobs 2]
        [--only a,b] [--work runs/speed_vs_error] [--out docs]

1. prepare + consolidate CONFIG (default inputs/small.toml) once, at faithful settings;
2. compress that same specimen once per variant (a subprocess ``pycrush run --from-specimen``
   per run, so runs cannot share memory or caches): the reference (CONFIG as it is), each knob
   alone, and the recommended combinations, each with several breakage seeds (fragment
   orientations). Breakage makes a run chaotic: one other seed moves B_r by ~10 % on the small
   sample, more than the 5 % an accuracy target asks for, so every setting is an ensemble and
   its error is the difference of ensemble means, with the standard error of that difference;
3. analyse every run and compare with the reference: final B_r, final alpha (fractal
   dimension), max |delta e| on the e-log(sigma) curve over the common stress range, p_y,
   number of breakage events; wall time of the compression stage, speed-up against the
   reference, and the largest inertial number of the loading;
4. write OUT/speed-vs-error.csv, .md and the Pareto plot .png.

Runs are deterministic on one rank (a repeat changes only the timing). Wall time is the median
over a variant's runs; with --jobs 2 every run shares the machine with one other run, so
speed-ups are ratios under the same load. Results are cached in WORK/results.json (one entry
per variant and seed), so a later call adds seeds or variants.
Not a test: timings depend on the machine. Run on demand; commit the table with date and machine.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

# name -> (what it changes, {section: {key: value}}); the reference is the config as it is
VARIANTS: dict[str, tuple[str, dict]] = {
    "reference": ("faithful settings of the config", {}),
    "plate_x2": ("plate speed x2", {"compression": {"plate_speed_m_s": "x2"}}),
    "plate_x3.5": ("plate speed x3.5 (inertial number near 1e-2)", {"compression": {"plate_speed_m_s": "x3.5"}}),
    "mass_x4": ("density scaling x4", {"numerics": {"density_scaling": 4.0}}),
    "mass_x10": ("density scaling x10", {"numerics": {"density_scaling": 10.0}}),
    "dt_0.35": ("time-step safety 0.35", {"numerics": {"timestep_safety": 0.35}}),
    "dt_0.5": ("time-step safety 0.5", {"numerics": {"timestep_safety": 0.5}}),
    "check_300": ("breakage check every 300 steps", {"breakage": {"check_interval_s": 2.4e-4}}),
    "check_1000": ("breakage check every 1000 steps", {"breakage": {"check_interval_s": 8e-4}}),
    "ramp_2000": ("fragment ramp 2000 steps", {"breakage": {"ramp_duration_s": 1.6e-3}}),
    "ramp_update_50": ("ramp radius update every 50 steps", {"breakage": {"ramp_update_interval_s": 4e-5}}),
    "hertz_history": ("gran/hertz/history contact law", {"numerics": {"contact_law": "hertz/history"}}),
    "omp_2": ("2 OpenMP threads", {"numerics": {"omp_threads": 2}}),
    "skin_0.3": ("neighbour skin 0.3 d_min", {"numerics": {"neighbor_skin_fraction": 0.3}}),
    # ramp_steps and check_interval count steps: a knob that lengthens the step or speeds the
    # plates by f makes every ramp f x longer in strain; these keep the ramp's strain instead
    "plate_x3.5_ramp": ("plate speed x3.5, ramp 4000/3.5 = 1150 steps",
                        {"compression": {"plate_speed_m_s": "x3.5"}, "breakage": {"ramp_duration_s": 9.2e-4}}),
    "mass_x10_ramp": ("density scaling x10, ramp 4000/sqrt(10) = 1260 steps",
                      {"numerics": {"density_scaling": 10.0}, "breakage": {"ramp_duration_s": 1.008e-3}}),
    "dt_0.5_ramp": ("time-step safety 0.5, ramp 4000/2.5 = 1600 steps",
                    {"numerics": {"timestep_safety": 0.5}, "breakage": {"ramp_duration_s": 1.28e-3}}),
    "combo_5x": ("hertz/history, safety 0.5, mass x4, ramp 800",
                 {"numerics": {"contact_law": "hertz/history", "timestep_safety": 0.5,
                               "density_scaling": 4.0}, "breakage": {"ramp_duration_s": 6.4e-4}}),
    "combo_10x": ("hertz/history, safety 0.5, mass x4, plate x1.9, ramp 420",
                  {"numerics": {"contact_law": "hertz/history", "timestep_safety": 0.5,
                                "density_scaling": 4.0}, "compression": {"plate_speed_m_s": "x1.9"},
                   "breakage": {"ramp_duration_s": 3.36e-4}}),
    "combo_5x_update_30": ("combo_5x with ramp updates every 30 steps",
                           {"numerics": {"contact_law": "hertz/history", "timestep_safety": 0.5,
                                         "density_scaling": 4.0},
                            "breakage": {"ramp_steps": 800, "ramp_update_every": 30}}),
    "candidate_a": ("hertz/history, safety 0.35, mass x14.4, ramp 600",
                    {"numerics": {"contact_law": "hertz/history", "timestep_safety": 0.35,
                                  "density_scaling": 14.4}, "breakage": {"ramp_steps": 600}}),
    "candidate_b": ("candidate_a with ramp updates every 20 steps",
                    {"numerics": {"contact_law": "hertz/history", "timestep_safety": 0.35,
                                  "density_scaling": 14.4},
                     "breakage": {"ramp_steps": 600, "ramp_update_every": 20}}),
    "candidate_c": ("hertz/history, safety 0.35, mass x4, ramp 1140",
                    {"numerics": {"contact_law": "hertz/history", "timestep_safety": 0.35,
                                  "density_scaling": 4.0}, "breakage": {"ramp_steps": 1140}}),
    "candidate_d": ("hertz/history, safety 0.35, mass x4, ramp 2000",
                    {"numerics": {"contact_law": "hertz/history", "timestep_safety": 0.35,
                                  "density_scaling": 4.0}, "breakage": {"ramp_steps": 2000}}),
    "preset_fast": ("[run].preset = 'fast'", {"run": {"preset": "fast"}}),
}


def variant_config(base: dict, changes: dict) -> dict:
    data = json.loads(json.dumps(base))
    for section, values in changes.items():
        sec = data.setdefault(section, {})
        for key, value in values.items():
            if isinstance(value, str) and value.startswith("x") and key in sec:
                value = sec[key] * float(value[1:])
            elif isinstance(value, str) and value.startswith("x"):
                raise SystemExit(f"{section}.{key}: a factor needs the key in the config")
            sec[key] = value
    return data


def to_toml(data: dict) -> str:
    import tomli_w
    return tomli_w.dumps(data)


def run(cmd: list[str], log: Path) -> None:
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
    with open(log, "w") as fh:
        rc = subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
    if rc != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {rc}); see {log}")


def measure(run_dir: Path) -> dict:
    from pycrush.analysis.run import analyze_run, load_analysis
    from pycrush.config import load_config
    from pycrush.mechanics import inertial_number
    analyze_run(run_dir, progress=False)
    a = load_analysis(run_dir)
    s = a["series"]
    summary = json.loads((run_dir / "summary.json").read_text())
    cfg = load_config(run_dir / "config.toml")
    comp = summary["stages"]["compress"]
    sp = cfg.specimen
    h0 = summary["stages"]["consolidate"]["height"]
    rate = 2 * cfg.compression.plate_speed / h0
    d_mean = 0.5 * (sp.d_min + sp.d_max)
    sigma = np.asarray(s["stress_vertical"], float)
    # largest at the lowest stress of the loading (the first snapshot, the consolidation stress)
    i_max = max(inertial_number(rate, d_mean, cfg.simulation_density, p) for p in sigma if p > 0)
    return dict(wall=comp["wall_time"], events=int(comp["events"]),
                b_r=float(s["relative_breakage"][-1]), alpha=float(s["alpha"][-1]),
                p_y=float(a["attrs"]["p_y_bilinear"]) if "p_y_bilinear" in a["attrs"]
                else float(a["attrs"].get("p_y", np.nan)),
                sigma=sigma.tolist(), e=np.asarray(s["void_ratio"], float).tolist(),
                i_max=float(i_max), particles=int(comp["particles"]))


def ensemble(runs: list[dict], ref_runs: list[dict] | None = None) -> dict:
    """Mean and standard error of each result over a setting's seeds."""
    out = {}
    keys = ["b_r", "alpha", "p_y", "events"]
    for k in keys:
        v = np.array([r[k] for r in runs], float)
        out[k] = float(v.mean())
        out[k + "_se"] = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")
    if ref_runs is not None:
        # max |delta e| of the mean curves: each run's e interpolated at the first reference
        # run's stresses (the same specimen, so the stress grids are close), then averaged
        grid = ref_runs[0]
        def mean_curve(rs):
            ls = np.log10(grid["sigma"][1:])
            cols = []
            for r in rs:
                lo, eo = np.log10(r["sigma"][1:]), np.asarray(r["e"][1:])
                order = np.argsort(lo)
                e = np.interp(ls, lo[order], eo[order], left=np.nan, right=np.nan)
                cols.append(e)
            return np.nanmean(np.array(cols), axis=0)
        d = np.abs(mean_curve(runs) - mean_curve(ref_runs))
        out["max_de"] = float(np.nanmax(d)) if np.isfinite(d).any() else float("nan")
    out["i_max"] = float(max(r["i_max"] for r in runs))
    out["particles"] = int(np.mean([r["particles"] for r in runs]))
    out["walls"] = [w for r in runs for w in r["walls"]]
    out["seeds"] = len(runs)
    return out


def timing(runs: list[dict], solo: bool) -> float:
    """Median wall time [s]: of the runs timed alone (--retime) or of all runs."""
    key = "walls_solo" if solo else "walls"
    return statistics.median([w for r in runs for w in r.get(key, [])])


def table(results: dict, names: list[str]) -> list[dict]:
    ref_runs = list(results["reference"].values())
    ref = ensemble(ref_runs, ref_runs)
    solo_ref = any(r.get("walls_solo") for r in ref_runs)
    rows = []
    for n in names:
        runs = list(results[n].values())
        e = ensemble(runs, ref_runs)
        solo = solo_ref and any(r.get("walls_solo") for r in runs)
        t, t_ref = timing(runs, solo), timing(ref_runs, solo)
        row = dict(variant=n, change=VARIANTS[n][0], seeds=e["seeds"], timing="alone" if solo
                   else "2 at a time", wall_s=t, speedup=t_ref / t, max_de=e["max_de"],
                   i_max=e["i_max"])
        for k, label in (("b_r", "b_r"), ("alpha", "alpha"), ("p_y", "p_y"), ("events", "events")):
            diff = e[k] - ref[k]
            se = float(np.hypot(e[k + "_se"], ref[k + "_se"]))
            row[f"err_{label}"] = diff / ref[k]
            row[f"se_{label}"] = se / abs(ref[k])
            row[label] = e[k]
        row["p_y"] /= 1e6
        rows.append(row)
        if n == "reference" and len(ref_runs) > 2:
            rows.append(spread_row(ref_runs, ref))
    return rows


def spread_row(ref_runs: list[dict], ref: dict) -> dict:
    """What one faithful run's error is (the floor any single-run comparison sits on): the
    standard deviation over the reference seeds / their mean, and max |delta e| of one seed
    against the mean of the others (averaged over seeds)."""
    row = dict(variant="one faithful run", change="spread of single reference runs (std / mean)",
               seeds=len(ref_runs), timing="-", wall_s=float("nan"), speedup=1.0,
               i_max=ref["i_max"])
    de = []
    for k in range(len(ref_runs)):
        others = ref_runs[:k] + ref_runs[k + 1:]
        de.append(ensemble([ref_runs[k]], others)["max_de"])
    row["max_de"] = float(np.mean(de))
    for key in ("b_r", "alpha", "p_y", "events"):
        v = np.array([r[key] for r in ref_runs], float)
        row[f"err_{key}"] = float(v.std(ddof=1) / v.mean())
        row[f"se_{key}"] = float("nan")
        row[key] = float(v.mean())
    row["p_y"] /= 1e6
    return row


COLUMNS = [("variant", "{}"), ("change", "{}"), ("seeds", "{}"), ("timing", "{}"), ("wall_s", "{:.1f}"),
           ("speedup", "{:.2f}"), ("err_b_r", "{:+.1%}"), ("se_b_r", "{:.1%}"),
           ("err_alpha", "{:+.1%}"), ("se_alpha", "{:.1%}"), ("max_de", "{:.4f}"),
           ("err_p_y", "{:+.1%}"), ("se_p_y", "{:.1%}"), ("err_events", "{:+.1%}"),
           ("se_events", "{:.1%}"), ("b_r", "{:.4f}"), ("alpha", "{:.3f}"), ("p_y", "{:.2f}"),
           ("events", "{:.0f}"), ("i_max", "{:.1e}")]


def write_outputs(rows: list[dict], out: Path, header: str) -> None:
    import csv
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "speed-vs-error.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[c for c, _ in COLUMNS])
        w.writeheader()
        w.writerows(rows)
    md = [header, "", "| " + " | ".join(c for c, _ in COLUMNS) + " |",
          "|" + "---|" * len(COLUMNS)]
    for r in rows:
        md.append("| " + " | ".join(f.format(r[c]) for c, f in COLUMNS) + " |")
    (out / "speed-vs-error-table.md").write_text("\n".join(md) + "\n")
    fig, ax = plt.subplots(figsize=(7, 4.8))
    for r in rows:
        if r["variant"] in ("reference", "one faithful run"):
            continue
        err = max(abs(r["err_b_r"]), abs(r["err_alpha"]))
        se = max(r["se_b_r"], r["se_alpha"])
        ax.errorbar(r["speedup"], 100 * err, yerr=100 * se, fmt="o", ms=4, capsize=2,
                    color="C3" if r["variant"].startswith("preset") else "C0")
        ax.annotate(r["variant"], (r["speedup"], 100 * err), fontsize=7,
                    xytext=(3, 3), textcoords="offset points")
    ax.axhline(5.0, color="C3", ls="--", lw=1, label="5 % target")
    ax.set_xscale("log")
    ax.set_xlabel("speed-up of the compression stage against the reference [-]")
    ax.set_ylabel("max(|error| of mean final B_r, of mean final alpha) [%]")
    ax.set_title("error bars: standard error of the difference of ensemble means", fontsize=8)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "speed-vs-error.png", dpi=130)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "inputs" / "small.toml"))
    ap.add_argument("--seeds", default="1,2,3", help="breakage seeds of every variant")
    ap.add_argument("--jobs", type=int, default=1, help="runs at the same time")
    ap.add_argument("--only", default="", help="comma-separated variants (default: all)")
    ap.add_argument("--work", default=str(ROOT / "runs" / "speed_vs_error"))
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--table-only", action="store_true", help="only rebuild the outputs")
    ap.add_argument("--retime", action="store_true",
                    help="run existing (variant, seed) runs again alone (use --jobs 1) and keep "
                         "their wall times as the timing; the results must come out identical")
    args = ap.parse_args(argv)
    from concurrent.futures import ThreadPoolExecutor
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    base = tomllib.loads(Path(args.config).read_text())
    pycrush = [sys.executable, "-m", "pycrush.cli"]
    specimen = work / "specimen"
    if not (specimen / "checkpoint.json").is_file():
        (work / "specimen.toml").write_text(to_toml(base))
        print("preparing the specimen ...", flush=True)
        run(pycrush + ["run", str(work / "specimen.toml"), "--output", str(specimen), "--overwrite",
                       "--stop-after", "consolidate", "-q"], work / "specimen.log")
    cache = work / "results.json"
    results = json.loads(cache.read_text()) if cache.is_file() else {}
    names = [n for n in (args.only.split(",") if args.only else VARIANTS) if n]
    for n in names:
        if n not in VARIANTS:
            raise SystemExit(f"unknown variant {n!r}; known: {', '.join(VARIANTS)}")
    seeds = [int(x) for x in args.seeds.split(",") if x]
    todo = [(n, sd) for n in names for sd in seeds
            if not args.table_only and (args.retime or str(sd) not in results.get(n, {}))]

    def one(item):
        n, sd = item
        data = variant_config(base, VARIANTS[n][1])
        data.setdefault("run", {})["name"] = f"{n}_s{sd}"
        data.setdefault("breakage", {})["seed"] = sd
        toml = work / f"{n}_s{sd}.toml"
        toml.write_text(to_toml(data))
        out = work / f"{n}_s{sd}"
        run(pycrush + ["run", str(toml), "--output", str(out), "--overwrite", "--from-specimen",
                       str(specimen), "-q"], work / f"{n}_s{sd}.log")
        m = measure(out)
        m["walls"] = [m["wall"]]
        return n, sd, m

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for k, (n, sd, m) in enumerate(pool.map(one, todo)):
            old = results.get(n, {}).get(str(sd))
            if old is not None and args.retime:
                # one rank is deterministic: a rerun must give the same physics
                if (old["events"], old["particles"]) != (m["events"], m["particles"]) or \
                        abs(old["b_r"] - m["b_r"]) > 1e-12:
                    raise SystemExit(f"{n} seed {sd}: the rerun differs ({m['events']} events, "
                                     f"B_r {m['b_r']}) from the first run ({old['events']}, "
                                     f"{old['b_r']})")
                old.setdefault("walls_solo", []).append(m["wall"])
                m = old
            elif args.retime:
                m["walls_solo"] = [m["wall"]]
            results.setdefault(n, {})[str(sd)] = m
            # merge into the file as it is now: another invocation may have added runs since
            current = json.loads(cache.read_text()) if cache.is_file() else {}
            current.setdefault(n, {})[str(sd)] = m
            tmp = cache.with_suffix(".tmp")
            tmp.write_text(json.dumps(current, indent=1))
            tmp.replace(cache)
            results = current
            print(f"[{k + 1}/{len(todo)}] {n} seed {sd}: {m['wall']:.1f} s, events {m['events']}, "
                  f"B_r {m['b_r']:.4f}, alpha {m['alpha']:.3f}", flush=True)
    if "reference" not in results or len(results["reference"]) < 2:
        raise SystemExit("need the reference at two seeds or more")
    shown = [n for n in VARIANTS if n in results]
    cpu = platform.processor() or platform.machine()
    header = (f"Measured {datetime.date.today().isoformat()} on {platform.node()} ({cpu}, "
              f"{os.cpu_count()} cores), 1 MPI rank per run, {args.jobs} run(s) at a time, specimen "
              f"of {Path(args.config).name} (one specimen; breakage seeds "
              f"{', '.join(sorted(results['reference']))} for the reference); wall time = "
              f"compression stage, median over the runs ('alone': rerun one at a time with --retime, "
              f"against the reference rerun the same way); err = (mean - reference mean) / "
              f"reference mean; se = its standard error.")
    write_outputs(table(results, shown), Path(args.out), header)
    print(f"wrote {args.out}/speed-vs-error-table.md, .csv, .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
