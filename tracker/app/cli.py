"""The ``qftrack`` command line: one entry point, subcommands registered by each package, and
the application's own commands ``qftrack track``, ``qftrack evaluate``, ``qftrack plot``.

Each package that offers commands has a ``cli`` module with a ``register(subparsers)``
function; it adds its subparsers and sets ``func`` on each to a function taking the parsed
``argparse.Namespace`` and returning an exit code. Those modules import heavy things lazily,
inside the command functions, so that ``qftrack --help`` stays fast.

Errors: a :class:`recordings.errors.QftrackError` or a :class:`tracker.TrackerError` is
printed as one line (``qftrack: error: ...``) with exit code 2; Ctrl-C exits with 130 and
SIGTERM with 143, both after the outputs written so far are closed complete.
"""

from __future__ import annotations

import argparse
import importlib
import json
import signal
import sys
from pathlib import Path

__all__ = ["main", "build_parser", "register"]

# Every package's command module, in the order of --help (this module's own commands last).
COMMAND_MODULES = (
    "recordings.cli",            # info
    "recordings.simulate.cli",   # simulate
    "odometry.cli",              # odometry
    "detection.cli",             # detect
    "detection.rules_cli",       # rules show / rules plot
    "learning.cli",              # examples, learn, experiment
)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so that every ``finally`` closes the
    outputs complete."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="qftrack",
        description="Detect and track people in 2D laser range scans "
                    "(quantified fuzzy temporal rules, Kalman/IMM filters, JPDA/GNN).")
    from tracker import __version__
    parser.add_argument("--version", action="version", version=f"qftrack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that package offers no commands (yet)
                continue
            raise
        module.register(sub)
    register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from recordings.errors import QftrackError
    from tracker.errors import TrackerError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except (QftrackError, TrackerError) as exc:
        print(f"qftrack: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print("qftrack: terminated; outputs written so far are complete", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("qftrack: interrupted; outputs written so far are complete", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_options(args: argparse.Namespace) -> dict:
    opts: dict = {}
    if getattr(args, "scan_topic", None):
        opts["scan_topics"] = args.scan_topic
    if getattr(args, "truth_topic", None):
        opts["truth_topic"] = args.truth_topic
    if getattr(args, "truth_csv", None):
        opts["truth_csv"] = args.truth_csv
    return opts


def _config(args: argparse.Namespace):
    import dataclasses

    from tracker.app.settings import Config, load_config

    config = load_config(args.config) if args.config else Config()
    changes = {k: v for k, v in (("rules", args.rules), ("odometry", args.odometry),
                                 ("detector", args.detector), ("truth_topic", args.truth_topic))
               if v}
    if changes:
        config.pipeline = dataclasses.replace(config.pipeline, **changes)
    if args.association:
        config.sections["tracker"] = dataclasses.replace(config.tracker, association=args.association)
    return config


def cmd_track(args: argparse.Namespace) -> int:
    from tracker.app.pipeline import PipelineError, sample_run_path

    config = _config(args)
    if args.max_frames is not None and args.max_frames < 1:
        raise PipelineError(f"--max-frames must be at least 1, got {args.max_frames}")
    if args.jobs < 1:
        raise PipelineError(f"--jobs must be at least 1, got {args.jobs}")
    if len(args.run) > 1:
        if args.plots or args.animate:
            raise PipelineError("--plots / --animate draw one run: give one RUN")
        return _track_many(args, config)
    run_path = Path(args.run[0]) if args.run else sample_run_path()
    if not args.run and not run_path.is_file():
        raise PipelineError(f"{run_path}: the sample run is missing from this installation")
    return _track_one(args, config, run_path)


def _track_one(args: argparse.Namespace, config, run_path: Path) -> int:
    from recordings import open_run
    from tracker.app.pipeline import PipelineError, run_pipeline

    out = Path(args.out)
    renderer = None
    with open_run(run_path, **_run_options(args)) as run:
        if "truth" in (config.pipeline.detector, config.pipeline.odometry) and not run.info.has_truth:
            raise PipelineError(f"{run_path}: has no ground truth, needed by "
                                f"--detector truth / --odometry truth")
        if args.plots or args.animate:
            from tracker.app.plots import FrameRenderer
            renderer = FrameRenderer(run_path.name, animate=args.animate)
        summary = run_pipeline(run, out, config, overwrite=args.overwrite,
                               progress=not args.quiet and sys.stderr.isatty(),
                               on_frame=renderer, max_frames=args.max_frames)
    print(f"{summary.frames} frames of {run_path.name} in {summary.seconds:.1f} s "
          f"({summary.frames / max(summary.seconds, 1e-9):.1f} frames/s) -> {out}")
    if summary.metrics:
        from tracker.app.evaluation import format_metrics
        print(format_metrics(summary.metrics))
    if renderer is not None:
        _write_plots(renderer, out, summary, args.animate)
    return 0


def _track_many(args: argparse.Namespace, config) -> int:
    """Several runs: one folder each under --out, summary.csv, on --jobs processes or Dask."""
    from tracker.app.batch import track_many

    out = Path(args.out)
    if args.overwrite and (out / "summary.csv").is_file():
        (out / "summary.csv").unlink()  # every run again
    count = [0]

    def show(row: dict) -> None:
        count[0] += 1
        figures = f"MOTA {float(row['mota']):.3f}" if row.get("mota") not in (None, "") else ""
        print(f"[{count[0]}] {row['folder']}: {row['status']}"
              + (f", {row['frames']} frames in {float(row['seconds']):.1f} s" if row["status"] == "ok" else "")
              + (f", {figures}" if figures else ""), flush=True)

    rows = track_many(args.run, out, config, jobs=args.jobs, scheduler=args.scheduler,
                      run_options=_run_options(args), max_frames=args.max_frames, on_row=show)
    failed = [r for r in rows if r["status"] != "ok"]
    print(f"{len(rows) - len(failed)} run(s) tracked, {len(failed)} failed, "
          f"{len(args.run) - len(rows)} already done -> {out / 'summary.csv'}")
    return 2 if failed else 0


def _write_plots(renderer, out: Path, summary, animate: bool) -> None:
    from tracker.app.plots import plot_frame, plot_map, plot_metrics_over_time, save_animation, pyplot

    plt = pyplot()
    written = []
    if renderer.best is not None:
        result, trails = renderer.best
        fig = plot_frame(result.frame, result.pose,
                         result.detections.segments if result.detections else [], result.tracks,
                         trails=trails, truth=renderer.truth_of(result), run_name=renderer.run_name,
                         start=renderer.start)
        fig.savefig(out / "frame.png", dpi=120, bbox_inches="tight")
        plt.close(fig)
        written.append("frame.png")
    fig = plot_map(renderer.map, renderer.full_trails, renderer.moving(), run_name=renderer.run_name)
    fig.savefig(out / "map.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    written.append("map.png")
    series = _metric_series(out)
    if series is not None:
        stamps, values = series
        fig = plot_metrics_over_time(stamps, values, run_name=renderer.run_name)
        fig.savefig(out / "metrics.png", dpi=120, bbox_inches="tight")
        plt.close(fig)
        written.append("metrics.png")
    if animate and renderer.images:
        path = save_animation(renderer.images, out / "tracks.gif")
        written.append(path.name)
    print("plots: " + ", ".join(str(out / w) for w in written))


def _metric_series(out: Path):
    """Cumulative precision / recall of leg segments over time, from segments.csv (when it has
    true classes), counted by :class:`tracker.app.evaluation.DetectionScorer`."""
    import csv
    from types import SimpleNamespace

    from tracker.app.evaluation import DetectionScorer

    scorer = DetectionScorer()
    stamps, prec, rec = [], [], []

    def close(stamp: float) -> None:
        d = scorer.as_dict()
        stamps.append(stamp)
        prec.append(d["precision"])
        rec.append(d["recall"])

    last = None
    with open(out / "segments.csv", newline="") as f:
        for r in csv.DictReader(f):
            if not r["true_class"]:
                continue
            if last is not None and r["frame"] != last[0]:
                close(last[1])
            last = (r["frame"], float(r["stamp"]))
            scorer.add([SimpleNamespace(true_class=r["true_class"], pred_class=r["pred_class"] or None)])
    if last is not None:
        close(last[1])
    if not stamps:
        return None
    return stamps, {"precision (legs)": prec, "recall (legs)": rec}


def cmd_evaluate(args: argparse.Namespace) -> int:
    from recordings import open_run
    from tracker.app.evaluation import evaluate_outputs, format_metrics

    opts = {}
    if args.truth_topic:
        opts["truth_topic"] = args.truth_topic
    with open_run(args.truth, **opts) as run:
        if not run.info.has_truth:
            from tracker.app.evaluation import EvaluationError
            raise EvaluationError(f"{args.truth}: has no ground truth (try --truth-topic)")
        metrics = evaluate_outputs(args.dir, run, match_radius=args.radius,
                                   sector=tuple(args.sector) if args.sector else None)
    target = Path(args.json) if args.json else Path(args.dir) / "metrics.json"
    target.write_text(json.dumps(metrics, indent=2) + "\n")
    print(format_metrics(metrics))
    print(f"-> {target}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    import csv
    from collections import defaultdict

    import numpy as np

    from recordings import open_run
    from tracker.app.evaluation import EvaluationError
    from tracker.app.plots import pyplot, plot_frame

    out_dir = Path(args.dir)
    run_path = args.run
    if run_path is None:
        cfg = out_dir / "config.toml"
        if cfg.is_file():
            for line in cfg.read_text().splitlines():
                if line.startswith("# run: "):
                    run_path = line[len("# run: "):].strip()
                    break
    if not run_path:
        raise EvaluationError(f"{out_dir}: config.toml does not name the run; give --run")

    class Row:
        def __init__(self, **kw):
            self.__dict__.update(kw)

    segments, tracks = [], []
    trails: dict[int, list] = defaultdict(list)
    pose = None
    for name in ("poses.csv", "segments.csv", "tracks.csv"):
        if not (out_dir / name).is_file():
            raise EvaluationError(f"{out_dir / name}: missing (is this a qftrack output folder?)")
    with open(out_dir / "poses.csv", newline="") as f:
        for r in csv.DictReader(f):
            if int(r["frame"]) == args.frame:
                pose = (float(r["x"]), float(r["y"]), float(r["theta"]))
    if pose is None:
        raise EvaluationError(f"{out_dir / 'poses.csv'}: no frame {args.frame}")
    with open(out_dir / "segments.csv", newline="") as f:
        for r in csv.DictReader(f):
            if int(r["frame"]) == args.frame:
                segments.append(Row(first_beam=int(r["first_beam"]), last_beam=int(r["last_beam"]),
                                    pred_class=r["pred_class"] or None))
    with open(out_dir / "tracks.csv", newline="") as f:
        for r in csv.DictReader(f):
            fr = int(r["frame"])
            if fr > args.frame:
                break
            if r["confirmed"] == "1" and fr > args.frame - 50:
                trails[int(r["track"])].append((float(r["x"]), float(r["y"])))
            if fr == args.frame:
                cov = np.array([[float(r["cov_xx"]), float(r["cov_xy"])],
                                [float(r["cov_xy"]), float(r["cov_yy"])]])
                tracks.append(Row(id=int(r["track"]), x=float(r["x"]), y=float(r["y"]), covariance=cov,
                                  moving=r["state"] == "moving", confirmed=r["confirmed"] == "1"))
    with open_run(run_path) as run:
        frame = next((fr for fr in run if fr.index == args.frame), None)
    if frame is None:
        raise EvaluationError(f"{run_path}: no frame {args.frame}")
    plt = pyplot()
    fig = plot_frame(frame, pose, segments, tracks, trails=dict(trails), run_name=Path(run_path).name,
                     extent=args.extent)
    fig.savefig(args.out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    print(f"-> {args.out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("track", help="run the whole pipeline on recorded runs: tracks, metrics, plots",
                       description="Odometry → detection (QFTR) → tracking on a recorded run. Without "
                                   "RUN, the sample run shipped with the package. With several RUNs, "
                                   "one output folder per run under --out and --out/summary.csv "
                                   "(one row per run, written as each finishes); running the same "
                                   "command again skips the runs already done.")
    p.add_argument("run", nargs="*", help="recorded run(s) (.npz, .bag, ROS2 folder, CARMEN log)")
    p.add_argument("--rules", help="rule file (default: the rule base shipped with the package)")
    p.add_argument("--odometry", choices=("kiss", "wheel", "truth"), help="pose source (default kiss)")
    p.add_argument("--detector", choices=("qftr", "truth"),
                   help="qftr (default) or truth: the legs the ground truth says are visible (oracle)")
    p.add_argument("--association", choices=("jpda", "gnn"), help="data association (default jpda)")
    p.add_argument("--config", help="TOML configuration file (tables pipeline, odometry, detection, tracker)")
    p.add_argument("--out", required=True, help="output folder (several runs: a folder per run in it)")
    p.add_argument("--jobs", type=int, default=1, help="several runs: how many at once on this "
                   "machine (processes; default 1)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="several runs: send them to the Dask cluster at this address")
    p.add_argument("--plots", action="store_true", help="write frame.png, map.png, metrics.png")
    p.add_argument("--animate", action="store_true", help="write tracks.gif (MP4 needs ffmpeg)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace results already in --out (several runs: redo every run)")
    p.add_argument("--scan-topic", action="append", help="laser topic(s) of a bag (default: all)")
    p.add_argument("--truth-topic", help="bag topic holding ground truth")
    p.add_argument("--truth-csv", help="ground truth from a CSV annotation file")
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_track)

    e = sub.add_parser("evaluate", help="score an output folder against ground truth",
                       description="CLEAR MOT, IDF1, %%correct, precision/recall and state accuracy "
                                   "of the outputs in DIR against the ground truth of a run.")
    e.add_argument("dir", help="output folder of qftrack track")
    e.add_argument("--truth", required=True, help="run holding the ground truth")
    e.add_argument("--truth-topic", help="bag topic holding ground truth")
    e.add_argument("--radius", type=float, default=0.5, help="match radius (m), default 0.5")
    e.add_argument("--sector", type=float, nargs=2, metavar=("MIN_DEG", "MAX_DEG"),
                   help="score only this bearing sector of the laser's field of view")
    e.add_argument("--json", help="where to write the metrics (default DIR/metrics.json)")
    e.set_defaults(func=cmd_evaluate)

    q = sub.add_parser("plot", help="plot one frame of an output folder",
                       description="Scan points by class, segments, tracks with ids, ellipses and "
                                   "trails, the robot, for frame N of an output folder.")
    q.add_argument("dir", help="output folder of qftrack track")
    q.add_argument("--frame", type=int, required=True, help="frame index")
    q.add_argument("--out", required=True, help="PNG file to write")
    q.add_argument("--run", help="the recorded run (default: the one named in DIR/config.toml)")
    q.add_argument("--extent", type=float, default=8.0, help="half-size of the view (m)")
    q.set_defaults(func=cmd_plot)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
