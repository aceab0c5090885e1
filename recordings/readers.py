"""Choosing a reader or writer for a recorded run.

:func:`open_run` looks at the path (suffix and magic bytes) and hands it to the reader of
its format: the project's own ``.npz`` (:mod:`recordings.npz`), ROS1 ``.bag`` files and
ROS2 bag folders (:mod:`recordings.rosbag`), CARMEN ``.clf`` / ``.log`` text logs
(:mod:`recordings.carmen`). :func:`write_run` writes a stream of frames as ``.npz``, a
ROS1 bag or a ROS2 bag folder. The readers' shared helpers are in
:mod:`recordings._assemble`.
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path
from typing import Iterable

from recordings.errors import RecordingError
from recordings.model import Frame, Run

__all__ = ["open_run", "write_run", "detect_format"]

ROS1_MAGIC = b"#ROSBAG V2.0"
ZIP_MAGIC = b"PK\x03\x04"


def detect_format(path: str | os.PathLike[str]) -> str:
    """Name the format of ``path``: ``"npz"``, ``"ros1"``, ``"ros2"`` or ``"carmen"``.

    Raises
    ------
    RecordingError
        The path does not exist, is empty, or is of no known format.
    """
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such file or folder")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return "ros2"
        raise RecordingError(f"{p}: a folder but not a ROS2 bag (no metadata.yaml)")
    if (p.suffix in (".db3", ".mcap") or p.name == "metadata.yaml") and \
            (p.parent / "metadata.yaml").is_file():
        return "ros2"
    try:
        with open(p, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise RecordingError(f"{p}: cannot read: {exc.strerror}") from None
    if not head:
        raise RecordingError(f"{p}: empty file")
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(ZIP_MAGIC):
        if p.suffix != ".npz":
            raise RecordingError(f"{p}: a zip archive, but only .npz archives are runs")
        return "npz"
    if p.suffix == ".bag":
        raise RecordingError(f"{p}: not a ROS1 bag (does not start with '#ROSBAG V2.0')")
    if p.suffix == ".npz":
        raise RecordingError(f"{p}: not an .npz archive (truncated or corrupt)")
    if p.suffix in (".clf", ".log", ".carmen") or _looks_like_carmen(head):
        return "carmen"
    raise RecordingError(f"{p}: unknown run format (expected .npz, .bag, a ROS2 bag folder, "
                         f"or a CARMEN .clf/.log)")


def _looks_like_carmen(head: bytes) -> bool:
    word = head.split(None, 1)[0] if head.split() else b""
    return word in (b"#", b"FLASER", b"RLASER", b"ROBOTLASER1", b"ODOM", b"PARAM", b"SYNC")


def open_run(path: str | os.PathLike[str], **options: object) -> Run:
    """Open a recorded run for streaming, choosing the reader from the file.

    Parameters
    ----------
    path
        A ``.npz`` run, a ROS1 ``.bag``, a ROS2 bag folder (with ``metadata.yaml``), or a
        CARMEN ``.clf`` / ``.log`` text log.
    **options
        Reader options; every reader accepts ``truth_csv`` (a ground-truth CSV of
        :mod:`recordings.truth` that replaces the run's own truth),
        ``bad_stamps="skip"|"reject"`` and ``scan_topics`` (the lasers to read, the first
        is the frame clock). Bags (:class:`recordings.rosbag.BagRun`) also take
        ``odom_topic``, ``truth_topic``, ``truth_frame``, ``truth_kind``, ``stamps``,
        ``base_frame``, ``odom_frame``, ``angle_increment``, ``check_angles``,
        ``infer_motion``; CARMEN logs (:class:`recordings.carmen.CarmenRun`)
        ``stamps="ipc"|"logger"``, ``odometry``, ``fov_deg``, ``range_max``; ``.npz``
        (:class:`recordings.npz.NpzRun`) ``check``. Unknown options raise
        :class:`RecordingError`.

    Returns
    -------
    Run
        Iterable of :class:`~recordings.model.Frame` (re-iterable), with ``.info``;
        a context manager (``close()`` releases the file).
    """
    fmt = detect_format(path)
    truth_csv = options.pop("truth_csv", None)
    cls: type
    if fmt == "npz":
        from recordings.npz import NpzRun as cls
    elif fmt in ("ros1", "ros2"):
        from recordings.rosbag import BagRun as cls
    else:
        from recordings.carmen import CarmenRun as cls
    accepted = [n for n, prm in inspect.signature(cls.__init__).parameters.items()
                if prm.kind == inspect.Parameter.KEYWORD_ONLY]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise RecordingError(f"{path}: option(s) {', '.join(unknown)} not understood by the "
                             f"{fmt} reader (it takes: {', '.join(accepted + ['truth_csv'])})")
    run: Run = cls(path, **options)
    if truth_csv is not None:
        from recordings.truth import TruthCsvRun

        run = TruthCsvRun(run, truth_csv)  # type: ignore[arg-type]
    return run


def write_run(path: str | os.PathLike[str], frames: Iterable[Frame], *, overwrite: bool = False,
              **options: object) -> int:
    """Write a stream of frames as a run; the format follows from the path.

    ``*.npz`` → the project's own format (:func:`recordings.npz.write_npz`, options
    ``chunk_size``, ``compress``); ``*.bag`` → ROS1 bag; a path without suffix, or ending in
    ``.db3`` / ``.mcap`` → a ROS2 bag folder (sqlite3 or mcap storage) —
    :func:`recordings.rosbag_writer.write_bag`. Frames are written as they arrive (memory stays
    bounded); the output appears under its name only when complete (an interrupted write
    keeps the frames written so far, with a note).

    Returns
    -------
    int
        The number of frames written.
    """
    p = Path(path)
    if p.exists():
        if not overwrite:
            raise RecordingError(f"{p}: exists already (pass overwrite=True to replace it)")
    writer: object
    if p.suffix == ".npz":
        from recordings.npz import write_npz as writer
    elif p.suffix in (".bag", "", ".db3", ".mcap"):
        from recordings.rosbag_writer import write_bag as writer
    else:
        writer = None
    if writer is not None:
        accepted = [n for n, prm in inspect.signature(writer).parameters.items()  # type: ignore[arg-type]
                    if prm.kind == inspect.Parameter.KEYWORD_ONLY and n != "overwrite"]
        unknown = sorted(set(options) - set(accepted))
        if unknown:
            raise RecordingError(f"{p}: option(s) {', '.join(unknown)} not understood by the "
                                 f"writer of {p.suffix or 'ROS2 folders'} (it takes: "
                                 f"{', '.join(accepted + ['overwrite'])})")
        return writer(p, frames, overwrite=overwrite, **options)  # type: ignore[operator, no-any-return]
    raise RecordingError(f"{p}: cannot tell the format to write from the suffix {p.suffix!r} "
                         f"(use .npz, .bag, .db3, .mcap or a folder name without suffix)")
