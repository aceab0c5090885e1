"""Speed-only changes of the pipeline (issue 8): the registration-only pipeline of the
odometry process registers what the full one does."""

from __future__ import annotations

import dataclasses

from recordings.simulate import simulate
from tracker.pipeline import Pipeline

from .test_pipeline import _config


def test_a_registration_only_pipeline_registers_the_same_poses():
    cfg = _config()
    cfg.pipeline = dataclasses.replace(cfg.pipeline, mask_lag=2)
    full, reg = Pipeline(cfg), Pipeline(cfg, detect=False)
    assert reg.detector is None and reg.tracker is None and full.detector is not None
    poses = 0
    for k, f in enumerate(simulate("hall", seed=4, duration=2.0)):
        if k == 10:  # a reset (gap) on both sides
            full._reset_front()
            reg._reset_front()
        reg._exclude_xy = full._legs[0] if len(full._legs) == full._legs.maxlen else full._exclude_xy[:0]
        r = full.front(f)
        assert reg.register(f) == (r.pose, r.pose_flags)
        poses += 1
    assert poses >= 15
    reg.reset()  # no tracker to reset


def test_the_odometry_process_keeps_the_merged_scan_it_is_sent():
    import pickle

    import numpy as np

    from tracker.pipeline import _keep_merged

    f = next(iter(simulate("hall", seed=4, duration=0.3)))
    m = f.merged()
    back = pickle.loads(pickle.dumps(f))
    assert "_merged" not in back.__dict__  # a pickled Frame drops its cache
    sent = pickle.loads(pickle.dumps(m))
    _keep_merged(back, sent)
    assert back.merged() is sent
    for name in ("bearing", "ranges", "xy", "valid"):
        np.testing.assert_array_equal(getattr(back.merged(), name), getattr(m, name))
    assert not back.merged().xy.flags.writeable
