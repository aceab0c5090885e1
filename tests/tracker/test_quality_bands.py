"""Quality bands on a fixed simulated run (the shipped sample: hall, seed 2026, 20 s, kiss
odometry): a change that moves the pipeline's or the oracle's figures beyond the band is a
change of behaviour, to be measured on the benchmarks' seeds (benchmarks/bench_pipeline.py)
and the real recordings before the band moves. Figures of the one-process pipeline of issue 17
(identical to the byte to those before its clean-up)."""

from __future__ import annotations

import dataclasses

import pytest

from recordings import open_run
from tracker.app.pipeline import run_pipeline, sample_run_path
from tracker.app.settings import Config

#: (detector, association) -> {metric: (value, half-width of the band)}
BANDS = {
    ("qftr", "jpda"): {"mota": (0.4755, 0.015), "idf1": (0.5809, 0.03), "precision": (0.9767, 0.01),
                       "recall": (0.5429, 0.01), "motp_m": (0.1200, 0.005)},
    ("qftr", "gnn"): {"mota": (0.4771, 0.015), "recall": (0.5429, 0.01)},
    ("truth", "jpda"): {"mota": (0.8228, 0.015), "idf1": (0.6791, 0.03), "motp_m": (0.1127, 0.005)},
    ("truth", "gnn"): {"mota": (0.8517, 0.015)},
}


@pytest.mark.parametrize("detector, association", list(BANDS))
def test_the_sample_run_stays_in_its_band(tmp_path, detector, association):
    config = Config()
    config.pipeline = dataclasses.replace(config.pipeline, detector=detector)
    config.sections["tracker"] = dataclasses.replace(config.tracker, association=association)
    with open_run(sample_run_path()) as run:
        metrics = run_pipeline(run, tmp_path, config).metrics
    assert metrics["frames"] == 201
    for key, (value, band) in BANDS[detector, association].items():
        assert metrics[key] == pytest.approx(value, abs=band), key
