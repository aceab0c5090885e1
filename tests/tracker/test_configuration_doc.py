"""docs/configuration.md is generated from the config classes and must be up to date."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import tracker
from tracker.app.settings import Config, configuration_reference

DOC = Path(tracker.__file__).parents[1] / "docs" / "configuration.md"


def test_the_reference_is_up_to_date():
    assert DOC.read_text() == configuration_reference(), (
        "docs/configuration.md is out of date: python -m tracker.app.settings > docs/configuration.md")


def test_every_key_of_every_table_is_documented():
    text = configuration_reference()
    config = Config()
    for table, section in [("pipeline", config.pipeline), *config.sections.items()]:
        part = text.split(f"## [{table}]")[1].split("\n## ")[0].splitlines()
        for f in dataclasses.fields(section):
            row = next(line for line in part if line.startswith(f"| `{f.name}` |"))
            assert not row.endswith("|  |"), f"[{table}] {f.name} has no description"
