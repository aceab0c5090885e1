"""What differs between two frames: the check of every round trip (write → read) of the tests."""

from __future__ import annotations

import math

import numpy as np

from recordings.model import Frame, Pose


def frame_differences(a: Frame, b: Frame, *, float32: bool = False, atol: float = 1e-9) -> list[str]:
    """What differs between two frames (empty when they are the same).

    With ``float32=True`` ranges and angles are compared at ``float32`` precision (what a
    ROS ``sensor_msgs/LaserScan`` holds) and headings modulo 2π (a quaternion's).
    """
    out: list[str] = []

    def close(x: float | None, y: float | None, tol: float = atol) -> bool:
        if x is None or y is None:
            return x is y
        return abs(x - y) <= tol * max(1.0, abs(x))

    def pose_close(p: Pose | None, q: Pose | None) -> bool:
        if p is None or q is None:
            return p is q
        dth = p[2] - q[2]
        if float32:
            dth = math.atan2(math.sin(dth), math.cos(dth))
        return close(p[0], q[0]) and close(p[1], q[1]) and abs(dth) <= 1e-9 * max(1.0, abs(p[2]))

    def f32(v: float) -> float:
        return float(np.float32(v)) if float32 else v

    if a.index != b.index:
        out.append(f"index {a.index} != {b.index}")
    if not close(a.stamp, b.stamp):
        out.append(f"stamp {a.stamp!r} != {b.stamp!r}")
    if len(a.scans) != len(b.scans):
        return out + [f"{len(a.scans)} scans != {len(b.scans)}"]
    for k, (s, t) in enumerate(zip(a.scans, b.scans)):
        ra = np.asarray(s.ranges, dtype=np.float32 if float32 else np.float64)
        if not np.array_equal(ra, np.asarray(t.ranges, dtype=ra.dtype), equal_nan=True):
            out.append(f"scan {k}: ranges differ")
        for name in ("angle_min", "angle_increment", "range_min", "range_max"):
            if not close(f32(getattr(s, name)), f32(getattr(t, name)), 1e-7 if float32 else atol):
                out.append(f"scan {k}: {name} {getattr(s, name)!r} != {getattr(t, name)!r}")
        if not close(s.stamp, t.stamp):
            out.append(f"scan {k}: stamp {s.stamp!r} != {t.stamp!r}")
        if not pose_close(s.mount, t.mount):
            out.append(f"scan {k}: mount {s.mount} != {t.mount}")
        if (s.frame_id, s.topic) != (t.frame_id, t.topic):
            out.append(f"scan {k}: frame/topic {(s.frame_id, s.topic)} != {(t.frame_id, t.topic)}")
    if not pose_close(a.odometry, b.odometry):
        out.append(f"odometry {a.odometry} != {b.odometry}")
    if a.flags != b.flags:
        out.append(f"flags {a.flags} != {b.flags}")
    ta, tb = a.truth, b.truth
    if (ta is None) != (tb is None):
        return out + [f"truth {ta is not None} != {tb is not None}"]
    if ta is not None and tb is not None:
        if ta.frame != tb.frame:
            out.append(f"truth frame {ta.frame!r} != {tb.frame!r}")
        if ta.persons != tb.persons:
            out.append("truth persons differ")
        if ta.legs != tb.legs:
            out.append("truth legs differ")
        if not pose_close(ta.robot_pose, tb.robot_pose):
            out.append(f"truth robot_pose {ta.robot_pose} != {tb.robot_pose}")
        for name in ("beam_class", "beam_object"):
            x, y = getattr(ta, name), getattr(tb, name)
            if (x is None) != (y is None) or (x is not None and (
                    len(x) != len(y) or not all(np.array_equal(u, v) for u, v in zip(x, y)))):
                out.append(f"truth {name} differ")
    return out
