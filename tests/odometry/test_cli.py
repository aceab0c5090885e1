"""``qftrack odometry``: outputs, metrics keys, and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from recordings import write_run
from recordings.simulate import simulate
from tracker.app.cli import main


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("odo") / "hall.npz"
    write_run(path, simulate("hall", seed=2, duration=4.0))
    return path


def test_cli_writes_poses_and_metrics(sim_run, tmp_path, capsys):
    frames = list(simulate("hall", seed=2, duration=4.0))
    stamps = [f.stamp for f in frames]
    rel = tmp_path / "sim.relations"
    # two relations from the truth: scored near zero in truth mode
    lines = []
    for a, b in ((0, 10), (5, 30)):
        from odometry import Pose2D
        d = Pose2D(*frames[a].truth.robot_pose).between(frames[b].truth.robot_pose)
        lines.append(f"{stamps[a]:.6f} {stamps[b]:.6f} {d.x} {d.y} 0 0 0 {d.theta}")
    rel.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["odometry", str(sim_run), "--mode", "truth", "--relations", str(rel),
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "odometry_metrics.json").read_text())
    for key in ("relations_local", "relations_all"):
        assert set(metrics[key]) == {"trans_mean_m", "rot_mean_deg", "count"}
        assert metrics[key]["count"] == 2
        assert metrics[key]["trans_mean_m"] < 1e-5
    assert metrics["ate_m"] < 1e-5 and metrics["rpe_trans_m"] < 1e-5 and metrics["rpe_rot_deg"] < 1e-3
    rows = (out / "poses.csv").read_text().splitlines()
    assert rows[0] == "stamp,x,y,theta,flags"
    assert len(rows) == len(frames) + 1
    assert rows[1].endswith(",first_frame")
    assert "ate_m" in capsys.readouterr().out

    out2 = tmp_path / "kiss"
    assert main(["odometry", str(sim_run), "--out", str(out2)]) == 0
    m2 = json.loads((out2 / "odometry_metrics.json").read_text())
    assert m2["mode"] == "kiss" and "relations_local" not in m2
    assert 0 < m2["ate_m"] < 0.2
    data = np.genfromtxt(out2 / "poses.csv", delimiter=",", skip_header=1, usecols=(0, 1, 2, 3))
    assert data.shape == (len(frames), 4) and np.isfinite(data).all()


def test_cli_relations_matching_no_scan(sim_run, tmp_path, capsys):
    rel = tmp_path / "far.relations"
    rel.write_text("1000.0 1001.0 1 0 0 0 0 0\n2000.0 2001.0 1 0 0 0 0 0\n")
    assert main(["odometry", str(sim_run), "--mode", "wheel", "--relations", str(rel),
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "qftrack: error:" in err and "0 of 2 relations matched" in err


def test_cli_bad_config_and_missing_run(sim_run, tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[odometry]\nvoxel_size = -1\n")
    assert main(["odometry", str(sim_run), "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "field 'voxel_size'" in capsys.readouterr().err
    assert main(["odometry", str(tmp_path / "nope.bag"), "--out", str(tmp_path / "o")]) == 2
    assert "qftrack: error:" in capsys.readouterr().err
