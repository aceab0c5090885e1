"""Features of the segments of a scan (paper §3; DESIGN §4).

For segment S_m with points s_1..s_n (robot frame, in scan order):

* ``nPoints_m = |S_m|``;
* ``width_m = ‖s_1 − s_n‖`` (first to last point);
* ``gap_m = max(| ‖s_1^m‖ − ‖s_n^{m−1}‖ |, | ‖s_n^m‖ − ‖s_1^{m+1}‖ |)``: the larger range
  difference to the neighbouring segments, norms taken from the origin (the robot; paper
  footnote 2). **Decision:** the neighbours are the previous and next segments of the scan
  (invalid beams between them are skipped); a non-wrapping scan's first and last segments
  use their one neighbour; a lone segment of a non-wrapping scan has gap 0;
* the centroid (mean of the points);
* a leg-centre estimate: the beams see the near side of a leg, so the centroid of a circular
  arc lies ``π/4·ρ`` in front of the circle's centre (points evenly spread across the
  visible half); ``ρ`` is estimated as ``width/2`` clipped to the configured leg radii and the
  centroid is pushed away from the sensor by ``π/4·ρ``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detection._scan_kernel import features
from detection.segmentation import Segments

__all__ = ["SegmentFeatures", "segment_features"]


@dataclass(frozen=True, eq=False)
class SegmentFeatures:
    """Features of the M segments of one scan, robot frame."""

    n_points: np.ndarray  # (M,) int64
    width: np.ndarray  # (M,) float64, m
    gap: np.ndarray  # (M,) float64, m
    centroid: np.ndarray  # (M, 2) float64, robot frame
    leg_centre: np.ndarray  # (M, 2) float64, robot frame

    def __len__(self) -> int:
        return int(self.n_points.shape[0])


def segment_features(segments: Segments, xy: np.ndarray, ranges: np.ndarray, *, wraps: bool,
                     leg_radius: tuple[float, float] = (0.03, 0.10)) -> SegmentFeatures:
    """nPoints, width, gap (paper §3), centroid and leg centre of every segment.

    Parameters
    ----------
    segments
        From :func:`detection.segmentation.segment_scan` on the same scan.
    xy : (n, 2) float
        Beam end points in the robot frame.
    ranges : (n,) float
        ``‖s‖``: distances of the end points from the robot origin.
    wraps
        The scan covers the full circle (the last segment neighbours the first).
    leg_radius
        (min, max) radius of a leg for the leg-centre estimate (m).
    """
    width, gap, centroid, leg = features(
        np.ascontiguousarray(xy, np.float64), np.ascontiguousarray(ranges, np.float64),
        segments.first_beam, segments.last_beam, segments.beams, segments.offsets, bool(wraps),
        float(leg_radius[0]), float(leg_radius[1]))
    return SegmentFeatures(segments.n_points.copy(), width, gap, centroid, leg)
