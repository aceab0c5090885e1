"""The ``segments.csv`` table: one row per segment of every frame (``qftrack detect`` and the
pipeline write it).

Columns (:data:`SEGMENT_COLUMNS`): ``frame, stamp, segment, first_beam, last_beam, x, y``
(leg-centre estimate, world frame), ``n_points, width, gap, average_pnew`` (Eq. 16),
``t_pnew`` (Eq. 17), ``candidate``, ``pred_class, dof`` (empty without a classifier) and
``true_class`` (empty without ground truth). Lines end with ``\\n``; no field needs quoting.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SEGMENT_COLUMNS", "csv_header", "segment_lines"]

SEGMENT_COLUMNS = ("frame", "stamp", "segment", "first_beam", "last_beam", "x", "y", "n_points",
                   "width", "gap", "average_pnew", "t_pnew", "candidate", "pred_class", "dof",
                   "true_class")


def csv_header(columns: tuple[str, ...] = SEGMENT_COLUMNS) -> str:
    """The header line of a CSV table with these columns."""
    return ",".join(columns) + "\n"


def _g(v: float | None) -> str:
    """``%.6g`` of an optional float, empty for None / NaN."""
    return "" if v is None or v != v else format(v, ".6g")


def segment_lines(det: Any) -> str:
    """The ``segments.csv`` rows of one frame's :class:`detection.Detections` as CSV text."""
    head = f"{det.frame_index},{det.stamp:.6f},"
    return "".join(
        f"{head}{s.index},{s.first_beam},{s.last_beam},{s.leg_centre_world[0]:.4f},"
        f"{s.leg_centre_world[1]:.4f},{s.n_points},{s.width:.4f},{s.gap:.4f},"
        f"{_g(s.average_pnew)},{'' if s.t_pnew != s.t_pnew else int(s.t_pnew)},"
        f"{'1' if s.is_candidate else '0'},{s.pred_class or ''},{_g(s.dof)},{s.true_class or ''}\n"
        for s in det.segments)
