"""The one configuration: TOML round trip, unknown keys and bad values named."""

from __future__ import annotations

import pytest

from tracker.app.settings import Config, ConfigError, PipelineConfig, config_from_dict, dump_config, load_config


def test_dump_then_load_gives_the_same_config(tmp_path):
    config = config_from_dict({"pipeline": {"odometry": "wheel", "match_radius": 0.3},
                               "tracker": {"association": "gnn"}})
    path = tmp_path / "c.toml"
    path.write_text(dump_config(config))
    again = load_config(path)
    assert again.pipeline == PipelineConfig(odometry="wheel", match_radius=0.3)
    assert again.tracker.association == "gnn"
    assert set(again.sections) == set(config.sections)
    for key, section in config.sections.items():
        assert again.sections[key] == section, key


def test_package_sections_are_present_with_defaults():
    config = Config()
    for key in ("detection", "tracker"):
        assert key in config.sections
    assert config.detection == config.sections["detection"]


def test_unknown_table_is_named(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[pipline]\nodometry = 'kiss'\n")
    with pytest.raises(ConfigError, match=r"c\.toml: unknown table\(s\) pipline"):
        load_config(path)


def test_unknown_key_is_named(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[pipeline]\nodometri = 'kiss'\n")
    with pytest.raises(ConfigError, match=r"\[pipeline\]: unknown key\(s\) odometri"):
        load_config(path)


def test_bad_choice_and_type_are_named(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[tracker]\nassociation = 'nearest'\n")
    with pytest.raises(ConfigError, match=r"\[tracker\]: .*'association': 'nearest' is not one of jpda, gnn"):
        load_config(path)
    path.write_text("[pipeline]\nmatch_radius = 'far'\n")
    with pytest.raises(ConfigError, match=r"pipeline\]\.match_radius: expected a number"):
        load_config(path)


def test_invalid_toml_and_missing_file(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[pipeline\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "absent.toml")
