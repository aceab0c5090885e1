"""The shared config-table reader every package's config uses."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from recordings.configs import dataclass_from_mapping, read_toml, toml_table


class Bad(Exception):
    pass


@dataclass
class Small:
    a: int = 1
    b: float = 2.0


def test_dataclass_from_mapping_builds_and_names_unknown_fields():
    assert dataclass_from_mapping(Small, {"a": 5}, Bad, "x") == Small(a=5)
    with pytest.raises(Bad, match=r"^cfg: unknown field\(s\) 'c', 'd'$"):
        dataclass_from_mapping(Small, {"a": 1, "d": 0, "c": 0}, Bad, "cfg")


def test_toml_table_takes_the_table_or_the_whole_file(tmp_path):
    with_table = tmp_path / "t.toml"
    with_table.write_text("[small]\na = 3\n[other]\nz = 1\n")
    assert toml_table(with_table, "small", Bad) == {"a": 3}
    bare = tmp_path / "b.toml"
    bare.write_text("a = 4\n")
    assert toml_table(bare, "small", Bad) == {"a": 4}


def test_read_toml_errors_name_the_file(tmp_path):
    with pytest.raises(Bad, match="nope.toml: no such configuration file"):
        read_toml(tmp_path / "nope.toml", Bad)
    broken = tmp_path / "broken.toml"
    broken.write_text("a = = 1\n")
    with pytest.raises(Bad, match="broken.toml: not valid TOML"):
        read_toml(broken, Bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"a = '\xff\xfe'\n")
    with pytest.raises(Bad, match="bin.toml: not a text file|bin.toml: not valid TOML"):
        read_toml(binary, Bad)
