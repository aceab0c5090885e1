"""The spatio-temporal patterns that the QFTR classifier and the learner read (DESIGN §4–§6).

A :class:`SegmentBatch` holds, for many candidate segments at once, the three cheap features
and the probability-of-new pattern ``P[w, λ, h]`` of paper Eq. 3. The patterns are stored
compactly, one row per point, segments concatenated in order:

* ``values[p, w, j]``: point ``p`` (segment ``i`` owns the rows ``offsets[i] ..
  offsets[i + 1] − 1``), window half-size ``w = 0..W``, lag ``λ = j + 1`` (``j = 0..Λ-1``);
  ``NaN`` for lags whose reference grid does not exist yet (the first frames of a run);
* lags on the F_τ axis are the integers ``1..Λ`` (F_τ trapezoids live on that axis).

:attr:`SegmentBatch.pnew` is the same patterns padded to the longest segment,
``pnew[i, w, j, h]`` (NaN for ``h >= n_points[i]``), made when first read (the example sets
store that layout; on a detector frame 80 % of it would be padding).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["SegmentBatch"]


@dataclass(frozen=True, eq=False)
class SegmentBatch:
    """Features and P_new patterns of ``n`` segments (struct of arrays)."""

    gap: np.ndarray  # (n,) float64, m
    n_points: np.ndarray  # (n,) int64
    width: np.ndarray  # (n,) float64, m
    values: np.ndarray  # (Σ n_points, W+1, Λ) float64 in [0, 1], NaN for missing lags

    def __post_init__(self) -> None:
        n = self.gap.shape[0]
        npts = np.asarray(self.n_points)
        if not (npts.shape == (n,) and self.width.shape == (n,) and self.values.ndim == 3
                and self.values.shape[0] == int(npts.sum()) and (n == 0 or npts.min() >= 0)):
            raise ValueError(
                f"SegmentBatch: inconsistent shapes gap {self.gap.shape}, n_points "
                f"{npts.shape} (sum {int(npts.sum())}), width {self.width.shape}, values "
                f"{self.values.shape}")

    @classmethod
    def from_padded(cls, gap: np.ndarray, n_points: np.ndarray, width: np.ndarray,
                    pnew: np.ndarray) -> "SegmentBatch":
        """A batch from padded patterns ``pnew`` (n, W+1, Λ, H); points ``h >= n_points[i]``
        are dropped."""
        n_points = np.asarray(n_points, dtype=np.int64)
        pnew = np.asarray(pnew, dtype=np.float64)
        n = n_points.shape[0]
        if pnew.ndim != 4 or pnew.shape[0] != n or (n and int(n_points.max()) > pnew.shape[3]):
            raise ValueError(f"SegmentBatch.from_padded: patterns of shape {pnew.shape} for "
                             f"{n} segments of up to {int(n_points.max()) if n else 0} points")
        owner = np.repeat(np.arange(n), n_points)
        h = np.arange(owner.shape[0]) - np.repeat(np.cumsum(n_points) - n_points, n_points)
        return cls(np.asarray(gap, np.float64), n_points, np.asarray(width, np.float64),
                   pnew[owner, :, :, h])

    def __len__(self) -> int:
        return int(self.gap.shape[0])

    @property
    def windows(self) -> int:
        """W + 1, the number of window half-sizes."""
        return int(self.values.shape[1])

    @property
    def lags(self) -> int:
        """Λ, the number of lags."""
        return int(self.values.shape[2])

    @cached_property
    def offsets(self) -> np.ndarray:
        """(n + 1,) int64: segment i's points are the rows ``offsets[i]:offsets[i + 1]``."""
        out = np.zeros(len(self) + 1, np.int64)
        np.cumsum(self.n_points, out=out[1:])
        return out

    @cached_property
    def pnew(self) -> np.ndarray:
        """(n, W+1, Λ, H) the patterns padded with NaN to H = max n_points."""
        n = len(self)
        H = int(self.n_points.max()) if n else 0
        out = np.full((n, self.windows, self.lags, H), np.nan)
        owner = np.repeat(np.arange(n), self.n_points)
        h = np.arange(owner.shape[0]) - self.offsets[owner]
        out[owner, :, :, h] = self.values
        return out

    def take(self, index: np.ndarray) -> "SegmentBatch":
        """The sub-batch of the given segment indices (or boolean mask)."""
        idx = np.arange(len(self))[np.asarray(index)]
        counts = self.n_points[idx]
        rows = np.repeat(self.offsets[idx] - np.cumsum(counts) + counts, counts) + np.arange(
            int(counts.sum()))
        return SegmentBatch(self.gap[idx], counts, self.width[idx], self.values[rows])

    @staticmethod
    def concatenate(batches: "list[SegmentBatch]") -> "SegmentBatch":
        """Join batches (the same windows and lags)."""
        if not batches:
            raise ValueError("SegmentBatch.concatenate: no batches")
        shapes = {b.values.shape[1:] for b in batches}
        if len(shapes) != 1:
            raise ValueError(f"SegmentBatch.concatenate: windows×lags differ: {sorted(shapes)}")
        return SegmentBatch(np.concatenate([b.gap for b in batches]),
                            np.concatenate([b.n_points for b in batches]),
                            np.concatenate([b.width for b in batches]),
                            np.concatenate([b.values for b in batches]))
