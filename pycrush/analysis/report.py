"""Markdown report of one or several analysed runs (tables; figures drawn by plotting)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def yield_stress_of(a: dict) -> float:
    """The yield stress p_y [Pa] the report uses (analysis.h5 attr ``p_y``: from the dense
    record where the run has one); an analysis written before it existed: the snapshots'."""
    at = a["attrs"]
    return float(at.get("p_y", at.get("p_y_bilinear", np.nan)))


def headline(a: dict, summary: dict | None = None) -> dict:
    """The headline numbers of one analysed run (keys as in study.h5; names for readers in
    :data:`HEADLINE_NAMES`)."""
    s, at = a["series"], a["attrs"]
    row = dict(alpha=s["alpha"][-1], alpha_r2=s["alpha_r2"][-1], alpha_points=int(s["alpha_points"][-1]),
               alpha_range_mm=f"{1e3 * s['alpha_d_lo'][-1]:.3g}-{1e3 * s['alpha_d_hi'][-1]:.3g}",
               relative_breakage=s["relative_breakage"][-1],
               p_y_MPa=yield_stress_of(a) / 1e6, events=int(at.get("events_total", 0)),
               particles=int(s["particles"][-1]), e_start=s["void_ratio"][0],
               e_final=s["void_ratio"][-1], stress_final_MPa=s["stress_vertical"][-1] / 1e6)
    row.update(claim_numbers(a))
    if summary:
        comp = summary.get("stages", {}).get("compress", {})
        row["wall_time_s"] = comp.get("wall_time", np.nan)
        row["atom_steps_per_s"] = comp.get("atom_steps_per_s", np.nan)
        # particles shot through a wall and put back inside (pycrush/run/containment.py)
        row["returned"] = int(summary.get("returned", 0))
    return row


def claim_numbers(a: dict) -> dict:
    """What the paper's comparisons of fragment configurations are about, from one run:
    compressibility C_c and the mean particle stress after yield, the onset stress, and at
    the last snapshot the fabric anisotropy Phi_1 - Phi_3, the particle-particle contacts,
    their mean normal force, the mean and most frequent coordination number and the highest
    generation."""
    from .compression import compression_index
    s, at = a["series"], a["attrs"]
    p_y = yield_stress_of(a)
    loading = np.arange(len(s["stress_vertical"])) > 0
    after = loading & (s["stress_vertical"] > p_y) if np.isfinite(p_y) else np.zeros(len(loading), bool)
    last = {k: (s[k][-1] if k in s and len(s[k]) else np.nan)
            for k in ("fabric_deviator", "contacts", "normal_force_mean", "coordination_mean",
                      "coordination_mode", "generation_max", "alpha_crushable", "alpha_crushable_r2",
                      "rattler_share", "coordination_mode_crushable", "generation_mean",
                      "size_reduction")}
    return dict(compression_index=compression_index(s["stress_vertical"][loading],
                                                    s["void_ratio"][loading], p_y),
                p_mean_after_yield_MPa=float(np.mean(s["p_mean"][after]) / 1e6) if after.any() else np.nan,
                onset_stress_MPa=at.get("onset_stress", np.nan) / 1e6,
                anisotropy_final=last["fabric_deviator"], contacts_final=last["contacts"],
                normal_force_mean_N=last["normal_force_mean"],
                coordination_final=last["coordination_mean"],
                coordination_peak=last["coordination_mode"], generation_max=last["generation_max"],
                # the same at the sizes that can still break (the comminution limit and up):
                # what the pieces below it, piled up unbroken, do to alpha and to the PDF's peak
                alpha_crushable=last["alpha_crushable"], alpha_crushable_r2=last["alpha_crushable_r2"],
                rattler_share_final=last["rattler_share"],
                coordination_peak_crushable=last["coordination_mode_crushable"],
                # B_r = G <Delta> / B_p0 (analysis/breakage_index.py): how often, how much
                generation_mean_final=last["generation_mean"],
                size_reduction_final=last["size_reduction"])


HEADLINE_NAMES = {
    "alpha": "alpha (final)", "alpha_r2": "alpha r2", "alpha_points": "alpha points",
    "alpha_range_mm": "alpha fit range [mm]", "relative_breakage": "B_r (final)", "p_y_MPa": "p_y [MPa]",
    "events": "breakage events", "particles": "particles (final)",
    "e_start": "e (start of loading)", "e_final": "e (final)",
    "stress_final_MPa": "sigma_v final [MPa]", "wall_time_s": "wall time [s]",
    "atom_steps_per_s": "atom-steps per s", "returned": "particles put back inside",
    "compression_index": "C_c after yield", "p_mean_after_yield_MPa": "mean particle stress after yield [MPa]",
    "onset_stress_MPa": "onset of crushing [MPa]", "anisotropy_final": "Phi_1 - Phi_3 (final)",
    "contacts_final": "contacts (final)", "normal_force_mean_N": "mean f_n (final) [N]",
    "coordination_final": "mean Z (final)", "coordination_peak": "PDF peak of Z (final)",
    "generation_max": "highest generation",
    "alpha_crushable": "alpha of the crushable sizes (d >= comminution limit)",
    "alpha_crushable_r2": "its r2", "rattler_share_final": "share of particles without contact (final)",
    "coordination_peak_crushable": "PDF peak of Z, crushable sizes (final)",
    "generation_mean_final": "mass-weighted mean generation G (final)",
    "size_reduction_final": "decades of size per breakage, B_t / G (final)",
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
    mechanics = list(claim_numbers(next(iter(runs.values()))).keys())
    keys = [k for k in next(iter(heads.values())).keys() if k not in mechanics]
    parts += ["## Headline numbers (final snapshot)", "",
              _table(["run"] + [HEADLINE_NAMES.get(c, c) for c in keys],
                     [[k] + [h.get(c, "") for c in keys] for k, h in heads.items()]), "",
              "## Compressibility, fabric and contacts", "",
              _table(["run"] + [HEADLINE_NAMES.get(c, c) for c in mechanics],
                     [[k] + [h.get(c, "") for c in mechanics] for k, h in heads.items()]), "",
              f"alpha: fractal dimension of N(D > d) = k d^-alpha (fit: "
              f"{next(iter(runs.values()))['attrs'].get('alpha_fit', 'paper')}, see "
              f"pycrush/analysis/fractal.py); sizes are of the particles' masses; B_r: Hardin's relative "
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


def predicted_weibull(b, d0: float) -> tuple[float, float, float]:
    """(m, sigma_0 at d0 [Pa], b) that F / d^2 must show when each grain's strength is drawn
    from a Weibull law of modulus m_s whose mean follows the size law (docs/single-grain.md):
    F_lim = (9 pi^3/16) sigma^3 R^2 / E*^2 with R = d/2, so F / d^2 ~ sigma^3 is Weibull with
    modulus m_s / 3, scale (9 pi^3/64) lambda(d)^3 / E*^2, lambda(d) = sigma_lim0 (d/d0)^(-3/m_s)
    / Gamma(1 + 1/m_s), and size exponent -9 / m_s."""
    from scipy.special import gamma

    from ..breakage.criterion import limit_force
    from ..mechanics import effective_modulus
    m = b.weibull_modulus
    lam = b.strength * (d0 / b.reference_diameter) ** (-3 / m) / gamma(1 + 1 / m)
    e_star = effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio)
    return m / 3, float(limit_force(lam, d0 / 2, e_star) / d0 ** 2), -9 / m


def write_grain_report(runs: dict, configs: dict, out: Path, figures: list[Path]) -> Path:
    """report.md of single-grain runs: the Weibull fit of each (with its confidence
    intervals), what the configuration predicts, and the table of grains."""
    parts = ["# pycrush report: single-grain crushing", ""]
    rows = []
    for label, a in runs.items():
        at = a["attrs"]
        ci = lambda k: f"{_fmt(at[f'weibull_{k}'])} [{_fmt(at[f'weibull_{k}_lo'])}, {_fmt(at[f'weibull_{k}_hi'])}]"  # noqa: E731
        b = configs[label].breakage if configs.get(label) else None
        predicted = predicted_weibull(b, at["weibull_d0"]) \
            if b is not None and b.strength_distribution == "weibull" else (np.nan,) * 3
        rows.append([label, int(at["grains"]), int(at["broken"]), ci("modulus"), predicted[0],
                     f"{at['weibull_scale'] / 1e6:.4g} [{at['weibull_scale_lo'] / 1e6:.4g}, "
                     f"{at['weibull_scale_hi'] / 1e6:.4g}]", predicted[1] / 1e6,
                     ci("size_exponent"), predicted[2]])
    conf = 100 * next(iter(runs.values()))["attrs"]["weibull_confidence"]
    parts += [f"## Weibull fit of F / d^2 (maximum likelihood, {conf:.0f} % intervals)", "",
              _table(["run", "grains", "broken", "modulus m", "m predicted", "sigma_0 [MPa]",
                      "sigma_0 predicted", "size exponent b", "b predicted"], rows), "",
              "sigma_0 at the reference diameter d0 of [breakage]; b: sigma_0(d) = sigma_0 (d/d0)^b. "
              "Predicted from the criterion with per-grain Weibull strengths of modulus m_s "
              "(docs/single-grain.md): m = m_s / 3, b = -9 / m_s.", ""]
    for label, a in runs.items():
        g = a["grains"]
        parts += [f"## {label}: grains", "",
                  _table(["grain", "d [mm]", "strength [MPa]", "broke", "F [N]", "F_lim [N]",
                          "F / d^2 [MPa]", "plate travel [mm]"],
                         [[int(g["grain"][i]), g["diameter"][i] * 1e3, g["strength"][i] / 1e6,
                           "yes" if g["broken"][i] else "no", g["force"][i], g["force_limit"][i],
                           g["characteristic_stress"][i] / 1e6, g["displacement"][i] * 1e3]
                          for i in range(len(g["grain"]))]), ""]
    parts += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures if p.suffix == ".png"]
    path = out / "report.md"
    path.write_text("\n".join(parts) + "\n")
    return path
