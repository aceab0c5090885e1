"""Metrics: OSPA/GOSPA against brute force, CLEAR MOT event counts by hand, state accuracy."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tracker import Track, TrackerError
from tracker.app.metrics import TrackingEvaluator, gospa, ospa


def track(tid: int, x: float, y: float, moving: bool = True, confirmed: bool = True) -> Track:
    return Track(id=tid, stamp=0.0, x=x, y=y, vx=0.0, vy=0.0, covariance=np.eye(4),
                 moving=moving, p_moving=0.9 if moving else 0.1, confirmed=confirmed,
                 status="confirmed" if confirmed else "tentative")


def ospa_brute(X, Y, c, p):
    m, n = len(X), len(Y)
    if m == 0 and n == 0:
        return 0.0
    if m == 0 or n == 0:
        return c
    if m > n:
        X, Y, m, n = Y, X, n, m
    best = min(sum(min(np.hypot(*(X[i] - Y[perm[i]])), c) ** p for i in range(m))
               for perm in itertools.permutations(range(n), m))
    return ((best + c ** p * (n - m)) / n) ** (1 / p)


def gospa_brute(X, Y, c, p):
    """GOSPA (α = 2) by enumerating every partial assignment."""
    m, n = len(X), len(Y)
    best = np.inf
    for k in range(min(m, n) + 1):
        for rows in itertools.combinations(range(m), k):
            for cols in itertools.permutations(range(n), k):
                cost = sum(np.hypot(*(X[i] - Y[j])) ** p for i, j in zip(rows, cols))
                if any(np.hypot(*(X[i] - Y[j])) >= c for i, j in zip(rows, cols)):
                    continue
                best = min(best, cost + c ** p / 2 * (m + n - 2 * k))
    return best ** (1 / p)


@pytest.mark.parametrize("seed", range(25))
def test_ospa_and_gospa_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 3, (int(rng.integers(0, 5)), 2))
    Y = rng.uniform(0, 3, (int(rng.integers(0, 5)), 2))
    c, p = float(rng.choice([0.5, 1.0, 2.0])), float(rng.choice([1.0, 2.0]))
    assert ospa(X, Y, c, p) == pytest.approx(ospa_brute(X, Y, c, p), abs=1e-12)
    assert gospa(X, Y, c, p) == pytest.approx(gospa_brute(X, Y, c, p), abs=1e-12)
    assert 0.0 <= ospa(X, Y, c, p) <= c


def test_clear_mot_by_hand():
    """Two people, four frames: one miss, one false positive, one identity switch."""
    ev = TrackingEvaluator(match_radius=0.5)
    truth = [(1, 0.0, 0.0, True), (2, 5.0, 0.0, False)]
    ev.add_frame(truth, [track(10, 0.1, 0.0), track(20, 5.0, 0.2, moving=False)])
    ev.add_frame(truth, [track(10, 0.0, 0.1), track(20, 5.0, 0.0, moving=True),
                         track(30, 9.0, 9.0)])                     # FP, wrong state of 2
    ev.add_frame(truth, [track(10, 0.0, 0.0)])                     # miss of 2
    ev.add_frame(truth, [track(11, 0.0, 0.0), track(20, 5.0, 0.0, moving=False),
                         track(40, 0.0, 0.3, confirmed=False)])    # switch 10 -> 11; tentative ignored
    s = ev.summary()
    assert (s.frames, s.objects) == (4, 2)
    assert s.misses == 1 and s.false_positives == 1 and s.id_switches == 1
    assert s.mota == pytest.approx(1 - (1 + 1 + 1) / 8)
    dists = [0.1, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0]
    assert s.motp == pytest.approx(np.mean(dists))
    assert s.state_matches == 7 and s.state_accuracy == pytest.approx(6 / 7)
    assert s.mostly_tracked == 1 and s.partially_tracked == 1 and s.mostly_lost == 0  # 3/4 < 80 %
    assert s.ospa > 0 and s.gospa > 0
    assert set(s.as_dict()) >= {"mota", "motp", "idf1", "ospa", "gospa", "state_accuracy"}


def test_match_radius_is_configurable():
    ev_small, ev_big = TrackingEvaluator(match_radius=0.2), TrackingEvaluator(match_radius=1.0)
    for ev in (ev_small, ev_big):
        ev.add_frame([(1, 0.0, 0.0)], [track(1, 0.5, 0.0)])
    assert ev_small.summary().misses == 1 and ev_small.summary().false_positives == 1
    assert ev_big.summary().misses == 0 and ev_big.summary().motp == pytest.approx(0.5)


def test_bad_metric_input():
    with pytest.raises(TrackerError, match="no frame was added"):
        TrackingEvaluator().summary()
    with pytest.raises(TrackerError, match="match_radius"):
        TrackingEvaluator(match_radius=0.0)
    with pytest.raises(TrackerError, match="truth person 0"):
        TrackingEvaluator().add_frame([(1, float("nan"), 0.0)], [])


def test_dont_care_persons_are_neither_missed_nor_false_positives():
    """MOTChallenge-style ignore: a hidden person costs nothing, and neither does the track
    on it; a track far from every person is still a false positive."""
    ev, plain = TrackingEvaluator(match_radius=0.5), TrackingEvaluator(match_radius=0.5)
    seen, hidden = (1, 0.0, 0.0, True), (2, 3.0, 0.0, True)
    frames = [
        ([seen], [hidden], [track(10, 0.1, 0.0), track(20, 3.2, 0.0)]),  # 20 on the hidden one
        ([seen], [hidden], [track(10, 0.0, 0.0)]),                       # hidden one not tracked
        ([seen], [hidden], [track(10, 0.0, 0.0), track(30, 8.0, 0.0)]),  # 30: near nobody
        ([seen, hidden], [], [track(10, 0.0, 0.0), track(20, 3.0, 0.1)]),  # 2 visible again
    ]
    for truth, dont_care, tracks in frames:
        ev.add_frame(truth, tracks, dont_care=dont_care)
        plain.add_frame(truth + dont_care, tracks)
    s, p = ev.summary(), plain.summary()
    assert (s.misses, s.false_positives, s.id_switches) == (0, 1, 0)
    assert s.mota == pytest.approx(1 - 1 / 5)
    assert (p.misses, p.false_positives) == (2, 1)  # counted as persons, 2 is missed twice
    assert p.mota == pytest.approx(1 - 3 / 8)


def test_dont_care_does_not_take_a_track_from_a_person_in_reach_of_both():
    """The optimal assignment over persons and don't-care persons decides: a track between
    them goes to the person when the don't-care one has its own track."""
    ev = TrackingEvaluator(match_radius=0.5)
    ev.add_frame([(1, 0.0, 0.0)], [track(10, 0.3, 0.0), track(20, 0.7, 0.0)],
                 dont_care=[(2, 0.6, 0.0)])
    s = ev.summary()
    assert (s.misses, s.false_positives) == (0, 0)
    assert s.motp == pytest.approx(0.3)
