"""The tracker package's layout (DESIGN §1): the tracking core imports none of the other
packages nor the application, no module imports a CLI module but the CLI itself, nobody
imports another package's private names, and no module is over 700 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("recordings", "odometry", "detection", "learning", "tracker")
MODULES = sorted((ROOT / "tracker").rglob("*.py"))


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """Every import of a module (function-level ones too): (module, names imported from it)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.module, [a.name for a in node.names]))
    return out


def _name(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_imports_go_one_way(path):
    me = _name(path)
    core = not me.startswith("tracker.app")
    for module, names in _imports(path):
        top = module.split(".")[0]
        if top not in PACKAGES:
            continue
        if core:  # the tracking core: itself only
            assert top == "tracker" and not module.startswith("tracker.app"), f"{me} imports {module}"
        if module.endswith(".cli") or module.endswith("_cli"):
            assert me == "tracker.app.cli", f"{me} imports the CLI module {module}"
        private = [p for p in module.split(".")[1:] if p.startswith("_")]
        private += [n for n in names if n.startswith("_") and n != "__version__"]
        if top != "tracker":
            assert not private, f"{me} imports private {module}: {private}"


@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_modules_stay_small_and_free_of_the_removed_machinery(path):
    text = path.read_text()
    assert text.count("\n") <= 700, f"{_name(path)}: {text.count(chr(10))} lines"
    for word in ("SCHED_BATCH", "mmap", "prefetch", "fma", "hypot replay"):
        assert word not in text, f"{_name(path)} mentions {word}"
