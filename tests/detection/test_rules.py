"""Rule files: round trip, validation errors naming rule and field, printout, CLI, plots."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from detection.qftr import MP, SP, Rule, RuleArrays
from detection.rules import (FORMAT_VERSION, RuleBase, RuleFileError, default_rules_path,
                             describe_rule, describe_rules, handmade_rules_path, load_rules,
                             parse_rules, rules_to_dict, save_rules)
from recordings.errors import QftrackError


def main(argv: list[str]) -> int:
    """The ``qftrack`` dispatch for the ``rules`` command only (the lead's ``tracker.cli.main``
    does the same for every package: a QftrackError becomes one line on stderr, exit code 2)."""
    import argparse
    import sys

    from detection.rules_cli import register

    parser = argparse.ArgumentParser(prog="qftrack")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except QftrackError as exc:
        print(f"qftrack: error: {exc}", file=sys.stderr)
        return 2


def _base() -> RuleBase:
    rules = RuleArrays.from_rules([
        Rule(gap=(0.05, 0.1, 0.4, 0.6), n_points=(2, 3, 12, 15), width=(0.02, 0.05, 0.2, 0.25),
             window=3, f_s=(0.4, 0.6, 1.0, 1.0), q_s=0.7, q_tau=0.5, f_tau=(0.0, 1.0, 3.0, 5.0),
             cls=MP, confidence=0.9),
        Rule(gap=(0.1, 0.1, 0.5, 0.9), n_points=(1, 2, 6, 8), width=(0.0, 0.0, 0.1, 0.2),
             window=0, f_s=(0.0, 0.0, 0.2, 0.3), q_s=0.95, q_tau=1.0, f_tau=(0.0, 1.0, 10.0, 10.0),
             cls=SP, confidence=1.0 / 3.0)])
    return RuleBase(rules=rules, weights="W", aggregation="M", lags=10, windows=4,
                    provenance={"seed": 7, "method": "TMW", "scores": np.array([0.5, 0.25])},
                    names=["mp near", "sp"], description="test rules")


def _write(tmp_path: Path, data: object) -> Path:
    p = tmp_path / "rules.json"
    p.write_text(json.dumps(data))
    return p


def test_round_trip_is_exact(tmp_path: Path) -> None:
    base = _base()
    path = save_rules(tmp_path / "sub" / "r.json", base)
    back = load_rules(path)
    for name in ("gap", "n_points", "width", "window", "f_s", "q_s", "q_tau", "f_tau", "cls",
                 "confidence"):
        np.testing.assert_array_equal(getattr(back.rules, name), getattr(base.rules, name))
    assert (back.weights, back.aggregation, back.lags, back.windows, back.slope) == ("W", "M", 10, 4, 0.2)
    assert back.names == ["mp near", "sp"]
    assert back.provenance == {"seed": 7, "method": "TMW", "scores": [0.5, 0.25]}
    assert back.description == "test rules"
    assert json.loads(path.read_text())["format_version"] == FORMAT_VERSION
    assert not list((tmp_path / "sub").glob("*.tmp"))  # atomic write left nothing behind


BAD = [
    (lambda d: d.update(format_version=2), "field 'format_version': unknown format_version 2"),
    (lambda d: d.pop("format_version"), "no 'format_version'"),
    (lambda d: d["rules"][1].update(f_s=[0.5, 0.2, 0.8, 1.0]),
     r"rule 2 'sp', field 'f_s': trapezoid \[0.5, 0.2, 0.8, 1\] out of order"),
    (lambda d: d["rules"][0].update(window=5), r"rule 1 'mp near', field 'window': 5 out of range 0..4"),
    (lambda d: d["rules"][0].update({"class": "so"}), r"rule 1 'mp near', field 'class': class must be 'mp' or 'sp'"),
    (lambda d: d["rules"][0].update(q_s=1.5), r"rule 1 'mp near', field 'q_s': 1.5 not in \[0, 1\]"),
    (lambda d: d["rules"][0].update(q_tau="some"), r"field 'q_tau': expected a number"),
    (lambda d: d["rules"][0].update(gap=[0, 1, 2]), r"field 'gap': expected a trapezoid"),
    (lambda d: d["rules"][0].update(width=[0, 1, 2, float("nan")]), r"field 'width': nan is not finite"),
    (lambda d: d["rules"][0].pop("f_tau"), r"rule 1 'mp near', field 'f_tau': missing"),
    (lambda d: d["rules"][0].update(colour="red"), r"rule 1 'mp near': unknown field\(s\) \['colour'\]"),
    (lambda d: d["method"].update(weights="X"), r"field 'method.weights': weights must be"),
    (lambda d: d["method"].update(aggregation="S"), r"field 'method.aggregation'"),
    (lambda d: d.update(windows=-1), r"field 'windows': -1 out of range"),
    (lambda d: d["method"].update(min_psi=-0.5), r"field 'method.min_psi': -0.5 is negative"),
    (lambda d: d["method"].update(min_psi="high"), r"field 'method.min_psi': expected a number"),
    (lambda d: d["method"].update(threshold=1), r"field 'method': unknown method option"),
    (lambda d: d.update(rules={}), r"field 'rules': expected a list"),
    (lambda d: d["rules"][0].update(window=True), r"field 'window': expected an integer"),
]


@pytest.mark.parametrize("mutate, message", BAD)
def test_validation_names_rule_and_field(tmp_path: Path, mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    data = copy.deepcopy(rules_to_dict(_base()))
    mutate(data)
    path = tmp_path / "rules.json"
    path.write_text(json.dumps(data))  # NaN is written as NaN (json allows it on write)
    with pytest.raises(RuleFileError, match=message) as info:
        load_rules(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, QftrackError)


def test_min_psi_is_saved_and_defaults_to_zero(tmp_path: Path) -> None:
    base = _base()
    assert base.min_psi == 0.0
    base.min_psi = 1e-3
    path = save_rules(tmp_path / "t.json", base)
    assert json.loads(path.read_text())["method"]["min_psi"] == 1e-3
    back = load_rules(path)
    assert back.min_psi == 1e-3
    assert "a person needs max ψ ≥ 0.001" in describe_rules(back)
    # files without the field (older files, the hand-made one) read as 0: the paper's inference
    data = rules_to_dict(_base())
    del data["method"]["min_psi"]
    assert load_rules(_write(tmp_path, data)).min_psi == 0.0
    assert load_rules(handmade_rules_path()).min_psi >= 0.0
    base.min_psi = float("nan")
    with pytest.raises(RuleFileError, match="method.min_psi"):
        save_rules(tmp_path / "bad.json", base)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(RuleFileError, match="no such rule file"):
        load_rules(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format_version": 1,\n "rules": [}')
    with pytest.raises(RuleFileError, match="line 2: not valid JSON"):
        load_rules(bad)
    with pytest.raises(RuleFileError, match="a rule file is a JSON object"):
        parse_rules([1, 2], "x.json")


def test_save_refuses_invalid_rule_base(tmp_path: Path) -> None:
    base = _base()
    base.rules.n_points[1] = (5, 4, 6, 8)
    with pytest.raises(RuleFileError, match="rule 2 'sp', field 'n_points': trapezoid"):
        save_rules(tmp_path / "r.json", base)
    assert not (tmp_path / "r.json").exists()


def test_linguistic_printout() -> None:
    base = _base()
    text = describe_rule(base, 0)
    assert text.startswith("IF gap is about 0.10–0.40 m AND nPoints is about 3–12 AND width is "
                           "about 0.05–0.20 m AND P_new (window 3) is high (≥ 0.60) in most of "
                           "(q 0.70) the points in part of (q 0.50) the last instants (λ 1–3) "
                           "THEN moving person")
    assert text.endswith("[confidence 0.9]")
    text2 = describe_rule(base, 1)
    assert "width is at most about 0.10 m" in text2
    assert "P_new (window 0) is very low (≤ 0.20)" in text2
    assert "throughout all of the last instants (λ 1–10) THEN static person" in text2
    whole = describe_rules(base)
    assert "2 rules; method: weights W, aggregation M" in whole and "2. sp" in whole


def test_handmade_rules_ship_and_validate() -> None:
    path = handmade_rules_path()
    assert path.is_file() and path.parent.name == "data"
    base = load_rules(path)
    assert len(base) >= 1
    assert base.provenance.get("kind") == "hand-made"
    assert "hand" in base.description.lower()
    assert base.rules.problems(windows=base.windows + 1) == []
    assert default_rules_path().is_file()


def test_cli_show_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = save_rules(tmp_path / "r.json", _base())
    assert main(["rules", "show", str(path)]) == 0
    out = capsys.readouterr().out
    assert "IF gap is about 0.10–0.40 m" in out and "THEN static person" in out
    assert main(["rules", "show", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rules"][1]["class"] == "sp"
    png = tmp_path / "plots" / "rules.png"
    assert main(["rules", "plot", str(path), "--out", str(png), "--rules", "2"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    # bad input: one line, exit code 2
    assert main(["rules", "plot", str(path), "--out", str(png), "--rules", "7"]) == 2
    assert "no rule 7" in capsys.readouterr().err
    bad = _write(tmp_path, {"format_version": 9, "rules": []})
    assert main(["rules", "show", str(bad)]) == 2
    assert "unknown format_version 9" in capsys.readouterr().err


def test_default_rule_base_shows(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rules", "show"]) == 0
    assert "THEN moving person" in capsys.readouterr().out


def test_installed_command_reports_bad_file_in_one_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    bad = _write(tmp_path, {"format_version": 1, "rules": [{"class": "mp"}]})
    exe = Path(sys.executable).with_name("qftrack")
    proc = subprocess.run([str(exe), "rules", "show", str(bad)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "qftrack: error:" in proc.stderr and "rule 1" in proc.stderr
