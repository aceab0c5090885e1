"""The pipeline's stages: track-aided legs, the scan given to the tracker, the pipeline's
tracker defaults."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from recordings.simulate import simulate
from tracker.config import TrackerConfig
from tracker.app.pipeline import Pipeline, aided_legs, run_pipeline
from tracker.app.settings import (Config, ConfigError,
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
    tracks = [_track(0.0, 0.0, 1.0, 0.0), _track(5.0, 5.0, 0.0, 0.0, False),
              _track(9.0, 9.0, 0.0, 0.0, moving=False)]
    pool = [LegMeasurement(1.1, 0.0),   # 0.1 m from the prediction (1, 0) after 1 s
            LegMeasurement(0.0, 0.0),   # where the track was: 1 m from its prediction
            LegMeasurement(5.0, 5.0),   # on a tentative track
            LegMeasurement(9.0, 9.0)]   # on a static track
    assert aided_legs(pool, tracks, 1.0, 0.5) == [pool[0]]
    assert aided_legs(pool, tracks, 0.0, 0.5) == [pool[1]]
    assert aided_legs(pool, [], 1.0, 0.5) == []


def test_aided_legs_equal_a_leg_by_leg_search():
    rng = np.random.default_rng(3)
    tracks = [_track(*rng.uniform(-3, 3, 2), *rng.uniform(-1, 1, 2), confirmed=bool(k % 3),
                     moving=bool(k % 4)) for k in range(12)]
    pool = [LegMeasurement(*rng.uniform(-4, 4, 2)) for _ in range(200)]
    want = [m for m in pool if any(math.hypot(m.x - t.x - 0.2 * t.vx, m.y - t.y - 0.2 * t.vy) <= 0.6
                                   for t in tracks if t.confirmed and t.moving)]
    assert aided_legs(pool, tracks, 0.2, 0.6) == want and 0 < len(want) < len(pool)


def test_each_tracker_default_lives_in_the_tracker_config():
    assert Config().tracker == TrackerConfig()
    c = config_from_dict({"tracker": {"accel_sigma": 1.0, "association": "gnn"}})
    assert (c.tracker.accel_sigma, c.tracker.association) == (1.0, "gnn")
    assert c.tracker.clutter_density == TrackerConfig().clutter_density
    with pytest.raises(ConfigError, match="tracker must be a table"):
        config_from_dict({"tracker": 3})
    with pytest.raises(ConfigError, match=r"\[pipeline\]: unknown key\(s\) association"):
        config_from_dict({"pipeline": {"association": "gnn"}})


@pytest.mark.parametrize("field, value, message", [
    ("mask_radius", 0.0, "mask_radius must be a positive number"),
    ("aid_radius", -1.0, "aid_radius must be a number"),
    ("aid_min_pnew", 1.5, "aid_min_pnew must be a number"),
])
def test_bad_pipeline_values_are_named(field, value, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict({"pipeline": {field: value}})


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


def test_scan_occlusion_changes_the_tracks(tmp_path):
    tracks = {}
    for scan in (False, True):
        out = tmp_path / f"s{scan}"
        run_pipeline(simulate("hall", seed=34, duration=6), out,
                     _config(detector="truth", odometry="truth", scan_occlusion=scan))
        tracks[scan] = _read(out / "tracks.csv")
    assert len(tracks[True]) > 20
    assert tracks[True] != tracks[False]     # the tracker uses the scan
