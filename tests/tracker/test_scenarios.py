"""Hand-written scenarios with exact expected identities (issue 7's bar)."""

from __future__ import annotations

import numpy as np
import pytest

from .tracker_scenarios import Person, identities, line, run
from tracker import MultiTargetTracker, TrackerConfig

ASSOC = ["jpda", "gnn"]
LEVELS = [False, True]  # candidates (pre-paired legs) or legs (tracker.leg_association)


def tracker_for(association: str, leg: bool) -> MultiTargetTracker:
    return MultiTargetTracker(TrackerConfig(association=association, leg_association=leg))


@pytest.mark.parametrize("leg", LEVELS)
@pytest.mark.parametrize("association", ASSOC)
def test_two_people_crossing_keep_their_ids(association, leg):
    people = [Person(1, line(-4, 0.0, 1.0, 0.0)), Person(2, line(4, 0.5, -1.0, 0.0), phase=1.0)]
    hist = run(people, 80, tracker_for(association, leg))
    ids = identities(hist)
    assert ids == {1: {1}, 2: {2}}


@pytest.mark.parametrize("leg", LEVELS)
@pytest.mark.parametrize("association", ASSOC)
def test_two_people_crossing_at_an_angle(association, leg):
    people = [Person(1, line(-3, -3, 0.8, 0.8)), Person(2, line(3, -3.4, -0.8, 0.8), phase=2.0)]
    hist = run(people, 75, tracker_for(association, leg))
    assert identities(hist) == {1: {1}, 2: {2}}


@pytest.mark.parametrize("leg", LEVELS)
@pytest.mark.parametrize("association", ASSOC)
def test_group_of_three_walking_together(association, leg):
    people = [Person(k + 1, line(-4, 0.65 * k, 1.1, 0.0), phase=0.7 * k) for k in range(3)]
    hist = run(people, 70, tracker_for(association, leg))
    assert identities(hist) == {1: {1}, 2: {2}, 3: {3}}


def stop_and_go(t: float) -> tuple[float, float, bool]:
    """Walks 2 s at 1 m/s, stands 3 s, walks on."""
    if t < 2.0:
        return (-2.0 + t, 0.0, True)
    if t < 5.0:
        return (0.0, 0.0, False)
    return (t - 5.0, 0.0, True)


@pytest.mark.parametrize("leg", LEVELS)
@pytest.mark.parametrize("with_class", [True, False])
def test_person_who_stops_and_walks_on(with_class, leg):
    """moving → static → moving: one id, and the state follows (with the QFTR votes, or
    from the IMM mode probability alone when the detector gives no class)."""
    hist = run([Person(1, stop_and_go)], 90, MultiTargetTracker(TrackerConfig(leg_association=leg)),
               with_class=with_class)
    assert identities(hist) == {1: {1}}
    state = {round(t, 1): tracks[0] for t, _, tracks in hist}
    settle = 0.6 if with_class else 1.2
    moving_times = [t for t in state if 0.8 < t < 2.0 or 5.0 + settle < t]
    static_times = [t for t in state if 2.0 + settle < t < 5.0]
    assert all(state[t].moving for t in moving_times)
    assert not any(state[t].moving for t in static_times)
    assert state[4.5].speed < 0.2
    assert state[8.5].speed > 0.7


@pytest.mark.parametrize("leg", LEVELS)
@pytest.mark.parametrize("association", ASSOC)
def test_static_person_beside_a_moving_one(association, leg):
    people = [Person(1, lambda t: (0.0, 0.8, False)), Person(2, line(-3, 0.0, 1.0, 0.0))]
    hist = run(people, 60, tracker_for(association, leg),
               with_class=False)
    assert identities(hist) == {1: {1}, 2: {2}}
    late = [tracks for t, _, tracks in hist if t > 1.5]
    for tracks in late:
        by_id = {tr.id: tr for tr in tracks}
        assert not by_id[1].moving and by_id[1].speed < 0.15
        assert by_id[2].moving


def test_ids_are_never_reused():
    tracker = MultiTargetTracker()
    people = [Person(1, line(0, 0, 1.0, 0.0), hidden=lambda t: t >= 1.0)]
    run(people, 40, tracker)  # the track dies after the person vanishes
    assert tracker.tracks() == []
    hist = run([Person(2, line(0, 0, 1.0, 0.0))], 10, MultiTargetTracker())
    t0 = 10.0
    later = tracker.step(Person(3, line(5, 5, 0, 0)).legs(0.0), t0)
    assert [tr.id for tr in later] == [2]
    assert hist[-1][2][0].id == 1


@pytest.mark.parametrize("leg", LEVELS)
@pytest.mark.parametrize("association", ASSOC)
@pytest.mark.parametrize("sensor", [(0.0, 0.0), None])
def test_person_occluded_for_a_second_keeps_its_id(sensor, association, leg):
    """A person walks behind a standing one, hidden for 1 s (10 frames, more than
    ``max_misses``): with the sensor position the shadow is known and the track coasts
    through it with the same id; without it the track dies and a new id follows."""
    people = [Person(1, lambda t: (2.0, 0.0, False)),
              Person(2, line(4.0, -3.0, 0.0, 1.0), hidden=lambda t: 2.5 <= t < 3.5)]
    tracker = tracker_for(association, leg)
    hist = run(people, 60, tracker, sensor=sensor)
    ids = identities(hist)
    assert ids[1] == {1}
    if sensor is None:
        assert len(ids[2]) == 2 and 2 in ids[2]
        return
    assert ids[2] == {2}
    coasting = [tr for t, _, tracks in hist if 2.55 < t < 3.45 for tr in tracks if tr.id == 2]
    assert len(coasting) == 9
    assert all(tr.status == "coasting" and "occluded" in tr.flags for tr in coasting)
    sig = [np.sqrt(tr.covariance[1, 1]) for tr in coasting]
    assert all(b > a for a, b in zip(sig, sig[1:]))
    assert [tr for tr in hist[-1][2] if tr.id == 2][0].misses == 0
