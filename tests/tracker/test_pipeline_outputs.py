"""The pipeline's CSV text writers give the bytes ``csv.writer`` gave, and the tracking
process (``workers = 2``, which writes the outputs itself) the same files as one process."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from detection import PeopleDetector
from detection.cli import CSV_COLUMNS, csv_header, load_classifier, segment_lines, segment_rows
from recordings.simulate import simulate
from tracker.pipeline import (TRACK_COLUMNS, Pipeline, _fixed, _fmt, _pack_legs, _pose_line,
                              _track_lines, _unpack_legs, run_pipeline)
from tracker.types import LegMeasurement, Track

from .test_pipeline import _config


def _csv(rows) -> str:
    buf = io.StringIO(newline="")
    csv.writer(buf).writerows(rows)
    return buf.getvalue()


def _track_rows_reference(index, stamp, tracks):
    """The rows the pipeline wrote through ``csv.writer`` before the text writer."""
    for t in tracks:
        legs = ";".join(str(getattr(m.segment, "index", "")) for m in t.legs
                        if getattr(m.segment, "index", None) is not None)
        P = t.covariance
        yield [index, f"{stamp:.6f}", t.id, _fixed(t.x), _fixed(t.y), _fixed(t.vx), _fixed(t.vy),
               _fmt(float(P[0, 0])), _fmt(float(P[0, 1])), _fmt(float(P[1, 1])),
               "moving" if t.moving else "static", _fmt(t.p_moving), _fmt(bool(t.confirmed)),
               t.status, legs]


@pytest.mark.parametrize("rules", [None, "none"])
def test_segment_lines_are_the_bytes_of_the_csv_writer(rules):
    classifier, _ = load_classifier(rules, PeopleDetector().config)
    detector = PeopleDetector(classifier=classifier)
    seen = set()
    for frame in simulate("hall", seed=41, duration=2):
        det = detector.detect(frame, frame.truth.robot_pose)
        assert segment_lines(det) == _csv(segment_rows(det))
        seen |= {(s.pred_class, s.true_class, math.isnan(s.average_pnew)) for s in det.segments}
    assert csv_header(CSV_COLUMNS) == _csv([CSV_COLUMNS])
    # every kind of empty field was written at least once
    assert any(p is None for p, _, _ in seen)
    assert {p for p, _, _ in seen} > {None} if rules is None else {p for p, _, _ in seen} == {None}
    assert {t for _, t, _ in seen} >= {"mp", "so"}
    assert {nan for _, _, nan in seen} == {True, False}


def test_track_and_pose_lines_are_the_bytes_of_the_csv_writer():
    rng = np.random.default_rng(5)
    seg = type("Seg", (), {"index": 7})()
    tracks = [Track(id=i, stamp=1.0, x=float(rng.normal() * 10), y=float(rng.normal()), vx=-0.25, vy=1e-9,
                    covariance=np.diag(rng.uniform(1e-4, 2.0, 4)), moving=bool(i % 2),
                    p_moving=(float("nan") if i == 2 else float(rng.uniform())), confirmed=i > 0,
                    status="confirmed" if i else "tentative",
                    legs=(LegMeasurement(0, 0, "mp", segment=seg), LegMeasurement(0, 0))[: i % 3])
              for i in range(5)]
    tracks.append(Track(id=9, stamp=1.0, x=float("nan"), y=1.0, vx=0.0, vy=0.0,
                        covariance=np.eye(4), moving=True, p_moving=np.float64(0.5),
                        confirmed=True, status="coasting"))
    assert _track_lines(12, 1.23456789, tracks) == _csv(_track_rows_reference(12, 1.23456789, tracks))
    frame = next(iter(simulate("office", seed=3, duration=0.5)))
    pose, flags = (1.0, -2.5, math.pi), ("odometry_stale",)
    ref = _csv([[frame.index, f"{frame.stamp:.6f}", f"{pose[0]:.6f}", f"{pose[1]:.6f}",
                 f"{pose[2]:.6f}", ";".join(dict.fromkeys(flags + frame.flags))]])
    assert _pose_line(frame, pose, flags) == ref


def test_packed_legs_keep_position_class_score_and_segment_index():
    seg = type("Seg", (), {"index": 3})()
    legs = [LegMeasurement(1.5, -2.0, "mp", 0.25, segment=seg), LegMeasurement(0.0, 1.0, None, 1.0),
            LegMeasurement(2.0, 2.0, "sp", 0.5, segment=object())]
    back = _unpack_legs(_pack_legs(legs), first=4)
    assert back == legs  # x, y, cls, score (segment is not compared)
    assert [m.segment.index for m in back] == [3, None, None]
    assert [m.segment.slot for m in back] == [4, 5, 6]


def _read(path):
    return path.read_bytes()


class _NoTruth:
    """A run whose info says it has no truth (no evaluator: the worker sends nothing back)."""

    def __init__(self, run):
        import dataclasses

        self.run, self.path = run, run.path
        self.info = dataclasses.replace(run.info, has_truth=False)

    def __iter__(self):
        return iter(self.run)


@pytest.mark.parametrize("truth", [False, True])
def test_the_tracking_process_writes_the_same_files_with_and_without_replies(tmp_path, truth):
    """Without truth and ``on_frame`` nothing comes back from the worker; with truth the tracks
    come back for the evaluator. Either way the files equal the one-process ones byte for byte."""
    run = simulate("hall", seed=33, duration=5)
    if not truth:
        run = _NoTruth(run)
    outs = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        outs.append((out, run_pipeline(run, out, _config(workers=workers))))
    (one, s1), (two, s2) = outs
    assert s1.frames == s2.frames == 51
    for name in ("tracks.csv", "poses.csv", "segments.csv"):
        assert _read(one / name) == _read(two / name), name
    assert len(_read(one / "tracks.csv").splitlines()) > 20
    assert (s1.metrics is None) == (not truth)
    if truth:
        assert s1.metrics == s2.metrics


def test_on_frame_sees_the_pipelines_own_legs_with_the_tracking_process(tmp_path):
    seen = {}

    def keep(r):
        seen.setdefault(r.frame.index, []).append(r)

    for workers in (1, 2):
        run_pipeline(simulate("hall", seed=34, duration=2), tmp_path / f"w{workers}",
                     _config(workers=workers), on_frame=keep)
    assert len(seen) == 21
    for one, two in seen.values():
        assert [(m.x, m.y, m.cls) for m in one.measurements] == [(m.x, m.y, m.cls) for m in two.measurements]
        assert [(t.id, t.x, t.y) for t in one.tracks] == [(t.id, t.x, t.y) for t in two.tracks]
        assert all(m.segment in two.detections.segments for m in two.measurements)


def test_the_people_mask_is_every_valid_beam_near_a_previous_leg():
    """Oracle: every beam moved to the world with the predicted pose, within 0.35 m of a leg of
    the previous frame (beams within 1 µm of the radius may go either way)."""
    from recordings.model import transform_points

    pipe = Pipeline(_config(odometry="wheel"))
    masked = 0
    for frame in simulate("hall", seed=35, duration=3):
        pipe._exclude_xy = pipe._legs[0] if pipe._legs else np.zeros((0, 2))  # what step() masks
        got = pipe._exclude_mask(frame)
        legs, predicted = pipe._exclude_xy, pipe._predict(frame)
        scan = frame.merged()
        if len(legs) and predicted is not None:
            world = transform_points(predicted, np.where(scan.valid[:, None], scan.xy, 0.0))
            d = np.sqrt(((world[:, None, :] - legs[None]) ** 2).sum(axis=2)).min(axis=1)
            want = scan.valid & (d <= 0.35)
            sure = np.abs(d - 0.35) > 1e-6
            got = np.zeros(len(scan), bool) if got is None else got
            assert np.array_equal(got[sure], want[sure])
            masked += int(got.sum())
        else:
            assert got is None
        pipe.step(frame)
    assert masked > 20


@pytest.mark.parametrize("truth", [False, True])
def test_three_processes_give_the_one_process_outputs_with_mask_lag_2(tmp_path, truth):
    """workers = 3 registers frame k while frame k - 1 is detected; with mask_lag = 2 (frame
    k's mask from the legs of frame k - 2) one process gives the same bytes."""
    run = simulate("hall", seed=36, duration=5)
    if not truth:
        run = _NoTruth(run)
    outs = []
    for workers in (1, 3):
        out = tmp_path / f"w{workers}"
        outs.append((out, run_pipeline(run, out, _config(workers=workers, mask_lag=2))))
    (one, s1), (three, s3) = outs
    assert s1.frames == s3.frames == 51
    for name in ("tracks.csv", "poses.csv", "segments.csv"):
        assert _read(one / name) == _read(three / name), name
    if truth:
        assert s1.metrics == s3.metrics
    # the mask lag changes the registration: lag 1 gives other poses
    lag1 = tmp_path / "lag1"
    run_pipeline(run, lag1, _config(workers=1))
    assert _read(lag1 / "poses.csv") != _read(one / "poses.csv")


def test_three_processes_after_a_gap_and_with_on_frame(tmp_path):
    """A gap resets every stage in every process; on_frame sees the frames in order."""
    import dataclasses

    frames = list(simulate("hall", seed=37, duration=3))
    frames[12] = dataclasses.replace(frames[12], flags=frames[12].flags + ("gap",))

    class Run:
        path, info = "sim:gap", dataclasses.replace(simulate("hall", seed=37, duration=3).info,
                                                    has_truth=False)

        def __iter__(self):
            return iter(frames)

    seen = {1: [], 3: []}
    for workers in (1, 3):
        run_pipeline(Run(), tmp_path / f"w{workers}", _config(workers=workers, mask_lag=2),
                     on_frame=lambda r, w=workers: seen[w].append((r.frame.index, r.pose)))
    assert seen[1] == seen[3] and [i for i, _ in seen[3]] == list(range(31))
    for name in ("tracks.csv", "poses.csv", "segments.csv"):
        assert _read(tmp_path / "w1" / name) == _read(tmp_path / "w3" / name), name


def test_track_cli_with_three_workers_sets_the_mask_lag(tmp_path):
    from tracker.cli import main
    from tracker.settings import load_config

    out = tmp_path / "w3"
    assert main(["track", "--out", str(out), "--max-frames", "12", "--workers", "3", "--quiet"]) == 0
    c = load_config(out / "config.toml").pipeline
    assert (c.workers, c.mask_lag, c.mask_radius) == (3, 2, 0.5)
    assert len((out / "poses.csv").read_text().splitlines()) == 13
