"""The pipeline's CSV writers: rows that read back to the values written, ``\\n`` line ends,
and the people mask of the registration against a brute-force oracle."""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from recordings.simulate import simulate
from tracker.app.outputs import TRACK_COLUMNS, pose_line, track_lines
from tracker.app.pipeline import Pipeline
from tracker.types import LegMeasurement, Track

from .test_pipeline import _config


def _tracks():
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
    return tracks


def _num(text):
    return math.nan if text == "" else float(text)


def test_track_lines_read_back_to_the_tracks():
    tracks = _tracks()
    text = track_lines(12, 1.23456789, tracks)
    assert text.endswith("\n") and "\r" not in text
    rows = list(csv.DictReader(io.StringIO(",".join(TRACK_COLUMNS) + "\n" + text)))
    assert len(rows) == len(tracks)
    for r, t in zip(rows, tracks):
        assert (int(r["frame"]), float(r["stamp"]), int(r["track"])) == (12, 1.234568, t.id)
        for name in ("x", "y", "vx", "vy"):  # to the micrometre
            np.testing.assert_allclose(_num(r[name]), getattr(t, name), atol=5e-7)
        P = t.covariance
        np.testing.assert_allclose([_num(r["cov_xx"]), _num(r["cov_xy"]), _num(r["cov_yy"])],
                                   [P[0, 0], P[0, 1], P[1, 1]], rtol=1e-5)
        np.testing.assert_allclose(_num(r["p_moving"]), t.p_moving, rtol=1e-5)
        assert r["state"] == ("moving" if t.moving else "static")
        assert r["confirmed"] == ("1" if t.confirmed else "0") and r["status"] == t.status
        assert r["legs"] == ("7" if any(m.segment is not None for m in t.legs) else "")


def test_pose_line_reads_back_with_each_flag_once():
    line = pose_line(3, 0.5, (1.0, -2.5, math.pi), ("odometry_stale", "gap", "odometry_stale"))
    assert line == "3,0.500000,1.000000,-2.500000,3.141593,odometry_stale;gap\n"


def test_the_people_mask_is_every_valid_beam_near_a_previous_leg():
    """Oracle: every beam moved to the world with the predicted pose, within 0.35 m of a leg of
    the previous frame (beams within 1 µm of the radius may go either way)."""
    from recordings.model import compose_poses, invert_pose, transform_points

    pipe = Pipeline(_config(odometry="wheel"))
    masked = 0
    for frame in simulate("hall", seed=35, duration=3):
        got = pipe._people_mask(frame)
        legs, last, odo = pipe._legs, pipe._last_pose, pipe._last_odom
        scan = frame.merged()
        if len(legs) and last is not None:
            predicted = compose_poses(last, compose_poses(invert_pose(odo), frame.odometry))
            world = transform_points(predicted, np.where(scan.valid[:, None], scan.xy, 0.0))
            d = np.array([min(math.dist(p, q) for q in legs) for p in world])
            want = scan.valid & (d <= 0.35)
            sure = np.abs(d - 0.35) > 1e-6
            got = np.zeros(len(scan), bool) if got is None else got
            assert np.array_equal(got[sure], want[sure])
            masked += int(got.sum())
        else:
            assert got is None
        pipe.step(frame)
    assert masked > 20
