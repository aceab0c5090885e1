"""Registration on simulated runs beats the drifting wheel odometry (ATE)."""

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


@pytest.mark.parametrize("scenario, seed, duration", [("hall", 3, 20.0), ("corridor", 1, 15.0)])
def test_kiss_ate_below_wheel_ate(scenario, seed, duration):
    frames = list(simulate(scenario, seed=seed, duration=duration))
    e_wheel, _, _ = ate_of(frames, "wheel")
    e_kiss, P, T = ate_of(frames, "kiss")
    assert e_kiss < e_wheel
    # all modes share the simulator's world frame (anchor "auto")
    assert np.allclose(P[0], T[0])
    e_truth, _, _ = ate_of(frames, "truth")
    assert e_truth == pytest.approx(0.0, abs=1e-9)
