"""The end-to-end pipeline: recorded run → odometry → detection → tracker → outputs (DESIGN §1, §7).

:class:`Pipeline.step` reads like the method, one frame at a time:

1. **odometry** — register the scan (KISS-ICP with the wheel odometry as the guess), leaving out
   the beams near the legs detected in the previous frame (moving people pull ICP off);
2. **detection** — add the scan to the occupancy grids, segment it, compute P_new patterns and
   classify the candidate segments with the QFTR rule base (or, with ``detector="truth"``, take
   the legs the ground truth says are visible: the oracle detector);
3. **tracking** — pair legs into person candidates and update the filterpy KF/IMM tracks with
   JPDA or GNN association. A candidate segment the rules call ``so`` near a confirmed track's
   predicted position (with some P_new) is given to the tracker as a leg of unknown class
   (track-aided legs, ``pipeline.aid_radius``); the segment's class stays the rules' own.

The merged scan of a frame is computed once (``Frame.merged`` keeps it): odometry, detection
and the people mask all read the same one.

:func:`run_pipeline` streams a whole run through it and writes the outputs as they are produced
(``poses.csv``, ``segments.csv``, ``tracks.csv`` flushed every frame; ``config.toml`` first;
``metrics.json`` at the end, also after Ctrl-C, over the frames done), so that an interrupted
run keeps what it did. Memory stays bounded: nothing per frame is kept but the outputs' file
handles, the grids' window and the tracker's state.

``pipeline.workers`` spreads the stages over processes: 2 = the tracking stage and the CSV
writing in a second process, fed plain tuples (legs, segment fields) one frame behind; 3 = the
odometry in a third process as well, registering frame t while frame t − 1 is detected, which
needs ``mask_lag = 2`` (frame t's mask from the legs of frame t − 2). Each is tested byte-equal
to one process with the same settings. When nothing has to come back from the tracking process
(no evaluator, no ``on_frame``) the segments go to it as arrays
(:class:`detection.detector.SegmentColumns`: no ``Segment`` records made, the tuples of the
segment rows made there), the legs as tuples made straight from them, and it makes the
track-aided leg pool itself (``Pipeline.detect(pack=True)``), so the busier main process makes
no leg or segment objects. The odometry process of ``workers = 3`` gets the merged scan with
the frame (it does not merge again) and builds only the registration.
"""

from __future__ import annotations

import dataclasses
import json
import math
import mmap
import os
import pickle
import platform
import select
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from recordings.errors import QftrackError
from recordings.model import CLASS_NAMES, Frame, FrameTruth, compose_poses, invert_pose, transform_points

from detection.cli import CSV_COLUMNS as SEGMENT_COLUMNS
from detection.cli import csv_header, segment_lines, segment_text, segment_values
from detection.detector import SegmentPacket
from tracker._pipeline_kernels import packet_legs_ok, people_mask_legs, people_mask_xy
from tracker.settings import Config, dump_config

__all__ = [
    "OUTPUT_FILES", "FrameResult", "Pipeline", "PipelineError", "RunSummary", "run_pipeline",
    "sample_run_path",
]

OUTPUT_FILES = ("tracks.csv", "segments.csv", "poses.csv", "config.toml", "metrics.json")

TRACK_COLUMNS = ("frame", "stamp", "track", "x", "y", "vx", "vy", "cov_xx", "cov_xy", "cov_yy",
                 "state", "p_moving", "confirmed", "status", "legs")
POSE_COLUMNS = ("frame", "stamp", "x", "y", "theta", "flags")


class PipelineError(QftrackError):
    """The pipeline cannot run with this input or configuration."""


def sample_run_path() -> Path:
    """The sample run shipped inside the package: a short simulated ``hall`` run with truth."""
    return Path(__file__).resolve().parent / "data" / "sample_hall.npz"


@dataclass
class FrameResult:
    """What one :meth:`Pipeline.step` produced."""

    frame: Frame
    pose: tuple[float, float, float]
    pose_flags: tuple[str, ...]
    detections: Any  # detection.Detections (None with the oracle detector)
    measurements: list[Any]  # tracker.LegMeasurement
    tracks: list[Any]  # tracker.Track


def _fixed(v: float) -> str:
    """A position or velocity to the micrometre (``%.6g`` would round 12.3456789 m to 0.1 mm)."""
    v = float(v)
    return "" if math.isnan(v) else f"{v:.6f}"


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    if isinstance(v, (np.floating,)):
        return _fmt(float(v))
    return str(v)


class TrackingStage:
    """Stage 3 of the pipeline: track-aided legs, then :class:`tracker.MultiTargetTracker`.

    The same object runs in the pipeline's process (``pipeline.workers = 1``) or in a second
    process (``workers = 2``, see :class:`_TrackingWorker`); either way it sees the frames in
    order and keeps the previous frame's tracks for the track-aided legs.
    """

    def __init__(self, tracker_config: Any, pipeline_config: Any) -> None:
        from tracker.tracker import MultiTargetTracker

        self.tracker = MultiTargetTracker(tracker_config)
        self.pipeline = pipeline_config
        self._tracks: list[Any] = []
        self._stamp: float | None = None

    def step(self, measurements: list[Any], aid_pool: list[Any], stamp: float,
             sensor: tuple[float, float], scan: "_ScanArrays | None" = None) -> tuple[list[Any], list[Any]]:
        """Track one frame; return the tracks and every leg given to the tracker. ``scan``
        (:func:`_scan_arrays`, when ``pipeline.scan_occlusion``): the frame's beams, for the
        tracker's occlusion reasoning (:class:`tracker.visibility.ScanView`)."""
        from tracker.visibility import ScanView

        legs = measurements + self.aided_legs(aid_pool, stamp) if aid_pool else measurements
        view = None if scan is None else ScanView.from_polar(*scan)
        tracks = self.tracker.step(legs, stamp, sensor=sensor, scan=view)
        self._tracks, self._stamp = tracks, stamp
        return tracks, legs

    def aided_legs(self, pool: list[Any], stamp: float) -> list[Any]:
        """The legs of ``pool`` (candidate segments the rules call ``so``, with enough P_new)
        within ``aid_radius`` of a confirmed, moving track's position predicted (constant
        velocity) to ``stamp``. Static tracks get no aid: on a moving robot false tracks sit on
        static clutter, and aiding them kept them alive (fr079, 800 frames: confirmed
        track-frames 1328 without aid, 1947 with aid for every confirmed track)."""
        confirmed = [t for t in self._tracks if t.confirmed and t.moving]
        if not confirmed or self._stamp is None:
            return []
        dt = max(0.0, stamp - self._stamp)
        txy = np.array([(t.x + t.vx * dt, t.y + t.vy * dt) for t in confirmed])
        r2 = self.pipeline.aid_radius ** 2
        # every pool leg against every track at once (the same differences, squares and sums
        # as leg by leg: _aided_legs_reference)
        pxy = np.array([(m.x, m.y) for m in pool], dtype=np.float64).reshape(-1, 2)
        near = ((pxy[:, None, :] - txy[None, :, :]) ** 2).sum(axis=2).min(axis=1) <= r2
        return [m for m, ok in zip(pool, near.tolist()) if ok]

    def _aided_legs_reference(self, pool: list[Any], stamp: float) -> list[Any]:
        """:meth:`aided_legs` leg by leg (the previous code; the tests' oracle)."""
        confirmed = [t for t in self._tracks if t.confirmed and t.moving]
        if not confirmed or self._stamp is None:
            return []
        dt = max(0.0, stamp - self._stamp)
        txy = np.array([(t.x + t.vx * dt, t.y + t.vy * dt) for t in confirmed])
        r2 = self.pipeline.aid_radius ** 2
        return [m for m in pool if float(((txy - (m.x, m.y)) ** 2).sum(axis=1).min()) <= r2]

    def reset(self) -> None:
        self.tracker.reset()
        self._tracks, self._stamp = [], None


@dataclass(frozen=True)
class _SegmentRef:
    """What a leg carries into the tracking process instead of its :class:`detection.Segment`:
    the segment's index in its frame (the ``legs`` column of tracks.csv) and the leg's slot in
    the frame's list ``measurements + aid_pool`` (to give the pipeline's own objects back)."""

    index: int | None
    slot: int


#: a frame's beams for the tracker: sensor (x, y), world bearings, ranges (NaN = no return)
_ScanArrays = tuple[tuple[float, float], np.ndarray, np.ndarray]


def _scan_arrays(frame: Frame, pose: tuple[float, float, float]) -> _ScanArrays:
    """The merged scan of ``frame`` seen from robot ``pose`` in the world frame
    (:func:`tracker.visibility.polar_of_merged`), as plain arrays that the tracking process
    receives (the same values either side)."""
    from tracker.visibility import polar_of_merged

    return polar_of_merged(frame.merged(), pose)


class _PolarScan:
    """What :func:`_scan_arrays` is made of, sent to the tracking process as it is (the merged
    scan's bearings, ranges and valid flags as raw bytes, and the pose): :meth:`arrays` makes
    :func:`_scan_arrays` there, with the same operations on the same values."""

    __slots__ = ("pose", "bearing", "ranges", "valid")

    def __init__(self, frame: Frame, pose: tuple[float, float, float]) -> None:
        m = frame.merged()
        self.pose = pose
        self.bearing, self.ranges, self.valid = m.bearing, m.ranges, m.valid

    def __getstate__(self) -> tuple:
        return (self.pose, *((a.dtype.str, a.tobytes()) for a in (self.bearing, self.ranges,
                                                                   self.valid)))

    def __setstate__(self, state: tuple) -> None:
        self.pose = state[0]
        self.bearing, self.ranges, self.valid = (np.frombuffer(b, np.dtype(t)) for t, b in state[1:])

    def arrays(self) -> _ScanArrays:
        """:func:`_scan_arrays` of the frame (:func:`tracker.visibility.polar_of_merged`)."""
        from tracker.visibility import polar_of_merged

        return polar_of_merged(self, self.pose)


_F64, _I64, _BOOL = np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.bool_)

_CLASS_OF = {None: 0, "mp": 1, "sp": 2}
_CLASS_NAME = (None, "mp", "sp")


def _pack_legs(legs: list[Any]) -> list[tuple[float, float, int, float, int | None]]:
    """Legs as plain tuples ``(x, y, class code, score, segment index or None)`` (cheap to
    pickle, unlike the segments they carry)."""
    out = []
    for m in legs:
        i = getattr(m.segment, "index", None)
        out.append((float(m.x), float(m.y), _CLASS_OF[m.cls], float(m.score),
                    None if i is None else int(i)))
    return out


def _legs_of_values(values: list[tuple]) -> list[tuple[float, float, int, float, int | None]]:
    """:func:`_pack_legs` of the legs :meth:`Pipeline.detect` makes of a frame's segments
    (those the rules call ``mp`` / ``sp``; score = the DOF, 1 when not finite), from their
    :func:`segment_values` (index 0, leg centre 3-4, class 11, DOF 12)."""
    return [(float(v[3]), float(v[4]), _CLASS_OF[v[11]], float(v[12]) if math.isfinite(v[12]) else 1.0,
             int(v[0])) for v in values if v[11] in ("mp", "sp")]


def _pool_of_values(values: list[tuple], p: Any) -> list[tuple[float, float, int, float, int | None]]:
    """:func:`_pack_legs` of the aid pool :meth:`Pipeline.detect` makes of a frame's segments
    (candidates the rules do not call a leg, average P_new >= ``aid_min_pnew``; empty when
    ``aid_radius`` is 0), from their :func:`segment_values` (candidate 10, P_new 8)."""
    if not p.aid_radius > 0:
        return []
    score = float(p.aid_score)
    return [(float(v[3]), float(v[4]), 0, score, int(v[0])) for v in values
            if v[10] and v[11] not in ("mp", "sp") and v[8] >= p.aid_min_pnew]


def _unpack_legs(packed: list[tuple[float, float, int, float, int | None]], first: int = 0) -> list[Any]:
    from tracker.types import LegMeasurement

    return [LegMeasurement(x, y, _CLASS_NAME[c], score, segment=_SegmentRef(i, first + k))
            for k, (x, y, c, score, i) in enumerate(packed)]


class _Ring:
    """A byte ring in shared memory for the frames :class:`_TrackingWorker` sends (an
    anonymous ``MAP_SHARED`` mmap made before the fork, so both processes map the same
    pages; every page made resident first). The main process writes each frame into it
    (the segment packet's and the scan's arrays copied in by ``np.concatenate``, the rest a
    small pickle: :meth:`_TrackingWorker._put_packet`; or a pickled message) and makes no
    system call for it; the tracking process looks at the ring every ``_POLL_MS`` ms while it
    has nothing to do (:func:`_worker_main`), copies each record out and frees it.

    Through the pipe, a 40 kB message was pickled (the arrays copied twice on the way),
    copied through the kernel and read page by page; each message woke the tracking
    process (≈ 15 µs of this process's CPU a frame, and a pipe's wake-up is a "sync" one
    that the scheduler may answer by running the woken process on the writer's core, in
    front of it: ≈ 1 ms a frame of wall time on a busy machine); and the pipe's 64 kB held
    two messages, so this process blocked whenever the tracking process lagged more. The
    ring holds ``size`` bytes (≈ 100 frames of 720 beams at 2 MB).

    Layout: a 64-byte header of int64 (bytes written, bytes read: running totals; 1 when
    the tracking process has sent an error; 1 while it sleeps, see ``_SPIN``), then the
    data; each record is an int64 length, an int64 kind (:data:`_PACKED`, :data:`_PICKLED`
    or :data:`_IN_PIPE`: the message follows through the pipe) and the message, 8-byte
    aligned, never across the end (a length of -1 there: go on at the start). The writer
    publishes a record (``words[0]``) after writing it and waits while a record does not fit
    beside what the reader has not freed (:meth:`_TrackingWorker._wait_room`); x86's store
    order makes the record visible before its count (the ring is used only there:
    :data:`_RING_OK`)."""

    HEAD = 64

    def __init__(self, size: int) -> None:
        self.size = size = int(size) & ~7
        self.mm = mmap.mmap(-1, self.HEAD + size)  # anonymous, MAP_SHARED: kept by fork
        self.mv = memoryview(self.mm)
        # views of the whole mapping (byte offsets / 8 index the int64 and float64 views)
        self.words = np.frombuffer(self.mm, np.int64)  # [0] written, [1] read, then data
        self.f64 = np.frombuffer(self.mm, np.float64)
        self.flags = np.frombuffer(self.mm, np.bool_)
        self.words.fill(0)  # every page resident before the fork (not a fault per 4 kB later)
        self.written = 0  # the writer's running total (published in words[0])
        self.read = 0  # the reader's (published in words[1])

    @staticmethod
    def record(n: int) -> int:
        """Bytes of the record of an ``n``-byte message (length and kind words, padding)."""
        return (n + 23) & ~7

    def room(self, n: int) -> int:
        """Free bytes the record of an ``n``-byte message needs at the write position (its
        pad to the end of the data included), or -1 when it cannot fit (sent by the pipe)."""
        need = self.record(n)
        if need > self.size // 2:
            return -1
        p = self.written % self.size
        return need + (self.size - p if p + need > self.size else 0)

    def free(self) -> int:
        """Bytes the writer may use now (what the reader has freed so far)."""
        return self.size - (self.written - int(self.words[1]))

    def claim(self, n: int, kind: int) -> int:
        """The byte offset in :attr:`mm` of an ``n``-byte message's place (its length and
        kind written; :meth:`room` bytes free, checked by the caller); :meth:`commit` after
        writing it."""
        size, w = self.size, self.written
        p = w % size
        words = self.words
        if p + self.record(n) > size:  # not across the end: a pad marker, then the start
            words[(self.HEAD + p) >> 3] = -1
            self.written = w = w + size - p
            p = 0
        i = (self.HEAD + p) >> 3
        words[i] = n
        words[i + 1] = kind
        return self.HEAD + p + 16

    def commit(self, n: int) -> None:
        """The claimed ``n``-byte message is written: publish it."""
        self.written += self.record(n)
        self.words[0] = self.written

    def put(self, msg: bytes, kind: int) -> None:
        """Copy ``msg`` in (:meth:`room` bytes free, checked by the caller)."""
        o = self.claim(len(msg), kind)
        self.mv[o:o + len(msg)] = msg
        self.commit(len(msg))

    def pending(self) -> bool:
        """Whether a record waits (the reader's side)."""
        return int(self.words[0]) != self.read

    def get(self) -> tuple[int, bytes]:
        """The next record's kind and message (a copy), the record freed."""
        size, r = self.size, self.read
        p = r % size
        words = self.words
        i = (self.HEAD + p) >> 3
        n = int(words[i])
        if n < 0:  # the pad marker: the record is at the start
            r += size - p
            p = 0
            i = self.HEAD >> 3
            n = int(words[i])
        kind = int(words[i + 1])
        o = self.HEAD + p + 16
        msg = bytes(self.mv[o:o + n])
        self.read = r + self.record(n)
        words[1] = self.read
        return kind, msg

    def close(self) -> None:
        del self.words, self.f64, self.flags
        self.mv.release()
        self.mm.close()


#: the kinds of ring records: a frame of _put_packet, a pickled message, a pickled message
#: that follows through the pipe (too large for the ring)
_PACKED, _PICKLED, _IN_PIPE = 1, 2, 3
#: the tracking process looks at the ring every _POLL_MS ms while it has nothing to do;
#: after _SPIN such looks it sleeps (the flag ``words[3]`` set) until the writer's wake-up
#: (:data:`_WAKE` through the pipe, sent only when it sees the flag) or _SLEEP_MS ms (the
#: flag's store and the writer's look at it may pass each other: then the next look finds
#: the frames). Frames every few ms never meet a sleeping reader (no wake-up per frame);
#: a slow source (a live robot at 10 Hz) costs a wake-up a frame and 20 looks, not 1000 a
#: second.
_POLL_MS, _SPIN, _SLEEP_MS = 1, 20, 50
_WAKE = b"W"


def _recv_message(conn: Any) -> bytes:
    """The next message through the pipe, past any wake-up (:data:`_WAKE`) before it."""
    data = conn.recv_bytes()
    while data == _WAKE:
        data = conn.recv_bytes()
    return data
#: the ring needs stores seen in program order by the other core (x86's TSO); elsewhere
#: the messages go through the pipe
_RING_OK = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686", "x86")


def _batch_priority() -> None:
    """Make this process SCHED_BATCH where Linux has it: its wake-ups then never preempt
    the running process (the main process, the pipeline's bottleneck, when both share a
    core on a busy machine); it still gets its share of the CPU. Nothing elsewhere."""
    if hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_BATCH"):
        try:
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
        except OSError:  # (not allowed here: the usual scheduling)
            pass


def _packed_payload(msg: bytes) -> tuple:
    """The worker's payload tuple of a frame written by :meth:`_TrackingWorker._put_packet`:
    the same values as the pickled ``(index, stamp, sensor, gap, (pose, flags), packet,
    None, None, _PolarScan or None, False)`` (the arrays copied out of ``msg``, like
    ``SegmentPacket.__setstate__`` does)."""
    hl = int(np.frombuffer(msg, np.int64, 1)[0])
    index, stamp, gap, pose, flags, ppose, pred, true, B = pickle.loads(msg[8:8 + hl])
    if type(true) is int:  # no true class known: their count
        true = [None] * true
    M = len(true)
    o = 8 + ((hl + 7) & ~7)
    coded = type(pred) is int  # the classes as the classifier's codes, after the candidates'
    n = pred if coded else len(pred)
    ints = np.frombuffer(msg, np.int64, 3 * M + n, o).copy()
    o += 8 * (3 * M + n)
    if coded:  # (named as the detector names them)
        pred = list(map(CLASS_NAMES.get, np.frombuffer(msg, np.int64, n, o).tolist()))
        o += 8 * n
    nb = max(B, 0)
    floats = np.frombuffer(msg, np.float64, 4 * M + 3 * n + 2 * nb, o).copy()
    o += 8 * (4 * M + 3 * n + 2 * nb)
    flags_b = np.frombuffer(msg, np.bool_, M + nb, o)
    k = 4 * M + 3 * n
    packet = SegmentPacket(ppose, ints[:M], ints[M:2 * M], ints[2 * M:3 * M], floats[2 * M:3 * M],
                           floats[3 * M:4 * M], floats[:2 * M].reshape(M, 2), flags_b[:M],
                           ints[3 * M:], floats[4 * M:4 * M + n], floats[4 * M + n:4 * M + 2 * n],
                           floats[4 * M + 2 * n:k], pred, true)
    scan = None
    if B >= 0:
        scan = _PolarScan.__new__(_PolarScan)
        scan.pose, scan.bearing, scan.ranges, scan.valid = pose, floats[k:k + B], floats[k + B:], flags_b[M:]
    return (index, stamp, pose[:2], gap, (pose, flags), packet, None, None, scan, False)


def _worker_main(conn: Any, out_dir: str, tracker_config: Any, pipeline_config: Any,
                 trim_interval: int = 0, ring: _Ring | None = None) -> None:
    """The loop of the tracking process (``pipeline.workers = 2``). It owns the CSV outputs:
    per frame it gets ``("frame", (index, stamp, sensor, gap, pose row (text, or (pose, flags)
    made into it here), segment values, legs,
    pool, scan, reply))``, or ``("frames", [those tuples])`` for a batch of frames sent
    without reply (segment values: :func:`segment_values` tuples, or a
    :class:`detection.detector.SegmentColumns` made into them here, or a
    :class:`detection.detector.SegmentPacket` made into columns first; ``legs`` None: the
    columns' legs, made here; ``scan``: :class:`_PolarScan` (made into :func:`_scan_arrays`
    here) or None; ``pool`` None: the aid
    pool is made here of the segment values), tracks
    the frame, writes its poses / segments / tracks rows (flushed) and, when ``reply``, sends
    ``("ok", (tracks, slots))`` back (slots of the legs given to the tracker in ``legs +
    pool``). ``None`` = stop: every frame received before it is written
    (so that outputs end at the same frame after Ctrl-C), then ``("done", frames)`` is sent. A
    :class:`QftrackError` goes back as ``("error", exc)``; later frames are ignored until the
    stop. Every ``trim_interval`` frames (0 = never) the process's free heap pages go back to
    the OS (:func:`odometry.heap.trim_heap`, as the odometry does in the main process).
    ``ring``: the frames come through this :class:`_Ring` (looked at every ``_POLL_MS`` ms while
    idle), the pipe brings the stop (and the messages too large for the ring, announced in
    it); without a ring, everything comes through the pipe."""
    import signal

    from odometry.heap import trim_heap

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _batch_priority()
    stage = TrackingStage(tracker_config, pipeline_config)
    outputs = _Outputs(Path(out_dir))
    if ring is not None:  # the pipe's poll with a timeout (a kept poll object: no selector made)
        if hasattr(select, "poll"):
            poller = select.poll()
            poller.register(conn.fileno(), select.POLLIN)
            poll: Callable[[float], Any] = poller.poll
        else:  # (Connection.poll takes seconds)
            def poll(ms: float) -> bool:
                return conn.poll(ms / 1000.0)
    n = 0
    failed = False
    try:
        idle = 0  # looks at the ring that found nothing, since the last record
        while True:
            if ring is not None and ring.pending():  # the ring first (in the order written)
                idle = 0
                kind, data = ring.get()
                if kind == _PACKED:  # a frame written as arrays
                    payloads: Any = (_packed_payload(data),)
                    msg = None
                else:
                    msg = pickle.loads(data if kind == _PICKLED else _recv_message(conn))
            elif ring is not None:
                if idle < _SPIN:  # frames are coming: look again in _POLL_MS
                    idle += 1
                    if not poll(_POLL_MS):
                        continue
                else:  # asleep until the pipe says otherwise (a wake-up sent by the writer
                    ring.words[3] = 1  # when it sees this flag), or _SLEEP_MS at most
                    if ring.pending():
                        ring.words[3] = 0
                        continue
                    ready = poll(_SLEEP_MS)
                    ring.words[3] = 0
                    if not ready:
                        continue
                if ring.pending():  # records came meanwhile: they go first
                    continue
                data = conn.recv_bytes()
                if data == _WAKE:
                    continue
                msg = pickle.loads(data)  # (the stop)
                if msg is None:
                    break
            else:  # no ring: everything through the pipe
                msg = pickle.loads(conn.recv_bytes())
                if msg is None:
                    break
            if msg is not None:
                payloads = (msg[1],) if msg[0] == "frame" else msg[1]  # "frames": a batch
            for payload in payloads:
                if failed:  # after an error: wait for the stop
                    break
                index, stamp, sensor, gap, pose_line, segments, legs, pool, scan, reply = payload
                if isinstance(segments, SegmentPacket):  # the detector's arrays: columns here
                    segments = segments.columns()
                if legs is None:  # the legs of the columns, made here
                    legs = segments.legs()
                if not isinstance(segments, list):  # SegmentColumns: the tuples made here
                    segments = segments.values()
                if isinstance(scan, _PolarScan):  # the scan's world bearings and ranges here
                    scan = scan.arrays()
                if pool is None:  # packed by the pipeline: the aid pool from the segments
                    pool = _pool_of_values(segments, pipeline_config)
                measurements = _unpack_legs(legs)
                aid_pool = _unpack_legs(pool, len(legs))
                if gap:
                    stage.reset()
                try:
                    tracks, given = stage.step(measurements, aid_pool, stamp, sensor, scan)
                except QftrackError as exc:
                    conn.send(("error", exc))
                    if ring is not None:  # (what the main process looks at every frame)
                        ring.words[2] = 1
                    failed = True
                    break
                if type(pose_line) is tuple:  # (pose, flags): the row made here
                    pose_line = _pose_row(index, stamp, *pose_line)
                outputs.write_frame(pose_line, segment_text(index, stamp, segments), index, stamp,
                                    tracks)
                n += 1
                if trim_interval and n % trim_interval == 0:
                    trim_heap()
                if reply:
                    conn.send(("ok", (tracks, [m.segment.slot for m in given])))
        conn.send(("done", n))
    finally:
        outputs.close()
        conn.close()


class _TrackingWorker:
    """The tracking stage and the CSV outputs in a second process: :meth:`submit` frame k
    (compact: legs and segments as tuples, the pose row as text), and the pipeline registers and detects frame
    k + 1 while the worker tracks and writes frame k. With ``reply`` the tracks come back
    (:meth:`result`, in order) for the evaluator and ``on_frame``; without, nothing comes
    back until :meth:`close`. The frames go through a :class:`_Ring` in shared memory
    where there is one (forked, x86), else through the pipe."""

    #: frames sent without reply as pickled messages (not :meth:`_put_packet`'s) go ``batch``
    #: at a time (one message instead of one per frame; through the pipe, one pipe write and
    #: one wake-up of the tracking process per batch: 0.106 -> 0.059 CPU ms a frame in this
    #: process, hall seed 3); every frame submitted is still written (:meth:`close` sends the
    #: rest first).
    batch: int = 2
    #: bytes of the shared ring the messages go through (:class:`_Ring`; 0 = the pipe)
    ring_size: int = 2 << 20

    def __init__(self, out_dir: Path, tracker_config: Any, pipeline_config: Any,
                 trim_interval: int = 0) -> None:
        import multiprocessing as mp

        methods = mp.get_all_start_methods()
        fork = "fork" in methods
        ctx = mp.get_context("fork" if fork else "spawn")
        self._conn, child = ctx.Pipe()
        # the frames through a shared ring (forked: both map it; x86), the pipe for the stop
        # and the replies
        self._ring = _Ring(self.ring_size) if fork and _RING_OK and self.ring_size else None
        self._proc = ctx.Process(target=_worker_main,
                                 args=(child, str(out_dir), tracker_config, pipeline_config,
                                       trim_interval, self._ring),
                                 daemon=True, name="qftrack-tracking")
        self._proc.start()
        child.close()
        # the check for a message before close() in every submit: one poll(2) call (the
        # Connection's poll makes and closes a selector each time: 3.4 -> 0.5 us)
        self._poller: Any = None
        if hasattr(select, "poll"):
            self._poller = select.poll()
            self._poller.register(self._conn.fileno(), select.POLLIN)
        self.frames: int | None = None  # frames written, known after close()
        self.error: BaseException | None = None
        self._batch: list[tuple] = []
        self._count = 0  # frames submitted without reply (the pipe looked at every 32)

    def submit(self, f: "_Front", reply: bool, scan: bool = False) -> None:
        fr = f.frame
        if not reply:
            ring = self._ring
            if ring is None:
                if self._ready():  # an error before close(): stop now
                    self._take(self._conn.recv())
            else:  # the error flag the tracking process sets in the ring; the pipe's end
                self._count += 1  # (it ended otherwise) looked at every 32 frames
                if ring.words[2] or (self._count & 31 == 0 and self._ready()):
                    self._take(self._recv())
                if type(f.values) is SegmentPacket and self._put_packet(f, scan):
                    return  # (into the ring as arrays)
        if f.values is not None:  # Pipeline.detect(pack=True): no objects made for the legs
            legs, values, pool = f.packed, f.values, None
        else:
            legs, pool = _pack_legs(f.measurements), _pack_legs(f.aid_pool)
            values = segment_values(f.detections) if f.detections is not None else []
        payload = (fr.index, fr.stamp, f.pose[:2], "gap" in fr.flags,
                   (f.pose, f.pose_flags + fr.flags), values, legs, pool,
                   _PolarScan(fr, f.pose) if scan else None, reply)
        if reply:  # its tracks are awaited: sent at once
            self._flush()
            self._send(("frame", payload))
            return
        self._batch.append(payload)
        if len(self._batch) >= self.batch:
            self._flush()

    def _put_packet(self, f: "_Front", scan: bool) -> bool:
        """Write frame ``f`` (its segments a SegmentPacket, no reply) into the ring: a small
        pickle (index, stamp, gap, pose, flags, the packet's pose and classes, the scan's
        length), then the packet's int64 and float64 arrays and the scan's bearings and
        ranges in one ``np.concatenate`` each, and the bools in a third, straight into the
        shared pages (:func:`_packed_payload` reads it back). False (nothing written) when
        an array is not of the dtype its place has, or the frame does not fit the ring."""
        pk, fr, ring = f.values, f.frame, self._ring
        if scan:
            m = fr.merged()
            bearing, ranges, valid = m.bearing, m.ranges, m.valid
            if not (bearing.dtype == _F64 and ranges.dtype == _F64 and valid.dtype == _BOOL):
                return False
            B = bearing.shape[0]
        else:
            B = -1
        cand = pk.cand
        if cand.dtype != _BOOL:
            return False
        pred, true = pk.pred, pk.true
        M, n = len(true), len(pred)
        # the classes: the classifier's int64 codes when the packet has them (the detector
        # names them CLASS_NAMES.get(code): the names made there), else the names pickled
        codes = pk.codes
        coded = type(codes) is np.ndarray and codes.dtype == _I64 and codes.shape == (n,)
        head = pickle.dumps((fr.index, fr.stamp, "gap" in fr.flags, f.pose, f.pose_flags + fr.flags,
                             pk.pose, n if coded else pred, M if true.count(None) == M else true, B),
                            protocol=pickle.HIGHEST_PROTOCOL)  # (no truth: the count only)
        hl = len(head)
        nb = B if B > 0 else 0
        ni, nf = 3 * M + n + (n if coded else 0), 4 * M + 3 * n + 2 * nb
        size = 8 + ((hl + 7) & ~7) + 8 * (ni + nf) + M + nb
        need = ring.room(size)
        if need < 0:
            return False
        if ring.free() < need:
            self._wait_room(need)
        o = ring.claim(size, _PACKED)
        words = ring.words
        words[o >> 3] = hl
        o += 8
        ring.mv[o:o + hl] = head
        i = (o + ((hl + 7) & ~7)) >> 3
        # (the casts SegmentPacket.__getstate__ makes: int64, float64)
        np.concatenate((pk.first, pk.last, pk.n_points, pk.cand_idx, codes) if coded
                       else (pk.first, pk.last, pk.n_points, pk.cand_idx), out=words[i:i + ni],
                       casting="unsafe")
        i += ni
        floats = (pk.leg_robot.reshape(-1), pk.width, pk.gap, pk.avg, pk.lag, pk.dof)
        np.concatenate(floats + (bearing, ranges) if scan else floats, out=ring.f64[i:i + nf],
                       casting="unsafe")
        i = (i + nf) << 3
        if scan:
            np.concatenate((cand, valid), out=ring.flags[i:i + M + nb])
        else:
            ring.flags[i:i + M] = cand
        ring.commit(size)  # published: seen by the tracking process at its next look
        self._wake()
        return True

    def _wake(self) -> None:
        """Wake the tracking process if it sleeps (its flag in the ring; see ``_SPIN``)."""
        words = self._ring.words
        if words[3]:
            words[3] = 0
            self._conn.send_bytes(_WAKE)

    def _ready(self) -> bool:
        """Whether a message (or the end of the pipe) waits: ``Connection.poll()``."""
        if self._poller is None:
            return self._conn.poll()
        return bool(self._poller.poll(0))

    def _send(self, msg: Any) -> None:
        # plain pickle (the message holds no connection or other object that needs
        # multiprocessing's reducers; Connection.recv unpickles it the same way)
        data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
        ring = self._ring
        if ring is not None:  # into the ring (or announced in it, then through the pipe)
            need = ring.room(len(data))
            kind = _PICKLED if need >= 0 else _IN_PIPE
            need = need if need >= 0 else ring.room(0)
            if ring.free() < need:
                self._wait_room(need)
            ring.put(data if kind == _PICKLED else b"", kind)
            self._wake()
            if kind == _PICKLED:
                return
        self._conn.send_bytes(data)

    def _wait_room(self, need: int) -> None:
        """Wait until the tracking process has freed ``need`` bytes of the ring (it lags by
        ≈ 100 frames); an error it sent meanwhile is raised, its end is a PipelineError."""
        ring = self._ring
        while ring.free() < need:
            if self._ready():
                self._take(self._recv())
            elif not self._proc.is_alive():
                raise PipelineError("the tracking process ended unexpectedly")
            else:
                time.sleep(0.0002)

    def _flush(self) -> None:
        """Send the frames batched so far (one message, one wake-up of the tracking process)."""
        if self._batch:
            batch, self._batch = self._batch, []
            self._send(("frames", batch))

    def _recv(self) -> tuple[str, Any]:
        try:
            return self._conn.recv()
        except EOFError:
            raise PipelineError("the tracking process ended unexpectedly") from None

    def _take(self, msg: tuple[str, Any]) -> Any:
        kind, value = msg
        if kind == "error":
            raise value
        if kind == "done":
            self.frames = value
        return value

    def result(self, f: "_Front", value: Any = None) -> FrameResult:
        """The :class:`FrameResult` of the oldest frame submitted with ``reply`` (``value``:
        its reply, when already received). Its ``measurements`` are the pipeline's own legs;
        the tracks' ``legs`` are the worker's, each carrying a :class:`_SegmentRef` (the
        segment's index) instead of the segment (a track's legs may be of an earlier frame)."""
        tracks, slots = self._take(self._recv()) if value is None else value
        own = f.measurements + f.aid_pool
        return FrameResult(f.frame, f.pose, f.pose_flags, f.detections, [own[k] for k in slots], tracks)

    def close(self) -> list[Any]:
        """Stop after the frames submitted (the worker writes them all); :attr:`frames` = the
        frames written, :attr:`error` = the worker's error if any. Returns the replies not
        taken by :meth:`result`, in order."""
        replies: list[Any] = []
        try:
            self._flush()  # the frames batched: written like the others
            self._conn.send(None)
            while self.frames is None:
                kind, value = self._recv()
                if kind == "ok":
                    replies.append(value)
                elif kind == "error":
                    self.error = value
                else:
                    self.frames = value
        except (BrokenPipeError, OSError, PipelineError) as exc:
            self.error = self.error or PipelineError(f"the tracking process failed: {exc}")
        finally:
            self._proc.join(timeout=60)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join()
            self._conn.close()
            if self._ring is not None:
                self._ring.close()
        return replies


def _keep_merged(frame: Frame, merged: Any) -> None:
    """Give an unpickled ``frame`` the merged scan the sender had made (a pickled Frame
    drops its cache; merging again costs 0.07-0.15 ms), read-only as ``Frame.merged`` keeps it."""
    for value in vars(merged).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    frame.__dict__["_merged"] = merged  # Frame.merged's own cache (frozen dataclass)


def _odometry_main(conn: Any, config: Config) -> None:
    """The loop of the odometry process (``pipeline.workers = 3``): ``(frame, merged scan,
    legs)`` → ``("ok", (pose, flags))``, where ``legs`` are the world leg positions detected two frames
    before (``mask_lag = 2``; ignored for the first two frames after a reset, as in one
    process). ``None`` = stop. A :class:`QftrackError` goes back as ``("error", exc)``."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    pipeline = Pipeline(config, detect=False)
    since_reset = 0
    while True:
        msg = conn.recv()
        if msg is None:
            break
        frame, merged, legs = msg
        _keep_merged(frame, merged)
        try:
            if "gap" in frame.flags:
                pipeline._reset_front()
                since_reset = 0
            pipeline._exclude_xy = legs if since_reset >= 2 else np.zeros((0, 2))
            since_reset += 1
            conn.send(("ok", pipeline.register(frame)))
        except QftrackError as exc:
            conn.send(("error", exc))
    conn.close()


class _OdometryWorker:
    """Stage 1 in a third process: :meth:`submit` frame k (of its truth only the robot pose)
    with the legs of frame k - 2, then :meth:`result` gives the poses in order."""

    def __init__(self, config: Config) -> None:
        import multiprocessing as mp

        methods = mp.get_all_start_methods()
        ctx = mp.get_context("fork" if "fork" in methods else "spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_odometry_main, args=(child, config), daemon=True,
                                 name="qftrack-odometry")
        self._proc.start()
        child.close()

    def submit(self, frame: Frame, legs: np.ndarray) -> None:
        merged = frame.merged()  # sent along: the odometry process does not merge again
        t = frame.truth
        if t is not None:  # the odometry reads only the true robot pose (anchor, truth mode)
            frame = dataclasses.replace(frame, truth=FrameTruth(frame=t.frame, robot_pose=t.robot_pose))
        self._conn.send((frame, merged, legs))

    def result(self) -> tuple[tuple[float, float, float], tuple[str, ...]]:
        try:
            kind, value = self._conn.recv()
        except EOFError:
            raise PipelineError("the odometry process ended unexpectedly") from None
        if kind == "error":
            raise value
        return value

    def close(self) -> None:
        try:
            self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=60)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join()
        self._conn.close()


class _PacketLegs:
    """The legs of a frame's segment packet, kept for the people mask of a later frame
    (:attr:`Pipeline._legs`): their world centres are made there, inside the mask's compiled
    call (:func:`tracker._pipeline_kernels.people_mask_legs`); :func:`_world_legs` makes them
    as ``SegmentPacket.leg_xy`` does (the same values)."""

    __slots__ = ("packet",)

    def __init__(self, packet: SegmentPacket) -> None:
        self.packet = packet


def _world_legs(legs: "np.ndarray | _PacketLegs") -> np.ndarray:
    """(k, 2) world leg centres of an entry of :attr:`Pipeline._legs`."""
    return legs.packet.leg_xy() if type(legs) is _PacketLegs else legs


@dataclass
class _Front:
    """What stages 1–2 produced for one frame (before tracking)."""

    frame: Frame
    pose: tuple[float, float, float]
    pose_flags: tuple[str, ...]
    detections: Any
    measurements: list[Any] | None  # None when packed
    aid_pool: list[Any] | None
    # ``Pipeline.detect(pack=True)``: the segments as :class:`detection.detector.SegmentPacket`
    # (the tracking process makes their columns, segment_values tuples, legs and aid pool;
    # ``packed`` None), or as :class:`detection.detector.SegmentColumns` with the legs as
    # :func:`_pack_legs` (``packed``) when the records were made already
    values: Any = None
    packed: list[tuple[float, float, int, float, int | None]] | None = None


def _tracker_config(config: Config) -> Any:
    """The tracker section of ``config`` with the pipeline's association (written back into
    ``config.sections`` when it differs, so that config.toml says what ran)."""
    from tracker.config import TrackerConfig

    trk_cfg = config.sections.get("tracker") or TrackerConfig()
    if trk_cfg.association != config.pipeline.association:
        trk_cfg = dataclasses.replace(trk_cfg, association=config.pipeline.association)
        config.sections["tracker"] = trk_cfg
    return trk_cfg


class Pipeline:
    """Odometry → detection → tracking for one run, frame by frame.

    Parameters
    ----------
    config
        The full :class:`tracker.settings.Config` (defaults when None). ``config.pipeline``
        chooses the odometry mode, the detector (``qftr`` or the ``truth`` oracle), the
        association (``jpda`` / ``gnn``) and the rule file.

    :meth:`step` runs the three stages in this process; :func:`run_pipeline` with
    ``pipeline.workers = 2`` runs :meth:`front` here and the :class:`TrackingStage` in a
    second process, one frame behind (the same results, frame for frame).
    """

    def __init__(self, config: Config | None = None, *, detect: bool = True) -> None:
        """``detect=False``: only the registration (:meth:`register`), as the odometry
        process of ``workers = 3`` uses it."""
        from detection import DetectionConfig, PeopleDetector
        from odometry import LaserOdometry, OdometryConfig

        self.config = config = config or Config()
        p = config.pipeline
        det_cfg = config.sections.get("detection") or DetectionConfig()
        odo_cfg = config.sections.get("odometry") or OdometryConfig()
        trk_cfg = _tracker_config(config)
        self.rules_path: Path | None = None
        classifier = None
        if p.detector == "qftr" and detect:
            from detection.cli import load_classifier

            classifier, used = load_classifier(p.rules or None, det_cfg)
            self.rules_path = Path(used) if used else None
        self.odometry = LaserOdometry(mode=p.odometry, config=odo_cfg)
        # detect=False (the odometry process of workers = 3: register only): no grids (their
        # allocation cost ≈ 0.1 s at the start of the run) and no tracker
        self.detector = PeopleDetector(det_cfg, classifier) if detect else None
        self.tracking = TrackingStage(trk_cfg, p) if detect else None
        self.tracker = self.tracking.tracker if detect else None
        self._exclude_xy = np.zeros((0, 2))  # world leg positions masked in the frame registered next
        self._legs: deque[np.ndarray] = deque(maxlen=config.pipeline.mask_lag)  # of the last frames
        self._mask_radius = config.pipeline.mask_radius
        self._last_pose: tuple[float, float, float] | None = None
        self._last_odom: tuple[float, float, float] | None = None
        self._align: tuple[float, float, float] | None = None  # truth world -> estimated world

    # -- one frame ---------------------------------------------------------------------------
    def step(self, frame: Frame) -> FrameResult:
        """Process one frame (the frames of a run in time order)."""
        f = self.front(frame)
        if "gap" in f.frame.flags:
            self.tracking.reset()
        scan = _scan_arrays(f.frame, f.pose) if self.config.pipeline.scan_occlusion else None
        tracks, legs = self.tracking.step(f.measurements, f.aid_pool, f.frame.stamp, f.pose[:2], scan)
        return FrameResult(f.frame, f.pose, f.pose_flags, f.detections, legs, tracks)

    def front(self, frame: Frame, pack: bool = False) -> _Front:
        """Stages 1 and 2 of :meth:`step`: odometry and detection (a ``gap`` frame resets
        them; the caller resets the tracking stage); ``pack`` as in :meth:`detect`."""
        if "gap" in frame.flags:  # the recording jumps here: nothing before carries over
            self._reset_front()
        # 1. odometry, people of ``mask_lag`` frames before masked out of the registration
        legs = self._legs
        self._exclude_xy = legs[0] if len(legs) == legs.maxlen else np.zeros((0, 2))
        pose, flags = self.register(frame)
        # 2. detection
        return self.detect(frame, pose, flags, pack)

    def register(self, frame: Frame) -> tuple[tuple[float, float, float], tuple[str, ...]]:
        """Stage 1: the robot pose of ``frame``, the legs ``_exclude_xy`` masked out."""
        exclude = self._exclude_mask(frame) if self.config.pipeline.mask_people else None
        result = self.odometry.register(frame, exclude=exclude)
        pose = (float(result.pose[0]), float(result.pose[1]), float(result.pose[2]))
        self._last_pose, self._last_odom = pose, frame.odometry
        return pose, tuple(result.flags)

    def detect(self, frame: Frame, pose: tuple[float, float, float], flags: tuple[str, ...],
               pack: bool = False) -> _Front:
        """Stage 2: grids, segments, P_new, QFTR classes (or the oracle's legs), the legs for
        the tracker and the pool of track-aided leg candidates.

        ``pack`` (the QFTR detector, for the tracking process when nothing comes back): the
        segments only as :class:`detection.detector.SegmentPacket` (the detector's arrays; the
        tracking process makes the columns, the legs and the aid pool of them) and here only
        the legs' world centres for the people mask, no ``LegMeasurement`` made; the same
        values."""
        p = self.config.pipeline
        detections = self.detector.detect(frame, pose)
        if pack and p.detector == "qftr":
            # the segments as the detector's arrays (no Segment records, no columns, no
            # tuples: the tracking process makes the columns, their segment_values tuples and
            # the legs); here only the legs' world centres, for the people mask
            packet = detections.segment_packet()
            if packet is not None:
                # the legs' world centres made inside the next frame's people mask (one
                # compiled call), or here
                self._legs.append(_PacketLegs(packet) if packet_legs_ok(packet) else packet.leg_xy())
                return _Front(frame, pose, flags, detections, None, None, packet, None)
            columns = detections.segment_columns()  # (records already made: from them)
            packed = columns.legs()
            self._legs.append(np.array([(m[0], m[1]) for m in packed], dtype=np.float64).reshape(-1, 2))
            return _Front(frame, pose, flags, detections, None, None, columns, packed)
        from tracker.oracle import truth_legs  # (not imported per frame on the packed path)
        from tracker.types import LegMeasurement

        pool: list[Any] = []
        if p.detector == "truth":
            if frame.truth is None:
                raise PipelineError(f"frame {frame.index}: --detector truth needs ground truth, "
                                    "and this frame has none")
            measurements = truth_legs(frame, pose if frame.truth.frame != "world" else None)
            if frame.truth.frame == "world":
                measurements = self._truth_world_to_estimate(frame, pose, measurements)
        else:
            measurements = [LegMeasurement(s.leg_centre_world[0], s.leg_centre_world[1],
                                           s.pred_class, float(s.dof) if math.isfinite(s.dof) else 1.0,
                                           segment=s)
                            for s in detections.legs()]
            if p.aid_radius > 0:  # candidates for track-aided legs (chosen by the tracking stage)
                pool = [LegMeasurement(float(s.leg_centre_world[0]), float(s.leg_centre_world[1]),
                                       None, p.aid_score, segment=s)
                        for s in detections.segments
                        if s.is_candidate and s.pred_class not in ("mp", "sp")
                        and s.average_pnew >= p.aid_min_pnew]
        # the legs the detector found (not the track-aided ones) are masked mask_lag frames later
        self._legs.append(np.array([(m.x, m.y) for m in measurements], dtype=np.float64).reshape(-1, 2))
        return _Front(frame, pose, flags, detections, measurements, pool)

    def reset(self) -> None:
        """Forget the map of the registration, the grids, the tracks (ids keep counting) and the
        previous frame: after a gap in the recording nothing before carries over."""
        self._reset_front()
        if self.tracking is not None:
            self.tracking.reset()

    def _reset_front(self) -> None:
        self.odometry.reset()
        if self.detector is not None:
            self.detector.reset()
        self._exclude_xy = np.zeros((0, 2))
        self._legs.clear()
        self._last_pose = self._last_odom = None

    def _truth_world_to_estimate(self, frame: Frame, pose: tuple[float, float, float],
                                 measurements: list[Any]) -> list[Any]:
        """Bring simulator-world truth into the estimated world frame (anchored at frame 0)."""
        align = self.alignment(frame, pose)
        if align is None:
            return measurements
        xy = transform_points(align, np.array([(m.x, m.y) for m in measurements]).reshape(-1, 2))
        return [dataclasses.replace(m, x=float(q[0]), y=float(q[1])) for m, q in zip(measurements, xy)]

    def alignment(self, frame: Frame, pose: tuple[float, float, float]) -> tuple[float, float, float] | None:
        """The fixed transform from the truth's world frame to the estimated world frame,
        fixed at the first frame with a true robot pose (estimate ∘ truth⁻¹)."""
        if self._align is None and frame.truth is not None and frame.truth.robot_pose is not None:
            self._align = compose_poses(pose, invert_pose(frame.truth.robot_pose))
        return self._align

    def _predict(self, frame: Frame) -> tuple[float, float, float] | None:
        """The robot pose of ``frame`` predicted from the last pose and the wheel increment."""
        if self._last_pose is None:
            return None
        if frame.odometry is None or self._last_odom is None:
            return self._last_pose
        return compose_poses(self._last_pose, compose_poses(invert_pose(self._last_odom), frame.odometry))

    def _exclude_mask(self, frame: Frame) -> np.ndarray | None:
        legs = self._exclude_xy
        if type(legs) is _PacketLegs:  # a packet's legs: their world centres in the kernel
            predicted = self._predict(frame)
            scan = frame.merged()
            if predicted is None or not len(scan):
                return None
            return people_mask_legs(scan.xy, scan.valid, legs.packet, invert_pose(tuple(predicted)),
                                    self._mask_radius ** 2)
        if not len(legs):
            return None
        predicted = self._predict(frame)
        if predicted is None:
            return None
        scan = frame.merged()
        if not len(scan):
            return None
        # the few legs into the robot frame (not the hundreds of beams into the world), then
        # one compiled pass over the beams (the numpy loop over the legs: the same booleans),
        # both in one call
        return people_mask_xy(scan.xy, scan.valid, self._exclude_xy, invert_pose(tuple(predicted)),
                              self._mask_radius ** 2)


@dataclass
class RunSummary:
    """What :func:`run_pipeline` did."""

    out_dir: Path
    frames: int
    seconds: float
    interrupted: bool
    metrics: dict[str, Any] | None = None
    skipped: list[str] = field(default_factory=list)


def _pose_line(frame: Frame, pose: tuple[float, float, float], flags: tuple[str, ...]) -> str:
    """The ``poses.csv`` row of a frame as CSV text (what ``csv.writer`` writes)."""
    return _pose_row(frame.index, frame.stamp, pose, flags + frame.flags)


def _pose_row(index: int, stamp: float, pose: tuple[float, float, float],
              flags: tuple[str, ...]) -> str:
    """:func:`_pose_line` of the frame ``index`` at ``stamp`` with every flag (the pose's,
    then the frame's) in ``flags``."""
    return (f"{index},{stamp:.6f},{pose[0]:.6f},{pose[1]:.6f},{pose[2]:.6f},"
            f"{';'.join(dict.fromkeys(flags))}\r\n")


def _g(v: float) -> str:
    return "" if v != v else f"{v:.6g}"


def _track_lines(index: int, stamp: float, tracks: list[Any]) -> str:
    """The ``tracks.csv`` rows of one frame as CSV text (what ``csv.writer`` writes)."""
    head = f"{index},{stamp:.6f},"
    out = []
    for t in tracks:
        legs = ";".join(str(i) for i in (getattr(m.segment, "index", None) for m in t.legs)
                        if i is not None)
        P = t.covariance
        out.append(f"{head}{t.id},{_fixed(t.x)},{_fixed(t.y)},{_fixed(t.vx)},{_fixed(t.vy)},"
                   f"{_g(float(P[0, 0]))},{_g(float(P[0, 1]))},{_g(float(P[1, 1]))},"
                   f"{'moving' if t.moving else 'static'},{_fmt(t.p_moving)},"
                   f"{'1' if t.confirmed else '0'},{t.status},{legs}\r\n")
    return "".join(out)


class _Outputs:
    """The CSV outputs of a run, written frame by frame as text and flushed every frame."""

    def __init__(self, out_dir: Path) -> None:
        self.dir = out_dir
        self._files = [self._open("poses.csv", POSE_COLUMNS), self._open("segments.csv", SEGMENT_COLUMNS),
                       self._open("tracks.csv", TRACK_COLUMNS)]

    def _open(self, name: str, header: tuple[str, ...]) -> Any:
        f = open(self.dir / name, "w", newline="")
        f.write(csv_header(header))
        return f

    def write(self, r: FrameResult) -> None:
        self.write_frame(_pose_line(r.frame, r.pose, r.pose_flags),
                         segment_lines(r.detections) if r.detections is not None else "",
                         r.frame.index, r.frame.stamp, r.tracks)

    def write_frame(self, pose_line: str, segment_rows: str, index: int, stamp: float,
                    tracks: list[Any]) -> None:
        poses, segments, tracks_f = self._files
        poses.write(pose_line)
        segments.write(segment_rows)
        tracks_f.write(_track_lines(index, stamp, tracks))
        for f in self._files:
            f.flush()

    def close(self) -> None:
        for f in self._files:
            f.close()


def _prepare_out_dir(out_dir: Path, overwrite: bool) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise PipelineError(f"{out_dir}: exists and is not a folder")
    existing = [n for n in OUTPUT_FILES if (out_dir / n).exists()]
    if existing and not overwrite:
        raise PipelineError(f"{out_dir}: already holds results ({', '.join(existing)}); "
                            "use --overwrite to replace them")
    out_dir.mkdir(parents=True, exist_ok=True)
    for n in existing:
        (out_dir / n).unlink()


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    os.replace(tmp, path)


def run_pipeline(run: Any, out_dir: str | Path, config: Config | None = None, *,
                 overwrite: bool = False, progress: bool = False,
                 on_frame: Callable[[FrameResult], None] | None = None,
                 max_frames: int | None = None) -> RunSummary:
    """Stream ``run`` (an open :class:`recordings.Run`) through a :class:`Pipeline`.

    Writes ``config.toml`` first, then ``poses.csv``, ``segments.csv`` and ``tracks.csv`` row by
    row (flushed every frame), and ``metrics.json`` at the end when the run has ground truth —
    also when interrupted (Ctrl-C re-raises after the outputs are closed and complete).
    ``on_frame`` sees every :class:`FrameResult` (plots, animations).

    With ``config.pipeline.workers = 2`` the tracking stage runs in a second process, one frame
    behind odometry + detection (two cores busy; the same results); that process writes the
    CSV outputs. With ``workers = 3`` the odometry runs in a third process too, registering
    frame k while this process detects frame k - 1 (``mask_lag = 2``: frame k's people mask is
    made of the legs of frame k - 2; the same results as one process with ``mask_lag = 2``).
    The evaluator is fed and ``on_frame`` called in frame order once a frame is tracked.
    """
    from tracker.evaluation import StreamingEvaluator

    out_dir = Path(out_dir)
    _prepare_out_dir(out_dir, overwrite)
    config = config or Config()
    pipeline = Pipeline(config)
    header = [f"# run: {run.path}"]
    if pipeline.rules_path is not None:
        header.append(f"# rules: {pipeline.rules_path}")
    (out_dir / "config.toml").write_text("\n".join(header) + "\n" + dump_config(config))
    evaluator: StreamingEvaluator | None = None
    if run.info.has_truth:
        evaluator = StreamingEvaluator(match_radius=config.pipeline.match_radius)
    total = run.info.frames
    if max_frames is not None:
        total = min(total, max_frames) if total else max_frames
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total, unit="frame", desc=Path(str(run.path)).name, leave=False)
    # (forked after the Pipeline is made: forked before, its construction here wrote to
    # pages shared with the tracking process, ≈ 15 ms of copy-on-write faults a run)
    worker = _TrackingWorker(out_dir, pipeline.tracking.tracker.config, config.pipeline,
                             config.odometry.heap_trim_interval) if config.pipeline.workers > 1 else None
    odometry = _OdometryWorker(config) if config.pipeline.workers > 2 else None
    outputs = _Outputs(out_dir) if worker is None else None  # else the worker writes them
    reply = evaluator is not None or on_frame is not None  # tracks needed back in this process
    pending: deque[_Front] = deque()  # submitted with reply, result not taken yet
    t0 = time.perf_counter()
    n = 0
    interrupted = False

    def finish(r: FrameResult, call: bool = True) -> None:
        nonlocal n
        if outputs is not None:
            outputs.write(r)
        if evaluator is not None and r.frame.truth is not None:
            evaluator.add(r, pipeline.alignment(r.frame, r.pose))
        n += 1
        if bar is not None:
            bar.update(1)
        if on_frame is not None and call:
            on_frame(r)

    registering: deque[Frame] = deque()  # sent to the odometry process, pose not taken yet

    def track(f: _Front) -> None:
        worker.submit(f, reply, config.pipeline.scan_occlusion)
        if not reply:
            if bar is not None:
                bar.update(1)
            return
        pending.append(f)
        if len(pending) > 1:  # frame k is tracked while frame k + 1 is detected
            finish(worker.result(pending.popleft()))

    def detect_next() -> _Front:
        frame = registering.popleft()
        pose, flags = odometry.result()
        if "gap" in frame.flags:
            pipeline._reset_front()
        return pipeline.detect(frame, pose, flags, pack=not reply)

    try:
        if worker is not None and odometry is None and not reply:
            # workers = 2, nothing back: the shortest loop (what track() does for it)
            front, submit, scan = pipeline.front, worker.submit, config.pipeline.scan_occlusion
            for k, frame in enumerate(run):
                if max_frames is not None and k >= max_frames:
                    break
                submit(front(frame, True), False, scan)
                if bar is not None:
                    bar.update(1)
        else:
            for k, frame in enumerate(run):
                if max_frames is not None and k >= max_frames:
                    break
                if worker is None:
                    finish(pipeline.step(frame))
                elif odometry is None:
                    track(pipeline.front(frame, pack=not reply))
                else:  # frame k is registered while frame k - 1 is detected: mask the legs of k - 2
                    odometry.submit(frame, _world_legs(pipeline._legs[-1]) if pipeline._legs
                                    else np.zeros((0, 2)))
                    registering.append(frame)
                    if len(registering) > 1:
                        track(detect_next())
        while registering:
            track(detect_next())
        while pending:
            finish(worker.result(pending.popleft()))
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        if odometry is not None:  # frames still being registered are dropped
            odometry.close()
        if worker is not None:  # the worker writes every frame submitted, then stops
            for value in worker.close():
                if pending:  # tracked after an interruption: evaluated, not shown
                    finish(worker.result(pending.popleft(), value), call=False)
            n = worker.frames if worker.frames is not None else n
        if outputs is not None:
            outputs.close()
        if bar is not None:
            bar.close()
        metrics = None
        if evaluator is not None and evaluator.frames:
            metrics = evaluator.metrics()
            metrics["frames"] = n
            metrics["interrupted"] = interrupted
            _write_json(out_dir / "metrics.json", metrics)
        summary = RunSummary(out_dir, n, time.perf_counter() - t0, interrupted, metrics)
    if worker is not None and worker.error is not None:
        raise worker.error
    return summary
