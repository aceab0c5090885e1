"""``qftrack info RUN [--json]``."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from recordings.cli import register
from recordings.errors import RecordingError
from recordings.model import Frame, LaserScan
from recordings.readers import write_run

ROOT = Path(__file__).resolve().parents[2]


def run_info(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="qftrack")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def make_run(path: Path, n: int = 11, odometry: bool = True) -> Path:
    sc = LaserScan(stamp=0.0, ranges=np.full(720, 3.0), angle_min=-math.pi,
                   angle_increment=math.pi / 360, range_min=0.1, range_max=30.0, frame_id="laser",
                   topic="/scan")
    frames = [Frame(i, 0.1 * i, (sc,), odometry=(0.0, 0.0, 0.0) if odometry else None)
              for i in range(n)]
    write_run(path, frames)
    return path


def test_info_json_keys(tmp_path, capsys):
    path = make_run(tmp_path / "r.npz")
    assert run_info(["info", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {"frames", "duration_s", "rate_hz", "lasers", "has_odometry", "has_truth"} <= set(d)
    assert d["frames"] == 11 and d["duration_s"] == pytest.approx(1.0)
    assert d["rate_hz"] == pytest.approx(10.0)
    assert d["lasers"] == [{"topic": "/scan", "frame": "laser", "beams": 720, "fov_deg": 360.0}]
    assert d["has_odometry"] is True and d["has_truth"] is False


def test_info_text_and_count(tmp_path, capsys):
    path = make_run(tmp_path / "r.bag", odometry=False)
    assert run_info(["info", str(path), "--count"]) == 0
    out = capsys.readouterr().out
    assert "frames     11" in out and "720 beams, 360.0 deg" in out
    assert "odometry   no" in out and "rate       10.00 Hz" in out


def test_info_bad_input_raises(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        run_info(["info", str(tmp_path / "missing.npz")])


@pytest.mark.parametrize("content", [b"", b"garbage", b"#ROSBAG V2.0\n\x00\x01\x02"])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, content):
    path = tmp_path / "bad.bag"
    path.write_bytes(content)
    out = subprocess.run([sys.executable, "-m", "tracker.app.cli", "info", str(path)], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qftrack: error: ") and "bad.bag" in lines[0]
    assert "Traceback" not in out.stderr


def test_cli_info_json_end_to_end(tmp_path):
    path = make_run(tmp_path / "r2")
    out = subprocess.run([sys.executable, "-m", "tracker.app.cli", "info", "--json", str(path)],
                         cwd=ROOT, capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert d["format"] == "ros2" and d["frames"] == 11
