"""Weibull plot of single-grain crushing runs: ln ln(1/P_s) against ln sigma. Draws only."""
from __future__ import annotations

import numpy as np

from ..analysis.weibull import survival_points, weibull_axes
from .study import _ax, _finish, save_figures


def plot_weibull(runs, ax=None):
    """Per run: each broken grain's characteristic stress sigma = F / d^2 brought to the
    reference size d0 by the fitted size effect, sigma (d0/d)^b, at its Hazen survival
    probability; the fitted line ln ln(1/P_s) = m (ln sigma - ln sigma_0)."""
    fig, ax = _ax(ax, size=(5.8, 4.4))
    for label, a in runs.items():
        g, at = a["grains"], a["attrs"]
        ok = g["broken"] == 1
        b = at["weibull_size_exponent"] if np.isfinite(at["weibull_size_exponent"]) else 0.0
        s = g["characteristic_stress"][ok] * (at["weibull_d0"] / g["diameter"][ok]) ** b
        x, y = weibull_axes(*survival_points(s))
        # ln sigma on a log axis of sigma in MPa: the same straight line, readable ticks
        pts, = ax.semilogx(np.exp(x) / 1e6, y, "o", ms=3.5, label=f"{label}: {int(ok.sum())} grains")
        m, s0 = at["weibull_modulus"], at["weibull_scale"]
        xs = np.linspace(x.min() - 0.2, x.max() + 0.2, 50)
        ax.semilogx(np.exp(xs) / 1e6, m * (xs - np.log(s0)), "-", color=pts.get_color(), lw=1,
                label=f"fit: m = {m:.2f} [{at['weibull_modulus_lo']:.2f}, {at['weibull_modulus_hi']:.2f}], "
                      f"sigma_0 = {s0 / 1e6:.3g} MPa at d0 = {at['weibull_d0'] * 1e3:g} mm")
    ax.set_title(f"survival probability on Weibull axes ({100 * next(iter(runs.values()))['attrs']['weibull_confidence']:.0f} % intervals)",
                 fontsize=9)
    _finish(ax, "sigma (d0/d)^b [MPa], sigma = F / d^2 (log scale)", "ln ln(1 / P_s) [-]", logx=True)
    return fig


def plot_size_effect(runs, ax=None):
    """Characteristic stress against diameter (log-log) with the fitted sigma_0 (d/d0)^b."""
    fig, ax = _ax(ax, size=(5.8, 4.4))
    for label, a in runs.items():
        g, at = a["grains"], a["attrs"]
        ok = g["broken"] == 1
        pts, = ax.loglog(g["diameter"][ok] * 1e3, g["characteristic_stress"][ok] / 1e6, "o", ms=3.5,
                         label=label)
        d = np.geomspace(g["diameter"][ok].min(), g["diameter"][ok].max(), 20)
        b = at["weibull_size_exponent"]
        if np.isfinite(b):
            from scipy.special import gamma
            mean = at["weibull_scale"] * (d / at["weibull_d0"]) ** b * gamma(1 + 1 / at["weibull_modulus"])
            ax.loglog(d * 1e3, mean / 1e6, "-", color=pts.get_color(), lw=1,
                      label=f"fitted mean: b = {b:.2f} [{at['weibull_size_exponent_lo']:.2f}, "
                            f"{at['weibull_size_exponent_hi']:.2f}]")
    _finish(ax, "grain diameter d [mm]", "characteristic stress F / d^2 [MPa]", logx=True, logy=True)
    return fig


FIGURES = {"weibull": plot_weibull, "size_effect": plot_size_effect}


def write_figures(runs: dict, out) -> list:
    return save_figures(FIGURES, runs, out)
