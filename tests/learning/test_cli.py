"""``qftrack examples``, ``learn`` and ``experiment`` end to end (small)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from detection.rules import load_rules
from learning.examples import load_examples, save_examples

from .synthetic import synthetic_examples

ROOT = Path(__file__).resolve().parents[2]


def main(argv):
    """Run ``qftrack ARGV`` in a fresh interpreter (the CLI imports every package: run it
    from the project root so that the tests/ folders cannot shadow them)."""
    proc = subprocess.run([sys.executable, "-m", "tracker.app.cli", *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    main.out, main.err = proc.stdout, proc.stderr
    return proc.returncode


@pytest.fixture(scope="module")
def syn(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "syn.npz"
    return str(save_examples(path, synthetic_examples(30, 20, 30, seed=12, frames=30)))


def test_learn_writes_a_rule_file_with_provenance_and_a_plot(syn, tmp_path):
    out = tmp_path / "rules.json"
    assert main(["learn", syn, "--method", "TAW+S", "--seed", "3", "--iterations", "4",
                 "--population", "20", "--out", str(out)]) == 0
    base = load_rules(out)
    assert len(base) >= 1 and base.weights == "W" and base.aggregation == "A"
    assert base.provenance["seed"] == 3 and "qftrack learn" in base.provenance["command"]
    assert (tmp_path / "rules.progress.png").stat().st_size > 1000
    assert "training %correct" in main.out
    # same seed, same rule base
    out2 = tmp_path / "rules2.json"
    main(["learn", syn, "--method", "TAW+S", "--seed", "3", "--iterations", "4",
          "--population", "20", "--out", str(out2), "--no-plot"])
    a, b = load_rules(out), load_rules(out2)
    np.testing.assert_array_equal(a.rules.gap, b.rules.gap)
    assert a.min_psi == 0.0
    # the inference threshold goes into the rule file; a bad one is refused in one line
    out3 = tmp_path / "rules3.json"
    assert main(["learn", syn, "--method", "TAW", "--seed", "3", "--iterations", "2",
                 "--population", "20", "--min-psi", "0.001", "--out", str(out3),
                 "--no-plot"]) == 0
    assert load_rules(out3).min_psi == 0.001
    # a learned threshold: stored in the rule file, at least the --min-psi floor
    out4 = tmp_path / "rules4.json"
    assert main(["learn", syn, "--method", "TAW", "--seed", "3", "--iterations", "2",
                 "--population", "20", "--learn-min-psi", "--min-psi", "1e-6", "--out",
                 str(out4), "--no-plot"]) == 0
    b4 = load_rules(out4)
    assert b4.min_psi >= 1e-6 and b4.provenance["config"]["learn_min_psi"] is True
    assert main(["learn", syn, "--min-psi", "-1", "--out", str(out3), "--no-plot"]) == 2
    assert "--min-psi -1.0: must be a number >= 0" in main.err
    # a [learning] w0 that differs from the example sets' summary window is refused
    toml = tmp_path / "w0.toml"
    toml.write_text("[learning]\nw0 = 1\n")
    assert main(["learn", syn, "--config", str(toml), "--out", str(out3), "--no-plot"]) == 2
    assert "made with w0 = 3" in main.err


def test_experiment_command(syn, tmp_path):
    d = tmp_path / "exp"
    assert main(["experiment", syn, "--folds", "2", "--runs", "1", "--methods", "TAW,UAN+S",
                 "--out", str(d), "--workers", "1", "--iterations", "2", "--population", "10",
                 "--no-progress"]) == 0
    lines = (d / "results.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["kind"] == "qftrack-experiment" and len(lines) == 1 + 4
    assert "| UAN + S |" in (d / "table.md").read_text()
    assert main(["experiment", syn, "--folds", "3", "--runs", "1", "--methods", "TAW",
                 "--out", str(d), "--workers", "1", "--no-progress"]) == 2
    assert "refusing to resume" in main.err


def test_examples_from_a_short_simulated_run(tmp_path):
    out = tmp_path / "office.npz"
    assert main(["examples", "sim:office:2:1.5", "--w0", "1", "--no-full-lags", "--out",
                 str(out)]) == 0
    ex = load_examples(out)
    assert ex.provenance["full_lags"] is False
    assert ex.provenance["w0"] == 1
    assert ex.n_ex > 0 and ex.class_counts()["so"] > 0
    assert ex.provenance["sources"][0]["kind"] == "sim"
    assert ex.batch.n_points.min() >= 3
    assert "qftrack examples" in ex.provenance["command"]
    # the default (--full-lags): only rows whose pattern has every lag (the first Λ frames
    # are left out)
    out2 = tmp_path / "office_full.npz"
    assert main(["examples", "sim:office:2:1.5", "--w0", "1", "--out", str(out2)]) == 0
    full = load_examples(out2)
    assert full.provenance["full_lags"] is True and 0 < full.n_ex < ex.n_ex
    lag_ok = ~np.all(np.isnan(full.batch.pnew), axis=(1, 3))
    assert lag_ok.all()
    assert not (~np.all(np.isnan(ex.batch.pnew), axis=(1, 3))).all()
    assert full.frame.min() >= full.batch.lags


def test_bad_input(tmp_path):
    assert main(["learn", str(tmp_path / "none.npz"), "--out", str(tmp_path / "r.json")]) == 2
    assert "cannot read example set" in main.err
    assert main(["examples", str(tmp_path / "none.bag"), "--out", str(tmp_path / "e.npz")]) == 2
    assert "no such run" in main.err
    assert main(["experiment", str(tmp_path / "none.npz"), "--methods", "QQQ",
                 "--out", str(tmp_path / "x")]) == 2
    assert "method 'QQQ'" in main.err
