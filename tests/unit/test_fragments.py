"""Apollonian fragment library: exact geometry, counts, fractal dimension, rotations, patterns."""
import json

import numpy as np
import pytest

from pycrush.fragments import (PatternError, build_packing, load_pattern, place_fragments,
                               random_rotations, study_configuration)
from pycrush.fragments.apollonian import R1


def _tangency_errors(centres, radii, defining):
    errs = []
    for i, dfn in enumerate(defining):
        for j in dfn:
            if j == -2:
                continue
            if j == -1:    # internally tangent to the unit parent
                errs.append(abs(np.linalg.norm(centres[i]) - (1 - radii[i])))
            else:          # externally tangent to sphere j
                errs.append(abs(np.linalg.norm(centres[i] - centres[j]) - (radii[i] + radii[j])))
    return np.array(errs)


@pytest.mark.parametrize("layers", [1, 2, 3, 4, 5])
def test_every_sphere_tangent_to_its_four_and_no_overlap(layers):
    centres, radii, _, defining = build_packing(layers)
    if layers >= 2:
        errs = _tangency_errors(centres, radii, defining)
        assert len(errs) == 4 * (len(radii) - 4)
        assert errs.max() < 1e-12
    # first layer: mutually tangent and tangent to the parent
    d = np.linalg.norm(centres[:4, None] - centres[None, :4], axis=-1)
    assert np.allclose(d[~np.eye(4, dtype=bool)], 2 * R1, atol=1e-14, rtol=0)
    assert np.allclose(np.linalg.norm(centres[:4], axis=1) + R1, 1.0, atol=1e-14, rtol=0)
    gap = np.linalg.norm(centres[:, None] - centres[None], axis=-1) - (radii[:, None] + radii[None])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() > -1e-12
    assert (np.linalg.norm(centres, axis=1) + radii).max() < 1 + 1e-12


def test_study_counts_and_closed_forms():
    counts = [study_configuration(n).count for n in (4, 9, 21, 45)]
    assert counts == [4, 9, 21, 45]
    c4 = study_configuration(4)
    r1 = np.sqrt(6) - 2
    assert np.allclose(c4.radii, r1, rtol=0, atol=1e-15)
    assert c4.solid_fraction == pytest.approx(4 * r1 ** 3, rel=1e-14)
    assert c4.expansion_factor == pytest.approx((4 * r1 ** 3) ** (-1 / 3), rel=1e-14)
    # layer 2: Descartes reflections k = 4 k1 + 1 (centre) and k = 2 k1 - 1 (parent gaps)
    k1 = 1 / r1
    c9 = study_configuration(9)
    expected = sorted([r1] * 4 + [1 / (4 * k1 + 1)] + [1 / (2 * k1 - 1)] * 4)
    assert np.allclose(np.sort(c9.radii), expected, rtol=1e-13)
    assert c9.radius_min == pytest.approx(r1 * (np.sqrt(1.5) - 1), rel=1e-13)
    c45 = study_configuration(45)
    assert c45.expansion_factor == pytest.approx(1.157, abs=5e-4)
    assert c4.expansion_factor == pytest.approx(1.40, abs=5e-3)
    # s restores the parent's volume exactly
    for n in (4, 9, 21, 45):
        c = study_configuration(n)
        assert np.sum((c.expansion_factor * c.radii) ** 3) == pytest.approx(1.0, rel=1e-14)


def test_rule_is_a_parameter_and_deeper_configurations_exist():
    assert len(build_packing(5, "study")[1]) > 45
    assert len(build_packing(3, "all")[1]) > 21
    with pytest.raises(ValueError, match="rule"):
        build_packing(3, "largest")


def test_deep_packing_has_apollonian_fractal_dimension():
    # every sphere with r >= 0.01: a complete sample of the packing over a decade of radii
    _, radii, _, _ = build_packing(1000, "all", r_min=0.01)
    r = np.sort(radii)[::-1]
    n_larger = np.arange(1, len(r) + 1)
    sel = (r >= 0.01) & (r <= 0.1)
    slope = np.polyfit(np.log(r[sel]), np.log(n_larger[sel]), 1)[0]
    assert abs(-slope - 2.4739) < 0.02


def test_rotations_preserve_distances_and_are_uniform():
    rng = np.random.default_rng(7)
    rot = random_rotations(20000, rng)
    assert np.allclose(np.einsum("nji,njk->nik", rot, rot), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    cfg = study_configuration(21)
    centres, radii, parent = place_fragments(cfg, np.zeros((3, 3)) + [1.0, 2.0, 3.0],
                                             np.array([2.0, 2.0, 2.0]), rng)
    d_ref = np.linalg.norm(cfg.centres[:, None] - cfg.centres[None], axis=-1) * 2.0
    for p in range(3):
        c = centres[parent == p]
        assert np.allclose(np.linalg.norm(c[:, None] - c[None], axis=-1), d_ref, atol=1e-12)
        assert np.allclose(radii[parent == p], 2.0 * cfg.radii)
    # direction of a rotated fixed vector: uniform on the sphere. z-component uniform in [-1,1]
    # (Archimedes) and azimuth uniform: chi-square on 10 x 10 bins, fixed seed.
    u = rot @ np.array([0.0, 0.0, 1.0])
    zbin = np.minimum(((u[:, 2] + 1) / 2 * 10).astype(int), 9)
    abin = np.minimum(((np.arctan2(u[:, 1], u[:, 0]) + np.pi) / (2 * np.pi) * 10).astype(int), 9)
    counts = np.bincount(zbin * 10 + abin, minlength=100)
    expected = len(u) / 100
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 148.2  # 99 dof, p = 0.001
    # and a deliberately biased sampler fails the same test (the test has power)
    q = np.abs(u[:, 2])
    zb = np.minimum(((q + 1) / 2 * 10).astype(int), 9)
    biased = np.bincount(zb * 10 + abin, minlength=100)
    assert ((biased - expected) ** 2 / expected).sum() > 148.2


def test_placing_many_fragment_sets_is_vectorised():
    rng = np.random.default_rng(1)
    cfg = study_configuration(45)
    centres, radii, parent = place_fragments(cfg, rng.normal(size=(1000, 3)),
                                             rng.uniform(1, 2, 1000), rng)
    assert centres.shape == (45000, 3) and radii.shape == (45000,)
    assert np.all(np.bincount(parent) == 45)


def test_pattern_files(tmp_path):
    good = tmp_path / "two.json"
    good.write_text(json.dumps({"fragments": [[0.5, 0, 0, 0.5], [-0.5, 0, 0, 0.5]]}))
    cfg = load_pattern(good)
    assert cfg.count == 2 and cfg.solid_fraction == pytest.approx(0.25)
    csv = tmp_path / "three.csv"
    csv.write_text("x,y,z,r\n0.5,0,0,0.4\n-0.5,0,0,0.4\n0,0.6,0,0.3\n")
    assert load_pattern(csv).count == 3
    cases = {
        "overlap.json": ([[0.1, 0, 0, 0.5], [-0.1, 0, 0, 0.5]], "overlap"),
        "outside.json": ([[0.7, 0, 0, 0.5], [-0.5, 0, 0, 0.4]], "inside the parent"),
        "one.json": ([[0, 0, 0, 0.5]], "at least 2"),
        "negative.json": ([[0.5, 0, 0, -0.1], [-0.5, 0, 0, 0.4]], "radius"),
        "short.json": ([[0.5, 0, 0], [-0.5, 0, 0]], "four numbers"),
    }
    for name, (rows, msg) in cases.items():
        p = tmp_path / name
        p.write_text(json.dumps(rows))
        with pytest.raises(PatternError, match=msg):
            load_pattern(p)
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3")
    with pytest.raises(PatternError, match="json or .csv"):
        load_pattern(bad)
