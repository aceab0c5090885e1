"""The degree of fulfilment of QFTRs on segments (paper Eq. 9–14; DESIGN §5), compiled.

The DOF of rule ``r`` on segment ``i`` is::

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

:func:`dof_matrix` evaluates every rule on every segment in one compiled pass over the pairs
(the classifier and the genetic algorithm). Most pairs are zero (DESIGN §6 speed notes): the
cheap propositions (gap, nPoints, width) are evaluated first and the quantified temporal one
only where they are non-zero, on the lags of F_τ's support.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numba
import numpy as np

from detection.patterns import SegmentBatch
from detection.qftr.model import SLOPE, RuleArrays, trapezoid

__all__ = ["dof_matrix", "dof_pairs", "kernel_rules", "prepare", "segments_view"]


class _Segments(NamedTuple):
    """The kernel's view of a :class:`SegmentBatch`."""

    gap: np.ndarray  # (n,) float64
    n_points: np.ndarray  # (n,) int64
    width: np.ndarray  # (n,) float64
    values: np.ndarray  # (Σ n_points, W + 1, Λ) float64
    first: np.ndarray  # (n + 1,) int64: segment i's rows of ``values`` start at first[i]


class _Rules(NamedTuple):
    """The kernel's view of a :class:`RuleArrays` (C-contiguous float64 / int64)."""

    gap: np.ndarray  # (R, 4)
    n_points: np.ndarray  # (R, 4)
    width: np.ndarray  # (R, 4)
    window: np.ndarray  # (R,)
    f_s: np.ndarray  # (R, 4)
    q_s: np.ndarray  # (R,)
    q_tau: np.ndarray  # (R,)
    f_tau: np.ndarray  # (R, 4)
    mu_tau: np.ndarray  # (R, Λ): μ_Fτ(λ) of every rule at λ = 1..Λ


@numba.njit(cache=True, inline="always", error_model="numpy")
def _mu(x, a, b, c, d):  # pragma: no cover - compiled
    """Trapezoid membership μ(x; a, b, c, d) (0 for NaN), as selects without branches (the
    CPU cannot predict which piece a value falls on: ≈ 25 % faster DOF on a detector frame);
    the unused ratio may divide by zero, harmless with numpy's error model."""
    up = (x - a) / (b - a)
    dn = (d - x) / (d - c)
    r = dn if (c < x) & (x < d) else 0.0
    r = up if (a < x) & (x < b) else r
    return 1.0 if (b <= x) & (x <= c) else r


@numba.njit(cache=True, inline="always", error_model="numpy")
def _q(p, q, slope):  # pragma: no cover - compiled
    """Proportional quantifier μ_Q(p) (paper Fig. 4c)."""
    if p <= q - slope:
        return 0.0
    if p >= q:
        return 1.0
    return (p - (q - slope)) / slope


@numba.njit(cache=True, inline="always")
def _may_hold(x, a, b, c, d):  # pragma: no cover - compiled
    """Whether μ(x; a, b, c, d) can be > 0 (``b <= x <= c`` or ``a < x < d``), branch-free."""
    return ((b <= x) & (x <= c)) | ((a < x) & (x < d))


@numba.njit(cache=True, error_model="numpy")
def _row_range(values, first, H, w, j, finite, lo, hi):  # pragma: no cover - compiled
    """``finite[w, j]``: whether the segment's row ``values[first:first + H, w, j]`` is all
    finite; if so its least and largest values in ``lo[w, j]``, ``hi[w, j]``."""
    finite[w, j] = 1
    mn, mx = math.inf, -math.inf
    for h in range(H):
        v = values[first + h, w, j]
        if not math.isfinite(v):
            finite[w, j] = 0
            return
        mn, mx = min(mn, v), max(mx, v)
    lo[w, j], hi[w, j] = mn, mx


@numba.njit(cache=True, error_model="numpy")
def _support(x, a, b, c, d):  # pragma: no cover - compiled
    """The rows [lo, hi) of the sorted ``x`` where μ(x; a, b, c, d) can be > 0 (``a < x < d``
    or ``b <= x <= c``: one run of rows, since a <= b <= c <= d)."""
    lo = np.searchsorted(x, a, side="right") if a < b else np.searchsorted(x, b, side="left")
    hi = np.searchsorted(x, d, side="left") if c < d else np.searchsorted(x, c, side="right")
    return lo, hi


@numba.njit(cache=True, error_model="numpy")
def prepare(b, r):  # pragma: no cover - compiled
    """Per segment, the rules whose cheap propositions can hold: rules
    ``pairs[start[i]:start[i + 1]]`` of segment i, in rule order; returns (start, pairs).

    Most pairs fail (DESIGN §6 speed notes); the width is the most selective of the three:
    per rule, the segments whose width is in its support are a run of the segments sorted by
    width, and only those are tested on gap and nPoints."""
    n, R = b.gap.shape[0], r.window.shape[0]
    order = np.argsort(b.width, kind="mergesort")
    width, gap = b.width[order], b.gap[order]
    npts = b.n_points[order].astype(np.float64)
    runs = np.empty((R, 2), np.int64)
    for k in range(R):
        runs[k] = _support(width, r.width[k, 0], r.width[k, 1], r.width[k, 2], r.width[k, 3])
    total = 0
    for k in range(R):
        total += max(runs[k, 1] - runs[k, 0], 0)
    seg = np.empty(total, np.int64)  # the passing pairs, rule by rule: their segments
    rule = np.empty(total, np.int64)
    m = 0
    for k in range(R):
        g0, g1, g2, g3 = r.gap[k, 0], r.gap[k, 1], r.gap[k, 2], r.gap[k, 3]
        n0, n1, n2, n3 = r.n_points[k, 0], r.n_points[k, 1], r.n_points[k, 2], r.n_points[k, 3]
        for t in range(runs[k, 0], runs[k, 1]):
            seg[m] = order[t]
            rule[m] = k
            m += _may_hold(gap[t], g0, g1, g2, g3) & _may_hold(npts[t], n0, n1, n2, n3)
    start = np.zeros(n + 1, np.int64)  # the pairs segment by segment, rules in order
    for q in range(m):
        start[seg[q] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:n].copy()
    pairs = np.empty(m, np.int64)
    for q in range(m):
        pairs[fill[seg[q]]] = rule[q]
        fill[seg[q]] += 1
    return start, pairs


@numba.njit(cache=True, error_model="numpy")
def dof_pairs(b, r, slope):  # pragma: no cover - compiled
    """The DOF matrix in sparse form: ``(start, rule, dof)``, segment i's pairs being
    ``start[i]:start[i + 1]`` (rules in order), every other pair's DOF 0.

    The pairs are those of :func:`prepare`. Per segment, window and lag, the row's
    finiteness and range are found when a rule first needs them; a row entirely outside
    F_s's [a, d] sums to 0 without a loop. The existential quantifier (Eq. 13) stops once its
    maximum reaches the cheap minimum, skips lags whose μ_Fτ cannot raise it, and stops a
    row's sum once FS is surely 1."""
    start, pairs = prepare(b, r)
    mu_tau = r.mu_tau
    dof = np.zeros(pairs.shape[0])
    W1, L = b.values.shape[1], b.values.shape[2]
    finite = np.empty((W1, L), np.int8)  # -1 not looked at yet, 0 a value is NaN, 1 all finite
    lo = np.empty((W1, L))
    hi = np.empty((W1, L))
    for i in range(b.gap.shape[0]):
        H, f0 = b.n_points[i], b.first[i]
        if H == 0:
            continue
        npts = float(H)
        finite[:, :] = -1
        for p in range(start[i], start[i + 1]):
            k = pairs[p]
            c = min(_mu(b.gap[i], r.gap[k, 0], r.gap[k, 1], r.gap[k, 2], r.gap[k, 3]),
                    _mu(npts, r.n_points[k, 0], r.n_points[k, 1], r.n_points[k, 2],
                           r.n_points[k, 3]),
                    _mu(b.width[i], r.width[k, 0], r.width[k, 1], r.width[k, 2],
                           r.width[k, 3]))
            if c <= 0.0:
                continue
            w = r.window[k]
            fa, fb, fc, fd = r.f_s[k, 0], r.f_s[k, 1], r.f_s[k, 2], r.f_s[k, 3]
            q = r.q_s[k]
            exist = r.q_tau[k] <= 0.0
            thr = q * npts * (1.0 + 1e-12) if q > 0.0 else q  # Σμ >= thr: FS is surely 1
            num = den = best = 0.0
            worst = 1.0
            seen = False
            for j in range(L):
                m = mu_tau[k, j]
                if m <= 0.0 or (exist and seen and m <= best):
                    continue
                if finite[w, j] < 0:
                    _row_range(b.values, f0, H, w, j, finite, lo, hi)
                if finite[w, j] == 0:
                    continue  # lag outside the support (no reference grid yet)
                tot = 0.0
                if not (hi[w, j] < fa or lo[w, j] > fd):  # else every μ_Fs is 0
                    for h in range(H):
                        tot += _mu(b.values[f0 + h, w, j], fa, fb, fc, fd)
                        if exist and tot >= thr:
                            break
                fs = 1.0 if exist and tot >= thr else _q(tot / npts, q, slope)  # Eq. 11
                seen = True
                xm = min(fs, m)
                num += xm
                den += m
                best = max(best, xm)
                worst = min(worst, max(fs, 1.0 - m))
                if exist and best >= c:
                    break
            if not seen:
                continue
            if exist:
                dof[p] = min(c, best)  # Eq. 13
            elif r.q_tau[k] >= 1.0:
                dof[p] = min(c, worst)  # Eq. 14
            else:
                dof[p] = min(c, _q(num / den, r.q_tau[k], slope))  # Eq. 12
    return start, pairs, dof


def _check(rules: RuleArrays | _Rules, batch: SegmentBatch) -> None:
    if rules.window.shape[0] and (int(rules.window.min()) < 0 or int(rules.window.max()) >= batch.windows):
        bad = int(np.flatnonzero((rules.window < 0) | (rules.window >= batch.windows))[0])
        raise ValueError(f"rule {bad}: window {int(rules.window[bad])} out of range "
                         f"0..{batch.windows - 1} of the batch's patterns")


def segments_view(batch: SegmentBatch) -> _Segments:
    """The kernel's view of ``batch``."""
    f64 = np.float64
    return _Segments(np.ascontiguousarray(batch.gap, f64),
                     np.ascontiguousarray(batch.n_points, np.int64),
                     np.ascontiguousarray(batch.width, f64),
                     np.ascontiguousarray(batch.values, f64), batch.offsets)


def kernel_rules(rules: RuleArrays, lags: int) -> _Rules:
    """The kernel's view of ``rules`` for patterns of ``lags`` lags (contiguous copies where
    needed; keep it while the rules do not change)."""
    fields = [np.ascontiguousarray(getattr(rules, name), np.int64 if name == "window"
                                   else np.float64) for name in _Rules._fields[:-1]]
    lag_axis = np.arange(1, lags + 1, dtype=np.float64)
    mu_tau = trapezoid(lag_axis[None, :], *(rules.f_tau[:, k, None] for k in range(4)))
    return _Rules(*fields, np.ascontiguousarray(mu_tau.reshape(len(rules), lags)))


def dof_matrix(rules: RuleArrays | _Rules, batch: SegmentBatch, *,
               rows: np.ndarray | Sequence[int] | None = None,
               slope: float = SLOPE) -> np.ndarray:
    """Degree of fulfilment of every rule on every segment (Eq. 10–14).

    Parameters
    ----------
    rules : RuleArrays
        R rules (or their :func:`kernel_rules` for the batch's lags, made once for many
        calls).
    batch : SegmentBatch
        n segments.
    rows : indices or boolean mask, optional
        Evaluate only these rules (the result then has one row per selected rule).
    slope : float
        Slope s of the proportional quantifiers.

    Returns
    -------
    (R, n) float64 in [0, 1].
    """
    if rows is not None:
        rules = rules.take(rows)  # type: ignore[union-attr]
    _check(rules, batch)
    if isinstance(rules, RuleArrays):
        rules = kernel_rules(rules, batch.lags)
    elif rules.mu_tau.shape[1] != batch.lags:
        raise ValueError(f"rules prepared for {rules.mu_tau.shape[1]} lags, the batch has "
                         f"{batch.lags}")
    R, n = rules.window.shape[0], len(batch)
    out = np.zeros((R, n))
    if R and n:
        start, rule, dof = dof_pairs(segments_view(batch), rules, float(slope))
        out[rule, np.repeat(np.arange(n), np.diff(start))] = dof
    return out
