"""Ray-cast laser range finders with range noise, mixed pixels and dropouts (DESIGN §8).

Every beam is intersected with every circle (legs, table legs, bins) and every segment
(walls, furniture) at once with numpy broadcasting; the nearest hit wins.

Sensor effects, applied in this order to the exact ranges:

1. **Range noise**: Gaussian, standard deviation ``range_noise`` (m).
2. **Mixed pixels**: at every depth edge (two neighbouring beams that both return, with
   exact ranges differing by more than ``mixed_min_jump``), with probability
   ``mixed_pixel_prob`` one of the two beams (chosen at random) returns a range uniformly
   between the foreground and background ranges (10–90 % of the way). A mixed pixel is a
   phantom point that belongs to no object: its truth is class ``so`` and object ``-1``.
3. **Dropouts**: each remaining return is lost with probability ``dropout_prob``
   (range NaN, an "erroneous measurement" in ROS REP 117).
4. Beams that hit nothing within ``range_max`` return ``+inf`` (REP 117 "no return").
5. Ranges (and the beam angles and range limits) are rounded to float32, the precision of
   ``sensor_msgs/LaserScan``, so that a run written to a bag reads back identical.

Truth per beam: the class code (``CLASS_CODES``: ``mp`` 1 for a leg of a moving person,
``sp`` 2 for a leg of a static person, ``so`` 0 for anything else, ``NO_RETURN`` -1 where
the final range is not a valid return) and the object id (the leg id, else -1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from recordings.model import CLASS_CODES, NO_RETURN

__all__ = ["LaserSpec", "ScanRender", "raycast", "raycast_uniform", "render_scan", "default_lasers"]


@dataclass(frozen=True)
class LaserSpec:
    """One simulated laser: beam geometry and its mounting pose on the robot."""

    beams: int = 720
    angle_min: float = -math.pi
    angle_increment: float = 2 * math.pi / 720
    range_min: float = 0.05
    range_max: float = 30.0
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame_id: str = "laser"
    topic: str = "/scan"

    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(self.beams, dtype=np.float64)

    @property
    def wraps(self) -> bool:
        """True when the last beam and the first are neighbours (a full circle)."""
        return abs(self.angle_increment) * self.beams >= 2 * math.pi - 1e-6


def _f32(v: float) -> float:
    """The nearest float32 value (scans are float32 in ROS: written runs read back identical)."""
    return float(np.float32(v))


def default_lasers(kind: str, resolution_deg: float = 0.5, range_max: float = 30.0,
                   fov_deg: float = 190.0, offset: float = 0.2) -> tuple[LaserSpec, ...]:
    """The laser set-ups of the scenarios.

    ``"360"``: one laser at the robot origin covering the whole circle (``360 /
    resolution_deg`` beams). ``"dual"``: a front laser at (+offset, 0, 0) and a rear laser at
    (-offset, 0, π), each covering ``fov_deg`` (like the paper's Pioneer with two lasers).
    """
    inc = _f32(math.radians(resolution_deg))
    rmin, rmax = _f32(0.05), _f32(range_max)
    if kind == "360":
        n = int(round(360.0 / resolution_deg))
        return (LaserSpec(n, _f32(-math.pi), _f32(2 * math.pi / n), rmin, rmax),)
    if kind == "dual":
        n = int(round(fov_deg / resolution_deg)) + 1
        amin = _f32(-math.radians(fov_deg) / 2)
        return (LaserSpec(n, amin, inc, rmin, rmax, (offset, 0.0, 0.0), "laser_front", "/scan_front"),
                LaserSpec(n, amin, inc, rmin, rmax, (-offset, 0.0, math.pi), "laser_rear", "/scan_rear"))
    raise ValueError(f"unknown laser set-up {kind!r} (expected '360' or 'dual')")


def raycast(origin: np.ndarray, angles: np.ndarray, circles: np.ndarray,
            segments: np.ndarray, range_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact first hits of rays from ``origin`` along world ``angles``.

    Parameters
    ----------
    origin : (2,) ray origin.
    angles : (B,) ray directions (rad, world frame).
    circles : (K, 3) ``x, y, r``.
    segments : (M, 4) ``x0, y0, x1, y1``.
    range_max : rays longer than this hit nothing.

    Returns
    -------
    ranges : (B,) distance to the first hit, ``inf`` when none within ``range_max``.
    hit : (B,) index of the object hit: ``0..K-1`` circles, ``K..K+M-1`` segments, ``-1`` none.
    """
    ox, oy = float(origin[0]), float(origin[1])
    dx = np.cos(angles)
    dy = np.sin(angles)
    B = angles.shape[0]
    best = np.full(B, np.inf)
    hit = np.full(B, -1, dtype=np.int64)
    K = circles.shape[0]
    if K:
        fx = ox - circles[:, 0]
        fy = oy - circles[:, 1]
        keep = np.hypot(fx, fy) - circles[:, 2] < range_max
        idx = np.flatnonzero(keep)
        if idx.size:
            fx, fy, r = fx[idx], fy[idx], circles[idx, 2]
            b = dx[:, None] * fx[None, :] + dy[:, None] * fy[None, :]  # (B, k)
            cc = fx * fx + fy * fy - r * r
            disc = b * b - cc[None, :]
            with np.errstate(invalid="ignore"):
                t = -b - np.sqrt(disc)
            t = np.where((disc >= 0) & (t > 1e-9), t, np.inf)
            j = np.argmin(t, axis=1)
            tb = t[np.arange(B), j]
            better = tb < best
            best = np.where(better, tb, best)
            hit = np.where(better, idx[j], hit)
    M = segments.shape[0]
    if M:
        px = segments[:, 0] - ox
        py = segments[:, 1] - oy
        ex = segments[:, 2] - segments[:, 0]
        ey = segments[:, 3] - segments[:, 1]
        denom = dx[:, None] * ey[None, :] - dy[:, None] * ex[None, :]
        num_t = (px * ey - py * ex)[None, :]
        num_u = px[None, :] * dy[:, None] - py[None, :] * dx[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num_t / denom
            u = num_u / denom
        ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
        t = np.where(ok, t, np.inf)
        j = np.argmin(t, axis=1)
        tb = t[np.arange(B), j]
        better = tb < best
        best = np.where(better, tb, best)
        hit = np.where(better, K + j, hit)
    far = best > range_max
    best[far] = np.inf
    hit[far] = -1
    return best, hit


def raycast_uniform(origin: np.ndarray, angle0: float, increment: float, beams: int,
                    circles: np.ndarray, segments: np.ndarray,
                    range_max: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`raycast` for evenly spaced beams ``angle0 + increment * i``, ``i < beams``.

    Same results, much less work: each object is only intersected with the beams inside
    the angle it subtends from ``origin`` (plus one beam of margin on each side), instead
    of every beam with every object.
    """
    ox, oy = float(origin[0]), float(origin[1])
    inc = float(increment)
    n_circle = int(round(2 * math.pi / inc)) if inc > 0 else 0
    if inc <= 0 or beams > n_circle:  # decreasing angles or more than a turn: the dense version
        ang = angle0 + inc * np.arange(beams)
        return raycast(origin, ang, circles, segments, range_max)
    best = np.full(beams, np.inf)
    hit = np.full(beams, -1, dtype=np.int64)
    K = circles.shape[0]
    M = segments.shape[0]
    starts, widths, ids = [], [], []
    if K:
        vx = circles[:, 0] - ox
        vy = circles[:, 1] - oy
        d = np.hypot(vx, vy)
        r = circles[:, 2]
        keep = np.flatnonzero((d > r) & (d - r < range_max))
        half = np.arcsin(np.minimum(1.0, r[keep] / d[keep]))
        starts.append(np.arctan2(vy[keep], vx[keep]) - half)
        widths.append(2 * half)
        ids.append(keep)
    if M:
        ax = segments[:, 0] - ox
        ay = segments[:, 1] - oy
        bx = segments[:, 2] - ox
        by = segments[:, 3] - oy
        ex, ey = bx - ax, by - ay
        ee = np.maximum(ex * ex + ey * ey, 1e-300)
        u = np.clip(-(ax * ex + ay * ey) / ee, 0.0, 1.0)
        dmin = np.hypot(ax + u * ex, ay + u * ey)
        keep = np.flatnonzero(dmin < range_max)
        pa = np.arctan2(ay[keep], ax[keep])
        pb = np.arctan2(by[keep], bx[keep])
        delta = np.mod(pb - pa + math.pi, 2 * math.pi) - math.pi
        starts.append(np.where(delta >= 0, pa, pb))
        widths.append(np.abs(delta))
        ids.append(K + keep)
    if not ids:
        return best, hit
    start = np.concatenate(starts)
    width = np.concatenate(widths)
    obj = np.concatenate(ids)
    rel = np.mod(start - angle0, 2 * math.pi)
    i0 = np.floor(rel / inc).astype(np.int64) - 1
    i1 = np.ceil((rel + width) / inc).astype(np.int64) + 1
    count = np.minimum(i1 - i0 + 1, n_circle)
    total = int(count.sum())
    if total == 0:
        return best, hit
    first = np.repeat(np.cumsum(count) - count, count)
    pair_obj = np.repeat(obj, count)
    beam = np.repeat(i0, count) + (np.arange(total) - first)
    beam = np.mod(beam, n_circle)
    ok = beam < beams
    beam, pair_obj = beam[ok], pair_obj[ok]
    a = angle0 + inc * beam.astype(np.float64)
    dx, dy = np.cos(a), np.sin(a)
    t = np.full(beam.shape[0], np.inf)
    is_c = pair_obj < K
    if K and is_c.any():
        c = circles[pair_obj[is_c]]
        fx, fy = ox - c[:, 0], oy - c[:, 1]
        b = dx[is_c] * fx + dy[is_c] * fy
        disc = b * b - (fx * fx + fy * fy - c[:, 2] ** 2)
        with np.errstate(invalid="ignore"):
            tc = -b - np.sqrt(disc)
        t[is_c] = np.where((disc >= 0) & (tc > 1e-9), tc, np.inf)
    is_s = ~is_c
    if M and is_s.any():
        sg = segments[pair_obj[is_s] - K]
        px, py = sg[:, 0] - ox, sg[:, 1] - oy
        ex, ey = sg[:, 2] - sg[:, 0], sg[:, 3] - sg[:, 1]
        ddx, ddy = dx[is_s], dy[is_s]
        denom = ddx * ey - ddy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = (px * ey - py * ex) / denom
            us = (px * ddy - py * ddx) / denom
        good = (np.abs(denom) > 1e-12) & (ts > 1e-9) & (us >= 0.0) & (us <= 1.0)
        t[is_s] = np.where(good, ts, np.inf)
    np.minimum.at(best, beam, t)
    win = np.isfinite(t) & (t == best[beam])
    hit[beam[win]] = pair_obj[win]
    far = best > range_max
    best[far] = np.inf
    hit[far] = -1
    return best, hit


@dataclass(frozen=True, eq=False)
class ScanRender:
    """One rendered scan: final ranges, truth, and the exact ranges and effect masks."""

    ranges: np.ndarray  # (B,) float64, inf = no return, NaN = dropout
    beam_class: np.ndarray  # (B,) int8 class codes
    beam_object: np.ndarray  # (B,) int32 leg id or -1
    exact: np.ndarray  # (B,) noise-free ranges (inf = nothing hit)
    mixed: np.ndarray  # (B,) bool: mixed pixel
    dropout: np.ndarray  # (B,) bool: return lost
    edges: int  # depth edges eligible for a mixed pixel


def render_scan(spec: LaserSpec, laser_pose: tuple[float, float, float], circles: np.ndarray,
                circle_object: np.ndarray, circle_class: np.ndarray, segments: np.ndarray,
                rng: np.random.Generator, range_noise: float, mixed_pixel_prob: float,
                mixed_min_jump: float, dropout_prob: float) -> ScanRender:
    """Ray-cast one scan from ``laser_pose`` (world frame) and apply the sensor effects.

    ``circle_object`` / ``circle_class`` give, per circle, the truth object id (leg id or
    -1) and class code; segments are always static objects (``so``, -1).
    """
    x, y, th = laser_pose
    exact, hit = raycast_uniform(np.array([x, y]), th + spec.angle_min, spec.angle_increment, spec.beams,
                                 circles, segments, spec.range_max)
    B = spec.beams
    K = circles.shape[0]
    returned = hit >= 0
    obj = np.full(B, -1, dtype=np.int32)
    cls = np.where(returned, CLASS_CODES["so"], NO_RETURN).astype(np.int8)
    on_circle = returned & (hit < K)
    hc = hit[on_circle]
    obj[on_circle] = circle_object[hc]
    cls[on_circle] = circle_class[hc]

    ranges = exact.copy()
    if range_noise > 0:
        ranges = ranges + rng.normal(0.0, range_noise, B)
    # mixed pixels at depth edges between beam i and its successor
    nxt = np.roll(np.arange(B), -1)
    pair_ok = returned & returned[nxt]
    if not spec.wraps:
        pair_ok[-1] = False
    with np.errstate(invalid="ignore"):
        jump = np.abs(exact - exact[nxt])
    edge = pair_ok & (jump > mixed_min_jump)
    n_edges = int(edge.sum())
    u_edge = rng.random(B)
    side = rng.random(B) < 0.5
    frac = rng.uniform(0.1, 0.9, B)
    mixed = np.zeros(B, dtype=bool)
    if mixed_pixel_prob > 0 and n_edges:
        chosen = np.flatnonzero(edge & (u_edge < mixed_pixel_prob))
        for i in chosen:  # few per scan
            j = nxt[i]
            target = i if side[i] else j
            if mixed[i] or mixed[j]:
                continue
            fg, bg = min(exact[i], exact[j]), max(exact[i], exact[j])
            ranges[target] = fg + frac[i] * (bg - fg)
            mixed[target] = True
        cls[mixed] = CLASS_CODES["so"]
        obj[mixed] = -1
    dropout = np.zeros(B, dtype=bool)
    if dropout_prob > 0:
        dropout = returned & (rng.random(B) < dropout_prob)
        ranges[dropout] = np.nan
    ranges[~returned] = np.inf
    ranges = ranges.astype(np.float32).astype(np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= spec.range_min) & (ranges <= spec.range_max)
    cls[~valid] = NO_RETURN
    obj[~valid] = -1
    return ScanRender(ranges, cls, obj, exact, mixed, dropout, n_edges)
