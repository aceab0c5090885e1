"""The ``segments.csv`` table: one row per segment of every frame (``qftrack detect`` and the
pipeline write it).

Columns (:data:`SEGMENT_COLUMNS`): ``frame, stamp, segment, first_beam, last_beam, x, y``
(leg-centre estimate, world frame), ``n_points, width, gap, average_pnew`` (Eq. 16),
``t_pnew`` (Eq. 17), ``candidate``, ``pred_class, dof`` (empty without a classifier) and
``true_class`` (empty without ground truth). Lines end with ``\\n``; no field needs quoting.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SEGMENT_COLUMNS", "csv_header", "segment_values", "segment_text", "segment_lines"]

SEGMENT_COLUMNS = ("frame", "stamp", "segment", "first_beam", "last_beam", "x", "y", "n_points",
                   "width", "gap", "average_pnew", "t_pnew", "candidate", "pred_class", "dof",
                   "true_class")


def csv_header(columns: tuple[str, ...] = SEGMENT_COLUMNS) -> str:
    """The header line of a CSV table with these columns."""
    return ",".join(columns) + "\n"


def segment_values(det: Any) -> list[tuple]:
    """The fields of one frame's segments (a :class:`detection.Detections`) as plain tuples
    ``index, first_beam, last_beam, x, y, n_points, width, gap, average_pnew, t_pnew,
    is_candidate, pred_class, dof, true_class``; :func:`segment_text` formats them."""
    return [(s.index, s.first_beam, s.last_beam, s.leg_centre_world[0], s.leg_centre_world[1],
             s.n_points, s.width, s.gap, s.average_pnew, s.t_pnew, s.is_candidate, s.pred_class,
             s.dof, s.true_class) for s in det.segments]


def _g(v: float | None) -> str:
    """``%.6g`` of an optional float, empty for None / NaN."""
    return "" if v is None or v != v else format(v, ".6g")


def segment_text(frame_index: int, stamp: float, values: list[tuple]) -> str:
    """The ``segments.csv`` rows of :func:`segment_values` as CSV text."""
    head = f"{frame_index},{stamp:.6f},"
    return "".join(
        f"{head}{i},{first},{last},{x:.4f},{y:.4f},{n},{width:.4f},{gap:.4f},{_g(avg)},"
        f"{'' if t != t else int(t)},{'1' if cand else '0'},{pred or ''},{_g(dof)},{true or ''}\n"
        for i, first, last, x, y, n, width, gap, avg, t, cand, pred, dof, true in values)


def segment_lines(det: Any) -> str:
    """The ``segments.csv`` rows of one frame's :class:`detection.Detections` as CSV text."""
    return segment_text(det.frame_index, det.stamp, segment_values(det))
