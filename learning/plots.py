"""Plots of the learning stage: the GA's progress (fitness_pop and #rules per iteration)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["plot_progress"]


def plot_progress(history: Sequence[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Save a two-axis plot of fitness_pop (Eq. 27) and the population size per iteration."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = [h["iteration"] for h in history]
    fit = [h["fitness_pop"] for h in history]
    best = []
    for f in fit:
        best.append(max(f, best[-1]) if best else f)
    n = [h["n_rules"] for h in history]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(it, fit, color="tab:blue", lw=1, label="fitness_pop (population)")
    ax.plot(it, best, color="tab:blue", lw=2, ls="--", label="best so far")
    ax.set_xlabel("iteration")
    ax.set_ylabel("fitness_pop (Eq. 27)", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(it, n, color="tab:orange", lw=1, label="#rules")
    ax2.set_ylabel("#rules in the population", color="tab:orange")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="lower right", fontsize=8)
    ax.set_title(title or "GA progress")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
