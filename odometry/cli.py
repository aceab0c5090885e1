"""``qftrack odometry RUN [--mode kiss|wheel|truth] [--relations FILE] --out DIR``.

Writes ``DIR/poses.csv`` (``stamp,x,y,theta,flags``; flags separated by ``;``) and
``DIR/odometry_metrics.json`` (``relations_local`` / ``relations_all`` with
``trans_mean_m``, ``rot_mean_deg``, ``count`` when relations are given; ``ate_m``,
``rpe_trans_m``, ``rpe_rot_deg`` when the run has true robot poses).
"""

from __future__ import annotations

import argparse

__all__ = ["register", "run_odometry"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "odometry", help="estimate the robot trajectory of a run (KISS-ICP / wheel / truth)",
        description="Register the scans of a run with KISS-ICP (checked against the wheel "
                    "odometry), or integrate the wheel odometry, or take the true poses; write "
                    "poses.csv and odometry_metrics.json.")
    p.add_argument("run", help="recorded run (.bag, .clf, .npz, ROS2 folder, ...)")
    p.add_argument("--mode", choices=("kiss", "wheel", "truth"), default="kiss",
                   help="pose source (default: kiss)")
    p.add_argument("--relations", metavar="FILE",
                   help="Kümmerle et al. .relations file to score the trajectory against")
    p.add_argument("--tolerance", type=float, default=1e-3, metavar="S",
                   help="max |relation stamp - scan stamp| to match (s, default 0.001)")
    p.add_argument("--config", metavar="TOML",
                   help="TOML file whose [odometry] table overrides OdometryConfig fields")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_command)


def _command(args: argparse.Namespace) -> int:
    import json
    import sys

    from odometry.errors import OdometryError

    if not (args.tolerance > 0):
        raise OdometryError(f"--tolerance: {args.tolerance} must be positive")
    config = _load_config(args.config) if args.config else None
    metrics = run_odometry(args.run, args.out, mode=args.mode, relations=args.relations,
                           config=config, tolerance=args.tolerance,
                           progress=not args.no_progress and sys.stderr.isatty())
    print(json.dumps({k: v for k, v in metrics.items() if k != "config"}, indent=2))
    return 0


def _load_config(path: str):
    from odometry.config import OdometryConfig
    from odometry.errors import OdometryError
    from recordings.configs import read_toml

    table = read_toml(path, OdometryError).get("odometry", {})
    if not isinstance(table, dict):
        raise OdometryError(f"{path}: field 'odometry' must be a table")
    return OdometryConfig.from_mapping(table)


def run_odometry(run_path: str, out_dir: str, *, mode: str = "kiss", relations: str | None = None,
                 config=None, tolerance: float = 1e-3, progress: bool = False) -> dict:
    """Estimate the trajectory of a run, write ``poses.csv`` and ``odometry_metrics.json``.

    Returns the metrics dictionary written to the JSON file.
    """
    import json
    import time
    from pathlib import Path

    import numpy as np

    import recordings
    from odometry.config import OdometryConfig
    from odometry.laser_odometry import LaserOdometry
    from odometry.metrics import LOCAL_SPAN_S, ate, relation_error, rpe
    from odometry.relations import load_relations

    rel = load_relations(relations) if relations else None  # fail early on a bad file
    config = config or OdometryConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stamps: list[float] = []
    poses: list[tuple[float, float, float]] = []
    truth: list[tuple[float, float, float] | None] = []
    flag_counts: dict[str, int] = {}
    elapsed = 0.0
    with recordings.open_run(run_path) as run, open(out / "poses.csv", "w") as csv:
        odo = LaserOdometry(mode, config, source=str(run_path))
        frames = run
        if progress:
            from tqdm import tqdm

            frames = tqdm(run, total=getattr(run.info, "frames", None), unit="scan", desc="odometry")
        csv.write("stamp,x,y,theta,flags\n")
        for frame in frames:
            t0 = time.perf_counter()
            result = odo.register(frame)
            elapsed += time.perf_counter() - t0
            p = result.pose
            csv.write(f"{frame.stamp:.6f},{p.x:.6f},{p.y:.6f},{p.theta:.6f},{';'.join(result.flags)}\n")
            stamps.append(float(frame.stamp))
            poses.append((p.x, p.y, p.theta))
            t = frame.truth.robot_pose if frame.truth is not None and frame.truth.frame == "world" else None
            truth.append(None if t is None else tuple(float(v) for v in t))
            for f in result.flags:
                flag_counts[f] = flag_counts.get(f, 0) + 1
    n = len(poses)
    metrics: dict = {"run": str(run_path), "mode": mode, "frames": n,
                     "ms_per_scan": 1e3 * elapsed / n if n else None, "flags": flag_counts}
    S, P = np.array(stamps), np.array(poses).reshape(-1, 3)
    if rel is not None:
        if n == 0:
            raise recordings.RecordingError(f"{run_path}: no frames to score against {relations}")
        metrics["relations_all"] = relation_error(S, P, rel, tolerance=tolerance).to_dict()
        n_local = int(np.sum(rel.span < LOCAL_SPAN_S))
        metrics["relations_local"] = (
            relation_error(S, P, rel, max_span=LOCAL_SPAN_S, tolerance=tolerance).to_dict()
            if n_local else {"trans_mean_m": None, "rot_mean_deg": None, "count": 0})
    has = [t is not None for t in truth]
    if n and any(has):
        idx = np.flatnonzero(has)
        T = np.array([truth[i] for i in idx])
        metrics["ate_m"] = ate(P[idx], T)
        metrics["rpe_trans_m"], metrics["rpe_rot_deg"] = rpe(P[idx], T)
        metrics["truth_frames"] = int(idx.size)
    metrics["config"] = config.to_dict()
    (out / "odometry_metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics
