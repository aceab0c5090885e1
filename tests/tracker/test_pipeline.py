"""The end-to-end pipeline: outputs written as produced, metrics, interruption, evaluation."""

from __future__ import annotations

import csv
import dataclasses
import json

import pytest

from recordings.simulate import simulate
from tracker.app.evaluation import METRIC_KEYS, evaluate_outputs
from detection import SEGMENT_COLUMNS
from tracker.app.outputs import OUTPUT_FILES, POSE_COLUMNS, TRACK_COLUMNS
from tracker.app.pipeline import PipelineError, run_pipeline
from tracker.app.settings import Config, load_config


def _config(**pipeline):
    c = Config()
    c.pipeline = dataclasses.replace(c.pipeline, **pipeline)
    return c


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def oracle_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("oracle")
    summary = run_pipeline(simulate("hall", seed=21, duration=6), out,
                           _config(detector="truth", odometry="truth"))
    return out, summary


def test_every_output_is_written_with_its_columns(oracle_out):
    out, summary = oracle_out
    for name in OUTPUT_FILES:
        assert (out / name).is_file(), name
    assert summary.frames == 61
    poses, segments, tracks = (_rows(out / n) for n in ("poses.csv", "segments.csv", "tracks.csv"))
    assert tuple(poses[0]) == POSE_COLUMNS and len(poses) == 61
    assert tuple(segments[0]) == SEGMENT_COLUMNS and len({r["frame"] for r in segments}) == 61
    assert tuple(tracks[0]) == TRACK_COLUMNS and tracks
    assert all(r["true_class"] in ("mp", "sp", "so", "") for r in segments)
    assert {r["true_class"] for r in segments} >= {"mp", "so"}
    metrics = json.loads((out / "metrics.json").read_text())
    for key in METRIC_KEYS:
        assert key in metrics, key
    assert metrics["frames"] == 61 and metrics["interrupted"] is False


def test_config_toml_records_the_configuration_and_reads_back(oracle_out):
    out, _ = oracle_out
    config = load_config(out / "config.toml")
    assert config.pipeline.detector == "truth" and config.pipeline.odometry == "truth"
    assert "# run: sim:hall" in (out / "config.toml").read_text()


def test_oracle_tracks_follow_the_simulated_people(oracle_out):
    _, summary = oracle_out
    m = summary.metrics
    assert m["motp_m"] < 0.3
    assert m["mota"] > 0.0
    assert m["state_accuracy"] > 0.8


def test_evaluate_reads_back_the_same_figures(oracle_out):
    out, summary = oracle_out
    again = evaluate_outputs(out, simulate("hall", seed=21, duration=6))
    for key in ("mota", "motp_m", "idf1", "id_switches", "state_accuracy"):
        assert again[key] == pytest.approx(summary.metrics[key], rel=1e-6, abs=1e-6), key
    assert again["first_frame"] == 0 and again["last_frame"] == 60


def test_a_sector_restricts_what_is_scored(oracle_out):
    out, summary = oracle_out
    narrow = evaluate_outputs(out, simulate("hall", seed=21, duration=6), sector=(-15.0, 15.0))
    assert narrow["objects"] < summary.metrics["objects"]


def test_refuses_an_output_folder_with_results_unless_overwrite(oracle_out, tmp_path):
    out, _ = oracle_out
    with pytest.raises(PipelineError, match="already holds results.*--overwrite"):
        run_pipeline(simulate("office", seed=1, duration=1), out, _config(detector="truth", odometry="truth"))


def test_interrupted_run_keeps_complete_readable_outputs(tmp_path):
    def stop(result):
        if result.frame.index == 7:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_pipeline(simulate("office", seed=2, duration=3), tmp_path,
                     _config(detector="truth", odometry="truth"), on_frame=stop)
    poses = _rows(tmp_path / "poses.csv")
    assert [int(r["frame"]) for r in poses] == list(range(8))
    segments = _rows(tmp_path / "segments.csv")
    assert max(int(r["frame"]) for r in segments) == 7
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["interrupted"] is True
    assert metrics["frames"] == 8 and metrics["scored_frames"] == 8


def test_qftr_detector_classifies_segments(tmp_path):
    summary = run_pipeline(simulate("office", seed=4, duration=3), tmp_path,
                           _config(detector="qftr", odometry="wheel"))
    segments = _rows(tmp_path / "segments.csv")
    assert {r["pred_class"] for r in segments} & {"mp", "sp"}
    assert summary.metrics["precision"] > 0.5


class _WithGap:
    """A simulated run whose frame ``at`` carries the reader's ``gap`` flag."""

    def __init__(self, run, at):
        self.run, self.at = run, at
        self.path, self.info = run.path, run.info

    def __iter__(self):
        for frame in self.run:
            yield dataclasses.replace(frame, flags=frame.flags + ("gap",)) if frame.index == self.at else frame


def test_a_gap_in_the_recording_starts_over(tmp_path):
    run = _WithGap(simulate("office", seed=6, duration=3), at=15)
    run_pipeline(run, tmp_path, _config(detector="truth", odometry="truth"))
    tracks = _rows(tmp_path / "tracks.csv")
    before = {r["track"] for r in tracks if int(r["frame"]) == 14}
    after = {r["track"] for r in tracks if int(r["frame"]) == 15}
    assert before, "tracks exist before the gap"
    assert not before & after, "no track survives the gap (ids are never reused)"


def test_evaluate_labels_segments_as_the_detector_does(oracle_out):
    out, summary = oracle_out
    again = evaluate_outputs(out, simulate("hall", seed=21, duration=6))
    assert again["detection"]["n_ex"] == summary.metrics["detection"]["n_ex"]
    assert again["detection"]["confusion_so_mp_sp"] == summary.metrics["detection"]["confusion_so_mp_sp"]
