"""``qftrack simulate``: write a simulated run (npz, ROS1 bag or ROS2 bag folder).

Examples::

    qftrack simulate --scenario hall --seed 7 --duration 60 --out hall.npz
    qftrack simulate --scenario office --static 5 --lasers dual --out office.bag
    qftrack simulate --scenario corridor --out corridor_ros2      # ROS2 bag folder
    qftrack simulate --list                                      # scenarios and parameters
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from typing import Any

__all__ = ["register", "run_simulate"]

# CLI option -> SimParams field
_OPTIONS: tuple[tuple[str, str, type, str], ...] = (
    ("--rate", "rate_hz", float, "frame rate (Hz), default 10"),
    ("--lasers", "lasers", str, "'360' (one laser, default) or 'dual' (front + rear)"),
    ("--resolution", "resolution_deg", float, "beam spacing (degrees), default 0.5"),
    ("--range-max", "range_max", float, "no return beyond this range (m), default 30"),
    ("--range-noise", "range_noise", float, "Gaussian range noise sigma (m), default 0.01"),
    ("--mixed-pixels", "mixed_pixel_prob", float, "probability of a mixed pixel per depth edge"),
    ("--dropouts", "dropout_prob", float, "probability that a return is lost"),
    ("--people", "n_moving", int, "number of walking people (grouped as the scenario does)"),
    ("--static", "n_static", int, "number of people standing still"),
    ("--speed", "walk_speed", float, "mean walking speed (m/s)"),
    ("--max-group", "max_group", int, "largest group when groups merge"),
    ("--regroup-interval", "regroup_interval", float, "mean time between merges/splits (s); 0 = never"),
    ("--stop-go-interval", "stop_go_interval", float,
     "mean time between a walker stopping as a static person starts walking (s); 0 = never"),
    ("--robot-speed", "robot_speed", float, "robot speed while driving (m/s)"),
    ("--robot-moving", "moving_fraction", float, "fraction of the run the robot drives"),
    ("--clutter", "clutter", float, "scale of the furniture and bin counts (0 = none)"),
)


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def _key_value(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        parsed = ast.literal_eval(value)
    except (ValueError, SyntaxError):
        parsed = value
    return key.strip().replace("-", "_"), parsed


def register(sub: Any) -> None:
    """Add ``qftrack simulate`` to the subparsers."""
    from recordings.simulate.scenarios import SCENARIOS

    p = sub.add_parser(
        "simulate", help="write a simulated run with exact ground truth",
        description="Simulate laser scans of people walking among furniture (office, hall, "
                    "corridor) with exact ground truth, and write the run (.npz, .bag, or a ROS2 "
                    "bag folder: a path without suffix, or *.db3 / *.mcap).")
    p.add_argument("--scenario", choices=sorted(SCENARIOS), help="the scenario")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--duration", type=float, default=None, help="run length (s); default: the scenario's")
    p.add_argument("--out", help="output path: run.npz, run.bag, a folder name (ROS2), x.db3 or x.mcap")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    for flag, _field, typ, text in _OPTIONS:
        p.add_argument(flag, type=typ, default=None, help=text)
    p.add_argument("--groups", type=_ints, default=None, metavar="N,N,...",
                   help="initial group sizes of the walkers, e.g. 6,2,1,1")
    p.add_argument("--leg-radius", type=_floats, default=None, metavar="MIN,MAX",
                   help="leg radius range (m), e.g. 0.05,0.08")
    p.add_argument("--set", type=_key_value, action="append", default=[], metavar="KEY=VALUE",
                   help="any other simulation parameter (see --list), e.g. --set odom_rot_bias=0.02")
    p.add_argument("--list", action="store_true", help="list the scenarios and their parameters, then exit")
    p.add_argument("--json", action="store_true", help="with --list: print JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_simulate)


def _list(as_json: bool) -> int:
    from recordings.simulate.scenarios import SCENARIOS

    table = {name: {"description": sc.description, "params": sc.params()} for name, sc in SCENARIOS.items()}
    if as_json:
        print(json.dumps(table, indent=2, default=list))
        return 0
    for name, entry in table.items():
        print(f"{name}: {entry['description']}")
        for key, value in entry["params"].items():
            print(f"    {key} = {value!r}")
    return 0


def run_simulate(args: argparse.Namespace) -> int:
    """Simulate and write a run; returns the exit code."""
    if args.list:
        return _list(args.json)
    from recordings.errors import RecordingError

    if not args.scenario or not args.out:
        raise RecordingError("qftrack simulate needs --scenario and --out (or --list)")
    params: dict[str, Any] = {}
    for flag, field, _typ, _text in _OPTIONS:
        value = getattr(args, flag.lstrip("-").replace("-", "_"))
        if value is not None:
            params[field] = value
    if args.groups is not None:
        params["group_sizes"] = args.groups
    if args.leg_radius is not None:
        if len(args.leg_radius) == 1:
            args.leg_radius = args.leg_radius * 2
        params["leg_radius"] = args.leg_radius
    for key, value in args.set:
        params[key] = value

    from tqdm import tqdm

    from recordings.readers import write_run
    from recordings.simulate.run import simulate

    run = simulate(args.scenario, seed=args.seed, duration=args.duration, **params)
    frames = tqdm(run, total=len(run), unit="frame", desc=f"simulate {args.scenario}",
                  disable=args.quiet or None, file=sys.stderr)
    n = write_run(args.out, frames, overwrite=args.overwrite)
    print(f"wrote {n} frames ({run.info.duration_s:.1f} s, scenario {args.scenario}, seed {args.seed}) "
          f"to {args.out}")
    return 0
