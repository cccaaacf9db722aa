"""Figures read at a glance: tick labels on every axis, colour by stress with a colour bar,
the fitted power law on the number gradation, the snapshot named, nothing outside the frame.
Built from a synthetic analysis (the shape load_analysis returns), without LAMMPS."""
import numpy as np
import pytest

from pycrush.analysis.distributions import coordination_pdf, force_pdf
from pycrush.analysis.fractal import fractal_dimension
from pycrush.analysis.gradation import fraction_finer, number_exceeding, size_grid
from pycrush.plotting import study as plots


def synthetic_analysis(n_snap=11, seed=0):
    rng = np.random.default_rng(seed)
    stress = np.geomspace(0.1e6, 27e6, n_snap)
    sizes = size_grid(0.5e-3, 5.5e-3)
    series = {k: np.zeros(n_snap) for k in (
        "alpha", "alpha_r2", "alpha_log10_k", "alpha_d_lo", "alpha_d_hi", "alpha_points",
        "relative_breakage", "p_mean", "p_volume_weighted", "fabric_deviator", "particles",
        "coordination_mean")}
    grad_n, grad_m, snaps = [], [], []
    for k in range(n_snap):
        d = np.concatenate([rng.uniform(2.5e-3, 5e-3, 300),
                            2.4e-3 * rng.power(3.0, 40 * k) if k else np.zeros(0)])
        fit = fractal_dimension(d, d_hi=2.5e-3)
        for key, v in (("alpha", fit.alpha), ("alpha_r2", fit.r2), ("alpha_log10_k", fit.log10_k),
                       ("alpha_d_lo", fit.d_lo), ("alpha_d_hi", fit.d_hi),
                       ("alpha_points", fit.points)):
            series[key][k] = v
        series["relative_breakage"][k] = 0.01 * k
        series["p_mean"][k] = series["p_volume_weighted"][k] = 1.3 * stress[k]
        series["fabric_deviator"][k] = 0.2 - 0.01 * k
        series["particles"][k] = len(d)
        grad_n.append(number_exceeding(d, sizes))
        grad_m.append(fraction_finer(d, d ** 3, sizes))
        f = rng.exponential(1.0, 500)
        fx, fpdf, _ = force_pdf(f)
        zx, zpdf = coordination_pdf(rng.poisson(4.5, len(d)))
        th = np.linspace(0, 2 * np.pi, 36, endpoint=False) + np.pi / 36
        snaps.append(dict(force_pdf_x=fx, force_pdf=fpdf, coordination=zx, coordination_pdf=zpdf,
                          rose_theta=th, rose_share=np.full(36, 1 / 36),
                          rose_mean_force=100 + 20 * np.cos(2 * th)))
    series.update(stress_vertical=stress, void_ratio=np.linspace(0.8, 0.4, n_snap),
                  strain=np.linspace(0, 0.22, n_snap))
    return dict(series=series, gradation=dict(sizes=sizes, number_exceeding=np.array(grad_n),
                                              fraction_finer=np.array(grad_m)),
                attrs=dict(p_y_bilinear=9e6, d_max_initial=5e-3), snapshots=snaps,
                generations={}, events_per_generation={})


def _labels(axis):
    return [t.get_text() for t in axis.get_ticklabels() if t.get_text() and t.get_visible()]


@pytest.mark.parametrize("runs", ["one", "two"])
@pytest.mark.parametrize("name", sorted(plots.FIGURES))
def test_every_axis_has_tick_labels(name, runs):
    data = {"a": synthetic_analysis()} if runs == "one" else \
        {"a": synthetic_analysis(), "b": synthetic_analysis(seed=1)}
    fig = plots.FIGURES[name](data)
    fig.canvas.draw()
    main = fig.axes[0]
    assert main.get_xlabel() or name.startswith("rose")
    if not name.startswith("rose"):
        assert len(_labels(main.xaxis)) >= 2, (name, _labels(main.xaxis))
    assert len(_labels(main.yaxis)) >= 2, (name, _labels(main.yaxis))
    plots._plt().close(fig)


def test_one_run_is_coloured_by_stress_with_a_colour_bar():
    fig = plots.plot_gradation_number({"a": synthetic_analysis()})
    ax, bar = fig.axes[0], fig.axes[1]
    assert "stress" in bar.get_ylabel()
    steps = [l for l in ax.lines if l.get_drawstyle() == "steps-post"]
    colours = {l.get_color() if isinstance(l.get_color(), str) else tuple(l.get_color()) for l in steps}
    assert len(steps) == 11 and len(colours) == 11        # no colour twice (was: 10 cycled)
    fit = [l for l in ax.lines if l.get_linestyle() == "--"]
    assert len(fit) == 1 and "alpha = " in fit[0].get_label() and "points" in fit[0].get_label()
    plots._plt().close(fig)


def test_compression_label_and_distributions_name_their_snapshot():
    a = synthetic_analysis()
    fig = plots.plot_compression_curve({"a": a})
    fig.canvas.draw()
    ax = fig.axes[0]
    (text,) = [t for t in ax.texts if "p_y" in t.get_text()]
    box = text.get_window_extent()
    frame = ax.get_window_extent()
    assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
    for fn in (plots.plot_force_pdf, plots.plot_coordination_pdf):
        fig = fn({"a": a})
        assert "final snapshot" in fig.axes[0].get_title()
        assert "27.0 MPa" in fig.axes[0].get_legend().get_texts()[0].get_text()
    gm = plots.plot_gradation_mass({"a": a})
    assert any("alpha = 2.5" in l.get_label() for l in gm.axes[0].lines)


def test_report_shows_a_dash_for_undefined_values(tmp_path):
    from pycrush.analysis.report import write_report
    a = synthetic_analysis()
    a["series"]["alpha"][-1] = np.nan
    a["generations"] = dict(generation=np.array([0]), number=np.array([10]),
                            number_percent=np.array([100.0]), mass_percent=np.array([100.0]))
    a["events_per_generation"] = dict(generation=np.array([0]), events=np.array([0]))
    md = write_report({"a": a}, {"a": tmp_path}, tmp_path, []).read_text()
    assert "nan" not in md and "| – |" in md and "B_r (final)" in md and "relative_breakage" not in md


def test_an_axis_spanning_less_than_a_decade_keeps_labels():
    # alpha exists only once fragments do: here from 13 to 27 MPa, inside one decade (the
    # old figure had no x tick label at all)
    a = synthetic_analysis()
    a["series"]["alpha"][:8] = np.nan
    fig = plots.plot_fractal_dimension({"a": a})
    fig.canvas.draw()
    labels = _labels(fig.axes[0].xaxis)
    assert len(labels) >= 2 and "20" in labels, labels


@pytest.mark.parametrize("name", ["relative_breakage_strain", "particle_stress_strain", "relative_breakage"])
def test_study_bands_are_drawn_against_strain_or_stress(name):
    """The study's ensemble bands: B_r and particle stress also against the axial strain (as
    the paper draws them), in %, on a linear axis."""
    from pycrush.analysis.ensemble import curve_mean_se
    from pycrush.plotting import ensemble
    runs = [synthetic_analysis(seed=s)["series"] for s in (0, 1)]
    ens = {"v": {k: curve_mean_se([r[k] for r in runs]) for k in runs[0]}}
    ens["v"]["runs"] = 2
    fig = ensemble.FIGURES[name](ens)
    fig.canvas.draw()
    ax = fig.axes[0]
    if name.endswith("_strain"):
        assert ax.get_xscale() == "linear" and "strain [%]" in ax.get_xlabel()
        x = ax.lines[0].get_xdata()
        assert x.max() == pytest.approx(22.0)                     # 0.22 -> 22 %
    else:
        assert ax.get_xscale() == "log" and "sigma_v" in ax.get_xlabel()
    assert len(_labels(ax.xaxis)) >= 2 and len(_labels(ax.yaxis)) >= 2
    plots._plt().close(fig)
