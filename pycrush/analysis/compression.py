r"""One-dimensional compression curve e(log10 sigma_v) and its yield stress p_y.

Methods (``method=``):
- ``"bilinear"`` (default): two straight lines e = a + b log10 sigma fitted by least squares
  to the points before and after a split point; the split with the smallest total squared
  error wins, and p_y is where the two lines intersect (the usual construction for the
  yield of a crushable sand, cf. Casagrande's for clays).
- ``"max_curvature"``: p_y at the largest curvature kappa = |e''| / (1 + e'^2)^(3/2) of a
  smoothing spline through e(log10 sigma).
The compression index C_c = -de/dlog10(sigma_v) is the slope of a straight line through the
points above p_y (the normal compression line of a crushable sand).
The caller passes the loading points only: pycrush.analysis.run drops the start of loading
(the consolidation point, at the consolidation stress), which lies off the compression line.
"""
from __future__ import annotations

import warnings

import numpy as np

METHODS = ("bilinear", "max_curvature")
MAX_SPLINE_POINTS = 40   # the dense record is binned to this many points before the spline


def _binned(x: np.ndarray, e: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean (log10 sigma, e) in ``n`` equal bins of log10 sigma where there are more points.

    The dense record has hundreds of points, and the plate stress falls after each burst of
    breakage, so log10 sigma is not monotonic along the run: a smoothing spline through the
    raw points hit FITPACK's iteration limit on paper-scale runs (a warning, and a p_y of a
    poor fit). Binned means keep the curve's shape at the record's resolution."""
    if len(x) <= n:
        return x, e
    edges = np.linspace(x[0], x[-1], n + 1)
    k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n - 1)
    count = np.bincount(k, minlength=n)
    full = count > 0
    return (np.bincount(k, x, n)[full] / count[full], np.bincount(k, e, n)[full] / count[full])


def yield_stress(stress, void_ratio, method: str = "bilinear", min_points: int = 3) -> float:
    s = np.asarray(stress, float)
    e = np.asarray(void_ratio, float)
    keep = s > 0
    x, e = np.log10(s[keep]), e[keep]
    order = np.argsort(x)
    x, e = x[order], e[order]
    if method == "bilinear":
        best = (np.inf, np.nan)
        for k in range(min_points, len(x) - min_points + 1):
            p1 = np.polyfit(x[:k], e[:k], 1)
            p2 = np.polyfit(x[k:], e[k:], 1)
            sse = np.sum((np.polyval(p1, x[:k]) - e[:k]) ** 2) + np.sum((np.polyval(p2, x[k:]) - e[k:]) ** 2)
            if sse < best[0] and abs(p1[0] - p2[0]) > 1e-12:
                xi = (p2[1] - p1[1]) / (p1[0] - p2[0])
                best = (sse, xi)
        return float(10 ** best[1]) if np.isfinite(best[1]) else np.nan
    if method == "max_curvature":
        from scipy.interpolate import UnivariateSpline
        x, e = _binned(x, e, MAX_SPLINE_POINTS)
        if len(x) < 5:
            return np.nan
        with warnings.catch_warnings():
            # FITPACK warns (and returns a poor fit) when it cannot reach the smoothing
            # condition; such a p_y is not reported
            warnings.simplefilter("error", UserWarning)
            try:
                spl = UnivariateSpline(x, e, k=4, s=len(x) * np.var(e) * 1e-4)
            except UserWarning:
                return np.nan
        xs = np.linspace(x[0], x[-1], 500)
        d1, d2 = spl.derivative(1)(xs), spl.derivative(2)(xs)
        kappa = np.abs(d2) / (1 + d1 ** 2) ** 1.5
        inner = slice(25, -25)   # the spline's ends are poorly constrained
        return float(10 ** xs[inner][np.argmax(kappa[inner])])
    raise ValueError(f"method must be one of {METHODS}")


def compression_index(stress, void_ratio, p_y: float, min_points: int = 2) -> float:
    """C_c = -de/dlog10(sigma_v) fitted to the points with sigma_v > p_y (nan when fewer than
    ``min_points`` lie there)."""
    s = np.asarray(stress, float)
    e = np.asarray(void_ratio, float)
    above = np.isfinite(s) & (s > p_y) if np.isfinite(p_y) else np.zeros(len(s), bool)
    if above.sum() < min_points:
        return np.nan
    return float(-np.polyfit(np.log10(s[above]), e[above], 1)[0])


EVENT_BINS = (0, 1, 5, 10, 20)    # lower edges of the classes of events in a record interval


def stress_change_by_events(strain, stress, events, strain_from: float = 0.0,
                            bins=EVENT_BINS) -> dict:
    """How the plate stress changes over each interval of the dense compression record,
    against the breakage events in that interval: what makes the e-log sigma curve
    serrated after yield (the stress falls where a burst of breakage takes load-bearing
    grains out, and rises again as the plates reload the specimen).

    ``strain``, ``stress`` [Pa] and ``events`` (cumulative count) are the record's columns in
    its order; intervals ending at or below ``strain_from`` are left out (e.g. the elastic
    part before the first breakage). ``bins`` are the lower edges of the classes of events
    per interval (the last class open above). Returns ``intervals``, ``drops`` (intervals
    whose stress fell), ``drops_without_events``, ``correlation`` (Pearson, events per interval
    against the relative stress change; nan with fewer than 3 intervals or no spread),
    ``drop_median`` / ``drop_p90`` / ``drop_max`` (relative size of the falls, positive) and
    ``classes``: one dict per class with ``events_lo``, ``events_hi`` (inclusive; None for the
    open class), ``intervals``, ``mean_change`` (relative, mean over the intervals) and
    ``drop_share``."""
    eps = np.asarray(strain, float)
    s = np.asarray(stress, float)
    ev = np.asarray(events, float)
    if not (len(eps) == len(s) == len(ev)):
        raise ValueError(f"strain, stress and events differ in length ({len(eps)}, {len(s)}, "
                         f"{len(ev)})")
    keep = (eps[1:] > strain_from) & (s[:-1] > 0.0)
    change = (np.diff(s) / np.where(s[:-1] > 0.0, s[:-1], 1.0))[keep]
    per = np.diff(ev)[keep]
    fell = change < 0.0
    falls = -change[fell]
    spread = len(per) >= 3 and per.std() > 0 and change.std() > 0
    edges = list(bins)
    classes = []
    for i, lo in enumerate(edges):
        hi = edges[i + 1] - 1 if i + 1 < len(edges) else None
        m = (per >= lo) & ((per <= hi) if hi is not None else True)
        classes.append({"events_lo": lo, "events_hi": hi, "intervals": int(m.sum()),
                        "mean_change": float(change[m].mean()) if m.any() else np.nan,
                        "drop_share": float(fell[m].mean()) if m.any() else np.nan})
    pct = (lambda q: float(np.percentile(falls, q))) if len(falls) else (lambda q: np.nan)
    return {"intervals": int(len(change)), "drops": int(fell.sum()),
            "drops_without_events": int((fell & (per == 0)).sum()),
            "correlation": float(np.corrcoef(per, change)[0, 1]) if spread else np.nan,
            "drop_median": pct(50), "drop_p90": pct(90), "drop_max": pct(100),
            "classes": classes}
