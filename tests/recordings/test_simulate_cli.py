"""``qftrack simulate --out`` for npz, ROS1 bag and ROS2 bag folders: written runs read back."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest

from recordings.errors import QftrackError
from recordings.readers import open_run  # (under pytest, tests/recordings/ shadows the package root)
from recordings.simulate import cli, simulate


def main(argv: list[str]) -> int:
    """``qftrack`` with only the simulate command, handling errors as ``tracker.cli.main`` does.

    (``tracker.cli`` itself cannot be imported in-process here: under pytest the folder
    ``tests/tracker/`` shadows the ``tracker`` package root.)
    """
    parser = argparse.ArgumentParser(prog="qftrack")
    cli.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except QftrackError as exc:
        print(f"qftrack: error: {exc}", file=sys.stderr)
        return 2


def _same(sim_frames, read_frames) -> None:
    assert len(sim_frames) == len(read_frames)
    for a, b in zip(sim_frames, read_frames):
        assert a.index == b.index and a.stamp == b.stamp
        assert len(a.scans) == len(b.scans)
        for sa, sb in zip(a.scans, b.scans):
            assert np.array_equal(sa.ranges, sb.ranges, equal_nan=True)
            assert (sa.angle_min, sa.angle_increment, sa.range_min, sa.range_max, sa.frame_id) == \
                   (sb.angle_min, sb.angle_increment, sb.range_min, sb.range_max, sb.frame_id)
            assert np.allclose(sa.mount, sb.mount, atol=1e-12)
        assert np.allclose(a.odometry, b.odometry, atol=1e-12)
        assert b.truth is not None and b.truth.frame == "world"
        assert a.truth.legs == b.truth.legs
        assert a.truth.persons == b.truth.persons
        assert np.allclose(a.truth.robot_pose, b.truth.robot_pose, atol=1e-12)
        for x, y in zip(a.truth.beam_class, b.truth.beam_class):
            assert np.array_equal(x, y)
        for x, y in zip(a.truth.beam_object, b.truth.beam_object):
            assert np.array_equal(x, y)


@pytest.mark.parametrize("name, extra", [
    ("run.npz", []),
    ("run.bag", ["--lasers", "dual"]),
    ("run_ros2", []),
])
def test_simulate_writes_a_run_that_reads_back_identical(tmp_path, capsys, name, extra):
    out = tmp_path / name
    argv = ["simulate", "--scenario", "hall", "--seed", "3", "--duration", "0.6", "--out", str(out),
            "--quiet", "--static", "1"] + extra
    assert main(argv) == 0
    assert "wrote 7 frames" in capsys.readouterr().out
    sim = simulate("hall", seed=3, duration=0.6, n_static=1, lasers="dual" if extra else "360")
    with open_run(out) as run:
        frames = list(run)
        assert run.info.has_truth and run.info.has_odometry
    _same(list(sim), frames)


def test_simulate_options_reach_the_simulator(tmp_path, capsys):
    out = tmp_path / "o.npz"
    assert main(["simulate", "--scenario", "office", "--duration", "0.3", "--out", str(out), "--quiet",
                 "--groups", "2,1", "--static", "2", "--leg-radius", "0.06,0.07",
                 "--set", "odom_rot_bias=0.03", "--range-noise", "0"]) == 0
    with open_run(out) as run:
        f = next(iter(run))
    assert len(f.truth.persons) == 5
    assert all(0.06 <= l.radius <= 0.07 for l in f.truth.legs)
    # an existing output is not overwritten without --overwrite
    assert main(["simulate", "--scenario", "office", "--duration", "0.3", "--out", str(out), "--quiet"]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["simulate", "--scenario", "office", "--duration", "0.3", "--out", str(out), "--quiet",
                 "--overwrite"]) == 0


def test_simulate_bad_options_are_one_line_errors(tmp_path, capsys):
    out = tmp_path / "x.npz"
    assert main(["simulate", "--scenario", "office", "--out", str(out), "--dropouts", "2"]) == 2
    err = capsys.readouterr().err
    assert "qftrack: error:" in err and "dropout_prob" in err and "Traceback" not in err
    assert main(["simulate", "--scenario", "office", "--out", str(out), "--set", "wings=2"]) == 2
    assert "unknown simulation parameter" in capsys.readouterr().err
    assert main(["simulate", "--scenario", "office"]) == 2
    assert "needs --scenario and --out" in capsys.readouterr().err
    assert not out.exists()


def test_the_qftrack_command_runs_simulate(tmp_path):
    out = tmp_path / "c.npz"
    ok = subprocess.run([sys.executable, "-m", "tracker.app.cli", "simulate", "--scenario", "corridor",
                         "--duration", "0.2", "--out", str(out), "--quiet"], cwd=tmp_path,
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert "wrote 3 frames" in ok.stdout and out.exists()
    bad = subprocess.run([sys.executable, "-m", "tracker.app.cli", "simulate", "--scenario", "corridor",
                          "--out", str(tmp_path / "d.npz"), "--rate", "-5"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.strip().startswith("qftrack: error:") and "rate_hz" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_simulate_list(capsys):
    assert main(["simulate", "--list", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert set(table) == {"office", "hall", "corridor"}
    assert table["hall"]["params"]["duration"] == 60.0
    assert table["office"]["params"]["n_static"] == 7
