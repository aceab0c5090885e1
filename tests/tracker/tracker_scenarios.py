"""Hand-written tracking scenarios: people as centre trajectories, legs swinging with a gait."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from tracker import LegMeasurement, MultiTargetTracker, Track

DT = 0.1


@dataclass
class Person:
    """A person: ``path(t) -> (x, y, moving)``; legs ±0.1 m sideways and a gait swing."""

    id: int
    path: Callable[[float], tuple[float, float, bool]]
    phase: float = 0.0
    hidden: Callable[[float], bool] = lambda t: False

    def legs(self, t: float, with_class: bool = True) -> list[LegMeasurement]:
        x, y, moving = self.path(t)
        x2, y2, _ = self.path(t + 0.05)
        d = np.array([x2 - x, y2 - y])
        n = np.hypot(*d)
        fwd = d / n if n > 1e-9 else np.array([1.0, 0.0])
        side = np.array([-fwd[1], fwd[0]])
        swing = 0.15 * np.sin(2 * np.pi * t + self.phase) if moving else 0.0
        cls = ("mp" if moving else "sp") if with_class else None
        c = np.array([x, y])
        a = c + 0.1 * side + swing * fwd
        b = c - 0.1 * side - swing * fwd
        return [LegMeasurement(float(a[0]), float(a[1]), cls, 1.0),
                LegMeasurement(float(b[0]), float(b[1]), cls, 1.0)]


def run(people: list[Person], n_frames: int, tracker: MultiTargetTracker,
        with_class: bool = True, sensor: tuple[float, float] | None = None) -> list[tuple[float, dict[int, tuple[float, float, bool]], list[Track]]]:
    """Feed the tracker; return per frame (stamp, truth {id: (x, y, moving)}, tracks)."""
    out = []
    for k in range(n_frames):
        t = k * DT
        legs: list[LegMeasurement] = []
        truth = {}
        for p in people:
            truth[p.id] = p.path(t)
            if not p.hidden(t):
                legs += p.legs(t, with_class)
        tracks = tracker.step(legs, t, sensor=sensor)
        out.append((t, truth, tracks))
    return out


def identities(history, warmup: int = 5, radius: float = 0.5) -> dict[int, set[int]]:
    """For each truth person, the set of confirmed track ids matched to it after ``warmup``
    frames (optimal one-to-one matching within ``radius``). Also asserts no confirmed track is unmatched."""
    ids: dict[int, set[int]] = {}
    for k, (_, truth, tracks) in enumerate(history):
        if k < warmup:
            continue
        conf = [tr for tr in tracks if tr.confirmed]
        pids = list(truth)
        used = set()
        for pid in pids:
            ids.setdefault(pid, set())
        if conf and pids:
            D = np.array([[np.hypot(tr.x - truth[p][0], tr.y - truth[p][1]) for tr in conf]
                          for p in pids])
            for r, c in zip(*linear_sum_assignment(np.minimum(D, 1e3))):
                if D[r, c] < radius:
                    ids[pids[r]].add(conf[c].id)
                    used.add(c)
        extra = [conf[j].id for j in range(len(conf)) if j not in used]
        assert not extra, f"frame {k}: confirmed tracks {extra} match nobody"
    return ids


def line(x0: float, y0: float, vx: float, vy: float, moving: bool = True):
    return lambda t: (x0 + vx * t, y0 + vy * t, moving)
