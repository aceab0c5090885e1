"""Small hand-made laser scenes for the detection tests: a square room, circular legs.

Ray casting is exact (walls as segments, legs as circles), so tests know every beam's object.
"""

from __future__ import annotations

import math

import numpy as np

from recordings.model import CLASS_CODES, NO_RETURN, Frame, FrameTruth, LaserScan, LegTruth

__all__ = ["cast", "scene_frame"]


def cast(pose, circles, room=5.0, beams=720, range_max=20.0, noise=0.0, rng=None):
    """Ranges, per-beam class codes and object ids of a 360° laser at ``pose`` (world).

    circles: list of (x, y, radius, class_code, object_id) in the world frame.
    room: half side of the square room centred on the world origin (None = no walls).
    """
    x0, y0, th0 = pose
    ang = -math.pi + (2 * math.pi / beams) * np.arange(beams)
    a = ang + th0
    dx, dy = np.cos(a), np.sin(a)
    r = np.full(beams, np.inf)
    cls = np.full(beams, NO_RETURN, np.int64)
    obj = np.full(beams, -1, np.int64)
    if room is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            for wall, d, o in ((room, dx, x0), (-room, dx, x0), (room, dy, y0), (-room, dy, y0)):
                t = (wall - o) / d
                t = np.where(t > 0, t, np.inf)
                closer = t < r
                r = np.where(closer, t, r)
                cls = np.where(closer, CLASS_CODES["so"], cls)
    for cx, cy, rad, code, oid in circles:
        ox, oy = x0 - cx, y0 - cy
        b = ox * dx + oy * dy
        c = ox * ox + oy * oy - rad * rad
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        t = np.where((disc >= 0) & (t > 0), t, np.inf)
        closer = t < r
        r = np.where(closer, t, r)
        cls = np.where(closer, code, cls)
        obj = np.where(closer, oid, obj)
    if noise and rng is not None:
        r = r + rng.normal(0, noise, beams)
    r = np.where(r > range_max, np.inf, r)
    cls = np.where(np.isfinite(r), cls, NO_RETURN)
    return r, cls, obj


def scene_frame(index, pose, circles, *, room=5.0, beams=720, noise=0.0, rng=None, stamp=None):
    """A :class:`Frame` of one 360° laser at the robot origin, with beam truth (world frame)."""
    r, cls, obj = cast(pose, circles, room=room, beams=beams, noise=noise, rng=rng)
    scan = LaserScan(stamp=0.1 * index if stamp is None else stamp, ranges=r,
                     angle_min=-math.pi, angle_increment=2 * math.pi / beams,
                     range_min=0.05, range_max=20.0)
    legs = tuple(LegTruth(id=int(oid), person_id=int(oid), x=cx, y=cy,
                          moving=(code == CLASS_CODES["mp"]), radius=rad)
                 for cx, cy, rad, code, oid in circles if code in (1, 2))
    truth = FrameTruth(frame="world", legs=legs, robot_pose=tuple(pose),
                       beam_class=(cls,), beam_object=(obj,))
    return Frame(index=index, stamp=scan.stamp, scans=(scan,), odometry=tuple(pose), truth=truth)
