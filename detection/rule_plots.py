"""Membership-function plots of a rule base in the style of the paper's Fig. 4.

One row per rule: F_gap, F_nPoints, F_width (the cheap propositions), F_s on P_new ∈ [0, 1]
(Fig. 4a), F_τ on the lag axis (Fig. 4b) and the quantifiers Q_s and Q_τ (Fig. 4c).
Uses matplotlib's object API (no pyplot state, no display needed).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from detection.qftr import MP, proportional, trapezoid
from detection.rules import RuleBase

__all__ = ["plot_rule_base"]


def _span(t: Sequence[float], lo: float | None = None, hi: float | None = None,
          fixed: bool = False) -> np.ndarray:
    a, b, c, d = (float(v) for v in t)
    pad = max(0.25 * (d - a), 1e-3 if d == a else 0.0, 0.05 * max(abs(a), abs(d), 1e-3))
    x0, x1 = a - pad, d + pad
    if lo is not None:
        x0 = lo if fixed else max(x0, lo)
    if hi is not None:
        x1 = hi if fixed else min(x1, hi)
    # include the vertices themselves so that vertical edges are drawn vertical
    return np.unique(np.concatenate([np.linspace(x0, x1, 400),
                                     [v for v in (a, b, c, d) if x0 <= v <= x1]]))


def _draw_trap(ax, t: Sequence[float], label: str, *, lo: float | None = None,  # type: ignore[no-untyped-def]
               hi: float | None = None, unit: str = "", discrete: bool = False,
               fixed: bool = False) -> None:
    x = _span(t, lo, hi, fixed)
    a, b, c, d = (float(v) for v in t)
    # left closed / right closed edges: evaluate just left and right of each vertex
    xs = np.sort(np.concatenate([x, x[(x == a) | (x == d)] - 1e-9, x[(x == b) | (x == c)] + 1e-9]))
    xs = xs[(xs >= x[0]) & (xs <= x[-1])]
    ax.plot(xs, trapezoid(xs, a, b, c, d), color="tab:blue", lw=1.5)
    if discrete:
        lags = np.arange(max(1, int(np.floor(x[0]))), int(np.floor(x[-1])) + 1)
        ax.stem(lags, trapezoid(lags.astype(float), a, b, c, d), linefmt="tab:orange",
                markerfmt="o", basefmt=" ")
    ax.set_ylim(-0.05, 1.1)
    ax.set_title(label, fontsize=9)
    ax.set_xlabel(unit, fontsize=8)
    ax.tick_params(labelsize=7)


def plot_rule_base(rule_base: RuleBase, out: str | os.PathLike[str], *,
                   rules: Sequence[int] | None = None, max_rules: int = 12,
                   dpi: int = 100) -> Path:
    """Write a PNG (or any matplotlib format, from the suffix) with one row of membership
    functions per rule (Fig. 4 style); ``rules`` are 0-based indices (default: the first
    ``max_rules``). Returns the path written."""
    from matplotlib.figure import Figure

    idx = list(range(len(rule_base))) if rules is None else [int(i) for i in rules]
    idx = idx[:max_rules]
    nrow = max(1, len(idx))
    fig = Figure(figsize=(15, 2.1 * nrow + 0.6))
    axes = fig.subplots(nrow, 6, squeeze=False)
    if not idx:
        for ax in axes[0]:
            ax.set_axis_off()
        axes[0, 0].text(0, 0.5, "empty rule base: every segment is a static object")
    p = np.linspace(0.0, 1.0, 401)
    for row, i in enumerate(idx):
        r = rule_base.rules.rule(i)
        ax = axes[row]
        cls = "mp" if r.cls == MP else "sp"
        # open shoulders ("at least 0.15 m" up to 100 m) are shown over a readable range
        _draw_trap(ax[0], r.gap, f"{rule_base.names[i]} ({cls}): F_gap", lo=0.0,
                   hi=max(2.0, 3.0 * r.gap[1]), unit="gap (m)")
        _draw_trap(ax[1], r.n_points, "F_nPoints", lo=0.0, hi=max(20.0, 2.0 * r.n_points[1]),
                   unit="nPoints")
        _draw_trap(ax[2], r.width, "F_width", lo=0.0, hi=max(0.6, 2.0 * r.width[1]),
                   unit="width (m)")
        _draw_trap(ax[3], r.f_s, f"F_s (window {r.window})", lo=0.0, hi=1.0, unit="P_new",
                   fixed=True)
        _draw_trap(ax[4], r.f_tau, "F_τ", lo=0.0, hi=float(rule_base.lags) + 0.5,
                   unit="lag λ (frames)", discrete=True, fixed=True)
        ax[5].plot(p, proportional(p, r.q_s, rule_base.slope), label=f"Q_s (q={r.q_s:.2f})")
        if 0.0 < r.q_tau < 1.0:
            ax[5].plot(p, proportional(p, r.q_tau, rule_base.slope), "--",
                       label=f"Q_τ (q={r.q_tau:.2f})")
        else:
            ax[5].plot([], [], " ", label="Q_τ: " + ("∃ (Eq. 13)" if r.q_tau <= 0 else "∀ (Eq. 14)"))
        ax[5].set_ylim(-0.05, 1.1)
        ax[5].set_title("Q_s, Q_τ", fontsize=9)
        ax[5].set_xlabel("proportion", fontsize=8)
        ax[5].tick_params(labelsize=7)
        ax[5].legend(fontsize=7, loc="lower right")
    many = "rule" if len(rule_base) == 1 else "rules"
    fig.suptitle(f"{len(rule_base)} {many} (showing {len(idx)}); weights {rule_base.weights}, "
                 f"aggregation {rule_base.aggregation}", fontsize=10)
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
