import numpy as np
import pytest

from pycrush.mechanics import cylinder_volume, rayleigh_timestep, sphere_volume, void_ratio
from pycrush.protocols.packing import PackingError, place_in_cylinder, sample_diameters


def test_rayleigh_timestep_by_hand():
    # pi x 1.25e-3 m x sqrt(2650 / 3e9) s/m = 1.16708e-6 x ... : 3.6908e-6 / 0.92553 = 3.9878e-6 s
    assert rayleigh_timestep(1.25e-3, 2650, 3e9, 0.3) == pytest.approx(3.9878e-6, rel=1e-4)
    # limit cases: proportional to the radius and to sqrt(density / G)
    assert rayleigh_timestep(2.5e-3, 2650, 3e9, 0.3) == pytest.approx(2 * 3.9878e-6, rel=1e-4)
    assert rayleigh_timestep(1.25e-3, 4 * 2650, 3e9, 0.3) == pytest.approx(2 * 3.9878e-6, rel=1e-4)


def test_void_ratio_from_volumes():
    v = cylinder_volume(0.03, 0.015)
    assert v == pytest.approx(np.pi * 9e-4 * 0.015)
    assert void_ratio(v, v / 1.63) == pytest.approx(0.63, abs=1e-14)
    with pytest.raises(ValueError):
        void_ratio(1.0, 0.0)


def test_diameters_fill_the_solid_volume_exactly():
    rng = np.random.default_rng(3)
    v_solid = cylinder_volume(0.02, 0.012) / 1.63
    d = sample_diameters(2.5e-3, 5e-3, v_solid, rng)
    assert np.sum(sphere_volume(d / 2)) == pytest.approx(v_solid, rel=1e-12)
    assert d.min() >= 2.5e-3 and d.max() <= 5e-3
    # uniform by number: the mean is near the middle of the range
    assert abs(d.mean() - 3.75e-3) < 0.25e-3


def test_placement_does_not_overlap_and_stays_inside():
    rng = np.random.default_rng(4)
    r = rng.uniform(0.6e-3, 1.25e-3, 300)
    c = place_in_cylinder(r, 0.02, 0.0, 0.012, rng)
    d = np.linalg.norm(c[:, None] - c[None], axis=-1) - (r[:, None] + r[None])
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 0
    assert np.all(np.hypot(c[:, 0], c[:, 1]) + r <= 0.02 + 1e-15)
    assert np.all(c[:, 2] - r >= 0) and np.all(c[:, 2] + r <= 0.012)
    with pytest.raises(PackingError, match="does not fit"):
        place_in_cylinder(np.array([0.03]), 0.02, 0, 0.1, rng)


def test_viscous_damping_restitutes_like_tsuji_at_the_reference_impact():
    from pycrush.mechanics import _impact, hertz_history_coefficients, tsuji_alpha
    alpha = tsuji_alpha(0.5)
    # Tsuji's damping gives the same restitution at every impact speed (self-similar)
    e = _impact(alpha, 0.25)
    assert _impact(alpha, 0.25, peak=10.0) == pytest.approx(e, rel=1e-5)
    c = hertz_history_coefficients(3e9, 0.3, 0.5, 2650.0, 3.75e-3, 1.4)
    # Hertz stiffness of equal grains: K_n = 4/3 E* with E* = G / (1 - nu)
    assert c["kn"] == pytest.approx(4 / 3 * 3e9 / 0.7, rel=1e-12)
    assert c["kt"] == pytest.approx(4 * 3e9 / 1.7, rel=1e-12)
    # back to dimensionless: beta = gamma_n a_ref tau reproduces Tsuji's restitution
    k_n, r_star, m_star = c["kn"], 3.75e-3 / 4, 2650.0 * np.pi / 6 * 3.75e-3 ** 3 / 2
    delta = (1.4 / (k_n * np.sqrt(r_star))) ** (2 / 3)
    a = np.sqrt(r_star * delta)
    beta = c["gamma_n"] * a * np.sqrt(m_star / (k_n * a))
    assert _impact(beta, 0.5) == pytest.approx(e, abs=1e-4)
    # viscous damping is speed dependent: a 10x deeper impact restitutes less
    assert _impact(beta, 0.5, peak=10.0) < e - 0.05
