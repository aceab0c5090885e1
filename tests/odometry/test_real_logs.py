"""The odometry on the real Freiburg SLAM logs (slow: minutes per log): it beats the wheel
odometry and plain KISS-ICP, and its Kümmerle local relation errors stay in their quality band."""

from __future__ import annotations

import pytest

from odometry import poses_for_run
from odometry.metrics import LOCAL_SPAN_S, relation_error
from odometry.relations import load_relations
from recordings import open_run
from tests.conftest import data_file

# data README, local relations: (wheel, plain KISS-ICP with the wheel guess), (m, deg)
TABLE = {"mit-csail": ((0.033, 2.88), (0.053, 1.67)), "intel": ((0.032, 1.70), (0.036, 0.94)),
         "fr079": ((0.065, 2.57), (0.060, 1.71))}
# local relations of LaserOdometry("kiss") when the band was set (session 7, the same before
# and after the replays were removed): translation m ± 2 mm, rotation ° ± 0.05°
BAND = {"mit-csail": (0.0311, 0.464), "intel": (0.0250, 0.690), "fr079": (0.0355, 0.530)}
FILES = {"mit-csail": "slam/mit-csail.clf", "intel": "slam/intel.sort.bag", "fr079": "slam/fr079.sort.bag"}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mit-csail", "intel", "fr079"])
def test_kiss_on_real_logs(name):
    import numpy as np

    rel = load_relations(data_file(f"slam/{name}.relations"))
    with open_run(data_file(FILES[name])) as run:
        frames = list(run)
    S = np.array([f.stamp for f in frames])
    P = np.array([tuple(r.pose) for _, r in poses_for_run(frames, "kiss")])
    W = np.array([tuple(r.pose) for _, r in poses_for_run(frames, "wheel")])
    e = relation_error(S, P, rel, max_span=LOCAL_SPAN_S)
    w = relation_error(S, W, rel, max_span=LOCAL_SPAN_S)
    (tw, rw), (tp, rp) = TABLE[name]
    # beats the wheel odometry (as measured here and as in the table) and plain KISS-ICP
    # (the table) in translation and rotation on every log
    assert e.rot_mean_deg < min(rw, rp, w.rot_mean_deg)
    assert e.trans_mean_m < min(tw, tp, w.trans_mean_m)
    t0, r0 = BAND[name]
    assert abs(e.trans_mean_m - t0) <= 0.002
    assert abs(e.rot_mean_deg - r0) <= 0.05
