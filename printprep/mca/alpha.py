"""Step 3 of the MCA: the alpha spectrum and the rules that pick alpha from it.

Alpha is always a radius in the cloud's units (not squared, not a percentage).

Rules
-----
median        the paper's default: the median circumradius
qX            the X quantile of the spectrum (q0.9)
<number>      a radius between the spectrum's minimum and maximum
all-points    smallest alpha whose kept simplices touch every point (MATLAB criticalAlpha 'all-points')
one-region    smallest alpha whose kept simplices touch every point and form one region
              (MATLAB criticalAlpha 'one-region'; regions joined through shared vertices)
auto          the solid rule: see ``auto_alpha``
"""

from __future__ import annotations

import re
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from printprep.errors import InputError
from printprep.mca.delaunay import Triangulation
from printprep.mca.facet_graph import Dual
from printprep.mca.regions import carve, solid_components
from printprep.mca.tuning import AUTO_ESCAPE, AUTO_LADDER, PLATEAU_TOLERANCE, SIGNIFICANT_REGION

__all__ = [
    "Spectrum", "spectrum", "parse_alpha", "rule_of", "resolve_alpha", "compared_alphas", "critical_all_points", "critical_one_region",
    "auto_alpha", "AUTO_LADDER",
]



@dataclass(frozen=True)
class Spectrum:
    """The circumradii of the non-flat simplices, sorted in descending order (the paper's order)."""

    radii: np.ndarray

    @property
    def min(self) -> float:
        return float(self.radii[-1])

    @property
    def max(self) -> float:
        return float(self.radii[0])

    @property
    def median(self) -> float:
        n = len(self.radii)  # sorted already: np.median would partition it again (45 ms at 1.8M)
        return float(self.radii[n // 2]) if n % 2 else float((self.radii[n // 2 - 1] + self.radii[n // 2]) / 2)

    def quantile(self, q: float) -> float:
        return float(np.quantile(self.radii, q))

    def describe(self) -> str:
        return f"[{self.min:.6g}, {self.max:.6g}] (median {self.median:.6g})"


def spectrum(tri: Triangulation) -> Spectrum:
    radii = tri.radius[~tri.flat]
    if len(radii) == 0:
        raise InputError("every simplex of the triangulation is flat; the points are degenerate")
    return Spectrum(np.sort(radii)[::-1])


def parse_alpha(text: str) -> str | float:
    """'auto' | 'median' | 'all-points' | 'one-region' | 'q0.9' | a positive number."""
    text = text.strip().lower()
    if text in ("auto", "median", "all-points", "one-region"):
        return text
    if re.fullmatch(r"q(0(\.\d+)?|1(\.0*)?)", text):
        return text
    try:
        value = float(text)
    except ValueError:
        raise InputError(
            f"alpha {text!r} is not understood; give auto, median, all-points, one-region, qX (0..1) or a radius"
        ) from None
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"alpha {text!r} must be a positive radius in the cloud's units")
    return value


def critical_all_points(tri: Triangulation) -> float:
    """Smallest alpha at which every point belongs to a kept simplex."""
    d1 = tri.simplices.shape[1]
    r = np.repeat(np.where(tri.flat, np.inf, tri.radius), d1)
    v = tri.simplices.ravel()
    best = np.full(len(tri.coords), np.inf)
    np.minimum.at(best, v, r)
    used = np.isfinite(best)
    return float(best[used].max())


def critical_one_region(tri: Triangulation, spec: Spectrum) -> float:
    """Smallest alpha (from the spectrum) at which all points form one region, by bisection."""
    lo_alpha = critical_all_points(tri)
    radii = spec.radii[::-1]  # ascending
    lo = int(np.searchsorted(radii, lo_alpha))
    hi = len(radii) - 1
    n = len(tri.coords)

    def one_region(alpha: float) -> bool:
        kept = tri.simplices[tri.radius <= alpha]
        rows = np.concatenate([kept[:, 0]] * (kept.shape[1] - 1))
        cols = np.concatenate([kept[:, k] for k in range(1, kept.shape[1])])
        graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n, n))
        count, labels = connected_components(graph.tocsr(), directed=False)
        used = np.zeros(n, bool)
        used[kept.ravel()] = True
        return len(np.unique(labels[used])) == 1

    if one_region(radii[lo]):
        return float(radii[lo])
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if one_region(radii[mid]):
            hi = mid
        else:
            lo = mid
    return float(radii[hi])


@dataclass
class AutoChoice:
    alpha: float
    multiple: float
    spacing: float
    ladder: list[dict[str, Any]]
    plateau: bool
    early: tuple[float, Any] | None = None  # (alpha, what ``meanwhile`` gave for it), see ``auto_alpha``


def auto_alpha(
    tri: Triangulation, dual: Dual, spacing: float, spec: Spectrum, meanwhile: Callable[[float], Any] | None = None
) -> AutoChoice:
    """The smallest alpha whose carved solid has stopped growing.

    For a surface sample, carving from outside with a small alpha leaks through the
    gaps between samples and leaves a hollow crust; once alpha spans the gaps the
    solid is sealed and its volume jumps to the object's. Beyond that, a larger
    alpha only bridges concavities: the volume creeps up. The rule walks a ladder of
    multiples of the median point spacing and takes the first rung whose volume is
    within PLATEAU_TOLERANCE of the next rung's, with the same number of
    significant regions (shells): sealed, and not yet bridging. When the rung below
    leaked, alpha is brought down to where the carving seals (``_sealing_alpha``): a rung
    over-shoots it by up to half a spacing, which bridges more (Spot 20k, seed 7: sealed at
    4.6 spacings against the rung's 5.0, surface 99th percentile 0.38% against 0.47%).

    ``meanwhile(alpha)``: work for the alpha a plateau proposes, run on this thread while the
    regions are counted on another (270k points: the regions' 0.19 s hidden); the last call's
    alpha and result are in ``AutoChoice.early``, for the caller to use if that alpha was chosen.
    """
    ladder: list[dict[str, Any]] = []
    alphas = [m * spacing for m in AUTO_LADDER if m * spacing < spec.max] + [spec.max]  # the top seals anything
    solids: list[np.ndarray] = []
    rows: list[tuple[float, float]] = []
    for alpha in alphas:
        solid = carve(dual, alpha)
        volume = float(tri.size[solid].sum())
        solids.append(solid)
        rows.append((alpha, volume))
        ladder.append({"alpha": alpha, "multiple": alpha / spacing, "volume": volume, "regions": None})
        if len(rows) >= 2:
            (a0, v0), (_, v1) = rows[-2], rows[-1]
            if v0 > 0 and v0 >= (1 - PLATEAU_TOLERANCE) * v1:  # regions only where the volume says plateau
                sealed = a0
                if len(rows) >= 3 and rows[-3][1] < (1 - PLATEAU_TOLERANCE) * v1:  # the rung below leaked
                    # the same test, between the rungs: the smallest alpha within the tolerance of the
                    # next rung's volume, with its number of regions
                    sealed = _sealing_alpha(tri, dual, rows[-3], a0, (1 - PLATEAU_TOLERANCE) * v1)
                # one components pass, on the smallest of the solids; the larger ones grow from it
                smallest = carve(dual, sealed) if sealed < a0 else solids[-2]
                with ThreadPoolExecutor(1) as pool:
                    counting = pool.submit(_Regions, tri, dual, smallest)
                    early = (sealed, meanwhile(sealed)) if meanwhile is not None else None  # sealed: the likely choice
                    regions = counting.result()
                r1 = regions.of(solids[-1])
                ladder[-1]["regions"] = r1
                if sealed < a0 and regions.count() == r1:
                    ladder.append({"alpha": sealed, "multiple": sealed / spacing, "volume": float(tri.size[smallest].sum()),
                                   "regions": r1, "sealing": True})
                    return AutoChoice(sealed, sealed / spacing, spacing, ladder, True, early)
                r0 = regions.of(solids[-2])
                ladder[-2]["regions"] = r0
                if r0 == r1:
                    return AutoChoice(a0, a0 / spacing, spacing, ladder, True, early)
        solids = solids[-2:]
    # No plateau: the largest multiple of the spacing that holds a solid; the spectrum's
    # top (about the convex hull) only when no multiple does (a handful of points).
    proper = [r for r in rows[:-1] if r[1] > 0]
    best = proper[-1] if proper else rows[-1]
    return AutoChoice(best[0], best[0] / spacing, spacing, ladder, False)


def _sealing_alpha(tri: Triangulation, dual: Dual, leaking_rung: tuple[float, float], sealed: float, target: float) -> float:
    """The smallest alpha in (leaking, sealed] whose carved solid holds ``target`` volume
    (``leaking_rung``: the rung below, (alpha, volume)).

    The solid at alpha is every simplex whose escape radius is at most alpha, so its volume
    grows in steps at the escape radii: sorting those between the two rungs finds the step
    exactly (the widest gap in the sampling, which the rung above over-shoots by up to a rung)."""
    leaking, base = leaking_rung
    esc = dual.escape(leaking, sealed)
    between = np.nonzero((esc > leaking) & (esc <= sealed))[0]
    order = between[np.argsort(esc[between], kind="stable")]
    grown = base + np.cumsum(tri.size[order])
    at = int(np.searchsorted(grown, target))
    return float(esc[order[at]]) if at < len(order) else sealed


class _Regions:
    """The solid regions holding at least SIGNIFICANT_REGION of a solid's volume, and those of any
    solid containing it without a components pass over the whole triangulation: the larger solid's
    regions are the smaller one's joined through the simplices it adds (a graph of those simplices
    and one node per region)."""

    def __init__(self, tri: Triangulation, dual: Dual, solid: np.ndarray) -> None:
        self.tri, self.dual, self.solid = tri, dual, solid
        self.n, self.labels = solid_components(dual, solid)
        self.volumes = np.bincount(self.labels[solid], weights=tri.size[solid], minlength=self.n)

    def count(self) -> int:
        return _significant(self.volumes)

    def of(self, larger: np.ndarray) -> int:
        """Significant regions of ``larger``, a solid that contains this one."""
        added = larger & ~self.solid
        if not added.any():
            return self.count()
        node = self.labels.copy()  # a region's simplices are its node; each added simplex is a node of its own
        node[added] = self.n + np.arange(int(added.sum()))
        a, b = self.dual.pair_a, self.dual.pair_b
        m = np.flatnonzero(larger[a] & larger[b] & (added[a] | added[b]))
        k = self.n + int(added.sum())
        graph = coo_matrix((np.ones(len(m), np.int8), (node[a[m]], node[b[m]])), shape=(k, k))
        _, joined = connected_components(graph.tocsr(), directed=False)
        weight = np.concatenate([self.volumes, self.tri.size[added]])
        return _significant(np.bincount(joined, weights=weight))


def _significant(volumes: np.ndarray) -> int:
    return int((volumes >= SIGNIFICANT_REGION * volumes.sum()).sum()) if len(volumes) else 0


def rule_of(alpha: str | float) -> str | float:
    """The alpha rule ('auto', 'median', ..., or a radius) of a user's text or number."""
    return parse_alpha(alpha) if isinstance(alpha, str) else parse_alpha(repr(float(alpha)))


def compared_alphas(rule: str | float, spacing: float) -> tuple[float, float]:
    """(lo, hi): the alphas a rule carves at, for ``Dual.prepare_escape``: a radius's solid is compared with
    auto's (whether its carving leaks), so it covers auto's too."""
    if rule == "auto":
        return AUTO_ESCAPE[0] * spacing, AUTO_ESCAPE[1] * spacing
    if isinstance(rule, float):
        return min(rule, AUTO_ESCAPE[0] * spacing), max(rule, AUTO_ESCAPE[1] * spacing)
    return 0.0, np.inf


def resolve_alpha(
    rule: str | float, tri: Triangulation, dual: Dual, spec: Spectrum, spacing: float, meanwhile: Callable[[float], Any] | None = None
) -> tuple[float, str, dict[str, Any]]:
    """(alpha, the rule's name, the rule's figures) for a rule of ``rule_of``; a number outside the spectrum is an InputError."""
    extra: dict[str, Any] = {}
    if rule == "auto":
        choice = auto_alpha(tri, dual, spacing, spec, meanwhile)
        extra = {"ladder": choice.ladder, "multiple_of_spacing": choice.multiple, "plateau": choice.plateau, "early": choice.early}
        return choice.alpha, "auto", extra
    if rule == "median":
        return spec.median, "median", extra
    if rule == "all-points":
        return critical_all_points(tri), "all-points", extra
    if rule == "one-region":
        return critical_one_region(tri, spec), "one-region", extra
    if isinstance(rule, str) and rule.startswith("q"):
        return spec.quantile(float(rule[1:])), rule, extra
    alpha = float(rule)
    if not (spec.min <= alpha <= spec.max):
        raise InputError(f"alpha {alpha:g} is outside the spectrum {spec.describe()} of this cloud (a radius in the cloud's units)")
    return alpha, "value", extra
