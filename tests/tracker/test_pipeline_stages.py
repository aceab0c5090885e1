"""The pipeline's stages: track-aided legs, the tracking stage in a second process (the same
results as in one), the pipeline's tracker defaults."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from recordings.simulate import simulate
from tracker.config import TrackerConfig
from tracker.pipeline import Pipeline, TrackingStage, run_pipeline
from tracker.settings import (PIPELINE_TRACKER_DEFAULTS, Config, ConfigError, PipelineConfig,
                              config_from_dict)
from tracker.types import LegMeasurement, Track

from .test_pipeline import _config


def _read(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def _track(x, y, vx, vy, confirmed=True, moving=True):
    return Track(id=1, stamp=0.0, x=x, y=y, vx=vx, vy=vy, covariance=np.eye(4), moving=moving,
                 p_moving=0.9, confirmed=confirmed, status="confirmed")


def test_aided_legs_are_the_pool_legs_near_a_confirmed_tracks_prediction():
    stage = TrackingStage(TrackerConfig(), PipelineConfig(aid_radius=0.5))
    stage._tracks, stage._stamp = [_track(0.0, 0.0, 1.0, 0.0), _track(5.0, 5.0, 0.0, 0.0, False),
                                   _track(9.0, 9.0, 0.0, 0.0, moving=False)], 0.0
    pool = [LegMeasurement(1.1, 0.0),   # 0.1 m from the prediction (1, 0) after 1 s
            LegMeasurement(0.0, 0.0),   # where the track was: 1 m from its prediction
            LegMeasurement(5.0, 5.0),   # on a tentative track
            LegMeasurement(9.0, 9.0)]   # on a static track
    assert stage.aided_legs(pool, 1.0) == [pool[0]]
    assert stage.aided_legs(pool, 0.0) == [pool[1]]
    stage.reset()
    assert stage.aided_legs(pool, 1.0) == []


def test_the_pipeline_uses_its_tracker_defaults_unless_the_table_says_otherwise():
    assert Config().tracker == TrackerConfig(**PIPELINE_TRACKER_DEFAULTS)
    c = config_from_dict({"tracker": {"accel_sigma": 1.0}})
    assert c.tracker.accel_sigma == 1.0
    assert c.tracker.clutter_density == PIPELINE_TRACKER_DEFAULTS["clutter_density"]
    with pytest.raises(ConfigError, match="tracker must be a table"):
        config_from_dict({"tracker": 3})


@pytest.mark.parametrize("field, value, message", [
    ("workers", 4, "workers must be 1, 2 or 3"),
    ("workers", 3, "needs pipeline.mask_lag = 2"),
    ("mask_lag", 3, "mask_lag must be 1 or 2"),
    ("mask_radius", 0.0, "mask_radius must be a positive number"),
    ("aid_radius", -1.0, "aid_radius must be a number"),
    ("aid_min_pnew", 1.5, "aid_min_pnew must be a number"),
])
def test_bad_pipeline_values_are_named(field, value, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict({"pipeline": {field: value}})


def test_the_tracking_process_gives_the_same_outputs_as_one_process(tmp_path):
    outs = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        summary = run_pipeline(simulate("hall", seed=31, duration=4), out,
                               _config(odometry="wheel", workers=workers))
        outs.append((out, summary))
    (one, s1), (two, s2) = outs
    assert s1.frames == s2.frames == 41
    for name in ("tracks.csv", "poses.csv", "segments.csv"):
        assert _read(one / name) == _read(two / name), name
    assert len(_read(one / "tracks.csv")) > 10
    assert s1.metrics["mota"] == s2.metrics["mota"]


@pytest.mark.parametrize("workers", [2, 3])
def test_an_interrupted_run_with_the_tracking_process_keeps_complete_outputs(tmp_path, workers):
    def stop(result):
        if result.frame.index == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_pipeline(simulate("office", seed=2, duration=2), tmp_path,
                     _config(detector="truth", odometry="truth", workers=workers,
                             mask_lag=2 if workers == 3 else 1), on_frame=stop)
    # the worker writes every frame it was given: frame 5 and the one detected meanwhile
    poses = _read(tmp_path / "poses.csv")[1:]
    n = len(poses)
    assert n in (6, 7) and [int(r[0]) for r in poses] == list(range(n))
    tracks = _read(tmp_path / "tracks.csv")[1:]
    assert max(int(r[0]) for r in tracks) <= n - 1
    segments = _read(tmp_path / "segments.csv")[1:]
    assert {int(r[0]) for r in segments} <= set(range(n))
    assert json.loads((tmp_path / "metrics.json").read_text())["frames"] == n


def test_a_pipeline_step_gives_the_tracker_the_aided_legs_too():
    pipe = Pipeline(_config(odometry="wheel", aid_radius=0.5, aid_min_pnew=0.0))
    aided = 0
    for frame in simulate("hall", seed=32, duration=3):
        r = pipe.step(frame)
        rules = {id(s) for s in r.detections.legs()}
        extra = [m for m in r.measurements if id(m.segment) not in rules]
        assert all(m.cls is None and m.segment.pred_class not in ("mp", "sp") for m in extra)
        aided += len(extra)
    assert aided > 0


def test_track_cli_takes_workers_and_records_them(tmp_path):
    from tracker.cli import main
    from tracker.settings import load_config

    out = tmp_path / "w2"
    assert main(["track", "--out", str(out), "--max-frames", "15", "--workers", "2", "--quiet"]) == 0
    assert load_config(out / "config.toml").pipeline.workers == 2
    assert {int(r[0]) for r in _read(out / "tracks.csv")[1:]} <= set(range(15))
    assert len(_read(out / "poses.csv")) == 16


def test_the_tracker_gets_the_frames_scan_as_its_scan_view():
    from tracker.pipeline import _scan_arrays
    from tracker.visibility import ScanView

    frame = next(iter(simulate("hall", seed=33, duration=1)))
    pose = (1.0, -2.0, 0.7)
    a = ScanView.from_polar(*_scan_arrays(frame, pose))
    b = ScanView.from_merged(frame.merged(), pose)
    assert np.array_equal(a.origin, b.origin) and np.array_equal(a.bearing, b.bearing)
    assert np.array_equal(a.ranges, b.ranges, equal_nan=True)
    assert np.isnan(a.ranges).any() and np.isfinite(a.ranges).sum() > 100


def test_scan_occlusion_changes_the_tracks_and_the_tracking_process_passes_it_too(tmp_path):
    tracks = {}
    for scan, workers in ((False, 1), (True, 1), (True, 2)):
        out = tmp_path / f"s{scan}w{workers}"
        run_pipeline(simulate("hall", seed=34, duration=6), out,
                     _config(detector="truth", odometry="truth", scan_occlusion=scan, workers=workers))
        tracks[scan, workers] = _read(out / "tracks.csv")
    assert len(tracks[True, 1]) > 20
    assert tracks[True, 1] == tracks[True, 2]      # the scan reaches the second process
    assert tracks[True, 1] != tracks[False, 1]     # and the tracker uses it
