"""Is the default converged? Halve and double each numerical parameter, as ensembles.

    .venv/bin/python benchmarks/convergence.py [CONFIG] [--seeds 3] [--jobs 2] [--out DIR]

From the default configuration, one variant per parameter and factor: the fragment ramp
duration (concurrent expansion), or the growth increments, relaxation tolerance and time
limit (quasi_static), or the hold's ramp steps, halt tolerance, speed guard, step cap and
growth per run (static_solve, the default); then the breakage check interval and the
time-step safety factor, each x 0.5 and x 2; the static solve's ramp x 0.25; holds that move
only the breaking grains' region (``hold_region_radii`` 1, 2, 4, 8); loading mass scaling
(``[numerics].mass_scaling_fraction`` 1: up to the smallest grain's diameter; with the loading
masses following the contacts' stiffness, the default, and of size alone), alone and with the
quarter ramp (``--only`` runs some of them). Every variant is an
ensemble over breakage seeds on the same prepared specimen. For B_r, alpha, the number of
events, p_y and the e-log sigma curve (log10 sigma_v at the same void ratio, averaged over
the loading snapshots per run; the largest difference at one snapshot is shown too, but being
the largest of many it is not starred) the table
gives the change of the ensemble mean against the default, its standard error and Welch's
p (the study reports' test); a parameter is converged when no change is resolved at 95 %
(and the standard errors are below the effect one wants to rule out: say which).
Writes convergence.json and, with --doc NAME, docs/convergence-<NAME>.md (the table, with date
and machine) and docs/convergence-<NAME>.png (mean e-log sigma and B_r curves of every variant).
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from ensemble import (load_base, curve_difference, difference, fmt, run_variants, summarize,
                      welch_difference)

KEYS = ("B_r", "alpha", "events", "p_y_MPa")


def expansion_of(base: dict) -> str:
    from pycrush.config import SECTIONS
    default = SECTIONS["breakage"].__dataclass_fields__["expansion"].default
    return base.get("breakage", {}).get("expansion", default)


def lammps_version() -> str:
    from importlib.metadata import version
    try:
        return version("lammps")
    except Exception:                      # noqa: BLE001 - only a label
        return "?"


def variants_for(base: dict) -> dict:
    """The default, and each numerical parameter x 0.5 and x 2: the ramp (concurrent), the
    growth increments, relaxation tolerance and time limit (quasi_static), or the ramp, the
    halt tolerance, the speed guard and the step cap (static_solve); then the check interval
    and the time-step safety factor."""
    expansion = expansion_of(base)
    v = {"default": {}}
    for factor, tag in ((0.5, "half"), (2.0, "double")):
        if expansion == "quasi_static":
            v[f"increments_{tag}"] = {"breakage": {"expansion_increments": f"x{factor}"}}
            v[f"relax_{tag}"] = {"breakage": {"relax_tolerance": f"x{factor}"}}
            # most holds end on the time limit, not the tolerance: vary both
            v[f"relax_max_{tag}"] = {"breakage": {"relax_max_s": f"x{factor}"}}
        elif expansion == "static_solve":
            v[f"ramp_{tag}"] = {"breakage": {"hold_ramp_steps": f"x{factor}"}}
            v[f"tolerance_{tag}"] = {"breakage": {"hold_tolerance": f"x{factor}"}}
            v[f"speed_{tag}"] = {"breakage": {"hold_speed_m_s": f"x{factor}"}}
            v[f"cap_{tag}"] = {"breakage": {"hold_max_steps": f"x{factor}"}}
            # the growth of one run of a hold's ramp: also how often particles are checked
            # while fragments grow (a check follows every run)
            v[f"growth_run_{tag}"] = {"breakage": {"hold_growth_per_run": f"x{factor}"}}
        else:
            v[f"ramp_{tag}"] = {"breakage": {"ramp_duration_s": f"x{factor}"}}
        v[f"check_{tag}"] = {"breakage": {"check_interval_s": f"x{factor}"}}
        v[f"timestep_{tag}"] = {"numerics": {"timestep_safety": f"x{factor}"}}
    if expansion == "static_solve":
        v["ramp_quarter"] = {"breakage": {"hold_ramp_steps": "x0.25"}}
        # the hold's masses of size alone, as before 2026-12-17 (no stiffness bound)
        v["stability_off"] = {"breakage": {"hold_stable_omega_dt": 0.0}}
        # the ease_out growth profile at the default ramp and at half of it (measured
        # 2026-12-20: at 500 steps it crushes more than linear; docs/convergence-static_solve.md)
        v["ease_out"] = {"breakage": {"hold_ramp_profile": "ease_out"}}
        # the half ramp where breakage is as intense as at the paper's scale (quartz's
        # modulus in A_F: about 550 events on the small specimen, B_r 0.13, against 214 and
        # 0.07 at the calibrated default); compare quartz_ramp_half with quartz
        v["quartz"] = {"breakage": {"grain_youngs_modulus_gpa": 94.5}}
        v["quartz_ramp_half"] = {"breakage": {"grain_youngs_modulus_gpa": 94.5,
                                              "hold_ramp_steps": "x0.5"}}
        v["ease_out_ramp_half"] = {"breakage": {"hold_ramp_profile": "ease_out",
                                                "hold_ramp_steps": "x0.5"}}
        # the hold at twice the original grains' step (hold_timestep_factor, the masses
        # following the contacts' stiffness keep it stable), with the ramp as it is in steps
        # (so twice as long in time) and with half of it (the same time as the default's)
        v["hold_step_double"] = {"breakage": {"hold_timestep_factor": 2.0}}
        v["hold_step_half"] = {"breakage": {"hold_timestep_factor": 0.5}}
        v["hold_step_quarter"] = {"breakage": {"hold_timestep_factor": 0.25}}
        # the step apart from the ramp's duration: at a quarter of the step with four times
        # the ramp's steps, the ramp lasts as long as the default's
        v["hold_step_quarter_ramp_x4"] = {"breakage": {"hold_timestep_factor": 0.25,
                                                       "hold_ramp_steps": "x4"}}
        v["hold_step_x1.5"] = {"breakage": {"hold_timestep_factor": 1.5}}
        v["hold_step_double_ramp_half"] = {"breakage": {"hold_timestep_factor": 2.0,
                                                        "hold_ramp_steps": "x0.5"}}
        # holds that move only the breaking grains' region, k parent radii beyond each
        # parent's surface (off, 0, by default: docs/breakage.md, expansion stage 5); the
        # smaller k, the cheaper the hold and the more of the far field left unrelaxed
        for k in (1, 2, 4, 8):
            v[f"region_{k}"] = {"breakage": {"hold_region_radii": float(k)}}
    # loading mass scaling at its largest allowed diameter (the smallest original grain: no
    # fragment then sets a smaller step than the specimen before breakage), alone and with
    # the quarter ramp (together the candidate faster default)
    # the code of 2026-12-18 (fragments clear of their neighbours) at quartz's modulus, the
    # default before the calibration: against default ensembles run before that day (and
    # mass scaling with it, against neighbour_clearance)
    v["neighbour_clearance"] = {"breakage": {"grain_youngs_modulus_gpa": 94.5}}
    v["mass_scaling_clear"] = {"numerics": {"mass_scaling_fraction": 1.0},
                               "breakage": {"grain_youngs_modulus_gpa": 94.5}}
    # f = 1 is the default since 2026-12-19 (docs/mass-scaling.md): mass_scaling now equals
    # the default, and mass_scaling_off (true masses while loading) is the comparison
    v["mass_scaling"] = {"numerics": {"mass_scaling_fraction": 1.0}}
    v["mass_scaling_off"] = {"numerics": {"mass_scaling_fraction": 0.0}}
    # half the diameter: pieces less heavy (a quarter of the mass factor), a smaller step
    v["mass_scaling_half"] = {"numerics": {"mass_scaling_fraction": 0.5}}
    # the same with the loading masses of size alone, as before 2026-12-17 (fifth session)
    v["mass_scaling_plain"] = {"numerics": {"mass_scaling_fraction": 1.0,
                                            "loading_stable_omega_dt": 0.0}}
    if expansion == "static_solve":
        v["ramp_quarter_mass_scaling"] = {"numerics": {"mass_scaling_fraction": 1.0},
                                          "breakage": {"hold_ramp_steps": "x0.25"}}
    return v


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default="inputs/small.toml")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--configuration", type=int, default=None,
                   help="fragments per breakage (a study file: its first value otherwise)")
    p.add_argument("--expansion", choices=("concurrent", "quasi_static", "static_solve"), default=None,
                   help="[breakage].expansion of the default (else the file's)")
    p.add_argument("--reference-seeds", type=int, default=None,
                   help="seeds of the default (the reference; default: --seeds)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default=None)
    p.add_argument("--only", nargs="*", help="run only these variants")
    p.add_argument("--doc", metavar="NAME", help="write docs/convergence-<NAME>.md and .png")
    args = p.parse_args(argv)
    base = load_base(args.config, args.configuration, getattr(args, "expansion", None))
    base.setdefault("breakage", {})["enabled"] = True
    variants = variants_for(base)
    if args.only:
        variants = {k: v for k, v in variants.items() if k in args.only or k == "default"}
    work = Path(args.out or tempfile.mkdtemp(prefix="pycrush-convergence-"))
    seeds = {name: args.seeds for name in variants}
    seeds["default"] = args.reference_seeds or args.seeds
    results = run_variants(base, variants, seeds, work, args.jobs)
    ref = summarize(results, "default")
    header = (f"Convergence of {args.config}: ensembles of {args.seeds} breakage seeds on one "
              f"specimen (the default: {seeds['default']}), measured {datetime.date.today()} on {platform.node()} "
              f"({platform.machine()}, {os.cpu_count()} cores), lammps {lammps_version()}, "
              f"expansion = {expansion_of(base)}. Change of the ensemble mean against the "
              f"default, ± its standard error, and Welch's two-sided p; * marks a change "
              f"resolved at 95 % (p < 0.05), which with {args.seeds} seeds a side needs about "
              f"{t_critical(args.seeds):.2g} standard errors.")
    steps = {name: step_counts(work, name, seeds[name]) for name in variants}
    lines = [header, "", "| variant | runs | " + " | ".join(f"Δ {k}" for k in KEYS) +
             " | Δ mean log10 σ_v at same e | largest Δlog10 σ_v at one snapshot | "
             "steps held / loading [k] | wall time [s] |",
             "|---|---|" + "---|" * (len(KEYS) + 4)]
    lines.append(f"| default (absolute) | {ref['runs']} | " +
                 " | ".join(fmt(*ref[k]) for k in KEYS) + " | " + fmt(*ref["log_stress_mean"][:2]) +
                 " | – | " + steps["default"] + " | " + fmt(*ref["wall_time"]) + " |")
    out = {}
    for name in variants:
        if name == "default":
            continue
        s = summarize(results, name)
        cells = []
        out[name] = {}
        for k in KEYS:
            d, se, pv = welch_difference(ref, s, k)
            out[name][k] = (d, se, pv)
            cells.append(cell(d, se, pv))
        d, se, pv = welch_difference(ref, s, "log_stress_mean")
        out[name]["log_stress_mean"] = (d, se, pv)
        cells.append(cell(d, se, pv))
        d, se = curve_difference(ref, s)
        out[name]["log_stress_curve_largest"] = (d, se)
        cells.append(fmt(d, se))
        lines.append(f"| {name} | {s['runs']} | " + " | ".join(cells) + " | " + steps[name] + " | " +
                     fmt(*s["wall_time"]) + " |")
    text = "\n".join(lines)
    print(text)
    (work / "convergence.json").write_text(json.dumps(dict(config=args.config, seeds=args.seeds,
                                                           differences=out), indent=1, default=float))
    if args.doc:
        Path(f"docs/convergence-{args.doc}.md").write_text(text + "\n")
        plot(results, variants, Path(f"docs/convergence-{args.doc}.png"), base)
    return 0


def t_critical(seeds: int) -> float:
    """Two-sided 95 % Student's t for two equal ensembles of equal scatter."""
    from scipy import stats
    return float(stats.t.ppf(0.975, max(1, 2 * seeds - 2)))


def cell(d: float, se: float, p: float) -> str:
    """A difference, its standard error and Welch's p; * where resolved at 95 %."""
    if not np.isfinite(p):
        return fmt(d, se)
    return f"{fmt(d, se)}, p {p:.2g}" + ("*" if p < 0.05 else "")


def step_counts(work: Path, name: str, seeds: int) -> str:
    """Mean steps held and loading of a variant's runs, in thousands (hold.py counts them)."""
    from hold import hold_metrics
    rows = [hold_metrics(work / f"{name}_{s}") for s in range(1, seeds + 1)
            if (work / f"{name}_{s}" / "results.h5").is_file()]
    if not rows:
        return "–"
    return (f"{np.mean([r['held_steps'] for r in rows]) / 1e3:.0f} / "
            f"{np.mean([r['loading_steps'] for r in rows]) / 1e3:.0f}")


def plot(results, variants, path: Path, base: dict) -> None:
    """Left: each variant's change of the ensemble mean of B_r, alpha and events, in % of the
    default, with +- 2 standard errors. Right: the mean vertical stress against the plates'
    displacement (the e-log sigma curve at the same e) of every variant."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pycrush.plotting.study import _log_ticks
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.4))
    ref = summarize(results, "default")
    others = [n for n in variants if n != "default"]
    keys = (("B_r", "B_r"), ("alpha", "alpha"), ("events", "events"))
    width = 0.8 / len(keys)
    for j, (key, label) in enumerate(keys):
        d = [difference(ref, summarize(results, n), key) for n in others]
        m = np.array([100 * x[0] / ref[key][0] for x in d])
        e = np.array([200 * x[1] / ref[key][0] for x in d])
        ax0.errorbar(np.arange(len(others)) + (j - 1) * width, m, yerr=e, fmt="o", capsize=3,
                     label=label)
    ax0.axhline(0, color="k", lw=0.8)
    ax0.set_xticks(np.arange(len(others)), others, rotation=30, ha="right", fontsize=8)
    ax0.set_ylabel("change of the ensemble mean [% of the default]\n(bars: ± 2 standard errors)")
    ax0.legend(fontsize=8)
    interval = base.get("compression", {}).get("snapshot_interval_mm", 0.375)
    lo, hi = np.inf, 0.0
    for name in variants:
        rows = [r for (n, _), r in results.items() if n == name and "failed" not in r]
        if not rows:
            continue
        s = np.mean([r["stress_curve"] for r in rows], axis=0)
        x = interval * np.arange(len(s))
        style = dict(lw=2.4, color="k") if name == "default" else dict(lw=1)
        ax1.semilogy(x, s, label=name, **style)
        lo, hi = min(lo, s[s > 0].min()), max(hi, s.max())
    _log_ticks(ax1.yaxis, lo, hi)
    ax1.set_xlabel("plates' displacement [mm]")
    ax1.set_ylabel("vertical stress [MPa] (ensemble mean)")
    ax1.legend(fontsize=7)
    fig.suptitle(f"{expansion_of(base)} expansion: halved and doubled numerical parameters", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    raise SystemExit(main())
