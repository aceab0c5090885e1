"""The probability that an object is new (paper Eq. 1–3, 16–17; DESIGN §4).

Eq. 2 takes, for every cell (i, j), the minimum over a (2w+1)² window of
``P_occ^{ij}(t) · (1 − P_occ^{i+k, j+l}(t'))``; since the first factor does not depend on
(k, l) this equals ``P_occ^{ij}(t) · (1 − max_{k,l} P_occ^{i+k, j+l}(t'))`` (Eq. 1 is w = 0).
The front end needs the value only at the cells of candidate segments' points (Eq. 3):
:func:`candidates` picks the candidate segments and their distinct cells, :func:`pnew_at_cells`
evaluates Eq. 2 there for every window and lag (compiled, :mod:`detection._pnew_kernel`), and
:func:`pnew_summary` gives Eq. 16–17. :func:`pnew_grid` evaluates Eq. 2 over a whole grid
(plots) with ``scipy.ndimage.maximum_filter``; cells outside the stored window count as
unknown (P_occ = 0.5) there.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import maximum_filter

from detection import _pnew_kernel as kernel
from detection.config import DetectionConfig
from detection.errors import DetectionError
from detection.grid import OccupancyGrids
from detection.segmentation import Segments

__all__ = ["pnew_grid", "candidates", "pnew_at_cells", "pnew_summary"]


def pnew_grid(p_now: np.ndarray, p_ref: np.ndarray, w: int) -> np.ndarray:
    """Eq. 2 on a whole grid: ``P_new(t, t', w)`` for every cell (probabilities in, out)."""
    if p_now.shape != p_ref.shape or p_now.ndim != 2:
        raise DetectionError(f"pnew_grid: grids of shapes {p_now.shape} and {p_ref.shape}")
    if w < 0:
        raise DetectionError(f"pnew_grid: field 'w' must be >= 0, got {w}")
    m = maximum_filter(p_ref, size=2 * w + 1, mode="constant", cval=0.5) if w else p_ref
    return p_now * (1.0 - m)


def candidates(grids: OccupancyGrids, xy: np.ndarray, segments: Segments, width: np.ndarray,
               pose: tuple[float, float, float],
               config: DetectionConfig) -> tuple[np.ndarray, np.ndarray]:
    """The coarse size prefilter (DESIGN §4): segments whose width and point count are within
    the config's ``candidate_*`` bounds and whose points' cells all lie ``windows`` cells
    inside the grid window.

    Returns the candidate mask (M,) and the local cells (P, 2) of the candidates' points
    (candidates in order)."""
    c = config
    limits = kernel.CandidateLimits(grids.cell_size, grids.n_cells, int(c.windows),
                                    float(c.candidate_max_width), int(c.candidate_min_points),
                                    int(c.candidate_max_points))
    x, y, th = pose
    return kernel.candidate_cells(
        np.ascontiguousarray(xy, np.float64), segments.beams, segments.offsets,
        np.ascontiguousarray(width, np.float64), (float(x), float(y), math.cos(th), math.sin(th)),
        (int(grids.origin[0]), int(grids.origin[1])), limits)


def pnew_at_cells(grids: OccupancyGrids, cells: np.ndarray) -> np.ndarray:
    """Eq. 2 at the given local cells for every lag λ = 1..Λ and window w = 0..W (the
    config's ``windows``).

    Parameters
    ----------
    grids
        The occupancy grids, current grid included.
    cells : (n, 2) int
        Local array indices, each at least W cells inside the window.

    Returns
    -------
    (n, W + 1, Λ) float64
        ``P_new`` per cell, window and lag; NaN for lags whose grid does not exist yet.
    """
    cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1, 2)
    W = grids.config.windows
    if len(cells) and (cells.min() < W or cells.max() >= grids.n_cells - W):
        raise DetectionError(f"pnew_at_cells: field 'cells': a cell lies within {W} cells of "
                             f"the grid window's border or outside it")
    if 2 * cells.shape[0] > grids.maxima.cell.shape[0]:
        grids.forget_maxima(capacity=2 * cells.shape[0])
    out = np.empty((cells.shape[0], W + 1, grids.lags))
    kernel.pnew_at(grids.ring, grids.slots(), grids.stamps, grids.grid_id, cells, grids.maxima,
                   out)
    return out


def pnew_summary(values: np.ndarray, n_points: np.ndarray,
                 window: int) -> tuple[np.ndarray, np.ndarray]:
    """average_pnew (Eq. 16) and t_pnew (Eq. 17) at window half-size ``window`` of the compact
    patterns ``values`` (Σ n_points, W + 1, Λ) of segments of ``n_points`` (>= 1) points.

    ``average_pnew = max_λ Σ_h P[w, λ, h] / nPoints``; ``t_pnew`` is the maximising lag λ
    (1..Λ; the smallest on ties). Both are NaN when no lag is available yet.
    """
    return kernel.summary(np.ascontiguousarray(values, np.float64),
                          np.ascontiguousarray(n_points, np.int64), int(window))
