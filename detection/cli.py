"""``qftrack detect RUN [--rules FILE] [--odometry kiss|wheel|truth] --out DIR``.

Runs the detection front end (:class:`detection.PeopleDetector`) over a recorded run and
writes ``DIR/segments.csv`` (columns: :mod:`detection.segments_csv`), one row per segment of
every frame, as the frames are processed (a run cut short keeps every finished frame).
``DIR/detect.json`` records the options and the
full detection config. ``--plot-frame N`` also draws the Fig. 2-style panels of frame N into
``DIR/frame_N.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Callable

__all__ = ["register", "cmd_detect", "pose_source"]


def register(sub: Any) -> None:
    """Add the ``detect`` subcommand to the ``qftrack`` subparsers."""
    p = sub.add_parser(
        "detect", help="segment scans, compute P_new patterns, classify legs; write segments.csv",
        description="Run the detection front end over a recorded run: segmentation, features "
                    "(nPoints, width, gap), world occupancy grids, P_new (Eq. 1-3) and, with a "
                    "rule base, the QFTR classification. Writes DIR/segments.csv as frames are "
                    "processed.")
    p.add_argument("run", help="the run (.npz, .bag, ROS2 bag folder, CARMEN log)")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--rules", help="rule base JSON (default: the shipped rule base; "
                                   "'none' for no classification)")
    p.add_argument("--odometry", choices=("kiss", "wheel", "truth"), default="kiss",
                   help="robot poses: KISS-ICP registration, raw wheel odometry, or the "
                        "ground-truth robot pose (simulated runs); default kiss")
    p.add_argument("--config", help="TOML file with a [detection] table of DetectionConfig fields")
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.add_argument("--plot-frame", type=int, help="also plot this frame (Fig. 2 panels)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing segments.csv")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_detect)


def pose_source(mode: str, source: str | None = None) -> Callable[[Any], tuple[float, float, float]]:
    """A function frame -> robot pose in the world frame, from
    ``odometry.LaserOdometry(mode).register(frame)`` (``kiss``, ``wheel`` or ``truth``);
    ``source`` names the run in error messages."""
    from odometry import LaserOdometry

    odo = LaserOdometry(mode=mode, source=source)

    def registered(frame: Any) -> tuple[float, float, float]:
        res = odo.register(frame)
        return (float(res.pose[0]), float(res.pose[1]), float(res.pose[2]))
    return registered


def cmd_detect(args: argparse.Namespace) -> int:
    from detection import (SEGMENT_COLUMNS, DetectionConfig, DetectionError, PeopleDetector,
                           csv_header, load_classifier, segment_lines)
    from recordings import open_run

    config = DetectionConfig.from_toml(args.config) if args.config else DetectionConfig()
    if args.max_frames is not None and args.max_frames < 1:
        raise DetectionError(f"--max-frames must be >= 1, got {args.max_frames}")
    out = Path(args.out)
    csv_path = out / "segments.csv"
    if csv_path.exists() and not args.overwrite:
        raise DetectionError(f"{csv_path}: exists (use --overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    classifier, rules_used = load_classifier(args.rules, config)
    poses = pose_source(args.odometry, str(args.run))
    detector = PeopleDetector(config, classifier)
    meta = {"run": str(args.run), "odometry": args.odometry, "rules": rules_used,
            "config": config.to_dict(), "columns": list(SEGMENT_COLUMNS)}
    (out / "detect.json").write_text(json.dumps(meta, indent=2) + "\n")
    n_frames = n_segments = 0
    plotted = False
    with open_run(args.run) as run, open(csv_path, "w", newline="") as fh:
        fh.write(csv_header(SEGMENT_COLUMNS))
        frames = run
        if not args.no_progress and sys.stderr.isatty():
            from tqdm import tqdm
            frames = tqdm(run, total=run.info.frames, unit="frame", desc="detect")
        for frame in frames:
            det = detector.detect(frame, poses(frame))
            fh.write(segment_lines(det))
            fh.flush()
            n_frames += 1
            n_segments += len(det.segments)
            if args.plot_frame is not None and frame.index == args.plot_frame:
                from detection.plots import plot_frame
                plot_frame(detector, det, frame, out / f"frame_{frame.index}.png")
                plotted = True
            if args.max_frames is not None and n_frames >= args.max_frames:
                break
    if args.plot_frame is not None and not plotted:
        raise DetectionError(f"--plot-frame {args.plot_frame}: no such frame in {args.run} "
                             f"({n_frames} frames read)")
    print(f"{n_frames} frames, {n_segments} segments -> {csv_path}")
    return 0
