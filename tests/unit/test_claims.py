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


def test_a_middle_configuration_with_one_run_leaves_the_ends_welch_verdict():
    # 4 and 45 with two runs each are Welch's test; 9 with one run only enters the trend.
    # (It marked every verdict "one seed", by the sign alone, until 2026-12-24.)
    runs = _runs({4: [600.0, 640.0], 9: [420.0], 45: [200.0, 210.0]}, "events")
    r = _row(claims.evaluate(runs), "events")
    assert r["test"] == "Welch" and r["verdict"] == "held"
    runs = _runs({4: [0.10, 0.20], 9: [0.15], 45: [0.16, 0.11]}, "relative_breakage")
    assert _row(claims.evaluate(runs), "relative_breakage")["verdict"] == "not resolved"


def test_a_non_monotonic_change_is_reported():
    runs = _runs({4: [5.0, 5.1], 9: [6.0, 6.1], 21: [4.0, 4.1], 45: [3.0, 3.1]}, "normal_force_mean_N")
    r = _row(claims.evaluate(runs), "normal_force_mean_N")
    assert r["verdict"] == "held" and r["monotonic"] == "no"


def test_the_trend_verdict_uses_every_run_and_decides_where_a_configuration_has_one():
    # events fall through all four, 45 with one run: no Welch test, the trend decides
    runs = _runs({4: [600.0, 640.0], 9: [420.0, 400.0], 21: [300.0, 330.0], 45: [200.0]}, "events")
    r = _row(claims.evaluate(runs), "events")
    assert r["verdict"] == "held (one seed)"
    assert r["trend"]["method"] == "exact" and r["trend"]["p"] == pytest.approx(2 / 630)
    assert r["trend_verdict"] == "held"
    # B_r claimed to rise; falling in order is contradicted, shuffled is not resolved
    runs = _runs({4: [0.14, 0.139], 9: [0.125, 0.124], 21: [0.119, 0.118], 45: [0.117]},
                 "relative_breakage")
    assert _row(claims.evaluate(runs), "relative_breakage")["trend_verdict"] == "contradicted"
    runs = _runs({4: [0.14, 0.118], 9: [0.125, 0.139], 21: [0.119, 0.124], 45: [0.12]},
                 "relative_breakage")
    assert _row(claims.evaluate(runs), "relative_breakage")["trend_verdict"] == "not resolved"
    table = claims.claims_table(claims.evaluate(runs), [4, 9, 21, 45])
    assert "trend verdict (95 %)" in table and "(exact)" in table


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


def test_with_a_specimen_per_seed_the_change_is_tested_seed_by_seed():
    # events claimed to decrease: seed N's specimen sets the level (300-700), every specimen
    # crushes about 20 fewer with 45 fragments; unpaired the specimens hide it
    runs = _runs({4: [301.0, 498.0, 702.0, 405.0], 45: [280.0, 479.0, 680.0, 386.0]}, "events")
    assert _row(claims.evaluate(runs), "events")["verdict"] == "not resolved"
    r = _row(claims.evaluate(runs, seeds={4: [1, 2, 3, 4], 45: [1, 2, 3, 4]}), "events")
    assert r["test"] == "paired" and r["verdict"] == "held" and r["p"] < 0.01
    assert r["change"][0] == pytest.approx(-20.25)
    # seeds are matched by number, not by position
    r = _row(claims.evaluate(runs, seeds={4: [1, 2, 3, 4], 45: [2, 1, 4, 3]}), "events")
    assert r["verdict"] == "not resolved"


def test_the_study_report_pairs_seeds_only_when_each_seed_has_its_own_specimen():
    from types import SimpleNamespace
    from pycrush.study.report import claims_section
    events = {(4, 1): 301.0, (4, 2): 498.0, (4, 3): 702.0, (45, 1): 280.0, (45, 2): 479.0,
              (45, 3): 680.0}
    runs = [SimpleNamespace(name=f"c{n}/seed-{s}", values={claims.KEY: n}, seed=s)
            for (n, s) in events]
    heads = {f"c{n}/seed-{s}": {"events": v} for (n, s), v in events.items()}

    def events_row(mode):
        text = "\n".join(claims_section(SimpleNamespace(runs=runs, specimen_mode=mode), heads))
        return text, next(l for l in text.splitlines() if "breakage events decreases" in l)
    text, row = events_row("per_seed")
    assert "| paired |" in row and "| held |" in row and "seed by seed" in text
    text, row = events_row("shared")
    assert "| Welch |" in row and "| not resolved |" in row and "seed by seed" not in text


def test_neighbouring_variant_differences_are_paired_with_a_specimen_per_seed():
    from pycrush.analysis.ensemble import mean_se
    from pycrush.study.report import neighbour_differences
    a = {1: 301.0, 2: 498.0, 3: 702.0}
    b = {1: 280.0, 2: 479.0, 3: 680.0}                  # ~20 fewer on every specimen
    ens = {"A": {"events": mean_se(a.values())}, "B": {"events": mean_se(b.values())}}
    welch_row = neighbour_differences(["A", "B"], ens, ["events"])[0]
    assert welch_row[0] == "B − A" and "resolved" not in welch_row[1]
    paired_row = neighbour_differences(["A", "B"], ens, ["events"],
                                       {"A": {"events": a}, "B": {"events": b}})[0]
    assert paired_row[1].startswith("-20.7 ± ") and "**resolved**" in paired_row[1]
