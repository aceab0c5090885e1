"""The QFTR model (paper §4, Eq. 9–14, 25–26; DESIGN §5).

A rule base is a struct of arrays, :class:`RuleArrays`, one row per rule (the chromosome of
paper Fig. 6). Trapezoids are ``(a, b, c, d)`` with ``a <= b <= c <= d`` (degenerate edges
allowed). ``window`` is the window half-size gene ``w`` (an index into the pattern's window
axis). ``q_tau`` follows DESIGN §5: 0 = existential (Eq. 13), 1 = universal (Eq. 14),
anything between = the proportional quantifier with ``q = q_tau`` (Eq. 12). ``f_tau`` is a
trapezoid on the lag axis ``λ = 1..Λ``. ``cls`` holds class codes (``recordings.CLASS_CODES``:
1 = mp, 2 = sp). ``confidence`` is Eq. 21's confidence, the weight δ of method W.

The degree of fulfilment (DOF) of rule ``r`` on segment ``i`` is (DESIGN §5)::

    DOF = min(μ_gap(gap), μ_nPoints(nPoints), μ_width(width), DOF_τ)
    FS(λ) = μ_Qs( mean_h μ_Fs(P[w, λ, h]) )                                   (Eq. 11)
    DOF_τ = μ_Qτ( Σ_λ min(FS(λ), μ_Fτ(λ)) / Σ_λ μ_Fτ(λ) )      0 < q_tau < 1  (Eq. 12)
    DOF_τ = max_λ min(FS(λ), μ_Fτ(λ))                           q_tau = 0     (Eq. 13)
    DOF_τ = min_λ max(FS(λ), 1 − μ_Fτ(λ))                       q_tau = 1     (Eq. 14)

the λ ranging over the support of F_τ.

**Decision (missing lags):** a lag whose pattern values are not all finite over the points
of the segment (the reference grid does not exist yet: the first frames of a run) is outside
the support of F_τ for that segment: it is left out of the sums of Eq. 12, the max of Eq. 13
and the min of Eq. 14. When no lag of the support remains, DOF_τ = 0 for all three
quantifiers (no evidence of motion; in particular the universal quantifier is *not* vacuously
true on an empty support).

Three implementations share these semantics:

* :func:`dof_matrix` — vectorized over many rules and many segments (the classifier and the
  genetic algorithm). The cheap propositions (gap, nPoints, width) are evaluated first, the
  temporal one only on the (rule, segment) pairs where they are non-zero and only on the
  lags of F_τ's support; with the numpy backend the mean membership of a trapezoid over a
  segment's points comes from sorted values and prefix sums (:func:`prepare_batch`, computed
  once per batch and reusable); the numba backend (used when numba is installed) compiles the
  same pruned evaluation into one pass over the pairs.
* :func:`dof_reference` — plain loops straight from the equations, the oracle of the tests.
* :func:`rule_dof` — one rule on one segment (also plain loops).

Inference (Eq. 25–26, DESIGN §5) is :func:`infer` (vectorized) / :func:`infer_reference`
(loops); :class:`QFTRClassifier` wraps a rule base for the :class:`~detection.PeopleDetector`.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field, fields
from typing import Any, Sequence

import numpy as np

from detection.patterns import SegmentBatch

__all__ = [
    "SLOPE",
    "SO",
    "MP",
    "SP",
    "CLASS_LABELS",
    "Rule",
    "RuleArrays",
    "PreparedBatch",
    "Classification",
    "QFTRClassifier",
    "trapezoid",
    "proportional",
    "prepare_batch",
    "dof_matrix",
    "update_dof_matrix",
    "infer",
    "rule_dof",
    "filtered_signal",
    "temporal_dof",
    "dof_reference",
    "infer_reference",
]

SLOPE = 0.2
"""Fixed slope s of the proportional quantifiers (DESIGN §5 decision, paper Fig. 4c)."""

SO, MP, SP = 0, 1, 2
"""Class codes (``recordings.model.CLASS_CODES``)."""

CLASS_LABELS = {SO: "static object", MP: "moving person", SP: "static person"}

_TRAPEZOIDS = ("gap", "n_points", "width", "f_s", "f_tau")
_SCALARS = ("window", "q_s", "q_tau", "cls", "confidence")

# Below this edge width the prefix-sum formula loses precision (eps / width); such pairs are
# evaluated point by point instead.
_NARROW_EDGE = 1e-4


# --------------------------------------------------------------------------------------------
# Rules
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Rule:
    """One QFTR (paper Fig. 3, the chromosome of Fig. 6) in readable form."""

    gap: tuple[float, float, float, float]
    n_points: tuple[float, float, float, float]
    width: tuple[float, float, float, float]
    window: int
    f_s: tuple[float, float, float, float]
    q_s: float
    q_tau: float
    f_tau: tuple[float, float, float, float]
    cls: int = MP
    confidence: float = 1.0


@dataclass(eq=False)
class RuleArrays:
    """R rules as a struct of arrays (the GA population and the classifier's rule base)."""

    gap: np.ndarray  # (R, 4) trapezoid, m
    n_points: np.ndarray  # (R, 4) trapezoid, points
    width: np.ndarray  # (R, 4) trapezoid, m
    window: np.ndarray  # (R,) int, window half-size w
    f_s: np.ndarray  # (R, 4) trapezoid on [0, 1] (the P_new label, e.g. "high")
    q_s: np.ndarray  # (R,) spatial proportional quantifier parameter q in [0, 1]
    q_tau: np.ndarray  # (R,) temporal quantifier gene in [0, 1] (0 ∃, 1 ∀)
    f_tau: np.ndarray  # (R, 4) trapezoid on the lag axis 1..Λ
    cls: np.ndarray  # (R,) int class code (1 mp, 2 sp)
    confidence: np.ndarray  # (R,) float weight δ (Eq. 21), 1 when unknown

    def __len__(self) -> int:
        return int(self.cls.shape[0])

    @staticmethod
    def empty() -> "RuleArrays":
        """A rule base without rules (everything is classified ``so``)."""
        return RuleArrays.from_rules([])

    @staticmethod
    def from_rules(rules: Sequence[Rule]) -> "RuleArrays":
        """Stack :class:`Rule` records into arrays."""
        def trap(name: str) -> np.ndarray:
            return np.array([getattr(r, name) for r in rules], dtype=np.float64).reshape(-1, 4)

        def vec(name: str, dtype: type) -> np.ndarray:
            return np.array([getattr(r, name) for r in rules], dtype=dtype).reshape(-1)

        return RuleArrays(gap=trap("gap"), n_points=trap("n_points"), width=trap("width"),
                          window=vec("window", np.int64), f_s=trap("f_s"), q_s=vec("q_s", float),
                          q_tau=vec("q_tau", float), f_tau=trap("f_tau"),
                          cls=vec("cls", np.int64), confidence=vec("confidence", float))

    def rule(self, i: int) -> Rule:
        """Row ``i`` as a :class:`Rule`."""
        def t(a: np.ndarray) -> tuple[float, float, float, float]:
            return (float(a[i, 0]), float(a[i, 1]), float(a[i, 2]), float(a[i, 3]))

        return Rule(gap=t(self.gap), n_points=t(self.n_points), width=t(self.width),
                    window=int(self.window[i]), f_s=t(self.f_s), q_s=float(self.q_s[i]),
                    q_tau=float(self.q_tau[i]), f_tau=t(self.f_tau), cls=int(self.cls[i]),
                    confidence=float(self.confidence[i]))

    def rules(self) -> list[Rule]:
        """All rows as :class:`Rule` records."""
        return [self.rule(i) for i in range(len(self))]

    def take(self, rows: np.ndarray | Sequence[int]) -> "RuleArrays":
        """The rule base of the given rows (indices or boolean mask), as copies."""
        idx = np.asarray(rows)
        return RuleArrays(**{f.name: np.array(getattr(self, f.name)[idx]) for f in fields(self)})

    def copy(self) -> "RuleArrays":
        return RuleArrays(**{f.name: np.array(getattr(self, f.name)) for f in fields(self)})

    @staticmethod
    def concatenate(parts: Sequence["RuleArrays"]) -> "RuleArrays":
        """Stack rule bases row-wise."""
        if not parts:
            return RuleArrays.empty()
        return RuleArrays(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                             for f in fields(RuleArrays)})

    def problems(self, windows: int | None = None) -> list[tuple[int, str, str]]:
        """Every invalid value as ``(rule index, field, message)``; empty when valid.

        ``windows`` is the number of window half-sizes available (``W + 1``); when given,
        ``window`` must lie in ``0..windows-1``.
        """
        R = len(self)
        out: list[tuple[int, str, str]] = []
        for name in _TRAPEZOIDS:
            arr = np.asarray(getattr(self, name))
            if arr.shape != (R, 4):
                out.append((-1, name, f"shape {arr.shape}, expected ({R}, 4)"))
        for name in _SCALARS:
            arr = np.asarray(getattr(self, name))
            if arr.shape != (R,):
                out.append((-1, name, f"shape {arr.shape}, expected ({R},)"))
        if out:
            return out
        for i in range(R):
            for name in _TRAPEZOIDS:
                arr = getattr(self, name)
                a, b, c, d = (float(v) for v in arr[i])
                if not all(math.isfinite(v) for v in (a, b, c, d)):
                    out.append((i, name, f"trapezoid {_fmt4(arr[i])} has a non-finite value"))
                elif not a <= b <= c <= d:
                    out.append((i, name, f"trapezoid {_fmt4(arr[i])} out of order "
                                         "(need a <= b <= c <= d)"))
            w = int(self.window[i])
            if w < 0 or (windows is not None and w >= windows):
                top = "" if windows is None else f"..{windows - 1}"
                out.append((i, "window", f"window {w} out of range 0{top}"))
            for name in ("q_s", "q_tau", "confidence"):
                v = float(getattr(self, name)[i])
                if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                    out.append((i, name, f"{v!r} not in [0, 1]"))
            if int(self.cls[i]) not in (MP, SP):
                out.append((i, "cls", f"class code {int(self.cls[i])} is not mp (1) or sp (2)"))
        return out


def _fmt4(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"


# --------------------------------------------------------------------------------------------
# Membership functions and quantifiers
# --------------------------------------------------------------------------------------------

def trapezoid(x: np.ndarray | float, a: Any, b: Any, c: Any, d: Any) -> np.ndarray:
    """Trapezoidal membership μ(x; a, b, c, d), broadcasting (DESIGN §5).

    μ = 1 on ``b <= x <= c``, ``(x − a)/(b − a)`` on ``a < x < b``, ``(d − x)/(d − c)`` on
    ``c < x < d``, 0 elsewhere (NaN included). Degenerate edges are allowed: with ``a == b``
    the left edge is vertical and μ = 1 from ``b`` on (μ(b) = 1); likewise ``c == d``.
    """
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        # the same expressions as the piecewise definition: (x − a)/(b − a) is exactly 1 at
        # x = b and >= 1 beyond (IEEE subtraction and division are monotone), < 0 left of a;
        # a vertical edge gives ±inf, clipped; 0/0 only at a vertical edge's own point
        rise = (x - a) / np.subtract(b, a)
        fall = (np.subtract(d, x)) / np.subtract(d, c)
        mu = np.clip(np.fmin(rise, fall), 0.0, 1.0)
    nan = np.isnan(mu)
    if nan.any():  # x NaN (→ 0) or x = a = b = c = d (a crisp point, → 1)
        mu = np.where(nan, (x == b) & (x == c), mu)
    return mu


def proportional(p: np.ndarray | float, q: Any, slope: float = SLOPE) -> np.ndarray:
    """Proportional quantifier μ_Q(p) with parameter q and fixed slope s (paper Fig. 4c).

    0 for ``p <= q − s``, 1 for ``p >= q``, linear between.
    """
    return np.clip((np.asarray(p, dtype=np.float64) - (np.asarray(q) - slope)) / slope, 0.0, 1.0)


# --------------------------------------------------------------------------------------------
# Vectorized evaluation
# --------------------------------------------------------------------------------------------

class PreparedBatch:
    """A :class:`SegmentBatch` with the sorted per-(segment, window, lag) point values and
    their prefix sums, computed on first use (the numpy backend) and then reused by every
    :func:`dof_matrix` call on the same batch.

    ``sorted_values`` is ``(n·(W+1)·Λ, H)``: the segment's points at that window and lag in
    increasing order, ``+inf`` past the segment's last point (and in place of NaN);
    ``prefix`` is ``(rows, H+1)``, the running sums of the finite sorted values; ``available`` is ``(n, W+1, Λ)``: the lag has a
    finite value at every point of the segment.
    """

    def __init__(self, batch: SegmentBatch) -> None:
        self.batch = batch
        self._tables: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._available: tuple[np.ndarray, np.ndarray] | None = None

    def _avail(self) -> tuple[np.ndarray, np.ndarray]:
        if self._available is None:
            b = self.batch
            H = b.pnew.shape[3]
            npts = np.asarray(b.n_points, dtype=np.int64)
            inside = np.arange(H)[None, :] < npts[:, None]  # (n, H)
            available = (np.all(np.isfinite(b.pnew) | ~inside[:, None, None, :], axis=3)
                         & (npts > 0)[:, None, None])
            self._available = (available, np.maximum(npts, 1).astype(np.float64))
        return self._available

    def __len__(self) -> int:
        return len(self.batch)

    def _build(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self._tables is None:
            b = self.batch
            P = np.asarray(b.pnew, dtype=np.float64)
            n, W1, L, H = P.shape
            npts = np.asarray(b.n_points, dtype=np.int64)
            inside = np.arange(H)[None, :] < npts[:, None]  # (n, H)
            finite = np.isfinite(P)
            available, n_points = self._avail()
            vals = np.where(finite & inside[:, None, None, :], P, np.inf).reshape(n * W1 * L, H)
            vals.sort(axis=1)
            prefix = np.zeros((n * W1 * L, H + 1))
            np.cumsum(np.where(np.isfinite(vals), vals, 0.0), axis=1, out=prefix[:, 1:])
            self._tables = (vals, prefix, available, n_points)
        return self._tables

    @property
    def sorted_values(self) -> np.ndarray:
        return self._build()[0]

    @property
    def prefix(self) -> np.ndarray:
        return self._build()[1]

    @property
    def available(self) -> np.ndarray:
        return self._avail()[0]

    @property
    def n_points(self) -> np.ndarray:
        """(n,) float64, at least 1 (0-point segments are never available)."""
        return self._avail()[1]


def prepare_batch(batch: SegmentBatch | PreparedBatch) -> PreparedBatch:
    """Wrap a batch for repeated :func:`dof_matrix` calls: the sorted values and prefix sums
    of the numpy backend (DESIGN §6 speed notes) are built once, on first use."""
    if isinstance(batch, PreparedBatch):
        return batch
    return PreparedBatch(batch)


def _count(flat: np.ndarray, H: int, base: np.ndarray, t: np.ndarray, strict: bool) -> np.ndarray:
    """Per row of sorted values: how many are ``< t`` (strict) or ``<= t``.

    Branchless binary search (lower bound), exact comparisons, vectorized over rows:
    ``flat`` is the sorted ``(rows, H)`` array raveled, ``base`` the rows' offsets into it.
    """
    if H == 0:
        return np.zeros(base.shape, dtype=np.int64)
    less = np.less if strict else np.less_equal
    pos = base.copy()
    size = H
    while size > 1:
        half = size >> 1
        np.add(pos, half, out=pos, where=less(flat[pos + half], t))
        size -= half
    pos += less(flat[pos], t)
    pos -= base
    return pos


def _mean_membership(pb: PreparedBatch, rows: np.ndarray, trap: np.ndarray,
                     seg: np.ndarray) -> np.ndarray:
    """mean_h μ_Fs(P[i, w, λ, h]) for the ``rows`` (N,) of sorted values, ``trap`` (N, 4),
    ``seg`` (N,) the segment of each row."""
    flat = pb.sorted_values.reshape(-1)
    H = pb.sorted_values.shape[1]
    a, b, c, d = trap[:, 0], trap[:, 1], trap[:, 2], trap[:, 3]
    base = rows * H
    le_a = _count(flat, H, base, a, strict=False)
    lt_b = _count(flat, H, base, b, strict=True)
    le_c = _count(flat, H, base, c, strict=False)
    lt_d = _count(flat, H, base, d, strict=True)
    pre = pb.prefix.reshape(-1)
    base = rows * (H + 1)
    n_plateau = np.maximum(le_c - lt_b, 0)
    n_rise = np.maximum(lt_b - le_a, 0)
    n_fall = np.maximum(lt_d - le_c, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        s_rise = pre[base + np.maximum(lt_b, le_a)] - pre[base + le_a]
        s_fall = pre[base + np.maximum(lt_d, le_c)] - pre[base + le_c]
        rise = np.where(n_rise > 0, (s_rise - a * n_rise) / (b - a), 0.0)
        fall = np.where(n_fall > 0, (d * n_fall - s_fall) / (d - c), 0.0)
    total = n_plateau + np.clip(rise, 0.0, n_rise) + np.clip(fall, 0.0, n_fall)
    return total / pb.n_points[seg]


def _mean_membership_direct(pb: PreparedBatch, rows: np.ndarray, trap: np.ndarray,
                            seg: np.ndarray) -> np.ndarray:
    """The same mean, point by point from the raw pattern rows (NaN padding has μ = 0);
    used for very narrow F_s edges, where the prefix-sum formula would lose precision."""
    P = pb.batch.pnew
    vals = P.reshape(-1, P.shape[3])[rows]  # (N, H)
    mu = trapezoid(vals, *(trap[:, k, None] for k in range(4)))
    return mu.sum(axis=1) / pb.n_points[seg]


def _temporal(fs: np.ndarray, m: np.ndarray, q_tau: np.ndarray, slope: float) -> np.ndarray:
    """DOF_τ of Eq. 12–14 for K pairs: ``fs`` (K, Λ) the filtered signal, ``m`` (K, Λ) μ_Fτ
    already zero outside the available support, ``q_tau`` (K,)."""
    msum = m.sum(axis=1)
    inter = np.minimum(fs, m)
    exist = inter.max(axis=1, initial=0.0)
    univ = np.where(m > 0, np.maximum(fs, 1.0 - m), 1.0).min(axis=1, initial=1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        prop = proportional(inter.sum(axis=1) / msum, q_tau, slope)
    out = np.where(q_tau <= 0.0, exist, np.where(q_tau >= 1.0, univ, prop))
    return np.where(msum > 0, out, 0.0)


def _check(rules: RuleArrays, batch: SegmentBatch) -> None:
    npts = np.asarray(batch.n_points)
    vals = _compact_values(batch)
    if vals is not None:  # compact: the rows are the points, Σ nPoints of them
        if len(batch) and (int(npts.min()) < 0 or int(npts.sum()) != vals.shape[0]):
            raise ValueError(f"batch n_points must be >= 0 and add up to the {vals.shape[0]} "
                             "rows of its compact patterns")
    elif len(batch) and (int(npts.min()) < 0 or int(npts.max()) > batch.pnew.shape[3]):
        raise ValueError(f"batch n_points out of range 0..{batch.pnew.shape[3]} "
                         "(the pattern's point axis)")
    if len(rules) and (int(rules.window.min()) < 0 or int(rules.window.max()) >= batch.windows):
        bad = int(np.flatnonzero((rules.window < 0) | (rules.window >= batch.windows))[0])
        raise ValueError(f"rule {bad}: window {int(rules.window[bad])} out of range "
                         f"0..{batch.windows - 1} of the batch's patterns")


def dof_matrix(rules: RuleArrays, batch: SegmentBatch | PreparedBatch, *,
               rows: np.ndarray | Sequence[int] | None = None, slope: float = SLOPE,
               backend: str = "auto", chunk: int = 32768) -> np.ndarray:
    """Degree of fulfilment of every rule on every segment (Eq. 10–14), vectorized.

    Parameters
    ----------
    rules : RuleArrays
        R rules.
    batch : SegmentBatch or PreparedBatch
        n segments; with the numpy backend, pass :func:`prepare_batch`'s result to reuse the
        sorted values across calls (the genetic algorithm evaluates the same examples every
        generation).
    rows : indices or boolean mask, optional
        Evaluate only these rules (the result then has one row per selected rule).
    slope : float
        Slope s of the proportional quantifiers.
    backend : {"auto", "numpy", "numba"}
        ``"numpy"``: cheap propositions first, then the temporal proposition on the pairs
        where they are non-zero, with the mean memberships from sorted values and prefix
        sums. ``"numba"``: the same pruned evaluation compiled (one pass over the pairs,
        point loops; needs numba). ``"auto"``: numba when installed, else numpy. All agree
        with :func:`dof_reference` to rounding.
    chunk : int
        Pairs evaluated at once in the temporal proposition (numpy backend; bounds memory).

    Returns
    -------
    (R, n) float64 in [0, 1].
    """
    if rows is not None:
        rules = rules.take(rows)
    raw = batch.batch if isinstance(batch, PreparedBatch) else batch
    _check(rules, raw)
    if backend == "auto":
        backend = "numba" if _numba_kernel() is not None else "numpy"
    if backend == "numba":
        return _dof_matrix_numba(rules, raw, slope)
    if backend != "numpy":
        raise ValueError(f"backend must be 'auto', 'numpy' or 'numba', not {backend!r}")
    pb = prepare_batch(batch)
    b = pb.batch
    R, n = len(rules), len(b)
    # cheap propositions (5)-(7): gap on every pair, nPoints and width only where the
    # previous ones are non-zero; pairs in segment-major order (memory locality below)
    mu_gap = trapezoid(b.gap[:, None], *(rules.gap[None, :, k] for k in range(4)))  # (n, R)
    s_idx, r_idx = np.nonzero(mu_gap > 0)
    cheap = mu_gap[s_idx, r_idx]
    for feature, name in ((b.n_points.astype(np.float64), "n_points"), (b.width, "width")):
        t = getattr(rules, name)[r_idx]
        np.minimum(cheap, trapezoid(feature[s_idx], t[:, 0], t[:, 1], t[:, 2], t[:, 3]),
                   out=cheap)
        keep = cheap > 0
        s_idx, r_idx, cheap = s_idx[keep], r_idx[keep], cheap[keep]
    out = np.zeros((R, n))
    if r_idx.size == 0:
        return out
    L = b.lags
    W1 = b.windows
    lags = np.arange(1, L + 1, dtype=np.float64)
    mu_tau = trapezoid(lags[None, :], *(rules.f_tau[:, k, None] for k in range(4)))  # (R, Λ)
    narrow_rule = (((rules.f_s[:, 1] - rules.f_s[:, 0]) > 0)
                   & ((rules.f_s[:, 1] - rules.f_s[:, 0]) < _NARROW_EDGE)) | \
                  (((rules.f_s[:, 3] - rules.f_s[:, 2]) > 0)
                   & ((rules.f_s[:, 3] - rules.f_s[:, 2]) < _NARROW_EDGE))
    for start in range(0, r_idx.size, chunk):
        r = r_idx[start:start + chunk]
        s = s_idx[start:start + chunk]
        w = rules.window[r]
        m = mu_tau[r] * pb.available[s, w]  # μ_Fτ on the available support, (K, Λ)
        # FS is needed only on the support (Eq. 12–14 never read it elsewhere)
        k, j = np.nonzero(m > 0)
        rows = (s[k] * W1 + w[k]) * L + j
        trap = rules.f_s[r[k]]
        mean = _mean_membership(pb, rows, trap, s[k])
        nr = narrow_rule[r[k]]
        if nr.any():
            mean[nr] = _mean_membership_direct(pb, rows[nr], trap[nr], s[k][nr])
        fs = np.zeros(m.shape)
        fs[k, j] = proportional(mean, rules.q_s[r[k]], slope)  # Eq. 11
        dof_t = _temporal(fs, m, rules.q_tau[r], slope)
        out[r, s] = np.minimum(cheap[start:start + chunk], dof_t)
    return out


def update_dof_matrix(rules: RuleArrays, batch: SegmentBatch | PreparedBatch,
                      cached: np.ndarray, stale: np.ndarray | Sequence[int], *,
                      slope: float = SLOPE) -> np.ndarray:
    """:func:`dof_matrix` reusing cached rows: rows ``stale`` (indices or boolean mask) are
    recomputed, every other row is copied from ``cached`` (R, n). Returns a new array."""
    cached = np.asarray(cached, dtype=np.float64)
    if cached.shape != (len(rules), len(batch)):
        raise ValueError(f"cached DOF matrix has shape {cached.shape}, expected "
                         f"{(len(rules), len(batch))}")
    out = cached.copy()
    idx = np.asarray(stale)
    if idx.dtype == bool:
        idx = np.flatnonzero(idx)
    if idx.size:
        out[idx] = dof_matrix(rules, batch, rows=idx, slope=slope)
    return out


# --------------------------------------------------------------------------------------------
# Compiled backend (numba, optional): the same pruned evaluation, one pass over the pairs
# --------------------------------------------------------------------------------------------

def _dof_kernel_py(gap, npts, width, pnew, vals, first, compact, t_gap, t_np, t_width, window,
                   f_s, q_s, q_tau, f_tau, slope, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """out[r, i] = DOF of rule r on segment i (Eq. 10–14, DESIGN §5 and the missing-lag
    decision), cheap propositions first; compiled by numba.

    One pass over the pairs, rule by rule (``out`` and the features read in order, no R × n
    scratch matrix): μ_gap first, μ_nPoints and μ_width only when the gap is inside the
    rule's [a, d] (μ_gap = 0 elsewhere, and for NaN), the temporal proposition only where
    the cheap ones are non-zero. Shared by all rules: μ_Fτ(λ) per rule (one table) and, per
    segment, window and lag, whether ``pnew[i, w, λ, :nPoints]`` is all finite with its least
    and largest values (found when a rule first needs them). With the finiteness known, a
    row's sum of μ_Fs stops as soon as FS is surely 1, and a row entirely outside F_s's
    [a, d] sums to 0 without a loop. Each value comes from the same operations in the same
    order as evaluating its pair on its own.

    The patterns come padded, ``pnew[i, w, λ, h]`` (n, W + 1, Λ, H), or with ``compact``
    as :class:`detection.detector.CandidateBatch` holds them, ``vals[first[i] + h, w, λ]``
    (Σ nPoints, W + 1, Λ): the same values read in the same order."""
    n = gap.shape[0]
    R = window.shape[0]
    W1 = vals.shape[1] if compact else pnew.shape[1]
    L = vals.shape[2] if compact else pnew.shape[2]
    mu_tau = np.empty((R, L))
    for r in range(R):
        for j in range(L):
            mu_tau[r, j] = _mu_k(j + 1.0, f_tau[r, 0], f_tau[r, 1], f_tau[r, 2], f_tau[r, 3])
    # rules with a non-finite gap or width trapezoid value skip only on the gap (as before:
    # with NaN in a trapezoid the cheap minimum may not be <= 0)
    loose = np.empty(R, np.bool_)
    for r in range(R):
        fin = True
        for q in range(4):
            fin = fin and math.isfinite(t_gap[r, q]) and math.isfinite(t_width[r, q])
        loose[r] = not fin
    # the pairs worth the cheap propositions, rule by rule over the segments (comparisons
    # only, no division and no branch: the gap test alone passes ≈ 40 % of the pairs, a
    # branch the CPU cannot predict): the gap inside [a, d] and, for a rule with finite gap
    # and width trapezoids, nPoints and width where their μ can be non-zero (_mu_bf's three
    # selects: b <= v <= c, a < v < b, c < v < d; elsewhere it is exactly 0, so the cheap
    # minimum is <= 0 and the pair would be skipped anyway)
    ok = np.empty((R, n), np.bool_)
    kf = np.empty(n)
    for i in range(n):
        kf[i] = float(npts[i])
    for r in range(R):
        g0, g3 = t_gap[r, 0], t_gap[r, 3]
        n0, n1, n2, n3 = t_np[r, 0], t_np[r, 1], t_np[r, 2], t_np[r, 3]
        w0, w1, w2, w3 = t_width[r, 0], t_width[r, 1], t_width[r, 2], t_width[r, 3]
        lr = loose[r]
        for i in range(n):
            x = gap[i]
            k = kf[i]
            xw = width[i]
            inside = ((((n1 <= k) & (k <= n2)) | ((n0 < k) & (k < n1)) | ((n2 < k) & (k < n3)))
                      & (((w1 <= xw) & (xw <= w2)) | ((w0 < xw) & (xw < w1))
                         | ((w2 < xw) & (xw < w3)))) | lr
            ok[r, i] = (g0 <= x) & (x <= g3) & inside
    # of the segment: per window and lag, -1 not looked at yet, 0 a value is NaN, 1 all finite
    finite = np.empty((W1, L), np.int8)
    lo = np.empty((W1, L))
    hi = np.empty((W1, L))
    for i in range(n):
        x = gap[i]
        H = npts[i]
        if H == 0:
            continue
        k = float(H)
        xw = width[i]
        finite[:, :] = -1
        for r in range(R):
            if not ok[r, i]:
                continue
            g0, g3 = t_gap[r, 0], t_gap[r, 3]
            # cheap propositions (5)-(7): min(μ_gap, μ_nPoints, μ_width)
            c = min(min(_mu_bf(x, g0, t_gap[r, 1], t_gap[r, 2], g3),
                        _mu_bf(k, t_np[r, 0], t_np[r, 1], t_np[r, 2], t_np[r, 3])),
                    _mu_bf(xw, t_width[r, 0], t_width[r, 1], t_width[r, 2], t_width[r, 3]))
            if c <= 0.0:
                continue
            w = window[r]
            a, b, cc, d = f_s[r, 0], f_s[r, 1], f_s[r, 2], f_s[r, 3]
            q = q_s[r]
            qt = q_tau[r]
            if qt <= 0.0:
                # Eq. 13 (∃): DOF = min(c, max_λ min(FS_λ, μ_Fτ(λ))), evaluated with exact
                # shortcuts: a lag whose μ_Fτ cannot raise the maximum is skipped, the lags
                # stop once the maximum reaches c, and a lag's sum of μ_Fs stops once FS is
                # surely 1 (Σμ / k ≥ q_s with a margin)
                thr = q * k * (1.0 + 1e-12) if q > 0.0 else q
                best = 0.0
                seen = False
                for j in range(L):
                    m = mu_tau[r, j]
                    if m <= 0.0 or (seen and m <= best):
                        continue
                    if finite[w, j] < 0:
                        _row_range(pnew, vals, first, compact, i, w, j, H, finite, lo, hi)
                    if finite[w, j] == 0:
                        continue  # lag outside the support (no reference grid yet)
                    tot = 0.0
                    if hi[w, j] < a or lo[w, j] > d:  # every μ_Fs is 0
                        full = tot >= thr  # (the test after the first term)
                    else:
                        full = False
                        for h in range(H):
                            v = vals[first[i] + h, w, j] if compact else pnew[i, w, j, h]
                            tot += _mu_k(v, a, b, cc, d)
                            if tot >= thr:
                                full = True
                                break
                    fs = 1.0 if full else _q_k(tot / k, q, slope)  # Eq. 11
                    seen = True
                    best = max(best, min(fs, m))
                    if best >= c:
                        break
                if seen:
                    out[r, i] = min(c, best)
                continue
            num = 0.0
            den = 0.0
            best = 0.0
            worst = 1.0
            seen = False
            for j in range(L):
                m = mu_tau[r, j]
                if m <= 0.0:
                    continue
                if finite[w, j] < 0:
                    _row_range(pnew, vals, first, compact, i, w, j, H, finite, lo, hi)
                if finite[w, j] == 0:
                    continue  # lag outside the support (no reference grid yet)
                tot = 0.0
                if not (hi[w, j] < a or lo[w, j] > d):  # else every μ_Fs is 0
                    for h in range(H):
                        v = vals[first[i] + h, w, j] if compact else pnew[i, w, j, h]
                        tot += _mu_k(v, a, b, cc, d)
                fs = _q_k(tot / k, q, slope)  # Eq. 11
                seen = True
                xm = min(fs, m)
                num += xm
                den += m
                best = max(best, xm)
                worst = min(worst, max(fs, 1.0 - m))
            if not seen:
                continue
            if qt >= 1.0:
                dt = worst  # Eq. 14
            else:
                dt = _q_k(num / den, qt, slope)  # Eq. 12
            out[r, i] = min(c, dt)


def _row_range(pnew, vals, first, compact, i, w, j, H, finite, lo, hi):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``finite[w, j]`` = whether segment i's row (``pnew[i, w, j, :H]``, or compact
    ``vals[first[i]:first[i] + H, w, j]``) is all finite; when it is, its least and largest
    values in ``lo[w, j]``, ``hi[w, j]`` (compiled with the kernel)."""
    finite[w, j] = 1
    mn = math.inf
    mx = -math.inf
    for h in range(H):
        v = vals[first[i] + h, w, j] if compact else pnew[i, w, j, h]
        if not math.isfinite(v):
            finite[w, j] = 0
            return
        mn = min(mn, v)
        mx = max(mx, v)
    lo[w, j] = mn
    hi[w, j] = mx


def _mu_k(x: float, a: float, b: float, c: float, d: float) -> float:  # pragma: no cover
    if b <= x <= c:
        return 1.0
    if a < x < b:
        return (x - a) / (b - a)
    if c < x < d:
        return (d - x) / (d - c)
    return 0.0


def _mu_bf(x: float, a: float, b: float, c: float, d: float) -> float:  # pragma: no cover
    """:func:`_mu_k` without branches (selects in its order of precedence; the unused ratio
    may divide by zero, harmless with numba's numpy error model)."""
    up = (x - a) / (b - a)
    dn = (d - x) / (d - c)
    r = dn if (c < x) & (x < d) else 0.0
    r = up if (a < x) & (x < b) else r
    return 1.0 if (b <= x) & (x <= c) else r


def _q_k(p: float, q: float, slope: float) -> float:  # pragma: no cover
    if p <= q - slope:
        return 0.0
    if p >= q:
        return 1.0
    return (p - (q - slope)) / slope


_KERNEL: list[Any] = []


def _numba_kernel() -> Any:
    """The compiled kernel, or None without numba (compiled once, cached on disk)."""
    if not _KERNEL:
        try:
            import numba
        except ImportError:
            _KERNEL.append(None)
        else:
            global _mu_k, _mu_bf, _q_k, _row_range
            # error_model="numpy": float division without zero checks (no division by zero
            # can happen here), which lets the compiler turn the membership branches into
            # selects; the same operations, the same results
            _mu_k = numba.njit(cache=True, inline="always", error_model="numpy")(_mu_k)
            _q_k = numba.njit(cache=True, inline="always", error_model="numpy")(_q_k)
            _mu_bf = numba.njit(cache=True, inline="always", error_model="numpy")(_mu_bf)
            _row_range = numba.njit(cache=True, error_model="numpy")(_row_range)
            _KERNEL.append(numba.njit(cache=True, error_model="numpy")(_dof_kernel_py))
    return _KERNEL[0]


def _compact_values(b: Any) -> np.ndarray | None:
    """The compact patterns (Σ nPoints, W + 1, Λ) of a batch that holds them
    (:class:`detection.detector.CandidateBatch`: ``values``, one row per candidate point,
    candidates in order), or None (a padded :class:`SegmentBatch`)."""
    vals = getattr(b, "values", None)
    return vals if isinstance(vals, np.ndarray) and vals.ndim == 3 else None


def _dof_matrix_numba(rules: RuleArrays, b: SegmentBatch, slope: float) -> np.ndarray:
    kernel = _numba_kernel()
    if kernel is None:
        raise ValueError("backend 'numba' needs numba installed")
    out = np.zeros((len(rules), len(b)))
    if len(rules) == 0 or len(b) == 0:
        return out
    f64 = np.float64
    npts = np.ascontiguousarray(b.n_points, np.int64)
    vals = _compact_values(b)
    compact = vals is not None
    if compact:  # the candidates' points as the detector holds them: no padded copy
        first = np.zeros(len(npts), np.int64)
        np.cumsum(npts[:-1], out=first[1:])
        pnew = np.zeros((0, 1, 1, 1))
        vals = np.ascontiguousarray(vals, f64)
    else:
        pnew = np.ascontiguousarray(b.pnew, f64)
        vals, first = np.zeros((0, 1, 1)), np.zeros(0, np.int64)
    kernel(np.ascontiguousarray(b.gap, f64), npts, np.ascontiguousarray(b.width, f64), pnew,
           vals, first, compact, np.ascontiguousarray(rules.gap, f64), np.ascontiguousarray(rules.n_points, f64),
           np.ascontiguousarray(rules.width, f64), np.ascontiguousarray(rules.window, np.int64),
           np.ascontiguousarray(rules.f_s, f64), np.ascontiguousarray(rules.q_s, f64),
           np.ascontiguousarray(rules.q_tau, f64), np.ascontiguousarray(rules.f_tau, f64),
           float(slope), out)
    return out


# --------------------------------------------------------------------------------------------
# Inference (Eq. 25–26)
# --------------------------------------------------------------------------------------------

def _check_method(weights: str, aggregation: str) -> None:
    if weights not in ("N", "W"):
        raise ValueError(f"weights must be 'N' or 'W', not {weights!r}")
    if aggregation not in ("M", "A"):
        raise ValueError(f"aggregation must be 'M' or 'A', not {aggregation!r}")


def _check_min_psi(min_psi: float) -> float:
    v = float(min_psi)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"min_psi must be a finite number >= 0, not {min_psi!r}")
    return v


def _infer_kernel_py(dof, delta, cls, aggregate_sum, min_psi, out_cls, out_dof,
                     psi):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """:func:`infer`'s numpy code as loops over the DOF rows, in the same order of operations:
    φ = DOF·δ; ψ_C the max or the sum of φ over the rules of class C in rule order (numpy
    adds the rows of ``phi[idx]`` one after another); the first rule with the largest φ.
    ``psi`` is (3, n) here."""
    R, n = dof.shape
    best_phi = np.zeros((3, n))
    best_dof = np.zeros((3, n))
    first = np.ones(3, np.bool_)
    for r in range(R):
        c = cls[r]
        if c != 1 and c != 2:
            continue
        dl = delta[r]
        row = dof[r]
        pc = psi[c]
        bp = best_phi[c]
        bd = best_dof[c]
        if first[c]:
            first[c] = False
            for i in range(n):
                ph = row[i] * dl
                pc[i] = ph
                bp[i] = ph
                bd[i] = row[i]
            continue
        for i in range(n):
            ph = row[i] * dl
            if aggregate_sum:
                pc[i] = pc[i] + ph
            elif ph > pc[i]:
                pc[i] = ph
            if ph > bp[i]:
                bp[i] = ph
                bd[i] = row[i]
    for i in range(n):
        pm = psi[1, i]
        ps = psi[2, i]
        k = 1 if (pm > ps or (pm == ps and best_phi[1, i] >= best_phi[2, i])) else 2
        top = max(pm, ps)
        if top > 0 and top >= min_psi:
            out_cls[i] = k
            out_dof[i] = best_dof[k, i]
        else:
            out_cls[i] = 0
            out_dof[i] = 0.0


_INFER: list[Any] = []


def _infer_numba() -> Any:
    """The compiled :func:`_infer_kernel_py`, or None without numba."""
    if not _INFER:
        try:
            import numba
        except ImportError:
            _INFER.append(None)
        else:
            _INFER.append(numba.njit(cache=True)(_infer_kernel_py))
    return _INFER[0]


_dof_kernel_c: Any = None  # the compiled kernels :func:`_classify_kernel_py` calls (set on compile)
_infer_kernel_c: Any = None


def _classify_kernel_py(gap, npts, width, pnew, vals, first, compact, t_gap, t_np, t_width,
                        window, f_s, q_s, q_tau, f_tau, slope, out, delta, cls, aggregate_sum,
                        min_psi, out_cls, out_dof, psi):  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`_dof_kernel_py` then :func:`_infer_kernel_py` in one compiled call (the same
    kernels: the same bits, one dispatch and no Python in between). ``out`` (R, n) is scratch,
    zeroed here first (compiled: cheaper than numpy's zeros of a fresh array)."""
    out[:, :] = 0.0
    _dof_kernel_c(gap, npts, width, pnew, vals, first, compact, t_gap, t_np, t_width, window,
                  f_s, q_s, q_tau, f_tau, slope, out)
    _infer_kernel_c(out, delta, cls, aggregate_sum, min_psi, out_cls, out_dof, psi)


def _prep_kernel_py(npts, window, first):  # type: ignore[no-untyped-def]  # pragma: no cover
    """(least and total n_points, least and largest rule window) in one compiled pass, and
    ``first`` (the exclusive cumulative sum of ``npts``: each segment's first compact row)."""
    n = npts.shape[0]
    lo = npts[0] if n else 0
    tot = 0
    for i in range(n):
        first[i] = tot
        tot += npts[i]
        lo = min(lo, npts[i])
    R = window.shape[0]
    wlo = window[0] if R else 0
    whi = wlo
    for r in range(R):
        wlo = min(wlo, window[r])
        whi = max(whi, window[r])
    return lo, tot, wlo, whi


def _support_ok(x, c0, c1, c2, c3, outer_only):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The prefilter's test of one feature value against one rule's trapezoid corners
    (:func:`_dof_kernel_py`'s expressions): the gap ``c0 <= x <= c3`` (``outer_only``), else
    ``b <= x <= c`` or ``a < x < b`` or ``c < x < d``."""
    if outer_only:
        return (c0 <= x) & (x <= c3)
    return ((c1 <= x) & (x <= c2)) | ((c0 < x) & (x < c1)) | ((c2 < x) & (x < c3))


def _prefilter_tables_py(t, outer_only, loose, tab_b, tab_bits):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The prefilter's test of one feature (corners ``t`` (R, 4); the gap's outer corners
    only when ``outer_only``) as bitsets over the rules, one per position of a value among
    the sorted distinct non-NaN corners ``tab_b`` (B,): position 2k + 1 is ``x == b_k``,
    position 2k lies strictly between ``b_{k−1}`` and ``b_k`` (k = 0: below all, k = B:
    above all), and position 2B + 1 is NaN; every comparison with a corner has one outcome
    throughout a position, so the test of any value there is that of a representative
    (``tab_bits`` (2B + 2, ⌈R / 64⌉) uint64; a rule of ``loose`` passes everywhere when not
    ``outer_only``; an empty position gets no bit)."""
    R = t.shape[0]
    B = tab_b.shape[0]
    tab_bits[:, :] = 0
    for pos in range(2 * B + 2):
        empty = False
        if pos == 2 * B + 1:
            x = math.nan
        elif pos & 1:
            x = tab_b[pos >> 1]
        else:
            k = pos >> 1
            if B == 0:
                x = 0.0
            elif k == 0:
                x = tab_b[0] - abs(tab_b[0]) - 1.0
                empty = tab_b[0] == -math.inf
            elif k == B:
                x = tab_b[B - 1] + abs(tab_b[B - 1]) + 1.0
                empty = tab_b[B - 1] == math.inf
            else:
                lo = tab_b[k - 1]
                hi = tab_b[k]
                if lo == -math.inf:
                    x = hi - abs(hi) - 1.0 if hi != math.inf else 0.0
                elif hi == math.inf:
                    x = lo + abs(lo) + 1.0
                else:
                    x = lo * 0.5 + hi * 0.5
                    empty = not (lo < x < hi)  # (adjacent floats: no value there)
        if empty:
            continue
        for r in range(R):
            if _support_ok(x, t[r, 0], t[r, 1], t[r, 2], t[r, 3], outer_only) or (
                    loose[r] and not outer_only):
                tab_bits[pos, r >> 6] |= np.uint64(1) << np.uint64(r & 63)


def _prefilter_position(tab_b, x):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The position of value ``x`` in :func:`_prefilter_tables_py`'s breakpoints."""
    B = tab_b.shape[0]
    if x != x:
        return 2 * B + 1
    lo = 0
    hi = B
    while lo < hi:  # the first breakpoint >= x
        mid = (lo + hi) >> 1
        if tab_b[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    if lo < B and tab_b[lo] == x:
        return 2 * lo + 1
    return 2 * lo


def _same_rules_py(a0, a1, a2, b0, b1, b2):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Whether three (R, 4) corner arrays equal three others (NaN equal to NaN: a test with
    a NaN corner has the same outcome whatever its payload)."""
    if a0.shape != b0.shape or a1.shape != b1.shape or a2.shape != b2.shape:
        return False
    for a, b in ((a0, b0), (a1, b1), (a2, b2)):
        for r in range(a.shape[0]):
            for q in range(a.shape[1]):
                u = a[r, q]
                v = b[r, q]
                if not (u == v or (u != u and v != v)):
                    return False
    return True


def _classify_sparse_py(gap, npts, width, vals, first, t_gap, t_np, t_width, window, f_s, q_s,
                        q_tau, f_tau, slope, delta, cls, aggregate_sum, min_psi, out_cls,
                        out_dof, psi, use_tabs, bg, tg, bn, tn, bw, tw):  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`_classify_kernel_py` on compact patterns without the (R, n) DOF matrix: the
    DOF of each pair as :func:`_dof_kernel_py` computes it (the same statements; a rule's
    row of the μ_Fτ table made when the rule is first reached), folded into
    :func:`_infer_kernel_py`'s maxima / sums segment by segment in rule order as soon as it
    is known; the pairs the DOF kernel leaves at 0 are not visited.

    The same bits as the DOF matrix then the inference when every DOF is finite and >= 0 and
    every weight δ of a class-1/2 rule finite and >= 0: a φ = DOF · δ of +0.0 then changes
    no maximum (``>`` is strict) and adds +0.0 to a sum of non-negative terms (the same
    bits), and a class's first rule initialising its ψ, best φ and best DOF equals starting
    them at 0. Checked here: the weights, the slope, and the trapezoids and quantifiers of
    every rule reached (then its DOF is finite and in [0, 1]); returns 1 (outputs partly
    written) when a check fails, the caller then runs :func:`_classify_kernel_py`; else 0.
    ``psi`` is (3, n), zero on entry.

    With ``use_tabs`` the prefilter's pairs come from the rule base's bitsets
    (:func:`_prefilter_tables_py` of the gap, nPoints and width corners, ``bg, tg`` …):
    a segment's three positions found by binary search, the three bitsets ANDed, the rules
    visited in order, instead of testing every rule (the same pairs)."""
    n = gap.shape[0]
    R = window.shape[0]
    W1 = vals.shape[1]
    L = vals.shape[2]
    if not math.isfinite(slope):
        return 1
    for r in range(R):
        if (cls[r] == 1 or cls[r] == 2) and not (math.isfinite(delta[r]) and delta[r] >= 0.0):
            return 1
    mu_tau = np.empty((R, L))
    made = np.zeros(R, np.bool_)  # the rule's mu_tau row is made (and the rule checked)
    loose = np.empty(R, np.bool_)
    for r in range(R):
        fin = True
        for q in range(4):
            fin = fin and math.isfinite(t_gap[r, q]) and math.isfinite(t_width[r, q])
        loose[r] = not fin
    nw = (R + 63) >> 6
    ok = np.zeros((R if not use_tabs else 0, n), np.bool_)
    kf = np.empty(n)
    for i in range(n):
        kf[i] = float(npts[i])
    for r in range(R if not use_tabs else 0):
        g0, g3 = t_gap[r, 0], t_gap[r, 3]
        n0, n1, n2, n3 = t_np[r, 0], t_np[r, 1], t_np[r, 2], t_np[r, 3]
        w0, w1, w2, w3 = t_width[r, 0], t_width[r, 1], t_width[r, 2], t_width[r, 3]
        lr = loose[r]
        for i in range(n):
            x = gap[i]
            k = kf[i]
            xw = width[i]
            inside = ((((n1 <= k) & (k <= n2)) | ((n0 < k) & (k < n1)) | ((n2 < k) & (k < n3)))
                      & (((w1 <= xw) & (xw <= w2)) | ((w0 < xw) & (xw < w1))
                         | ((w2 < xw) & (xw < w3)))) | lr
            ok[r, i] = (g0 <= x) & (x <= g3) & inside
    finite = np.empty((W1, L), np.int8)
    lo = np.empty((W1, L))
    hi = np.empty((W1, L))
    pnew = np.zeros((0, 1, 1, 1))  # (_row_range's padded argument, unused: compact)
    best_phi = np.zeros(3)
    best_dof = np.zeros(3)
    for i in range(n):
        x = gap[i]
        H = npts[i]
        best_phi[:] = 0.0
        best_dof[:] = 0.0
        if H != 0:
            k = float(H)
            xw = width[i]
            finite[:, :] = -1
            if use_tabs:
                pg = _prefilter_position(bg, x)
                pn = _prefilter_position(bn, k)
                pw = _prefilter_position(bw, xw)
            for wd in range(nw):
                if use_tabs:
                    word = tg[pg, wd] & tn[pn, wd] & tw[pw, wd]
                else:
                    word = np.uint64(0)
                    for r in range(wd << 6, min((wd << 6) + 64, R)):
                        if ok[r, i]:
                            word |= np.uint64(1) << np.uint64(r & 63)
                while word:
                    r = (wd << 6) + np.int64(_cttz(word))
                    word &= word - np.uint64(1)
                    cr = cls[r]
                    if cr != 1 and cr != 2:
                        continue  # (its DOF reaches no class)
                    if not made[r]:
                        fin = math.isfinite(q_s[r]) and math.isfinite(q_tau[r])
                        for q in range(4):
                            fin = (fin and math.isfinite(t_gap[r, q]) and math.isfinite(t_np[r, q])
                                   and math.isfinite(t_width[r, q]) and math.isfinite(f_s[r, q])
                                   and math.isfinite(f_tau[r, q]))
                        if not fin:
                            return 1
                        for j in range(L):
                            mu_tau[r, j] = _mu_k(j + 1.0, f_tau[r, 0], f_tau[r, 1], f_tau[r, 2],
                                                 f_tau[r, 3])
                        made[r] = True
                    g0, g3 = t_gap[r, 0], t_gap[r, 3]
                    c = min(min(_mu_bf(x, g0, t_gap[r, 1], t_gap[r, 2], g3),
                                _mu_bf(k, t_np[r, 0], t_np[r, 1], t_np[r, 2], t_np[r, 3])),
                            _mu_bf(xw, t_width[r, 0], t_width[r, 1], t_width[r, 2], t_width[r, 3]))
                    if c <= 0.0:
                        continue
                    w = window[r]
                    a, b, cc, d = f_s[r, 0], f_s[r, 1], f_s[r, 2], f_s[r, 3]
                    q = q_s[r]
                    qt = q_tau[r]
                    dof = 0.0
                    if qt <= 0.0:  # Eq. 13, as _dof_kernel_py
                        thr = q * k * (1.0 + 1e-12) if q > 0.0 else q
                        best = 0.0
                        seen = False
                        for j in range(L):
                            m = mu_tau[r, j]
                            if m <= 0.0 or (seen and m <= best):
                                continue
                            if finite[w, j] < 0:
                                _row_range(pnew, vals, first, True, i, w, j, H, finite, lo, hi)
                            if finite[w, j] == 0:
                                continue
                            tot = 0.0
                            if hi[w, j] < a or lo[w, j] > d:
                                full = tot >= thr
                            else:
                                full = False
                                for h in range(H):
                                    tot += _mu_k(vals[first[i] + h, w, j], a, b, cc, d)
                                    if tot >= thr:
                                        full = True
                                        break
                            fs = 1.0 if full else _q_k(tot / k, q, slope)  # Eq. 11
                            seen = True
                            best = max(best, min(fs, m))
                            if best >= c:
                                break
                        if not seen:
                            continue
                        dof = min(c, best)
                    else:
                        num = 0.0
                        den = 0.0
                        best = 0.0
                        worst = 1.0
                        seen = False
                        for j in range(L):
                            m = mu_tau[r, j]
                            if m <= 0.0:
                                continue
                            if finite[w, j] < 0:
                                _row_range(pnew, vals, first, True, i, w, j, H, finite, lo, hi)
                            if finite[w, j] == 0:
                                continue
                            tot = 0.0
                            if not (hi[w, j] < a or lo[w, j] > d):
                                for h in range(H):
                                    tot += _mu_k(vals[first[i] + h, w, j], a, b, cc, d)
                            fs = _q_k(tot / k, q, slope)  # Eq. 11
                            seen = True
                            xm = min(fs, m)
                            num += xm
                            den += m
                            best = max(best, xm)
                            worst = min(worst, max(fs, 1.0 - m))
                        if not seen:
                            continue
                        if qt >= 1.0:
                            dt = worst  # Eq. 14
                        else:
                            dt = _q_k(num / den, qt, slope)  # Eq. 12
                        dof = min(c, dt)
                    # _infer_kernel_py's step for this rule (φ = DOF · δ)
                    ph = dof * delta[r]
                    if aggregate_sum:
                        psi[cr, i] = psi[cr, i] + ph
                    elif ph > psi[cr, i]:
                        psi[cr, i] = ph
                    if ph > best_phi[cr]:
                        best_phi[cr] = ph
                        best_dof[cr] = dof
        pm = psi[1, i]
        ps = psi[2, i]
        kk = 1 if (pm > ps or (pm == ps and best_phi[1] >= best_phi[2])) else 2
        top = max(pm, ps)
        if top > 0 and top >= min_psi:
            out_cls[i] = kk
            out_dof[i] = best_dof[kk]
        else:
            out_cls[i] = 0
            out_dof[i] = 0.0
    return 0


_CLASSIFY: list[Any] = []


def _cttz(x):  # type: ignore[no-untyped-def]  # pragma: no cover - replaced when compiled
    """The trailing zero bits of ``x`` (> 0); numba's intrinsic once compiled."""
    x = int(x)
    return (x & -x).bit_length() - 1


def _classify_numba() -> Any:
    """The compiled (:func:`_classify_kernel_py`, :func:`_prep_kernel_py`,
    :func:`_classify_sparse_py`, :func:`_prefilter_tables_py`, :func:`_same_rules_py`), or
    None without numba."""
    if not _CLASSIFY:
        global _dof_kernel_c, _infer_kernel_c, _support_ok, _prefilter_position, _cttz
        _dof_kernel_c, _infer_kernel_c = _numba_kernel(), _infer_numba()
        if _dof_kernel_c is None or _infer_kernel_c is None:
            _CLASSIFY.append(None)
        else:
            import numba
            from numba.cpython.unsafe.numbers import trailing_zeros
            _cttz = trailing_zeros
            _support_ok = numba.njit(cache=True, inline="always")(_support_ok)
            _prefilter_position = numba.njit(cache=True, inline="always")(_prefilter_position)
            _CLASSIFY.append((numba.njit(cache=True)(_classify_kernel_py),
                              numba.njit(cache=True)(_prep_kernel_py),
                              numba.njit(cache=True, error_model="numpy")(_classify_sparse_py),
                              numba.njit(cache=True)(_prefilter_tables_py),
                              numba.njit(cache=True)(_same_rules_py)))
    return _CLASSIFY[0]


def _prefilter_tabs(clf: "QFTRClassifier", t_gap: np.ndarray, t_np: np.ndarray,
                    t_width: np.ndarray, kernels: tuple) -> tuple:
    """``(use_tabs, bg, tg, bn, tn, bw, tw)`` for :func:`_classify_sparse_py`: the bitsets of
    the rule base's prefilter (:func:`_prefilter_tables_py`), kept on the classifier and made
    once the corners have been the same (the values: in-place changes are seen) in two calls
    in a row; ``use_tabs`` False (the per-pair tests) until then."""
    tables, same = kernels[3], kernels[4]
    held = clf.__dict__.get("_prefilter")
    if held is not None and same(t_gap, t_np, t_width, *held[0]):
        if held[1] is not None:
            return held[1]
        loose = ~(np.isfinite(t_gap).all(axis=1) & np.isfinite(t_width).all(axis=1))
        out: list = [True]
        for t, outer in ((t_gap, True), (t_np, False), (t_width, False)):
            corners = t[:, [0, 3]] if outer else t
            b = np.unique(corners[~np.isnan(corners)])
            bits = np.zeros((2 * b.shape[0] + 2, (t.shape[0] + 63) >> 6), np.uint64)
            tables(np.ascontiguousarray(t), outer, loose, b, bits)
            out += [b, bits]
        clf.__dict__["_prefilter"] = (held[0], tuple(out))
        return clf.__dict__["_prefilter"][1]
    clf.__dict__["_prefilter"] = ((t_gap.copy(), t_np.copy(), t_width.copy()), None)
    return _NO_TABS


_NO_TABS = (False, np.zeros(0), np.zeros((1, 1), np.uint64), np.zeros(0),
            np.zeros((1, 1), np.uint64), np.zeros(0), np.zeros((1, 1), np.uint64))


_RULE_FIELDS = ("gap", "n_points", "width", "window", "f_s", "q_s", "q_tau", "f_tau", "cls",
                "confidence")
_RULE_GETTER = operator.attrgetter(*_RULE_FIELDS)  # the fields' values as one tuple


def _rule_args(clf: "QFTRClassifier", rules: RuleArrays) -> tuple:
    """The rule-side arguments of :func:`_classify_kernel_py` (contiguous float64 / int64
    trapezoids, windows, quantifiers, δ, classes, slope, aggregation, min_psi), kept on the
    classifier while its rule arrays are the same objects, already of those types (then the
    arguments ARE those arrays: values changed in place are seen) and the method unchanged;
    made again otherwise (the same arrays as making them every call)."""
    key = (rules, _RULE_GETTER(rules), clf.weights, clf.aggregation, clf.slope, clf.min_psi)
    held = clf._rule_args
    if held is not None and held[0][0] is key[0] and held[0][2:] == key[2:] and all(
            map(operator.is_, held[0][1], key[1])):  # (C-level: no Python frame per field)
        return held[1]
    _check_method(str(clf.weights), str(clf.aggregation))
    min_psi = _check_min_psi(clf.min_psi)  # type: ignore[arg-type]
    f64 = np.float64
    delta = np.ones(len(rules)) if clf.weights == "N" else np.asarray(rules.confidence, dtype=f64)
    args = (np.ascontiguousarray(rules.gap, f64), np.ascontiguousarray(rules.n_points, f64),
            np.ascontiguousarray(rules.width, f64), np.ascontiguousarray(rules.window, np.int64),
            np.ascontiguousarray(rules.f_s, f64), np.ascontiguousarray(rules.q_s, f64),
            np.ascontiguousarray(rules.q_tau, f64), np.ascontiguousarray(rules.f_tau, f64),
            float(clf.slope),  # type: ignore[arg-type]
            np.ascontiguousarray(delta), np.ascontiguousarray(rules.cls, np.int64),
            clf.aggregation == "A", min_psi)
    same = (args[0] is rules.gap and args[1] is rules.n_points and args[2] is rules.width
            and args[3] is rules.window and args[4] is rules.f_s and args[5] is rules.q_s
            and args[6] is rules.q_tau and args[7] is rules.f_tau and args[10] is rules.cls
            and (clf.weights == "N" or args[9] is rules.confidence))
    clf._rule_args = (key, args) if same else None
    return args


def _classify_fused(clf: "QFTRClassifier", batch: SegmentBatch) -> "Classification | None":
    """:meth:`QFTRClassifier.classify` with the numba backend in one compiled call
    (:func:`_classify_kernel_py`): what :func:`dof_matrix` then :func:`infer` return, or None
    when that path does not apply (no numba, the numpy backend, no rule or no segment).

    The checks of :func:`_check` (the same errors) from one compiled pass over the batch's
    n_points and the rules' windows (:func:`_prep_kernel_py`, which also makes the compact
    rows' offsets), the rule-side arguments kept across calls (:func:`_rule_args`)."""
    rules = clf.rule_arrays
    if clf.backend not in ("auto", "numba") or len(rules) == 0 or len(batch) == 0:
        return None
    kernels = _classify_numba()
    if kernels is None:
        return None
    kernel, prep, sparse = kernels[:3]
    vals = _compact_values(batch)
    npts = batch.n_points
    fast = (vals is not None and type(npts) is np.ndarray and npts.dtype == np.int64
            and npts.ndim == 1 and type(rules.window) is np.ndarray
            and rules.window.dtype == np.int64 and rules.window.ndim == 1)
    if fast:  # _check's tests from one compiled pass (the same errors, in the same order)
        npts = np.ascontiguousarray(npts)
        first = np.empty(len(batch), np.int64)
        lo, tot, wlo, whi = prep(npts, np.ascontiguousarray(rules.window), first)
        if lo < 0 or tot != vals.shape[0]:
            raise ValueError(f"batch n_points must be >= 0 and add up to the {vals.shape[0]} "
                             "rows of its compact patterns")
        if wlo < 0 or whi >= batch.windows:
            _check(rules, batch)  # (names the rule)
    else:
        _check(rules, batch)
    (t_gap, t_np, t_width, window, f_s, q_s, q_tau, f_tau, slope, delta, cls, agg,
     min_psi) = _rule_args(clf, rules)
    f64 = np.float64
    R, n = len(rules), len(batch)
    compact = vals is not None
    if compact:
        if not fast:
            npts = np.ascontiguousarray(npts, np.int64)
            first = np.zeros(n, np.int64)
            np.cumsum(npts[:-1], out=first[1:])
        pnew = _NO_PNEW
        vals = np.ascontiguousarray(vals, f64)
    else:
        npts = np.ascontiguousarray(npts, np.int64)
        pnew = np.ascontiguousarray(batch.pnew, f64)
        vals, first = _NO_VALS, _NO_FIRST
    cls_out = np.zeros(n, np.int64)
    dof_best = np.zeros(n)
    psi_t = np.zeros((3, n))
    if compact and sparse(np.ascontiguousarray(batch.gap, f64), npts,
                          np.ascontiguousarray(batch.width, f64), vals, first, t_gap, t_np,
                          t_width, window, f_s, q_s, q_tau, f_tau, slope, delta, cls, agg,
                          min_psi, cls_out, dof_best, psi_t,
                          *_prefilter_tabs(clf, t_gap, t_np, t_width, kernels)) == 0:
        return Classification(cls=cls_out, dof=dof_best, psi=np.ascontiguousarray(psi_t.T))
    psi_t[:, :] = 0.0  # (a check failed: the DOF matrix then the inference)
    out = np.empty((R, n))  # (zeroed by the kernel)
    kernel(np.ascontiguousarray(batch.gap, f64), npts, np.ascontiguousarray(batch.width, f64), pnew,
           vals, first, compact, t_gap, t_np, t_width, window, f_s, q_s, q_tau, f_tau, slope, out,
           delta, cls, agg, min_psi, cls_out, dof_best, psi_t)
    return Classification(cls=cls_out, dof=dof_best, psi=np.ascontiguousarray(psi_t.T))


_NO_PNEW = np.zeros((0, 1, 1, 1))
_NO_VALS = np.zeros((0, 1, 1))
_NO_FIRST = np.zeros(0, np.int64)


def infer(dof: np.ndarray, rules: RuleArrays, weights: str = "N",
          aggregation: str = "M", min_psi: float = 0.0, *, backend: str = "auto"
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rule base inference (Eq. 25–26, DESIGN §5), vectorized over segments.

    φ_i = DOF_i · δ_i with δ_i = 1 (``weights="N"``) or confidence_i (``"W"``); ψ_C = max
    (``aggregation="M"``) or sum (``"A"``) of φ over the rules of class C; the class is
    argmax ψ; ``so`` when every ψ is 0. Ties between mp and sp go to the class whose best
    single rule has the higher φ, a remaining tie to mp.

    ``min_psi`` is the inference threshold (DESIGN §5 Decision, not in the paper): a segment
    is ``so`` unless its largest ψ reaches ``min_psi`` (max ψ ≥ min_psi). The default 0 is
    the paper's behaviour (any ψ > 0 fires). ``psi`` is returned unthresholded.

    Returns
    -------
    cls : (n,) int64 class codes (0 so, 1 mp, 2 sp)
    dof_best : (n,) float64, the DOF of the rule with the highest φ of the chosen class
        (the first such rule; 0 for so)
    psi : (n, 3) float64, ψ per class code (column 0, so, is always 0)

    ``backend`` ``"numba"`` runs the same operations as one compiled loop (identical
    results), ``"numpy"`` the vectorized code, ``"auto"`` numba when installed.
    """
    _check_method(weights, aggregation)
    min_psi = _check_min_psi(min_psi)
    dof = np.asarray(dof, dtype=np.float64)
    R = len(rules)
    if dof.ndim != 2 or dof.shape[0] != R:
        raise ValueError(f"DOF matrix has shape {dof.shape}, expected ({R}, n)")
    n = dof.shape[1]
    delta = np.ones(R) if weights == "N" else np.asarray(rules.confidence, dtype=np.float64)
    if backend not in ("auto", "numpy", "numba"):
        raise ValueError(f"backend must be 'auto', 'numpy' or 'numba', not {backend!r}")
    kernel = _infer_numba() if backend != "numpy" else None
    if backend == "numba" and kernel is None:
        raise ValueError("backend 'numba' needs numba installed")
    if kernel is not None:
        cls_out = np.zeros(n, np.int64)
        dof_best = np.zeros(n)
        psi_t = np.zeros((3, n))
        kernel(np.ascontiguousarray(dof), np.ascontiguousarray(delta),
               np.ascontiguousarray(rules.cls, np.int64), aggregation == "A", min_psi, cls_out,
               dof_best, psi_t)
        return cls_out, dof_best, np.ascontiguousarray(psi_t.T)
    phi = dof * delta[:, None]
    psi = np.zeros((n, 3))
    best_phi = np.zeros((n, 3))
    best_dof = np.zeros((n, 3))
    for c in (MP, SP):
        idx = np.flatnonzero(rules.cls == c)
        if idx.size == 0:
            continue
        sub = phi[idx]
        psi[:, c] = sub.max(axis=0) if aggregation == "M" else sub.sum(axis=0)
        j = np.argmax(sub, axis=0)
        best_phi[:, c] = sub[j, np.arange(n)]
        best_dof[:, c] = dof[idx[j], np.arange(n)]
    pm, ps = psi[:, MP], psi[:, SP]
    mp_wins = (pm > ps) | ((pm == ps) & (best_phi[:, MP] >= best_phi[:, SP]))
    cls = np.where(mp_wins, MP, SP)
    top = np.maximum(pm, ps)
    cls = np.where((top > 0) & (top >= min_psi), cls, SO).astype(np.int64)
    dof_best = np.where(cls == MP, best_dof[:, MP], np.where(cls == SP, best_dof[:, SP], 0.0))
    return cls, dof_best, psi


@dataclass(frozen=True)
class Classification:
    """The classifier's output for n segments."""

    cls: np.ndarray  # (n,) int class codes (0 so, 1 mp, 2 sp)
    dof: np.ndarray  # (n,) DOF of the best rule of the chosen class (0 for so)
    psi: np.ndarray  # (n, 3) soundness degree ψ per class code


@dataclass(eq=False)
class QFTRClassifier:
    """A rule base with its inference method: segments in, class / DOF / ψ out.

    ``rules`` is a :class:`RuleArrays` or a :class:`detection.rules.RuleBase` (whose method
    options are used unless ``weights`` / ``aggregation`` / ``min_psi`` are given). Defaults:
    weights ``"W"``, aggregation ``"A"`` (the paper's best method, TAW), ``min_psi`` the rule
    base's threshold (0 for bare :class:`RuleArrays`, see :func:`infer`). ``backend`` is
    passed to :func:`dof_matrix`.
    """

    rules: Any
    weights: str | None = None
    aggregation: str | None = None
    slope: float | None = None
    backend: str = "auto"
    min_psi: float | None = None
    rule_arrays: RuleArrays = field(init=False)
    _rule_args: Any = field(init=False, default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        base = self.rules
        if isinstance(base, RuleArrays):
            arrays, w, a, s, t = base, "W", "A", SLOPE, 0.0
        else:  # a RuleBase (duck-typed to keep the import one-way)
            arrays, w, a, s = base.rules, base.weights, base.aggregation, base.slope
            t = float(getattr(base, "min_psi", 0.0))
        self.rule_arrays = arrays
        self.weights = self.weights or w
        self.aggregation = self.aggregation or a
        self.slope = float(self.slope if self.slope is not None else s)
        self.min_psi = _check_min_psi(self.min_psi if self.min_psi is not None else t)
        _check_method(self.weights, self.aggregation)

    def dof_matrix(self, batch: SegmentBatch | PreparedBatch) -> np.ndarray:
        """(R, n) DOF of every rule on every segment of ``batch``."""
        return dof_matrix(self.rule_arrays, batch, slope=float(self.slope),  # type: ignore[arg-type]
                          backend=self.backend)

    def classify(self, batch: SegmentBatch | PreparedBatch) -> Classification:
        """Classify every segment of ``batch`` (Eq. 25–26)."""
        if not isinstance(batch, PreparedBatch):  # numba: the two kernels in one call
            fused = _classify_fused(self, batch)
            if fused is not None:
                return fused
        dof = self.dof_matrix(batch)
        cls, best, psi = infer(dof, self.rule_arrays, str(self.weights), str(self.aggregation),
                               float(self.min_psi),  # type: ignore[arg-type]
                               backend="numpy" if self.backend == "numpy" else "auto")
        return Classification(cls=cls, dof=best, psi=psi)


# --------------------------------------------------------------------------------------------
# Reference implementation: plain loops straight from the equations (the tests' oracle)
# --------------------------------------------------------------------------------------------

def _mu(x: float, t: Sequence[float]) -> float:
    a, b, c, d = (float(v) for v in t)
    if not math.isfinite(x):
        return 0.0
    if b <= x <= c:
        return 1.0
    if a < x < b:
        return (x - a) / (b - a)
    if c < x < d:
        return (d - x) / (d - c)
    return 0.0


def _q(p: float, q: float, slope: float) -> float:
    if p <= q - slope:
        return 0.0
    if p >= q:
        return 1.0
    return (p - (q - slope)) / slope


def filtered_signal(values: Sequence[float], f_s: Sequence[float], q_s: float,
                    slope: float = SLOPE) -> float:
    """FS(t_p) of Eq. 11 for the points' values at one lag (all points weighted 1)."""
    num = 0.0
    den = 0.0
    for v in values:
        num += min(_mu(float(v), f_s), 1.0)  # μ_Fs(P) ∧ μ_F_segment(h), μ_F_segment = 1
        den += 1.0
    return _q(num / den, q_s, slope)


def temporal_dof(fs: Sequence[float], f_tau: Sequence[float], q_tau: float,
                 available: Sequence[bool] | None = None, slope: float = SLOPE) -> float:
    """DOF of the quantified temporal proposition (Eq. 12, 13 or 14 by the q_tau gene);
    ``fs[j]`` is FS at lag λ = j + 1; unavailable lags are outside the support."""
    support = [j for j in range(len(fs))
               if _mu(j + 1.0, f_tau) > 0 and (available is None or available[j])]
    if not support:
        return 0.0
    if q_tau <= 0.0:  # Eq. 13, existential
        best = 0.0
        for j in support:
            best = max(best, min(fs[j], _mu(j + 1.0, f_tau)))
        return best
    if q_tau >= 1.0:  # Eq. 14, universal
        worst = 1.0
        for j in support:
            worst = min(worst, max(fs[j], 1.0 - _mu(j + 1.0, f_tau)))
        return worst
    num = 0.0
    den = 0.0
    for j in support:  # Eq. 12
        num += min(fs[j], _mu(j + 1.0, f_tau))
        den += _mu(j + 1.0, f_tau)
    return _q(num / den, q_tau, slope)


def rule_dof(rule: Rule, gap: float, n_points: int, width: float, pattern: np.ndarray,
             slope: float = SLOPE) -> float:
    """DOF of one rule on one segment (loops): ``pattern`` is ``P[w, λ, h]`` of the segment
    (its first ``n_points`` points are used)."""
    cheap = min(_mu(gap, rule.gap), _mu(float(n_points), rule.n_points), _mu(width, rule.width))
    if cheap <= 0.0:
        return 0.0
    lags = pattern.shape[1]
    fs: list[float] = []
    available: list[bool] = []
    for j in range(lags):
        values = [float(pattern[rule.window, j, h]) for h in range(int(n_points))]
        ok = len(values) > 0 and all(math.isfinite(v) for v in values)
        available.append(ok)
        fs.append(filtered_signal(values, rule.f_s, rule.q_s, slope) if ok else 0.0)
    return min(cheap, temporal_dof(fs, rule.f_tau, rule.q_tau, available, slope))


def dof_reference(rules: RuleArrays, batch: SegmentBatch, slope: float = SLOPE) -> np.ndarray:
    """(R, n) DOF matrix by plain loops over rules and segments (oracle of :func:`dof_matrix`)."""
    out = np.zeros((len(rules), len(batch)))
    for r in range(len(rules)):
        rule = rules.rule(r)
        for i in range(len(batch)):
            out[r, i] = rule_dof(rule, float(batch.gap[i]), int(batch.n_points[i]),
                                 float(batch.width[i]), batch.pnew[i], slope)
    return out


def infer_reference(dof: np.ndarray, rules: RuleArrays, weights: str = "N",
                    aggregation: str = "M", min_psi: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`infer` by plain loops (Eq. 25–26, DESIGN §5's tie rule and threshold)."""
    R, n = dof.shape
    cls = np.zeros(n, dtype=np.int64)
    best = np.zeros(n)
    psi = np.zeros((n, 3))
    for i in range(n):
        top_phi = {MP: 0.0, SP: 0.0}
        top_dof = {MP: 0.0, SP: 0.0}
        for r in range(R):
            c = int(rules.cls[r])
            delta = 1.0 if weights == "N" else float(rules.confidence[r])
            phi = float(dof[r, i]) * delta  # Eq. 25
            if aggregation == "M":  # Eq. 26
                psi[i, c] = max(psi[i, c], phi)
            else:
                psi[i, c] += phi
            if phi > top_phi[c]:
                top_phi[c] = phi
                top_dof[c] = float(dof[r, i])
        if psi[i, MP] == 0.0 and psi[i, SP] == 0.0:
            cls[i] = SO
        elif max(psi[i, MP], psi[i, SP]) < min_psi:  # below the inference threshold
            cls[i] = SO
        elif psi[i, MP] > psi[i, SP]:
            cls[i] = MP
        elif psi[i, SP] > psi[i, MP]:
            cls[i] = SP
        else:
            cls[i] = MP if top_phi[MP] >= top_phi[SP] else SP
        best[i] = top_dof[cls[i]] if cls[i] != SO else 0.0
    return cls, best, psi
