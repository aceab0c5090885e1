"""Experiments: tasks, results.jsonl, resume, refusal, pool and Dask backends, tables."""

import json

import numpy as np
import pytest

from learning.config import LearningConfig
from learning.errors import LearningError
from learning.examples import save_examples
from learning.experiment import (ExperimentSpec, expand_methods, read_results, run_experiment,
                                 summarize)

from .synthetic import synthetic_examples

CFG = LearningConfig(max_iterations=3, population=12)


@pytest.fixture(scope="module")
def example_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("ex") / "syn.npz"
    return str(save_examples(path, synthetic_examples(30, 20, 30, seed=11, frames=30)))


def _spec(example_file, **kw):
    args = dict(folds=3, runs=2, methods=expand_methods("TAW,TAW+S,UMN"), seed=1, config=CFG)
    args.update(kw)
    return ExperimentSpec((example_file,), **args)


def _strip(records):
    return sorted((json.dumps({k: v for k, v in r.items() if "seconds" not in k}, sort_keys=True)
                   for r in records))


def test_run_writes_results_and_tables(example_file, tmp_path):
    recs = run_experiment(_spec(example_file), tmp_path, progress=False)
    assert len(recs) == 3 * 3 * 2
    header, lines = read_results(tmp_path / "results.jsonl")
    assert header["signature"]["folds"] == 3 and len(lines) == 18
    for r in recs:
        assert 0 <= r["test"]["n_ex"] and r["train"]["n_rules"] >= 1
        assert r["train"]["correct"] == pytest.approx(
            100 * (1 - (r["train"]["fp"] + r["train"]["fn"]) / r["train"]["n_ex"]))
    md = (tmp_path / "table.md").read_text()
    assert "| TAW + S |" in md and "| UMN |" in md
    csv = (tmp_path / "table.csv").read_text().splitlines()
    assert csv[0].startswith("method,tasks,#R mean") and len(csv) == 4
    rows = summarize(recs)
    taw = next(r for r in rows if r["method"] == "TAW")
    vals = np.array([r["test"]["correct"] for r in recs if r["method"] == "TAW"])
    assert taw["test %correct"][0] == pytest.approx(vals.mean())
    # TAW and TAW+S come from the same GA run: +S never has more rules
    by = {(r["method"], r["fold"], r["run"]): r for r in recs}
    for f in range(3):
        for k in range(2):
            assert by[("TAW+S", f, k)]["train"]["n_rules"] <= by[("TAW", f, k)]["train"]["n_rules"]


def test_resume_after_interruption_redoes_nothing(example_file, tmp_path):
    spec = _spec(example_file)
    seen = []

    def stop_after_two(task, recs):
        seen.append(task)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_experiment(spec, tmp_path, progress=False, on_task=stop_after_two)
    _, first = read_results(tmp_path / "results.jsonl")
    assert len(first) == 2 + 2  # T tasks carry TAW and TAW+S: 2 records each
    # a torn last line (killed mid-write) is cut off on resume
    with open(tmp_path / "results.jsonl", "a") as fh:
        fh.write('{"method": "TAW", "fo')
    again = []
    recs = run_experiment(spec, tmp_path, progress=False, on_task=lambda t, r: again.append(t))
    assert len(again) == 2 * 3 * 2 - 2  # every task but the two finished ones
    assert not set(again) & set(seen)
    assert len(recs) == 18
    _, lines = read_results(tmp_path / "results.jsonl")
    assert len(lines) == 18 and lines[:4] == first
    # a third run has nothing left to do
    none = []
    run_experiment(spec, tmp_path, progress=False, on_task=lambda t, r: none.append(t))
    assert none == []
    # same records as an uninterrupted run
    fresh = run_experiment(spec, tmp_path / "fresh", progress=False)
    assert _strip(fresh) == _strip(lines)


def test_refuses_results_from_another_configuration(example_file, tmp_path):
    run_experiment(_spec(example_file, runs=1, methods=("TAW",)), tmp_path, progress=False)
    with pytest.raises(LearningError, match=r"different configuration.*max_iterations: 3 in the file, 4 now"):
        run_experiment(_spec(example_file, runs=1, methods=("TAW",),
                             config=CFG.replace(max_iterations=4)), tmp_path, progress=False)
    with pytest.raises(LearningError, match="different configuration.*folds"):
        run_experiment(_spec(example_file, runs=1, folds=4, methods=("TAW",)), tmp_path,
                       progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "results.jsonl").write_text('{"kind": "something"}\n')
    with pytest.raises(LearningError, match="not a qftrack experiment results file"):
        run_experiment(_spec(example_file, runs=1), tmp_path / "other", progress=False)


def test_more_runs_or_methods_extend_a_results_file(example_file, tmp_path):
    run_experiment(_spec(example_file, runs=1, methods=("TAW",)), tmp_path, progress=False)
    ran = []
    recs = run_experiment(_spec(example_file, runs=2, methods=("TAW", "TAW+S")), tmp_path,
                          progress=False, on_task=lambda t, r: ran.append(t))
    # run 0 needs TAW+S only, run 1 both methods: one task per fold and run, none for TAW run 0
    assert sorted((t.fold, t.run, t.methods) for t in ran) == sorted(
        [(f, 0, ("TAW+S",)) for f in range(3)] + [(f, 1, ("TAW", "TAW+S")) for f in range(3)])
    assert len(recs) == 12
    # fewer runs select a subset, and compute nothing
    again = []
    sub = run_experiment(_spec(example_file, runs=1, methods=("TAW",)), tmp_path,
                         progress=False, on_task=lambda t, r: again.append(t))
    assert again == [] and len(sub) == 3 and all(r["run"] == 0 for r in sub)


def test_process_pool_and_dask_give_the_same_records(example_file, tmp_path):
    spec = _spec(example_file, runs=1, methods=("TAW", "UAW+S"))
    local = run_experiment(spec, tmp_path / "serial", progress=False)
    pool = run_experiment(spec, tmp_path / "pool", workers=2, progress=False)
    assert _strip(pool) == _strip(local)
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        dask = run_experiment(spec, tmp_path / "dask", scheduler=cluster.scheduler_address,
                              progress=False)
    assert _strip(dask) == _strip(local)


def test_bad_input(example_file, tmp_path):
    with pytest.raises(LearningError, match="method 'XYZ'"):
        expand_methods("TAW,XYZ")
    assert len(expand_methods("all")) == 16
    with pytest.raises(LearningError, match="folds must be at least 2"):
        ExperimentSpec((example_file,), folds=1)
    neg = tmp_path / "neg.npz"
    ex = synthetic_examples(3, 3, 10, seed=2)
    save_examples(neg, ex.take(np.flatnonzero(ex.cls == 0)))
    with pytest.raises(LearningError, match="no examples of class mp or sp"):
        run_experiment(ExperimentSpec((str(neg),), folds=2, runs=1, methods=("TAW",),
                                      config=CFG), tmp_path / "o", progress=False)
    with pytest.raises(LearningError, match="cannot read"):
        run_experiment(ExperimentSpec((str(tmp_path / "missing.npz"),), folds=2, runs=1,
                                      methods=("TAW",), config=CFG), tmp_path / "o2",
                       progress=False)
