"""The real recordings of ../shared/data open and match what its README states
(skipped when the folder is absent)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from tests.conftest import data_file
from recordings.cli import register
from recordings.readers import open_run
from recordings.truth import frame_beam_labels

POSITIVES = [f"leg_tracker/positive_{k}_extracted.bag" for k in (1, 2, 3, 4, 6, 7)]
ALL_RUNS = POSITIVES + ["leg_tracker/negative_2.bag",
                        "leg_tracker/demo_stationary_simple_environment.bag",
                        "slam/mit-csail.clf", "slam/intel.sort.bag", "slam/fr079.sort.bag"]


def test_positives_1204_scans_768_beams_with_leg_truth():
    total = 0
    for name in POSITIVES:
        with open_run(data_file(name)) as run:
            frames = list(run)
            info = run.info
        total += len(frames)
        assert info.frames == len(frames) and info.has_truth and info.truth_kind == "legs"
        (laser,) = info.lasers
        assert laser.topic == "/training_scan" and laser.frame in ("right_laser", "rear_laser")
        sc = frames[0].scans[0]
        assert sc.beams == 768 and math.degrees(sc.angle_increment) == pytest.approx(0.3516, abs=1e-4)
        assert laser.fov_deg == pytest.approx(270.0, abs=0.01)
        assert sc.range_min == pytest.approx(0.03) and sc.range_max == pytest.approx(11.0)
        # message order at the nominal 7.5 Hz
        assert info.rate_hz == pytest.approx(7.5)
        assert np.diff([f.stamp for f in frames]) == pytest.approx(1 / 7.5)
        # 1-4 leg centroids per scan, in the laser frame, within the labelled 5 m arc
        counts = [len(f.truth.legs) for f in frames]
        assert min(counts) >= 1 and max(counts) <= 4
        assert all(f.truth.frame == f"laser:{laser.frame}" for f in frames)
        xy = np.array([(g.x, g.y) for f in frames for g in f.truth.legs])
        assert np.all(np.hypot(xy[:, 0], xy[:, 1]) < 5.5)
        assert all(g.moving is not None for f in frames for g in f.truth.legs)
        # labelled legs are hit by the laser: beams near each centre get a person class
        codes = frame_beam_labels(frames[0], radius=0.1)[0]
        assert np.count_nonzero(codes > 0) >= len(frames[0].truth.legs)
    assert total == 1204


def test_negative_2_three_lasers_no_people():
    with open_run(data_file("leg_tracker/negative_2.bag")) as run:
        frames = list(run)
        info = run.info
    assert sorted(l.topic for l in info.lasers) == ["/left_scan", "/rear_scan", "/right_scan"]
    assert all(l.beams == 768 for l in info.lasers)
    assert not info.has_truth and not info.has_odometry
    assert info.duration_s == pytest.approx(58, abs=1.0)
    assert sum(len(f.scans) == 3 for f in frames) >= len(frames) - 2
    assert len(frames[10].merged()) == 3 * 768


def test_demo_stationary_1265_scans_512_beams_180_deg():
    with open_run(data_file("leg_tracker/demo_stationary_simple_environment.bag")) as run:
        frames = list(run)
        info = run.info
    assert len(frames) == 1265 == info.frames
    sc = frames[0].scans[0]
    assert sc.topic == "/scan" and sc.beams == 512
    assert info.lasers[0].fov_deg == pytest.approx(180.0, abs=0.01)
    assert sc.range_max == pytest.approx(5.6)
    assert info.duration_s == pytest.approx(126, abs=0.5) and info.rate_hz == pytest.approx(10, abs=0.1)


def test_mit_csail_1988_flaser_361_beams():
    with open_run(data_file("slam/mit-csail.clf")) as run:
        frames = list(run)
        info = run.info
    assert len(frames) == 1988 == info.frames
    sc = frames[0].scans[0]
    assert sc.beams == 361 and sc.angle_min == pytest.approx(-math.pi / 2)
    assert math.degrees(sc.angle_increment) == pytest.approx(0.5)
    assert info.rate_hz == pytest.approx(4.8, abs=0.2)
    assert all(f.odometry is not None for f in frames)
    r = np.concatenate([f.scans[0].ranges for f in frames[:200]])
    assert np.any(r > 81.9) and not np.any(frames[0].scans[0].valid() & (frames[0].scans[0].ranges > 81))
    # stamps are the ipc timestamps, the ones the .relations file refers to
    rel = data_file("slam/mit-csail.relations").read_text().split()
    t1 = float(rel[0])
    assert np.min(np.abs(np.array([f.stamp for f in frames]) - t1)) < 1e-5


@pytest.mark.parametrize("name, beams, count", [("slam/intel.sort.bag", 180, 13631),
                                                ("slam/fr079.sort.bag", 360, 4934)])
def test_slam_bags(name, beams, count):
    with open_run(data_file(name)) as run:
        info = run.info
        it = iter(run)
        first = [next(it) for _ in range(50)]
    assert info.frames == count and info.has_odometry and not info.has_truth
    (laser,) = info.lasers
    assert laser.topic == "/scan" and laser.frame == "laser" and laser.beams == beams
    sc = first[0].scans[0]
    assert sc.angle_min == pytest.approx(-math.pi / 2)
    # the converter's convention: the beams span exactly 180 deg, increment pi / (n - 1)
    assert sc.angle_increment == pytest.approx(math.pi / (beams - 1), rel=1e-6)
    assert sc.angles()[-1] == pytest.approx(math.pi / 2, abs=1e-6)
    assert all(f.odometry is not None for f in first)
    # the mount comes from /tf_static base_link -> laser
    assert sc.mount == pytest.approx((0.0 if "intel" in name else 0.04, 0.0, 0.0))


def test_intel_original_one_degree_convention_by_option():
    with open_run(data_file("slam/intel.sort.bag"), angle_increment=math.radians(1.0)) as run:
        sc = next(iter(run)).scans[0]
    assert math.degrees(sc.angles()[-1]) == pytest.approx(89.0)


@pytest.mark.slow
def test_slam_bags_stream_completely():
    for name, count in (("slam/intel.sort.bag", 13631), ("slam/fr079.sort.bag", 4934)):
        with open_run(data_file(name)) as run:
            n = sum(1 for _ in run)
        assert n == count


@pytest.mark.parametrize("name", ALL_RUNS)
def test_qftrack_info_on_every_file(name, capsys):
    parser = argparse.ArgumentParser(prog="qftrack")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["info", "--json", str(data_file(name))])
    assert args.func(args) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["frames"] > 0 and d["lasers"] and d["duration_s"] > 0 and d["rate_hz"] > 0
