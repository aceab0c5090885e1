"""Lazy segment records of :class:`detection.Detections` (issue 8, speed only): the records
made when first read, and :meth:`Detections.segment_values` made from the arrays without
them, are what the eager code made."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import pytest

from detection import DetectionConfig, PeopleDetector
from detection import load_classifier, segment_values
from detection.detector import _Records, _records
from recordings.simulate import simulate


@pytest.fixture(scope="module")
def hall_detections():
    cfg = DetectionConfig()
    classifier, _ = load_classifier(None, cfg)
    det = PeopleDetector(cfg, classifier)
    out = []
    for f in simulate("hall", seed=6, duration=4.0):
        d = det.detect(f, f.truth.robot_pose)
        assert isinstance(d.__dict__["_segments"], _Records)  # not made yet
        out.append(d)
    return out


def _unmade(d):
    """A copy of ``d`` whose records are not made yet."""
    c = copy.copy(d)
    raw = d.__dict__["_segments"]
    c.__dict__ = dict(d.__dict__, _segments=raw if isinstance(raw, _Records) else d._raw)
    return c


def _same(a, b):
    assert len(a) == len(b)
    for u, v in zip(a, b):
        assert len(u) == len(v)
        for x, y in zip(u, v):
            assert type(x) is type(y) and (x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)))


def test_lazy_values_equal_the_records_values(hall_detections):
    n_legs = 0
    for d in hall_detections:
        d._raw = d.__dict__["_segments"]  # (kept for the tests below)
        fresh = _unmade(d)
        assert isinstance(fresh.__dict__["_segments"], _Records)  # not made yet
        lazy = fresh.segment_values()
        assert isinstance(fresh.__dict__["_segments"], _Records)  # still not made
        _same(lazy, segment_values(d))  # the records' fields, from the records
        _same(lazy, d.segment_values())  # now made: from the records
        n_legs += sum(v[11] in ("mp", "sp") for v in lazy)
    assert n_legs > 0 and any(len(d.segments) for d in hall_detections)


def test_records_made_when_read_equal_the_eager_ones(hall_detections):
    d = _unmade(hall_detections[-1])
    eager = _records(*d.__dict__["_segments"].args)
    _same([dataclasses.astuple(x) for x in d.segments], [dataclasses.astuple(x) for x in eager])
    assert all(type(x) is type(y) for x, y in zip(d.segments, eager))
    assert isinstance(d.__dict__["_segments"], list)
    assert d.segments is d.segments  # made once


def test_detections_pickle_replace_and_compare(hall_detections):
    d = hall_detections[-2]
    back = pickle.loads(pickle.dumps(_unmade(d)))
    assert isinstance(back.__dict__["_segments"], _Records)
    _same(back.segment_values(), segment_values(d))
    copy_ = pickle.loads(pickle.dumps(d))  # (NaN fields: compare the values, NaN = NaN)
    _same(segment_values(copy_), segment_values(d))
    r = dataclasses.replace(d, flags=("x",))
    assert r.segments == d.segments and r.flags == ("x",)
    assert "segments=" in repr(d)
    assert dataclasses.fields(d)[3].name == "segments"


def test_segment_columns_pickle_to_the_same_values(hall_detections):
    from detection.detector import SegmentColumns

    n = 0
    for d in hall_detections[::4]:
        cols = _unmade(d).segment_columns()
        assert isinstance(cols, SegmentColumns) and len(cols) == len(d.segments)
        back = pickle.loads(pickle.dumps(cols))
        _same(back.values(), segment_values(d))
        _same(cols.values(), d.segment_columns().values())  # from the arrays = from the records
        assert back.legs() == cols.legs()
        n += len(cols.legs())
    assert n > 0


def test_segment_packets_pickle_to_the_same_columns_and_legs(hall_detections):
    """:class:`SegmentPacket` (what the pipeline's main process sends): its columns, pickled or
    not, are :meth:`Detections.segment_columns`; its leg centres are the (x, y) of their legs,
    bit for bit; with true classes (this run has truth) and with no segment at all."""
    import numpy as np

    from detection.detector import SegmentPacket

    n = 0
    for d in hall_detections[::3]:
        packet = _unmade(d).segment_packet()
        assert isinstance(packet, SegmentPacket) and len(packet) == len(d.segments)
        back = pickle.loads(pickle.dumps(packet, protocol=pickle.HIGHEST_PROTOCOL))
        for p in (packet, back):
            cols = p.columns()
            _same(cols.values(), segment_values(d))
            legs = cols.legs()
            want = np.array([(m[0], m[1]) for m in legs], dtype=np.float64).reshape(-1, 2)
            got = p.leg_xy()
            assert got.dtype == want.dtype and got.shape == want.shape
            assert got.tobytes() == want.tobytes()
        assert any(v[13] is not None for v in segment_values(d)) or not len(d.segments)
        n += len(legs)
    assert n > 0
    made = _unmade(hall_detections[1])
    assert made.segments  # the records made: no packet any more
    assert made.segment_packet() is None
    empty = SegmentPacket((0.0, 0.0, 0.0), *(np.zeros(0, np.int64),) * 3, *(np.zeros(0),) * 2,
                          np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0, np.int64),
                          *(np.zeros(0),) * 3, [], [])
    for p in (empty, pickle.loads(pickle.dumps(empty))):
        assert p.columns().values() == [] and p.leg_xy().shape == (0, 2)


def test_segment_packet_without_truth_pickles_to_the_same_classes():
    """A packet whose true classes are all None (a recording without truth), or mixed,
    unpickles to the same lists."""
    import numpy as np

    from detection.detector import SegmentPacket

    M = 5
    for true in ([None] * M, ["so", None, "mp", "sp", None]):
        p = SegmentPacket((1.0, 2.0, 0.5), *(np.arange(M, dtype=np.int64),) * 3,
                          *(np.linspace(0, 1, M),) * 2, np.ones((M, 2)), np.ones(M, bool),
                          np.array([1, 3], np.int64), *(np.array([0.5, 0.25]),) * 3,
                          ["mp", None], list(true))
        back = pickle.loads(pickle.dumps(p, protocol=pickle.HIGHEST_PROTOCOL))
        assert back.true == true and back.pred == ["mp", None]
        _same(back.columns().values(), p.columns().values())
