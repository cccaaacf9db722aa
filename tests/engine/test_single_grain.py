"""Grains between plates break at the force the criterion predicts; the single-grain
protocol's table shows the Weibull statistics derived in docs/single-grain.md."""
import numpy as np
import pytest

from pycrush.analysis.weibull import weibull_fit
from pycrush.breakage.criterion import limit_force
from pycrush.breakage.strength import size_strength
from pycrush.config import config_from_dict
from pycrush.io.store import read_table
from pycrush.mechanics import effective_modulus
from pycrush.run import make_driver
from scenes import config, jitter, placed_driver


def _config(area_radius="particle"):
    return config(specimen={"cylinder_diameter_mm": 40.0},
                  compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.6,
                               "snapshot_interval_mm": 0.6},
                  breakage={"enabled": True, "configuration": 4, "check_interval_s": 4.8e-6,
                            "area_radius": area_radius})


def _first_event(run_dir):
    return {k: v[0] for k, v in read_table(run_dir / "results.h5", "events").items()}


def _sigma(cfg, r):
    b = cfg.breakage
    return size_strength(2 * r, b.strength, b.reference_diameter, b.weibull_modulus)


def test_single_grain_breaks_at_predicted_plate_force(tmp_path, jitter_seed):
    cfg = _config()
    centres, radii = jitter([[0, 0, 1.5e-3]], [1.5e-3], jitter_seed)
    placed_driver(cfg, tmp_path, centres, radii, engine="lammps").run()
    b = cfg.breakage
    r = float(radii[0])
    f_lim = limit_force(_sigma(cfg, r), r, effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio))
    if not jitter_seed:
        assert f_lim == pytest.approx(469.0, abs=0.5)          # docs/breakage.md, a 3 mm grain
    ev = _first_event(tmp_path)
    assert ev["parent_id"] == 1 and ev["contact"] in (-1, -2)
    assert ev["force_limit"] == pytest.approx(f_lim, rel=1e-9)
    assert f_lim <= ev["force"] <= 1.02 * f_lim


@pytest.mark.parametrize("area_radius, expected", [("particle", 2), ("contact", 1)])
def test_of_two_grains_the_predicted_one_breaks_first(tmp_path, area_radius, expected, jitter_seed):
    # a column: a large grain on the bottom plate, a small one on top of it. The same force
    # runs through both contacts of each grain; predict the weakest contact of each. With the
    # particle's own R the small grain is weaker (F_lim ~ d^(2 - 9/m)); with R* of the contact
    # both share the pair's R* and the large grain, with the lower strength, goes first.
    # (a two-sphere column buckles under any sideways offset - no rolling resistance - so the
    # perturbed reruns move its grains along the axis only)
    cfg = _config(area_radius)
    centres, (rb, rs) = jitter([[0, 0, 1.8e-3], [0, 0, 2 * 1.8e-3 + 1.1e-3]], [1.8e-3, 1.1e-3],
                               jitter_seed, axes="z")
    placed_driver(cfg, tmp_path, centres, [rb, rs], engine="lammps").run()
    b = cfg.breakage
    e_star = effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio)
    pair = rb * rs / (rb + rs) if area_radius == "contact" else None
    lim_big = min(limit_force(_sigma(cfg, rb), rb, e_star), limit_force(_sigma(cfg, rb), pair or rb, e_star))
    lim_small = min(limit_force(_sigma(cfg, rs), rs, e_star), limit_force(_sigma(cfg, rs), pair or rs, e_star))
    assert expected == (1 if lim_big < lim_small else 2)   # the hand prediction
    ev = _first_event(tmp_path)
    assert ev["parent_id"] == expected
    assert ev["force"] == pytest.approx(min(lim_big, lim_small), rel=0.02)


def test_single_grain_protocol_table_follows_the_derived_weibull_law(tmp_path):
    """30 grains of 0.5-1.0 mm with Weibull strengths (modulus 10): each breaks at its own
    F_lim to 0.5 %, and the maximum-likelihood fit of F / d^2 recovers the modulus 10/3 and
    the size exponent -0.9 inside its 95 % intervals (docs/single-grain.md)."""
    cfg = config_from_dict({
        "run": {"name": "sg", "seed": 3},
        "protocol": {"name": "single_grain", "grains": 30},
        "specimen": {"particle_diameter_min_mm": 0.5, "particle_diameter_max_mm": 1.0},
        "compression": {"plate_speed_m_s": 0.05},
        # as inputs/single_grain.toml: a lone grain's contact unsoftened, so that the
        # strongest small grains reach F_lim at the calibrated modulus in A_F
        "material": {"shear_modulus_gpa": 30.0},
        "breakage": {"enabled": True, "strength_distribution": "weibull", "check_interval_s": 4e-7,
                     "comminution_limit": 0.0}})
    summary = make_driver(cfg, tmp_path, progress=False).run()
    assert summary["complete"]
    g = read_table(tmp_path / "results.h5", "grains")
    assert len(g["grain"]) == 30 and np.all(g["broken"] == 1)
    b = cfg.breakage
    e_star = effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio)
    np.testing.assert_allclose(g["force_limit"], limit_force(g["strength"], g["diameter"] / 2, e_star),
                               rtol=1e-12)
    assert np.all(g["force"] >= g["force_limit"]) and np.all(g["force"] < 1.005 * g["force_limit"])
    fit = weibull_fit(g["characteristic_stress"], g["diameter"], d0=b.reference_diameter)
    assert fit.modulus_ci[0] <= 10 / 3 <= fit.modulus_ci[1]
    assert fit.size_exponent_ci[0] <= -0.9 <= fit.size_exponent_ci[1]
