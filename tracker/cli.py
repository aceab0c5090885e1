"""The ``qftrack`` command line: one entry point, subcommands registered by each package.

Each package that offers commands has a ``cli`` module with a ``register(subparsers)``
function; it adds its subparsers and sets ``func`` on each to a function taking the parsed
``argparse.Namespace`` and returning an exit code. Those modules import heavy things lazily,
inside the command functions, so that ``qftrack --help`` stays fast.

Errors: a :class:`recordings.errors.QftrackError` is printed as one line
(``qftrack: error: ...``) with exit code 2; Ctrl-C exits with 130.
"""

from __future__ import annotations

import argparse
import importlib
import sys

__all__ = ["main", "build_parser"]

# Every package's command module, in the order of --help.
COMMAND_MODULES = (
    "recordings.cli",            # info
    "recordings.simulate.cli",   # simulate
    "odometry.cli",              # odometry
    "detection.cli",             # detect
    "detection.rules_cli",       # rules show / rules plot
    "learning.cli",              # examples, learn, experiment
    "tracker.app_cli",           # track, evaluate, plot
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="qftrack",
        description="Detect and track people in 2D laser range scans "
                    "(quantified fuzzy temporal rules, Kalman/IMM filters, JPDA/GNN).")
    from tracker import __version__
    parser.add_argument("--version", action="version", version=f"qftrack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that package offers no commands (yet)
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from recordings.errors import QftrackError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except QftrackError as exc:
        print(f"qftrack: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("qftrack: interrupted; outputs written so far are complete", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
