"""Legs → person candidates: the optimal pairing against brute force; covariances; votes."""

from __future__ import annotations

import numpy as np
import pytest

from tracker import LegMeasurement
from tracker.legs import pair_legs, pairing_cost, person_candidates


def brute_force_pairing(xy: np.ndarray, c: float) -> float:
    best = np.inf

    def rec(rest: list[int], pairs: list[tuple[int, int]]) -> None:
        nonlocal best
        if not rest:
            best = min(best, pairing_cost(xy, pairs, c))
            return
        i, others = rest[0], rest[1:]
        rec(others, pairs)
        for j in others:
            if np.hypot(*(xy[i] - xy[j])) < c:
                rec([k for k in others if k != j], pairs + [(i, j)])

    rec(list(range(len(xy))), [])
    return best


@pytest.mark.parametrize("seed", range(60))
def test_pairing_is_optimal(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 10))
    xy = rng.uniform(0, 1.2 + 0.2 * n, (n, 2))
    pairs = pair_legs(xy, 0.7)
    flat = [i for p in pairs for i in p]
    assert len(flat) == len(set(flat))
    assert all(np.hypot(*(xy[i] - xy[j])) < 0.7 for i, j in pairs)
    assert pairing_cost(xy, pairs, 0.7) == pytest.approx(brute_force_pairing(xy, 0.7), abs=1e-12)


def test_odd_cycle_of_three_equidistant_legs_is_resolved():
    xy = np.array([[0.0, 0.0], [0.4, 0.0], [0.2, 0.35]])
    pairs = pair_legs(xy, 0.7)
    assert len(pairs) == 1
    assert pairing_cost(xy, pairs, 0.7) == pytest.approx(brute_force_pairing(xy, 0.7))


def test_candidates_carry_votes_and_case_covariance():
    legs = [LegMeasurement(0.0, 0.0, "mp", 0.8), LegMeasurement(0.3, 0.0, "mp", 0.6),
            LegMeasurement(3.0, 0.0, "sp", 0.9), LegMeasurement(5.0, 0.0, None, 0.5)]
    cands = person_candidates(legs, 0.7, pair_sigma=0.1, lone_sigma=0.2)
    assert [c.legs for c in cands] == [(0, 1), (2,), (3,)]
    assert [c.kind for c in cands] == ["pair", "lone", "lone"]
    np.testing.assert_allclose(cands[0].z, [0.15, 0.0])
    np.testing.assert_allclose(cands[0].R, np.eye(2) * 0.01)
    np.testing.assert_allclose(cands[1].R, np.eye(2) * 0.04)
    assert cands[0].votes_moving == pytest.approx(1.4) and cands[0].votes_static == 0
    assert cands[1].votes_static == pytest.approx(0.9)
    assert cands[2].votes_moving == cands[2].votes_static == 0
    assert person_candidates([], 0.7, 0.1, 0.2) == []


def test_crossing_legs_pair_within_each_person():
    # two people side by side: own legs 0.25 m apart, neighbour's legs 0.35 m away
    xy = np.array([[0.0, 0.0], [0.0, 0.25], [0.0, 0.6], [0.0, 0.85]])
    assert pair_legs(xy, 0.7) == [(0, 1), (2, 3)]


def test_guided_pairing_keeps_each_persons_legs_together():
    """Two people side by side 0.5 m apart, mid-stride: a neighbour's leg is closer than the
    person's own other leg, yet the predicted tracks keep the right pairs."""
    from tracker.legs import guided_pairs, leg_covariances

    xy = np.array([[0.3, 0.1], [-0.3, -0.1], [0.3, 0.6], [-0.3, 0.4]])  # A: 0, 1; B: 2, 3
    centres = np.array([[0.0, 0.0], [0.0, 0.5]])
    P = np.array([np.eye(2) * 0.01] * 2)
    spread = leg_covariances(np.array([[1.0, 0.0], [1.0, 0.0]]), 0.3, 0.12)
    groups, gated = guided_pairs(xy, centres, P, spread, threshold=9.21, max_separation=0.9)
    assert sorted(groups) == [(0, (0, 1)), (1, (2, 3))]
    assert gated.all()
    assert pair_legs(xy, 0.7) != [(0, 1), (2, 3)]  # proximity alone pairs them wrongly
    cands = person_candidates([LegMeasurement(x, y, "mp") for x, y in xy], 0.7, 0.1, 0.25,
                              centres=centres, covariances=P, leg_spread=spread)
    assert sorted(c.legs for c in cands) == [(0, 1), (2, 3)]
    np.testing.assert_allclose(sorted(tuple(c.z) for c in cands), [(0.0, 0.0), (0.0, 0.5)], atol=1e-12)


def test_leg_covariances_follow_the_heading():
    from tracker.legs import leg_covariances

    C = leg_covariances(np.array([[0.0, 2.0], [0.0, 0.0]]), 0.3, 0.1)
    np.testing.assert_allclose(C[0], np.diag([0.01, 0.09]), atol=1e-12)  # walking along y
    np.testing.assert_allclose(C[1], np.diag([0.01, 0.01]), atol=1e-12)  # standing
