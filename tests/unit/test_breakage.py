"""Breakage physics without LAMMPS: strength, criterion, replacement planning."""
import numpy as np
import pytest
from scipy import stats
from scipy.special import gamma

from pycrush.breakage.criterion import (assess, effective_modulus, effective_radius,
                                        hertz_contact_radius, limit_force)
from pycrush.breakage.replacement import plan_replacement, ramp_radius
from pycrush.breakage.strength import particle_strengths, size_strength
from pycrush.fragments import study_configuration
from pycrush.state import WALL_BOTTOM, WALL_SIDE


def test_size_law():
    assert size_strength(3e-3, 3e9, 3e-3, 10) == pytest.approx(3e9)
    assert size_strength(6e-3, 3e9, 3e-3, 10) == pytest.approx(3e9 * 2 ** -0.3)


def test_limit_force_is_where_force_equals_strength_times_hertz_area():
    e_star = effective_modulus(7.8e9, 0.3)
    assert e_star == pytest.approx(4.286e9, rel=1e-3)
    r_star = 0.75e-3                        # two 3 mm grains
    f = limit_force(3e9, r_star, e_star)
    a = hertz_contact_radius(f, r_star, e_star)
    assert f == pytest.approx(3e9 * np.pi * a ** 2, rel=1e-12)
    # the literal reading with DEM stiffness: about 14 kN and a/R about 0.8
    assert f == pytest.approx(14.4e3, rel=0.01)
    assert a / 1.5e-3 == pytest.approx(0.82, abs=0.01)
    # hand value for quartz against a plate: 9 pi^3/16 sigma^3 R^2 / E*^2
    e_q = 94.5e9 / (2 * (1 - 0.08 ** 2))
    hand = 9 * np.pi ** 3 / 16 * (3e9) ** 3 * (1.5e-3) ** 2 / e_q ** 2
    assert limit_force(3e9, 1.5e-3, e_q) == pytest.approx(hand, rel=1e-12)


def test_effective_radius_per_contact_kind():
    r = np.array([1e-3, 1e-3, 1e-3])
    other = np.array([5, WALL_BOTTOM, WALL_SIDE])
    rs = effective_radius(r, np.array([3e-3, 0, 0]), other, cylinder_radius=10e-3)
    assert rs == pytest.approx([0.75e-3, 1e-3, 1e-3 * 10 / 9])
    assert effective_radius(r, np.array([3e-3, 0, 0]), other, 10e-3, "particle") == pytest.approx(r)


def test_assess_picks_worst_contact_and_respects_limits():
    e_star = effective_modulus(94.5e9, 0.08)
    s = 3e9
    f_plate = limit_force(s, 1e-3, e_star)
    rows = dict(pid=np.array([1, 1, 2, 3]), other=np.array([2, WALL_BOTTOM, 1, 1]),
                force=np.array([0.1 * f_plate, 1.01 * f_plate, 0.1 * f_plate, 5 * f_plate]),
                r_particle=np.array([1e-3, 1e-3, 1e-3, 0.1e-3]),
                r_other=np.array([1e-3, 0, 1e-3, 1e-3]), strength=np.full(4, s),
                growing=np.array([0, 0, 0, 0]))
    a = assess(**rows, e_star=e_star, cylinder_radius=0.02, d_limit=0.5e-3)
    assert list(a.id) == [1, 2, 3]
    assert a.ratio[0] == pytest.approx(1.01) and a.other[0] == WALL_BOTTOM
    # particle 2 sees 0.1 f_plate on a pair contact, whose R* is half: limit a quarter
    assert a.ratio[1] == pytest.approx(0.4)
    assert list(a.breaking) == [True, False, False]    # 3 is below d_limit
    rows["growing"] = np.array([1, 1, 0, 0])
    assert not assess(**rows, e_star=e_star, cylinder_radius=0.02, d_limit=0.5e-3).breaking.any()


def test_weibull_option_reproduces_its_distribution():
    rng = np.random.default_rng(11)
    d = np.full(20000, 3e-3)
    s = particle_strengths(d, 3e9, 3e-3, 10, "weibull", rng)
    scale = 3e9 / gamma(1 + 1 / 10)
    ks = stats.kstest(s, stats.weibull_min(10, scale=scale).cdf)
    assert ks.pvalue > 0.01
    assert s.mean() == pytest.approx(3e9, rel=0.01)        # the mean follows the size law
    wrong = stats.kstest(s, stats.weibull_min(5, scale=scale).cdf)
    assert wrong.pvalue < 1e-6                               # and the test can tell m apart
    assert np.all(particle_strengths(d[:3], 3e9, 3e-3, 10) == 3e9)


def test_replacement_conserves_mass_momentum_and_fits_inside():
    rng = np.random.default_rng(2)
    cfg = study_configuration(21)
    n = 50
    pos = rng.normal(size=(n, 3))
    r = rng.uniform(1e-3, 2e-3, n)
    mass = 2650 * 4 / 3 * np.pi * r ** 3 * (1 + 1e-3 * rng.normal(size=n))
    vel = rng.normal(size=(n, 3))
    plan = plan_replacement(cfg, np.arange(10, 10 + n), pos, r, mass, vel, np.zeros((n, 3)),
                            np.zeros(n, np.int64), 1000, rng)
    per_parent = plan.mass.reshape(n, 21).sum(axis=1)
    assert np.max(np.abs(per_parent - mass) / mass) < 1e-14
    mom = (plan.mass[:, None] * plan.velocity).reshape(n, 21, 3).sum(axis=1)
    assert np.allclose(mom, mass[:, None] * vel, rtol=1e-13, atol=0)
    # final volume equals the parent's volume
    v_final = (plan.radius_final ** 3).reshape(n, 21).sum(axis=1)
    assert np.allclose(v_final, r ** 3, rtol=1e-13)
    assert list(plan.ids[:3]) == [1000, 1001, 1002] and np.all(plan.generation == 1)
    assert np.all(plan.parent_of[:21] == 10)
    # inscribed fragments stay inside their parent
    c = plan.position.reshape(n, 21, 3) - pos[:, None]
    reach = np.linalg.norm(c, axis=-1) + plan.radius_start.reshape(n, 21)
    assert np.all(reach <= r[:, None] * (1 + 1e-12))


def test_ramp_is_linear_and_stops_at_final():
    assert ramp_radius(1.0, 1.4, [0, 50, 100, 200], 100) == pytest.approx([1.0, 1.2, 1.4, 1.4])


def test_fragments_of_a_parent_in_a_wall_are_contracted_inside():
    from pycrush.breakage.replacement import contract_fragments, fit_in_container
    # parents of radius 1 mm: pressed 0.1 mm into the side wall (R 10 mm) and the bottom
    # plate; squeezed 0.15 mm by both plates (gap 1.7 mm); free
    cfg = study_configuration(45)
    rng = np.random.default_rng(0)
    centres = np.array([[8.9e-3 * np.cos(0.3), 8.9e-3 * np.sin(0.3), 0.9e-3],
                        [0.0, 0.0, 0.85e-3 + 0.0], [3e-3, 0.0, 5e-3]])
    z_top = 1.7e-3
    z_top_free = 20e-3
    plan = plan_replacement(cfg, [1, 2, 3], centres, [1e-3] * 3, [1e-5] * 3, np.zeros((3, 3)),
                            np.zeros((3, 3)), [0, 0, 0], 100, rng)
    before = plan.position.copy(), plan.radius_start.copy()
    # parent 2 between plates 0 and 1.7 mm; the others only see the bottom plate
    new, k = fit_in_container(centres, [1e-3] * 3, 10e-3, 0.0, np.array([z_top_free, z_top, z_top_free]))
    assert k[2] == 1.0 and np.array_equal(new[2], centres[2])
    assert k[0] < 1.0 and k[1] == pytest.approx(0.85)
    moved = contract_fragments(plan, centres, new, k)
    x, r = plan.position, plan.radius_start
    z_tops = np.where(plan.parent_of == 2, z_top, z_top_free)
    assert np.all(np.hypot(x[:, 0], x[:, 1]) + r <= 10e-3 * (1 + 1e-12))
    assert np.all(x[:, 2] - r >= -1e-15) and np.all(x[:, 2] + r <= z_tops + 1e-15)
    # a contraction keeps the fragments of a parent clear of each other and inside the parent
    for pid, c in zip((1, 2, 3), centres):
        sel = plan.parent_of == pid
        xs, rs = x[sel], r[sel]
        d = np.linalg.norm(xs[:, None] - xs[None], axis=2) + np.eye(len(rs))
        assert np.all(d >= (rs[:, None] + rs[None]) * (1 - 1e-9))
        assert np.all(np.linalg.norm(xs - c, axis=1) + rs <= 1e-3 * (1 + 1e-9))
    assert np.array_equal(moved, plan.parent_of != 3)
    assert np.array_equal(x[plan.parent_of == 3], before[0][plan.parent_of == 3])
    # final radii (and so masses) are unchanged
    assert np.allclose(plan.radius_final, before[1] * cfg.expansion_factor)
