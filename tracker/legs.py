"""Legs → person candidates (DESIGN §7).

Legs closer than a pairing distance are paired by an optimal matching: the one that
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

__all__ = ["pair_legs", "person_candidates", "pairing_cost"]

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


def person_candidates(legs: Sequence[LegMeasurement], pairing_distance: float,
                      pair_sigma: float, lone_sigma: float) -> list[PersonCandidate]:
    """Person candidates of one frame: optimal leg pairs and lone legs (DESIGN §7).

    A pair measures the person at the midpoint of its legs with covariance
    ``pair_sigma² I``; a lone leg measures it at the leg with ``lone_sigma² I`` (the
    person's centre is somewhere within a stride of a lone leg). The class votes of the
    legs (``mp`` / ``sp`` scores) travel with the candidate.
    """
    if not legs:
        return []
    xy = np.array([(m.x, m.y) for m in legs], dtype=np.float64).reshape(-1, 2)
    pairs = pair_legs(xy, pairing_distance)
    paired = {i for p in pairs for i in p}
    groups: list[tuple[int, ...]] = [tuple(p) for p in pairs]
    groups += [(i,) for i in range(len(legs)) if i not in paired]
    groups.sort(key=lambda g: g[0])
    out = []
    for g in groups:
        sigma = pair_sigma if len(g) == 2 else lone_sigma
        vm = sum(float(legs[i].score) for i in g if legs[i].cls == "mp")
        vs = sum(float(legs[i].score) for i in g if legs[i].cls == "sp")
        out.append(PersonCandidate(z=xy[list(g)].mean(axis=0), R=np.eye(2) * sigma ** 2, legs=g,
                                   votes_moving=vm, votes_static=vs))
    return out
