"""``qftrack track`` / ``qftrack evaluate`` end to end on the real recordings of ../shared/data.

Skipped when the data folder is absent. Short runs (``--max-frames``) by default; whole
recordings are ``slow``. Each run goes through the CLI entry point :func:`tracker.app.cli.main`
(the exit code the user sees) into a temporary folder.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import DATA, data_file
from tracker.app.cli import main
from tracker.app.evaluation import METRIC_KEYS
from detection import SEGMENT_COLUMNS
from tracker.app.outputs import POSE_COLUMNS, TRACK_COLUMNS

POSITIVE = "leg_tracker/positive_1_extracted.bag"
CSV_OUTPUTS = {"poses.csv": POSE_COLUMNS, "segments.csv": SEGMENT_COLUMNS, "tracks.csv": TRACK_COLUMNS}


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _track(run: Path, out: Path, *extra: str) -> int:
    return main(["track", str(run), "--out", str(out), "--quiet", *extra])


def _check_outputs(out: Path, frames: int, truth: bool) -> dict[str, list[dict[str, str]]]:
    """Every output is there with its columns; one pose row per frame, in order."""
    rows = {}
    for name, columns in CSV_OUTPUTS.items():
        with open(out / name, newline="") as f:
            header = next(csv.reader(f))
        assert tuple(header) == columns, name
        rows[name] = _rows(out / name)
    assert (out / "config.toml").is_file()
    assert [int(r["frame"]) for r in rows["poses.csv"]] == list(range(frames))
    poses = np.array([[float(r[k]) for k in ("x", "y", "theta")] for r in rows["poses.csv"]])
    assert np.isfinite(poses).all()
    assert {int(r["frame"]) for r in rows["segments.csv"]} <= set(range(frames))
    assert len({int(r["frame"]) for r in rows["segments.csv"]}) >= frames // 2
    assert (out / "metrics.json").is_file() == truth
    return rows


def test_positive_bag_short_run_writes_every_output_and_plots(tmp_path):
    bag = data_file(POSITIVE)
    out = tmp_path / "pos"
    assert _track(bag, out, "--max-frames", "25", "--plots") == 0
    rows = _check_outputs(out, 25, truth=True)
    metrics = json.loads((out / "metrics.json").read_text())
    for key in METRIC_KEYS:
        assert key in metrics, key
    assert metrics["frames"] == 25 and metrics["scored_frames"] == 25
    # the laser does not move: the robot stays at the origin (no odometry, a static scene)
    poses = np.array([[float(r["x"]), float(r["y"])] for r in rows["poses.csv"]])
    assert np.abs(poses).max() < 0.1
    # labelled legs make segments of a person class
    assert {r["true_class"] for r in rows["segments.csv"]} >= {"so"}
    assert any(r["true_class"] in ("mp", "sp") for r in rows["segments.csv"])
    for png in ("frame.png", "map.png"):
        assert (out / png).stat().st_size > 10_000, png


def test_positive_bag_sector_evaluation(tmp_path):
    """``qftrack evaluate --sector -15 15`` (the labelled arc) against the whole field of view."""
    bag = data_file(POSITIVE)
    out = tmp_path / "pos"
    n = 60
    assert _track(bag, out, "--max-frames", str(n)) == 0
    scores = {}
    for name, extra in (("whole", []), ("sector", ["--sector", "-15", "15"])):
        target = tmp_path / f"{name}.json"
        assert main(["evaluate", str(out), "--truth", str(bag), "--json", str(target), *extra]) == 0
        scores[name] = json.loads(target.read_text())
    whole, sector = scores["whole"], scores["sector"]
    for m in (whole, sector):
        assert m["scored_frames"] == n and m["first_frame"] == 0 and m["last_frame"] == n - 1
    # without a sector, evaluate re-scores the tracks exactly as the streaming evaluator did
    streamed = json.loads((out / "metrics.json").read_text())
    for key in ("mota", "idf1", "id_switches", "misses", "false_positives"):
        assert whole[key] == streamed[key], key
    # every label lies in the arc: restricting to it keeps (almost) every true leg segment and
    # drops only unlabelled segments, so the leg precision can only rise
    d_s, d_w = sector["detection"], whole["detection"]
    assert d_w["n_ex"] > 0 and d_s["n_ex"] >= 0.9 * d_w["n_ex"]
    assert sum(map(sum, d_s["confusion_so_mp_sp"])) < sum(map(sum, d_w["confusion_so_mp_sp"]))
    assert sector["precision"] >= whole["precision"] - 0.02
    assert sector["misses"] <= whole["misses"] and sector["false_positives"] <= whole["false_positives"]


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose b expressed in the frame of pose a (both (x, y, theta))."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], math.tau)])


def test_slam_bag_short_run_follows_the_wheel_odometry(tmp_path):
    """fr079 drives ~4.7 m and turns in its first 60 frames: the registered trajectory (KISS
    with the wheel guess) ends near where the wheel odometry does (both within a few % over
    13 s; the README's local error of either is ~0.06 m per relation)."""
    bag = data_file("slam/fr079.sort.bag")
    out = tmp_path / "fr079"
    n = 60
    assert _track(bag, out, "--max-frames", str(n)) == 0
    rows = _check_outputs(out, n, truth=False)
    from recordings import open_run

    with open_run(bag) as run:
        odom = np.array([f.odometry for _, f in zip(range(n), run)], dtype=np.float64)
    est = np.array([[float(r["x"]), float(r["y"]), float(r["theta"])] for r in rows["poses.csv"]])
    assert np.abs(est[0]).max() < 1e-9  # the world frame is the first frame's robot pose
    wheel = _relative(odom[0], odom[-1])
    laser = _relative(est[0], est[-1])
    travelled = float(np.hypot(wheel[0], wheel[1]))
    assert travelled > 2.0
    assert np.hypot(*(laser[:2] - wheel[:2])) < 0.15 * travelled
    assert abs(math.remainder(laser[2] - wheel[2], math.tau)) < math.radians(10)


def test_carmen_log_short_run(tmp_path):
    log = data_file("slam/mit-csail.clf")
    out = tmp_path / "mit"
    assert _track(log, out, "--max-frames", "30") == 0
    _check_outputs(out, 30, truth=False)


def test_three_laser_negative_bag_short_run(tmp_path):
    bag = data_file("leg_tracker/negative_2.bag")
    out = tmp_path / "neg"
    assert _track(bag, out, "--max-frames", "20") == 0
    rows = _check_outputs(out, 20, truth=False)
    # three lasers merged into one scan: segments index beams of the merged scan (3 × 768)
    assert max(int(r["last_beam"]) for r in rows["segments.csv"]) >= 768


def test_bad_bag_is_one_line_error(tmp_path, capsys):
    data_file(POSITIVE)
    bad = tmp_path / "broken.bag"
    bad.write_bytes((DATA / POSITIVE).read_bytes()[:5000])
    assert _track(bad, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("qftrack: error: ") and "broken.bag" in err[0]


# -- whole recordings (slow) -------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", ["positive_1", "positive_2", "positive_3", "positive_4",
                                  "positive_6", "positive_7"])
def test_positive_bags_whole(tmp_path, name):
    bag = data_file(f"leg_tracker/{name}_extracted.bag")
    out = tmp_path / name
    assert _track(bag, out, "--plots") == 0
    from recordings import open_run

    with open_run(bag) as run:
        frames = run.info.frames
    _check_outputs(out, frames, truth=True)
    target = tmp_path / "sector.json"
    assert main(["evaluate", str(out), "--truth", str(bag), "--sector", "-15", "15",
                 "--json", str(target)]) == 0
    sector = json.loads(target.read_text())
    # the person in front of the robot is found: most leg segments the classifier calls legs
    # inside the labelled arc are labelled legs
    assert sector["precision"] > 0.6 and sector["recall"] > 0.2


@pytest.mark.slow
@pytest.mark.parametrize("relative", ["leg_tracker/demo_stationary_simple_environment.bag",
                                      "leg_tracker/negative_2.bag", "slam/mit-csail.clf",
                                      "slam/fr079.sort.bag", "slam/intel.sort.bag"])
def test_unlabelled_recordings_whole(tmp_path, relative):
    path = data_file(relative)
    out = tmp_path / "out"
    assert _track(path, out, "--plots") == 0
    from recordings import open_run

    with open_run(path) as run:
        frames = run.info.frames
    _check_outputs(out, frames, truth=False)
    assert (out / "map.png").is_file()
