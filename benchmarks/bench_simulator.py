"""Simulator throughput: frames per second for 720-beam scans, per scenario.

Run: ``python benchmarks/bench_simulator.py [--frames N]``. Prints, side by side in one
run, the set-up time (motion of robot and people), the rendering rate (ray casting +
sensor effects + truth), the ray-casting share, and the rate of the dual-laser set-up.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from recordings.simulate import raycast, simulate
from recordings.simulate.laser import raycast_uniform


def bench(scenario: str, frames: int, **params: object) -> dict[str, float]:
    t0 = time.perf_counter()
    run = simulate(scenario, seed=1, **params)
    t1 = time.perf_counter()
    n = min(frames, len(run))
    for i in range(n):
        run.frame(i)
    t2 = time.perf_counter()
    # ray casting alone, same geometry
    f = run.frame(0)
    legs = run.crowd.legs[0].reshape(-1, 2)
    circles = np.concatenate([np.column_stack((legs, np.repeat(run.crowd.leg_radius, 2))), run.world.circles])
    spec = run.lasers[0]
    angles = spec.angles()
    t3 = time.perf_counter()
    for _ in range(n):
        raycast(np.zeros(2), angles, circles, run.world.segments, run.params.range_max)
    t4 = time.perf_counter()
    for _ in range(n):
        raycast_uniform(np.zeros(2), spec.angle_min, spec.angle_increment, spec.beams, circles,
                        run.world.segments, run.params.range_max)
    t5 = time.perf_counter()
    return {"frames_total": len(run), "setup_s": t1 - t0, "fps": n / (t2 - t1),
            "dense_fps": n / (t4 - t3), "culled_fps": n / (t5 - t4),
            "beams": sum(s.beams for s in f.scans),
            "circles": len(circles), "segments": len(run.world.segments)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    print("frames/s: whole frames (ray casting, sensor effects, truth); dense/culled: ray casting "
          "alone, every beam x every object vs. beams inside each object's angle (one laser)")
    print(f"{'scenario':<18}{'frames':>7}{'setup s':>9}{'frames/s':>10}{'dense/s':>9}{'culled/s':>10}"
          f"{'ratio':>7}{'beams':>7}{'circles':>8}{'segments':>9}")
    for name, params in (("office", {}), ("hall", {}), ("corridor", {}),
                         ("hall (dual)", {"lasers": "dual"})):
        r = bench(name.split()[0], args.frames, **params)
        print(f"{name:<18}{r['frames_total']:>7}{r['setup_s']:>9.2f}{r['fps']:>10.0f}"
              f"{r['dense_fps']:>9.0f}{r['culled_fps']:>10.0f}{r['culled_fps'] / r['dense_fps']:>7.1f}"
              f"{r['beams']:>7}{r['circles']:>8}{r['segments']:>9}")
    t0 = time.perf_counter()
    run = simulate("office", seed=1, duration=2)
    list(run)
    print(f"helper simulate('office', seed=1, duration=2) + iterate: {time.perf_counter() - t0:.2f} s "
          f"(bar: < 1 s)")


if __name__ == "__main__":
    main()
