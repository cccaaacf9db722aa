"""Figures of one or several analysed runs (overlaid). Each plot_* draws, never computes.

Conventions, so that every figure reads at a glance:
- one run: every snapshot drawn, coloured by its vertical stress on a sequential colour map,
  with a colour bar; several runs: one colour per run, final snapshot;
- log axes labelled at every decade, and at 2 and 5 in between where an axis spans less
  than two decades (a plot with no tick label on an axis is never drawn);
- the figure says which snapshot a distribution shows.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.fractal import EINAV_ULTIMATE_ALPHA, einav_gradation
from ..analysis.report import yield_stress_of

STRESS_CMAP = "plasma"
STRESS_CMAP_RANGE = (0.0, 0.85)   # plasma without its palest yellow, which vanishes on white


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _ax(ax, polar=False, size=(5.4, 4.0)):
    plt = _plt()
    if ax is None:
        fig = plt.figure(figsize=size)
        ax = fig.add_subplot(111, projection="polar" if polar else None)
    return ax.figure, ax


def _log_ticks(axis, lo: float, hi: float) -> None:
    """Labels at every decade; with less than two decades also at 2 and 5 x 10^k."""
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator, NullFormatter
    span = np.log10(hi / lo) if lo > 0 and hi > lo else 0.0
    axis.set_major_locator(LogLocator(base=10, subs=(1.0,) if span >= 2 else (1.0, 2.0, 5.0)))
    axis.set_major_formatter(_plain_log_formatter() if span < 4 else LogFormatterSciNotation())
    axis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10) * 1.0))
    axis.set_minor_formatter(NullFormatter())


def _plain_log_formatter():
    from matplotlib.ticker import FuncFormatter
    return FuncFormatter(lambda v, _: f"{v:g}")


def _finish(ax, xlabel, ylabel, logx=False, logy=False, legend=True):
    """Axis labels (with units), log tick labels, legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if logx:
        _log_ticks(ax.xaxis, *sorted(ax.get_xlim()))
    if logy:
        _log_ticks(ax.yaxis, *sorted(ax.get_ylim()))
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def _stress_colours(stress, ax):
    """Colours of snapshots by vertical stress (log scale) and the colour bar that reads them."""
    plt = _plt()
    from matplotlib.colors import LogNorm
    s = np.asarray(stress, float) / 1e6
    positive = s[s > 0]
    lo, hi = (positive.min(), positive.max()) if len(positive) else (1e-3, 1.0)
    norm = LogNorm(vmin=lo, vmax=max(hi, lo * 1.0001))
    from matplotlib.colors import ListedColormap
    cmap = ListedColormap(plt.get_cmap(STRESS_CMAP)(np.linspace(*STRESS_CMAP_RANGE, 256)))
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    bar = ax.figure.colorbar(sm, ax=ax, pad=0.02)
    bar.set_label("vertical stress sigma_v [MPa]")
    return [cmap(norm(max(v, lo))) for v in s]


def _single(runs) -> bool:
    return len(runs) == 1


def plot_gradation_number(runs, ax=None):
    """N(D > d) on log-log axes; the fitted power law N = k d^-alpha over its fit range."""
    fig, ax = _ax(ax, size=(6.0, 4.2))
    single = _single(runs)
    for label, a in runs.items():
        g, s = a["gradation"], a["series"]
        last = len(g["number_exceeding"]) - 1
        rows = range(last + 1) if single else [last]
        colours = _stress_colours(s["stress_vertical"], ax) if single else None
        for k in rows:
            n = g["number_exceeding"][k]
            keep = n > 0
            line, = ax.loglog(g["sizes"][keep] * 1e3, n[keep], drawstyle="steps-post",
                              color=colours[k] if single else None, lw=1.2,
                              label=None if single else label)
        alpha = s["alpha"][last]
        if np.isfinite(alpha):
            d = np.geomspace(s["alpha_d_lo"][last], s["alpha_d_hi"][last], 20)
            ax.loglog(d * 1e3, 10 ** s["alpha_log10_k"][last] * d ** -alpha, "--",
                      color="k" if single else line.get_color(), lw=1.0,
                      label=f"fit, final: alpha = {alpha:.2f}"
                            + ("" if single else f" ({label})")
                            + f", r2 = {s['alpha_r2'][last]:.3f}, {int(s['alpha_points'][last])} points")
    _finish(ax, "particle diameter d [mm]", "number of particles N(D > d) [-]", logx=True, logy=True)
    return fig


def plot_gradation_mass(runs, ax=None):
    """Mass finer than d; Einav's ultimate fractal gradation (alpha = 2.5) for reference."""
    fig, ax = _ax(ax, size=(6.0, 4.2))
    single = _single(runs)
    d_small = min(float(a["gradation"]["sizes"][0]) for a in runs.values()) / 0.9
    d_large = max(float(a["attrs"]["d_max_initial"]) for a in runs.values())
    for label, a in runs.items():
        g, s = a["gradation"], a["series"]
        last = len(g["fraction_finer"]) - 1
        rows = range(last + 1) if single else [last]
        colours = _stress_colours(s["stress_vertical"], ax) if single else None
        for k in rows:
            ax.semilogx(g["sizes"] * 1e3, 100 * g["fraction_finer"][k],
                        color=colours[k] if single else None, label=None if single else label)
    sizes = np.geomspace(d_small, d_large, 200)
    ax.semilogx(sizes * 1e3, 100 * einav_gradation(sizes, EINAV_ULTIMATE_ALPHA, d_small, d_large),
                "k--", lw=0.9, label=f"Einav's ultimate gradation, alpha = {EINAV_ULTIMATE_ALPHA:g}")
    _finish(ax, "particle diameter d [mm]", "mass finer than d [%]", logx=True)
    return fig


def _vs_stress(runs, key, ylabel, scale=1.0, ax=None, logy=False):
    fig, ax = _ax(ax)
    for label, a in runs.items():
        s = a["series"]
        ok = s["stress_vertical"] > 0
        ax.plot(s["stress_vertical"][ok] / 1e6, s[key][ok] * scale, "o-", ms=3, label=label)
    ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    _finish(ax, "vertical stress sigma_v [MPa]", ylabel, logx=True, logy=logy,
            legend=not _single(runs))
    return fig


def plot_fractal_dimension(runs, ax=None):
    return _vs_stress(runs, "alpha", "fractal dimension alpha [-]", ax=ax)


def plot_relative_breakage(runs, ax=None):
    return _vs_stress(runs, "relative_breakage", "relative breakage B_r [-]", ax=ax)


def plot_compression_curve(runs, ax=None):
    """e-log sigma_v as the paper draws it: a line through the dense compression record
    (every record_interval_mm), markers only at the snapshots; runs without a record: the
    snapshots joined. The dotted line is each run's p_y."""
    fig, ax = _ax(ax)
    colours = []
    for label, a in runs.items():
        s, rec = a["series"], a.get("record") or {}
        ok = s["stress_vertical"] > 0
        if len(rec.get("stress_vertical", ())):
            r_ok = rec["stress_vertical"] > 0
            (line,) = ax.plot(rec["stress_vertical"][r_ok] / 1e6, rec["void_ratio"][r_ok], "-",
                              lw=1.3, label=label)
            ax.plot(s["stress_vertical"][ok] / 1e6, s["void_ratio"][ok], "o", ms=3.5,
                    color=line.get_color())
        else:
            (line,) = ax.plot(s["stress_vertical"][ok] / 1e6, s["void_ratio"][ok], "o-", ms=3,
                              label=label)
        colours.append(line.get_color())
    ax.set_xscale("log")
    _finish(ax, "vertical stress sigma_v [MPa]", "void ratio e [-]", logx=True,
            legend=not _single(runs))
    from matplotlib.transforms import blended_transform_factory
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    for n, (label, a) in enumerate(runs.items()):
        py = yield_stress_of(a)
        if np.isfinite(py):
            ax.axvline(py / 1e6, ls=":", lw=0.9, color=colours[n])
            # inside the frame, left of the line, one row per run
            ax.text(py / 1e6, 0.06 + 0.07 * n, f"p_y = {py / 1e6:.1f} MPa ", transform=trans,
                    fontsize=7, ha="right", va="bottom", color=colours[n])
    return fig


def plot_particle_stress(runs, ax=None):
    fig, ax = _ax(ax)
    for label, a in runs.items():
        s = a["series"]
        ok = s["stress_vertical"] > 0
        x = s["stress_vertical"][ok] / 1e6
        ax.loglog(x, s["p_mean"][ok] / 1e6, "o-", ms=3, label=f"{label}: mean over particles")
        ax.loglog(x, s["p_volume_weighted"][ok] / 1e6, "s--", ms=3, label=f"{label}: volume-weighted")
    _finish(ax, "vertical stress sigma_v [MPa]", "average particle stress p [MPa]", logx=True, logy=True)
    return fig


def plot_fabric(runs, ax=None):
    return _vs_stress(runs, "fabric_deviator", "fabric deviator Phi_1 - Phi_3 [-]", ax=ax)


def _snapshot_label(a, k) -> str:
    s = a["series"]
    return f"sigma_v = {s['stress_vertical'][k] / 1e6:.1f} MPa, strain {100 * s['strain'][k]:.1f} %"


def plot_rose(runs, which="share", ax=None, snapshots=None):
    """Final snapshot of every run; for a single run also the start and the middle (or the
    snapshot indices given)."""
    fig, ax = _ax(ax, polar=True, size=(6.4, 4.4))
    for label, a in runs.items():
        n = len(a["snapshots"])
        chosen = snapshots if snapshots is not None else (
            sorted({0, n // 2, n - 1}) if _single(runs) else [n - 1])
        for k in chosen:
            snap = a["snapshots"][k]
            th = snap["rose_theta"]
            val = snap["rose_share"] if which == "share" else snap["rose_mean_force"]
            ax.plot(np.r_[th, th[0]], np.r_[val, val[0]],
                    label=(f"{label}, " if not _single(runs) else "") + _snapshot_label(a, k))
    ax.set_title("contact normals: share of contacts per 10 deg" if which == "share"
                 else "mean normal contact force per direction [N]", fontsize=9)
    # radial labels where the curves are thinnest (between the axes), small, on a white box
    ax.set_rlabel_position(67.5)
    ax.tick_params(axis="y", labelsize=6)
    for t in ax.get_yticklabels():
        t.set_bbox(dict(facecolor="white", edgecolor="none", alpha=0.8, pad=0.5))
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.08, 1.0), frameon=False)
    fig.text(0.02, 0.02, "normals projected on the vertical x-z plane (90 deg = up)", fontsize=7)
    return fig


def plot_force_pdf(runs, ax=None):
    fig, ax = _ax(ax)
    for label, a in runs.items():
        snap = a["snapshots"][-1]
        x, p = snap["force_pdf_x"], snap["force_pdf"]
        # markers only: a line would bridge the empty bins of the tail
        ax.semilogy(x[p > 0], p[p > 0], "o", ms=2.5,
                    label=(label + ": " if not _single(runs) else "") + _snapshot_label(a, -1))
    ax.set_title("final snapshot", fontsize=9)
    _finish(ax, "normalised normal contact force f_n / <f_n> [-]",
            "probability density [-] (bins of 0.05)", logy=True)
    return fig


def plot_coordination_pdf(runs, ax=None):
    fig, ax = _ax(ax)
    width = 0.8 / max(len(runs), 1)
    for i, (label, a) in enumerate(runs.items()):
        snap = a["snapshots"][-1]
        ax.bar(snap["coordination"] + i * width, snap["coordination_pdf"], width=width,
               label=(label + ": " if not _single(runs) else "") + _snapshot_label(a, -1))
    ax.set_title("final snapshot", fontsize=9)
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


def save_figures(figures: dict, runs: dict, out: Path) -> list[Path]:
    """Draw every figure of ``figures`` (name -> plot function) into ``out`` as PNG and PDF."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fn in figures.items():
        fig = fn(runs)
        fig.tight_layout()
        for ext in ("png", "pdf"):
            path = out / f"{name}.{ext}"
            fig.savefig(path, dpi=130, bbox_inches="tight")   # legends outside stay whole
            written.append(path)
        plt.close(fig)
    return written


def write_figures(runs: dict, out: Path) -> list[Path]:
    return save_figures(FIGURES, runs, out)
