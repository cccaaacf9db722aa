r"""Ensembles over seeds: mean, standard error, and whether a difference is resolved.

For n runs of a variant with values x_i: mean m = (1/n) sum x_i, standard error
se = s / sqrt(n) with the sample standard deviation s (n - 1 in the denominator; nan for
n = 1). A difference between two variants, d = m_b - m_a, has se_d = sqrt(se_a^2 + se_b^2)
(independent ensembles); it is *resolved* at the confidence CONFIDENCE (95 %) by Welch's
t-test: t = d / se_d with the Welch-Satterthwaite degrees of freedom
nu = se_d^4 / (se_a^4 / (n_a - 1) + se_b^4 / (n_b - 1)), resolved when the two-sided p-value
2 P(T_nu > |t|) < 1 - CONFIDENCE. With 2 seeds a side nu is 1-2 and |t| must exceed 4.3-12.7
(the former rule |d| > 2 se_d was a 70-80 % level there); with 10 a side about 2.1.
Curves (one value per snapshot, snapshots at the same displacement in every run) are
averaged snapshot by snapshot.

A trend through ordered variants (the fragment configurations 4 < 9 < 21 < 45) is tested on
every run at once by :func:`trend`: Jonckheere-Terpstra's statistic
S = sum over variant pairs k < l of sum_{i in k, j in l} sign(x_j - x_i), its two-sided p the
share of all assignments of the observed values to the variants (their sizes kept) whose
|S| is at least the observed one, exact where there are at most EXACT_LIMIT assignments,
else from PERMUTATIONS random ones (seeded: the same p every time). It needs no standard
error per variant, so a variant with one run counts, and it assumes no shape of the trend,
only its order. Where run N of every variant shares a specimen (blocks), Page's L test of
scipy ranks within each specimen instead.

Values that agree to round-off (a void ratio every run starts from, summed in another order)
are equal: a spread or a difference below ROUND_OFF x the magnitude counts as zero, so that
it is never reported as a resolved difference.
"""
from __future__ import annotations

import numpy as np

ROUND_OFF = 1e-12      # relative: far above float64 sums of a few thousand terms (~1e-13)
CONFIDENCE = 0.95      # of a "resolved" difference (Welch's t, two-sided)
EXACT_LIMIT = 200_000  # trend: enumerate every assignment up to this many (8 runs: <= 40,320)
PERMUTATIONS = 20_000  # trend: random assignments beyond it (p to about +-0.003 at 0.05)


def mean_se_text(m: float, se: float, single: str = "", signed: bool = False) -> str:
    """A mean and its standard error as a table shows them: 4 significant digits and 2 for
    the error, but counts of a thousand and more whole, with thousands separators
    ("6,171 ± 244", not "6171 ± 2.4e+02"); ``single`` follows a mean without an error (one
    run). ``signed``: a difference, with its sign and 3 significant digits. "–" for no
    value."""
    if not np.isfinite(m):
        return "–"
    big = abs(m) >= 1000.0
    text = (f"{m:+,.0f}" if signed else f"{m:,.0f}") if big else \
        (f"{m:+.3g}" if signed else f"{m:.4g}")
    if not np.isfinite(se):
        return text + single
    return text + " ± " + (f"{se:,.0f}" if big and se >= 10.0 else f"{se:.2g}")


def mean_se(values) -> tuple[float, float, int]:
    """(mean, standard error, n) of the finite values."""
    v = np.asarray([x for x in values if x is not None], float)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        return np.nan, np.nan, 0
    if n == 1:
        return float(v[0]), np.nan, 1
    m, s = float(v.mean()), float(v.std(ddof=1))
    if s <= ROUND_OFF * np.abs(v).max():
        s = 0.0
    return m, s / np.sqrt(n), n


def welch(a: tuple, b: tuple, confidence: float = CONFIDENCE) -> dict:
    """Welch's t-test of b - a for two (mean, se, n) tuples: d, se, t, df, p (two-sided) and
    resolved (p < 1 - confidence). Needs n >= 2 on both sides (else p and df are nan and
    nothing is resolved); equal values to round-off are no difference."""
    from scipy import stats
    d = b[0] - a[0]
    if abs(d) <= ROUND_OFF * max(abs(a[0]), abs(b[0])):
        d = 0.0
    se = float(np.hypot(a[1], b[1]))
    out = dict(d=float(d), se=se, t=np.nan, df=np.nan, p=np.nan, resolved=False)
    if not (np.isfinite(se) and a[2] >= 2 and b[2] >= 2):
        return out
    if se == 0.0:                       # no scatter on either side: any difference is exact
        out.update(p=0.0 if d != 0 else 1.0, resolved=d != 0)
        return out
    df = se ** 4 / (a[1] ** 4 / (a[2] - 1) + b[1] ** 4 / (b[2] - 1))
    t = d / se
    p = float(2 * stats.t.sf(abs(t), df))
    out.update(t=float(t), df=float(df), p=p, resolved=bool(p < 1 - confidence))
    return out


def paired(a, b, confidence: float = CONFIDENCE) -> dict:
    """Paired t-test of b - a for values matched run by run (a[i] and b[i] share their
    specimen): d = mean(b_i - a_i), se = sd(b_i - a_i) / sqrt(n), t with n - 1 degrees of
    freedom. What the pairs share cancels in b_i - a_i, so where the specimen scatters more
    than the breakage seeds this resolves what the unpaired test cannot. Pairs with a
    non-finite side are left out; fewer than two pairs give p = nan."""
    from scipy import stats
    a, b = np.asarray(a, float), np.asarray(b, float)
    keep = np.isfinite(a) & np.isfinite(b)
    diff = b[keep] - a[keep]
    n = len(diff)
    out = dict(d=float(diff.mean()) if n else np.nan, se=np.nan, t=np.nan, df=float(n - 1),
               p=np.nan, resolved=False, n=n)
    if n < 2:
        return out
    scale = max(np.abs(a[keep]).max(), np.abs(b[keep]).max())
    s = float(diff.std(ddof=1))
    if s <= ROUND_OFF * scale:
        d = 0.0 if abs(out["d"]) <= ROUND_OFF * scale else out["d"]
        out.update(d=d, se=0.0, p=0.0 if d != 0 else 1.0, resolved=d != 0)
        return out
    se = s / np.sqrt(n)
    t = out["d"] / se
    p = float(2 * stats.t.sf(abs(t), n - 1))
    out.update(se=float(se), t=float(t), p=p, resolved=bool(p < 1 - confidence))
    return out


def difference(a: tuple, b: tuple) -> tuple[float, float, bool]:
    """(b - a, its standard error, resolved by Welch's t at CONFIDENCE) for two
    (mean, se, n) tuples."""
    w = welch(a, b)
    return w["d"], w["se"], w["resolved"]


def curve_mean_se(curves) -> tuple[np.ndarray, np.ndarray]:
    """Snapshot-by-snapshot mean and standard error of curves (truncated to the shortest)."""
    curves = [np.asarray(c, float) for c in curves]
    if not curves:
        return np.zeros(0), np.zeros(0)
    n = min(len(c) for c in curves)
    c = np.array([c[:n] for c in curves])
    se = c.std(axis=0, ddof=1) / np.sqrt(len(c)) if len(c) > 1 else np.full(n, np.nan)
    return c.mean(axis=0), se


def _jt_statistic(x: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Centred Jonckheere-Terpstra S of each row of ``labels`` (assignments of the runs to
    ordered variants 0, 1, ...): sum over run pairs with label_i < label_j of
    sign(x_j - x_i), values equal to round-off counted as ties."""
    diff = x[None, :] - x[:, None]                          # [i, j] = x_j - x_i
    sign = np.where(np.abs(diff) <= ROUND_OFF * np.abs(x).max(), 0.0, np.sign(diff))
    out = np.empty(len(labels))
    for lo in range(0, len(labels), 2000):
        g = labels[lo:lo + 2000]
        out[lo:lo + 2000] = ((g[:, :, None] < g[:, None, :]) * sign).sum(axis=(1, 2))
    return out


def _assignments(sizes: list[int]) -> np.ndarray:
    """Every distinct assignment of sum(sizes) positions to variants of these sizes."""
    from itertools import combinations
    n = sum(sizes)
    rows = [np.full(n, -1)]
    for k, size in enumerate(sizes):
        grown = []
        for r in rows:
            free = np.flatnonzero(r < 0)
            for pick in combinations(free, size):
                g = r.copy()
                g[list(pick)] = k
                grown.append(g)
        rows = grown
    return np.array(rows)


def trend(groups, confidence: float = CONFIDENCE, blocks=None) -> dict:
    """Two-sided test of a monotonic trend through ordered variants, on every run.

    ``groups``: one sequence of values per variant, in the variants' order (non-finite
    values left out; variants left with none are dropped). Returns S (Jonckheere-Terpstra,
    centred: > 0 rising), direction (+1, -1 or 0), p, method ("exact", "permutations" or
    "Page") and resolved (p < 1 - confidence). Fewer than two variants or three runs: p nan.
    ``blocks``: for each variant the block (specimen) of each value; where every variant has
    a value in at least two common blocks, Page's L test (scipy.stats.page_trend_test, on
    those blocks, two-sided: twice the smaller one-sided p) is used instead, since a
    specimen's level, common to its block, would otherwise count as scatter (with blocks but
    fewer than three variants or two common blocks: p nan, the paired test is the one)."""
    from math import factorial
    keep = []
    for k, g in enumerate(groups):
        v = np.asarray([np.nan if x is None else x for x in g], float)
        ok = np.isfinite(v)
        if ok.any():
            b = None if blocks is None else np.asarray(blocks[k])[ok]
            keep.append((v[ok], b))
    out = dict(S=np.nan, direction=0, p=np.nan, method="–", resolved=False)
    if len(keep) < 2 or sum(len(v) for v, _ in keep) < 3:
        return out
    if blocks is not None:
        common = sorted(set.intersection(*[set(b.tolist()) for _, b in keep]))
        if len(common) < 2 or len(keep) < 3:
            return out                  # Page's L needs two blocks and three variants
        from scipy import stats
        data = np.array([[v[list(b).index(c)] for v, b in keep] for c in common])
        up = stats.page_trend_test(data).pvalue
        down = stats.page_trend_test(data[:, ::-1]).pvalue
        scale = np.abs(data).max()
        flat = np.ptp(data, axis=1).max() <= ROUND_OFF * scale if scale else True
        p = 1.0 if flat else float(min(1.0, 2 * min(up, down)))
        direction = 0 if flat else (1 if up < down else -1)
        out.update(S=np.nan, direction=direction, p=p, method="Page",
                   resolved=bool(p < 1 - confidence))
        return out
    x = np.concatenate([v for v, _ in keep])
    sizes = [len(v) for v, _ in keep]
    observed = np.repeat(np.arange(len(sizes)), sizes)
    s_obs = float(_jt_statistic(x, observed[None, :])[0])
    count = factorial(len(x))
    for size in sizes:
        count //= factorial(size)
    if count <= EXACT_LIMIT:
        null, method = _jt_statistic(x, _assignments(sizes)), "exact"
        p = float(np.mean(np.abs(null) >= abs(s_obs) - 1e-9))
    else:
        rng = np.random.default_rng(0)
        perms = np.array([rng.permutation(observed) for _ in range(PERMUTATIONS)])
        null, method = _jt_statistic(x, perms), "permutations"
        p = float((1 + np.sum(np.abs(null) >= abs(s_obs) - 1e-9)) / (1 + PERMUTATIONS))
    out.update(S=s_obs, direction=int(np.sign(s_obs)), p=min(p, 1.0), method=method,
               resolved=bool(p < 1 - confidence))
    return out
