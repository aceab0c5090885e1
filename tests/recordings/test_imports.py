"""Imports go one way: recordings imports no other qftrack package, and its modules import
one another without a cycle (module-level and function-level imports alike)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGES = ("recordings", "odometry", "detection", "learning", "tracker")
ROOT = Path(__file__).resolve().parents[2]


def imports_of(package: str) -> dict[str, set[str]]:
    """Module name -> the qftrack modules it imports (anywhere in its body)."""
    graph: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        out: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
        graph[name] = {m for m in out if m.split(".")[0] in PACKAGES}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if nxt not in graph:
                continue  # (a name imported from a module, not a module)
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt] if nxt in path else path + [nxt]
            if nxt not in state:
                found = visit(nxt, path + [nxt])
                if found:
                    return found
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start, [start])
            if found:
                return found
    return None


def test_recordings_imports_no_other_package():
    bad = {m: sorted(i for i in imps if i.split(".")[0] != "recordings")
           for m, imps in imports_of("recordings").items()}
    assert {m: v for m, v in bad.items() if v} == {}


def test_no_import_cycle_inside_recordings():
    graph = imports_of("recordings")
    # the package's __init__ re-exports its modules: edges into it are not part of a cycle
    inner = {m: {i for i in imps if i != "recordings"} for m, imps in graph.items()}
    assert find_cycle(inner) is None, f"import cycle: {' -> '.join(find_cycle(inner))}"


def test_the_cycle_finder_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
