"""``qftrack track RUN... --out DIR --jobs N``: a folder per run, summary.csv, resuming, and no
worker left behind when the main process is killed."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import tracker
from recordings import write_run
from recordings.simulate import simulate
from tracker.app.batch import SUMMARY_COLUMNS, run_folders
from tracker.app.cli import main

ROOT = Path(tracker.__file__).parents[1]  # (the tree these tests import)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    (d / "b").mkdir()
    paths = [d / "office.npz", d / "hall.npz", d / "b" / "hall.npz"]
    for p, (scenario, seed) in zip(paths, [("office", 1), ("hall", 2), ("hall", 3)]):
        write_run(p, simulate(scenario, seed=seed, duration=2))
    return [str(p) for p in paths]


def _summary(out: Path) -> list[dict]:
    with open(out / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_folder_names_come_from_the_file_names_made_unique():
    assert run_folders(["a/hall.npz", "b/hall.npz", "c/office.bag", "hall"]) == \
        ["hall", "hall-2", "office", "hall-3"]


def test_many_runs_on_two_processes_then_resume(runs, tmp_path, capsys):
    out = tmp_path / "batch"
    assert main(["track", *runs, "--out", str(out), "--jobs", "2", "--detector", "truth",
                 "--odometry", "truth", "--quiet"]) == 0
    rows = _summary(out)
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    assert sorted(r["folder"] for r in rows) == ["hall", "hall-2", "office"]
    for r in rows:
        assert r["status"] == "ok" and int(r["frames"]) == 21
        assert 0.0 < float(r["mota"]) <= 1.0 and float(r["seconds"]) > 0
        assert (out / r["folder"] / "tracks.csv").is_file()
        assert (out / r["folder"] / "metrics.json").is_file()
    assert "3 run(s) tracked" in capsys.readouterr().out
    # again: nothing to do; a folder that lost an output is redone, alone
    assert main(["track", *runs, "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    assert "0 run(s) tracked, 0 failed, 3 already done" in capsys.readouterr().out
    (out / "hall-2" / "tracks.csv").unlink()
    assert main(["track", *runs, "--out", str(out), "--detector", "truth", "--odometry", "truth",
                 "--quiet"]) == 0
    rows = _summary(out)
    assert [r["folder"] for r in rows].count("hall-2") == 2 and len(rows) == 4
    assert (out / "hall-2" / "tracks.csv").is_file()


def test_a_bad_run_is_its_row_and_the_others_go_on(runs, tmp_path, capsys):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a run")
    out = tmp_path / "batch"
    assert main(["track", runs[0], str(bad), "--out", str(out), "--detector", "truth",
                 "--odometry", "truth", "--quiet"]) == 2
    rows = {r["folder"]: r for r in _summary(out)}
    assert rows["office"]["status"] == "ok"
    assert rows["broken"]["status"].startswith("error: ") and "broken.npz" in rows["broken"]["status"]


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.fixture(scope="module")
def long_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("long")
    write_run(d / "r0.npz", simulate("hall", seed=40, duration=120))  # ≈ 8 s a run
    for k in (1, 2):
        os.link(d / "r0.npz", d / f"r{k}.npz")
    return [d / f"r{k}.npz" for k in range(3)]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_no_worker_survives_the_main_process(long_runs, tmp_path, sig):
    paths = long_runs
    out = tmp_path / "batch"
    log = open(tmp_path / "stderr", "w+")
    proc = subprocess.Popen([sys.executable, "-m", "tracker.app.cli", "track", *map(str, paths),
                             "--out", str(out), "--jobs", "2", "--odometry", "wheel", "--quiet"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=log)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # both workers are tracking
            kids = _children(proc.pid)
            started = [p for p in out.glob("*/poses.csv") if p.stat().st_size > 200]
            if len(kids) >= 2 and len(started) >= 2:
                break
            assert proc.poll() is None, (tmp_path / "stderr").read_text()
            time.sleep(0.2)
        else:
            pytest.fail("the workers did not start")
        proc.send_signal(sig)
        rc = proc.wait(timeout=60)
        time.sleep(5)
        assert not [k for k in kids if _alive(k)], "a worker outlived the main process"
    finally:
        if proc.poll() is None:
            proc.kill()
    if sig == signal.SIGTERM:  # the clean exit of Ctrl-C, with its own code
        assert rc == 143, (tmp_path / "stderr").read_text()
        rows = _summary(out)  # readable; no run was complete yet
        assert all(r["status"] == "ok" for r in rows)
        for p in out.glob("*/poses.csv"):
            assert p.read_text().endswith("\n")


def test_runs_sent_to_a_dask_cluster_give_the_local_rows(runs, tmp_path):
    from dask.distributed import LocalCluster

    args = ["--detector", "truth", "--odometry", "truth", "--quiet"]
    assert main(["track", *runs[:2], "--out", str(tmp_path / "local"), *args]) == 0
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        assert main(["track", *runs[:2], "--out", str(tmp_path / "dask"),
                     "--scheduler", cluster.scheduler_address, *args]) == 0
    local = {r["folder"]: r for r in _summary(tmp_path / "local")}
    dask = {r["folder"]: r for r in _summary(tmp_path / "dask")}
    assert local.keys() == dask.keys() == {"office", "hall"}
    for k in local:
        assert (local[k]["mota"], local[k]["frames"]) == (dask[k]["mota"], dask[k]["frames"])
        assert (tmp_path / "dask" / k / "tracks.csv").read_text() == \
            (tmp_path / "local" / k / "tracks.csv").read_text()
