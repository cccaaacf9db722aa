"""The paper's claims on fragment configurations, checked on synthetic ensembles."""
import pytest

from pycrush.study import claims


def _runs(values: dict[int, list[float]], key: str, **other):
    return {n: [dict({key: v}, **other) for v in vals] for n, vals in values.items()}


def _row(rows, key):
    return next(r for r in rows if r["key"] == key)


def test_a_resolved_decrease_holds_and_an_increase_contradicts():
    # alpha claimed to decrease: 2.6 -> 2.0 with a spread of 0.02 is resolved
    runs = _runs({4: [2.60, 2.62, 2.58], 9: [2.4, 2.42, 2.38], 21: [2.2, 2.22, 2.18],
                  45: [2.0, 2.02, 1.98]}, "alpha")
    r = _row(claims.evaluate(runs), "alpha")
    assert r["verdict"] == "held" and r["monotonic"] == "yes"
    assert r["change"][0] == pytest.approx(-0.6)
    runs = _runs({4: [2.0, 2.02, 1.98], 45: [2.6, 2.62, 2.58]}, "alpha")
    assert _row(claims.evaluate(runs), "alpha")["verdict"] == "contradicted"


def test_scatter_larger_than_the_change_is_not_resolved():
    runs = _runs({4: [0.10, 0.20, 0.15], 45: [0.16, 0.11, 0.21]}, "relative_breakage")
    assert _row(claims.evaluate(runs), "relative_breakage")["verdict"] == "not resolved"


def test_one_seed_gives_the_sign_only_and_says_so():
    runs = _runs({4: [300.0], 45: [200.0]}, "events")
    assert _row(claims.evaluate(runs), "events")["verdict"] == "held (one seed)"


def test_a_non_monotonic_change_is_reported():
    runs = _runs({4: [5.0, 5.1], 9: [6.0, 6.1], 21: [4.0, 4.1], 45: [3.0, 3.1]}, "normal_force_mean_N")
    r = _row(claims.evaluate(runs), "normal_force_mean_N")
    assert r["verdict"] == "held" and r["monotonic"] == "no"


def test_generation_claim_is_checked_on_every_run():
    runs = {4: [dict(generation_max=2), dict(generation_max=3)], 45: [dict(generation_max=1)]}
    assert _row(claims.evaluate(runs), "generation_max")["verdict"] == "held"
    runs[45].append(dict(generation_max=5))
    assert _row(claims.evaluate(runs), "generation_max")["verdict"] == "not held (generation 5 reached)"


def test_the_table_has_one_line_per_claim_and_applies_only_to_configurations():
    runs = _runs({4: [1.0, 1.1], 45: [2.0, 2.1]}, "alpha")
    table = claims.claims_table(claims.evaluate(runs), [4, 45])
    assert len(table.splitlines()) == 2 + len(claims.CLAIMS)
    assert "4 fragments" in table and "45 fragments" in table
    assert claims.applies(["breakage.configuration"])
    assert not claims.applies(["breakage.configuration", "breakage.strength_mpa"])
