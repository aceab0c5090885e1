"""The end-to-end pipeline: recorded run → odometry → detection → tracker → outputs (DESIGN §1, §7).

:meth:`Pipeline.step` reads like the method, one frame at a time:

1. **odometry** — register the scan (KISS-ICP with the wheel odometry as the guess), leaving out
   the beams near the legs detected in the previous frame (moving people pull ICP off);
2. **detection** — add the scan to the occupancy grids, segment it, compute P_new patterns and
   classify the candidate segments with the QFTR rule base (or, with ``detector="truth"``, take
   the legs the ground truth says are visible: the oracle detector);
3. **tracking** — the legs, plus the track-aided ones (a candidate segment the rules call ``so``
   near a confirmed, moving track's predicted position, with some P_new:
   ``pipeline.aid_radius``; the segment's class stays the rules' own), go to the
   :class:`tracker.MultiTargetTracker` with the frame's scan (occlusions, negative information).

The merged scan of a frame is computed once (``Frame.merged`` keeps it): odometry, detection,
the people mask and the tracker all read the same one.

:func:`run_pipeline` streams a whole run through it in this process and writes the outputs as
they are produced (``config.toml`` first; ``poses.csv``, ``segments.csv``, ``tracks.csv``
flushed every frame; ``metrics.json`` at the end, also after Ctrl-C, over the frames done), so
that an interrupted run keeps what it did. Memory stays bounded: nothing per frame is kept but
the outputs' file handles, the grids' window and the tracker's state.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from recordings.errors import QftrackError
from recordings.model import Frame, compose_poses, invert_pose, transform_points

from tracker.app.outputs import OUTPUT_FILES, Outputs, prepare_out_dir, write_json
from tracker.app.settings import Config, dump_config

__all__ = [
    "OUTPUT_FILES", "FrameResult", "Pipeline", "PipelineError", "RunSummary", "run_pipeline",
    "sample_run_path", "aided_legs",
]

class PipelineError(QftrackError):
    """The pipeline cannot run with this input or configuration."""


def sample_run_path() -> Path:
    """The sample run shipped inside the package: a short simulated ``hall`` run with truth."""
    return Path(__file__).resolve().parents[1] / "data" / "sample_hall.npz"


@dataclass
class FrameResult:
    """What one :meth:`Pipeline.step` produced."""

    frame: Frame
    pose: tuple[float, float, float]
    pose_flags: tuple[str, ...]
    detections: Any  # detection.Detections
    measurements: list[Any]  # every tracker.LegMeasurement given to the tracker
    tracks: list[Any]  # tracker.Track


def aided_legs(pool: list[Any], tracks: list[Any], dt: float, radius: float) -> list[Any]:
    """The legs of ``pool`` within ``radius`` of a confirmed, moving track's position predicted
    ``dt`` seconds ahead (constant velocity). Static tracks get no aid: on a moving robot false
    tracks sit on static clutter, and aiding them kept them alive (fr079, 800 frames:
    confirmed track-frames 1328 without aid, 1947 with aid for every confirmed track)."""
    followed = [t for t in tracks if t.confirmed and t.moving]
    if not pool or not followed:
        return []
    txy = np.array([(t.x + t.vx * dt, t.y + t.vy * dt) for t in followed])
    pxy = np.array([(m.x, m.y) for m in pool], dtype=np.float64)
    near = ((pxy[:, None, :] - txy[None, :, :]) ** 2).sum(axis=2).min(axis=1) <= radius ** 2
    return [m for m, ok in zip(pool, near.tolist()) if ok]


class Pipeline:
    """Odometry → detection → tracking for one run, frame by frame.

    Parameters
    ----------
    config
        The full :class:`tracker.app.settings.Config` (defaults when None). ``config.pipeline``
        chooses the odometry mode, the detector (``qftr`` or the ``truth`` oracle) and the rule
        file; ``config.tracker`` the association (``jpda`` / ``gnn``) and every tracker setting.
    """

    def __init__(self, config: Config | None = None) -> None:
        from detection import PeopleDetector, load_classifier
        from odometry import LaserOdometry
        from tracker.tracker import MultiTargetTracker

        self.config = config = config or Config()
        p = config.pipeline
        self.rules_path: Path | None = None
        classifier = None
        if p.detector == "qftr":
            classifier, used = load_classifier(p.rules or None, config.detection)
            self.rules_path = Path(used) if used else None
        self.odometry = LaserOdometry(mode=p.odometry, config=config.odometry)
        self.detector = PeopleDetector(config.detection, classifier)
        self.tracker = MultiTargetTracker(config.tracker)
        self._legs = np.zeros((0, 2))  # world leg positions of the previous frame (people mask)
        self._tracks: list[Any] = []  # the previous frame's tracks (track-aided legs)
        self._stamp: float | None = None
        self._last_pose: tuple[float, float, float] | None = None
        self._last_odom: tuple[float, float, float] | None = None
        self._align: tuple[float, float, float] | None = None  # truth world -> estimated world

    def step(self, frame: Frame) -> FrameResult:
        """Process one frame (the frames of a run in time order)."""
        if "gap" in frame.flags:  # the recording jumps here: nothing before carries over
            self.reset()
        pose, flags = self.register(frame)                       # 1. odometry, people masked
        detections, legs, pool = self.detect(frame, pose)         # 2. detection
        dt = 0.0 if self._stamp is None else max(0.0, frame.stamp - self._stamp)
        legs = legs + aided_legs(pool, self._tracks, dt, self.config.pipeline.aid_radius)
        tracks = self.track(frame, pose, legs)                     # 3. tracking
        return FrameResult(frame, pose, flags, detections, legs, tracks)

    def register(self, frame: Frame) -> tuple[tuple[float, float, float], tuple[str, ...]]:
        """Stage 1: the robot pose of ``frame``, the beams near the previous frame's legs left out."""
        exclude = self._people_mask(frame) if self.config.pipeline.mask_people else None
        result = self.odometry.register(frame, exclude=exclude)
        pose = (float(result.pose[0]), float(result.pose[1]), float(result.pose[2]))
        self._last_pose, self._last_odom = pose, frame.odometry
        return pose, tuple(result.flags)

    def detect(self, frame: Frame, pose: tuple[float, float, float]) -> tuple[Any, list[Any], list[Any]]:
        """Stage 2: the frame's segments (grids, P_new, QFTR classes), the legs for the tracker
        (the rules' ``mp`` / ``sp`` segments, or the oracle's legs) and the pool of track-aided
        leg candidates (candidates the rules do not call a leg, with enough P_new)."""
        from tracker.app.oracle import truth_legs
        from tracker.types import LegMeasurement

        p = self.config.pipeline
        detections = self.detector.detect(frame, pose)
        pool: list[Any] = []
        if p.detector == "truth":
            if frame.truth is None:
                raise PipelineError(f"frame {frame.index}: --detector truth needs ground truth, "
                                    "and this frame has none")
            world = frame.truth.frame == "world"
            legs = truth_legs(frame, None if world else pose)
            if world:
                legs = self._truth_world_to_estimate(frame, pose, legs)
        else:
            legs = [LegMeasurement(float(s.leg_centre_world[0]), float(s.leg_centre_world[1]),
                                   s.pred_class, float(s.dof) if math.isfinite(s.dof) else 1.0,
                                   segment=s)
                    for s in detections.legs()]
            if p.aid_radius > 0:
                pool = [LegMeasurement(float(s.leg_centre_world[0]), float(s.leg_centre_world[1]),
                                       None, p.aid_score, segment=s)
                        for s in detections.segments
                        if s.is_candidate and s.pred_class not in ("mp", "sp")
                        and s.average_pnew >= p.aid_min_pnew]
        # the legs the detector found (not the track-aided ones) are masked in the next frame
        self._legs = np.array([(m.x, m.y) for m in legs], dtype=np.float64).reshape(-1, 2)
        return detections, legs, pool

    def track(self, frame: Frame, pose: tuple[float, float, float], legs: list[Any]) -> list[Any]:
        """Stage 3: the tracker's step with the frame's legs and, with ``pipeline.scan_occlusion``,
        its beams (:class:`tracker.visibility.ScanView`)."""
        from tracker.visibility import ScanView

        scan = ScanView.from_merged(frame.merged(), pose) if self.config.pipeline.scan_occlusion else None
        tracks = self.tracker.step(legs, frame.stamp, sensor=pose[:2], scan=scan)
        self._tracks, self._stamp = tracks, frame.stamp
        return tracks

    def reset(self) -> None:
        """Forget the map of the registration, the grids, the tracks (ids keep counting) and the
        previous frame: after a gap in the recording nothing before carries over."""
        self.odometry.reset()
        self.detector.reset()
        self.tracker.reset()
        self._legs = np.zeros((0, 2))
        self._tracks, self._stamp = [], None
        self._last_pose = self._last_odom = None

    def _truth_world_to_estimate(self, frame: Frame, pose: tuple[float, float, float],
                                 legs: list[Any]) -> list[Any]:
        """Bring simulator-world truth into the estimated world frame (anchored at frame 0)."""
        align = self.alignment(frame, pose)
        if align is None:
            return legs
        xy = transform_points(align, np.array([(m.x, m.y) for m in legs]).reshape(-1, 2))
        return [dataclasses.replace(m, x=float(q[0]), y=float(q[1])) for m, q in zip(legs, xy)]

    def alignment(self, frame: Frame, pose: tuple[float, float, float]) -> tuple[float, float, float] | None:
        """The fixed transform from the truth's world frame to the estimated world frame,
        fixed at the first frame with a true robot pose (estimate ∘ truth⁻¹)."""
        if self._align is None and frame.truth is not None and frame.truth.robot_pose is not None:
            self._align = compose_poses(pose, invert_pose(frame.truth.robot_pose))
        return self._align

    def _people_mask(self, frame: Frame) -> np.ndarray | None:
        """The valid beams within ``mask_radius`` of the previous frame's legs, both in the
        robot frame of ``frame``'s pose predicted from the last pose and the wheel increment
        (None: nothing to leave out)."""
        if not len(self._legs) or self._last_pose is None:
            return None
        predicted = self._last_pose
        if frame.odometry is not None and self._last_odom is not None:
            predicted = compose_poses(predicted, compose_poses(invert_pose(self._last_odom),
                                                               frame.odometry))
        scan = frame.merged()
        if not len(scan):
            return None
        legs = transform_points(invert_pose(predicted), self._legs)  # a few legs, not ≈ 700 beams
        x, y = scan.xy[:, 0].copy(), scan.xy[:, 1].copy()
        r2 = self.config.pipeline.mask_radius ** 2
        mask = np.zeros(len(x), dtype=bool)
        for lx, ly in legs:  # NaN (no return) is never inside
            mask |= (x - lx) ** 2 + (y - ly) ** 2 <= r2
        mask &= scan.valid
        return mask if mask.any() else None


@dataclass
class RunSummary:
    """What :func:`run_pipeline` did."""

    out_dir: Path
    frames: int
    seconds: float
    interrupted: bool
    metrics: dict[str, Any] | None = None
    skipped: list[str] = field(default_factory=list)


def run_pipeline(run: Any, out_dir: str | Path, config: Config | None = None, *,
                 overwrite: bool = False, progress: bool = False,
                 on_frame: Callable[[FrameResult], None] | None = None,
                 max_frames: int | None = None) -> RunSummary:
    """Stream ``run`` (an open :class:`recordings.Run`) through a :class:`Pipeline`.

    Writes ``config.toml`` first, then ``poses.csv``, ``segments.csv`` and ``tracks.csv`` row by
    row (flushed every frame), and ``metrics.json`` at the end when the run has ground truth —
    also when interrupted (Ctrl-C re-raises after the outputs are closed and complete).
    ``on_frame`` sees every :class:`FrameResult` (plots, animations).
    """
    from tracker.app.evaluation import StreamingEvaluator

    out_dir = Path(out_dir)
    prepare_out_dir(out_dir, overwrite, PipelineError)
    config = config or Config()
    pipeline = Pipeline(config)
    header = [f"# run: {run.path}"]
    if pipeline.rules_path is not None:
        header.append(f"# rules: {pipeline.rules_path}")
    (out_dir / "config.toml").write_text("\n".join(header) + "\n" + dump_config(config))
    evaluator = StreamingEvaluator(match_radius=config.pipeline.match_radius) if run.info.has_truth else None
    bar = None
    if progress:
        from tqdm import tqdm

        total = run.info.frames if max_frames is None else min(run.info.frames or max_frames, max_frames)
        bar = tqdm(total=total, unit="frame", desc=Path(str(run.path)).name, leave=False)
    outputs = Outputs(out_dir)
    t0 = time.perf_counter()
    n = 0
    interrupted = False
    try:
        for frame in run:
            if max_frames is not None and n >= max_frames:
                break
            r = pipeline.step(frame)
            outputs.write(r)
            if evaluator is not None and frame.truth is not None:
                evaluator.add(r, pipeline.alignment(frame, r.pose))
            n += 1
            if bar is not None:
                bar.update(1)
            if on_frame is not None:
                on_frame(r)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        outputs.close()
        if bar is not None:
            bar.close()
        metrics = None
        if evaluator is not None and evaluator.frames:
            metrics = evaluator.metrics()
            metrics["frames"] = n
            metrics["interrupted"] = interrupted
            write_json(out_dir / "metrics.json", metrics)
        summary = RunSummary(out_dir, n, time.perf_counter() - t0, interrupted, metrics)
    return summary
