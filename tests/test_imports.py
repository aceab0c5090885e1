"""The house's layout (issue 17), read from the source with ``ast``: import directions, module
sizes and the removed speed machinery.

recordings ← odometry ← detection ← learning; the tracking core (``tracker/`` outside
``tracker/app/``) imports none of them; the application (``tracker/app/``) sees everything.
The library never imports a CLI module, no module imports another package's private names,
and no package has an import cycle among its modules (imports inside functions count).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("recordings", "odometry", "detection", "learning", "tracker")
# what each layer may import, besides itself
ALLOWED = {
    "recordings": set(),
    "odometry": {"recordings"},
    "detection": {"recordings", "odometry"},
    "learning": {"recordings", "odometry", "detection"},
    "tracker": set(),  # the tracking core
    "tracker.app": {"recordings", "odometry", "detection", "learning", "tracker"},
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_cli(module: str) -> bool:
    last = module.rsplit(".", 1)[-1]
    return last == "cli" or last.endswith("_cli") or last == "__main__"


def _layer(module: str) -> str:
    return "tracker.app" if module == "tracker.app" or module.startswith("tracker.app.") \
        else module.split(".")[0]


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, imported module, imported names) of every import in ``path``, nested ones too."""
    tree = ast.parse(path.read_text(), filename=str(path))
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target, [a.name for a in node.names]))
    return out


def _sources() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def _ours(target: str) -> bool:
    return target.split(".")[0] in PACKAGES


MODULES = {_module_name(p): p for p in _sources()}


def test_sources_found():
    assert {"recordings.model", "detection.detector", "tracker.tracker"} <= set(MODULES)


def _violations(module: str, imports: list[tuple[int, str, list[str]]]) -> list[str]:
    """What is wrong with ``module``'s ``imports`` (line, target, names)."""
    layer = _layer(module)
    bad = []
    for line, target, names in imports:
        if not _ours(target):
            continue
        t_layer = _layer(target)
        if t_layer != layer and t_layer not in ALLOWED[layer]:
            bad.append(f"{module}:{line}: {layer} must not import {target}")
        if not _is_cli(module) and _is_cli(target):
            bad.append(f"{module}:{line}: library module imports the CLI module {target}")
        if target.split(".")[0] != module.split(".")[0]:
            private = [p for p in target.split(".")[1:] if p.startswith("_")]
            private += [n for n in names if n.startswith("_") and n != "__version__"]
            if private:
                bad.append(f"{module}:{line}: imports private {', '.join(private)} of another "
                           f"package ({target})")
    return bad


@pytest.mark.parametrize("module", sorted(MODULES))
def test_import_directions(module):
    bad = _violations(module, _imports(MODULES[module]))
    assert not bad, "\n".join(bad)


def test_checker_refuses_wrong_imports():
    """The checker itself fails on each kind of import it must refuse."""
    assert _violations("learning.ga", [(1, "tracker.config", ["TrackerConfig"])])
    assert _violations("tracker.motion", [(1, "recordings.model", ["Frame"])])
    assert _violations("tracker.app.pipeline", [(1, "detection.cli", ["load_classifier"])])
    assert _violations("tracker.app.pipeline", [(1, "detection._grid_kernel", ["x"])])
    assert _violations("tracker.app.pipeline", [(1, "detection.grid", ["_helper"])])
    assert _violations("recordings.npz", [(1, "odometry", ["LaserOdometry"])])
    assert not _violations("tracker.app.pipeline", [(1, "detection.detector", ["PeopleDetector"])])
    assert not _violations("learning.ga", [(1, "detection.qftr", ["RuleArrays"])])


def _graph(package: str) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        if name.split(".")[0] != package:
            continue
        deps = set()
        for _, target, names in _imports(path):
            if target.split(".")[0] != package:
                continue
            # ``from pkg import mod`` imports the module pkg.mod when it exists
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
            deps |= set(subs) if subs else ({target} if target in MODULES else set())
        deps.discard(name)
        # importing a package's __init__ is not a cycle through its own submodule
        graph[name] = {d for d in deps if not name.startswith(d + ".")}
    return graph


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycle(package):
    graph = _graph(package)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state:
                cycle = visit(d)
                if cycle:
                    return cycle
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            cycle = visit(n)
            assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_cycle_finder_finds_a_cycle(monkeypatch):
    fake = {"recordings.a": {"recordings.b"}, "recordings.b": {"recordings.a"}}
    monkeypatch.setattr(sys.modules[__name__], "_graph", lambda package: fake)
    with pytest.raises(AssertionError, match="import cycle"):
        test_no_import_cycle("recordings")


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_stay_small_and_free_of_the_removed_machinery(module):
    """No product module over 700 lines; none of issue 17's removed machinery comes back."""
    text = MODULES[module].read_text()
    lines = text.count("\n")
    assert lines <= 700, f"{module}: {lines} lines"
    for word in ("SCHED_BATCH", "mmap", "prefetch", "fma", "py_hypot"):
        assert word not in text, f"{module} mentions {word}"
