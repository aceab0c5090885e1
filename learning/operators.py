"""Genetic operators (paper §5.2–§5.3, Eq. 19–20) on gene matrices (see :mod:`chromosome`).

Every function takes a :class:`numpy.random.Generator` and works on whole matrices at once.
"""

from __future__ import annotations

import numpy as np

from learning.chromosome import N_GENES, TRAPEZOIDS, WINDOW, Domains

__all__ = ["tournament", "uniform", "select", "pcblx", "pcblx_trapezoid", "crossover",
           "gamma", "mutate", "breed"]


def tournament(fitness: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Binary tournament (§5.2): ``n`` winners of pairs drawn with replacement.

    The fitter of the two wins; on a tie the first drawn.
    """
    R = fitness.shape[0]
    a = rng.integers(0, R, n)
    b = rng.integers(0, R, n)
    return np.where(fitness[b] > fitness[a], b, a)


def uniform(fitness: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform selection (§5.2): every individual exactly once, in random order."""
    R = fitness.shape[0]
    idx = rng.permutation(R)
    if n > R:  # only when asked for more than the population (not used by the GA)
        idx = np.concatenate([idx, rng.integers(0, R, n - R)])
    return idx[:n]


def select(kind: str, fitness: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``kind`` "T" (binary tournament) or "U" (uniform)."""
    return tournament(fitness, n, rng) if kind == "T" else uniform(fitness, n, rng)


def pcblx(x: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray, alpha: float,
          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Parent-centric BLX of real genes (§5.3).

    ``z_i ~ U[max(a_i, x_i − I_i), min(b_i, x_i + I_i)]``, ``v_i`` likewise around ``y_i``,
    with ``I_i = |x_i − y_i|·α``. Works element-wise on arrays of any common shape.
    """
    I = np.abs(x - y) * alpha
    z = rng.uniform(np.maximum(lo, x - I), np.minimum(hi, x + I))
    v = rng.uniform(np.maximum(lo, y - I), np.minimum(hi, y + I))
    return z, v


def _pcblx_trap_one(k: np.ndarray, I: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    rng: np.random.Generator) -> np.ndarray:
    # a'_j = a_j for j∈{1,2}, κ_2 for j∈{3,4}; b'_j = κ_3 for j∈{1,2}, b_j for j∈{3,4}
    a2 = np.stack([lo, lo, k[:, 1], k[:, 1]], axis=1)
    b2 = np.stack([k[:, 2], k[:, 2], hi, hi], axis=1)
    low = np.maximum(a2, k - I)
    high = np.minimum(b2, k + I)
    out = rng.uniform(low, np.maximum(low, high))
    return np.sort(out, axis=1)


def pcblx_trapezoid(kappa: np.ndarray, rho: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    alpha: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The order-preserving PCBLX of trapezoids (§5.3).

    ``kappa``, ``rho``: (P, 4) parents; ``lo``, ``hi``: (P,) or scalar domain of the axis.
    ``κ'_j ~ U[max(a'_j, κ_j − I_j), min(b'_j, κ_j + I_j)]`` with ``I_j = |κ_j − ρ_j|·α``,
    ``a'_j = a`` (j = 1, 2) or ``κ_2`` (j = 3, 4), ``b'_j = κ_3`` (j = 1, 2) or ``b`` (j = 3, 4);
    ``ρ'`` likewise. The paper's bounds keep the two left points left of ``κ_3`` and the two
    right ones right of ``κ_2``; the four draws are then sorted (**Decision**), so the
    offspring is always a valid trapezoid ``a ≤ b ≤ c ≤ d`` and every point stays inside
    the paper's intervals' hull.
    """
    P = kappa.shape[0]
    lo = np.broadcast_to(np.asarray(lo, float), (P,))
    hi = np.broadcast_to(np.asarray(hi, float), (P,))
    I = np.abs(kappa - rho) * alpha
    return _pcblx_trap_one(kappa, I, lo, hi, rng), _pcblx_trap_one(rho, I, lo, hi, rng)


def crossover(X: np.ndarray, Y: np.ndarray, dom: Domains, alpha: float,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """PCBLX of whole chromosomes (P, 23): trapezoid genes with the order-preserving variant."""
    Z, V = pcblx(X, Y, dom.lo, dom.hi, alpha, rng)
    for s in TRAPEZOIDS:
        lo = np.full(X.shape[0], dom.lo[s.start])
        hi = np.full(X.shape[0], dom.hi[s.start])
        Z[:, s], V[:, s] = pcblx_trapezoid(X[:, s], Y[:, s], lo, hi, alpha, rng)
    Z[:, WINDOW] = np.rint(Z[:, WINDOW])
    V[:, WINDOW] = np.rint(V[:, WINDOW])
    return Z, V


def gamma(iteration: int | np.ndarray, val: np.ndarray, max_iterations: int, nu: float,
          r: np.ndarray) -> np.ndarray:
    """Γ(iteration, val) = val·(1 − r^{(1 − iteration/maxIterations)^ν}) (Eq. 20)."""
    t = np.clip(1.0 - np.asarray(iteration, float) / max_iterations, 0.0, 1.0)
    return val * (1.0 - r ** (t ** nu))


def mutate(X: np.ndarray, dom: Domains, iteration: int, max_iterations: int, nu: float,
           rng: np.random.Generator) -> np.ndarray:
    """Non-uniform mutation (Eq. 19–20) of one gene per chromosome.

    One gene ``m`` is chosen uniformly (**Decision**: the paper mutates "gene x_m" without
    saying how many) and moved up (side 0) or down (side 1) by Γ. For a point of a trapezoid
    the bounds ``[a_m, b_m]`` are its neighbours in the trapezoid (the domain ends for the
    outer points), so the order ``a ≤ b ≤ c ≤ d`` is kept; the window gene is rounded.
    """
    P = X.shape[0]
    out = X.copy()
    if P == 0:
        return out
    m = rng.integers(0, N_GENES, P)
    side = rng.integers(0, 2, P)
    r = rng.random(P)
    rows = np.arange(P)
    x = out[rows, m]
    lo = dom.lo[m].copy()
    hi = dom.hi[m].copy()
    for s in TRAPEZOIDS:
        inside = (m >= s.start) & (m < s.stop)
        if not inside.any():
            continue
        j = m[inside] - s.start
        T = out[inside, s]
        k = np.arange(T.shape[0])
        lo[inside] = np.where(j > 0, T[k, np.maximum(j - 1, 0)], dom.lo[s.start])
        hi[inside] = np.where(j < 3, T[k, np.minimum(j + 1, 3)], dom.hi[s.start])
    up = x + gamma(iteration, np.maximum(hi - x, 0.0), max_iterations, nu, r)
    down = x - gamma(iteration, np.maximum(x - lo, 0.0), max_iterations, nu, r)
    new = np.where(side == 0, up, down)
    new = np.where(m == WINDOW, np.clip(np.rint(new), dom.lo[WINDOW], dom.hi[WINDOW]), new)
    out[rows, m] = new
    return out


def breed(G: np.ndarray, cls: np.ndarray, chosen: np.ndarray, dom: Domains, *,
          p_crossover: float, alpha: float, iteration: int, max_iterations: int, nu: float,
          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Offspring of the selected individuals (§5.3).

    Consecutive couples of ``chosen`` are crossed with probability ``p_c`` (PCBLX, each
    child inherits the class of the parent it is centred on); otherwise both are mutated.
    An odd last individual is mutated.
    """
    n = chosen.size
    half = n // 2
    a, b = chosen[0:2 * half:2], chosen[1:2 * half:2]
    cross = rng.random(half) < p_crossover
    X, Y = G[a], G[b]
    Z, V = X.copy(), Y.copy()
    if cross.any():
        Z[cross], V[cross] = crossover(X[cross], Y[cross], dom, alpha, rng)
    nc = ~cross
    if nc.any():
        Z[nc] = mutate(X[nc], dom, iteration, max_iterations, nu, rng)
        V[nc] = mutate(Y[nc], dom, iteration, max_iterations, nu, rng)
    parts_G, parts_c = [Z, V], [cls[a], cls[b]]
    if n % 2:
        last = chosen[-1:]
        parts_G.append(mutate(G[last], dom, iteration, max_iterations, nu, rng))
        parts_c.append(cls[last])
    return np.concatenate(parts_G), np.concatenate(parts_c)
