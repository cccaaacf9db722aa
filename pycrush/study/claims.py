"""The paper's claims about the number of fragments per breakage, checked on a study.

Zhang et al. (2018) compare the four fragment configurations (4, 9, 21, 45 fragments) and
state how the results change with more fragments per breakage (docs/method.md, section 5).
For a study that varies ``breakage.configuration`` (and nothing else), each claim is checked
on the ensemble means over the breakage seeds: the change from the fewest to the most
fragments, d = m(45) - m(4) with se_d = sqrt(se_4^2 + se_45^2), is

- **held** when it goes the claimed way and Welch's t-test resolves it at 95 % (two-sided,
  with its degrees of freedom; see pycrush.analysis.ensemble),
- **contradicted** when it goes the other way, resolved alike,
- **not resolved** otherwise (the seeds scatter more than the configurations differ),

and whether the means change monotonically through the four configurations is reported
with it. Beside it, the trend through all four configurations on every run (Jonckheere-
Terpstra, exact, two-sided, 95 %: pycrush.analysis.ensemble.trend) gives a second verdict
that needs no standard error per configuration: it decides where one configuration has a
single run, and uses the middle configurations' runs too. Where every seed prepared its own
specimen (``[study].specimen = "per_seed"``), seed N of each configuration compresses the
same specimen, so the change is taken seed by seed (a paired t-test, ``pycrush.analysis.ensemble.paired``): the specimen-to-specimen scatter,
common to both ends, cancels (docs/paper-comparison.md measures it at 1.9x the seeds' in
events). With one seed per configuration no standard error exists: the verdict is then the
sign alone, marked "(one seed)". The generation claim ("no particle beyond generation 3") is
checked on every run.
"""
from __future__ import annotations

import numpy as np

from ..analysis.ensemble import CONFIDENCE, mean_se, mean_se_text, paired, trend, welch

# (headline key, claimed direction with more fragments, the claim in the paper's words)
CLAIMS = (
    ("alpha", "decreases", "the fractal dimension of the final gradation decreases"),
    ("relative_breakage", "increases", "the relative breakage B_r increases"),
    ("compression_index", "increases", "the compressibility (C_c after yield) increases"),
    ("p_mean_after_yield_MPa", "decreases", "the average particle stress after yield decreases"),
    ("events", "decreases", "the number of breakage events decreases"),
    ("anisotropy_final", "decreases", "the anisotropy at the end (Phi_1 - Phi_3) is lower"),
    ("contacts_final", "increases", "there are more contacts"),
    ("normal_force_mean_N", "decreases", "the normal contact forces are smaller"),
    ("coordination_peak", "shifts", "the peak of the coordination-number PDF shifts"),
    ("generation_max", "at most 3", "no particle goes beyond generation 3"),
)
KEY = "breakage.configuration"


def applies(keys: list[str]) -> bool:
    """The claims compare fragment configurations with everything else equal."""
    return list(keys) == [KEY]


def _verdict(direction: str, d: float, resolved: bool, one_seed: bool) -> str:
    if not np.isfinite(d):
        return "not defined"
    sign = {"increases": 1, "decreases": -1, "shifts": 0}[direction]
    if one_seed:
        if sign == 0:
            return ("held" if d != 0 else "not held") + " (one seed)"
        return ("held" if np.sign(d) == sign else "contradicted") + " (one seed)"
    if not resolved:
        return "not resolved"
    if sign == 0:
        return "held"
    return "held" if np.sign(d) == sign else "contradicted"


def _trend_verdict(direction: str, t: dict) -> str:
    if not np.isfinite(t["p"]):
        return "not defined"
    if not t["resolved"]:
        return "not resolved"
    sign = {"increases": 1, "decreases": -1, "shifts": 0}[direction]
    return "held" if sign == 0 or t["direction"] == sign else "contradicted"


def evaluate(runs: dict[int, list[dict]], seeds: dict[int, list[int]] | None = None) -> list[dict]:
    """``runs``: {fragments per breakage: [headline dict of each seed]}; ``seeds`` (the seed
    of each of those runs, same order) when seed N's runs share a specimen: the change is then
    tested seed by seed (and the trend by Page's test, seeds as blocks). One row per claim:
    claim, key, direction, per-configuration (mean, se, n), change (d, se), p (two-sided),
    test ("Welch" or "paired"), monotonic, verdict, and the trend through every
    configuration on every run: trend (pycrush.analysis.ensemble.trend's dict),
    trend_verdict."""
    order = sorted(runs)
    rows = []
    for key, direction, text in CLAIMS:
        ens = {n: mean_se([h.get(key, np.nan) for h in runs[n]]) for n in order}
        row = dict(claim=text, key=key, direction=direction, values=ens)
        if direction == "at most 3":
            highest = max((h.get(key, np.nan) for n in order for h in runs[n]), default=np.nan)
            row.update(change=(np.nan, np.nan), monotonic="–", trend_verdict="–",
                       verdict="not defined" if not np.isfinite(highest) else
                       ("held" if highest <= 3 else f"not held (generation {int(highest)} reached)"))
            rows.append(row)
            continue
        a, b = ens[order[0]], ens[order[-1]]
        w, test = welch(a, b), "Welch"
        if seeds is not None:
            lo, hi = order[0], order[-1]
            va = {s: h.get(key, np.nan) for s, h in zip(seeds[lo], runs[lo])}
            vb = {s: h.get(key, np.nan) for s, h in zip(seeds[hi], runs[hi])}
            common = sorted(set(va) & set(vb))
            w, test = paired([va[s] for s in common], [vb[s] for s in common]), "paired"
        d, se = (b[0] - a[0] if test == "Welch" else w["d"]), w["se"]
        means = np.array([ens[n][0] for n in order])
        steps = np.sign(np.diff(means))
        monotonic = ("–" if len(order) < 3 or not np.all(np.isfinite(means)) else
                     "yes" if (np.all(steps > 0) or np.all(steps < 0)) else "no")
        # the verdict's test is between the two ends: a middle configuration with one run
        # takes nothing from it (it is in the trend's test only)
        one_seed = min(a[2], b[2]) < 2
        t = trend([[h.get(key, np.nan) for h in runs[n]] for n in order],
                  blocks=None if seeds is None else [seeds[n] for n in order])
        row.update(change=(float(d), se), p=w["p"], test=test, monotonic=monotonic,
                   verdict=_verdict(direction, d, w["resolved"], one_seed),
                   trend=t, trend_verdict=_trend_verdict(direction, t))
        rows.append(row)
    return rows


def claims_table(rows: list[dict], fragments: list[int]) -> str:
    """Markdown table of :func:`evaluate`'s rows."""
    def pm(t):
        return mean_se_text(t[0], t[1])
    head = (["claim (more fragments per breakage:)"] + [f"{n} fragments" for n in fragments] +
            [f"change {fragments[0]} → {fragments[-1]}", "p", "test", "monotonic",
             f"verdict ({100 * CONFIDENCE:.0f} %)", "trend p (all runs)",
             f"trend verdict ({100 * CONFIDENCE:.0f} %)"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        d, se = r["change"]
        change = mean_se_text(d, se, signed=True)
        p = r.get("p", np.nan)
        t = r.get("trend", {})
        tp = t.get("p", np.nan)
        trend_p = "–" if not np.isfinite(tp) else f"{tp:.2g} ({t['method']})"
        lines.append("| " + " | ".join([r["claim"]] + [pm(r["values"][n]) for n in fragments] +
                                       [change, "–" if not np.isfinite(p) else f"{p:.2g}",
                                        r.get("test", "–"), r["monotonic"], r["verdict"],
                                        trend_p, r.get("trend_verdict", "–")]) + " |")
    return "\n".join(lines)
