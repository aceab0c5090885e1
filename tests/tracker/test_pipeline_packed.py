"""The pipeline's cheaper paths for the tracking process: the compiled people mask and the legs
packed straight from the segment values (the same values as the objects they replace)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from detection.cli import segment_values
from recordings.simulate import simulate
from tracker._pipeline_kernels import people_mask, people_mask_numpy
from tracker.pipeline import Pipeline, _legs_of_values, _pack_legs, _pool_of_values, _world_legs, run_pipeline

from .test_pipeline import _config


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_people_mask_is_the_numpy_loop(seed):
    rng = np.random.default_rng(seed)
    inside = 0
    for _ in range(200):
        n, k = int(rng.integers(0, 400)), int(rng.integers(0, 7))
        x, y = rng.normal(0, 2, n), rng.normal(0, 2, n)
        x[rng.random(n) < 0.1] = np.nan  # no return
        valid = rng.random(n) < 0.9
        legs = rng.normal(0, 2, (k, 2))
        if n and k:  # a beam exactly on the radius, one just outside
            legs[0] = (x[0] if np.isfinite(x[0]) else 0.0, 0.0)
            y[0] = 0.35
            if n > 1:
                x[1], y[1] = legs[0, 0], np.nextafter(0.35, 1.0)
        want = people_mask_numpy(x, y, valid, legs, 0.35 ** 2)
        got = people_mask(x, y, valid, legs, 0.35 ** 2)
        if not want.any():
            assert got is None
        else:
            assert got is not None and np.array_equal(got, want)
            inside += int(want.sum())
    assert inside > 50


def test_legs_and_aid_pool_from_segment_values_are_the_packed_objects():
    """``Pipeline.detect(pack=True)`` sends the legs made of the segment values; the tracking
    process makes the aid pool of them: the same tuples as packing the objects."""
    pipe = Pipeline(_config())
    packed = Pipeline(_config())
    legs = pool = 0
    for frame in simulate("hall", seed=36, duration=3):
        f = pipe.front(frame)
        g = packed.front(frame, pack=True)
        assert g.measurements is None and g.aid_pool is None
        assert g.packed is None  # SegmentPacket: the columns and legs made by the tracking process
        columns = pickle.loads(pickle.dumps(g.values, protocol=pickle.HIGHEST_PROTOCOL)).columns()
        values = columns.values()  # the tuples as the tracking process makes them
        assert repr(values) == repr(segment_values(f.detections))  # (repr: NaN = NaN)
        assert [tuple(map(type, v)) for v in values] == [tuple(map(type, v)) for v in segment_values(f.detections)]
        assert _legs_of_values(values) == columns.legs() == _pack_legs(f.measurements)
        assert repr(g.values.columns().values()) == repr(values)  # unpickled or not
        assert _pool_of_values(values, pipe.config.pipeline) == _pack_legs(f.aid_pool)
        assert repr(f.detections.segment_columns().values()) == repr(values)  # from the records
        assert np.array_equal(_world_legs(pipe._legs[-1]), _world_legs(packed._legs[-1]))
        legs, pool = legs + len(f.measurements), pool + len(f.aid_pool)
        pipe.tracking.step(f.measurements, f.aid_pool, frame.stamp, f.pose[:2])
    assert legs > 20 and pool > 5
    assert _pool_of_values(g.values.columns().values(), _config(aid_radius=0.0).pipeline) == []


class _Run:
    """Frames of a simulated run seen without truth (nothing comes back from the tracking
    process: the packed path); ``stop_at``: Ctrl-C when that frame is asked for."""

    def __init__(self, frames, run, stop_at=None):
        import dataclasses

        self.frames, self.path, self.stop_at = frames, run.path, stop_at
        self.info = dataclasses.replace(run.info, has_truth=False)

    def __iter__(self):
        for k, f in enumerate(self.frames):
            if k == self.stop_at:
                raise KeyboardInterrupt
            yield f


def test_ctrl_c_on_the_packed_path_keeps_the_one_process_bytes_so_far(tmp_path):
    run = simulate("hall", seed=39, duration=2)
    frames = list(run)
    with pytest.raises(KeyboardInterrupt):
        run_pipeline(_Run(frames, run, stop_at=9), tmp_path / "two", _config(workers=2))
    run_pipeline(_Run(frames, run), tmp_path / "one", _config(workers=1), max_frames=9)
    for name in ("poses.csv", "segments.csv", "tracks.csv"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name
    assert len((tmp_path / "two" / "poses.csv").read_text().splitlines()) == 10  # header + 9


def test_a_tracking_error_on_the_packed_path_is_reported(tmp_path):
    import dataclasses

    from tracker.errors import TrackerError

    run = simulate("hall", seed=38, duration=2)
    frames = list(run)
    frames[6] = dataclasses.replace(frames[6], stamp=frames[2].stamp)  # time runs backwards
    with pytest.raises(TrackerError, match="does not come after the previous stamp"):
        run_pipeline(_Run(frames, run), tmp_path, _config(workers=2))
    rows = (tmp_path / "poses.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(6))  # the frames before it


def test_the_tracking_process_trims_its_heap_every_heap_trim_interval_frames(tmp_path, monkeypatch):
    import dataclasses
    import os

    from odometry import heap

    if "fork" not in __import__("multiprocessing").get_all_start_methods():
        pytest.skip("the patched trim reaches the tracking process only through fork")
    log = tmp_path / "trims.txt"
    real = heap.trim_heap

    def counted() -> bool:
        with open(log, "a") as f:
            f.write(f"{os.getpid()}\n")
        return real()

    # the tracking process imports trim_heap from odometry.heap when it starts (the main
    # process's odometry took its own reference at import; reserve_map's trim is counted there)
    monkeypatch.setattr(heap, "trim_heap", counted)
    run = simulate("hall", seed=40, duration=2)
    frames = list(run)
    cfg = _config(workers=2)
    cfg.sections["odometry"] = dataclasses.replace(cfg.odometry, heap_trim_interval=4)
    run_pipeline(_Run(frames, run), tmp_path / "two", cfg)
    pids = [p for p in log.read_text().split() if int(p) != os.getpid()]
    assert len(pids) == len(frames) // 4 and len(set(pids)) == 1
    run_pipeline(_Run(frames, run), tmp_path / "one", _config(workers=1))
    for name in ("poses.csv", "segments.csv", "tracks.csv"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name


@pytest.mark.parametrize("batch", [1, 3])
def test_frames_batched_to_the_tracking_process_give_the_one_process_bytes(tmp_path, monkeypatch, batch):
    """The frames sent without reply go to the tracking process ``_TrackingWorker.batch`` at a
    time (2 by default, the other tests); any batch writes the same files, the last partial
    batch included (21 frames)."""
    from tracker import pipeline

    monkeypatch.setattr(pipeline._TrackingWorker, "batch", batch)
    run = simulate("hall", seed=37, duration=2)
    frames = list(run)
    run_pipeline(_Run(frames, run), tmp_path / "two", _config(workers=2))
    run_pipeline(_Run(frames, run), tmp_path / "one", _config(workers=1))
    for name in ("poses.csv", "segments.csv", "tracks.csv"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name
    assert len((tmp_path / "two" / "poses.csv").read_text().splitlines()) == 22  # header + 21


def test_the_scan_sent_as_bytes_makes_the_scan_arrays_of_the_frame():
    """_PolarScan (the merged scan sent to the tracking process): pickled and made into
    arrays there, the bits of _scan_arrays of the frame (NaN where no return)."""
    from tracker.pipeline import _PolarScan, _scan_arrays

    run = simulate("hall", seed=5, duration=1.0)
    n = 0
    for k, frame in enumerate(run):
        pose = (0.5 * k, -0.25, 0.1 * k - 0.3)
        want = _scan_arrays(frame, pose)
        back = pickle.loads(pickle.dumps(_PolarScan(frame, pose), protocol=pickle.HIGHEST_PROTOCOL))
        got = back.arrays()
        assert got[0] == want[0]
        for a, b in zip(got[1:], want[1:]):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
        n += int(np.isnan(got[2]).sum())
    assert n > 0  # (beams without return were there)


@pytest.mark.parametrize("seed", range(3))
def test_the_people_mask_with_the_legs_transform_inside_is_the_two_steps(seed):
    """people_mask_xy: the legs brought into the robot frame by transform_points, then
    people_mask, in one compiled call: the same booleans (beams on the radius included)."""
    from recordings.model import invert_pose, transform_points
    from tracker._pipeline_kernels import people_mask_xy

    rng = np.random.default_rng(seed)
    inside = 0
    for _ in range(200):
        n, k = int(rng.integers(0, 400)), int(rng.integers(0, 7))
        xy = rng.normal(0, 2, (n, 2))
        xy[rng.random(n) < 0.1] = np.nan  # no return
        valid = rng.random(n) < 0.9
        world = rng.normal(0, 2, (k, 2)) + 5.0
        pose = invert_pose((5.0 + float(rng.normal()), 5.0 + float(rng.normal()),
                            float(rng.uniform(-4, 4))))
        legs = transform_points(pose, world)
        if n and k and np.isfinite(xy[0, 0]):  # a beam exactly on the radius
            xy[0] = (legs[0, 0], legs[0, 1] + 0.35)
        want = people_mask(xy[:, 0], xy[:, 1], valid, legs, 0.35 ** 2)
        got = people_mask_xy(xy, valid, world, pose, 0.35 ** 2)
        if want is None:
            assert got is None
        else:
            assert got is not None and np.array_equal(got, want)
            inside += int(want.sum())
    assert inside > 50


@pytest.mark.parametrize("seed", range(2))
def test_the_people_mask_of_a_packets_legs_is_the_mask_of_their_world_centres(seed):
    """people_mask_legs: the packet's leg centres made in the world inside the mask's call,
    the same booleans as people_mask_xy of SegmentPacket.leg_xy (beams put on the radius of
    a leg included); a packet without legs gives no mask."""
    from recordings.model import invert_pose, transform_points
    from tracker._pipeline_kernels import packet_legs_ok, people_mask_legs, people_mask_xy

    rng = np.random.default_rng(seed)
    run = simulate("hall", seed=45 + seed, duration=2)
    pipe = Pipeline(_config())
    tried = 0
    for frame in run:
        f = pipe.front(frame, pack=True)
        packet = f.values
        assert packet_legs_ok(packet)
        world = packet.leg_xy()
        scan = frame.merged()
        xy = scan.xy.copy()
        pose = invert_pose((f.pose[0] + 0.05, f.pose[1] - 0.03, f.pose[2] + 0.01))
        robot = transform_points(pose, world) if len(world) else np.zeros((0, 2))
        for q in range(len(robot)):  # beams on the radius
            i = int(rng.integers(len(xy)))
            a = rng.uniform(0.0, 2 * np.pi)
            xy[i] = robot[q] + 0.35 * np.array([np.cos(a), np.sin(a)])
        want = people_mask_xy(xy, scan.valid, world, pose, 0.35 ** 2)
        got = people_mask_legs(xy, scan.valid, packet, pose, 0.35 ** 2)
        assert (got is None) == (want is None) and (got is None or np.array_equal(got, want))
        tried += want is not None
    assert tried > 5
    none = dataclasses_replace_codes(packet)
    assert people_mask_legs(scan.xy, scan.valid, none, pose, 0.35 ** 2) is None


def dataclasses_replace_codes(packet):
    """The packet with every candidate classified "so" (no legs)."""
    import copy

    p = copy.copy(packet)
    p.codes = np.zeros_like(packet.codes)
    return p
