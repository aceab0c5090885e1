"""``qftrack rules show FILE`` and ``qftrack rules plot FILE --out PNG``."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the ``rules`` command with its ``show`` and ``plot`` subcommands."""
    p = sub.add_parser("rules", help="show or plot a QFTR rule file",
                       description="Inspect a QFTR rule base (JSON rule file).")
    rsub = p.add_subparsers(dest="rules_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    show = rsub.add_parser("show", help="print the rules in words (IF gap is ... THEN ...)")
    show.add_argument("file", nargs="?", default=None,
                      help="rule file (default: the rule base qftrack detect uses)")
    show.add_argument("--json", action="store_true", help="print the validated JSON instead")
    show.set_defaults(func=_show)

    plot = rsub.add_parser("plot", help="plot membership functions (paper Fig. 4 style)")
    plot.add_argument("file", nargs="?", default=None,
                      help="rule file (default: the rule base qftrack detect uses)")
    plot.add_argument("--out", required=True, help="output image (PNG, PDF, SVG)")
    plot.add_argument("--rules", default=None,
                      help="comma-separated 1-based rule numbers to plot (default: the first 12)")
    plot.add_argument("--max-rules", type=int, default=12, help="at most this many rows")
    plot.set_defaults(func=_plot)


def _load(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from detection.rules import default_rules_path, load_rules

    return load_rules(args.file if args.file else default_rules_path())


def _show(args: argparse.Namespace) -> int:
    import json

    from detection.rules import describe_rules, rules_to_dict

    base = _load(args)
    if args.json:
        print(json.dumps(rules_to_dict(base), indent=2))
    else:
        print(describe_rules(base))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from detection.rule_plots import plot_rule_base
    from detection.rules import RuleFileError

    base = _load(args)
    rows = None
    if args.rules:
        try:
            rows = [int(v) - 1 for v in args.rules.split(",") if v.strip()]
        except ValueError:
            raise RuleFileError(f"--rules {args.rules!r}: expected comma-separated numbers") from None
        bad = [r + 1 for r in rows if not 0 <= r < len(base)]
        if bad:
            raise RuleFileError(f"--rules: no rule {bad[0]} (the file has {len(base)} rules)")
    if args.max_rules < 1:
        raise RuleFileError("--max-rules must be at least 1")
    path = plot_rule_base(base, args.out, rules=rows, max_rules=args.max_rules)
    print(f"wrote {path}")
    return 0
