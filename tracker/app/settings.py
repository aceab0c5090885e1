"""The one configuration of a qftrack run: every package's config dataclass nested in :class:`Config`.

These are the *run settings* of the application; each package's own parameters (and their one
default each) live in that package's config class: :class:`tracker.config.TrackerConfig`,
:class:`detection.DetectionConfig`, :class:`odometry.OdometryConfig`,
:class:`learning.LearningConfig`. Loaded from TOML (stdlib ``tomllib``) with one table per
package::

    [pipeline]
    odometry = "kiss"

    [tracker]
    association = "gnn"

Unknown tables or keys are errors that name the file and the key; values are converted to the
field's type and then validated by each dataclass's ``__post_init__``. :func:`dump_config` writes
the full configuration (defaults included) back as TOML, next to a run's outputs;
:func:`configuration_reference` writes ``docs/configuration.md`` from the classes
(``python -m tracker.app.settings > docs/configuration.md``).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import re
import textwrap
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recordings.configs import read_toml
from recordings.errors import QftrackError

__all__ = ["ConfigError", "PipelineConfig", "Config", "load_config", "dump_config",
           "config_from_dict", "configuration_reference"]

class ConfigError(QftrackError):
    """A configuration file or value is invalid."""


@dataclass
class PipelineConfig:
    """Choices of the end-to-end pipeline (``qftrack track``)."""

    odometry: str = "kiss"  # kiss | wheel | truth
    detector: str = "qftr"  # qftr | truth
    rules: str = ""  # rule file; "" = the default rule base shipped with the package
    mask_people: bool = True  # leave the previous frame's leg detections out of registration
    match_radius: float = 0.5  # m, CLEAR MOT match radius of the metrics
    truth_topic: str = ""  # bag topic holding ground truth ("" = the reader's choice)
    # track-aided legs: a candidate segment the rules call ``so`` still becomes a leg of unknown
    # class when it lies within ``aid_radius`` m of a confirmed, moving track's predicted
    # position and its average P_new reaches ``aid_min_pnew`` (a person the tracker follows whose
    # leg the rules missed in this frame); 0 = off. Segment classes in segments.csv and the
    # detection figures stay the rules' own.
    aid_radius: float = 0.5
    aid_min_pnew: float = 0.3  # the average P_new a track-aided leg needs (see aid_radius)
    aid_score: float = 0.5  # the score (class confidence) such a leg carries
    # the people mask: beams within ``mask_radius`` m of the legs detected in the previous frame
    mask_radius: float = 0.35
    # pass each frame's scan to the tracker (:class:`tracker.visibility.ScanView`): a missed
    # track the beams pass beyond is seen empty (negative information moves its prediction into
    # the shadows that can hide it), one the beams stop short of is occluded and coasts longer
    scan_occlusion: bool = True

    def __post_init__(self) -> None:
        if self.odometry not in ("kiss", "wheel", "truth"):
            raise ConfigError(f"pipeline.odometry must be kiss, wheel or truth, not {self.odometry!r}")
        if self.detector not in ("qftr", "truth"):
            raise ConfigError(f"pipeline.detector must be qftr or truth, not {self.detector!r}")
        if not (self.match_radius > 0 and math.isfinite(self.match_radius)):
            raise ConfigError(f"pipeline.match_radius must be a positive number, not {self.match_radius!r}")
        if not (self.mask_radius > 0 and math.isfinite(self.mask_radius)):
            raise ConfigError(f"pipeline.mask_radius must be a positive number, not {self.mask_radius!r}")
        for name in ("aid_radius", "aid_min_pnew", "aid_score"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0) or (name != "aid_radius" and v > 1):
                raise ConfigError(f"pipeline.{name} must be a number in "
                                  f"{'[0, inf)' if name == 'aid_radius' else '[0, 1]'}, not {v!r}")


def _package_configs() -> dict[str, type]:
    """The config dataclass of each package, by its table name (imported lazily)."""
    from detection import DetectionConfig
    from learning import LearningConfig
    from odometry import OdometryConfig
    from tracker.config import TrackerConfig

    return {"odometry": OdometryConfig, "detection": DetectionConfig, "tracker": TrackerConfig,
            "learning": LearningConfig}


@dataclass
class Config:
    """Every setting of a run. Package sections hold that package's config dataclass."""

    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    sections: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key, cls in _package_configs().items():
            if key not in self.sections:
                self.sections[key] = cls()

    def __getattr__(self, name: str) -> Any:
        sections = self.__dict__.get("sections", {})
        if name in sections:
            return sections[name]
        raise AttributeError(name)


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Union or str(origin) == "types.UnionType":
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(value, args[0], where)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        inner = args[0] if args else Any
        seq = [_convert(v, inner, where) for v in value]
        return tuple(seq) if origin is tuple else seq
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return _build(tp, value, where)
    return value


def _build(cls: type, table: dict[str, Any], where: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(table) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)} "
                          f"(known: {', '.join(sorted(names))})")
    kwargs = {k: _convert(v, hints.get(k, Any), f"{where}.{k}") for k, v in table.items()}
    try:
        return cls(**kwargs)
    except QftrackError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def config_from_dict(data: dict[str, Any], source: str = "<config>") -> Config:
    """Build a :class:`Config` from nested dicts (the parsed TOML)."""
    known = _package_configs()
    unknown = sorted(set(data) - set(known) - {"pipeline"})
    if unknown:
        raise ConfigError(f"{source}: unknown table(s) {', '.join(unknown)} "
                          f"(known: pipeline, {', '.join(sorted(known))})")
    for key in ("pipeline", *known):
        if not isinstance(data.get(key, {}), dict):
            raise ConfigError(f"{source}: {key} must be a table ([{key}]), not {data[key]!r}")
    pipeline = _build(PipelineConfig, data.get("pipeline", {}), f"{source}: [pipeline]")
    sections = {key: _build(cls, data.get(key, {}), f"{source}: [{key}]")
                for key, cls in known.items()}
    return Config(pipeline=pipeline, sections=sections)


def load_config(path: str | Path) -> Config:
    """Read a TOML configuration file."""
    return config_from_dict(read_toml(path, ConfigError), str(path))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        return '""'
    raise ConfigError(f"cannot write {v!r} as TOML")


def _dump_table(name: str, obj: Any, lines: list[str]) -> None:
    scalars, tables = [], []
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        (tables if dataclasses.is_dataclass(v) else scalars).append((f.name, v))
    lines.append(f"[{name}]")
    lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars)
    lines.append("")
    for k, v in tables:
        _dump_table(f"{name}.{k}", v, lines)


def dump_config(config: Config) -> str:
    """The full configuration as TOML text (readable back by :func:`load_config`)."""
    lines: list[str] = ["# qftrack configuration (every setting, defaults included)", ""]
    _dump_table("pipeline", config.pipeline, lines)
    for key, section in config.sections.items():
        _dump_table(key, section, lines)
    return "\n".join(lines)


_TYPE_ONLY = re.compile(r"^(float|int|bool|str)( or None)?$")
_ENTRY = re.compile(r"^([a-z_][a-z0-9_]*(?:, [a-z_][a-z0-9_]*)*)(?:\s+:\s+(.*))?$")


def _docstring_entries(cls: type, names: set[str]) -> dict[str, str]:
    """Field descriptions from a numpydoc-like class docstring: a line naming fields (``a, b``
    or ``a : type``), then its indented description."""
    out: dict[str, str] = {}
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    for i, line in enumerate(lines):
        m = _ENTRY.match(line)
        if not m or not set(m.group(1).split(", ")) <= names:
            continue
        text = [m.group(2)] if m.group(2) and not _TYPE_ONLY.match(m.group(2)) else []
        for more in lines[i + 1:]:
            if more and not more[0].isspace():
                break
            text.append(more.strip())
        for name in m.group(1).split(", "):
            out[name] = " ".join(t for t in text if t)
    return out


def _field_comments(cls: type) -> dict[str, str]:
    """Field descriptions from comments: the ones just above a field and the one after it."""
    source = inspect.getsource(cls).splitlines()
    out: dict[str, str] = {}
    for node in ast.parse(textwrap.dedent("\n".join(source))).body[0].body:
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        k, above = node.lineno - 1, []
        while k > 0 and source[k - 1].strip().startswith("#"):
            k -= 1
            above.insert(0, source[k].strip().lstrip("#").strip())
        after = source[node.lineno - 1].split("  # ", 1)[1:]
        out[node.target.id] = " ".join(above + after)
    return out


def _section(title: str, cls: type) -> list[str]:
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = {f.name for f in fields}
    doc = {**_field_comments(cls), **{k: v for k, v in _docstring_entries(cls, names).items() if v}}
    default = cls()
    summary = inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0].replace("\n", " ")
    lines = [f"## [{title}] — `{cls.__module__}.{cls.__qualname__}`", "", summary, "",
             "| key | default | meaning |", "|---|---|---|"]
    for f in fields:
        text = doc.get(f.name) or next((f"see `{k}`" for k, v in doc.items()
                                        if f"``{f.name}``" in v), "")
        text = text.replace("|", "\\|")
        lines.append(f"| `{f.name}` | `{_toml_value(getattr(default, f.name))}` | {text} |")
    return lines + [""]


def configuration_reference() -> str:
    """``docs/configuration.md``: every key of every table of the TOML configuration, with its
    default and meaning, from the config classes themselves."""
    lines = ["# Configuration reference", "",
             "Every key `qftrack track --config FILE` reads, table by table, with its default. "
             "Every table and key is optional; a run's `config.toml` records all of them. "
             "Generated from the config classes (`python -m tracker.app.settings > "
             "docs/configuration.md`; a test fails when this file is out of date).", ""]
    lines += _section("pipeline", PipelineConfig)
    for key, cls in _package_configs().items():
        lines += _section(key, cls)
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - (the module's own classes, not __main__'s)
    from tracker.app.settings import configuration_reference as reference

    print(reference(), end="")
