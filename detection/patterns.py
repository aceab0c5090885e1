"""The spatio-temporal patterns that the QFTR classifier and the learner read (DESIGN §4–§6).

A :class:`SegmentBatch` holds, for many candidate segments at once, the three cheap
features and the probability-of-new pattern ``P[w, λ, h]`` of paper Eq. 3, padded to the
longest segment of the batch with NaN. Axis conventions, shared by every module:

* ``pnew[i, w, j, h]``: segment ``i``, window half-size ``w = 0..W``, lag ``λ = j + 1``
  (``j = 0..Λ-1``), point ``h = 0..n_points[i]-1``; ``NaN`` for ``h >= n_points[i]`` and
  for lags whose reference grid does not exist yet (the first frames of a run).
* lags on the F_τ axis are the integers ``1..Λ`` (F_τ trapezoids live on that axis).

The detector computes the patterns compactly, ``values[p, w, j]`` for the points ``p`` of
all segments concatenated in order (80 % of the padded array is padding on a typical frame);
:func:`pad_patterns` turns them into the padded ``pnew``, and
:class:`detection.detector.CandidateBatch` does so only when ``pnew`` is first read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SegmentBatch", "pad_patterns"]


def pad_patterns(values: np.ndarray, n_points: np.ndarray) -> np.ndarray:
    """The padded ``pnew`` (n, W+1, Λ, H), H = max ``n_points``, of the compact patterns
    ``values`` (sum n_points, W+1, Λ): segment i's points are the rows ``offset_i ..
    offset_i + n_points[i] − 1``; NaN for ``h >= n_points[i]``."""
    n_points = np.asarray(n_points, dtype=np.int64)
    n = n_points.shape[0]
    H = int(n_points.max()) if n else 0
    if values.ndim != 3 or values.shape[0] != int(n_points.sum()):
        raise ValueError(f"pad_patterns: values of shape {values.shape} for "
                         f"{int(n_points.sum())} points")
    out = np.full((n, values.shape[1], values.shape[2], H), np.nan)
    owner = np.repeat(np.arange(n), n_points)
    h = np.arange(values.shape[0]) - np.repeat(np.cumsum(n_points) - n_points, n_points)
    out[owner, :, :, h] = values
    return out


@dataclass(frozen=True, eq=False)
class SegmentBatch:
    """Features and P_new patterns of ``n`` segments (struct of arrays)."""

    gap: np.ndarray  # (n,) float64, m
    n_points: np.ndarray  # (n,) int64
    width: np.ndarray  # (n,) float64, m
    pnew: np.ndarray  # (n, W+1, Λ, H) float64 in [0, 1], NaN-padded

    def __post_init__(self) -> None:
        n = self.gap.shape[0]
        if not (self.n_points.shape == (n,) and self.width.shape == (n,)
                and self.pnew.ndim == 4 and self.pnew.shape[0] == n):
            raise ValueError(
                f"SegmentBatch: inconsistent shapes gap {self.gap.shape}, n_points "
                f"{self.n_points.shape}, width {self.width.shape}, pnew {self.pnew.shape}")

    def __len__(self) -> int:
        return int(self.gap.shape[0])

    @property
    def windows(self) -> int:
        """W + 1, the number of window half-sizes."""
        return int(self.pnew.shape[1])

    @property
    def lags(self) -> int:
        """Λ, the number of lags."""
        return int(self.pnew.shape[2])

    def take(self, index: np.ndarray) -> "SegmentBatch":
        """The sub-batch of the given segment indices (or boolean mask)."""
        idx = np.asarray(index)
        return SegmentBatch(self.gap[idx], self.n_points[idx], self.width[idx], self.pnew[idx])

    @staticmethod
    def concatenate(batches: "list[SegmentBatch]") -> "SegmentBatch":
        """Join batches, re-padding the point axis to the longest segment."""
        if not batches:
            raise ValueError("SegmentBatch.concatenate: no batches")
        shapes = {b.pnew.shape[1:3] for b in batches}
        if len(shapes) != 1:
            raise ValueError(f"SegmentBatch.concatenate: windows×lags differ: {sorted(shapes)}")
        H = max(b.pnew.shape[3] for b in batches)
        pads = [np.pad(b.pnew, ((0, 0), (0, 0), (0, 0), (0, H - b.pnew.shape[3])),
                       constant_values=np.nan) for b in batches]
        return SegmentBatch(np.concatenate([b.gap for b in batches]),
                            np.concatenate([b.n_points for b in batches]),
                            np.concatenate([b.width for b in batches]),
                            np.concatenate(pads))
