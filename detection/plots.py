"""Fig. 2-style plots of one frame (paper §3): the grid of the scan alone, the accumulated
grid, P_new (Eq. 1), P_new with a window (Eq. 2) and the segments coloured by class."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from recordings.model import Frame, transform_points

from detection.detector import Detections, PeopleDetector
from detection.errors import DetectionError
from detection.pnew import pnew_grid

__all__ = ["plot_frame", "CLASS_COLOURS"]

CLASS_COLOURS = {"mp": "tab:red", "sp": "tab:blue", "so": "0.6", None: "0.8"}


def plot_frame(detector: PeopleDetector, detections: Detections, frame: Frame,
               path: str | Path | None = None, *, lag: int = 1, window: int | None = None,
               radius: float = 6.0, use_truth: bool | None = None) -> Any:
    """Draw the five panels of paper Fig. 2 for the frame just detected.

    Call it right after ``detector.detect(frame, pose)`` returned ``detections`` (the grids
    hold that frame's state). ``lag`` is λ of panels (c)–(d), ``window`` the half-size of
    panel (d) (default: the config's ``default_window``), ``radius`` the half side (m) of the
    area shown around the robot. Segments are coloured by predicted class, or by true class
    when there is no prediction (``use_truth`` forces one or the other).

    Returns the matplotlib Figure (saved to ``path`` when given).
    """
    import matplotlib
    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    g = detector.grids
    if g.pose is None or g.pose != detections.pose:
        raise DetectionError(f"plot_frame: frame {frame.index}: the detector's grids are not "
                             f"those of this detection (plot right after detect)")
    w = detector.config.default_window if window is None else int(window)
    have_lag = g.available_lags >= lag
    p_scan = g.scan_probability()
    p_now = g.probability(0)
    p_ref = g.probability(lag) if have_lag else np.full_like(p_now, 0.5)
    panels = [("(a) grid of this scan", p_scan, "gray_r"),
              ("(b) grid map", p_now, "gray_r"),
              (f"(c) P_new, λ={lag}", pnew_grid(p_now, p_ref, 0), "magma"),
              (f"(d) P_new, λ={lag}, size_w={w}", pnew_grid(p_now, p_ref, w), "magma")]
    x0, x1, y0, y1 = g.extent()
    rx, ry = detections.pose[0], detections.pose[1]
    c = g.cell_size
    i_lo, i_hi = int(max(0, (rx - radius - x0) / c)), int(min(g.n_cells, (rx + radius - x0) / c))
    j_lo, j_hi = int(max(0, (ry - radius - y0) / c)), int(min(g.n_cells, (ry + radius - y0) / c))
    ext = (x0 + i_lo * c, x0 + i_hi * c, y0 + j_lo * c, y0 + j_hi * c)
    fig, axes = plt.subplots(1, 5, figsize=(22, 4.8), constrained_layout=True)
    for ax, (title, img, cmap) in zip(axes, panels):
        sub = img[i_lo:i_hi, j_lo:j_hi]
        im = ax.imshow(sub.T, origin="lower", extent=ext, cmap=cmap, vmin=0, vmax=1,
                       interpolation="nearest")
        ax.set_title(title if have_lag or title.startswith(("(a)", "(b)")) else title + " (no past grid)")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    fig.colorbar(im, ax=axes[3], fraction=0.046)
    ax = axes[4]
    scan = frame.merged()
    segs = detections.segmentation
    pred_any = any(s.pred_class is not None for s in detections.segments)
    truth = (not pred_any) if use_truth is None else use_truth
    if len(segs):
        pts = transform_points(detections.pose, scan.xy[segs.beams])
        owner = segs.owner()
        cls = [(s.true_class if truth else s.pred_class) for s in detections.segments]
        colours = [CLASS_COLOURS.get(cls[m], "0.8") for m in owner]
        ax.scatter(pts[:, 0], pts[:, 1], s=4, c=colours)
    for s in detections.segments:
        k = s.true_class if truth else s.pred_class
        if k in ("mp", "sp"):
            ax.annotate(k, s.leg_centre_world, fontsize=7, color=CLASS_COLOURS[k])
    ax.plot([rx], [ry], marker="^", color="k")
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_aspect("equal")
    ax.set_title("(e) segments: " + ("true" if truth else "predicted") + " class "
                 "(red mp, blue sp, grey so)")
    fig.suptitle(f"frame {frame.index}, t = {frame.stamp:.2f} s")
    if path is not None:
        fig.savefig(path, dpi=90)
        plt.close(fig)
    return fig
