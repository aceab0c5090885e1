"""Data association: JPDA (exact inside clusters, belief propagation beyond) and GNN (DESIGN §7).

Both work on the same weights. For track t and gated candidate j the likelihood ratio
``w_tj = P_D · N(z_j; ẑ_t, S_tj) / λ`` (λ the clutter density, candidates per m²), and the
"missed" weight ``w_t0 = 1 − P_D P_G``. A joint event θ assigns each track at most one
candidate and each candidate at most one track; its probability is

    P(θ) ∝ Π_{(t, j) ∈ θ} w_tj · Π_{t missed in θ} w_t0

(Bar-Shalom, Daum & Huang 2009, "The probabilistic data association filter", Eq. 38 with
the clutter factors divided out). JPDA gives every track the marginals
``β_tj = Σ_{θ ∋ (t,j)} P(θ)`` and ``β_t0``; GNN takes the single most probable event,
found with :func:`scipy.optimize.linear_sum_assignment`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from tracker._jpda_kernels import joint_event_marginals

__all__ = ["JPDAResult", "association_weights", "clusters", "jpda_exact", "jpda_belief_propagation",
           "jpda", "gnn", "event_count"]


@dataclass(frozen=True, eq=False)
class JPDAResult:
    """Marginal association probabilities: ``beta`` (T, M), ``beta0`` (T,) (missed), and the
    number of clusters solved exactly / approximately."""

    beta: np.ndarray
    beta0: np.ndarray
    exact_clusters: int = 0
    approximate_clusters: int = 0


def association_weights(loglik: np.ndarray, inside: np.ndarray, p_detect: float | np.ndarray,
                        p_gate: float, clutter_density: float) -> tuple[np.ndarray, np.ndarray]:
    """Weights ``w`` (T, M) (zero outside the gate) and ``w0`` (T,) of the joint-event probability.

    ``p_detect`` is one P_D for every track or one per track (T,) (e.g. lower for a track
    predicted to be hidden behind a closer person).
    """
    pd = np.broadcast_to(np.asarray(p_detect, dtype=np.float64), (loglik.shape[0],))
    with np.errstate(over="ignore"):
        w = np.where(inside, pd[:, None] * np.exp(loglik) / clutter_density, 0.0)
    w0 = 1.0 - pd * p_gate
    return w, w0


def clusters(inside: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Connected groups of tracks sharing gated candidates: list of (track indices, candidate indices).

    Tracks with no gated candidate form clusters of their own with no candidates.
    """
    T, M = inside.shape
    parent = list(range(T + M))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for t, j in zip(*np.nonzero(inside)):
        ra, rb = find(int(t)), find(T + int(j))
        if ra != rb:
            parent[ra] = rb
    groups: dict[int, tuple[list[int], list[int]]] = {}
    for t in range(T):
        groups.setdefault(find(t), ([], []))[0].append(t)
    for j in range(M):
        r = find(T + j)
        if r in groups:
            groups[r][1].append(j)
    return [(np.array(ts, dtype=np.intp), np.array(js, dtype=np.intp)) for ts, js in groups.values()]


def event_count(w: np.ndarray) -> float:
    """Upper bound of the joint events of a cluster: Π_t (1 + #gated_t)."""
    return float(np.prod(1.0 + (w > 0).sum(axis=1), dtype=np.float64))


def jpda_exact(w: np.ndarray, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact JPDA marginals of one cluster: the sum over all its joint events.

    One or two tracks: closed forms (``β ∝ (w_t0, w_t1, …)``; the four kinds of events of a
    pair). Otherwise a candidate gated by one track only never conflicts, so a track's
    private candidates fold into its "missed" weight and only the shared candidates are
    enumerated: every joint event depth first
    (:func:`tracker._jpda_kernels.joint_event_marginals`). Same numbers as the brute-force
    enumeration to rounding (tests).

    Parameters
    ----------
    w : (t, m) weights (0 = not gated); w0 : (t,) missed weights.

    Returns
    -------
    beta (t, m), beta0 (t,), rows summing to 1.
    """
    t_n, m_n = w.shape
    # Scale the weights per track so that products stay in range.
    scale = np.maximum(w0, w.max(axis=1) if m_n else w0)
    ws, w0s = w / scale[:, None], w0 / scale
    if t_n == 1:
        total = w0s[0] + ws[0].sum()
        return ws / total, w0s / total
    if t_n == 2:  # closed form: events (0,0), (j,0), (0,k), (j,k) with j ≠ k
        a, b = ws
        a0, b0 = w0s
        sa, sb = a.sum(), b.sum()
        total = a0 * b0 + a0 * sb + b0 * sa + sa * sb - float(a @ b)
        beta = np.stack((a * (b0 + sb - b), b * (a0 + sa - a))) / total
        return beta, np.array([a0 * (b0 + sb), b0 * (a0 + sa)]) / total
    # A candidate gated by one track only never conflicts: a track's private candidates
    # act as one option of summed weight (split back at the end), folded into its
    # "missed" weight; only the shared candidates are enumerated.
    gated = ws > 0
    shared = gated.sum(axis=0) > 1
    private = np.where(gated & ~shared[None, :], ws, 0.0).sum(axis=1)
    miss = w0s + private
    cols = np.flatnonzero(shared)
    b_sh, b0, total = joint_event_marginals(np.ascontiguousarray(ws[:, cols]), miss)
    beta = np.zeros((t_n, m_n))
    beta[:, cols] = b_sh
    mine = gated & ~shared[None, :]
    share = b0 / miss  # b0: missed or one of the private candidates
    beta = np.where(mine, share[:, None] * ws, beta)
    return beta / total, share * w0s / total


def jpda_belief_propagation(w: np.ndarray, w0: np.ndarray, iterations: int = 200,
                            tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """Approximate JPDA marginals by loopy belief propagation (Williams & Lau 2014).

    Messages ``μ_{t→j} = w_tj / (w_t0 + Σ_{j'≠j} w_tj' ν_{j'→t})`` and
    ``ν_{j→t} = 1 / (1 + Σ_{t'≠t} μ_{t'→j})``, iterated to convergence; then
    ``β_tj ∝ w_tj ν_{j→t}``, ``β_t0 ∝ w_t0``. Cost per iteration O(t·m).
    """
    scale = np.maximum(w0, w.max(axis=1)) if w.shape[1] else w0
    ws, w0s = w / scale[:, None], w0 / scale
    nu = np.ones_like(ws)
    for _ in range(iterations):
        den = w0s[:, None] + (ws * nu).sum(axis=1, keepdims=True) - ws * nu
        mu = ws / den
        col = mu.sum(axis=0, keepdims=True) - mu
        nu_new = 1.0 / (1.0 + col)
        done = np.max(np.abs(nu_new - nu)) < tol
        nu = nu_new
        if done:
            break
    num = ws * nu
    den = w0s + num.sum(axis=1)
    return num / den[:, None], w0s / den


def jpda(w: np.ndarray, w0: np.ndarray, max_events: int = 20000) -> JPDAResult:
    """JPDA marginals for all tracks: clusters solved exactly when they have at most
    ``max_events`` joint events (bound Π(1 + #gated)), by belief propagation otherwise."""
    T, M = w.shape
    beta = np.zeros((T, M))
    beta0 = np.ones(T)
    exact = approx = 0
    gated = w > 0
    # A track none of whose candidates is gated by another track is a cluster of its own:
    # its marginals are w_tj / (w_t0 + Σ_j w_tj), computed for all such tracks at once.
    alone = ~(gated & (gated.sum(axis=0) > 1)[None, :]).any(axis=1)
    if alone.any():
        wa = w[alone]
        scale = np.maximum(w0[alone], wa.max(axis=1) if M else w0[alone])
        total = (w0[alone] + wa.sum(axis=1)) / scale
        beta[alone] = wa / scale[:, None] / total[:, None]
        beta0[alone] = w0[alone] / scale / total
        exact += int((alone & gated.any(axis=1)).sum())
    rest = np.flatnonzero(~alone)
    if len(rest) == 0:
        return JPDAResult(beta, beta0, exact, approx)
    for ts, js in clusters(gated[rest]):
        ts = rest[ts]
        if len(js) == 0:
            continue
        sub = w[np.ix_(ts, js)]
        if event_count(sub) <= max_events:
            b, b0 = jpda_exact(sub, w0[ts])
            exact += 1
        else:
            b, b0 = jpda_belief_propagation(sub, w0[ts])
            approx += 1
        beta[np.ix_(ts, js)] = b
        beta0[ts] = b0
    return JPDAResult(beta, beta0, exact, approx)


def gnn(w: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """Global nearest neighbour: the most probable joint event.

    Minimises ``Σ −log w_tj`` over assigned pairs plus ``Σ −log w_t0`` over missed tracks
    with :func:`scipy.optimize.linear_sum_assignment` on the (T, M + T) matrix whose last T
    columns are each track's "missed" option. Returns ``assigned`` (T,): candidate index
    or -1.
    """
    T, M = w.shape
    assigned = np.full(T, -1, dtype=np.intp)
    if T == 0:
        return assigned
    big = 1e12
    with np.errstate(divide="ignore"):
        cost = np.where(w > 0, -np.log(np.where(w > 0, w, 1.0)), big)
    miss = np.full((T, T), big)
    np.fill_diagonal(miss, -np.log(w0))
    C = np.concatenate((cost, miss), axis=1)
    rows, cols = linear_sum_assignment(C)
    for t, c in zip(rows, cols):
        if c < M and w[t, c] > 0:
            assigned[t] = c
    return assigned
