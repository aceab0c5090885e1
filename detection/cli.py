"""``qftrack detect RUN [--rules FILE] [--odometry kiss|wheel|truth] --out DIR``.

Runs the detection front end (:class:`detection.PeopleDetector`) over a recorded run and
writes ``DIR/segments.csv``, one row per segment of every frame, as the frames are processed
(a run cut short keeps every finished frame): ``frame, stamp, segment, first_beam, last_beam,
x, y`` (leg-centre estimate, world frame), ``n_points, width, gap, average_pnew`` (Eq. 16),
``t_pnew`` (Eq. 17), ``candidate``, ``pred_class, dof`` (empty without a classifier) and
``true_class`` (empty without ground truth). ``DIR/detect.json`` records the options and the
full detection config. ``--plot-frame N`` also draws the Fig. 2-style panels of frame N into
``DIR/frame_N.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable, Iterator

__all__ = ["register", "cmd_detect", "CSV_COLUMNS", "pose_source", "load_classifier", "segment_rows",
           "segment_lines", "segment_text", "segment_values", "csv_header"]

CSV_COLUMNS = ("frame", "stamp", "segment", "first_beam", "last_beam", "x", "y", "n_points",
               "width", "gap", "average_pnew", "t_pnew", "candidate", "pred_class", "dof",
               "true_class")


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


_RULES_CACHE: dict[str, tuple[tuple[int, int, int], Any]] = {}  # path -> (stat key, RuleBase)


def _cached_rules(path: Path, load: Callable[[Path], Any]) -> Any:
    """``load(path)`` (the parsed rule base), parsed once per file version: cached by the
    resolved path, its size, mtime and inode (a rewritten file is parsed again); each call
    gets its own deep copy (≈ 5 ms a parse against ≈ 0.1 ms a copy; a Pipeline loads its
    rule file every time it is made)."""
    import copy

    try:
        st = path.stat()
    except OSError:
        return load(path)  # load_rules names the missing / unreadable file
    key = (st.st_mtime_ns, st.st_size, st.st_ino)
    name = str(path.resolve())
    hit = _RULES_CACHE.get(name)
    if hit is None or hit[0] != key:
        base = load(path)
        if len(_RULES_CACHE) >= 16:
            _RULES_CACHE.clear()
        _RULES_CACHE[name] = hit = (key, base)
    return copy.deepcopy(hit[1])


def load_classifier(rules: str | None, config: Any) -> tuple[Any, str | None]:
    """(classifier or None, rule file used or None). ``rules`` None = the shipped default;
    ``"none"`` = no classifier. The rule base must be made for the config's lags and windows."""
    from detection.errors import DetectionError
    from detection.qftr import QFTRClassifier
    from detection.rules import default_rules_path, load_rules

    if rules is not None and rules.lower() == "none":
        return None, None
    path = Path(rules) if rules is not None else default_rules_path()
    base = _cached_rules(path, load_rules)
    for name in ("lags", "windows"):
        have, want = getattr(base, name, None), getattr(config, name)
        if have is not None and int(have) != int(want):
            raise DetectionError(f"{path}: field {name!r}: the rule base expects {have}, the "
                                 f"detection config has {want}")
    return QFTRClassifier(base), str(path)


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return f"{v:.6g}"
    return str(v)


def segment_rows(det: Any) -> Iterator[list[str]]:
    """The ``segments.csv`` rows (:data:`CSV_COLUMNS`) of one frame's :class:`Detections`."""
    for s in det.segments:
        yield [str(det.frame_index), f"{det.stamp:.6f}", str(s.index), str(s.first_beam),
               str(s.last_beam), f"{s.leg_centre_world[0]:.4f}", f"{s.leg_centre_world[1]:.4f}",
               str(s.n_points), f"{s.width:.4f}", f"{s.gap:.4f}", _fmt(s.average_pnew),
               _fmt(None if math.isnan(s.t_pnew) else int(s.t_pnew)), "1" if s.is_candidate else "0",
               _fmt(s.pred_class), _fmt(s.dof), _fmt(s.true_class)]


def _g(v: float | None) -> str:
    """:func:`_fmt` of an optional float: ``%.6g``, empty for None / NaN."""
    return "" if v is None or v != v else f"{v:.6g}"


def segment_values(det: Any) -> list[tuple]:
    """The fields of one frame's segments as plain tuples (``index, first_beam, last_beam,
    x, y, n_points, width, gap, average_pnew, t_pnew, is_candidate, pred_class, dof,
    true_class``): cheap to build and to pickle; :func:`segment_text` formats them."""
    return [(s.index, s.first_beam, s.last_beam, s.leg_centre_world[0], s.leg_centre_world[1],
             s.n_points, s.width, s.gap, s.average_pnew, s.t_pnew, s.is_candidate, s.pred_class,
             s.dof, s.true_class) for s in det.segments]


def segment_text(frame_index: int, stamp: float, values: list[tuple]) -> str:
    """The ``segments.csv`` rows of :func:`segment_values` as CSV text: the same bytes as
    ``csv.writer`` (``\\r\\n`` line ends, no field needs quoting) writing
    :func:`segment_rows`, with one format per row instead of a list of fields (the pipeline
    writes ≈ 100 rows a frame)."""
    head = f"{frame_index},{stamp:.6f},"
    # _g inlined (a function call per field costs ≈ 10 % of the whole)
    return "".join(
        f"{head}{i},{first},{last},{x:.4f},{y:.4f},{n},{width:.4f},{gap:.4f},"
        f"{'' if avg is None or avg != avg else format(avg, '.6g')},"
        f"{'' if t != t else int(t)},{'1' if cand else '0'},{pred or ''},"
        f"{'' if dof is None or dof != dof else format(dof, '.6g')},{true or ''}\r\n"
        for i, first, last, x, y, n, width, gap, avg, t, cand, pred, dof, true in values)


def segment_lines(det: Any) -> str:
    """The ``segments.csv`` rows of one frame's :class:`Detections` as CSV text (see
    :func:`segment_text`)."""
    return segment_text(det.frame_index, det.stamp, segment_values(det))


def csv_header(columns: tuple[str, ...]) -> str:
    """A CSV header line as ``csv.writer`` writes it (``\\r\\n``)."""
    return ",".join(columns) + "\r\n"


def cmd_detect(args: argparse.Namespace) -> int:
    from detection.config import DetectionConfig
    from detection.detector import PeopleDetector
    from detection.errors import DetectionError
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
            "config": config.to_dict(), "columns": list(CSV_COLUMNS)}
    (out / "detect.json").write_text(json.dumps(meta, indent=2) + "\n")
    n_frames = n_segments = 0
    plotted = False
    with open_run(args.run) as run, open(csv_path, "w", newline="") as fh:
        fh.write(csv_header(CSV_COLUMNS))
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
