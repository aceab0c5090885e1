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


def test_aided_legs_at_once_equal_leg_by_leg():
    import numpy as np

    from tracker.config import TrackerConfig
    from tracker.pipeline import TrackingStage
    from tracker.types import LegMeasurement

    from .test_pipeline_stages import _track

    cfg = _config()
    stage = TrackingStage(TrackerConfig(), cfg.pipeline)
    rng = np.random.default_rng(5)
    chosen = 0
    for k in range(30):
        stage._tracks = [_track(*rng.uniform(-3, 3, 2), *rng.uniform(-1, 1, 2),
                                confirmed=bool(rng.random() < 0.8), moving=bool(rng.random() < 0.7))
                         for _ in range(int(rng.integers(0, 5)))]
        stage._stamp = 10.0
        pool = [LegMeasurement(float(x), float(y), None, 0.5) for x, y in rng.uniform(-3.5, 3.5, (12, 2))]
        a = stage.aided_legs(pool, 10.0 + 0.1 * (k % 3))
        b = stage._aided_legs_reference(pool, 10.0 + 0.1 * (k % 3))
        assert [id(m) for m in a] == [id(m) for m in b]
        chosen += len(a)
    assert chosen > 0
    assert stage.aided_legs([], 10.1) == []
