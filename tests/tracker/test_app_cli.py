"""``qftrack track / evaluate / plot``: the README's main command and the bad inputs of issue 8."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tracker.app.cli import main
from tracker.app.outputs import OUTPUT_FILES
from tracker.app.pipeline import sample_run_path


def test_sample_run_is_shipped():
    assert sample_run_path().is_file()


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    out = tmp_path_factory.mktemp("track")
    assert main(["track", "--out", str(out), "--max-frames", "40", "--plots", "--quiet"]) == 0
    return out


def test_track_on_the_sample_writes_every_output_and_plots(tracked):
    for name in OUTPUT_FILES + ("frame.png", "map.png", "metrics.png"):
        assert (tracked / name).is_file(), name
    metrics = json.loads((tracked / "metrics.json").read_text())
    assert metrics["frames"] == 40
    assert 0.0 <= metrics["precision"] <= 1.0 and metrics["motp_m"] < 0.5


def test_plot_and_evaluate_an_output_folder(tracked, tmp_path):
    png = tmp_path / "f.png"
    assert main(["plot", str(tracked), "--frame", "30", "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    target = tmp_path / "m.json"
    assert main(["evaluate", str(tracked), "--truth", str(sample_run_path()), "--json", str(target)]) == 0
    again = json.loads(target.read_text())
    first = json.loads((tracked / "metrics.json").read_text())
    assert again["mota"] == pytest.approx(first["mota"])
    assert again["last_frame"] == 39


def test_existing_results_are_refused_without_overwrite(tracked, capsys):
    assert main(["track", "--out", str(tracked), "--max-frames", "2", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already holds results" in err[0] and "--overwrite" in err[0]


def test_bad_inputs_are_one_line_and_exit_2(tmp_path, capsys):
    assert main(["track", str(tmp_path / "absent.bag"), "--out", str(tmp_path / "o")]) == 2
    assert "absent.bag" in capsys.readouterr().err
    bad = tmp_path / "rules.json"
    bad.write_text(json.dumps({"format_version": 99, "rules": []}))
    assert main(["track", "--rules", str(bad), "--out", str(tmp_path / "o2"), "--max-frames", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rules.json" in err[0] and "version" in err[0]
    assert main(["evaluate", str(tmp_path), "--truth", str(sample_run_path())]) == 2
    assert "poses.csv" in capsys.readouterr().err
    assert main(["track", "--detector", "truth", "--out", str(tmp_path / "o3"), str(bad)]) == 2


def test_installed_console_script_runs_the_main_command(tmp_path):
    exe = shutil.which("qftrack", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("the qftrack console script is not installed next to this Python")
    r = subprocess.run([exe, "track", "--out", str(tmp_path / "o"), "--max-frames", "15"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "15 frames of sample_hall.npz" in r.stdout
    assert (tmp_path / "o" / "tracks.csv").is_file()
