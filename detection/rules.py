"""Rule files: a QFTR rule base a person can read (DESIGN §5).

A rule file is JSON (format version 1)::

    {
      "format_version": 1,
      "description": "free text",
      "method": {"weights": "W", "aggregation": "A",    # Eq. 25 (N|W), Eq. 26 (M|A)
                 "min_psi": 0.0},  # inference threshold (optional, 0): so unless max ψ >= it
      "lags": 10,                 # Λ: the patterns have lags λ = 1..Λ
      "windows": 4,               # W: the patterns have window half-sizes w = 0..W
      "quantifier_slope": 0.2,    # s of the proportional quantifiers (optional, 0.2)
      "provenance": {...},        # free: who/what made the rules, data, seed, scores
      "rules": [
        {"name": "mp-near",       # optional
         "class": "mp",           # mp | sp
         "gap": [a, b, c, d],     # trapezoids a <= b <= c <= d (m, points, m)
         "n_points": [a, b, c, d],
         "width": [a, b, c, d],
         "window": 3,             # w in 0..W
         "f_s": [a, b, c, d],     # label of P_new on [0, 1], e.g. "high"
         "q_s": 0.7,              # spatial quantifier q in [0, 1] (Eq. 11)
         "q_tau": 0.0,            # temporal quantifier: 0 ∃ (Eq. 13), 1 ∀ (Eq. 14), else Eq. 12
         "f_tau": [a, b, c, d],   # temporal reference on the lag axis 1..Λ
         "confidence": 1.0}       # δ of method W (Eq. 21); optional, 1
      ]
    }

:func:`load_rules` validates everything and raises :class:`RuleFileError` naming the file, the
rule and the field. :func:`describe_rule` gives the linguistic printout of a rule.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from detection.errors import RuleFileError
from detection.qftr.model import MP, SLOPE, SP, Rule, RuleArrays

__all__ = [
    "FORMAT_VERSION",
    "RuleBase",
    "RuleFileError",
    "load_rules",
    "save_rules",
    "parse_rules",
    "rules_to_dict",
    "default_rules_path",
    "handmade_rules_path",
    "describe_rule",
    "describe_rules",
]

FORMAT_VERSION = 1
_DATA = Path(__file__).resolve().parent / "data"
_CLASS_NAMES = {"mp": MP, "sp": SP}
_CLASS_OF_CODE = {v: k for k, v in _CLASS_NAMES.items()}
_RULE_KEYS = {"name", "class", "gap", "n_points", "width", "window", "f_s", "q_s", "q_tau",
              "f_tau", "confidence"}
_TOP_KEYS = {"format_version", "description", "method", "lags", "windows",
             "quantifier_slope", "provenance", "rules"}


@dataclass(eq=False)
class RuleBase:
    """A rule base with the options it was made for.

    ``lags`` (Λ) and ``windows`` (W, the largest window half-size) describe the patterns the
    rules expect; ``weights`` / ``aggregation`` are the inference method (Eq. 25–26);
    ``min_psi`` its threshold (a segment is ``so`` unless its largest ψ reaches it; 0, the
    paper's inference, when a file has none; DESIGN §5);
    ``provenance`` is free metadata (data, seed, method, scores); ``names`` one per rule.
    """

    rules: RuleArrays
    weights: str = "W"
    aggregation: str = "A"
    lags: int = 10
    windows: int = 4
    slope: float = SLOPE
    provenance: dict[str, Any] = field(default_factory=dict)
    names: list[str] = field(default_factory=list)
    description: str = ""
    min_psi: float = 0.0

    def __post_init__(self) -> None:
        if not self.names:
            self.names = [f"rule {i + 1}" for i in range(len(self.rules))]

    def __len__(self) -> int:
        return len(self.rules)


# ------------------------------------------------------------------------------------------
# Reading and validating
# ------------------------------------------------------------------------------------------

class _Ctx:
    """Builds error messages ``file: rule 3 'name', field 'x': problem``."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, msg: str, *, rule: int | None = None, name: str | None = None,
             field_: str | None = None) -> RuleFileError:
        parts = []
        if rule is not None:
            parts.append(f"rule {rule}" + (f" {name!r}" if name else ""))
        if field_ is not None:
            parts.append(f"field {field_!r}")
        head = f"{self.source}: {', '.join(parts)}" if parts else self.source
        return RuleFileError(f"{head}: {msg}")


def _number(ctx: _Ctx, v: Any, where: dict[str, Any]) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ctx.fail(f"expected a number, got {v!r}", **where)
    f = float(v)
    if not math.isfinite(f):
        raise ctx.fail(f"{v!r} is not finite", **where)
    return f


def _unit(ctx: _Ctx, v: Any, where: dict[str, Any]) -> float:
    f = _number(ctx, v, where)
    if not 0.0 <= f <= 1.0:
        raise ctx.fail(f"{f:g} not in [0, 1]", **where)
    return f


def _trap(ctx: _Ctx, v: Any, where: dict[str, Any]) -> tuple[float, float, float, float]:
    if not isinstance(v, list) or len(v) != 4:
        raise ctx.fail(f"expected a trapezoid [a, b, c, d], got {v!r}", **where)
    a, b, c, d = (_number(ctx, x, where) for x in v)
    if not a <= b <= c <= d:
        raise ctx.fail(f"trapezoid [{a:g}, {b:g}, {c:g}, {d:g}] out of order "
                       "(need a <= b <= c <= d)", **where)
    return (a, b, c, d)


def _int(ctx: _Ctx, v: Any, where: dict[str, Any], lo: int, hi: int | None = None) -> int:
    if isinstance(v, bool) or not (isinstance(v, int)
                                   or (isinstance(v, float) and v.is_integer())):
        raise ctx.fail(f"expected an integer, got {v!r}", **where)
    i = int(v)
    if i < lo or (hi is not None and i > hi):
        top = "" if hi is None else f"..{hi}"
        raise ctx.fail(f"{i} out of range {lo}{top}", **where)
    return i


def parse_rules(data: Any, source: str = "<rules>") -> RuleBase:
    """Validate a decoded rule file (see the module docstring) and build the :class:`RuleBase`."""
    ctx = _Ctx(source)
    if not isinstance(data, dict):
        raise ctx.fail("a rule file is a JSON object")
    if "format_version" not in data:
        raise ctx.fail("no 'format_version' (not a qftrack rule file?)")
    version = data["format_version"]
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise ctx.fail(f"unknown format_version {version!r} (this qftrack reads {FORMAT_VERSION})",
                       field_="format_version")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ctx.fail(f"unknown top-level field(s) {sorted(unknown)}")
    method = data.get("method", {})
    if not isinstance(method, dict):
        raise ctx.fail(f"expected an object, got {method!r}", field_="method")
    weights = method.get("weights", "W")
    aggregation = method.get("aggregation", "A")
    if weights not in ("N", "W"):
        raise ctx.fail(f"weights must be 'N' or 'W', not {weights!r}", field_="method.weights")
    if aggregation not in ("M", "A"):
        raise ctx.fail(f"aggregation must be 'M' or 'A', not {aggregation!r}",
                       field_="method.aggregation")
    unknown = set(method) - {"weights", "aggregation", "min_psi"}
    if unknown:
        raise ctx.fail(f"unknown method option(s) {sorted(unknown)}", field_="method")
    min_psi = _number(ctx, method.get("min_psi", 0.0), {"field_": "method.min_psi"})
    if min_psi < 0.0:
        raise ctx.fail(f"{min_psi:g} is negative (the threshold is max ψ >= min_psi)",
                       field_="method.min_psi")
    lags = _int(ctx, data.get("lags", 10), {"field_": "lags"}, 1)
    windows = _int(ctx, data.get("windows", 4), {"field_": "windows"}, 0)
    slope = _number(ctx, data.get("quantifier_slope", SLOPE), {"field_": "quantifier_slope"})
    if not 0.0 < slope <= 1.0:
        raise ctx.fail(f"{slope:g} not in (0, 1]", field_="quantifier_slope")
    provenance = data.get("provenance", {})
    if not isinstance(provenance, dict):
        raise ctx.fail(f"expected an object, got {provenance!r}", field_="provenance")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ctx.fail(f"expected a string, got {description!r}", field_="description")
    items = data.get("rules")
    if not isinstance(items, list):
        raise ctx.fail(f"expected a list of rules, got {items!r}", field_="rules")
    rules: list[Rule] = []
    names: list[str] = []
    for k, item in enumerate(items, start=1):
        if not isinstance(item, dict):
            raise ctx.fail(f"expected an object, got {item!r}", rule=k)
        name = item.get("name", f"rule {k}")
        if not isinstance(name, str):
            raise ctx.fail(f"expected a string, got {name!r}", rule=k, field_="name")
        w: dict[str, Any] = {"rule": k, "name": item.get("name")}
        unknown = set(item) - _RULE_KEYS
        if unknown:
            raise ctx.fail(f"unknown field(s) {sorted(unknown)}", **w)
        for key in _RULE_KEYS - {"name", "confidence"}:
            if key not in item:
                raise ctx.fail("missing", field_=key, **w)
        cls = item["class"]
        if cls not in _CLASS_NAMES:
            raise ctx.fail(f"class must be 'mp' or 'sp', not {cls!r}", field_="class", **w)
        rules.append(Rule(
            gap=_trap(ctx, item["gap"], {**w, "field_": "gap"}),
            n_points=_trap(ctx, item["n_points"], {**w, "field_": "n_points"}),
            width=_trap(ctx, item["width"], {**w, "field_": "width"}),
            window=_int(ctx, item["window"], {**w, "field_": "window"}, 0, windows),
            f_s=_trap(ctx, item["f_s"], {**w, "field_": "f_s"}),
            q_s=_unit(ctx, item["q_s"], {**w, "field_": "q_s"}),
            q_tau=_unit(ctx, item["q_tau"], {**w, "field_": "q_tau"}),
            f_tau=_trap(ctx, item["f_tau"], {**w, "field_": "f_tau"}),
            cls=_CLASS_NAMES[cls],
            confidence=_unit(ctx, item.get("confidence", 1.0), {**w, "field_": "confidence"})))
        names.append(name)
    return RuleBase(rules=RuleArrays.from_rules(rules), weights=weights, aggregation=aggregation,
                    lags=lags, windows=windows, slope=slope, provenance=dict(provenance),
                    names=names, description=description, min_psi=min_psi)


def load_rules(path: str | os.PathLike[str]) -> RuleBase:
    """Read and validate a rule file; a :class:`RuleFileError` names the rule and field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RuleFileError(f"{p}: no such rule file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RuleFileError(f"{p}: cannot read: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RuleFileError(f"{p}: line {exc.lineno}: not valid JSON: {exc.msg}") from None
    return parse_rules(data, str(p))


# ------------------------------------------------------------------------------------------
# Writing
# ------------------------------------------------------------------------------------------

def rules_to_dict(rule_base: RuleBase) -> dict[str, Any]:
    """The JSON object of a rule file (validated: raises :class:`RuleFileError` if invalid)."""
    arrays = rule_base.rules
    problems = arrays.problems(windows=rule_base.windows + 1)
    if problems:
        i, fld, msg = problems[0]
        name = rule_base.names[i] if 0 <= i < len(rule_base.names) else None
        raise _Ctx("<rule base>").fail(msg, rule=i + 1 if i >= 0 else None, name=name,
                                       field_=fld)
    if len(rule_base.names) != len(arrays):
        raise RuleFileError(f"<rule base>: {len(rule_base.names)} names for {len(arrays)} rules")
    t = float(rule_base.min_psi)
    if not (math.isfinite(t) and t >= 0.0):
        raise _Ctx("<rule base>").fail(f"{rule_base.min_psi!r} is not a number >= 0",
                                       field_="method.min_psi")
    items = []
    for i, r in enumerate(arrays.rules()):
        items.append({"name": rule_base.names[i], "class": _CLASS_OF_CODE[r.cls],
                      "gap": list(r.gap), "n_points": list(r.n_points), "width": list(r.width),
                      "window": r.window, "f_s": list(r.f_s), "q_s": r.q_s, "q_tau": r.q_tau,
                      "f_tau": list(r.f_tau), "confidence": r.confidence})
    return {"format_version": FORMAT_VERSION, "description": rule_base.description,
            "method": {"weights": rule_base.weights, "aggregation": rule_base.aggregation,
                       "min_psi": float(rule_base.min_psi)},
            "lags": int(rule_base.lags), "windows": int(rule_base.windows),
            "quantifier_slope": float(rule_base.slope),
            "provenance": _jsonable(rule_base.provenance), "rules": items}


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.generic):
        return v.item()
    return v


def save_rules(path: str | os.PathLike[str], rule_base: RuleBase) -> Path:
    """Write a rule file atomically (validated first); returns the path."""
    p = Path(path)
    text = json.dumps(rules_to_dict(rule_base), indent=2, allow_nan=False) + "\n"
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=p.name + ".", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def handmade_rules_path() -> Path:
    """The hand-made rule base shipped with the package (``detection/data/handmade_rules.json``)."""
    return _DATA / "handmade_rules.json"


def default_rules_path() -> Path:
    """The rule base ``qftrack detect`` uses without ``--rules``: the learned default
    (``detection/data/default_rules.json``) once it is shipped, else the hand-made one."""
    learned = _DATA / "default_rules.json"
    return learned if learned.is_file() else handmade_rules_path()


# ------------------------------------------------------------------------------------------
# Linguistic printout
# ------------------------------------------------------------------------------------------

# Plateau ends at or beyond these read as "at least" (gap m, nPoints, width m).
_OPEN_GAP, _OPEN_POINTS, _OPEN_WIDTH = 10.0, 200.0, 2.0


def _num(v: float, digits: int) -> str:
    return f"{v:.{digits}f}" if digits else f"{v:.0f}"


def _range_word(t: tuple[float, float, float, float], unit: str, digits: int,
                open_above: float) -> str:
    a, b, c, d = t
    u = f" {unit}" if unit else ""
    if c >= open_above and b > 0.0:
        return f"at least about {_num(b, digits)}{u}"
    if b <= 0.0 < c:
        return f"at most about {_num(c, digits)}{u}"
    if b == c:
        return f"about {_num(b, digits)}{u}"
    return f"about {_num(b, digits)}–{_num(c, digits)}{u}"


def _pnew_word(t: tuple[float, float, float, float]) -> str:
    a, b, c, d = t
    if c >= 1.0 and b > 0.0:
        word = ("very high" if b >= 0.8 else "high" if b >= 0.5 else "medium or higher"
                if b >= 0.2 else "not very low")
        return f"{word} (≥ {b:.2f})"
    if b <= 0.0 and c < 1.0:
        word = "very low" if c <= 0.2 else "low" if c <= 0.5 else "medium or lower"
        return f"{word} (≤ {c:.2f})"
    if b <= 0.0 and c >= 1.0:
        return "anything (0–1)"
    mid = (b + c) / 2
    word = ("very low" if mid < 0.2 else "low" if mid < 0.4 else "medium" if mid < 0.6
            else "high" if mid < 0.8 else "very high")
    return f"{word} (about {b:.2f}–{c:.2f})"


def _spatial_word(q: float) -> str:
    if q <= 0.0:
        return "any proportion of"
    word = ("a few of" if q <= 0.2 else "some of" if q <= 0.45 else "half of" if q <= 0.55
            else "most of" if q < 0.85 else "almost all of" if q < 1.0 else "all of")
    return f"{word} (q {q:.2f})"


def _temporal_word(q: float) -> str:
    if q <= 0.0:
        return "at some of"
    if q >= 1.0:
        return "throughout all of"
    word = ("a small part of" if q < 0.35 else "part of" if q < 0.65 else "most of"
            if q < 0.9 else "almost all of")
    return f"in {word} (q {q:.2f})"


def _lags_word(t: tuple[float, float, float, float]) -> str:
    a, b, c, d = t
    lo, hi = max(b, 1.0), c
    span = f"λ {lo:g}" if lo == hi else f"λ {lo:g}–{hi:g}"
    return f"the last instants ({span})" if lo <= 3.0 else f"the earlier instants ({span})"


def describe_rule(rule_base: RuleBase, i: int) -> str:
    """The linguistic printout of rule ``i`` (0-based), e.g. ``IF gap is about 0.10–0.40 m
    AND nPoints is about 3–12 AND width is about 0.05–0.20 m AND P_new (window 3) is high
    (≥ 0.60) in most of (q 0.70) the points at some of the last instants (λ 1–3) THEN
    moving person``."""
    r = rule_base.rules.rule(i)
    text = (f"IF gap is {_range_word(r.gap, 'm', 2, _OPEN_GAP)} "
            f"AND nPoints is {_range_word(r.n_points, '', 0, _OPEN_POINTS)} "
            f"AND width is {_range_word(r.width, 'm', 2, _OPEN_WIDTH)} "
            f"AND P_new (window {r.window}) is {_pnew_word(r.f_s)} in {_spatial_word(r.q_s)} "
            f"the points {_temporal_word(r.q_tau)} {_lags_word(r.f_tau)} "
            f"THEN {'moving person' if r.cls == MP else 'static person'}")
    if rule_base.weights == "W":
        text += f" [confidence {r.confidence:.3g}]"
    return text


def describe_rules(rule_base: RuleBase) -> str:
    """The printout of a whole rule base (header + one numbered rule per paragraph)."""
    lines = []
    if rule_base.description:
        lines.append(rule_base.description)
    many = "rule" if len(rule_base) == 1 else "rules"
    lines.append(f"{len(rule_base)} {many}; method: weights {rule_base.weights}, aggregation "
                 f"{rule_base.aggregation}; lags Λ = {rule_base.lags}, windows w = 0.."
                 f"{rule_base.windows}; quantifier slope {rule_base.slope:g}"
                 + (f"; a person needs max ψ ≥ {rule_base.min_psi:g}" if rule_base.min_psi > 0
                    else ""))
    if rule_base.provenance:
        lines.append("provenance: " + json.dumps(_jsonable(rule_base.provenance), sort_keys=True))
    for i in range(len(rule_base)):
        lines.append("")
        lines.append(f"{i + 1}. {rule_base.names[i]}")
        lines.append("   " + describe_rule(rule_base, i))
    return "\n".join(lines)
