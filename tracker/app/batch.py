"""Many recordings through the pipeline: ``qftrack track RUN... --out DIR --jobs N``.

Each run gets its own output folder under ``DIR`` (named from the run's file name, made
unique), the outputs of :func:`tracker.app.pipeline.run_pipeline`; ``DIR/summary.csv`` gets
one row per run (:data:`SUMMARY_COLUMNS`: MOTA, IDF1, leg precision and recall when the run
has ground truth, frames, seconds), written as each run finishes. The runs go to a local
process pool (``jobs``) or to a Dask cluster (``scheduler``), by
:func:`learning.parallel.run_tasks` as ``qftrack experiment``'s tasks do. Running the same
command again resumes: a run recorded in the summary whose folder still holds its outputs is
not redone; a run that failed (its row says ``error: …``) or was cut short is.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Callable, Sequence

from recordings.errors import QftrackError
from tracker.app.outputs import OUTPUT_FILES
from tracker.app.settings import Config
from tracker.errors import TrackerError

__all__ = ["SUMMARY_COLUMNS", "run_folders", "track_one", "track_many"]

SUMMARY_COLUMNS = ("run", "folder", "status", "frames", "seconds", "mota", "idf1", "precision",
                   "recall")


def run_folders(runs: Sequence[str | Path]) -> list[str]:
    """A folder name per run: its file name without the suffix (a ROS 2 bag folder: its
    name), ``-2``, ``-3``… after the name when runs share it."""
    names: list[str] = []
    for r in runs:
        p = Path(r)
        base = (p.name if p.is_dir() else p.stem) or "run"
        name, k = base, 1
        while name in names:
            k += 1
            name = f"{base}-{k}"
        names.append(name)
    return names


def track_one(job: tuple[str, str], config: Config, run_options: dict[str, Any],
              max_frames: int | None) -> dict[str, Any]:
    """Track the run ``job[0]`` into the folder ``job[1]`` (replacing what it holds); its
    summary row. Bad input of this run is its row's ``status``, not an exception."""
    from recordings import open_run
    from tracker.app.pipeline import PipelineError, run_pipeline

    path, folder = job
    row: dict[str, Any] = {"run": path, "folder": Path(folder).name}
    try:
        with open_run(path, **run_options) as run:
            if "truth" in (config.pipeline.detector, config.pipeline.odometry) and not run.info.has_truth:
                raise PipelineError(f"{path}: has no ground truth, needed by "
                                    "--detector truth / --odometry truth")
            s = run_pipeline(run, folder, config, overwrite=True, max_frames=max_frames)
    except (QftrackError, TrackerError) as exc:
        return {**row, "status": f"error: {exc}"}
    m = s.metrics or {}
    return {**row, "status": "ok", "frames": s.frames, "seconds": round(s.seconds, 3),
            **{k: m.get(k, "") for k in ("mota", "idf1", "precision", "recall")}}


def _warm_up(config: Config) -> None:
    """Run the pipeline over a few frames of the shipped sample in this process, so that the
    local workers, forked after it, find every module imported and every compiled kernel
    loaded (≈ 3.5 s a process otherwise)."""
    import tempfile

    from recordings import open_run
    from tracker.app.pipeline import run_pipeline, sample_run_path

    if not sample_run_path().is_file():
        return
    with tempfile.TemporaryDirectory() as tmp, open_run(sample_run_path()) as run:
        run_pipeline(run, tmp, config, overwrite=True, max_frames=5)


def _finished(out: Path) -> set[str]:
    """The folders ``summary.csv`` records as done whose outputs are still there."""
    path = out / "summary.csv"
    if not path.is_file():
        return set()
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    need = [n for n in OUTPUT_FILES if n != "metrics.json"]
    return {r["folder"] for r in rows if r.get("status") == "ok"
            and all((out / r["folder"] / n).is_file() for n in need)
            and (r.get("mota", "") == "" or (out / r["folder"] / "metrics.json").is_file())}


def track_many(runs: Sequence[str | Path], out_dir: str | Path, config: Config, *, jobs: int = 1,
               scheduler: str | None = None, run_options: dict[str, Any] | None = None,
               max_frames: int | None = None,
               on_row: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Track every run of ``runs`` into ``out_dir`` (see the module docstring); the rows of
    the runs done now, in the order they finished."""
    from learning.parallel import run_tasks
    from tracker.app.pipeline import PipelineError

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    done = _finished(out)
    jobs_ = [(str(r), str(out / name)) for r, name in zip(runs, run_folders(runs)) if name not in done]
    path = out / "summary.csv"
    rows: list[dict[str, Any]] = []
    new = not path.is_file()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, SUMMARY_COLUMNS, lineterminator="\n")
        if new:
            writer.writeheader()

        def finished(job: tuple[str, str], row: dict[str, Any]) -> None:
            writer.writerow(row)
            f.flush()
            os.fsync(f.fileno())
            rows.append(row)
            if on_row is not None:
                on_row(row)

        if jobs > 1 and scheduler is None and len(jobs_) > 1:
            _warm_up(config)
        run_tasks(track_one, jobs_, finished, args=(config, run_options or {}, max_frames),
                  workers=jobs, scheduler=scheduler, error=PipelineError)
    return rows
