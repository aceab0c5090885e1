"""``qftrack detect``: segments.csv as documented, plots, classifier columns, bad input."""

from __future__ import annotations

import csv
import json

import pytest

from detection import SEGMENT_COLUMNS
from tracker.app.cli import main


@pytest.fixture(scope="module")
def office_run(tmp_path_factory):
    from recordings import write_run
    from recordings.simulate import simulate
    path = tmp_path_factory.mktemp("runs") / "office.npz"
    write_run(path, simulate("office", seed=3, duration=2.0))
    return path


def _read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_detect_writes_segments_csv_and_plot(office_run, tmp_path, capsys):
    out = tmp_path / "det"
    rc = main(["detect", str(office_run), "--odometry", "truth", "--out", str(out),
               "--rules", "none", "--plot-frame", "12", "--no-progress"])
    assert rc == 0
    rows = _read(out / "segments.csv")
    assert list(rows[0].keys()) == list(SEGMENT_COLUMNS)
    assert b"\r" not in (out / "segments.csv").read_bytes()  # lines end with \n
    frames = sorted({int(r["frame"]) for r in rows})
    assert frames == list(range(21))  # 2 s at 10 Hz
    assert {r["true_class"] for r in rows} <= {"mp", "sp", "so"} and "mp" in {r["true_class"] for r in rows}
    assert all(r["pred_class"] == "" and r["dof"] == "" for r in rows)
    first = [r for r in rows if r["frame"] == "0"]
    assert all(r["average_pnew"] == "" for r in first)  # no past grid yet
    later = [r for r in rows if int(r["frame"]) >= 5 and r["candidate"] == "1"]
    assert later and all(0.0 <= float(r["average_pnew"]) <= 1.0 for r in later)
    assert all(1 <= int(r["t_pnew"]) <= 10 for r in later)
    mp = [float(r["average_pnew"]) for r in later if r["true_class"] == "mp"]
    sp = [float(r["average_pnew"]) for r in later if r["true_class"] == "sp"]
    assert mp and sp and sum(mp) / len(mp) > 2 * sum(sp) / len(sp)
    assert (out / "frame_12.png").stat().st_size > 10_000
    meta = json.loads((out / "detect.json").read_text())
    assert meta["odometry"] == "truth" and meta["config"]["cell_size"] == 0.05
    assert "21 frames" in capsys.readouterr().out


def test_detect_with_the_default_rule_base_fills_pred_class(office_run, tmp_path):
    pytest.importorskip("detection.rules")
    from detection.rules import default_rules_path
    if not default_rules_path().is_file():
        pytest.skip("no rule base shipped yet")
    out = tmp_path / "det"
    assert main(["detect", str(office_run), "--odometry", "truth", "--out", str(out),
                 "--max-frames", "6", "--no-progress"]) == 0
    rows = _read(out / "segments.csv")
    cand = [r for r in rows if r["candidate"] == "1"]
    assert cand and {r["pred_class"] for r in cand} <= {"mp", "sp", "so"}
    assert all(r["pred_class"] == "" for r in rows if r["candidate"] == "0")
    assert all(0.0 <= float(r["dof"]) <= 1.0 for r in cand if r["dof"] != "")
    assert sorted({int(r["frame"]) for r in rows}) == list(range(6))


def test_bad_input(office_run, tmp_path, capsys):
    out = tmp_path / "det"
    assert main(["detect", str(office_run), "--odometry", "truth", "--out", str(out),
                 "--rules", "none", "--max-frames", "2", "--no-progress"]) == 0
    assert main(["detect", str(office_run), "--odometry", "truth", "--out", str(out),
                 "--rules", "none", "--no-progress"]) == 2
    assert "exists (use --overwrite)" in capsys.readouterr().err
    assert main(["detect", str(office_run), "--odometry", "truth", "--out", str(out),
                 "--rules", "none", "--overwrite", "--plot-frame", "999", "--no-progress"]) == 2
    assert "--plot-frame 999: no such frame" in capsys.readouterr().err
    assert main(["detect", str(office_run), "--out", str(tmp_path / "x"), "--rules",
                 str(tmp_path / "missing.json"), "--no-progress"]) == 2
    assert "missing.json" in capsys.readouterr().err
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[detection]\ncell_size = -1\n")
    assert main(["detect", str(office_run), "--out", str(tmp_path / "y"), "--config", str(cfg),
                 "--no-progress"]) == 2
    assert "field 'cell_size'" in capsys.readouterr().err


def test_load_classifier_default_none_mismatch_and_missing(tmp_path):
    import json

    from detection import DetectionConfig, load_classifier
    from detection.errors import DetectionError, RuleFileError
    from detection.rules import default_rules_path

    cfg = DetectionConfig()
    assert load_classifier("none", cfg) == (None, None)
    clf, used = load_classifier(None, cfg)
    assert used == str(default_rules_path()) and len(clf.rule_arrays) > 0
    data = json.loads(default_rules_path().read_text())
    data["lags"] = cfg.lags + 1
    path = tmp_path / "rules.json"
    path.write_text(json.dumps(data))
    with pytest.raises(DetectionError, match=r"rules.json: field 'lags': the rule base expects"):
        load_classifier(str(path), cfg)
    path.unlink()
    with pytest.raises(RuleFileError, match="rules.json: no such rule file"):
        load_classifier(str(path), cfg)
