"""True classes of segments from a frame's ground truth (DESIGN §2).

Two sources, in order of preference:

* beam truth (``MergedScan.beam_class``, the simulator): the majority class of the segment's
  beams (``NO_RETURN`` beams ignored; ties go to ``mp``, then ``sp``, then ``so``);
* leg positions (``FrameTruth.legs``, or persons when no legs are given): a segment whose
  leg-centre estimate lies within ``tolerance`` (+ the leg's radius when known) of a true leg
  takes that leg's class (``mp`` if moving, ``sp`` if static, ``so`` when the state is unknown
  is *not* assumed: such segments get None); any other segment is ``so``.

Without truth the class is None.
"""

from __future__ import annotations

import math

import numpy as np

from recordings.model import CLASS_CODES, NO_RETURN, Frame, MergedScan, transform_points
from recordings.truth import segment_true_class as recordings_segment_true_class

from detection.errors import DetectionError
from detection.segmentation import Segments

__all__ = ["segment_true_class", "segment_true_classes", "truth_legs_robot"]

_TIE_ORDER = (CLASS_CODES["mp"], CLASS_CODES["sp"], CLASS_CODES["so"])
_NAMES: dict[int, str | None] = {v: k for k, v in CLASS_CODES.items()}
_NAMES[-1] = None  # no labelled beam


def segment_true_class(beam_class: np.ndarray) -> str | None:
    """Majority class of one segment's beams (``CLASS_CODES``; None if no beam has a class).

    The vote itself is :func:`recordings.truth.segment_true_class` (which says ``so`` where this
    says None); :func:`_majority` is its vectorized form over every segment of a frame.
    """
    codes = np.asarray(beam_class)
    if not np.any(codes != NO_RETURN):
        return None
    return recordings_segment_true_class(codes)


def _majority(beam_class: np.ndarray, segments: Segments) -> list[str | None]:
    """Vectorized :func:`segment_true_class` for every segment."""
    M = len(segments)
    if M == 0:
        return []
    codes = beam_class[segments.beams].astype(np.int64)
    known = codes != NO_RETURN
    if not ((codes[known] >= 0) & (codes[known] <= 2)).all():
        raise DetectionError(f"field 'beam_class': codes outside {sorted(CLASS_CODES.values())} "
                             f"and {NO_RETURN}")
    owner = segments.owner()
    counts = np.bincount(3 * owner[known] + codes[known], minlength=3 * M).reshape(M, 3)
    order = np.array(_TIE_ORDER)
    ranked = counts[:, order]  # columns in tie order: argmax takes the first maximum
    best = np.where(counts.any(axis=1), order[np.argmax(ranked, axis=1)], -1)
    return list(map(_NAMES.get, best.tolist()))


def truth_legs_robot(frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True leg (or person) positions of a frame in the robot frame.

    Returns
    -------
    xy : (k, 2) robot frame; radius : (k,) (NaN when unknown); moving : (k,) object array of
    True / False / None.
    """
    truth = frame.truth
    if truth is None:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, object)
    items = [l for l in truth.legs if l.visible] if truth.legs else list(truth.persons)
    if not items:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, object)
    xy = np.array([[it.x, it.y] for it in items], dtype=np.float64)
    radius = np.array([getattr(it, "radius", None) or np.nan for it in items], dtype=np.float64)
    moving = np.array([it.moving for it in items], dtype=object)
    name = truth.frame
    if name == "robot":
        pass
    elif name == "world":
        if truth.robot_pose is None:
            raise DetectionError(f"frame {frame.index}: field 'truth.robot_pose': needed to "
                                 f"bring world-frame legs into the robot frame")
        x, y, th = truth.robot_pose
        c, s = math.cos(th), math.sin(th)
        d = xy - (x, y)
        xy = np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]))
    elif name.startswith("laser:"):
        fid = name.split(":", 1)[1]
        mounts = [sc.mount for sc in frame.scans if sc.frame_id == fid]
        if not mounts:
            raise DetectionError(f"frame {frame.index}: field 'truth.frame': no scan has "
                                 f"frame_id {fid!r}")
        xy = transform_points(mounts[0], xy)
    else:
        raise DetectionError(f"frame {frame.index}: field 'truth.frame': unknown frame {name!r}")
    return xy, radius, moving


def segment_true_classes(frame: Frame, merged: MergedScan, segments: Segments,
                         leg_centres: np.ndarray, *, tolerance: float = 0.15) -> list[str | None]:
    """True class of every segment of a frame (beam truth first, else leg proximity).

    Parameters
    ----------
    leg_centres : (M, 2)
        Leg-centre estimates of the segments, robot frame (used with leg positions).
    tolerance
        Distance (m) beyond the leg radius within which a segment matches a true leg.
    """
    M = len(segments)
    if merged.beam_class is not None:
        return _majority(np.asarray(merged.beam_class), segments)
    if frame.truth is None:
        return [None] * M
    xy, radius, moving = truth_legs_robot(frame)
    if xy.shape[0] == 0:
        return ["so"] * M
    reach = tolerance + np.where(np.isnan(radius), 0.0, radius)
    d = np.hypot(leg_centres[:, None, 0] - xy[None, :, 0], leg_centres[:, None, 1] - xy[None, :, 1])
    d = np.where(d <= reach[None, :], d, np.inf)
    out: list[str | None] = []
    for m in range(M):
        k = int(np.argmin(d[m])) if M else 0
        if not np.isfinite(d[m, k]):
            out.append("so")
        elif moving[k] is None:
            out.append(None)
        else:
            out.append("mp" if moving[k] else "sp")
    return out
