"""``qftrack info RUN [--json]``: what a recorded run holds."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["register", "cmd_info", "info_dict"]


def register(sub: Any) -> None:
    """Add the ``info`` subcommand to the ``qftrack`` subparsers."""
    p = sub.add_parser(
        "info", help="show what a recorded run holds (frames, rate, lasers, odometry, truth)",
        description="Show what a recorded run holds: frames, duration, rate, lasers (beams, "
                    "field of view, frame), odometry, ground truth. Reads .npz runs, ROS1 "
                    ".bag files, ROS2 bag folders and CARMEN .clf/.log files.")
    p.add_argument("run", help="the run: .npz, .bag, a ROS2 bag folder, or a CARMEN log")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--count", action="store_true",
                   help="read every frame to count them exactly (after skipping bad stamps)")
    p.add_argument("--scan-topics", help="LaserScan topics to use, comma-separated (bags)")
    p.add_argument("--odom-topic", help="odometry topic (bags; '' for none)")
    p.add_argument("--truth-topic", help="ground-truth topic (bags; '' for none)")
    p.add_argument("--stamps", help="bags: header | bag | nominal:HZ | auto; CARMEN: ipc | logger")
    p.add_argument("--truth-csv", help="ground truth from a CSV file (see docs/formats.md)")
    p.set_defaults(func=cmd_info)


def _options(args: argparse.Namespace) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    for name in ("scan_topics", "odom_topic", "truth_topic", "stamps", "truth_csv"):
        value = getattr(args, name, None)
        if value is not None:
            opts[name] = value
    return opts


def info_dict(info: Any) -> dict[str, Any]:
    """The ``--json`` object of a :class:`~recordings.model.RunInfo`."""
    return {
        "path": info.path,
        "format": info.format,
        "frames": info.frames,
        "duration_s": info.duration_s,
        "rate_hz": info.rate_hz,
        "lasers": [{"topic": li.topic, "frame": li.frame, "beams": li.beams,
                    "fov_deg": round(li.fov_deg, 4)} for li in info.lasers],
        "has_odometry": info.has_odometry,
        "has_truth": info.has_truth,
        "truth_kind": info.truth_kind,
        "notes": list(info.notes),
    }


def cmd_info(args: argparse.Namespace) -> int:
    from recordings.readers import open_run

    with open_run(args.run, **_options(args)) as run:
        if args.count:
            n = 0
            for _ in run:
                n += 1
            run.info.frames = n
        d = info_dict(run.info)
    if args.json:
        json.dump(d, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    out = [f"run        {d['path']} ({d['format']})",
           f"frames     {d['frames']}",
           f"duration   {_fmt(d['duration_s'], 's', 2)}",
           f"rate       {_fmt(d['rate_hz'], 'Hz', 2)}"]
    for k, li in enumerate(d["lasers"]):
        head = "lasers" if k == 0 else ""
        out.append(f"{head:<10} {li['topic']} (frame {li['frame']}): {li['beams']} beams, "
                   f"{li['fov_deg']:.1f} deg")
    out.append(f"odometry   {'yes' if d['has_odometry'] else 'no'}")
    out.append(f"truth      {d['truth_kind'] or 'yes' if d['has_truth'] else 'no'}")
    for k, n in enumerate(d["notes"]):
        out.append(f"{'notes' if k == 0 else '':<10} {n}")
    print("\n".join(out))
    return 0


def _fmt(v: float | None, unit: str, digits: int) -> str:
    return "unknown" if v is None else f"{v:.{digits}f} {unit}"
