"""A grain between two plates breaks at the force the criterion predicts."""
import pytest

from pycrush.breakage.criterion import effective_modulus, limit_force
from pycrush.breakage.strength import size_strength
from pycrush.config import config_from_dict
from pycrush.io.store import read_table
from .scenes import PlacedGrains

pytestmark = pytest.mark.lammps


def _config(height_mm, displacement_mm, area_radius="particle"):
    return config_from_dict({
        "run": {"name": "grain", "seed": 1},
        "specimen": {"cylinder_diameter_mm": 40.0, "height_mm": height_mm,
                     "particle_diameter_min_mm": 2.0, "particle_diameter_max_mm": 4.0},
        "compression": {"plate_speed_m_s": 0.01, "displacement_mm": displacement_mm,
                        "snapshot_interval_mm": displacement_mm},
        "breakage": {"enabled": True, "configuration": 4, "check_interval": 5,
                     "area_radius": area_radius},
    })


def _first_event(run_dir):
    return {k: v[0] for k, v in read_table(run_dir / "results.h5", "events").items()}


def test_single_grain_breaks_at_predicted_plate_force(tmp_path):
    cfg = _config(height_mm=8.0, displacement_mm=0.6)
    d = 3e-3
    test = PlacedGrains(cfg, tmp_path, [[0, 0, d / 2]], [d / 2])
    test.run()
    b = cfg.breakage
    e_star = effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio)
    f_lim = limit_force(size_strength(d, b.strength, b.reference_diameter, b.weibull_modulus),
                        d / 2, e_star)
    ev = _first_event(tmp_path)
    assert ev["parent_id"] == 1 and ev["contact"] in (-1, -2)
    assert ev["force_limit"] == pytest.approx(f_lim, rel=1e-9)
    assert ev["force"] == pytest.approx(f_lim, rel=0.02)
    assert ev["force"] >= f_lim


@pytest.mark.parametrize("area_radius, expected", [("particle", 2), ("contact", 1)])
def test_of_two_grains_the_predicted_one_breaks_first(tmp_path, area_radius, expected):
    # a column: a large grain on the bottom plate, a small one on top of it. The same force
    # runs through both contacts of each grain; predict the weakest contact of each. With the
    # particle's own R the small grain is weaker (F_lim ~ d^(2 - 9/m)); with R* of the contact
    # both share the pair's R* and the large grain, with the lower strength, goes first.
    cfg = _config(height_mm=8.0, displacement_mm=0.6, area_radius=area_radius)
    rb, rs = 1.8e-3, 1.1e-3
    test = PlacedGrains(cfg, tmp_path, [[0, 0, rb], [0, 0, 2 * rb + rs]], [rb, rs])
    test.run()
    b = cfg.breakage
    e_star = effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio)
    sig = lambda r: size_strength(2 * r, b.strength, b.reference_diameter, b.weibull_modulus)
    pair = rb * rs / (rb + rs) if area_radius == "contact" else None
    lim_big = min(limit_force(sig(rb), rb, e_star), limit_force(sig(rb), pair or rb, e_star))
    lim_small = min(limit_force(sig(rs), rs, e_star), limit_force(sig(rs), pair or rs, e_star))
    assert expected == (1 if lim_big < lim_small else 2)   # the hand prediction
    ev = _first_event(tmp_path)
    assert ev["parent_id"] == expected
    assert ev["force"] == pytest.approx(min(lim_big, lim_small), rel=0.02)
