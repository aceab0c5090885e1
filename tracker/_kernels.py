"""numba kernels of the tracker (DESIGN §7): the exact JPDA sum over joint events.

:func:`joint_event_marginals` enumerates every joint event of one cluster depth first (each
track misses or takes one free gated candidate) and sums their probabilities into the
marginals — the definition of :func:`tracker.association.jpda_exact`, without Python
overhead per event. ``HAVE_NUMBA`` says whether numba imports; without it the caller uses
its pure-Python dynamic programme (same numbers). Compiled on first use, cached on disk.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HAVE_NUMBA", "joint_event_marginals"]

try:
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency, the fallback is for safety
    HAVE_NUMBA = False


def _joint_event_marginals(w: np.ndarray, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Unnormalised marginals ``beta`` (t, m), ``beta0`` (t,) and the total over all joint
    events ``P(θ) = Π_{(t,j)∈θ} w_tj Π_{t missed} w_t0`` (w_tj = 0: not gated)."""
    T, M = w.shape
    beta = np.zeros((T, M))
    beta0 = np.zeros(T)
    total = 0.0
    choice = np.full(T, -2, dtype=np.int64)  # -2 not started, -1 missed, j candidate
    used = np.zeros(M, dtype=np.bool_)
    prob = np.ones(T + 1)
    t = 0
    while t >= 0:
        if t == T:
            p = prob[T]
            total += p
            for k in range(T):
                c = choice[k]
                if c < 0:
                    beta0[k] += p
                else:
                    beta[k, c] += p
            t -= 1
            continue
        c = choice[t]
        if c >= 0:
            used[c] = False
        c += 1
        while 0 <= c < M and (w[t, c] <= 0.0 or used[c]):
            c += 1
        if c >= M:
            choice[t] = -2
            t -= 1
            continue
        choice[t] = c
        if c < 0:
            prob[t + 1] = prob[t] * w0[t]
        else:
            used[c] = True
            prob[t + 1] = prob[t] * w[t, c]
        t += 1
    return beta, beta0, total


joint_event_marginals = njit(cache=True)(_joint_event_marginals) if HAVE_NUMBA \
    else _joint_event_marginals
