"""Segmentation of a merged scan at range jumps (paper §3, DESIGN §4).

The merged scan (:class:`recordings.model.MergedScan`) is walked in bearing order. Two
consecutive beams ``i`` and ``i + 1`` belong to the same segment when both are valid and
their ranges differ by at most the jump threshold; an invalid beam ends a segment. When the
scan covers the whole circle (``wraps``) the last and the first beam are neighbours too, so
a segment may run across the end of the array: its ``first_beam`` is then larger than its
``last_beam``.

Segments are returned as a struct of arrays, :class:`Segments`; ``beams`` holds the beam
indices of all segments concatenated (segment ``m`` is ``beams[offsets[m]:offsets[m+1]]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detection._scan_kernel import segment
from detection.errors import DetectionError

__all__ = ["Segments", "segment_scan", "segment_beam_range", "segments_from_ranges"]


@dataclass(frozen=True, eq=False)
class Segments:
    """The segments S_1..S_M of one scan (paper §3: Ξ(t))."""

    first_beam: np.ndarray  # (M,) int64, index into the merged scan
    last_beam: np.ndarray  # (M,) int64 (< first_beam when the segment wraps)
    n_points: np.ndarray  # (M,) int64, nPoints = |S_m|
    beams: np.ndarray  # (sum n_points,) int64, beam indices of every segment in order
    offsets: np.ndarray  # (M + 1,) int64, segment m is beams[offsets[m]:offsets[m + 1]]
    n_beams: int  # beams of the merged scan

    def __len__(self) -> int:
        return int(self.n_points.shape[0])

    def beams_of(self, m: int) -> np.ndarray:
        """Beam indices of segment ``m`` in scan order."""
        return self.beams[self.offsets[m]:self.offsets[m + 1]]

    def owner(self) -> np.ndarray:
        """(sum n_points,) the segment index of every entry of ``beams``."""
        return np.repeat(np.arange(len(self), dtype=np.int64), self.n_points)


def segment_beam_range(first: int, last: int, n_beams: int) -> np.ndarray:
    """Beam indices of a segment given by its first and last beam (``first > last``: it wraps
    around the end of a 360° scan of ``n_beams`` beams)."""
    if first <= last:
        return np.arange(first, last + 1, dtype=np.int64)
    return np.concatenate((np.arange(first, n_beams, dtype=np.int64), np.arange(0, last + 1, dtype=np.int64)))


def segments_from_ranges(first: np.ndarray, last: np.ndarray, n_beams: int) -> Segments:
    """:class:`Segments` rebuilt from first / last beams (e.g. the rows of ``segments.csv``):
    a segment holds every beam from its first to its last, since invalid beams end segments."""
    if len(first) == 0:
        return _empty(n_beams)
    parts = [segment_beam_range(int(a), int(b), n_beams) for a, b in zip(first, last)]
    n_points = np.array([len(p) for p in parts], dtype=np.int64)
    offsets = np.concatenate(([0], np.cumsum(n_points))).astype(np.int64)
    return Segments(np.asarray(first, np.int64), np.asarray(last, np.int64), n_points,
                    np.concatenate(parts), offsets, int(n_beams))


def _empty(n: int) -> Segments:
    z = np.zeros(0, np.int64)
    return Segments(z, z, z, z, np.zeros(1, np.int64), n)


def segment_scan(ranges: np.ndarray, valid: np.ndarray, *, wraps: bool,
                 jump_threshold: float) -> Segments:
    """Split a scan into segments at range jumps and invalid beams (paper §3).

    Parameters
    ----------
    ranges : (n,) float
        Distances from the robot origin, in bearing order (NaN allowed where invalid).
    valid : (n,) bool
        Beams with a return.
    wraps : bool
        The beams cover the full circle: beam ``n - 1`` neighbours beam ``0``.
    jump_threshold : float
        A new segment starts where ``|r[i+1] - r[i]|`` exceeds this (m).

    Returns
    -------
    Segments
        In scan order; a wrapping segment (if any) is the last one.
    """
    r = np.ascontiguousarray(ranges, dtype=np.float64)
    v = np.ascontiguousarray(valid, dtype=bool)
    if r.ndim != 1 or v.shape != r.shape:
        raise DetectionError(f"segment_scan: field 'ranges' has shape {r.shape}, "
                             f"field 'valid' {v.shape}: need two equal 1-D arrays")
    if not (np.isfinite(jump_threshold) and jump_threshold > 0):
        raise DetectionError(f"segment_scan: field 'jump_threshold' must be > 0, got {jump_threshold!r}")
    status, first, last, n_points, beams, offsets = segment(r, v, bool(wraps), float(jump_threshold))
    if status:
        raise DetectionError("segment_scan: field 'ranges': a beam marked valid has a "
                             "non-finite range")
    return Segments(first, last, n_points, beams, offsets, r.shape[0])
