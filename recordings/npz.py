"""The project's own run format: a chunked, versioned ``.npz`` archive.

An ``.npz`` is a zip archive of ``.npy`` arrays (``numpy.load`` reads it member by
member). Frames are stored in chunks of ``chunk_size`` (default 1000) frames, each chunk
its own members, written as soon as the chunk is full, so that neither writing nor
reading ever holds more than one chunk (an hour-long run is never loaded whole). See
``docs/formats.md`` for the full member list. Format version 1:

``format_version``
    int64 scalar, 1.
``meta``
    uint8 bytes of a UTF-8 JSON object: ``format_version``, ``chunk_size``, ``frames``,
    ``chunks``, ``lasers`` (list of ``{"topic", "frame_id", "beams"}``; laser ``k``'s
    members are ``…_l{k}_…``), ``has_odometry``, ``has_truth``, ``truth_kind``,
    ``start``, ``end``, ``notes``, ``complete`` (false when writing was interrupted).
``c{c:05d}_*``
    chunk ``c``: ``stamp`` (m,), ``odom`` (m, 3) NaN = none, ``robot_pose`` (m, 3) NaN =
    none, ``persons`` (P, 5) [row, id, x, y, moving], ``legs`` (L, 8) [row, id,
    person_id, x, y, moving, radius, visible] (moving −1 = unknown, radius NaN = unknown),
    ``json`` (per-frame flags, truth frame name or null, whether beam truth is present),
    and per laser ``l{k}_row`` (rows of the frames holding a scan of laser k),
    ``l{k}_pos`` (the scan's position in ``Frame.scans``), ``l{k}_stamp``, ``l{k}_geom``
    (p, 4) [angle_min, angle_increment, range_min, range_max], ``l{k}_mount`` (p, 3),
    ``l{k}_offsets`` (p+1,) into the flat ``l{k}_ranges`` (float64), ``l{k}_beam_class``
    (int8) and ``l{k}_beam_object`` (int32) aligned with the ranges.

Reading back gives frames identical to those written (``Frame.index`` is the position in
the run).
"""

from __future__ import annotations

import json
import math
import os
import struct
import zipfile
import zlib
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from recordings.errors import RecordingError, where
from recordings.model import (NO_RETURN, Frame, FrameTruth, LaserInfo, LaserScan, LegTruth,
                              PersonTruth, RunInfo)
from recordings._assemble import check_scan, note

__all__ = ["FORMAT_VERSION", "NpzRun", "NpzWriter", "write_npz"]

FORMAT_VERSION = 1

# what numpy / zipfile / json raise on a damaged archive
_NPZ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, KeyError, EOFError,
               IndexError, TypeError, NotImplementedError, zlib.error, struct.error,
               UnicodeDecodeError, AttributeError)


def _mv(v: bool | None) -> float:
    return -1.0 if v is None else float(bool(v))


def _unmv(v: float) -> bool | None:
    return None if v < 0 else bool(v)


class NpzWriter:
    """Streams frames into a chunked ``.npz`` (use :func:`write_npz` or as a context manager).

    Parameters
    ----------
    path
        Output file; written as ``.<name>.partial`` beside it and renamed by
        :meth:`close`.
    chunk_size
        Frames per chunk (default 1000).
    compress
        Deflate the members (smaller, slower; default False).
    """

    def __init__(self, path: str | os.PathLike[str], *, chunk_size: int = 1000,
                 compress: bool = False, overwrite: bool = False) -> None:
        if not (isinstance(chunk_size, int) and chunk_size >= 1):
            raise RecordingError(f"{where(path, field='chunk_size')}: {chunk_size!r} is not a "
                                 f"positive integer")
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise RecordingError(f"{self.path}: exists already (pass overwrite=True to replace it)")
        if not self.path.parent.is_dir():
            raise RecordingError(f"{self.path}: folder {self.path.parent} does not exist")
        self.tmp = self.path.with_name(f".{self.path.name}.partial")
        self.chunk_size = chunk_size
        try:
            self.zf = zipfile.ZipFile(self.tmp, "w", zipfile.ZIP_DEFLATED if compress
                                      else zipfile.ZIP_STORED, allowZip64=True)
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot write: {exc.strerror}") from None
        self._put("format_version", np.array(FORMAT_VERSION, dtype=np.int64))
        self.lasers: dict[tuple[str, str], int] = {}
        self.laser_meta: list[dict[str, Any]] = []
        self.buf: list[Frame] = []
        self.frames = 0
        self.chunks = 0
        self.start: float | None = None
        self.end: float | None = None
        self.has_odometry = False
        self.has_truth = False
        self.truth_kind: str | None = None
        self.notes: list[str] = []

    def _put(self, name: str, arr: np.ndarray) -> None:
        with self.zf.open(name + ".npy", "w", force_zip64=True) as f:
            np.lib.format.write_array(f, np.asarray(arr), allow_pickle=False)

    def write(self, frame: Frame) -> None:
        """Add one frame (validated; a chunk is written when full)."""
        self._check(frame)
        self.buf.append(frame)
        if self.start is None:
            self.start = frame.stamp
        self.end = frame.stamp
        self.frames += 1
        if len(self.buf) >= self.chunk_size:
            self._flush()

    def _check(self, frame: Frame) -> None:
        i = frame.index
        if not math.isfinite(frame.stamp):
            raise RecordingError(f"{where(self.path, frame=i, field='stamp')}: {frame.stamp}")
        topics = [(sc.topic, sc.frame_id) for sc in frame.scans]
        if len(set(topics)) != len(topics):
            raise RecordingError(f"{where(self.path, frame=i, field='scans')}: two scans of the same "
                                 f"laser {topics}")
        tr = frame.truth
        for name in ("beam_class", "beam_object"):
            arrs = getattr(tr, name) if tr is not None else None
            if arrs is None:
                continue
            if len(arrs) != len(frame.scans):
                raise RecordingError(f"{where(self.path, frame=i, field=name)}: {len(arrs)} arrays "
                                     f"for {len(frame.scans)} scans")
            for sc, a in zip(frame.scans, arrs):
                if np.shape(a) != (sc.beams,):
                    raise RecordingError(f"{where(self.path, frame=i, field=name)}: shape "
                                         f"{np.shape(a)} for a scan of {sc.beams} beams")
        for sc in frame.scans:
            if np.ndim(sc.ranges) != 1:
                raise RecordingError(f"{where(self.path, frame=i, field='ranges')}: topic {sc.topic}: "
                                     f"not a 1-D array")

    def _laser(self, sc: LaserScan) -> int:
        key = (sc.topic, sc.frame_id)
        k = self.lasers.get(key)
        if k is None:
            k = self.lasers[key] = len(self.lasers)
            self.laser_meta.append({"topic": sc.topic, "frame_id": sc.frame_id, "beams": sc.beams,
                                    "fov_deg": math.degrees(sc.fov)})
        return k

    def _flush(self) -> None:
        if not self.buf:
            return
        frames, self.buf = self.buf, []
        c = f"c{self.chunks:05d}_"
        m = len(frames)
        odom = np.full((m, 3), np.nan)
        rpose = np.full((m, 3), np.nan)
        persons: list[tuple[float, ...]] = []
        legs: list[tuple[float, ...]] = []
        per_frame: list[dict[str, Any]] = []
        scans: dict[int, list[tuple[int, int, LaserScan, np.ndarray | None, np.ndarray | None]]] = {}
        for row, f in enumerate(frames):
            if f.odometry is not None:
                odom[row] = f.odometry
                self.has_odometry = True
            tr = f.truth
            info: dict[str, Any] = {"flags": list(f.flags), "truth": None, "bc": False, "bo": False}
            if tr is not None:
                self.has_truth = True
                info["truth"] = tr.frame
                info["bc"] = tr.beam_class is not None
                info["bo"] = tr.beam_object is not None
                kind = "beams" if tr.beam_class is not None else ("legs" if tr.legs else
                                                                  ("persons" if tr.persons else None))
                if kind and (self.truth_kind is None or kind == "beams"):
                    self.truth_kind = kind
                if tr.robot_pose is not None:
                    rpose[row] = tr.robot_pose
                persons.extend((row, p.id, p.x, p.y, _mv(p.moving)) for p in tr.persons)
                legs.extend((row, g.id, g.person_id, g.x, g.y, _mv(g.moving),
                             math.nan if g.radius is None else g.radius, float(g.visible))
                            for g in tr.legs)
            per_frame.append(info)
            for pos, sc in enumerate(f.scans):
                bc = tr.beam_class[pos] if tr is not None and tr.beam_class is not None else None
                bo = tr.beam_object[pos] if tr is not None and tr.beam_object is not None else None
                scans.setdefault(self._laser(sc), []).append((row, pos, sc, bc, bo))
        self._put(c + "stamp", np.array([f.stamp for f in frames], dtype=np.float64))
        self._put(c + "odom", odom)
        self._put(c + "robot_pose", rpose)
        self._put(c + "persons", np.array(persons, dtype=np.float64).reshape(-1, 5))
        self._put(c + "legs", np.array(legs, dtype=np.float64).reshape(-1, 8))
        self._put(c + "json", np.frombuffer(json.dumps(per_frame).encode(), dtype=np.uint8))
        for k, items in scans.items():
            p = f"{c}l{k}_"
            counts = np.array([it[2].beams for it in items], dtype=np.int64)
            offsets = np.concatenate(([0], np.cumsum(counts)))
            self._put(p + "row", np.array([it[0] for it in items], dtype=np.int32))
            self._put(p + "pos", np.array([it[1] for it in items], dtype=np.int8))
            self._put(p + "stamp", np.array([it[2].stamp for it in items], dtype=np.float64))
            self._put(p + "geom", np.array([(it[2].angle_min, it[2].angle_increment, it[2].range_min,
                                             it[2].range_max) for it in items], dtype=np.float64))
            self._put(p + "mount", np.array([it[2].mount for it in items], dtype=np.float64))
            self._put(p + "offsets", offsets)
            self._put(p + "ranges", np.concatenate([np.asarray(it[2].ranges, dtype=np.float64)
                                                    for it in items]))
            if any(it[3] is not None for it in items):
                self._put(p + "beam_class", np.concatenate([
                    np.asarray(it[3], dtype=np.int8) if it[3] is not None
                    else np.full(it[2].beams, NO_RETURN, np.int8) for it in items]))
            if any(it[4] is not None for it in items):
                self._put(p + "beam_object", np.concatenate([
                    np.asarray(it[4], dtype=np.int32) if it[4] is not None
                    else np.full(it[2].beams, -1, np.int32) for it in items]))
        self.chunks += 1

    def close(self, complete: bool = True) -> None:
        """Write the last chunk and the metadata, and move the file to its name."""
        self._flush()
        meta = {"format_version": FORMAT_VERSION, "chunk_size": self.chunk_size,
                "frames": self.frames, "chunks": self.chunks, "lasers": self.laser_meta,
                "has_odometry": self.has_odometry, "has_truth": self.has_truth,
                "truth_kind": self.truth_kind, "start": self.start, "end": self.end,
                "notes": self.notes, "complete": complete}
        self._put("meta", np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        self.zf.close()
        if self.path.exists():
            self.path.unlink()
        os.replace(self.tmp, self.path)

    def __enter__(self) -> "NpzWriter":
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None:
            self.notes.append(f"writing stopped after {self.frames} frames: {exc_type.__name__}")  # type: ignore[attr-defined]
        self.close(complete=exc_type is None)


def write_npz(path: str | os.PathLike[str], frames: Iterable[Frame], *, overwrite: bool = False,
              chunk_size: int = 1000, compress: bool = False) -> int:
    """Write frames as a chunked ``.npz`` run (streaming); returns the frames written.

    If the frame stream raises, the frames written so far are kept (``meta.complete`` is
    false, with a note) and the error is re-raised.
    """
    with NpzWriter(path, chunk_size=chunk_size, compress=compress, overwrite=overwrite) as w:
        for f in frames:
            w.write(f)
    return w.frames


class NpzRun:
    """A ``.npz`` run (see the module docstring), read chunk by chunk.

    Parameters
    ----------
    path
        The ``.npz`` file.
    check
        Check every scan's geometry while reading (default True).
    bad_stamps
        ``"skip"`` (default; with a note) or ``"reject"`` frames whose stamp does not
        increase.
    scan_topics
        Read only these lasers' scans (a list or comma-separated string of topics), in this
        order in ``Frame.scans``; default all, in their stored order.
    """

    def __init__(self, path: str | os.PathLike[str], *, check: bool = True,
                 bad_stamps: str = "skip", scan_topics: str | list[str] | None = None) -> None:
        self.path = str(path)
        self.check = check
        if bad_stamps not in ("skip", "reject"):
            raise RecordingError(f"{where(path, field='bad_stamps')}: {bad_stamps!r} is not "
                                 f"'skip' or 'reject'")
        self.bad_stamps = bad_stamps
        try:
            self._npz: Any = np.load(self.path, allow_pickle=False)
        except _NPZ_ERRORS as exc:
            raise RecordingError(f"{self.path}: not a readable .npz (truncated or corrupt): {exc}") from None
        try:
            names = set(self._npz.files)
            if "format_version" not in names:
                raise RecordingError(f"{self.path}: an .npz archive but not a qftrack run "
                                     f"(no 'format_version' member)")
            version = int(self._npz["format_version"])
            if version > FORMAT_VERSION or version < 1:
                raise RecordingError(f"{where(self.path, field='format_version')}: version {version} "
                                     f"is not supported (this qftrack reads 1..{FORMAT_VERSION})")
            if "meta" not in names:
                raise RecordingError(f"{self.path}: no 'meta' member: the file is truncated "
                                     f"(writing did not finish)")
            self.meta = m = json.loads(bytes(self._npz["meta"]).decode())
            self.info = RunInfo(
                path=self.path, format="npz",
                lasers=[LaserInfo(topic=str(l["topic"]), frame=str(l["frame_id"]),
                                  beams=int(l["beams"]), fov_deg=float(l["fov_deg"]))
                        for l in m["lasers"]],
                frames=int(m["frames"]), start=m["start"], end=m["end"],
                has_odometry=bool(m["has_odometry"]), has_truth=bool(m["has_truth"]),
                truth_kind=m["truth_kind"], notes=[str(n) for n in m["notes"]])
            int(m["chunks"])
        except RecordingError:
            self._npz.close()
            raise
        except _NPZ_ERRORS as exc:
            self._npz.close()
            raise RecordingError(f"{self.path}: corrupt .npz run: {exc!r}") from None
        topics = [l["topic"] for l in self.meta["lasers"]]
        if isinstance(scan_topics, str):
            scan_topics = [t.strip() for t in scan_topics.split(",") if t.strip()]
        if scan_topics is not None:
            missing = [t for t in scan_topics if t not in topics]
            if missing or not scan_topics:
                self._npz.close()
                raise RecordingError(f"{where(self.path, field='scan_topics')}: no laser "
                                     f"{', '.join(missing) or ''} in the run; it has: "
                                     f"{', '.join(topics)}")
            self._rank = {topics.index(t): r for r, t in enumerate(dict.fromkeys(scan_topics))}
            self.info.lasers = [self.info.lasers[k] for k in self._rank]
        else:
            self._rank = {k: k for k in range(len(topics))}
        # all lasers in stored order: keep each frame's own scan order
        self._keep_pos = list(self._rank.items()) == [(k, k) for k in range(len(topics))]
        if not m.get("complete", True):
            note(self.info, "the run is incomplete (writing was interrupted)")
        if not m["has_odometry"]:
            note(self.info, "no odometry: frames have odometry=None")

    def __iter__(self) -> Iterator[Frame]:
        if self._npz is None:
            raise RecordingError(f"{self.path}: run is closed")
        index = 0  # frames stored so far
        out = 0  # frames emitted so far
        last = -math.inf
        skipped = 0
        for c in range(self.meta["chunks"]):
            try:
                frames = self._chunk(c, index)
            except RecordingError:
                raise
            except _NPZ_ERRORS as exc:
                raise RecordingError(f"{where(self.path, frame=index)}: corrupt chunk {c}: {exc}") from None
            index += len(frames)
            for f in frames:
                if not f.stamp > last:
                    if self.bad_stamps == "reject":
                        raise RecordingError(
                            f"{where(self.path, frame=f.index, field='stamp')}: timestamp "
                            f"{f.stamp:.6f} does not increase (previous {last:.6f}); pass "
                            f"bad_stamps='skip' to skip such frames")
                    skipped += 1
                    continue
                last = f.stamp
                yield f if f.index == out else replace(f, index=out)
                out += 1
        if skipped:
            note(self.info, f"{skipped} frame(s) skipped: timestamps went backwards or repeated")
            self.info.frames = out

    def _chunk(self, c: int, index0: int) -> list[Frame]:
        z = self._npz
        p = f"c{c:05d}_"
        stamp = z[p + "stamp"]
        odom = z[p + "odom"]
        rpose = z[p + "robot_pose"]
        persons = z[p + "persons"]
        legs = z[p + "legs"]
        per_frame = json.loads(bytes(z[p + "json"]).decode())
        m = stamp.shape[0]
        if len(per_frame) != m or odom.shape != (m, 3) or rpose.shape != (m, 3):
            raise RecordingError(f"{where(self.path, frame=index0)}: chunk {c} members disagree "
                                 f"on the frame count")
        scans: list[list[tuple[int, LaserScan]]] = [[] for _ in range(m)]
        bcs: list[dict[int, np.ndarray]] = [{} for _ in range(m)]
        bos: list[dict[int, np.ndarray]] = [{} for _ in range(m)]
        names = set(z.files)
        for k, lm in enumerate(self.meta["lasers"]):
            q = f"{p}l{k}_"
            if q + "row" not in names or k not in self._rank:
                continue
            rows, pos, st, geom, mount, off, rng = (z[q + n] for n in ("row", "pos", "stamp", "geom",
                                                                       "mount", "offsets", "ranges"))
            bc = z[q + "beam_class"] if q + "beam_class" in names else None
            bo = z[q + "beam_object"] if q + "beam_object" in names else None
            if off.shape[0] != rows.shape[0] + 1 or off[-1] != rng.shape[0] or np.any(np.diff(off) < 0):
                raise RecordingError(f"{where(self.path, frame=index0, field='ranges')}: chunk {c}, "
                                     f"laser {lm['topic']}: offsets do not match the ranges")
            for j in range(rows.shape[0]):
                row = int(rows[j])
                a, b = int(off[j]), int(off[j + 1])
                r = rng[a:b]
                g = geom[j]
                if self.check:
                    check_scan(self.path, index0 + row, lm["topic"], r, float(g[0]), None, float(g[1]))
                sc = LaserScan(stamp=float(st[j]), ranges=r, angle_min=float(g[0]),
                               angle_increment=float(g[1]), range_min=float(g[2]),
                               range_max=float(g[3]), mount=tuple(float(v) for v in mount[j]),  # type: ignore[arg-type]
                               frame_id=lm["frame_id"], topic=lm["topic"])
                key = int(pos[j]) if self._keep_pos else self._rank[k]
                scans[row].append((key, sc))
                if bc is not None:
                    bcs[row][key] = bc[a:b]
                if bo is not None:
                    bos[row][key] = bo[a:b]
        out = []
        prow = persons[:, 0].astype(np.int64)
        lrow = legs[:, 0].astype(np.int64)
        for row in range(m):
            info = per_frame[row]
            order = sorted(scans[row], key=lambda t: t[0])
            frame_scans = tuple(sc for _, sc in order)
            truth = None
            if info["truth"] is not None:
                ps = tuple(PersonTruth(int(v[1]), float(v[2]), float(v[3]), _unmv(v[4]))
                           for v in persons[prow == row])
                ls = tuple(LegTruth(int(v[1]), int(v[2]), float(v[3]), float(v[4]), _unmv(v[5]),
                                    None if math.isnan(v[6]) else float(v[6]), bool(v[7]))
                           for v in legs[lrow == row])
                rp = None if np.isnan(rpose[row, 0]) else tuple(float(v) for v in rpose[row])
                bc_t = tuple(bcs[row][pos] for pos, _ in order) if info["bc"] else None
                bo_t = tuple(bos[row][pos] for pos, _ in order) if info["bo"] else None
                truth = FrameTruth(frame=info["truth"], persons=ps, legs=ls, robot_pose=rp,  # type: ignore[arg-type]
                                   beam_class=bc_t, beam_object=bo_t)
            od = None if np.isnan(odom[row, 0]) else tuple(float(v) for v in odom[row])
            out.append(Frame(index=index0 + row, stamp=float(stamp[row]), scans=frame_scans,
                             odometry=od, truth=truth, flags=tuple(info["flags"])))  # type: ignore[arg-type]
        return out

    def close(self) -> None:
        if getattr(self, "_npz", None) is not None:
            self._npz.close()
            self._npz = None

    def __enter__(self) -> "NpzRun":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
