"""Figures of a study: each variant's ensemble mean with a band of +- one standard error."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .study import _ax, _finish, save_figures

CURVES = {
    "relative_breakage": ("relative_breakage", "relative breakage B_r [-]", 1.0),
    "fractal_dimension": ("alpha", "fractal dimension alpha [-]", 1.0),
    "particle_stress": ("p_mean", "average particle stress p [MPa]", 1e-6),
    "fabric": ("fabric_deviator", "fabric deviator Phi_1 - Phi_3 [-]", 1.0),
    # against the axial strain, as the paper draws B_r and the particle stress
    "relative_breakage_strain": ("relative_breakage", "relative breakage B_r [-]", 1.0, "strain"),
    "particle_stress_strain": ("p_mean", "average particle stress p [MPa]", 1e-6, "strain"),
}


def _band(key, ylabel, scale, x_key="stress_vertical"):
    def plot(ensembles, ax=None):
        fig, ax = _ax(ax)
        for variant, e in ensembles.items():
            if x_key == "strain":
                x = 100 * e["strain"][0]
            else:
                x = e["stress_vertical"][0] / 1e6
            m, se = e[key][0] * scale, e[key][1] * scale
            ok = (x > 0) & np.isfinite(m)
            line, = ax.plot(x[ok], m[ok], "o-", ms=3, label=f"{variant} (n = {e['runs']})")
            if np.any(np.isfinite(se[ok])):
                ax.fill_between(x[ok], (m - se)[ok], (m + se)[ok], color=line.get_color(), alpha=0.25, lw=0)
        ax.set_title("ensemble mean, band +- 1 standard error", fontsize=9)
        if x_key == "strain":
            _finish(ax, "axial strain [%] (ensemble mean)", ylabel)
        else:
            ax.set_xscale("log")
            _finish(ax, "vertical stress sigma_v [MPa] (ensemble mean)", ylabel, logx=True)
        return fig
    return plot


def plot_compression_curve(ensembles, ax=None):
    """e-log sigma_v as the paper draws it: per variant a line through the mean of the dense
    compression records (mean sigma_v at each row's void ratio, band +- one standard error
    of sigma_v), markers at the snapshots' means; variants without a record: the snapshot
    band of the other curves."""
    fig, ax = _ax(ax)
    for variant, e in ensembles.items():
        rec = e.get("record") or {}
        label = f"{variant} (n = {e['runs']})"
        if not rec:
            x, m, se = e["stress_vertical"][0] / 1e6, e["void_ratio"][0], e["void_ratio"][1]
            ok = (x > 0) & np.isfinite(m)
            line, = ax.plot(x[ok], m[ok], "o-", ms=3, label=label)
            if np.any(np.isfinite(se[ok])):
                ax.fill_between(x[ok], (m - se)[ok], (m + se)[ok], color=line.get_color(),
                                alpha=0.25, lw=0)
            continue
        (sm, sse), (em, _) = rec["stress_vertical"], rec["void_ratio"]
        ok = (sm > 0) & np.isfinite(em)
        line, = ax.plot(sm[ok] / 1e6, em[ok], "-", lw=1.3, label=label)
        if np.any(np.isfinite(sse[ok])):
            lo = np.maximum(sm - sse, sm * 1e-3)      # a log axis: keep the band's left edge > 0
            ax.fill_betweenx(em[ok], lo[ok] / 1e6, (sm + sse)[ok] / 1e6, color=line.get_color(),
                             alpha=0.25, lw=0)
        x, m = e["stress_vertical"][0] / 1e6, e["void_ratio"][0]
        snap = (x > 0) & np.isfinite(m)
        ax.plot(x[snap], m[snap], "o", ms=3.5, color=line.get_color())
    ax.set_title("ensemble mean (dense record), band +- 1 standard error of sigma_v", fontsize=9)
    ax.set_xscale("log")
    _finish(ax, "vertical stress sigma_v [MPa] (ensemble mean)", "void ratio e [-]", logx=True)
    return fig


FIGURES = {name: _band(*spec) for name, spec in CURVES.items()}
FIGURES["compression_curve"] = plot_compression_curve


def write_figures(ensembles: dict, out: Path) -> list[Path]:
    return save_figures(FIGURES, ensembles, out)
