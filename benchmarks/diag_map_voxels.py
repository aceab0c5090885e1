"""What KISS-ICP's local map holds on a long simulated hall run (issue 8's memory; not a benchmark).

    nice python benchmarks/diag_map_voxels.py [--mode pipeline|truthmask] [--no-mixed-pixels]
        [--seed 4] [--duration 3600] [--at 5000,9000,13500]

Runs the pipeline (``--mode pipeline``: its people mask from the previous frame's QFTR legs) or the
odometry alone with a perfect people mask (``--mode truthmask``: every beam the simulator says hit a
person's leg is left out), brings the map's points into the simulator's world with the odometry's
anchor, and prints at each ``--at`` frame the map's voxels and the share of them more than 0.25 m
from every wall and furniture surface (the floor: points of people and of mixed pixels, not of
the static world). ``--no-mixed-pixels`` simulates without the depth-edge mixed pixels.
Session 5 (hall seed 4, frame 13 500): pipeline 40 640 voxels, 85 % on the floor; perfect mask
40 066 / 86 %; no mixed pixels 24 793 / 90 %; both 2 520 / 0 %.
Session 6, with ``[odometry] map_forget_after = 60`` (voxels not hit for 60 s are forgotten):
pipeline 8 074 / 9 839 / 7 909 voxels at frames 5 000 / 9 000 / 13 500 (was 26 886 / 32 766 /
40 640), 80 / 73 / 85 % on the floor: what stays is the junk of the last minute.
"""

from __future__ import annotations

import argparse

import numpy as np


def floor_share(odo, world) -> tuple[int, int]:
    """(voxels, voxels more than 0.25 m from every surface) of ``odo``'s KISS-ICP map."""
    pts = odo._kiss.local_map.point_cloud()[:, :2]
    if not len(pts):
        return 0, 0
    a = odo._anchor
    c, s = np.cos(a.theta), np.sin(a.theta)
    w = np.column_stack([a.x + c * pts[:, 0] - s * pts[:, 1], a.y + s * pts[:, 0] + c * pts[:, 1]])
    d, _ = world.nearest(w)
    cells = np.floor(pts / odo.config.voxel_size).astype(np.int64)
    _, inv = np.unique(cells, axis=0, return_inverse=True)
    inv = inv.ravel()
    dv = np.full(int(inv.max()) + 1, np.inf)
    np.minimum.at(dv, inv, d)
    return len(dv), int((dv >= 0.25).sum())


def main() -> None:
    from odometry import LaserOdometry, OdometryConfig
    from recordings.simulate import simulate
    from tracker.app.pipeline import Pipeline

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=("pipeline", "truthmask"), default="pipeline")
    ap.add_argument("--no-mixed-pixels", action="store_true")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--at", default="5000,9000,13500")
    args = ap.parse_args()
    at = sorted(int(a) for a in args.at.split(","))
    run = simulate("hall", seed=args.seed, duration=args.duration,
                   **({"mixed_pixel_prob": 0.0} if args.no_mixed_pixels else {}))
    if args.mode == "truthmask":
        odo = LaserOdometry("kiss", OdometryConfig())
    else:
        pipe = Pipeline()
        odo = pipe.odometry
    for k, frame in enumerate(run):
        if args.mode == "truthmask":
            odo.register(frame, exclude=np.isin(frame.merged().beam_class, (1, 2)))
        else:
            pipe.step(frame)
        if k in at:
            n, floor = floor_share(odo, run.world)
            print(f"{args.mode}{', no mixed pixels' if args.no_mixed_pixels else ''} frame {k}: "
                  f"voxels {n}, more than 0.25 m from every surface {floor} ({100 * floor / max(n, 1):.1f} %)",
                  flush=True)
        if k >= at[-1]:
            break


if __name__ == "__main__":
    main()
