"""Bad input: NaN positions, empty frames, stamps going back, covariances losing PD, config."""

from __future__ import annotations

import numpy as np
import pytest

from tracker import LegMeasurement, MultiTargetTracker, TrackerConfig, TrackerError
from tracker.errors import TrackerError as TE


def person(x: float, y: float = 0.0, cls: str | None = "mp") -> list[LegMeasurement]:
    return [LegMeasurement(x, y + 0.1, cls, 1.0), LegMeasurement(x, y - 0.1, cls, 1.0)]


def walked(tracker: MultiTargetTracker, n: int = 10) -> list:
    tracks = []
    for k in range(n):
        tracks = tracker.step(person(0.1 * k), 0.1 * k)
    return tracks


def test_tracker_error_is_the_cores_own_value_error():
    assert issubclass(TrackerError, ValueError) and TrackerError is TE


def test_nan_positions_are_dropped_and_reported():
    tracker = MultiTargetTracker()
    before = walked(tracker)
    legs = person(1.0) + [LegMeasurement(float("nan"), 0.0, "mp", 1.0),
                          LegMeasurement(1.0, float("inf"), "mp", 1.0)]
    tracks = tracker.step(legs, 1.0)
    assert [t.id for t in tracks] == [t.id for t in before]
    assert np.isfinite(tracks[0].covariance).all() and tracks[0].misses == 0
    assert len(tracker.events) == 2
    assert "measurement 2, field 'x'" in tracker.events[0]
    assert "measurement 3, field 'y'" in tracker.events[1]


def test_nan_positions_raise_when_asked_and_leave_tracks_alone():
    tracker = MultiTargetTracker(TrackerConfig(on_invalid_measurement="raise"))
    walked(tracker)
    x_before = tracker.tracks()[0].x
    with pytest.raises(TrackerError, match=r"measurement 0, field 'x': nan"):
        tracker.step([LegMeasurement(float("nan"), 0.0, "mp", 1.0)], 1.0)
    assert tracker.tracks()[0].x == x_before and tracker.stamp == pytest.approx(0.9)


def test_bad_class_and_type_are_refused():
    tracker = MultiTargetTracker()
    with pytest.raises(TrackerError, match=r"field 'cls': 'so'"):
        tracker.step([LegMeasurement(0.0, 0.0, "so", 1.0)], 0.0)
    with pytest.raises(TrackerError, match="is not a LegMeasurement"):
        tracker.step([(0.0, 0.0)], 0.0)  # type: ignore[list-item]
    with pytest.raises(TrackerError, match="field 'stamp'"):
        tracker.step([], float("nan"))


def test_empty_frames_coast_then_delete():
    tracker = MultiTargetTracker()
    walked(tracker)
    tracks = tracker.step([], 1.0)
    assert tracks[0].status == "coasting" and tracks[0].misses == 1
    for k in range(2, 40):
        tracks = tracker.step([], 1.0 + 0.1 * k)
    assert tracks == []
    assert any("deleted track 1" in e for e in tracker.events) or tracker.tracks() == []


def test_stamp_going_back_is_refused_without_touching_tracks():
    tracker = MultiTargetTracker()
    before = walked(tracker)
    with pytest.raises(TrackerError, match=r"0.5 does not come after the previous stamp 0.9"):
        tracker.step(person(1.0), 0.5)
    with pytest.raises(TrackerError, match="does not come after"):
        tracker.step(person(1.0), 0.9)  # a repeated stamp too
    after = tracker.tracks()
    assert [(t.id, t.x, t.hits) for t in after] == [(t.id, t.x, t.hits) for t in before]
    assert tracker.step(person(1.0), 1.0)[0].id == 1  # and it goes on


def test_stamp_going_back_resets_when_asked_and_ids_keep_counting():
    tracker = MultiTargetTracker(TrackerConfig(on_time_reversal="reset"))
    walked(tracker)
    tracks = tracker.step(person(0.0), 0.2)
    assert [t.id for t in tracks] == [2] and not tracks[0].confirmed
    assert tracker.events and tracker.events[0].startswith("reset")


def test_covariance_losing_positive_definiteness_is_repaired_and_flagged():
    tracker = MultiTargetTracker(TrackerConfig(motion_model="cv"))
    walked(tracker)
    kf = tracker._tracks[0].motion.kf
    kf.P = kf.P.copy()
    kf.P[0, 1] = kf.P[1, 0] = 10.0  # indefinite
    tracks = tracker.step(person(1.0), 1.0)
    assert "covariance_repaired" in tracks[0].flags
    assert np.all(np.linalg.eigvalsh(tracks[0].covariance) > 0)
    assert "covariance_repaired" not in tracker.step(person(1.1), 1.1)[0].flags


def test_imm_covariance_repair_is_flagged():
    tracker = MultiTargetTracker()
    walked(tracker)
    m = tracker._tracks[0].motion
    m.static.P = -np.eye(4)
    tracks = tracker.step(person(1.0), 1.0)
    assert "covariance_repaired" in tracks[0].flags
    assert np.all(np.linalg.eigvalsh(m.static.P) > 0)


def test_non_finite_state_deletes_the_track():
    tracker = MultiTargetTracker(TrackerConfig(motion_model="cv"))
    walked(tracker)
    tracker._tracks[0].motion.kf.x[0, 0] = np.nan
    tracker.step([], 1.0)
    assert tracker.tracks() == [] and any("state not finite" in e for e in tracker.events)


@pytest.mark.parametrize("field,value,match", [
    ("association", "mht", "'association': 'mht' is not one of jpda, gnn"),
    ("pairing_distance", -1.0, "'pairing_distance': must be > 0"),
    ("p_detect", 1.5, r"'p_detect': must be in \(0, 1\)"),
    ("confirm_hits", 9, "more hits"),
    ("max_misses", 2.5, "integer"),
    ("accel_sigma", float("nan"), "not a finite number"),
])
def test_bad_config_is_refused(field, value, match):
    with pytest.raises(TrackerError, match=match):
        TrackerConfig(**{field: value})


def test_the_tracker_table_refuses_unknown_keys():
    from tracker.app.settings import ConfigError, config_from_dict

    assert config_from_dict({"tracker": {"association": "gnn"}}).tracker.association == "gnn"
    with pytest.raises(ConfigError, match=r"\[tracker\]: unknown key\(s\) pairing"):
        config_from_dict({"tracker": {"pairing": 1.0}})
