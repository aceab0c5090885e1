"""The outputs of a tracked run, written as they are produced (DESIGN §7; docs/formats.md).

``poses.csv`` (:data:`POSE_COLUMNS`), ``segments.csv`` (``detection.SEGMENT_COLUMNS``) and
``tracks.csv`` (:data:`TRACK_COLUMNS`): one row per frame / segment / track and frame, lines
ending with ``\\n``, flushed every frame; ``config.toml`` and ``metrics.json`` beside them.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from detection import SEGMENT_COLUMNS, csv_header, segment_lines

__all__ = ["OUTPUT_FILES", "POSE_COLUMNS", "TRACK_COLUMNS", "Outputs", "pose_line", "track_lines",
           "prepare_out_dir", "write_json"]

OUTPUT_FILES = ("tracks.csv", "segments.csv", "poses.csv", "config.toml", "metrics.json")

TRACK_COLUMNS = ("frame", "stamp", "track", "x", "y", "vx", "vy", "cov_xx", "cov_xy", "cov_yy",
                 "state", "p_moving", "confirmed", "status", "legs")
POSE_COLUMNS = ("frame", "stamp", "x", "y", "theta", "flags")


def _fixed(v: float) -> str:
    """A position or velocity to the micrometre (``%.6g`` would round 12.3456789 m to 0.1 mm)."""
    v = float(v)
    return "" if math.isnan(v) else f"{v:.6f}"


def _g(v: float) -> str:
    """``%.6g``, empty for NaN."""
    v = float(v)
    return "" if math.isnan(v) else f"{v:.6g}"


def pose_line(index: int, stamp: float, pose: tuple[float, float, float], flags: tuple[str, ...]) -> str:
    """The ``poses.csv`` row of frame ``index`` (the flags in order, each once)."""
    return (f"{index},{stamp:.6f},{pose[0]:.6f},{pose[1]:.6f},{pose[2]:.6f},"
            f"{';'.join(dict.fromkeys(flags))}\n")


def track_lines(index: int, stamp: float, tracks: list[Any]) -> str:
    """The ``tracks.csv`` rows of one frame (``legs``: the segment indices of the track's legs)."""
    head = f"{index},{stamp:.6f},"
    out = []
    for t in tracks:
        legs = ";".join(str(i) for i in (getattr(m.segment, "index", None) for m in t.legs)
                        if i is not None)
        P = t.covariance
        out.append(f"{head}{t.id},{_fixed(t.x)},{_fixed(t.y)},{_fixed(t.vx)},{_fixed(t.vy)},"
                   f"{_g(P[0, 0])},{_g(P[0, 1])},{_g(P[1, 1])},"
                   f"{'moving' if t.moving else 'static'},{_g(t.p_moving)},"
                   f"{'1' if t.confirmed else '0'},{t.status},{legs}\n")
    return "".join(out)


class Outputs:
    """The CSV outputs of a run, written frame by frame as text and flushed every frame."""

    def __init__(self, out_dir: Path) -> None:
        self._files = [self._open(out_dir / name, header) for name, header in
                       (("poses.csv", POSE_COLUMNS), ("segments.csv", SEGMENT_COLUMNS),
                        ("tracks.csv", TRACK_COLUMNS))]

    @staticmethod
    def _open(path: Path, header: tuple[str, ...]) -> Any:
        f = open(path, "w", newline="")
        f.write(csv_header(header))
        return f

    def write(self, r: Any) -> None:
        """The rows of one :class:`tracker.app.pipeline.FrameResult`."""
        poses, segments, tracks = self._files
        fr = r.frame
        poses.write(pose_line(fr.index, fr.stamp, r.pose, r.pose_flags + fr.flags))
        segments.write(segment_lines(r.detections))
        tracks.write(track_lines(fr.index, fr.stamp, r.tracks))
        for f in self._files:
            f.flush()

    def close(self) -> None:
        for f in self._files:
            f.close()


def prepare_out_dir(out_dir: Path, overwrite: bool, error: type[Exception]) -> None:
    """Make ``out_dir``; refuse (``error``) one that holds results unless ``overwrite``."""
    if out_dir.exists() and not out_dir.is_dir():
        raise error(f"{out_dir}: exists and is not a folder")
    existing = [n for n in OUTPUT_FILES if (out_dir / n).exists()]
    if existing and not overwrite:
        raise error(f"{out_dir}: already holds results ({', '.join(existing)}); "
                            "use --overwrite to replace them")
    out_dir.mkdir(parents=True, exist_ok=True)
    for n in existing:
        (out_dir / n).unlink()


def write_json(path: Path, data: dict[str, Any]) -> None:
    """``data`` as JSON in ``path``, written whole (a temporary file renamed)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    os.replace(tmp, path)


