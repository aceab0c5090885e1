"""Registration on simulated runs: beats the drifting wheel odometry, and stays in the quality
band of its fixed seeds (ATE, m)."""

from __future__ import annotations

import numpy as np
import pytest

from odometry import poses_for_run
from odometry.metrics import ate
from recordings.simulate import simulate


def ate_of(frames, mode):
    P = np.array([tuple(r.pose) for _, r in poses_for_run(frames, mode)])
    T = np.array([f.truth.robot_pose for f in frames])
    return ate(P, T), P, T


# (scenario, seed, duration s): the ATE of "kiss" measured when the band was set (session 7:
# 0.00555 m / 0.01328 m, the same before and after the replays were removed) and the band around it
@pytest.mark.parametrize("scenario, seed, duration, band", [
    ("hall", 3, 20.0, (0.0045, 0.0066)),
    ("corridor", 1, 15.0, (0.0113, 0.0153)),
])
def test_kiss_ate_below_wheel_ate_and_in_its_band(scenario, seed, duration, band):
    frames = list(simulate(scenario, seed=seed, duration=duration))
    e_wheel, _, _ = ate_of(frames, "wheel")
    e_kiss, P, T = ate_of(frames, "kiss")
    assert e_kiss < e_wheel
    assert band[0] <= e_kiss <= band[1]
    # all modes share the simulator's world frame (anchor "auto")
    assert np.allclose(P[0], T[0])
    e_truth, _, _ = ate_of(frames, "truth")
    assert e_truth == pytest.approx(0.0, abs=1e-9)
