"""Configuration of the detection front end (DESIGN §4; team defaults in the brief).

One dataclass, :class:`DetectionConfig`, validated in ``__post_init__``; every value has a
default that works on the simulated scenarios and the real recordings.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

from recordings.configs import dataclass_from_mapping, toml_table

from detection.errors import DetectionError

__all__ = ["DetectionConfig"]


@dataclass(frozen=True)
class DetectionConfig:
    """Parameters of segmentation, features, occupancy grids and P_new.

    Attributes
    ----------
    jump_threshold
        Range jump (m) between consecutive valid beams that starts a new segment (paper §3).
    cell_size
        Occupancy grid cell side (m).
    lags
        Λ: number of past grids kept; P_new is computed for λ = 1..Λ (Eq. 1, t' = t − λΔ).
    windows
        W: the largest window half-size; patterns hold w = 0..W (Eq. 2, ``size_w``).
    default_window
        w0: the window of the summary values average_pnew / t_pnew (Eq. 16–17, DESIGN §6).
        **Decision:** 1, not the 3 of DESIGN §6: with 5 cm cells a 7 × 7 window (±15 cm)
        reaches the person's other leg (~0.2 m apart) and the cells its own body covered a
        step earlier, so at w = 3 a walking leg's window holds past occupancy and P_new falls.
        ROC AUC of average_pnew, mp vs every other candidate, simulated office / hall (seed
        1, 20 s, true poses): w0 = 0: 0.974 / 0.918; 1: 0.954 / 0.964; 2: 0.889 / 0.952;
        3: 0.803 / 0.927 (``benchmarks/bench_detection.py`` prints the default). The
        patterns keep every w = 0..W.
    grid_size
        Side (m) of the square grid window kept around the robot (bounded memory).
    recenter_distance
        The window is shifted (by whole cells) when the robot is farther than this (m) from
        its centre.
    p_occ, p_free
        Inverse sensor model: probability of the hit cell / of the cells a beam crosses.
        A hit is strong (0.99): one hit turns a free cell occupied, so a leg stepping into
        free space has a high P_occ(t) and therefore a high P_new (Eq. 1), while a static
        object newly seen (P_occ(t') = 0.5, unknown) gets about half of that.
    p_occ_isolated
        Probability of the hit cell of a return isolated by range jumps on both sides (a
        single-beam segment: most often a mixed pixel at a depth edge).
    p_min, p_max
        Clamp of every cell's probability (keeps cells able to change, paper §3).
    free_margin
        Cells closer than this (m) to the hit along the beam are not marked free.
    max_translation, max_rotation
        A pose change between consecutive frames larger than this (m / rad) resets the grids
        (flag ``"grid_reset"``) instead of smearing the world.
    candidate_max_width, candidate_max_points, candidate_min_points
        The coarse size prefilter: only segments inside these bounds get a P_new pattern.
    leg_radius_min, leg_radius_max
        Bounds of the leg radius estimated from a segment's width (leg-centre estimate).
"""

    jump_threshold: float = 0.15
    cell_size: float = 0.05
    lags: int = 10
    windows: int = 4
    default_window: int = 1
    grid_size: float = 30.0
    recenter_distance: float = 3.0
    p_occ: float = 0.99
    p_free: float = 0.27
    p_occ_isolated: float = 0.8
    p_min: float = 0.03
    p_max: float = 0.97
    free_margin: float = 0.025
    max_translation: float = 1.0
    max_rotation: float = 0.8
    candidate_max_width: float = 0.8
    candidate_max_points: int = 400
    candidate_min_points: int = 1
    leg_radius_min: float = 0.03
    leg_radius_max: float = 0.10

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> DetectionError:
            return DetectionError(f"detection config: field {name!r}: {getattr(self, name)!r} {why}")

        for name in ("jump_threshold", "cell_size", "grid_size", "max_translation",
                     "max_rotation", "candidate_max_width", "leg_radius_min", "leg_radius_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise bad(name, "must be a positive number")
        for name in ("recenter_distance", "free_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise bad(name, "must be a number >= 0")
        for name in ("lags", "windows", "default_window", "candidate_max_points",
                     "candidate_min_points"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise bad(name, "must be an integer >= 0")
        if self.lags < 1:
            raise bad("lags", "must be >= 1")
        if self.default_window > self.windows:
            raise bad("default_window", f"must be <= windows ({self.windows})")
        if self.candidate_min_points < 1 or self.candidate_min_points > self.candidate_max_points:
            raise bad("candidate_min_points", "must be in [1, candidate_max_points]")
        for name in ("p_occ", "p_free", "p_min", "p_max", "p_occ_isolated"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v < 1):
                raise bad(name, "must be a probability strictly between 0 and 1")
        if not self.p_min < 0.5 < self.p_max:
            raise bad("p_min", f"must be < 0.5 < p_max ({self.p_max})")
        if not self.p_free < 0.5 < self.p_occ:
            raise bad("p_free", f"must be < 0.5 < p_occ ({self.p_occ})")
        if self.leg_radius_min > self.leg_radius_max:
            raise bad("leg_radius_min", f"must be <= leg_radius_max ({self.leg_radius_max})")
        if self.grid_cells < 2 * self.windows + 3:
            raise bad("grid_size", "is too small for the window half-sizes")
        if self.recenter_distance >= self.grid_size / 2:
            raise bad("recenter_distance", f"must be < grid_size / 2 ({self.grid_size / 2})")

    @property
    def grid_cells(self) -> int:
        """Number of cells along each side of the grid window."""
        return int(round(self.grid_size / self.cell_size))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, source: str = "<config>") -> "DetectionConfig":
        """Build a config from a mapping (e.g. the ``[detection]`` table of a TOML file)."""
        return dataclass_from_mapping(cls, values, DetectionError, f"{source}: detection config")

    @classmethod
    def from_toml(cls, path: str | Path) -> "DetectionConfig":
        """Read the ``[detection]`` table of a TOML file (or the whole file if it has none)."""
        return cls.from_mapping(toml_table(path, "detection", DetectionError), source=str(path))
