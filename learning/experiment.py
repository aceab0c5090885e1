"""Cross-validation experiments (paper §6, Tables 3–4; DESIGN §6).

k folds (contiguous blocks of time) × r runs for any of the 16 methods. A *task* is one GA
run: (selection scheme T|U, fold, run); it learns the rule bases of every requested method
of that scheme at once (the GA's evolution does not depend on the inference method, see
:mod:`learning.ga`) and yields one record per method. Tasks run on a local process pool
(``workers``) or on a Dask cluster (``scheduler`` address), by
:func:`learning.parallel.run_tasks`. Each finished task's records are
appended to ``results.jsonl`` at once (flushed and synced); re-running resumes and redoes
nothing finished. The first line of ``results.jsonl`` is a header with the configuration;
resuming with another configuration is refused, naming the fields that differ.

``results.jsonl`` lines after the header::

    {"method": "TAW+S", "fold": 0, "run": 3, "seed": [0, 0, 3, 0], "ga_rules": 91,
     "best_iteration": 87, "seconds": 4.1, "min_psi": 0.0,
     "train": {"n_rules": 12, "fp": 3, "fn": 9, "correct": 98.6, "n_ex": 880},
     "test": {...}}

Tables (``table.md``, ``table.csv``): per method, #R, training #fp/#fn/%correct and test
#fp/#fn/%correct, each as mean x̄, σ_cv (standard deviation of the per-fold means) and
σ̄_run (mean over folds of the standard deviation over runs), as in the paper.

``min_psi`` is the inference threshold the rule base was scored with: ``config.min_psi``, or
the one learned on the training fold when ``config.learn_min_psi`` (DESIGN §6 Decision).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learning.config import METHODS, LearningConfig, parse_method
from learning.errors import LearningError
from learning.examples import ExampleSet, load_many
from learning.parallel import run_tasks

__all__ = ["Task", "ExperimentSpec", "run_experiment", "run_task", "make_tasks",
           "read_results", "summarize", "table_markdown", "table_csv", "write_tables",
           "expand_methods", "file_digest"]

HEADER_KIND = "qftrack-experiment"
PROPOSED_MIN_PSI = 1e-3  # the ψ threshold of the proposed inference variant (records "*_min_psi")


def expand_methods(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"all"``, a comma list (``"TAW,TAW+S"``) or a sequence, as canonical names in the
    order of :data:`METHODS`."""
    items = [text] if isinstance(text, str) else list(text)
    names: set[str] = set()
    for item in items:
        for part in str(item).split(","):
            part = part.strip()
            if not part:
                continue
            if part.lower() == "all":
                names.update(METHODS)
            else:
                names.add(parse_method(part).name)
    if not names:
        raise LearningError("no methods given (e.g. --methods all or --methods TAW,TAW+S)")
    return tuple(m for m in METHODS if m in names)


def file_digest(path: str | Path) -> str:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        raise LearningError(f"{path}: cannot read: {exc}") from exc
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class ExperimentSpec:
    """What an experiment computes (everything in the results header but the methods)."""

    example_files: tuple[str, ...]
    folds: int = 5
    runs: int = 10
    methods: tuple[str, ...] = METHODS
    seed: int = 0
    config: LearningConfig = LearningConfig()

    def __post_init__(self) -> None:
        if self.folds < 2:
            raise LearningError(f"folds must be at least 2, got {self.folds}")
        if self.runs < 1:
            raise LearningError(f"runs must be at least 1, got {self.runs}")

    def signature(self) -> dict[str, Any]:
        """The configuration a results file must match to be resumed.

        Neither the methods nor the number of runs are part of it: a task's seed depends on
        (seed, fold, run, selection) only, so more runs or methods extend a results file and
        fewer select a subset of it."""
        return {"examples": [file_digest(p) for p in self.example_files],
                "folds": self.folds, "seed": self.seed, "config": self.config.to_dict()}


@dataclass(frozen=True)
class Task:
    """One GA run: a selection scheme, a fold and a run, for several methods."""

    selection: str
    fold: int
    run: int
    methods: tuple[str, ...]

    def seed(self, base: int) -> list[int]:
        return [base, self.fold, self.run, "TU".index(self.selection)]


def make_tasks(spec: ExperimentSpec, done: set[tuple[str, int, int]] = frozenset()) -> list[Task]:  # type: ignore[assignment]
    """The tasks still to run (methods already in ``done`` are left out)."""
    tasks = []
    for sel in "TU":
        ms = [m for m in spec.methods if m[0] == sel]
        if not ms:
            continue
        for fold in range(spec.folds):
            for run in range(spec.runs):
                todo = tuple(m for m in ms if (m, fold, run) not in done)
                if todo:
                    tasks.append(Task(sel, fold, run, todo))
    return tasks


def run_task(task: Task, examples: ExampleSet, folds: np.ndarray, config: LearningConfig,
             base_seed: int) -> list[dict[str, Any]]:
    """Learn on every fold but ``task.fold``, test on it; one record per method."""
    from learning.ga import evaluate_rules, learn_methods

    t0, c0 = time.perf_counter(), time.process_time()
    train = examples.take(np.flatnonzero(folds != task.fold))
    test = examples.take(np.flatnonzero(folds == task.fold))
    rng = np.random.default_rng(task.seed(base_seed))
    learned, ga = learn_methods(train, task.methods, config, rng)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = []
    for name in task.methods:
        lr = learned[name]
        m = parse_method(name)
        out.append({"method": name, "fold": task.fold, "run": task.run,
                    "seed": task.seed(base_seed), "ga_rules": lr.ga_rules,
                    "best_iteration": lr.iteration, "seconds": round(seconds, 3),
                    "cpu_seconds": round(cpu, 3),
                    "ga_seconds": round(ga.seconds, 3),
                    "min_psi": lr.min_psi,
                    "train": evaluate_rules(lr.rules, train, m.weights, m.aggregation,
                                            lr.min_psi),
                    "test": evaluate_rules(lr.rules, test, m.weights, m.aggregation,
                                           lr.min_psi),
                    "test_min_psi": evaluate_rules(lr.rules, test, m.weights, m.aggregation,
                                                   PROPOSED_MIN_PSI)})
    return out


# ---- worker side (process pool / Dask) --------------------------------------------------

_WORKER: dict[str, Any] = {}


def _init_worker(files: tuple[str, ...], k: int) -> None:
    ex = load_many(list(files))
    _WORKER.update(examples=ex, folds=ex.folds(k))


def _pool_task(task: Task, config: LearningConfig, base_seed: int) -> list[dict[str, Any]]:
    return run_task(task, _WORKER["examples"], _WORKER["folds"], config, base_seed)


def _dask_task(task: Task, data: tuple[ExampleSet, np.ndarray], config: LearningConfig,
               base_seed: int) -> list[dict[str, Any]]:
    return run_task(task, data[0], data[1], config, base_seed)


# ---- results file -----------------------------------------------------------------------

def read_results(path: str | Path, *, repair: bool = False) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """Header and records of a results file; a torn last line (an interrupted write) is
    dropped (and cut from the file when ``repair``)."""
    path = Path(path)
    if not path.exists():
        return None, []
    raw = path.read_bytes()
    good_end = raw.rfind(b"\n") + 1  # everything after the last newline is a torn write
    items: list[dict[str, Any]] = []
    for i, line in enumerate(raw[:good_end].split(b"\n")):
        if not line.strip():
            continue
        try:
            items.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise LearningError(f"{path}: line {i + 1}: not JSON: {exc}") from exc
    if repair and good_end < len(raw):
        with open(path, "r+b") as fh:
            fh.truncate(good_end)
    if not items:
        return None, []
    header = items[0]
    if header.get("kind") != HEADER_KIND:
        raise LearningError(f"{path}: line 1: not a qftrack experiment results file")
    return header, items[1:]


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [f"{prefix[:-1]}: {a!r} in the file, {b!r} now"]


def _append(fh: Any, records: Iterable[dict[str, Any]]) -> None:
    for rec in records:
        fh.write(json.dumps(rec) + "\n")
    fh.flush()
    os.fsync(fh.fileno())


def run_experiment(spec: ExperimentSpec, out_dir: str | Path, *, workers: int = 1,
                   scheduler: str | None = None, progress: bool = True,
                   on_task: Callable[[Task, list[dict[str, Any]]], None] | None = None
                   ) -> list[dict[str, Any]]:
    """Run (or resume) the experiment into ``out_dir``; returns every record and writes
    ``results.jsonl``, ``table.md`` and ``table.csv``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.jsonl"
    examples = load_many(list(spec.example_files))
    examples.validate_for_learning(", ".join(spec.example_files))
    folds = examples.folds(spec.folds)
    for f in range(spec.folds):
        if not np.any((folds != f) & examples.positive):
            raise LearningError(f"fold {f}: the training part has no examples")
    signature = spec.signature()
    header, records = read_results(results, repair=True)
    if header is not None:
        diffs = _diff(header.get("signature"), signature)
        if diffs:
            raise LearningError(f"{results}: made with a different configuration, refusing to "
                                f"resume ({'; '.join(diffs)}); use another --out folder")
    done = {(r["method"], r["fold"], r["run"]) for r in records}
    tasks = make_tasks(spec, done)
    with open(results, "a") as fh:
        if header is None:
            _append(fh, [{"kind": HEADER_KIND, "signature": signature,
                          "example_files": list(spec.example_files),
                          "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}])
        bar = None
        if progress and tasks:
            from tqdm import tqdm
            bar = tqdm(total=len(tasks), unit="task", desc="experiment", smoothing=0.1)

        def finished(task: Task, recs: list[dict[str, Any]]) -> None:
            _append(fh, recs)
            records.extend(recs)
            if bar is not None:
                bar.update(1)
            if on_task is not None:
                on_task(task, recs)

        try:
            if scheduler is not None:
                run_tasks(_dask_task, tasks, finished, args=(spec.config, spec.seed),
                          scheduler=scheduler, broadcast=(examples, folds), error=LearningError)
            elif workers <= 1:
                for task in tasks:
                    finished(task, run_task(task, examples, folds, spec.config, spec.seed))
            else:
                run_tasks(_pool_task, tasks, finished, args=(spec.config, spec.seed),
                          workers=workers, initializer=_init_worker,
                          initargs=(tuple(spec.example_files), spec.folds))
        finally:
            if bar is not None:
                bar.close()
    records = [r for r in records if r["method"] in spec.methods and r["run"] < spec.runs]
    write_tables(records, out, spec.methods)
    return records


# ---- tables -----------------------------------------------------------------------------

COLUMNS = (("#R", "train", "n_rules"), ("train #fp", "train", "fp"), ("train #fn", "train", "fn"),
           ("train %correct", "train", "correct"), ("test #fp", "test", "fp"),
           ("test #fn", "test", "fn"), ("test %correct", "test", "correct"))


def _std(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1)) if x.size > 1 else 0.0


def summarize(records: Sequence[dict[str, Any]],
              methods: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Per method and column: mean x̄, σ_cv and σ̄_run (paper §6)."""
    names = [m for m in (methods or METHODS) if any(r["method"] == m for r in records)]
    rows = []
    for name in names:
        recs = [r for r in records if r["method"] == name]
        row: dict[str, Any] = {"method": name, "tasks": len(recs)}
        folds = sorted({r["fold"] for r in recs})
        for label, part, key in COLUMNS:
            vals = np.array([r[part][key] for r in recs], float)
            per_fold = [np.array([r[part][key] for r in recs if r["fold"] == f], float) for f in folds]
            row[label] = (float(vals.mean()), _std(np.array([v.mean() for v in per_fold])),
                          float(np.mean([_std(v) for v in per_fold])))
        rows.append(row)
    return rows


def _fmt(label: str, v: float) -> str:
    return f"{v:.2f}" if "%" in label else f"{v:.1f}"


def table_markdown(rows: Sequence[dict[str, Any]], title: str = "") -> str:
    head = ["Method"] + [f"{label} {s}" for label, _, _ in COLUMNS for s in ("x̄", "σcv", "σrun")]
    lines = [f"# {title}", ""] if title else []
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for row in rows:
        cells = [row["method"].replace("+S", " + S")]
        for label, _, _ in COLUMNS:
            cells += [_fmt(label, v) for v in row[label]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def table_csv(rows: Sequence[dict[str, Any]]) -> str:
    head = ["method", "tasks"] + [f"{label} {s}" for label, _, _ in COLUMNS
                                  for s in ("mean", "sigma_cv", "sigma_run")]
    lines = [",".join(head)]
    for row in rows:
        cells = [row["method"], str(row["tasks"])]
        for label, _, _ in COLUMNS:
            cells += [f"{v:.4f}" for v in row[label]]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def write_tables(records: Sequence[dict[str, Any]], out_dir: str | Path,
                 methods: Sequence[str] | None = None, title: str = "") -> list[dict[str, Any]]:
    rows = summarize(records, methods)
    out = Path(out_dir)
    for name, text in (("table.md", table_markdown(rows, title)), ("table.csv", table_csv(rows))):
        tmp = out / (name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, out / name)
    return rows
