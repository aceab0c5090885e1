"""The shared-memory ring the frames of ``pipeline.workers = 2`` go through (tracker.pipeline._Ring,
_TrackingWorker._put_packet): the same messages back in order, the same payload as the pickled
message, and the same outputs whatever the ring's size (waits, pad markers, the pipe)."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import pickle

import numpy as np
import pytest

from recordings.simulate import simulate
from tracker import pipeline as pl
from tracker.pipeline import Pipeline, run_pipeline

from .test_pipeline import _config
from .test_pipeline_packed import _Run

needs_ring = pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods() or not pl._RING_OK,
                                reason="the ring is used only with fork on x86")


def test_the_ring_gives_back_every_message_in_order_across_many_wraps():
    rng = np.random.default_rng(0)
    ring = pl._Ring(4096)
    sent: list[tuple[int, bytes]] = []
    got: list[tuple[int, bytes]] = []
    assert ring.room(2041) == -1  # more than half the ring: never in it
    for k in range(600):
        msg = rng.bytes(int(rng.integers(0, 1500)))
        need = ring.room(len(msg))
        while ring.free() < need:  # the reader frees what it has read
            got.append(ring.get())
        ring.put(msg, 1 + k % 3)
        sent.append((1 + k % 3, msg))
        if rng.random() < 0.3 and ring.pending():
            got.append(ring.get())
    while ring.pending():
        got.append(ring.get())
    assert got == sent
    assert ring.free() == ring.size and ring.read == ring.written > 100 * ring.size
    ring.close()


def _pickled(f, scan):
    """The payload _TrackingWorker.submit pickled for a packed frame (the previous path)."""
    fr = f.frame
    payload = (fr.index, fr.stamp, f.pose[:2], "gap" in fr.flags, (f.pose, f.pose_flags + fr.flags),
               f.values, None, None, pl._PolarScan(fr, f.pose) if scan else None, False)
    return pickle.loads(pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL))


@pytest.mark.parametrize("truth", [False, True])
@pytest.mark.parametrize("scan", [True, False])
def test_a_frame_written_into_the_ring_reads_back_as_the_pickled_payload(tmp_path, truth, scan):
    run = simulate("hall", seed=41, duration=2)
    frames = [f if truth else dataclasses.replace(f, truth=None) for f in run]
    pipe = Pipeline(_config())
    worker = pl._TrackingWorker.__new__(pl._TrackingWorker)  # the writer's half only
    worker._ring = pl._Ring(1 << 20)
    try:
        for fr in frames:
            f = pipe.front(fr, pack=True)
            assert type(f.values) is pl.SegmentPacket
            assert worker._put_packet(f, scan)
            kind, msg = worker._ring.get()
            assert kind == pl._PACKED
            got, want = pl._packed_payload(msg), _pickled(f, scan)
            assert got[:5] == want[:5] and got[6:8] == want[6:8] == (None, None) and got[9] is False
            a, b = got[5], want[5]
            assert a.pred == b.pred and a.true == b.true and a.pose == b.pose
            for name in ("first", "last", "n_points", "cand_idx", "leg_robot", "width", "gap",
                         "avg", "lag", "dof", "cand"):
                x, y = getattr(a, name), getattr(b, name)
                assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
            if truth:
                assert any(c is not None for c in a.true)
            ca, cb = a.columns().values(), b.columns().values()
            assert pl.segment_text(fr.index, fr.stamp, ca) == pl.segment_text(fr.index, fr.stamp, cb)
            if scan:
                for x, y in zip(got[8].arrays()[1:], want[8].arrays()[1:]):
                    assert x.tobytes() == y.tobytes()
                assert got[8].arrays()[0] == want[8].arrays()[0]
            else:
                assert got[8] is None and want[8] is None
    finally:
        worker._ring.close()


@needs_ring
@pytest.mark.parametrize("ring_size", [0, 48_000, 120_000])
def test_any_ring_size_gives_the_one_process_bytes(tmp_path, monkeypatch, ring_size):
    """0: everything through the pipe; 48 kB: a frame (≈ 20 kB) at a time, the writer waits
    for the reader at every frame; 120 kB: pad markers at the end of the ring."""
    monkeypatch.setattr(pl._TrackingWorker, "ring_size", ring_size)
    run = simulate("hall", seed=42, duration=3)
    frames = list(run)
    run_pipeline(_Run(frames, run), tmp_path / "two", _config(workers=2))
    run_pipeline(_Run(frames, run), tmp_path / "one", _config(workers=1))
    for name in ("poses.csv", "segments.csv", "tracks.csv"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name
    assert len((tmp_path / "two" / "poses.csv").read_text().splitlines()) == len(frames) + 1


@needs_ring
def test_messages_too_large_for_the_ring_go_through_the_pipe_in_their_place(tmp_path, monkeypatch):
    """With truth the frames are pickled messages with a reply; a 30 kB ring takes none of
    them (each is announced in the ring, then sent through the pipe): the same outputs and
    metrics as one process."""
    monkeypatch.setattr(pl._TrackingWorker, "ring_size", 30_000)
    run = simulate("hall", seed=43, duration=2)
    run_pipeline(run, tmp_path / "two", _config(workers=2))
    run_pipeline(simulate("hall", seed=43, duration=2), tmp_path / "one", _config(workers=1))
    for name in ("poses.csv", "segments.csv", "tracks.csv"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name
    a = json.loads((tmp_path / "two" / "metrics.json").read_text())
    b = json.loads((tmp_path / "one" / "metrics.json").read_text())
    assert a == b and a["frames"] == 21


def test_a_pipeline_that_cannot_start_leaves_no_outputs_and_no_process(tmp_path):
    """When the Pipeline cannot be made (a rule file of another version) the error comes
    out before the tracking process is forked and before any output is opened, so the
    folder can be used again."""
    from detection.errors import RuleFileError

    bad = tmp_path / "rules.json"
    bad.write_text(json.dumps({"format_version": 99, "rules": []}))
    run = simulate("hall", seed=44, duration=1)
    before = set(multiprocessing.active_children())
    with pytest.raises(RuleFileError, match="version"):
        run_pipeline(_Run(list(run), run), tmp_path / "out", _config(workers=2, rules=str(bad)))
    assert set(multiprocessing.active_children()) == before
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == []
    run_pipeline(_Run(list(run), run), tmp_path / "out", _config(workers=2))  # no --overwrite needed
    assert (tmp_path / "out" / "tracks.csv").exists()


class _SlowRun(_Run):
    """Frames with a pause now and then (a live source): the tracking process falls asleep
    (more than _SPIN looks at an empty ring) and the writer has to wake it."""

    def __iter__(self):
        import time

        for k, f in enumerate(self.frames):
            if k % 4 == 1:
                time.sleep((pl._SPIN * pl._POLL_MS + 15) / 1000.0)
            yield f


@needs_ring
def test_a_source_with_pauses_wakes_the_sleeping_tracking_process_and_loses_nothing(tmp_path, monkeypatch):
    asleep = []
    put = pl._TrackingWorker._put_packet

    def counted(self, f, scan):  # the reader's sleeping flag as each frame is written
        asleep.append(int(self._ring.words[3]))
        return put(self, f, scan)

    monkeypatch.setattr(pl._TrackingWorker, "_put_packet", counted)
    run = simulate("hall", seed=46, duration=1.3)
    frames = list(run)
    # one process first: the tracker's kernels loaded here, so the forked tracking process
    # keeps up (it does not load them at its first frames) and has time to fall asleep
    run_pipeline(_Run(frames, run), tmp_path / "one", _config(workers=1))
    run_pipeline(_SlowRun(frames, run), tmp_path / "two", _config(workers=2))
    for name in ("poses.csv", "segments.csv", "tracks.csv"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name
    assert len(asleep) == len(frames) and sum(asleep) >= 2  # woken after pauses
