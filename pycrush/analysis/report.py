"""Markdown report of one or several analysed runs (tables; figures drawn by plotting)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def headline(a: dict, summary: dict | None = None) -> dict:
    """The headline numbers of one analysed run (keys as in study.h5; names for readers in
    :data:`HEADLINE_NAMES`)."""
    s, at = a["series"], a["attrs"]
    row = dict(alpha=s["alpha"][-1], relative_breakage=s["relative_breakage"][-1],
               p_y_MPa=at.get("p_y_bilinear", np.nan) / 1e6, events=int(at.get("events_total", 0)),
               particles=int(s["particles"][-1]), e_start=s["void_ratio"][0],
               e_final=s["void_ratio"][-1], stress_final_MPa=s["stress_vertical"][-1] / 1e6)
    if summary:
        comp = summary.get("stages", {}).get("compress", {})
        row["wall_time_s"] = comp.get("wall_time", np.nan)
        row["atom_steps_per_s"] = comp.get("atom_steps_per_s", np.nan)
    return row


HEADLINE_NAMES = {
    "alpha": "alpha (final)", "relative_breakage": "B_r (final)", "p_y_MPa": "p_y [MPa]",
    "events": "breakage events", "particles": "particles (final)",
    "e_start": "e (start of loading)", "e_final": "e (final)",
    "stress_final_MPa": "sigma_v final [MPa]", "wall_time_s": "wall time [s]",
    "atom_steps_per_s": "atom-steps per s",
}


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "–" if not np.isfinite(v) else f"{v:.4g}"
    return str(v)


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def write_report(runs: dict, run_dirs: dict, out: Path, figures: list[Path]) -> Path:
    parts = ["# pycrush report", ""]
    heads = {}
    for label, a in runs.items():
        summary_path = Path(run_dirs[label]) / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None
        heads[label] = headline(a, summary)
    keys = list(next(iter(heads.values())).keys())
    parts += ["## Headline numbers (final snapshot)", "",
              _table(["run"] + [HEADLINE_NAMES.get(c, c) for c in keys],
                     [[k] + [h.get(c, "") for c in keys] for k, h in heads.items()]), "",
              "alpha: fractal dimension of N(D > d) = k d^-alpha; B_r: Hardin's relative "
              "breakage; p_y: bilinear yield stress of e-log sigma_v; e: void ratio; "
              "–: not defined (e.g. alpha before any fragment exists).", ""]
    for label, a in runs.items():
        g, e = a["generations"], a["events_per_generation"]
        parts += [f"## {label}: breakage generations at the end", "",
                  _table(["generation", "particles", "particles %", "mass %"],
                         [[int(g["generation"][i]), int(g["number"][i]), g["number_percent"][i],
                           g["mass_percent"][i]] for i in range(len(g["generation"]))]), "",
                  f"Breakage events: {int(e['events'].sum())} in total; per generation of the "
                  f"particle that broke: " + ", ".join(f"{int(gen)}: {int(n)}" for gen, n in
                                                       zip(e["generation"], e["events"])), ""]
        s = a["series"]
        parts += [f"### {label}: evolution", "",
                  _table(["sigma_v [MPa]", "e", "alpha", "B_r", "p [MPa]", "Phi_1 - Phi_3", "Z (mean)", "particles"],
                         [[s["stress_vertical"][k] / 1e6, s["void_ratio"][k], s["alpha"][k],
                           s["relative_breakage"][k], s["p_mean"][k] / 1e6, s["fabric_deviator"][k],
                           s["coordination_mean"][k], int(s["particles"][k])]
                          for k in range(len(s["void_ratio"]))]), ""]
    parts += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures if p.suffix == ".png"]
    path = out / "report.md"
    path.write_text("\n".join(parts) + "\n")
    return path
