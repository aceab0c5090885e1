"""Legs → person candidates (DESIGN §7).

First, when tracks exist, legs are grouped by the predicted persons (*track-guided*
pairing, :func:`guided_pairs`): each track offers two leg slots and
:func:`scipy.optimize.linear_sum_assignment` gives every leg to at most one slot,
minimising the Mahalanobis distances of the legs to the predicted person positions; in a
crowd this keeps a person's two legs together even when a neighbour's leg is closer.
The remaining legs closer than a pairing distance are then paired by an optimal matching: the one that
minimises ``Σ_pairs d_ij + (c/2)·#lone`` with ``c`` the pairing distance (two lone legs
cost as much as a pair at distance ``c``, so a pair is made exactly when that lowers the
total). It is solved with :func:`scipy.optimize.linear_sum_assignment` on the symmetric
cost matrix ``C_ij = d_ij`` (pairable legs), ``C_ii = c`` (lone leg), a prohibitive cost
otherwise: every matching is a permutation made of 2-cycles and fixed points with twice
its cost, and an even cycle of the optimal permutation splits into the better of its two
alternating matchings at no extra cost, so the assignment gives an optimal matching unless
it contains an odd cycle. Then (rare: three or more legs at similar mutual distances) the
connected group of those legs is matched exactly by dynamic programming over subsets.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from tracker.types import LegMeasurement, PersonCandidate

__all__ = ["pair_legs", "guided_pairs", "leg_covariances", "person_candidates", "pairing_cost"]

_FORBIDDEN = 1e9
_EXACT_LIMIT = 16  # legs in one odd-cycle group matched by subset DP


def pairing_cost(xy: np.ndarray, pairs: Sequence[tuple[int, int]], pairing_distance: float) -> float:
    """Objective of a pairing: summed pair distances plus half the pairing distance per lone leg."""
    used = {i for p in pairs for i in p}
    cost = sum(float(np.hypot(*(xy[i] - xy[j]))) for i, j in pairs)
    return cost + 0.5 * pairing_distance * (len(xy) - len(used))


def _cycles(perm: np.ndarray) -> list[list[int]]:
    seen = np.zeros(len(perm), bool)
    out = []
    for s in range(len(perm)):
        if seen[s]:
            continue
        cyc = []
        i = s
        while not seen[i]:
            seen[i] = True
            cyc.append(i)
            i = int(perm[i])
        out.append(cyc)
    return out


def _exact_matching(nodes: list[int], d: np.ndarray, c: float) -> list[tuple[int, int]]:
    """Minimum-cost matching of ``nodes`` by DP over subsets (lone leg = c/2)."""
    n = len(nodes)
    sub = d[np.ix_(nodes, nodes)]

    @lru_cache(maxsize=None)
    def best(mask: int) -> tuple[float, tuple[tuple[int, int], ...]]:
        if mask == 0:
            return 0.0, ()
        i = (mask & -mask).bit_length() - 1  # lowest remaining leg
        rest = mask & ~(1 << i)
        cost, pairs = best(rest)
        result = (cost + 0.5 * c, pairs)
        j_mask = rest
        while j_mask:
            j = (j_mask & -j_mask).bit_length() - 1
            j_mask &= j_mask - 1
            if sub[i, j] < c:
                cost, pairs = best(rest & ~(1 << j))
                if cost + sub[i, j] < result[0]:
                    result = (cost + sub[i, j], pairs + ((i, j),))
        return result

    _, pairs = best((1 << n) - 1)
    return [(nodes[i], nodes[j]) for i, j in pairs]


def _component(start: list[int], adj: np.ndarray) -> list[int]:
    seen = set(start)
    stack = list(start)
    while stack:
        i = stack.pop()
        for j in np.flatnonzero(adj[i]):
            if int(j) not in seen:
                seen.add(int(j))
                stack.append(int(j))
    return sorted(seen)


def pair_legs(xy: np.ndarray, pairing_distance: float) -> list[tuple[int, int]]:
    """Optimal pairing of leg positions ``xy`` (n, 2): the list of pairs ``(i, j)``, i < j.

    Legs not in a pair are lone. See the module docstring for the objective and why
    :func:`scipy.optimize.linear_sum_assignment` solves it.
    """
    n = len(xy)
    if n < 2:
        return []
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    adj = d < pairing_distance
    np.fill_diagonal(adj, False)
    if not adj.any():
        return []
    C = np.where(adj, d, _FORBIDDEN)
    np.fill_diagonal(C, pairing_distance)
    _, perm = linear_sum_assignment(C)
    pairs: list[tuple[int, int]] = []
    done: set[int] = set()
    for cyc in _cycles(perm):
        if len(cyc) == 1 or cyc[0] in done:
            continue
        if len(cyc) % 2 == 0:
            a = [(cyc[k], cyc[k + 1]) for k in range(0, len(cyc), 2)]
            b = [(cyc[k + 1], cyc[(k + 2) % len(cyc)]) for k in range(0, len(cyc), 2)]
            pick = a if sum(d[p] for p in a) <= sum(d[p] for p in b) else b
            pairs.extend(pick)
            done.update(cyc)
        else:  # odd cycle: match its whole connected group of legs exactly
            group = _component(cyc, adj)
            if len(group) <= _EXACT_LIMIT:
                members = set(group)
                pairs = [p for p in pairs if p[0] not in members]
                pairs.extend(_exact_matching(group, d, pairing_distance))
                done.update(group)
            else:  # huge crowd: the alternating pairs of the cycle, its worst leg alone
                m = len(cyc)
                k = max(range(m), key=lambda q: d[cyc[q - 1], cyc[q]] + d[cyc[q], cyc[(q + 1) % m]])
                rest = cyc[k + 1:] + cyc[:k]
                pairs.extend((rest[q], rest[q + 1]) for q in range(0, len(rest) - 1, 2))
                done.update(cyc)
    return sorted((min(i, j), max(i, j)) for i, j in pairs)


def leg_covariances(velocities: np.ndarray, sigma_along: float, sigma_across: float,
                    full_speed: float = 0.5) -> np.ndarray:
    """Spread (T, 2, 2) of a person's legs around its centre, from its velocity (T, 2).

    Walking legs swing along the heading (``sigma_along``) and stay a hip width apart
    across it (``sigma_across``); a standing person's legs spread ``sigma_across`` every
    way. In between the along-heading spread grows linearly up to ``full_speed``.
    """
    v = np.asarray(velocities, dtype=np.float64).reshape(-1, 2)
    speed = np.hypot(v[:, 0], v[:, 1])
    heading = np.arctan2(v[:, 1], v[:, 0])
    along = sigma_across + (sigma_along - sigma_across) * np.minimum(speed / full_speed, 1.0)
    c, s = np.cos(heading), np.sin(heading)
    a2, b2 = along ** 2, sigma_across ** 2
    out = np.empty((len(v), 2, 2))
    out[:, 0, 0] = a2 * c * c + b2 * s * s
    out[:, 1, 1] = a2 * s * s + b2 * c * c
    out[:, 0, 1] = out[:, 1, 0] = (a2 - b2) * c * s
    return out


def guided_pairs(xy: np.ndarray, centres: np.ndarray, covariances: np.ndarray,
                 leg_spread: np.ndarray, threshold: float, max_separation: float,
                 penalty: np.ndarray | None = None, free_cost: float | None = None
                 ) -> tuple[list[tuple[int, tuple[int, ...]]], np.ndarray]:
    """Legs grouped by predicted persons: the groups (one or two leg indices) given to tracks.

    Parameters
    ----------
    xy : (n, 2) legs; centres : (T, 2) predicted person positions; covariances : (T, 2, 2)
    their covariances; leg_spread : (T, 2, 2) covariance of a leg around its person's
    centre (:func:`leg_covariances`);
    threshold : χ² bound of ``d² = (x − c)ᵀ (P + Σ_leg)⁻¹ (x − c)`` for a leg to join a
    track (also the cost of leaving a leg to the proximity pairing); max_separation : two
    legs further apart than this are not one person (the worse one is released);
    penalty : (T,) cost added to a track's slots (tentative tracks yield to confirmed ones);
    free_cost : cost of leaving a leg unclaimed (default ``threshold``): a leg costing
    more than this to every track stays lone rather than complete a neighbour's pair.

    Each track has two slots, so the assignment (legs × 2T slots plus one "free" column per
    leg) is solved by :func:`scipy.optimize.linear_sum_assignment`. Returns
    ``(track index, legs)`` per track that got legs, and the mask (n,) of legs inside some
    track's bound (those not in a group stay lone: they are not paired by proximity).
    """
    n, T = len(xy), len(centres)
    if n == 0 or T == 0:
        return [], np.zeros(n, bool)
    S = covariances + leg_spread
    a, b, c, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1]
    det = a * d - b * c
    y = xy[:, None, :] - centres[None, :, :]  # (n, T, 2)
    y0, y1 = y[..., 0], y[..., 1]
    d2 = (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det  # (n, T)
    cost = np.where(d2 <= threshold, d2 + (0.0 if penalty is None else penalty[None, :]), _FORBIDDEN)
    slots = np.repeat(cost, 2, axis=1)  # slot 2t and 2t+1 belong to track t
    free = np.full((n, n), _FORBIDDEN)
    np.fill_diagonal(free, threshold if free_cost is None else free_cost)
    rows, cols = linear_sum_assignment(np.concatenate((slots, free), axis=1))
    by_track: dict[int, list[int]] = {}
    for i, col in zip(rows, cols):
        if col < 2 * T and slots[i, col] < _FORBIDDEN:
            by_track.setdefault(int(col) // 2, []).append(int(i))
    groups: list[tuple[int, tuple[int, ...]]] = []
    for t, members in by_track.items():
        if len(members) == 2 and np.hypot(*(xy[members[0]] - xy[members[1]])) > max_separation:
            members = [min(members, key=lambda k: d2[k, t])]
        groups.append((t, tuple(sorted(members))))
    return groups, (d2 <= threshold).any(axis=1)


def person_candidates(legs: Sequence[LegMeasurement], pairing_distance: float,
                      pair_sigma: float, lone_sigma: float, *,
                      centres: np.ndarray | None = None, covariances: np.ndarray | None = None,
                      leg_spread: np.ndarray | None = None, guide_threshold: float = 9.21,
                      max_separation: float = 0.9, penalty: np.ndarray | None = None,
                      free_cost: float | None = None) -> list[PersonCandidate]:
    """Person candidates of one frame: leg pairs and lone legs (DESIGN §7).

    With predicted tracks (``centres`` (T, 2), ``covariances`` (T, 2, 2), ``leg_spread``
    (T, 2, 2)) the legs are first grouped by :func:`guided_pairs` (legs inside a track's
    bound but in no group stay lone); the others are paired by :func:`pair_legs`. A pair measures the person at the midpoint of its legs with
    covariance ``pair_sigma² I``; a lone leg measures it at the leg with ``lone_sigma² I``
    (the person's centre is somewhere within a stride of a lone leg), or, when a track
    claimed the leg, with that track's leg spread plus ``pair_sigma² I`` (a walking
    person's lone leg is mostly ahead or behind). The class votes of the
    legs (``mp`` / ``sp`` scores) travel with the candidate.
    """
    if not legs:
        return []
    xy = np.array([(m.x, m.y) for m in legs], dtype=np.float64).reshape(-1, 2)
    groups: list[tuple[int, ...]] = []
    lone_R: dict[int, np.ndarray] = {}
    if centres is not None and covariances is not None and leg_spread is not None and len(centres):
        guided, gated = guided_pairs(xy, centres, covariances, leg_spread, guide_threshold,
                                     max_separation, penalty, free_cost)
        for t, g in guided:
            groups.append(g)
            if len(g) == 1:
                lone_R[g[0]] = leg_spread[t] + np.eye(2) * pair_sigma ** 2
        taken = {i for g in groups for i in g}
        groups += [(i,) for i in np.flatnonzero(gated) if int(i) not in taken]
        groups = [tuple(int(i) for i in g) for g in groups]
    taken = {i for g in groups for i in g}
    rest = [i for i in range(len(legs)) if i not in taken]
    pairs = pair_legs(xy[rest], pairing_distance) if rest else []
    groups += [(rest[i], rest[j]) for i, j in pairs]
    paired = {i for p in pairs for i in p}
    groups += [(rest[i],) for i in range(len(rest)) if i not in paired]
    groups.sort(key=lambda g: g[0])
    out = []
    R_pair, R_lone = np.eye(2) * pair_sigma ** 2, np.eye(2) * lone_sigma ** 2
    for g in groups:
        if len(g) == 2:
            R, z = R_pair.copy(), 0.5 * (xy[g[0]] + xy[g[1]])
        else:
            R, z = lone_R.get(g[0], R_lone).copy(), xy[g[0]].copy()
        vm = sum(float(legs[i].score) for i in g if legs[i].cls == "mp")
        vs = sum(float(legs[i].score) for i in g if legs[i].cls == "sp")
        out.append(PersonCandidate(z=z, R=R, legs=g, votes_moving=vm, votes_static=vs))
    return out
