"""Figures of a study: each variant's ensemble mean with a band of +- one standard error."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .study import _ax, _finish, save_figures

CURVES = {
    "compression_curve": ("void_ratio", "void ratio e [-]", 1.0),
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


FIGURES = {name: _band(*spec) for name, spec in CURVES.items()}


def write_figures(ensembles: dict, out: Path) -> list[Path]:
    return save_figures(FIGURES, ensembles, out)
