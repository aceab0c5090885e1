"""The detection and learning packages' layout (DESIGN §1): imports go one way (recordings ←
odometry ← detection ← learning; neither imports the tracker), no module imports a CLI
module or another package's private names, and no module is over 700 lines or keeps the
removed speed machinery."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BELOW = {"detection": {"recordings", "odometry", "detection"},
         "learning": {"recordings", "odometry", "detection", "learning"}}
OTHERS = {"tracker"}
MODULES = sorted(p for pkg in BELOW for p in (ROOT / pkg).rglob("*.py"))


def _name(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """Every import of a module (function-level ones too): (module, names imported from it)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.module, [a.name for a in node.names]))
    return out


@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_imports_go_one_way(path):
    me = _name(path)
    package = me.split(".")[0]
    for module, names in _imports(path):
        top = module.split(".")[0]
        if top not in BELOW[package] | OTHERS | set(BELOW):
            continue  # numpy, numba, the standard library...
        assert top in BELOW[package], f"{me} imports {module}"
        assert not (module.endswith(".cli") or module.endswith("_cli")), \
            f"{me} imports the CLI module {module}"
        if top != package:
            private = [p for p in module.split(".")[1:] if p.startswith("_")]
            private += [n for n in names if n.startswith("_")]
            assert not private, f"{me} imports private {module}: {private}"


@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_modules_stay_small_and_free_of_the_removed_machinery(path):
    text = path.read_text()
    assert text.count("\n") <= 700, f"{_name(path)}: {text.count(chr(10))} lines"
    for word in ("SCHED_BATCH", "mmap", "prefetch", "fma", "engine=", "_reference(", "tobytes"):
        assert word not in text, f"{_name(path)} mentions {word}"


def test_the_check_sees_a_wrong_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from tracker.app.pipeline import Pipeline\n")
    assert ("tracker.app.pipeline", ["Pipeline"]) in _imports(bad)
