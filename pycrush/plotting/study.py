"""Figures of one or several analysed runs (overlaid). Each plot_* draws, never computes."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.fractal import einav_gradation


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _ax(ax, polar=False):
    plt = _plt()
    if ax is None:
        fig = plt.figure(figsize=(5.2, 4.0))
        ax = fig.add_subplot(111, projection="polar" if polar else None)
    return ax.figure, ax


def _finish(ax, xlabel, ylabel, log=False):
    """Axis labels (with units), legend, and no minor tick labels on log axes."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)
    if log:
        from matplotlib.ticker import NullFormatter
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())


def plot_gradation_number(runs, ax=None):
    fig, ax = _ax(ax)
    single = len(runs) == 1
    for label, a in runs.items():
        g, s = a["gradation"], a["series"]
        rows = range(len(g["number_exceeding"])) if single else [len(g["number_exceeding"]) - 1]
        for k in rows:
            n = g["number_exceeding"][k]
            keep = n > 0
            ax.loglog(g["sizes"][keep] * 1e3, n[keep], drawstyle="steps-post",
                      label=f"{s['stress_vertical'][k] / 1e6:.1f} MPa" if single else label)
    _finish(ax, "particle diameter d [mm]", "number of particles N(D > d) [-]", log=True)
    return fig


def plot_gradation_mass(runs, ax=None):
    fig, ax = _ax(ax)
    single = len(runs) == 1
    for label, a in runs.items():
        g, s, at = a["gradation"], a["series"], a["attrs"]
        rows = range(len(g["fraction_finer"])) if single else [len(g["fraction_finer"]) - 1]
        for k in rows:
            ax.semilogx(g["sizes"] * 1e3, 100 * g["fraction_finer"][k],
                        label=f"{s['stress_vertical'][k] / 1e6:.1f} MPa" if single else label)
        alpha = s["alpha"][-1]
        if np.isfinite(alpha):
            dm = g["sizes"][0] / 0.9
            ax.semilogx(g["sizes"] * 1e3, 100 * einav_gradation(g["sizes"], alpha, dm, at["d_max_initial"]),
                        "k--", lw=0.8, label=f"Einav limit, alpha = {alpha:.2f}" + ("" if single else f" ({label})"))
    _finish(ax, "particle diameter d [mm]", "mass finer than d [%]", log=True)
    return fig


def _vs_stress(runs, key, ylabel, scale=1.0, ax=None, logx=True):
    fig, ax = _ax(ax)
    for label, a in runs.items():
        s = a["series"]
        (ax.semilogx if logx else ax.plot)(s["stress_vertical"] / 1e6, s[key] * scale, "o-", ms=3, label=label)
    _finish(ax, "vertical stress sigma_v [MPa]", ylabel, log=True)
    return fig


def plot_fractal_dimension(runs, ax=None):
    return _vs_stress(runs, "alpha", "fractal dimension alpha [-]", ax=ax)


def plot_relative_breakage(runs, ax=None):
    return _vs_stress(runs, "relative_breakage", "relative breakage B_r [-]", ax=ax)


def plot_compression_curve(runs, ax=None):
    fig = _vs_stress(runs, "void_ratio", "void ratio e [-]", ax=ax)
    ax = fig.axes[0]
    for label, a in runs.items():
        py = a["attrs"].get("p_y_bilinear", np.nan)
        if np.isfinite(py):
            ax.axvline(py / 1e6, ls=":", lw=0.8, color="k")
            ax.annotate(f"p_y = {py / 1e6:.1f} MPa", (py / 1e6, ax.get_ylim()[1]), fontsize=7,
                        rotation=90, va="top")
    return fig


def plot_particle_stress(runs, ax=None):
    fig, ax = _ax(ax)
    for label, a in runs.items():
        s = a["series"]
        ax.loglog(s["stress_vertical"] / 1e6, s["p_mean"] / 1e6, "o-", ms=3, label=f"{label}: mean over particles")
        ax.loglog(s["stress_vertical"] / 1e6, s["p_volume_weighted"] / 1e6, "s--", ms=3,
                  label=f"{label}: volume-weighted")
    _finish(ax, "vertical stress sigma_v [MPa]", "average particle stress p [MPa]", log=True)
    return fig


def plot_fabric(runs, ax=None):
    return _vs_stress(runs, "fabric_deviator", "fabric deviator Phi_1 - Phi_3 [-]", ax=ax)


def plot_rose(runs, which="share", ax=None, snapshots=None):
    """Final snapshot of every run; for a single run also the start and the middle (or the
    snapshot indices given)."""
    fig, ax = _ax(ax, polar=True)
    for label, a in runs.items():
        n = len(a["snapshots"])
        chosen = snapshots if snapshots is not None else (
            sorted({0, n // 2, n - 1}) if len(runs) == 1 else [n - 1])
        for k in chosen:
            snap = a["snapshots"][k]
            th = snap["rose_theta"]
            val = snap["rose_share"] if which == "share" else snap["rose_mean_force"]
            stress = a["series"]["stress_vertical"][k] / 1e6
            ax.plot(np.r_[th, th[0]], np.r_[val, val[0]],
                    label=f"{label}, {stress:.1f} MPa" if len(runs) > 1 or len(chosen) > 1 else label)
    ax.set_title("contact normals (share of contacts)" if which == "share"
                 else "mean normal contact force [N]", fontsize=9)
    ax.text(0.0, -0.12, "normals projected on the vertical x-z plane (90 deg = up)",
            transform=ax.transAxes, fontsize=7)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_force_pdf(runs, ax=None):
    fig, ax = _ax(ax)
    for label, a in runs.items():
        snap = a["snapshots"][-1]
        x, p = snap["force_pdf_x"], snap["force_pdf"]
        ax.semilogy(x[p > 0], p[p > 0], ".-", label=label)
    _finish(ax, "normalised normal contact force f_n / <f_n> [-]", "probability density [-] (bin 0.05)")
    return fig


def plot_coordination_pdf(runs, ax=None):
    fig, ax = _ax(ax)
    width = 0.8 / max(len(runs), 1)
    for i, (label, a) in enumerate(runs.items()):
        snap = a["snapshots"][-1]
        ax.bar(snap["coordination"] + i * width, snap["coordination_pdf"], width=width, label=label)
    _finish(ax, "coordination number Z (particle contacts) [-]", "probability [-]")
    return fig


FIGURES = {
    "gradation_number": plot_gradation_number,
    "gradation_mass": plot_gradation_mass,
    "fractal_dimension": plot_fractal_dimension,
    "relative_breakage": plot_relative_breakage,
    "compression_curve": plot_compression_curve,
    "particle_stress": plot_particle_stress,
    "fabric": plot_fabric,
    "rose_normals": lambda runs, ax=None: plot_rose(runs, "share", ax),
    "rose_force": lambda runs, ax=None: plot_rose(runs, "force", ax),
    "force_pdf": plot_force_pdf,
    "coordination_pdf": plot_coordination_pdf,
}


def write_figures(runs: dict, out: Path) -> list[Path]:
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fn in FIGURES.items():
        fig = fn(runs)
        fig.tight_layout()
        for ext in ("png", "pdf"):
            path = out / f"{name}.{ext}"
            fig.savefig(path, dpi=130)
            written.append(path)
        plt.close(fig)
    return written
