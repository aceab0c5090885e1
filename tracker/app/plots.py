"""Annotated plots of a tracked run (matplotlib): one frame, the map of the run, metrics over time.

Every plot has axes in metres (or time in seconds), a legend, and a title that names the run and
the frame. Frame plots colour the scan points by the class of their segment (moving-person leg,
static-person leg, static object), draw each track with its id, its 2σ covariance ellipse and its
trail, mark moving and static people differently, and draw the robot. Inputs are duck-typed so the
same functions draw live pipeline results and rows read back from an output folder.
"""

from __future__ import annotations

import math
from collections import defaultdict, deque
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from recordings.model import Frame, transform_points

from detection.segmentation import segment_beam_range

__all__ = ["plot_frame", "plot_map", "plot_metrics_over_time", "FrameRenderer", "MapAccumulator",
           "save_animation", "CLASS_COLOURS"]

CLASS_COLOURS = {"mp": "tab:red", "sp": "tab:blue", "so": "0.55", None: "0.75"}
CLASS_LABELS = {"mp": "leg of a moving person", "sp": "leg of a static person", "so": "static object",
                None: "not classified"}


def pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover - backend already fixed by the user
            pass
    import matplotlib.pyplot as plt

    return plt


def _ellipse(ax: Any, x: float, y: float, cov: np.ndarray, colour: str) -> None:
    from matplotlib.patches import Ellipse

    C = np.asarray(cov, dtype=np.float64)[:2, :2]
    C = 0.5 * (C + C.T)
    vals, vecs = np.linalg.eigh(C)
    vals = np.clip(vals, 1e-12, None)
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    ax.add_patch(Ellipse((x, y), 4 * math.sqrt(vals[1]), 4 * math.sqrt(vals[0]), angle=angle,
                         fill=False, color=colour, lw=1.0, alpha=0.8))


def _draw_robot(ax: Any, pose: Sequence[float], size: float = 0.35) -> None:
    from matplotlib.patches import Polygon

    x, y, th = pose
    pts = np.array([(size, 0.0), (-0.6 * size, 0.5 * size), (-0.6 * size, -0.5 * size)])
    ax.add_patch(Polygon(transform_points((x, y, th), pts), closed=True, color="k", alpha=0.85,
                         label="robot"))


def plot_frame(frame: Frame, pose: Sequence[float], segments: Iterable[Any], tracks: Iterable[Any], *,
               trails: dict[int, Sequence[tuple[float, float]]] | None = None,
               truth: Iterable[Any] | None = None, run_name: str = "run", ax: Any = None,
               extent: float | None = 8.0, start: float | None = None) -> Any:
    """Draw one frame: scan points by segment class, tracks (id, 2σ ellipse, trail), the robot.

    ``segments`` need ``first_beam``, ``last_beam``, ``pred_class`` (indices into
    ``frame.merged()``); ``tracks`` need ``id``, ``x``, ``y``, ``covariance`` (or ``cov``),
    ``moving``, ``confirmed``; ``truth`` (optional) persons with ``x``, ``y`` in the same world
    frame. Returns the matplotlib figure.
    """
    plt = pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.5, 7.5))
    else:
        fig = ax.figure
    scan = frame.merged()
    world = transform_points(tuple(pose), scan.xy) if len(scan) else np.zeros((0, 2))
    cls = np.full(len(scan), None, dtype=object)
    for s in segments:
        beams = segment_beam_range(int(s.first_beam), int(s.last_beam), len(scan))
        cls[beams] = s.pred_class if s.pred_class in ("mp", "sp") else "so"
    for name in ("so", None, "sp", "mp"):
        sel = np.array([c == name for c in cls], dtype=bool) & scan.valid
        if sel.any():
            ax.scatter(world[sel, 0], world[sel, 1], s=6 if name in ("mp", "sp") else 3,
                       c=CLASS_COLOURS[name], label=f"scan: {CLASS_LABELS[name]}", zorder=2)
    if truth is not None:
        tp = [(p.x, p.y) for p in truth]
        if tp:
            arr = np.array(tp)
            ax.scatter(arr[:, 0], arr[:, 1], marker="x", s=50, c="tab:green", label="true person",
                       zorder=3)
    shown = {"moving person (track)": False, "static person (track)": False, "tentative track": False}
    for t in tracks:
        cov = getattr(t, "covariance", None)
        if cov is None:
            cov = getattr(t, "cov", np.eye(2) * 0.01)
        if not t.confirmed:
            colour, marker, label = "0.5", "o", "tentative track"
        elif t.moving:
            colour, marker, label = "tab:red", "o", "moving person (track)"
        else:
            colour, marker, label = "tab:blue", "s", "static person (track)"
        ax.scatter([t.x], [t.y], marker=marker, s=70, facecolors="none", edgecolors=colour, lw=1.8,
                   label=None if shown[label] else label, zorder=4)
        shown[label] = True
        _ellipse(ax, t.x, t.y, cov, colour)
        if t.confirmed:
            ax.annotate(str(t.id), (t.x, t.y), xytext=(5, 5), textcoords="offset points",
                        fontsize=8, color=colour)
        if trails and t.id in trails and len(trails[t.id]) > 1:
            tr = np.asarray(trails[t.id])
            ax.plot(tr[:, 0], tr[:, 1], "-", color=colour, lw=0.9, alpha=0.7)
    _draw_robot(ax, pose)
    if extent is not None:
        ax.set_xlim(pose[0] - extent, pose[0] + extent)
        ax.set_ylim(pose[1] - extent, pose[1] + extent)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, world)")
    ax.set_ylabel("y (m, world)")
    t = frame.stamp - (start if start is not None else 0.0)
    ax.set_title(f"{run_name} — frame {frame.index} (t = {t:.2f} s)")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.grid(True, alpha=0.3)
    return fig


class MapAccumulator:
    """A coarse occupancy map of the whole run (hit counts per cell, bounded by cell size)."""

    def __init__(self, cell: float = 0.1, max_cells: int = 2_000_000) -> None:
        self.cell = cell
        self.max_cells = max_cells
        self.counts: dict[tuple[int, int], int] = defaultdict(int)
        self.robot: list[tuple[float, float]] = []

    def add(self, frame: Frame, pose: Sequence[float], stride: int = 2,
            exclude: np.ndarray | None = None) -> None:
        """Add the scan's hits (leaving out ``exclude``d beams, e.g. people's legs)."""
        scan = frame.merged()
        if len(scan):
            keep = scan.valid if exclude is None else scan.valid & ~exclude
            pts = transform_points(tuple(pose), scan.xy[keep][::stride])
            if len(self.counts) < self.max_cells:
                for i, j in np.floor(pts / self.cell).astype(np.int64).tolist():
                    self.counts[(i, j)] += 1
        self.robot.append((float(pose[0]), float(pose[1])))


def plot_map(acc: MapAccumulator, trails: dict[int, Sequence[tuple[float, float]]],
             moving: dict[int, bool], *, run_name: str = "run") -> Any:
    """The run in the world frame: accumulated scan hits, the robot path, every confirmed track."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 7.5))
    if acc.counts:
        ij = np.array(list(acc.counts.keys()))
        c = np.array(list(acc.counts.values()), dtype=np.float64)
        keep = c >= max(2, np.percentile(c, 20))
        ax.scatter((ij[keep, 0] + 0.5) * acc.cell, (ij[keep, 1] + 0.5) * acc.cell, s=1.5, c="0.35",
                   marker="s", label="map (scan hits, people left out)", zorder=1)
    if acc.robot:
        r = np.array(acc.robot)
        ax.plot(r[:, 0], r[:, 1], "k--", lw=1.2, label="robot path", zorder=2)
    shown = set()
    for tid, tr in trails.items():
        if len(tr) < 2:
            continue
        arr = np.asarray(tr)
        kind = "moving person track" if moving.get(tid, True) else "static person track"
        colour = "tab:red" if kind.startswith("moving") else "tab:blue"
        ax.plot(arr[:, 0], arr[:, 1], "-", color=colour, lw=1.0, alpha=0.75,
                label=None if kind in shown else kind, zorder=3)
        ax.annotate(str(tid), tuple(arr[-1]), fontsize=6, color=colour)
        shown.add(kind)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, world)")
    ax.set_ylabel("y (m, world)")
    ax.set_title(f"{run_name} — map of the run with every track")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def plot_metrics_over_time(stamps: Sequence[float], series: dict[str, Sequence[float]], *,
                           run_name: str = "run") -> Any:
    """Cumulative MOTA / precision / recall (or any named series) against time."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, values in series.items():
        ax.plot(stamps, values, label=name)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("value (cumulative)")
    ax.set_ylim(min(0.0, min((min(v) for v in series.values() if len(v)), default=0.0)) - 0.05, 1.05)
    ax.set_title(f"{run_name} — metrics over time (all frames so far)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


class FrameRenderer:
    """Keeps what the frame plots need while a run streams (bounded memory): the trails of the
    tracks (last ``trail_length`` positions), the map, the most crowded frame and a subsampled
    sequence of rendered frames for an animation."""

    def __init__(self, run_name: str, *, trail_length: int = 50, animate: bool = False,
                 max_animation_frames: int = 150, animation_stride: int = 2) -> None:
        self.run_name = run_name
        self.trail_length = trail_length
        self.trails: dict[int, deque] = {}
        self.full_trails: dict[int, list[tuple[float, float]]] = defaultdict(list)
        self.moving_votes: dict[int, list[int]] = defaultdict(lambda: [0, 0])
        self.map = MapAccumulator()
        self.best: Any = None
        self.best_score = -1
        self.animate = animate
        self.start: float | None = None
        self.images: list[Any] = []
        self.max_animation_frames = max_animation_frames
        self.stride = animation_stride
        self._count = 0

    def __call__(self, result: Any) -> None:
        if self.start is None:
            self.start = result.frame.stamp
        confirmed = [t for t in result.tracks if t.confirmed]
        for t in confirmed:
            self.trails.setdefault(t.id, deque(maxlen=self.trail_length)).append((t.x, t.y))
            if len(self.full_trails[t.id]) < 5000:
                self.full_trails[t.id].append((t.x, t.y))
            self.moving_votes[t.id][int(bool(t.moving))] += 1
        people = result.detections.beam_mask() if result.detections is not None else None
        self.map.add(result.frame, result.pose, exclude=people)
        truth = self.truth_of(result)
        if truth:  # the frame where most people are tracked (false tracks count against it)
            txy = np.array([(p.x, p.y) for p in truth])
            near = [bool(np.min(np.hypot(txy[:, 0] - t.x, txy[:, 1] - t.y)) <= 0.5) for t in confirmed]
            score = 2 * sum(near) - (len(near) - sum(near))
        else:
            score = len(confirmed)
        if score > self.best_score:
            self.best_score = score
            self.best = (result, {k: list(v) for k, v in self.trails.items()})
        if self.animate and self._count % self.stride == 0 and len(self.images) < self.max_animation_frames:
            self.images.append(self.render(result))
        self._count += 1

    @staticmethod
    def truth_of(result: Any) -> list[Any]:
        """The true persons of the frame in the estimated world frame (kiss and wheel poses are
        anchored at the first true pose on simulated runs, so world truth needs no alignment)."""
        if result.frame.truth is None:
            return []
        from tracker.app.evaluation import persons_world

        return persons_world(result.frame, result.pose, None)

    def render(self, result: Any) -> Any:
        """One frame as a PIL image."""
        from PIL import Image

        plt = pyplot()
        fig = plot_frame(result.frame, result.pose, result.detections.segments if result.detections else [],
                         result.tracks, trails={k: list(v) for k, v in self.trails.items()},
                         truth=self.truth_of(result), run_name=self.run_name, start=self.start)
        fig.set_size_inches(6, 6)
        fig.canvas.draw()
        img = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy())
        plt.close(fig)
        return img

    def moving(self) -> dict[int, bool]:
        return {k: v[1] >= v[0] for k, v in self.moving_votes.items()}


def save_animation(images: list[Any], path: str | Path, fps: float = 5.0) -> Path:
    """Write rendered frames as a GIF (pillow), or an MP4 when the path ends in .mp4 and ffmpeg
    is available."""
    path = Path(path)
    if not images:
        raise ValueError("no frame to animate")
    if path.suffix.lower() == ".mp4":
        import shutil

        if shutil.which("ffmpeg"):
            import matplotlib.animation as animation

            plt = pyplot()
            fig, ax = plt.subplots(figsize=(6, 6))
            ax.axis("off")
            artist = ax.imshow(np.asarray(images[0]))

            def update(k: int) -> Any:
                artist.set_data(np.asarray(images[k]))
                return (artist,)

            anim = animation.FuncAnimation(fig, update, frames=len(images))
            anim.save(str(path), writer=animation.FFMpegWriter(fps=fps))
            plt.close(fig)
            return path
        path = path.with_suffix(".gif")
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path
