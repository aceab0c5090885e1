"""Relations files of the Freiburg SLAM benchmark (Kümmerle et al., Auton. Robots 27, 2009).

One relation a line: ``t1 t2 x y z roll pitch yaw`` — the robot pose at time ``t2``
expressed in the robot frame at time ``t1`` (z, roll and pitch are 0 for planar logs);
``t1`` and ``t2`` are scan stamps. Blank lines and lines starting with ``#`` are skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from odometry.errors import OdometryError
from recordings.errors import where

__all__ = ["Relations", "load_relations", "match_stamps"]


@dataclass(frozen=True, eq=False)
class Relations:
    """Relations as arrays: ``t1``, ``t2`` (n,) and ``pose`` (n, 3) = (x, y, yaw)."""

    t1: np.ndarray
    t2: np.ndarray
    pose: np.ndarray
    path: str = "<relations>"

    def __len__(self) -> int:
        return int(self.t1.shape[0])

    @property
    def span(self) -> np.ndarray:
        """``|t2 − t1|`` of each relation (s)."""
        return np.abs(self.t2 - self.t1)


def load_relations(path: str | Path) -> Relations:
    """Read a ``.relations`` file, with errors naming the file, line and field."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise OdometryError(f"{path}: cannot read relations file: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise OdometryError(f"{path}: not a text relations file ({exc.reason})") from exc
    names = ("t1", "t2", "x", "y", "z", "roll", "pitch", "yaw")
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) != 8:
            raise OdometryError(f"{where(path, line=number)}: {len(parts)} values, expected 8 "
                                f"(t1 t2 x y z roll pitch yaw)")
        values = []
        for name, token in zip(names, parts):
            try:
                v = float(token)
            except ValueError:
                raise OdometryError(f"{where(path, line=number, field=name)}: {token!r} is not a number") from None
            if not math.isfinite(v):
                raise OdometryError(f"{where(path, line=number, field=name)}: {token!r} is not finite")
            values.append(v)
        rows.append(values)
    if not rows:
        raise OdometryError(f"{path}: no relations in the file")
    a = np.array(rows)
    return Relations(a[:, 0], a[:, 1], a[:, [2, 3, 7]].copy(), str(path))


def match_stamps(stamps: np.ndarray, t: np.ndarray, tolerance: float) -> np.ndarray:
    """Index of the stamp nearest to each ``t`` (sorted ``stamps``), or -1 beyond ``tolerance``."""
    stamps = np.asarray(stamps, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if stamps.size == 0:
        return np.full(t.shape, -1, dtype=np.int64)
    order = np.argsort(stamps, kind="stable")
    s = stamps[order]
    i = np.searchsorted(s, t).clip(1, max(len(s) - 1, 1)) if len(s) > 1 else np.zeros(t.shape, np.int64)
    if len(s) > 1:
        left = i - 1
        i = np.where(np.abs(s[left] - t) <= np.abs(s[i] - t), left, i)
    ok = np.abs(s[i] - t) <= tolerance
    return np.where(ok, order[i], -1)
