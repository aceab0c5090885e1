"""Simulated worlds: walls, furniture and leg-like clutter (DESIGN §8).

A :class:`World` holds what the lasers see — wall and furniture ``segments`` (line
segments) and ``circles`` (table and chair legs, bins, pillars) — plus ``footprints``:
segments the lasers do not see (a table top above the scan plane) that people and the
robot still walk around. Waypoints for people are drawn from the ``free`` rectangles.

All coordinates are in the world's own "map" frame; :class:`recordings.simulate.SimRun`
maps them into the run's "world" frame (the robot's pose at the first frame).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["World", "WorldBuilder", "segment_distances"]


def segment_distances(points: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances from every point to every segment, and the offsets from the closest points.

    Parameters
    ----------
    points : (N, 2) array
    segments : (M, 4) array of ``x0, y0, x1, y1``

    Returns
    -------
    dist : (N, M) Euclidean distances.
    dx, dy : (N, M) the point minus its closest point on each segment.
    """
    x0, y0 = segments[:, 0], segments[:, 1]
    ex, ey = segments[:, 2] - x0, segments[:, 3] - y0
    ee = ex * ex + ey * ey
    ee = np.where(ee > 0, ee, 1.0)
    wx = points[:, 0:1] - x0
    wy = points[:, 1:2] - y0
    u = np.clip((wx * ex + wy * ey) / ee, 0.0, 1.0)
    dx = wx - u * ex
    dy = wy - u * ey
    return np.sqrt(dx * dx + dy * dy), dx, dy


@dataclass(frozen=True, eq=False)
class World:
    """Static geometry of a simulated environment.

    Attributes
    ----------
    name : str
    segments : (M, 4) float array
        Walls and solid furniture edges seen by the lasers (``x0, y0, x1, y1``).
    circles : (K, 3) float array
        Round things seen by the lasers (``x, y, radius``): table/chair legs, bins, pillars.
    circle_kinds : tuple of str
        What each circle is (``"table_leg"``, ``"chair_leg"``, ``"bin"``, ``"pillar"``).
    segment_kinds : tuple of str
        What each segment is (``"wall"``, ``"counter"``, ``"chair_leg"``, ...).
    footprints : (F, 4) float array
        Segments invisible to the lasers that people and the robot avoid (table tops).
    free : (R, 4) float array
        Rectangles ``xmin, ymin, xmax, ymax`` where people may stand or aim for.
    blocked : (Q, 4) float array
        Rectangles inside solid things (counters, table tops) where nobody may stand.
    """

    name: str
    segments: np.ndarray
    circles: np.ndarray
    circle_kinds: tuple[str, ...]
    segment_kinds: tuple[str, ...]
    footprints: np.ndarray
    free: np.ndarray
    blocked: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    @functools.cached_property
    def obstacle_segments(self) -> np.ndarray:
        """Everything people avoid that is a segment (visible segments and footprints)."""
        return np.concatenate([self.segments, self.footprints]) if len(self.footprints) else self.segments

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clearance of each point from the nearest obstacle surface and the unit normal.

        Returns
        -------
        dist : (N,) distance to the nearest obstacle surface (negative inside a circle).
        normal : (N, 2) unit vector pointing from that obstacle towards the point.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        n = points.shape[0]
        best = np.full(n, np.inf)
        normal = np.zeros((n, 2))
        segs = self.obstacle_segments
        if len(segs):
            d, dx, dy = segment_distances(points, segs)
            j = np.argmin(d, axis=1)
            rows = np.arange(n)
            best = d[rows, j]
            normal = np.column_stack((dx[rows, j], dy[rows, j])) / np.maximum(best, 1e-9)[:, None]
        if len(self.circles):
            v = points[:, None, :] - self.circles[None, :, 0:2]
            dc = np.hypot(v[..., 0], v[..., 1])
            surf = dc - self.circles[None, :, 2]
            j = np.argmin(surf, axis=1)
            rows = np.arange(n)
            sc = surf[rows, j]
            better = sc < best
            best = np.where(better, sc, best)
            nc = v[rows, j] / np.maximum(dc[rows, j], 1e-9)[:, None]
            normal = np.where(better[:, None], nc, normal)
        return best, normal

    def repulsion(self, points: np.ndarray, body_radius: float, strength: float,
                  reach: float) -> np.ndarray:
        """Sum of exponential repulsions ``strength * exp(-(d - body_radius) / reach)``.

        A social-force term pushing people (``points``, (N, 2)) away from every obstacle.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        force = np.zeros_like(points)
        segs = self.obstacle_segments
        if len(segs):
            d, dx, dy = segment_distances(points, segs)
            mag = strength * np.exp(-(d - body_radius) / reach)
            mag = np.where(d < 4 * reach + body_radius, mag, 0.0) / np.maximum(d, 1e-6)
            force[:, 0] += (mag * dx).sum(axis=1)
            force[:, 1] += (mag * dy).sum(axis=1)
        if len(self.circles):
            vec = points[:, None, :] - self.circles[None, :, 0:2]
            dc = np.hypot(vec[..., 0], vec[..., 1])
            d = dc - self.circles[None, :, 2]
            mag = strength * np.exp(-(d - body_radius) / reach)
            mag = np.where(d < 4 * reach + body_radius, mag, 0.0)
            force += np.einsum("nm,nmj->nj", mag / np.maximum(dc, 1e-6), vec)
        return force

    def line_clearance(self, a: np.ndarray, b: np.ndarray, step: float = 0.2) -> float:
        """Smallest clearance along the straight line from ``a`` to ``b``."""
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        n = max(2, int(math.ceil(float(np.hypot(*(b - a))) / step)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        d, _ = self.nearest(a[None, :] * (1 - s) + b[None, :] * s)
        return float(d.min())

    def sample_free(self, rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """``n`` uniform points in the free rectangles (area-weighted), none inside a blocked one."""
        area = (self.free[:, 2] - self.free[:, 0]) * (self.free[:, 3] - self.free[:, 1])
        out = np.empty((0, 2))
        for _ in range(100):
            k = rng.choice(len(self.free), size=n, p=area / area.sum())
            r = self.free[k]
            u = rng.random((n, 2))
            pts = np.column_stack((r[:, 0] + u[:, 0] * (r[:, 2] - r[:, 0]),
                                   r[:, 1] + u[:, 1] * (r[:, 3] - r[:, 1])))
            out = np.concatenate([out, pts[~self.is_blocked(pts)]])
            if len(out) >= n:
                break
        return out[:n] if len(out) >= n else np.concatenate([out, pts[: n - len(out)]])

    def is_blocked(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: the point lies inside a blocked rectangle."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not len(self.blocked):
            return np.zeros(len(points), dtype=bool)
        b = self.blocked
        x, y = points[:, 0:1], points[:, 1:2]
        inside = (x >= b[:, 0]) & (x <= b[:, 2]) & (y >= b[:, 1]) & (y <= b[:, 3])
        return inside.any(axis=1)

    def transformed(self, pose: tuple[float, float, float]) -> "World":
        """The same world with every coordinate mapped by the rigid transform ``pose``."""
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)

        def tp(xy: np.ndarray) -> np.ndarray:
            return np.column_stack((x + c * xy[:, 0] - s * xy[:, 1], y + s * xy[:, 0] + c * xy[:, 1]))

        def ts(seg: np.ndarray) -> np.ndarray:
            if not len(seg):
                return seg.copy()
            return np.column_stack((tp(seg[:, 0:2]), tp(seg[:, 2:4])))

        circles = self.circles.copy()
        if len(circles):
            circles[:, 0:2] = tp(circles[:, 0:2])
        # free rectangles are only meaningful in the map frame: keep their axis-aligned hull
        corners = [tp(self.free[:, [i, j]]) for i, j in ((0, 1), (2, 1), (2, 3), (0, 3))]
        allc = np.stack(corners)
        free = np.column_stack((allc[..., 0].min(0), allc[..., 1].min(0),
                                allc[..., 0].max(0), allc[..., 1].max(0)))
        blocked = np.zeros((0, 4))
        if len(self.blocked):
            bc = np.stack([tp(self.blocked[:, [i, j]]) for i, j in ((0, 1), (2, 1), (2, 3), (0, 3))])
            blocked = np.column_stack((bc[..., 0].min(0), bc[..., 1].min(0),
                                       bc[..., 0].max(0), bc[..., 1].max(0)))
        return World(self.name, ts(self.segments), circles, self.circle_kinds, self.segment_kinds,
                     ts(self.footprints), free, blocked)


@dataclass
class WorldBuilder:
    """Collects walls, furniture and clutter, then freezes them into a :class:`World`."""

    name: str
    segments: list[tuple[float, float, float, float]] = field(default_factory=list)
    segment_kinds: list[str] = field(default_factory=list)
    circles: list[tuple[float, float, float]] = field(default_factory=list)
    circle_kinds: list[str] = field(default_factory=list)
    footprints: list[tuple[float, float, float, float]] = field(default_factory=list)
    free: list[tuple[float, float, float, float]] = field(default_factory=list)
    blocked: list[tuple[float, float, float, float]] = field(default_factory=list)

    def polyline(self, pts: list[tuple[float, float]], kind: str = "wall", closed: bool = False,
                 visible: bool = True) -> None:
        """Add the edges of a polyline (or closed polygon)."""
        seq = list(pts) + ([pts[0]] if closed else [])
        for (x0, y0), (x1, y1) in zip(seq[:-1], seq[1:]):
            if visible:
                self.segments.append((x0, y0, x1, y1))
                self.segment_kinds.append(kind)
            else:
                self.footprints.append((x0, y0, x1, y1))

    def rect(self, x0: float, y0: float, x1: float, y1: float, kind: str = "wall",
             visible: bool = True, solid: bool = False) -> None:
        """An axis-aligned rectangle; ``solid`` ones are blocked for people inside."""
        self.polyline([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], kind, closed=True, visible=visible)
        if solid:
            self.blocked.append((x0, y0, x1, y1))

    def square(self, x: float, y: float, side: float, kind: str) -> None:
        """A small square post (chair or table leg), axis-aligned, centred on (x, y)."""
        h = side / 2
        self.rect(x - h, y - h, x + h, y + h, kind)

    def circle(self, x: float, y: float, r: float, kind: str) -> None:
        self.circles.append((x, y, r))
        self.circle_kinds.append(kind)

    def table(self, rng: np.random.Generator, x: float, y: float, w: float, d: float,
              leg: tuple[float, float] = (0.02, 0.05), angle: float = 0.0,
              round_legs: bool | None = None, kind: str = "table_leg") -> None:
        """A table (or chair) of ``w`` × ``d`` m at (x, y): four legs seen, the top avoided."""
        side = float(rng.uniform(*leg))
        if round_legs is None:
            round_legs = bool(rng.random() < 0.5)
        c, s = math.cos(angle), math.sin(angle)
        inset = side
        corners = []
        for ux, uy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            lx, ly = ux * (w / 2 - inset), uy * (d / 2 - inset)
            corners.append((x + c * lx - s * ly, y + s * lx + c * ly))
        for cx, cy in corners:
            if round_legs:
                self.circle(cx, cy, side / 2, kind)
            else:
                self.square(cx, cy, side, kind)
        top = []
        for ux, uy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            lx, ly = ux * w / 2, uy * d / 2
            top.append((x + c * lx - s * ly, y + s * lx + c * ly))
        self.polyline(top, closed=True, visible=False)
        tx, ty = [q[0] for q in top], [q[1] for q in top]
        self.blocked.append((min(tx), min(ty), max(tx), max(ty)))

    def free_rect(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.free.append((x0, y0, x1, y1))

    def build(self) -> World:
        def arr(v: list, k: int) -> np.ndarray:
            return np.asarray(v, dtype=np.float64).reshape(-1, k)

        return World(self.name, arr(self.segments, 4), arr(self.circles, 3), tuple(self.circle_kinds),
                     tuple(self.segment_kinds), arr(self.footprints, 4), arr(self.free, 4),
                     arr(self.blocked, 4))
