"""The chunked .npz run format: round trips, streaming chunks, bad files."""

from __future__ import annotations

import json
import math
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from recordings.errors import RecordingError
from recordings.model import Frame, FrameTruth, LaserScan, LegTruth, PersonTruth
from tests.recordings.frames import frame_differences
from recordings.readers import open_run, write_run
from recordings.npz import NpzWriter, write_npz


def make_frames(n: int = 10, seed: int = 0) -> list[Frame]:
    """Hand-made frames covering every field: two lasers (one missing now and then),
    varying beam counts, NaN/inf/negative ranges, odometry gaps, persons, legs, beams."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        t = 0.1 * i
        front = LaserScan(stamp=t, ranges=rng.uniform(0.1, 8.0, 90), angle_min=-math.pi / 2,
                          angle_increment=math.pi / 89, range_min=0.05, range_max=10.0,
                          mount=(0.2, 0.0, 0.0), frame_id="front", topic="/front_scan")
        r = rng.uniform(0.1, 8.0, 60 + i)
        r[[0, 5, 7]] = [np.nan, np.inf, -1.0]
        rear = LaserScan(stamp=t + 0.01, ranges=r, angle_min=-1.0, angle_increment=2.0 / (60 + i),
                         range_min=0.05, range_max=10.0, mount=(-0.2, 0.05, math.pi),
                         frame_id="rear", topic="/rear_scan")
        scans = (front, rear) if i % 4 != 3 else (front,)
        truth = None
        if i % 5 != 4:
            bc = tuple(rng.integers(-1, 3, sc.beams).astype(np.int8) for sc in scans)
            bo = tuple(rng.integers(-1, 9, sc.beams).astype(np.int32) for sc in scans)
            truth = FrameTruth(
                frame="world",
                persons=(PersonTruth(1, 1.0 + t, 2.0, True), PersonTruth(2, -1.0, 0.5, None)),
                legs=(LegTruth(10, 1, 1.1 + t, 2.0, True, 0.06, True),
                      LegTruth(11, 1, 0.9 + t, 2.1, False, None, False)),
                robot_pose=(t, 0.0, 0.1 * t) if i % 2 == 0 else None,
                beam_class=bc if i % 3 else None, beam_object=bo)
        frames.append(Frame(index=i, stamp=t, scans=scans,
                            odometry=(t, 0.01 * i, 7.0 + t) if i != 2 else None, truth=truth,
                            flags=("no_odometry",) if i == 2 else ()))
    return frames


def read_all(path, **options) -> list[Frame]:
    with open_run(path, **options) as run:
        return list(run)


def test_round_trip_is_identical(tmp_path):
    frames = make_frames(10)
    assert write_run(tmp_path / "r.npz", frames) == 10
    back = read_all(tmp_path / "r.npz")
    assert len(back) == 10
    for a, b in zip(frames, back):
        assert frame_differences(a, b, atol=0.0) == []
        for s, t in zip(a.scans, b.scans):
            assert np.array_equal(s.ranges, t.ranges, equal_nan=True)  # NaN/inf/-1 kept as given
    assert back[3].scans[0].topic == "/front_scan" and len(back[3].scans) == 1
    assert back[4].truth is None
    assert back[1].truth.legs[1].radius is None and back[1].truth.legs[1].visible is False
    assert back[2].odometry is None


def test_chunks_are_written_as_they_fill(tmp_path):
    path = tmp_path / "c.npz"
    frames = make_frames(10)
    with NpzWriter(path, chunk_size=3) as w:
        for k, f in enumerate(frames):
            w.write(f)
            assert len(w.buf) <= 3  # memory bounded by one chunk
            assert w.chunks == (k + 1) // 3
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    assert sorted({n.split("_")[0] for n in names if n.startswith("c")}) == [
        "c00000", "c00001", "c00002", "c00003"]
    assert names[0] == "format_version.npy" and names[-1] == "meta.npy"
    back = read_all(path)
    assert [f.index for f in back] == list(range(10))
    assert all(frame_differences(a, b, atol=0.0) == [] for a, b in zip(frames, back))


def test_info_comes_from_meta(tmp_path):
    write_npz(tmp_path / "i.npz", make_frames(10))
    with open_run(tmp_path / "i.npz") as run:
        info = run.info
    assert info.frames == 10 and info.start == 0.0 and info.end == pytest.approx(0.9)
    assert [(l.topic, l.frame, l.beams) for l in info.lasers] == [("/front_scan", "front", 90),
                                                                   ("/rear_scan", "rear", 60)]
    assert info.has_odometry and info.has_truth and info.truth_kind == "beams"
    assert info.rate_hz == pytest.approx(10.0)


def test_run_without_odometry_is_flagged(tmp_path):
    frames = [Frame(f.index, f.stamp, f.scans, None, None, ("no_odometry",)) for f in make_frames(4)]
    write_run(tmp_path / "n.npz", frames)
    with open_run(tmp_path / "n.npz") as run:
        back = list(run)
        assert not run.info.has_odometry and not run.info.has_truth
        assert any("no odometry" in n for n in run.info.notes)
    assert all(f.odometry is None and f.flags == ("no_odometry",) for f in back)


def test_refuses_to_overwrite(tmp_path):
    write_run(tmp_path / "o.npz", make_frames(2))
    with pytest.raises(RecordingError, match="exists already"):
        write_run(tmp_path / "o.npz", make_frames(2))
    assert write_run(tmp_path / "o.npz", make_frames(3), overwrite=True) == 3
    assert len(read_all(tmp_path / "o.npz")) == 3


def test_truncated_file_names_the_file(tmp_path):
    path = tmp_path / "t.npz"
    write_run(path, make_frames(10), chunk_size=2)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"t\.npz.*(truncated|corrupt)"):
        read_all(path)


def test_zip_that_is_not_a_run(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, a=np.arange(3))
    with pytest.raises(RecordingError, match="not a qftrack run"):
        open_run(path)


def test_future_version_is_rejected(tmp_path):
    path = tmp_path / "v.npz"
    np.savez(path, format_version=np.array(99), meta=np.frombuffer(b"{}", np.uint8))
    with pytest.raises(RecordingError, match="version 99 is not supported"):
        open_run(path)


def test_corrupt_chunk_names_frame(tmp_path):
    path = tmp_path / "bad.npz"
    frames = make_frames(4)
    write_run(path, frames, chunk_size=2)
    # rewrite with chunk 1's offsets broken
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    import io

    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.array([0, 5, 999], dtype=np.int64))
    members["c00001_l0_offsets.npy"] = buf.getvalue()
    with zipfile.ZipFile(path, "w") as zf:
        for n, d in members.items():
            zf.writestr(n, d)
    with open_run(path) as run:
        it = iter(run)
        assert next(it).index == 0 and next(it).index == 1
        with pytest.raises(RecordingError, match=r"frame 2, field 'ranges'.*offsets"):
            next(it)


def test_interrupted_write_keeps_frames_written(tmp_path):
    path = tmp_path / "cut.npz"
    frames = make_frames(7)

    def stream():
        yield from frames[:5]
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_run(path, stream(), chunk_size=2)
    with open_run(path) as run:
        back = list(run)
        assert any("incomplete" in n for n in run.info.notes)
    assert len(back) == 5
    meta = json.loads(bytes(np.load(path)["meta"]).decode())
    assert meta["complete"] is False


def test_bad_frame_is_rejected_on_write(tmp_path):
    f = make_frames(1)[0]
    bad = Frame(0, 0.0, f.scans, None, FrameTruth(beam_class=(np.zeros(3, np.int8),) * len(f.scans)))
    with pytest.raises(RecordingError, match=r"frame 0, field 'beam_class': shape \(3,\)"):
        write_run(tmp_path / "b.npz", [bad])
    with pytest.raises(RecordingError, match="chunk_size"):
        write_run(tmp_path / "b2.npz", [f], chunk_size=0)


class _Recorder:
    """Wraps an NpzFile and records which members are read."""

    def __init__(self, npz):
        self.npz, self.keys = npz, []
        self.files = npz.files

    def __getitem__(self, key):
        self.keys.append(key)
        return self.npz[key]

    def close(self):
        self.npz.close()


def test_reading_loads_one_chunk_at_a_time(tmp_path):
    write_run(tmp_path / "big.npz", make_frames(10), chunk_size=2)
    with open_run(tmp_path / "big.npz") as run:
        run._npz = rec = _Recorder(run._npz)
        it = iter(run)
        next(it), next(it)
        assert {k.split("_")[0] for k in rec.keys} == {"c00000"}
        next(it)
        assert {k.split("_")[0] for k in rec.keys} == {"c00000", "c00001"}


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 12), st.integers(1, 5))
def test_round_trip_property(tmp_path_factory, seed, n, chunk):
    path = tmp_path_factory.mktemp("prop") / "p.npz"
    frames = make_frames(n, seed)
    assert write_run(path, frames, chunk_size=chunk) == n
    back = read_all(path)
    assert [frame_differences(a, b, atol=0.0) for a, b in zip(frames, back)] == [[]] * n


def test_backwards_stamps_skipped_or_rejected(tmp_path):
    frames = make_frames(5)
    stamps = [0.0, 0.2, 0.1, 0.2, 0.4]
    frames = [Frame(f.index, t, f.scans, f.odometry, f.truth, f.flags) for f, t in zip(frames, stamps)]
    write_run(tmp_path / "s.npz", frames, chunk_size=2)
    with open_run(tmp_path / "s.npz") as run:
        back = list(run)
        assert run.info.frames == 3 and any("2 frame(s) skipped" in n for n in run.info.notes)
    assert [(f.index, f.stamp) for f in back] == [(0, 0.0), (1, 0.2), (2, 0.4)]
    with pytest.raises(RecordingError, match=r"frame 2, field 'stamp': timestamp 0\.100000"):
        read_all(tmp_path / "s.npz", bad_stamps="reject")


def test_scan_topics_selects_and_orders_lasers(tmp_path):
    frames = make_frames(6)
    write_run(tmp_path / "l.npz", frames, chunk_size=4)
    rear = read_all(tmp_path / "l.npz", scan_topics="/rear_scan")
    assert [len(f.scans) for f in rear] == [1, 1, 1, 0, 1, 1]
    assert rear[0].scans[0].topic == "/rear_scan"
    assert np.array_equal(rear[0].truth.beam_object[0], frames[0].truth.beam_object[1])
    swapped = read_all(tmp_path / "l.npz", scan_topics=["/rear_scan", "/front_scan"])
    assert [s.topic for s in swapped[0].scans] == ["/rear_scan", "/front_scan"]
    assert np.array_equal(swapped[0].scans[1].ranges, frames[0].scans[0].ranges)
    with open_run(tmp_path / "l.npz", scan_topics="/rear_scan") as run:
        assert [l.topic for l in run.info.lasers] == ["/rear_scan"]
    with pytest.raises(RecordingError, match=r"field 'scan_topics': no laser /top.*/front_scan, /rear_scan"):
        open_run(tmp_path / "l.npz", scan_topics="/top")
