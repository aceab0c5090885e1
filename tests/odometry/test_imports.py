"""Imports go one way: odometry imports only recordings (its public modules and names) below
it, nothing above it, and its own modules without a cycle."""

from __future__ import annotations

from tests.recordings.test_imports import find_cycle, imports_of


def test_odometry_imports_only_recordings_public_names():
    graph = imports_of("odometry")
    above = {m: sorted(i for i in imps if i.split(".")[0] not in ("odometry", "recordings"))
             for m, imps in graph.items()}
    assert {m: v for m, v in above.items() if v} == {}
    private = {m: sorted(i for i in imps if i.startswith("recordings")
                         and any(part.startswith("_") for part in i.split(".")))
               for m, imps in graph.items()}
    assert {m: v for m, v in private.items() if v} == {}


def test_no_import_cycle_inside_odometry():
    inner = {m: {i for i in imps if i != "odometry"} for m, imps in imports_of("odometry").items()}
    assert find_cycle(inner) is None
