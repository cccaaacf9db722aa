"""Analysis functions on hand-built inputs with exact or statistical answers."""
import warnings

import numpy as np
import pytest

from pycrush.analysis.breakage_index import breakage_potential, relative_breakage
from pycrush.analysis.compression import compression_index, stress_change_by_events, yield_stress
from pycrush.analysis.distributions import coordination_numbers, coordination_pdf, force_pdf, rose
from pycrush.analysis.fabric import fabric_of, fabric_tensor
from pycrush.analysis.fractal import einav_gradation, fractal_dimension
from pycrush.analysis.generations import event_table, generation_table
from pycrush.analysis.gradation import fraction_finer, number_exceeding
from pycrush.analysis.particle_stress import mean_particle_stress, particle_stress_tensors
from pycrush.state import WALL_BOTTOM, WALL_TOP, ContactTable, ParticleState


def _power_law_sample(alpha, n, d_min, d_max, rng=None):
    # N(D > d) ~ d^-alpha: inverse transform of the truncated Pareto distribution, at the
    # n mid-quantiles (rng None, a sample without sampling noise) or at random quantiles
    u = (np.arange(n) + 0.5) / n if rng is None else rng.random(n)
    a, b = d_min ** -alpha, d_max ** -alpha
    return (a - u * (a - b)) ** (-1 / alpha)


def test_gradations_by_number_and_mass():
    d = np.array([1.0, 2.0, 2.0, 4.0])
    m = np.array([1.0, 8.0, 8.0, 64.0])
    assert list(number_exceeding(d, [0.5, 1.0, 2.0, 3.0, 4.0])) == [4, 3, 1, 1, 0]
    assert fraction_finer(d, m, [0.5, 1.0, 2.0, 4.0]) == pytest.approx([0, 1 / 81, 17 / 81, 1])


@pytest.mark.parametrize("alpha", [2.0, 2.5, 2.8])
def test_power_law_sample_gives_back_its_exponent(alpha):
    d = _power_law_sample(alpha, 200000, 1e-4, 1e-1)
    fit = fractal_dimension(d, d_lo=2e-4, d_hi=2e-3)
    assert abs(fit.alpha - alpha) < 0.02 and fit.r2 > 0.99
    # a random sample of the same law, over the sizes with enough particles
    d = _power_law_sample(alpha, 200000, 1e-4, 1e-1, np.random.default_rng(3))
    assert abs(fractal_dimension(d, d_lo=1.2e-4, d_hi=6e-4).alpha - alpha) < 0.02


def test_einav_curve_equals_mass_gradation_of_a_fractal_sample():
    alpha, dm, dM = 2.5, 1e-4, 1e-2
    d = _power_law_sample(alpha, 400000, dm, dM)
    sizes = np.geomspace(2e-4, 5e-3, 12)
    measured = fraction_finer(d, d ** 3, sizes)
    assert np.allclose(measured, einav_gradation(sizes, alpha, dm, dM), atol=0.005)
    # a different exponent does not match
    assert not np.allclose(measured, einav_gradation(sizes, 2.3, dm, dM), atol=0.005)


def test_hardin_relative_breakage_by_hand():
    d = np.array([7.4e-4, 7.4e-3])          # one decade and two decades above 0.074 mm
    m = np.array([1.0, 1.0])
    assert breakage_potential(d, m) == pytest.approx(0.5 * 1 + 0.5 * 2)
    assert relative_breakage(1.5, 1.5) == 0.0
    # after breakage: half the coarse mass is now 0.074 mm dust (potential 0)
    d2 = np.array([7.4e-4, 7.4e-3, 7.4e-5])
    m2 = np.array([1.0, 0.5, 0.5])
    bp2 = breakage_potential(d2, m2)
    assert bp2 == pytest.approx(0.5 * 1 + 0.25 * 2)
    assert relative_breakage(1.5, bp2) == pytest.approx(0.5 / 1.5)
    # and an identical gradation gives exactly 0
    assert relative_breakage(breakage_potential(d, m), breakage_potential(d[::-1], m)) == 0.0


def test_yield_stress_of_a_bilinear_curve():
    s = np.geomspace(1e5, 1e8, 31)
    x = np.log10(s)
    py = 10 ** 6.5
    e = np.where(x < 6.5, 0.8 - 0.02 * (x - 5), 0.8 - 0.02 * 1.5 - 0.3 * (x - 6.5))
    assert yield_stress(s, e, "bilinear") == pytest.approx(py, rel=0.05)
    assert yield_stress(s, e, "max_curvature") == pytest.approx(py, rel=0.15)
    with pytest.raises(ValueError):
        yield_stress(s, e, "tangent")
    # the compression index is the slope of the line after yield, not the mean slope
    assert compression_index(s, e, py) == pytest.approx(0.3, rel=1e-6)
    assert np.isnan(compression_index(s, e, 2e8))       # no point above p_y


def test_stress_change_by_events_of_a_built_record():
    # 10 intervals before the first breakage (strain <= 0.1, left out), then 12 after it:
    # the stress rises by 2 % in the quiet intervals and falls by 5 % in the 4 with 25 events
    # each, by 1 % in the 2 with 7 events; 2 intervals with 1 event rise by 2 %
    strain = np.linspace(0.0, 0.22, 23)
    per = [0] * 10 + [0, 25, 1, 0, 7, 25, 0, 1, 25, 7, 0, 25]
    factor = [1.02] * 10 + [{0: 1.02, 1: 1.02, 7: 0.99, 25: 0.95}[k] for k in per[10:]]
    stress = 1e6 * np.cumprod([1.0] + factor)
    events = np.cumsum([0] + per)
    got = stress_change_by_events(strain, stress, events, strain_from=0.1)
    assert got["intervals"] == 12
    assert got["drops"] == 6 and got["drops_without_events"] == 0
    # the falls: 0.01, 0.01, 0.05, 0.05, 0.05, 0.05
    assert got["drop_median"] == pytest.approx(0.05) and got["drop_max"] == pytest.approx(0.05)
    assert got["correlation"] < -0.9
    by = {c["events_lo"]: c for c in got["classes"]}
    assert by[0]["intervals"] == 4 and by[0]["mean_change"] == pytest.approx(0.02)
    assert by[0]["drop_share"] == 0.0
    assert by[1]["intervals"] == 2 and by[1]["events_hi"] == 4
    assert by[5]["intervals"] == 2 and by[5]["mean_change"] == pytest.approx(-0.01)
    assert by[10]["intervals"] == 0 and np.isnan(by[10]["mean_change"])
    assert by[20]["intervals"] == 4 and by[20]["events_hi"] is None
    assert by[20]["mean_change"] == pytest.approx(-0.05) and by[20]["drop_share"] == 1.0
    # all intervals: the 10 quiet ones before the breakage join class 0
    assert stress_change_by_events(strain, stress, events)["classes"][0]["intervals"] == 14
    with pytest.raises(ValueError, match="differ in length"):
        stress_change_by_events(strain[:-1], stress, events)


def test_curve_serration_benchmark_reads_a_run_folder(root, tmp_path, capsys):
    """benchmarks/curve_serration.py on a run folder's record (results.h5), from the
    interval of the first breakage on: the built record above, 10 quiet intervals first."""
    import importlib.util

    import h5py
    spec = importlib.util.spec_from_file_location("_curve_serration",
                                                  root / "benchmarks" / "curve_serration.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    run = tmp_path / "runs" / "configuration-9" / "seed-1"
    run.mkdir(parents=True)
    (run / "config.toml").write_text("")
    per = [0] * 10 + [0, 25, 1, 0, 7, 25, 0, 1, 25, 7, 0, 25]
    factor = [1.02] * 10 + [{0: 1.02, 1: 1.02, 7: 0.99, 25: 0.95}[k] for k in per[10:]]
    with h5py.File(run / "results.h5", "w") as h5:
        g = h5.create_group("record")
        g["strain"] = np.linspace(0.0, 0.22, 23)
        g["stress_vertical"] = 1e6 * np.cumprod([1.0] + factor)
        g["events"] = np.cumsum([0] + per)
        g["particles"] = 100 + 3 * g["events"][()]
    assert module.main([str(run)]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1].split(" | ")
    # the first event is in interval 12: intervals 12-22 count (the quiet 11th does not)
    assert row[0] == "| configuration-9/seed-1" and row[1] == "100 -> 448"
    assert row[2:5] == ["11", "6", "0"]
    assert row[6] == "5.00 / 5.00 / 5.00 %"
    assert row[7].startswith("+2.00 %, 0.00 (n 3)")


def test_yield_stress_of_a_dense_record_with_stress_drops():
    """The dense record: hundreds of points, and the stress falls back after each burst of
    breakage, so log10 sigma is not monotonic. The spline of the raw points hit FITPACK's
    iteration limit (a warning and a poor fit) on paper-scale runs; binned, it finds p_y."""
    rng = np.random.default_rng(3)
    x = np.linspace(5.0, 7.5, 400)
    e = np.where(x < 6.5, 0.8 - 0.02 * (x - 5), 0.8 - 0.02 * 1.5 - 0.3 * (x - 6.5))
    # bursts: the stress drops by up to 8 % at a quarter of the points, e goes on falling
    drop = np.where(rng.random(len(x)) < 0.25, rng.uniform(0.0, 0.036, len(x)), 0.0)
    s = 10 ** (x - drop)
    e = e + rng.normal(0.0, 5e-4, len(x))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p_max = yield_stress(s, e, "max_curvature")
        p_bi = yield_stress(s, e, "bilinear")
    assert p_max == pytest.approx(10 ** 6.5, rel=0.15)
    assert p_bi == pytest.approx(10 ** 6.5, rel=0.05)


def test_claim_numbers_of_a_synthetic_run():
    from pycrush.analysis.report import claim_numbers
    s = np.array([1e5, 1e6, 2e6, 4e6, 8e6, 16e6])
    e = np.array([0.80, 0.79, 0.78, 0.70, 0.62, 0.54])    # C_c = 0.08 / log10(2) after 2 MPa
    a = dict(attrs=dict(p_y_bilinear=2.5e6, onset_stress=1.5e6),
             series=dict(stress_vertical=s, void_ratio=e, p_mean=np.array([1, 2, 3, 4, 6, 8]) * 1e6,
                         fabric_deviator=np.array([0.1, 0.2]), contacts=np.array([10, 30]),
                         normal_force_mean=np.array([5.0, 2.0]), coordination_mean=np.array([4.0, 5.5]),
                         coordination_mode=np.array([4, 6]), generation_max=np.array([0, 2]),
                         alpha_crushable=np.array([1.5, 2.3]), alpha_crushable_r2=np.array([0.9, 0.96]),
                         rattler_share=np.array([0.1, 0.3]), coordination_mode_crushable=np.array([5, 5])))
    c = claim_numbers(a)
    assert c["compression_index"] == pytest.approx(0.08 / np.log10(2))
    assert c["p_mean_after_yield_MPa"] == pytest.approx(6.0)      # 4, 6, 8 MPa: above p_y
    assert c["onset_stress_MPa"] == pytest.approx(1.5)
    assert (c["anisotropy_final"], c["contacts_final"], c["normal_force_mean_N"],
            c["coordination_peak"], c["generation_max"]) == (0.2, 30, 2.0, 6, 2)
    assert (c["alpha_crushable"], c["alpha_crushable_r2"], c["rattler_share_final"],
            c["coordination_peak_crushable"]) == (2.3, 0.96, 0.3, 5)
    # an analysis written before these series existed: nan, not an error
    del a["series"]["rattler_share"]
    assert np.isnan(claim_numbers(a)["rattler_share_final"])


def test_fabric_isotropic_and_vertical():
    rng = np.random.default_rng(5)
    n = rng.normal(size=(50000, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    phi = fabric_tensor(n)
    # each entry's sampling std is about 0.3/sqrt(N); 5 sigma bound
    assert np.allclose(phi, np.eye(3) / 3, atol=5 * 0.3 / np.sqrt(len(n)))
    vertical = fabric_tensor(np.tile([0.0, 0.0, 1.0], (10, 1)))
    assert vertical[2, 2] == 1.0 and np.trace(vertical) == 1.0
    c = ContactTable(np.array([1, 2]), np.array([2, WALL_BOTTOM]), np.ones(2),
                     np.array([[0, 0, 1.0], [1.0, 0, 0]]), np.zeros((2, 3)))
    f = fabric_of(c)
    assert f["contacts"] == 1 and f["principal"] == pytest.approx([1, 0, 0]) and f["deviator"] == 1


def test_particle_stress_of_a_sphere_between_two_forces():
    r, F = 1e-3, 10.0
    p = ParticleState(id=np.array([1]), position=np.zeros((1, 3)), velocity=np.zeros((1, 3)),
                      omega=np.zeros((1, 3)), radius=np.array([r]), mass=np.ones(1),
                      generation=np.zeros(1, int), parent=np.zeros(1, int), strength=np.zeros(1),
                      growing=np.zeros(1, int))
    # plates at the poles push inwards: normals point from the wall to the particle
    c = ContactTable(np.array([1, 1]), np.array([WALL_BOTTOM, WALL_TOP]), np.array([F, F]),
                     np.array([[0, 0, 1.0], [0, 0, -1.0]]), np.array([[0, 0, -r], [0, 0, r]]))
    sig = particle_stress_tensors(p, c)[0]
    v = 4 / 3 * np.pi * r ** 3
    expected = np.zeros((3, 3))
    expected[2, 2] = 2 * F * r / v            # = 3 F / (2 pi r^2), compression positive
    assert np.allclose(sig, expected, rtol=1e-12, atol=1e-9)
    assert mean_particle_stress(p, c)["mean"] == pytest.approx(2 * F * r / v / 3)


def test_pair_contact_loads_both_particles_equally():
    r = 1e-3
    p = ParticleState(id=np.array([1, 2]), position=np.array([[0, 0, 0], [0, 0, 2 * r]], float),
                      velocity=np.zeros((2, 3)), omega=np.zeros((2, 3)), radius=np.array([r, r]),
                      mass=np.ones(2), generation=np.zeros(2, int), parent=np.zeros(2, int),
                      strength=np.zeros(2), growing=np.zeros(2, int))
    # contact between them; normal from 2 to 1 (downwards)
    c = ContactTable(np.array([1]), np.array([2]), np.array([5.0]), np.array([[0, 0, -1.0]]),
                     np.array([[0, 0, r]]))
    sig = particle_stress_tensors(p, c)
    assert np.allclose(sig[0], sig[1]) and sig[0][2, 2] > 0


def test_force_pdf_integrates_to_one_with_bin_width():
    rng = np.random.default_rng(6)
    f = rng.exponential(size=10000)
    x, pdf, edges = force_pdf(f)
    assert np.allclose(np.diff(edges), 0.05)
    assert np.sum(pdf * 0.05) == pytest.approx(1.0, abs=1e-12)


def test_coordination_numbers_of_a_hand_built_list():
    ids = np.array([1, 2, 3, 4])
    c = ContactTable(np.array([1, 1, 2, 3]), np.array([2, 3, 3, WALL_BOTTOM]), np.ones(4),
                     np.tile([0, 0, 1.0], (4, 1)), np.zeros((4, 3)))
    assert list(coordination_numbers(ids, c)) == [2, 2, 2, 0]
    assert list(coordination_numbers(ids, c, include_walls=True)) == [2, 2, 3, 0]
    z, pdf = coordination_pdf([2, 2, 2, 0])
    assert list(z) == [0, 1, 2] and pdf == pytest.approx([0.25, 0, 0.75])


def test_rose_of_vertical_contacts_points_up_and_down():
    c = ContactTable(np.array([1, 2]), np.array([2, 3]), np.array([1.0, 3.0]),
                     np.array([[0, 0, 1.0], [0, 0, -1.0]]), np.zeros((2, 3)))
    theta, share, mean_f = rose(c, bins=8)
    assert share.sum() == pytest.approx(1.0)
    # bins of 45 degrees starting at 0: vertical normals fall in the bins [90, 135) and [270, 315)
    assert np.flatnonzero(share) .tolist() == [2, 6] and np.allclose(mean_f[[2, 6]], 2.0)


def test_rose_of_isotropic_normals_is_round():
    rng = np.random.default_rng(8)
    n = rng.normal(size=(40000, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    c = ContactTable(np.arange(len(n)), np.arange(len(n)) + 1, np.ones(len(n)), n,
                     np.zeros((len(n), 3)))
    _, share, _ = rose(c, bins=12)
    assert np.allclose(share, 1 / 12, rtol=0.05)


def test_generation_and_event_tables():
    t = generation_table([0, 0, 1, 1, 1, 2], [4.0, 4.0, 1.0, 1.0, 1.0, 1.0])
    assert list(t["number"]) == [2, 3, 1]
    assert t["mass_percent"] == pytest.approx([66.666666, 25.0, 8.333333], rel=1e-5)
    e = event_table([0, 0, 1])
    assert list(e["events"]) == [2, 1] and e["total"] == 3


@pytest.mark.parametrize("fit", ["paper", "sizes", "even"])
def test_every_fit_gives_back_the_exponent_of_a_power_law(fit):
    d = _power_law_sample(2.5, 200000, 1e-4, 1e-1)
    f = fractal_dimension(d, fit, d_lo=2e-4, d_hi=2e-3)
    assert abs(f.alpha - 2.5) < 0.03 and f.r2 > 0.99 and f.points >= 20


def test_the_fits_differ_in_their_points_and_range():
    d = np.concatenate([_power_law_sample(2.5, 5000, 1e-4, 2e-3), np.linspace(2.5e-3, 5e-3, 300)])
    paper = fractal_dimension(d, "paper")
    assert paper.points == len(d) and paper.d_lo == d.min() and paper.d_hi == d.max()
    frag = fractal_dimension(d, "fragments", d_initial_min=2.5e-3)
    assert frag.d_hi == 2.5e-3 and frag.points == len(np.unique(d[d < 2.5e-3]))
    # the same gradation, other points: another alpha (why every alpha names its fit)
    assert abs(frag.alpha - paper.alpha) > 0.1
    with pytest.raises(ValueError, match="fit must be one of"):
        fractal_dimension(d, "median")


def test_the_crushable_fit_sees_the_power_law_above_the_comminution_limit():
    """A gradation that follows alpha = 2.5 down to the comminution limit and below it holds a
    pile of unbroken pieces whose count barely grows (as in a 9-fragment paper-scale run):
    the whole-range fit bends down with them, the fit of the crushable sizes does not."""
    limit = 6.25e-4
    above = _power_law_sample(2.5, 20000, limit, 100 * limit)      # truncation far above
    # as many pieces again below the limit, their N(D > d) flat: all near two sizes
    below = np.concatenate([np.full(12000, 1.0e-4), np.full(8000, 3.0e-4)])
    d = np.concatenate([above, below])
    crushable = fractal_dimension(d, "crushable", d_limit=limit)
    assert abs(crushable.alpha - 2.5) < 0.03 and crushable.r2 > 0.99
    assert crushable.d_lo == limit and crushable.points == len(above)
    paper = fractal_dimension(d, "paper")
    assert paper.alpha < 1.5 and paper.r2 < 0.95
    # no comminution limit given: no crushable fit (nan), never the whole range silently
    assert np.isnan(fractal_dimension(d, "crushable").alpha)


def test_mass_diameter_is_the_size_of_the_mass():
    from pycrush.analysis.run import mass_diameter
    # a 2 mm sphere of 2650 kg/m3: m = 2650 x pi/6 x (2e-3)^3 = 1.1100e-5 kg
    assert mass_diameter(1.1100294e-5, 2650.0) == pytest.approx(2e-3, rel=1e-6)


def test_welch_matches_scipy_and_knows_its_degrees_of_freedom():
    """resolved = Welch's two-sided p < 0.05, as scipy.stats.ttest_ind(equal_var=False) gives
    it from the raw values; 2.5 standard errors resolve with 10 seeds a side, not with 2."""
    from scipy import stats
    from pycrush.analysis.ensemble import mean_se, welch
    rng = np.random.default_rng(3)
    x, y = rng.normal(10, 1, 5), rng.normal(11.5, 2, 7)
    w = welch(mean_se(x), mean_se(y))
    ref = stats.ttest_ind(y, x, equal_var=False)
    assert w["t"] == pytest.approx(ref.statistic, rel=1e-12)
    assert w["p"] == pytest.approx(ref.pvalue, rel=1e-10)
    assert w["resolved"] == (ref.pvalue < 0.05)
    many = welch((0.0, 0.4, 10), (1.0, 0.4, 10))           # d = 1.77 se_d, df 18
    assert not many["resolved"] and many["df"] == pytest.approx(18)
    assert welch((0.0, 0.2, 10), (1.0, 0.2, 10))["resolved"]     # 3.5 se_d
    two = welch((0.0, 0.2, 2), (1.0, 0.2, 2))                     # 3.5 se_d, df 2: p 0.07
    assert not two["resolved"] and two["df"] == pytest.approx(2) and 0.05 < two["p"] < 0.1
    assert not welch((0.0, np.nan, 1), (5.0, 0.1, 3))["resolved"]   # one seed: no test


def test_paired_test_matches_scipy_and_removes_what_the_pairs_share():
    """paired = scipy.stats.ttest_rel; a specimen offset common to both runs of a pair
    (here 10x the breakage noise) hides a change from Welch's test but not from the paired
    one; non-finite pairs are left out, one pair gives no test."""
    from scipy import stats
    from pycrush.analysis.ensemble import mean_se, paired, welch
    rng = np.random.default_rng(5)
    specimen = rng.normal(0.0, 10.0, 8)                   # what seed N's specimen does
    a = 100.0 + specimen + rng.normal(0.0, 1.0, 8)
    b = 97.0 + specimen + rng.normal(0.0, 1.0, 8)         # 3 lower on every specimen
    w = paired(a, b)
    ref = stats.ttest_rel(b, a)
    assert w["t"] == pytest.approx(ref.statistic, rel=1e-12)
    assert w["p"] == pytest.approx(ref.pvalue, rel=1e-10)
    assert w["df"] == 7 and w["n"] == 8 and w["resolved"] and w["d"] < 0
    assert not welch(mean_se(a), mean_se(b))["resolved"]
    a[2] = np.nan
    assert paired(a, b)["n"] == 7
    assert not paired([1.0], [2.0])["resolved"] and np.isnan(paired([1.0], [2.0])["p"])


def test_trend_is_kendalls_exact_test_for_single_runs_and_counts_assignments_for_groups():
    """One run per variant: Jonckheere-Terpstra's S is Kendall's S of value against order
    and the exact p is scipy's exact Kendall p. Runs grouped (2, 2, 2, 1), all in order:
    only the observed assignment (and its mirror for |S|) of the 630 reaches |S|, p = 2/630.
    Beyond EXACT_LIMIT the permutation p agrees with the exact one within its noise."""
    from scipy import stats
    import pycrush.analysis.ensemble as ens
    rng = np.random.default_rng(1)
    for _ in range(4):
        x = rng.normal(size=6) + 0.4 * np.arange(6)
        t = ens.trend([[v] for v in x])
        ref = stats.kendalltau(np.arange(6), x, method="exact")
        assert t["method"] == "exact" and t["S"] == pytest.approx(15 * ref.statistic)
        assert t["p"] == pytest.approx(ref.pvalue, rel=1e-12)
    up = ens.trend([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0]])
    assert up["p"] == pytest.approx(2 / 630) and up["direction"] == 1 and up["resolved"]
    down = ens.trend([[7.0, 6.0], [5.0, 4.0], [3.0, 2.0], [1.0]])
    assert down["p"] == pytest.approx(2 / 630) and down["direction"] == -1
    # ties and round-off: equal everywhere is no trend; a missing run is left out
    flat = ens.trend([[1.0, 1.0 + 1e-15], [1.0, 1.0], [1.0, np.nan]])
    assert flat["p"] == 1.0 and flat["direction"] == 0 and not flat["resolved"]
    assert np.isnan(ens.trend([[1.0], [2.0]])["p"])              # two runs: nothing to test
    groups = [list(rng.normal(size=2) + 0.5 * k) for k in range(4)]
    exact = ens.trend(groups)
    limit = ens.EXACT_LIMIT
    try:
        ens.EXACT_LIMIT = 100
        sampled = ens.trend(groups)
    finally:
        ens.EXACT_LIMIT = limit
    assert sampled["method"] == "permutations" and exact["method"] == "exact"
    noise = np.sqrt(exact["p"] * (1 - exact["p"]) / ens.PERMUTATIONS)
    assert abs(sampled["p"] - exact["p"]) < 4 * noise + 1e-4


def test_trend_with_specimens_as_blocks_is_pages_test():
    """A specimen level common to its block (here 10x the trend per variant) hides the trend
    from the unblocked test, not from Page's test of scipy with the specimens as blocks."""
    from scipy import stats
    from pycrush.analysis.ensemble import trend
    level = np.array([0.0, 25.0, -15.0, 8.0])                 # four specimens
    groups = [list(level + k + 0.1 * np.array([1, -1, 0, 1])) for k in range(3)]
    blocks = [[1, 2, 3, 4]] * 3
    assert not trend(groups)["resolved"]
    paged = trend(groups, blocks=blocks)
    ref = stats.page_trend_test(np.array(groups).T).pvalue
    assert paged["method"] == "Page" and paged["direction"] == 1
    assert paged["p"] == pytest.approx(min(1.0, 2 * ref)) and paged["resolved"]
    # two variants with blocks: no trend test (the paired test is the one)
    assert np.isnan(trend(groups[:2], blocks=blocks[:2])["p"])


def test_ensemble_mean_and_se_match_the_textbook_and_round_off_is_no_difference():
    from pycrush.analysis.ensemble import difference, mean_se
    m, se, n = mean_se([1.0, 2.0, 4.0, None, float("nan")])
    assert n == 3 and m == pytest.approx(7 / 3)
    assert se == pytest.approx(np.std([1, 2, 4], ddof=1) / np.sqrt(3))
    d, se_d, resolved = difference((1.0, 0.1, 3), (1.5, 0.1, 3))
    assert d == pytest.approx(0.5) and se_d == pytest.approx(np.hypot(0.1, 0.1)) and resolved
    # the same void ratio from every run, summed in another order: equal, not "resolved"
    e = 0.8481
    a = mean_se([e, e + 1.1e-16, e])
    b = mean_se([e + 2.2e-16, e, e])
    assert a[1] == 0.0 and b[1] == 0.0
    assert difference(a, b) == (0.0, 0.0, False)


def test_breakage_is_how_often_times_how_much():
    """Hardin's B_t of a specimen broken by a known sequence of events equals the
    mass-weighted mean generation times the pattern's size reduction (exact, no piece below
    0.074 mm), and the pattern's Delta is its mass-weighted decades of size lost."""
    from pycrush.analysis.breakage_index import (breakage_potential, mean_generation,
                                                 size_reduction)
    from pycrush.fragments import study_configuration
    cfg = study_configuration(9)
    ratio = cfg.radii * cfg.expansion_factor                 # fragment d / parent d
    share = ratio ** 3                                       # fragment mass / parent mass
    assert share.sum() == pytest.approx(1.0, rel=1e-12)
    assert cfg.size_reduction == pytest.approx(float(np.sum(share * -np.log10(ratio))))
    assert study_configuration(4).size_reduction == pytest.approx(np.log10(4) / 3, rel=1e-12)
    rng = np.random.default_rng(3)
    d = list(rng.uniform(2.5e-3, 5e-3, 40))
    m = [x ** 3 for x in d]
    g = [0] * len(d)
    bp0 = breakage_potential(d, m)
    for _ in range(60):                                      # break pieces above 0.7 mm at random
        big = [i for i, x in enumerate(d) if x > 0.7e-3]
        i = big[rng.integers(len(big))]
        di, mi, gi = d.pop(i), m.pop(i), g.pop(i)
        d += list(di * ratio)
        m += list(mi * share)
        g += [gi + 1] * len(ratio)
    assert min(d) > 0.074e-3
    G = mean_generation(g, m)
    assert bp0 - breakage_potential(d, m) == pytest.approx(G * cfg.size_reduction, rel=1e-10)
    assert size_reduction(bp0, breakage_potential(d, m), G) == pytest.approx(cfg.size_reduction, rel=1e-10)
    assert np.isnan(size_reduction(bp0, bp0, 0.0))


def test_mean_se_text_writes_counts_whole():
    from pycrush.analysis.ensemble import mean_se_text
    assert mean_se_text(6171.0, 244.3) == "6,171 ± 244"
    assert mean_se_text(19358.0, 732.0) == "19,358 ± 732"
    assert mean_se_text(51850.0, 1650.0) == "51,850 ± 1,650"
    assert mean_se_text(1478.0, float("nan")) == "1,478"
    assert mean_se_text(1200.0, 0.5) == "1,200 ± 0.5"
    assert mean_se_text(0.13896, 0.0040) == "0.139 ± 0.004"
    assert mean_se_text(22.76, float("nan"), single=" (n = 1)") == "22.76 (n = 1)"
    assert mean_se_text(float("nan"), 1.0) == "–"
    assert mean_se_text(-4693.0, 250.0, signed=True) == "-4,693 ± 250"
    assert mean_se_text(-0.0191, 0.0041, signed=True) == "-0.0191 ± 0.0041"
    assert mean_se_text(0.0665, float("nan"), signed=True) == "+0.0665"
