"""Tracker benchmark (issue 7): simulated `hall` runs fed with the oracle legs.

Prints, per run and in total, CLEAR MOT (MOTA, MOTP, IDF1, switches, FP, FN), OSPA/GOSPA and
moving/static state accuracy of qftrack with JPDA and with GNN, and side by side in the
same run a Stone Soup tracker (Kalman predictor/updater, PDAHypothesiser, JPDA data
associator, MultiMeasurementInitiator, MultiTargetMixtureTracker) on the same person
candidates (legs paired by ``tracker.legs.person_candidates``), with the frames per second
of both and their ratio (qftrack is also run there with the other association level, so that
the comparison on the very candidates Stone Soup is given is printed too). Bars: MOTA >= 0.9 and state accuracy >= 0.9 with JPDA; qftrack's
MOTA >= Stone Soup's; speed >= 10x.

Tracking cost (issue 7, goal 2): CPU milliseconds per ``MultiTargetTracker.step`` (best of
``--cost-repeats``) on the oracle legs of hall seed ``--cost-seed`` and on the very inputs the
end-to-end pipeline gives the tracker (hall seed 3, 30 s, KISS-ICP poses, QFTR detections;
recorded through ``tracker.app.pipeline.Pipeline``). With ``--baseline REV`` the ``tracker``
package of git revision REV (e.g. 541b41a, before the speed work) is exported to a temporary
folder and timed on the same inputs, with the same configuration, in a subprocess of the
same run: before / after / ratio.

Truth persons evaluated per frame: those with a visible leg within the last second
(``tracker.app.oracle.RecentTruth``); the figures with "visible now" truth are printed too, and
beside every MOTA a second figure (not the bar): the persons with a visible leg in the frame
as truth and every other person as *don't care* (MOTChallenge-style ignore: not a miss, and a
track on one is neither a match nor a false positive; ``TrackingEvaluator.add_frame(...,
dont_care=)``). Rows "legs" / "candidates": the tracker with leg-level association
(``leg_association=True``: each track takes 0, 1 or 2 legs in the joint events) or with
pre-paired person candidates, whichever is not the default.
Stone Soup has no moving/static state: its state accuracy uses speed > 0.25 m/s. Stone Soup
shares qftrack's ``accel_sigma`` unless ``--stonesoup-accel`` says otherwise.
Office rows: the moving/static state from the votes and the IMM (default), from the IMM
alone (votes neither reported nor inside the filter), from the IMM with the votes inside it
(``TrackerConfig.mode_vote_accuracy``) but not reported, without the votes inside the IMM,
and from the votes alone.
Per run and summed, the default JPDA tracker's misses and false positives counted per cause
(:func:`error_budget`).

The tracker runs with ``TrackerConfig``'s defaults (since issue 17 the pipeline's tuned values:
``clutter_density`` 0.002, ``max_misses`` 3); ``--set KEY=VALUE`` (repeatable) changes one for
every qftrack row, e.g. ``--set clutter_density=0.01 --set max_misses=5`` for the values the
oracle rows had before.

    nice python benchmarks/bench_tracker.py [--seeds 1 2 3] [--stonesoup-frames 100]
        [--stonesoup-accel 1.5] [--baseline 541b41a] [--no-cost] [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from recordings.simulate import simulate
from tracker import MultiTargetTracker, Track, TrackerConfig
from tracker.legs import person_candidates
from tracker.app.metrics import TrackingEvaluator
from tracker.app.oracle import RecentTruth, truth_legs, truth_persons
from tracker.visibility import ScanView


#: TrackerConfig fields every qftrack row gets (``--set``)
OVERRIDES: dict = {}


def config(**kw) -> TrackerConfig:
    """The TrackerConfig of a qftrack row: its own settings over ``--set``'s."""
    return TrackerConfig(**{**OVERRIDES, **kw})


def oracle_run(scenario: str, seed: int, duration: float):
    """A simulated run with its oracle legs, the robot positions (the sensor of the occlusion
    test), the scans as :class:`tracker.visibility.ScanView` (world frame, from the robot's
    true pose) and the true persons seen within the last second, per frame."""
    frames = list(simulate(scenario, seed=seed, duration=duration))
    recent = RecentTruth(1.0)
    sensors = [f.truth.robot_pose[:2] for f in frames]
    views = [ScanView.from_merged(f.merged(), f.truth.robot_pose) for f in frames]
    return (frames, [truth_legs(f) for f in frames], (sensors, views),
            [recent.persons(f) for f in frames])


def run_qftrack(frames, legs, config: TrackerConfig, sensors, use_scan: bool = True):
    """qftrack on the frames; ``sensors`` = (positions, scan views) from :func:`oracle_run`;
    with ``use_scan`` False the scans are not given (the occlusion test uses tracks only)."""
    positions, views = sensors
    tracker = MultiTargetTracker(config)
    out = []
    t0 = time.perf_counter()
    for f, m, s, v in zip(frames, legs, positions, views):
        out.append(tracker.step(m, f.stamp, sensor=s, scan=v if use_scan else None))
    return out, len(frames) / (time.perf_counter() - t0)


def _head(sensors, n: int):
    return sensors[0][:n], sensors[1][:n]


def build_stonesoup(config: TrackerConfig, candidates_iter):
    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.dataassociator.probability import JPDA
    from stonesoup.deleter.error import CovarianceBasedDeleter
    from stonesoup.deleter.multi import CompositeDeleter
    from stonesoup.deleter.time import UpdateTimeStepsDeleter
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.hypothesiser.probability import PDAHypothesiser
    from stonesoup.initiator.simple import MultiMeasurementInitiator
    from stonesoup.measures import Mahalanobis
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import (CombinedLinearGaussianTransitionModel,
                                                    ConstantVelocity)
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.tracker.simple import MultiTargetMixtureTracker
    from stonesoup.types.state import GaussianState
    from stonesoup.updater.kalman import KalmanUpdater

    q = config.accel_sigma ** 2
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(q), ConstantVelocity(q)])
    measurement = LinearGaussian(ndim_state=4, mapping=(0, 2),
                                 noise_covar=np.eye(2) * config.pair_sigma ** 2)
    predictor = KalmanPredictor(transition)
    updater = KalmanUpdater(measurement)
    hypothesiser = PDAHypothesiser(predictor=predictor, updater=updater,
                                   clutter_spatial_density=config.clutter_density,
                                   prob_detect=config.p_detect, prob_gate=config.gate_probability)
    associator = JPDA(hypothesiser=hypothesiser)
    deleter = CompositeDeleter([UpdateTimeStepsDeleter(time_steps_since_update=config.max_misses),
                                CovarianceBasedDeleter(covar_trace_thresh=2 * config.max_position_sigma ** 2,
                                                       mapping=[0, 2])], intersect=False)
    s2 = config.initial_speed_sigma ** 2
    prior = GaussianState(np.zeros((4, 1)), np.diag([0.0, s2, 0.0, s2]))
    init_assoc = GNNWith2DAssignment(DistanceHypothesiser(predictor, updater, Mahalanobis(),
                                                          missed_distance=3))
    initiator = MultiMeasurementInitiator(
        prior_state=prior, measurement_model=measurement,
        deleter=UpdateTimeStepsDeleter(time_steps_since_update=config.tentative_max_misses),
        data_associator=init_assoc, updater=updater, min_points=config.confirm_hits)
    return MultiTargetMixtureTracker(initiator=initiator, deleter=deleter,
                                     detector=candidates_iter, data_associator=associator,
                                     updater=updater)


class _Feed:
    """A Stone Soup detector: yields (time, set of Detection) from precomputed candidates."""

    def __init__(self, frames, candidates):
        from stonesoup.models.measurement.linear import LinearGaussian
        from stonesoup.types.detection import Detection

        epoch = dt.datetime(2020, 1, 1)
        self.items = []
        for f, cands in zip(frames, candidates):
            when = epoch + dt.timedelta(seconds=f.stamp)
            dets = set()
            for c in cands:
                model = LinearGaussian(ndim_state=4, mapping=(0, 2), noise_covar=c.R)
                dets.add(Detection(np.array([[c.z[0]], [c.z[1]]]), timestamp=when,
                                   measurement_model=model))
            self.items.append((when, dets))

    def __iter__(self):
        return iter(self.items)

    @property
    def detections_gen(self):  # some Stone Soup versions read this name
        return iter(self.items)


def run_stonesoup(frames, candidates, config: TrackerConfig):
    feed = _Feed(frames, candidates)
    tracker = build_stonesoup(config, feed)
    ids: dict[str, int] = {}
    out = []
    t0 = time.perf_counter()
    for (when, _), (_, tracks) in zip(feed.items, tracker):
        snap = []
        for tr in tracks:
            sv = tr.state_vector
            tid = ids.setdefault(tr.id, len(ids) + 1)
            speed = float(np.hypot(sv[1, 0], sv[3, 0]))
            snap.append(Track(id=tid, stamp=0.0, x=float(sv[0, 0]), y=float(sv[2, 0]),
                              vx=float(sv[1, 0]), vy=float(sv[3, 0]), covariance=np.eye(4),
                              moving=speed > 0.25, p_moving=float(speed > 0.25), confirmed=True,
                              status="confirmed"))
        out.append(snap)
    return out, len(frames) / (time.perf_counter() - t0)


def evaluate(tracks_per_frame, truths, frames=None) -> dict[str, float]:
    """CLEAR MOT etc. against ``truths``; with ``frames`` also ``mota_dont_care``: the
    persons with a visible leg in the frame as truth, every other person as don't care."""
    ev = TrackingEvaluator(match_radius=0.5)
    for truth, tracks in zip(truths, tracks_per_frame):
        ev.add_frame(truth, tracks)
    out = ev.summary().as_dict()
    out["mota_dont_care"] = float("nan")
    if frames is not None:
        dc = TrackingEvaluator(match_radius=0.5)
        for f, tracks in zip(frames, tracks_per_frame):
            seen = truth_persons(f, visible_only=True)
            ids = {p.id for p in seen}
            dc.add_frame(seen, tracks, dont_care=[p for p in truth_persons(f) if p.id not in ids])
        out["mota_dont_care"] = dc.summary().mota
    return out


BUDGET_KEYS = ("FN seen, no track within 1 m", "FN seen, nearest track on a neighbour",
               "FN seen, nearest track displaced", "FN hidden, a track within 1 m",
               "FN hidden, no track within 1 m", "FP second track on a matched person",
               "FP displaced (person unmatched)", "FP nobody within 1 m")


def error_budget(tracks_per_frame, truths, frames) -> dict[str, int]:
    """Misses and false positives counted per cause (confirmed tracks; each frame matched on
    its own by the optimal assignment within 0.5 m, so the counts are close to, not equal to,
    the CLEAR MOT ones, which keep the previous frame's matches). A truth person is *seen*
    with a visible leg in the frame; a miss's *nearest track on a neighbour* is matched to
    another person (two people, one track); a *second track* is unmatched while the person
    nearest to it (within 1 m) is matched to another track."""
    from scipy.optimize import linear_sum_assignment

    out = dict.fromkeys(BUDGET_KEYS, 0)
    for f, truth, tracks in zip(frames, truths, tracks_per_frame):
        seen = {p.id for p in truth_persons(f, visible_only=True)}
        hyps = [t for t in tracks if t.confirmed]
        X = np.array([(p.x, p.y) for p in truth], dtype=np.float64).reshape(-1, 2)
        Y = np.array([(t.x, t.y) for t in hyps], dtype=np.float64).reshape(-1, 2)
        D = np.hypot(X[:, None, 0] - Y[None, :, 0], X[:, None, 1] - Y[None, :, 1])
        rows, cols = linear_sum_assignment(np.where(D <= 0.5, D, 1e6)) if D.size else ((), ())
        match = {int(i): int(j) for i, j in zip(rows, cols) if D[i, j] <= 0.5}
        owner = {j: i for i, j in match.items()}
        for i, p in enumerate(truth):
            if i in match:
                continue
            near = len(hyps) > 0 and D[i].min() <= 1.0
            if p.id not in seen:
                out["FN hidden, a track within 1 m" if near else "FN hidden, no track within 1 m"] += 1
            elif not near:
                out["FN seen, no track within 1 m"] += 1
            elif int(np.argmin(D[i])) in owner:
                out["FN seen, nearest track on a neighbour"] += 1
            else:
                out["FN seen, nearest track displaced"] += 1
        for j in range(len(hyps)):
            if j in owner:
                continue
            if not len(truth) or D[:, j].min() > 1.0:
                out["FP nobody within 1 m"] += 1
            elif int(np.argmin(D[:, j])) in match:
                out["FP second track on a matched person"] += 1
            else:
                out["FP displaced (person unmatched)"] += 1
    return out


def fmt(name: str, m: dict, fps: float) -> str:
    return (f"  {name:<30} MOTA {m['mota']:6.3f} (hidden don't care {m['mota_dont_care']:6.3f})  "
            f"MOTP {m['motp']:.3f} m  IDF1 {m['idf1']:.3f}  "
            f"IDsw {m['id_switches']:4d}  FP {m['false_positives']:5d}  FN {m['misses']:5d}  "
            f"MT/ML {m['mostly_tracked']}/{m['mostly_lost']}  OSPA {m['ospa']:.3f}  "
            f"GOSPA {m['gospa']:.3f}  state {m['state_accuracy']:.3f}  {fps:8.1f} frames/s")


# -- tracking cost ----------------------------------------------------------------------------

def _strip(legs):
    """Legs without the detector's payload (pickled for the baseline subprocess)."""
    return [[dataclasses.replace(m, segment=None) for m in frame] for frame in legs]


def cost_inputs(seed: int) -> dict[str, dict]:
    """The inputs timed: oracle legs of hall ``seed`` and the pipeline's own tracker inputs."""
    frames = list(simulate("hall", seed=seed))
    out = {f"hall seed {seed}, oracle legs": dict(
        steps=[(m, f.stamp, f.truth.robot_pose[:2],
                ScanView.from_merged(f.merged(), f.truth.robot_pose)) for f, m in
               zip(frames, _strip([truth_legs(f) for f in frames]))],
        config=TrackerConfig().to_dict())}
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_pipeline import make_config
    from tracker.app.pipeline import Pipeline

    pipe = Pipeline(make_config())
    rec = []
    step = pipe.tracker.step

    def recording(m, stamp, sensor=None, scan=None):  # the pipeline may pass its scan
        rec.append((list(m), stamp, sensor, scan))
        return step(m, stamp, sensor=sensor, scan=scan)

    pipe.tracker.step = recording
    for f in simulate("hall", seed=3, duration=30.0):
        pipe.step(f)
    legs = _strip([r[0] for r in rec])
    out["pipeline inputs (hall seed 3, 30 s, QFTR)"] = dict(
        steps=[(m, s_, sen, v) for m, (_, s_, sen, v) in zip(legs, rec)],
        config=pipe.tracker.config.to_dict())
    return out


def time_steps(inputs: dict[str, dict], repeats: int) -> dict[str, tuple[float, float]]:
    """Best CPU ms per step over ``repeats`` passes, and live tracks per frame (an input with
    scans is timed with and without them)."""
    from dataclasses import fields

    out = {}
    for key, item in [(k, v) for k, v in inputs.items()] + \
            [(k + ", no scan", v) for k, v in inputs.items() if v["steps"][0][3] is not None]:
        name, use_scan = key, not key.endswith(", no scan")
        known = {f.name for f in fields(TrackerConfig)}
        cfg = TrackerConfig(**{k: v for k, v in item["config"].items() if k in known})
        best, n_tracks = float("inf"), 0
        MultiTargetTracker(cfg).step(item["steps"][0][0], 0.0)  # warm (numba kernels load)
        for _ in range(repeats):
            tracker = MultiTargetTracker(cfg)
            n_tracks = 0
            c = time.process_time()
            for m, stamp, sensor, *scan in item["steps"]:
                if scan and scan[0] is not None and use_scan:
                    n_tracks += len(tracker.step(m, stamp, sensor=sensor, scan=scan[0]))
                else:  # (also an older tracker without the scan keyword)
                    n_tracks += len(tracker.step(m, stamp, sensor=sensor))
            best = min(best, (time.process_time() - c) / len(item["steps"]) * 1000)
        out[name] = (best, n_tracks / len(item["steps"]))
    return out


def baseline_times(rev: str, path: Path, repeats: int) -> dict[str, tuple[float, float]]:
    """:func:`time_steps` with the ``tracker`` package of git revision ``rev``."""
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(root), "archive", rev, "tracker"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([tmp, str(root)]))
        result = subprocess.run([sys.executable, __file__, "--time-only", str(path),
                                 "--cost-repeats", str(repeats)], env=env, check=True,
                                capture_output=True, text=True, cwd=tmp)
    return pickle.loads(bytes.fromhex(result.stdout.strip().splitlines()[-1]))


def bench_cost(seed: int, repeats: int, baseline: str | None) -> None:
    inputs = cost_inputs(seed)
    now = time_steps(inputs, repeats)
    before = {}
    if baseline:
        root = Path(__file__).resolve().parent.parent
        has_scan = subprocess.run(["git", "-C", str(root), "cat-file", "-e",
                                   f"{baseline}:tracker/visibility.py"],
                                  capture_output=True).returncode == 0
        old = inputs if has_scan else \
            {k: dict(v, steps=[(m, st, se, None) for m, st, se, _ in v["steps"]])
             for k, v in inputs.items()}  # an older tracker has no tracker.visibility
        with tempfile.NamedTemporaryFile(suffix=".pkl", delete=False) as fh:
            pickle.dump(old, fh)
        try:
            before = baseline_times(baseline, Path(fh.name), repeats)
        finally:
            os.unlink(fh.name)
    print(f"tracking cost, CPU ms per MultiTargetTracker.step (best of {repeats}):")
    for name, (ms, tracks) in now.items():
        line = f"  {name:<44} now {ms:6.2f} ms  ({tracks:.1f} tracks/frame)"
        base = before.get(name) or before.get(name.removesuffix(", no scan"))
        if base is not None:
            line += f"  | {baseline}: {base[0]:6.2f} ms  -> {base[0] / ms:4.1f}x faster"
        print(line)
    votes_cost(inputs, repeats)


def votes_cost(inputs: dict[str, dict], repeats: int) -> None:
    """The cost of the votes inside the IMM, with the scans: the same code with
    ``mode_vote_accuracy`` 0.5 (off) and as configured, alternated pass by pass in this process
    (best CPU ms per step of each), so that the load and any concurrent edit of the shared
    modules hit both alike."""
    print(f"  the votes inside the IMM, alternated in one process (best of {repeats}):")
    for name, item in inputs.items():
        cfg = TrackerConfig(**{k: v for k, v in item["config"].items()
                               if k in TrackerConfig.__dataclass_fields__})
        variants = {"off": dataclasses.replace(cfg, mode_vote_accuracy=0.5), "on": cfg}
        best = dict.fromkeys(variants, float("inf"))
        for _ in range(repeats):
            for key, c in variants.items():
                tracker = MultiTargetTracker(c)
                t0 = time.process_time()
                for m, stamp, sensor, scan in item["steps"]:
                    tracker.step(m, stamp, sensor=sensor, scan=scan)
                best[key] = min(best[key], (time.process_time() - t0) / len(item["steps"]) * 1000)
        print(f"    {name:<42} off {best['off']:6.2f} ms  on ({cfg.mode_vote_accuracy}) "
              f"{best['on']:6.2f} ms  ratio {best['on'] / best['off']:.3f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--duration", type=float, default=None, help="seconds of each run (default 60)")
    ap.add_argument("--stonesoup-frames", type=int, default=100,
                    help="frames of each run given to Stone Soup and to qftrack side by side")
    ap.add_argument("--no-stonesoup", action="store_true")
    ap.add_argument("--stonesoup-accel", type=float, default=None, metavar="SIGMA",
                    help="Stone Soup's white-noise acceleration (m/s^2; default: qftrack's "
                         "accel_sigma, e.g. 1.5 = qftrack's default before the votes entered "
                         "the IMM)")
    ap.add_argument("--office-seeds", type=int, nargs="*", default=[1],
                    help="office runs (people standing still): moving/static state accuracy "
                         "with the QFTR votes fused and from the IMM alone")
    ap.add_argument("--no-cost", action="store_true", help="skip the tracking cost section")
    ap.add_argument("--cost-seed", type=int, default=1)
    ap.add_argument("--cost-repeats", type=int, default=3)
    ap.add_argument("--baseline", default=None, metavar="REV",
                    help="git revision whose tracker package is timed on the same inputs")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a TrackerConfig field for every qftrack row (repeatable)")
    ap.add_argument("--time-only", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.set:  # every qftrack row's config gets these values unless it sets them itself
        types = {f.name: f.type for f in dataclasses.fields(TrackerConfig)}
        conv = {"float": float, "int": int, "bool": lambda v: v.lower() in ("1", "true"), "str": str}
        OVERRIDES.update({k: conv[types[k]](v) for k, v in (item.split("=", 1) for item in args.set)})
        print(f"TrackerConfig changed for every qftrack row: {OVERRIDES}")
    if args.time_only:  # the baseline subprocess: time pickled inputs, print the result
        with open(args.time_only, "rb") as fh:
            print(pickle.dumps(time_steps(pickle.load(fh), args.cost_repeats)).hex())
        return 0
    if not args.no_cost:
        bench_cost(args.cost_seed, args.cost_repeats, args.baseline)
    cfg = config()
    totals: dict[str, list] = {}
    budgets: dict[str, int] = {}
    for seed in args.seeds:
        frames, legs, sensors, truth = oracle_run("hall", seed, args.duration)
        visible = [truth_persons(f, visible_only=True) for f in frames]
        print(f"hall seed {seed}: {len(frames)} frames, {sum(map(len, legs))} visible legs, "
              f"{len({p.id for t in truth for p in t})} persons")
        rows = {}
        for assoc in ("jpda", "gnn"):
            for level, leg in (("", cfg.leg_association), (" legs", True), (" candidates", False)):
                if level and leg == cfg.leg_association:
                    continue  # the default already
                c = config(association=assoc, leg_association=leg)
                out, fps = run_qftrack(frames, legs, c, sensors)
                rows[f"qftrack {assoc}{level}"] = (evaluate(out, truth, frames), fps)
                if assoc == "jpda" and not level:
                    budget = error_budget(out, truth, frames)
                    for k, v in budget.items():
                        budgets[k] = budgets.get(k, 0) + v
                    print("  error budget, qftrack jpda: "
                          + "; ".join(f"{k} {v}" for k, v in budget.items()))
                if not level:
                    rows[f"qftrack {assoc} (visible now)"] = (evaluate(out, visible), fps)
                    out, fps = run_qftrack(frames, legs, c, sensors, use_scan=False)
                    rows[f"qftrack {assoc}, no scan"] = (evaluate(out, truth, frames), fps)
        if not args.no_stonesoup:
            n = min(args.stonesoup_frames, len(frames))
            cands = [person_candidates(m, cfg.pairing_distance, cfg.pair_sigma, cfg.lone_sigma)
                     for m in legs[:n]]
            out_q, fps_q = run_qftrack(frames[:n], legs[:n], cfg, _head(sensors, n))
            cfg_s = cfg if args.stonesoup_accel is None else \
                dataclasses.replace(cfg, accel_sigma=args.stonesoup_accel)
            out_s, fps_s = run_stonesoup(frames[:n], cands, cfg_s)
            rows["qftrack jpda side by side"] = (evaluate(out_q, truth[:n], frames[:n]), fps_q)
            c_cand = config(leg_association=not cfg.leg_association)
            out_c, fps_c = run_qftrack(frames[:n], legs[:n], c_cand, _head(sensors, n))
            out_n, fps_n = run_qftrack(frames[:n], legs[:n], cfg, _head(sensors, n), use_scan=False)
            rows["qftrack jpda, no scan, side by side"] = (evaluate(out_n, truth[:n], frames[:n]),
                                                           fps_n)
            other = "candidates" if cfg.leg_association else "legs"
            rows[f"qftrack jpda {other} side by side"] = (evaluate(out_c, truth[:n], frames[:n]),
                                                          fps_c)
            rows["stonesoup jpda side by side"] = (evaluate(out_s, truth[:n], frames[:n]), fps_s)
        for name, (m, fps) in rows.items():
            print(fmt(name, m, fps))
            totals.setdefault(name, []).append((m, fps))
        if not args.no_stonesoup:
            (mq, fq), (ms, fs) = rows["qftrack jpda side by side"], rows["stonesoup jpda side by side"]
            mc = rows[f"qftrack jpda {other} side by side"][0]
            mn = rows["qftrack jpda, no scan, side by side"][0]
            print(f"  side by side on the first {n} frames: MOTA qftrack {mq['mota']:.3f} "
                  f"({other}: {mc['mota']:.3f}; no scan: {mn['mota']:.3f}) vs Stone Soup "
                  f"{ms['mota']:.3f}; "
                  f"speed ratio {fq / fs:.1f}x")
    print("mean over runs (counts summed):")
    for name, items in totals.items():
        keys = items[0][0].keys()
        mean = {k: (np.mean([m[k] for m, _ in items]) if not isinstance(items[0][0][k], int)
                    else int(np.sum([m[k] for m, _ in items]))) for k in keys}
        print(fmt(name, mean, float(np.mean([f for _, f in items]))))
    print("error budget, qftrack jpda, summed: " + "; ".join(f"{k} {v}" for k, v in budgets.items()))
    q = [m for m, _ in totals["qftrack jpda"]]
    per_run = " / ".join(f"{m['mota']:.3f}" for m in q)
    per_run_dc = " / ".join(f"{m['mota_dont_care']:.3f}" for m in q)
    print(f"bars: MOTA (JPDA) {np.mean([m['mota'] for m in q]):.3f} (>= 0.9; per run "
          f"{per_run}), state accuracy {np.mean([m['state_accuracy'] for m in q]):.3f} (>= 0.9)")
    print(f"second figure (not the bar): MOTA (JPDA) with the persons hidden in the frame as "
          f"don't care {np.mean([m['mota_dont_care'] for m in q]):.3f} (per run {per_run_dc})")
    for seed in args.office_seeds:
        frames, legs, sensors, truth = oracle_run("office", seed, args.duration)
        print(f"office seed {seed}: {len(frames)} frames, "
              f"{len({p.id for t in truth for p in t})} persons")
        for name, c in (("qftrack jpda, votes + IMM", cfg),
                        ("qftrack jpda, IMM only", config(vote_weight=0.0,
                                                                 mode_vote_accuracy=0.5)),
                        ("qftrack jpda, votes in IMM only", config(vote_weight=0.0)),
                        ("qftrack jpda, votes not in IMM", config(mode_vote_accuracy=0.5)),
                        ("qftrack jpda, votes only", config(imm_weight=0.0))):
            out, fps = run_qftrack(frames, legs, c, sensors)
            print(fmt(name, evaluate(out, truth), fps))
    if "stonesoup jpda side by side" in totals:
        mq = np.mean([m["mota"] for m, _ in totals["qftrack jpda side by side"]])
        ms = np.mean([m["mota"] for m, _ in totals["stonesoup jpda side by side"]])
        fq = np.mean([f for _, f in totals["qftrack jpda side by side"]])
        fs = np.mean([f for _, f in totals["stonesoup jpda side by side"]])
        every = all(a["mota"] >= b["mota"] for (a, _), (b, _) in
                    zip(totals["qftrack jpda side by side"], totals["stonesoup jpda side by side"]))
        print(f"bars: side by side MOTA qftrack {mq:.3f} >= Stone Soup {ms:.3f}: {mq >= ms} "
              f"(on every run: {every}); speed ratio {fq / fs:.1f}x (>= 10x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
