r"""Apollonian sphere packings inside a unit parent sphere (exact construction, pure numpy).

Construction
------------
Five mutually tangent spheres form a Descartes configuration: the parent P (curvature
k = -1, centre 0) and four equal spheres of radius r1 = sqrt(6) - 2 at the vertices of a
regular tetrahedron at distance 1 - r1 from the centre (tangency: the tetrahedron edge
2 r1 = (1 - r1) sqrt(8/3) gives r1 (1 + sqrt(3/2)) = 1).

A *gap* is a set of four mutually tangent spheres {a, b, c, d} together with the fifth
sphere o of the Descartes configuration they were found in. The Soddy-Gossett relation
(sum k)^2 = 3 sum k^2 is quadratic in the fifth curvature; its two roots sum to
k_a + k_b + k_c + k_d, and the same linear relation holds for the curvature-weighted
centres (Lagarias, Mallows & Wilks 2002). So the sphere e filling the gap opposite o is,
exactly and without any search,

    k_e = k_a + k_b + k_c + k_d - k_o,
    k_e x_e = k_a x_a + k_b x_b + k_c x_c + k_d x_d - k_o x_o,

and it opens the four new gaps obtained by replacing one of a, b, c, d by e.

In 3D, unlike 2D, different gaps can lead to the *same* sphere: around three mutually
tangent spheres the chain of spheres tangent to all three closes after six (Soddy's
hexlet). A candidate that coincides with an existing sphere is therefore not added and
the gap is closed (deduplication on centres, tolerance far below any sphere size).

The study's configurations (rule ``"study"``)
---------------------------------------------
- layer 1: the 4 equal spheres                                      ->  4
- layer 2: all 5 gaps of the initial configuration (the central gap
  between the four, radius 0.101, and the 4 gaps against the parent,
  radius 0.290)                                                      ->  9
- layer 3: the gaps touching the parent opened by layer 2: each parent
  gap {P, L_i, L_j, L_k} filled by s opens {P, s, L_j, L_k} and two
  more, 4 x 3 = 12 spheres of radius 0.214                           -> 21
- layer 4: the 36 parent gaps opened by layer 3. 12 of them (each
  {P, t, L, L'} with t in layer 3) are closed by the neighbouring
  layer-3 sphere t' (the hexlet around P, L, L': L'', s, t, t', s', L''')
  and 24 hold new spheres of radius 0.140                            -> 45
Filling *every* gap at each layer gives 4, 9, 25, ... and "the N largest spheres" breaks
ties of equal spheres, so neither gives 4, 9, 21, 45. Rule ``"all"`` fills every gap at
every layer (a full Apollonian packing), optionally down to ``r_min``; both rules accept
any number of layers (configuration 5 and beyond).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

R1 = np.sqrt(6.0) - 2.0
RULES = ("study", "all")
STUDY_COUNTS = {1: 4, 2: 9, 3: 21, 4: 45}
_DEDUP_QUANTUM = 1e-7  # centres closer than this are the same sphere (radii here >= 1e-4)


@dataclass(frozen=True)
class FragmentConfiguration:
    """Fragments of a unit parent sphere (centre 0, radius 1).

    Attributes
    ----------
    name : label, e.g. ``"apollonian-45"`` or a file name.
    centres : (m, 3) float64, parent radii
    radii : (m,) float64, parent radii, as inscribed (before expansion)
    layer : (m,) int64, construction layer (0 for user patterns)
    """
    name: str
    centres: np.ndarray
    radii: np.ndarray
    layer: np.ndarray

    @property
    def count(self) -> int:
        return len(self.radii)

    @property
    def solid_fraction(self) -> float:
        """phi = sum r_i^3: the share of the parent's volume the fragments fill."""
        return float(np.sum(self.radii ** 3))

    @property
    def expansion_factor(self) -> float:
        """s = phi^(-1/3): the common radius factor that restores the parent's volume."""
        return self.solid_fraction ** (-1.0 / 3.0)

    @property
    def radius_min(self) -> float:
        return float(self.radii.min())

    @property
    def size_reduction(self) -> float:
        """Delta = sum_i w_i log10(1 / (s r_i)), w_i = (s r_i)^3 the fragments' mass shares:
        the decades of size one breakage takes off its parent's mass, on average by mass,
        the fragments grown back to the parent's mass. Hardin's breakage (B_t, the loss of
        breakage potential) of a specimen broken with this pattern alone is exactly Delta
        times the mass-weighted mean generation (pycrush/analysis/breakage_index.py)."""
        d = self.radii * self.expansion_factor
        return float(np.sum(d ** 3 * np.log10(1.0 / d)))

    def table_row(self) -> dict:
        return dict(name=self.name, fragments=self.count, solid_fraction=self.solid_fraction,
                    expansion_factor=self.expansion_factor, radius_min=self.radius_min,
                    radius_max=float(self.radii.max()),
                    radius_min_expanded=self.radius_min * self.expansion_factor,
                    size_reduction=self.size_reduction)


class _Packing:
    """Spheres (curvature, centre) of a growing packing with centre-based deduplication."""

    def __init__(self):
        d = 1.0 - R1
        tet = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3.0)
        self.k = [-1.0] + [1.0 / R1] * 4
        self.x = [np.zeros(3)] + [d * t for t in tet]
        self.layer = [0, 1, 1, 1, 1]
        self._index: dict[tuple, int] = {}
        for i in range(1, 5):   # the parent is never a candidate (negative curvature)
            self._register(i)

    def _keys(self, x):
        q = np.asarray(x) / _DEDUP_QUANTUM
        lo, hi = np.floor(q).astype(np.int64), np.ceil(q).astype(np.int64)
        for a in {lo[0], hi[0]}:
            for b in {lo[1], hi[1]}:
                for c in {lo[2], hi[2]}:
                    yield (int(a), int(b), int(c))

    def _register(self, i: int) -> None:
        self._index[tuple(np.round(np.asarray(self.x[i]) / _DEDUP_QUANTUM).astype(np.int64).tolist())] = i

    def find(self, k, x) -> int | None:
        """An existing sphere with the same centre and curvature (the parent shares its centre
        with the central sphere of layer 2, so centres alone are not enough)."""
        for key in self._keys(x):
            i = self._index.get(key)
            if i is not None and abs(self.k[i] - k) <= 1e-9 * abs(k):
                return i
        return None

    def candidate(self, gap):
        spheres, o = gap
        k = sum(self.k[i] for i in spheres) - self.k[o]
        kx = sum(self.k[i] * self.x[i] for i in spheres) - self.k[o] * self.x[o]
        return k, kx / k

    def add(self, k, x, layer) -> int:
        self.k.append(float(k))
        self.x.append(np.asarray(x, float))
        self.layer.append(layer)
        i = len(self.k) - 1
        self._register(i)
        return i


def _children(gap, e):
    spheres, _ = gap
    return [(tuple(e if j == i else j for j in spheres), i) for i in spheres]


def build_packing(layers: int, rule: str = "study", r_min: float = 0.0):
    """Build an Apollonian packing of the unit sphere layer by layer.

    Parameters
    ----------
    layers : number of layers (1 = the four equal spheres).
    rule : ``"study"`` (layer 2 fills all gaps, later layers only gaps touching the parent;
           gives 4, 9, 21, 45 for 1-4 layers) or ``"all"`` (every gap at every layer).
    r_min : spheres smaller than this are not added (and their gaps not explored). Since a
           sphere filling a gap is smaller than the gap's spheres, ``rule="all"`` with many
           layers and ``r_min > 0`` gives *every* sphere of the packing with r >= r_min.

    Returns
    -------
    (centres (m, 3), radii (m,), layer (m,), defining (m, 4) indices into the returned
    arrays of the 4 spheres each sphere is tangent to, -1 = the parent; rows of layer 1
    have -2 there since they are defined together).
    """
    if rule not in RULES:
        raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
    if layers < 1:
        raise ValueError("layers must be >= 1")
    pk = _Packing()
    defining = {i: (-2, -2, -2, -2) for i in range(1, 5)}
    gaps = [(tuple(i for i in range(5) if i != o), o) for o in range(5)]
    seen: set[frozenset] = set()
    for layer in range(2, layers + 1):
        if rule == "study" and layer >= 3:
            gaps = [g for g in gaps if 0 in g[0]]
        new_gaps = []
        for gap in gaps:
            key = frozenset(gap[0])
            if key in seen:                     # both Descartes partners already exist
                continue
            seen.add(key)
            k, x = pk.candidate(gap)
            if 1.0 / k < r_min:
                continue
            e = pk.find(k, x)
            if e is None:
                e = pk.add(k, x, layer)
                defining[e] = gap[0]
            elif rule == "study":
                continue                        # closed by an existing sphere (hexlet)
            # rule "all": the existing sphere still opens these gaps, which may hold spheres
            # reached from nowhere else
            new_gaps += _children(gap, e)
        gaps = new_gaps
        if not gaps:
            break
    n = len(pk.k)
    centres = np.array(pk.x[1:n])
    radii = 1.0 / np.array(pk.k[1:n])
    layer_arr = np.array(pk.layer[1:n], np.int64)
    # indices shift by one since the parent (index 0) is not returned
    dfn = np.array([[j - 1 if j >= 0 else j for j in defining[i]] for i in range(1, n)], np.int64)
    return centres, radii, layer_arr, dfn


@lru_cache(maxsize=None)
def study_configuration(n_fragments: int) -> FragmentConfiguration:
    """The configuration with 4, 9, 21 or 45 fragments (built once, then cached)."""
    layers = {v: k for k, v in STUDY_COUNTS.items()}.get(n_fragments)
    if layers is None:
        raise ValueError(f"configuration = {n_fragments}: must be one of "
                         f"{', '.join(map(str, STUDY_COUNTS.values()))} (or a pattern file)")
    return apollonian_configuration(layers)


@lru_cache(maxsize=None)
def apollonian_configuration(layers: int, rule: str = "study") -> FragmentConfiguration:
    centres, radii, layer, _ = build_packing(layers, rule)
    for a in (centres, radii, layer):
        a.setflags(write=False)
    return FragmentConfiguration(f"apollonian-{len(radii)}", centres, radii, layer)
