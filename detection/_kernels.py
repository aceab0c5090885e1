"""numba kernels of the detection front end (DESIGN §4), the engine ``"numba"``.

Each kernel computes exactly what the numpy code of the package computes (the numpy path
stays the reference and the fallback; ``tests/detection/test_kernels.py`` checks them equal
bit for bit; transcendental functions stay in numpy where numpy's vectorized versions and
libm differ in the last bit):

* :func:`segment`, :func:`feature_sums` — segmentation at range jumps and the gap / centroid
  sums of :mod:`detection.features` (numpy's ``reduceat`` summation order) in one pass each;
  :func:`scan_front` — both, the rest of the features (``math.hypot`` is libm's ``hypot``,
  like ``np.hypot``) and the world beams of the grid update in one call (the detector's);
* :func:`grid_update` — the inverse sensor model of :meth:`detection.grid.OccupancyGrids.update`
  fused with :func:`detection.grid.beam_cells`: the same traversals (direction bin, sample
  count, window exit), then, once per cell per scan, strong hits, weak hits and crossed cells
  in that order of precedence, clamped like the numpy update; crossed cells already at the
  lower clamp are skipped through a bitmap (they cannot change); every change is stamped with
  the grid id and its cell logged (:class:`ChangeLog`), and a new ring slot copies from the
  newest grid only the logged cells (:func:`copy_logged`);
* :func:`candidate_cells` — the coarse size prefilter and the distinct cells of the
  candidates' points;
* :func:`candidate_patterns` / :func:`pnew_patterns` — the nested maxima of paper Eq. 2 (the
  max-filter identity ``min_{k,l} P(t)(1 − P(t')) = P(t)(1 − max_{k,l} P(t'))``) for every
  candidate cell and past grid, kept across frames as sigmoids (:class:`PatchCache`: a stored
  grid never changes while in the ring, so a cell that stays a candidate needs only the newest
  grid's maxima); a past grid's square is read from the newest grid except at its cells that
  changed since (the ``recent`` bitmap of :class:`ChangeLog` and the stamps); numpy's
  sigmoid is applied between the two compiled passes, the second of which writes the
  compact patterns ``values[p, w, λ−1]`` of the candidates' points and Eq. 16–17 (on the
  patterns as padded, so the same sums); :func:`pad_patterns` — the NaN-padded
  ``pnew[i, w, λ−1, h]`` of :class:`detection.patterns.SegmentBatch` from them;
* :func:`pnew_summary` — Eq. 16–17 with numpy's pairwise summation order.

Scalars are passed to the kernels as Python numbers: numba's dispatcher types a numpy scalar
argument about as slowly as an array (≈ 1 µs), a Python float or int far faster.

``HAVE_NUMBA`` tells whether numba imports; the kernels compile on first use (cached on disk).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

__all__ = ["block_counts", "candidate_cells", "candidate_patterns", "ChangeLog", "copy_logged", "ENGINES",
           "feature_sums", "grid_update", "HAVE_NUMBA", "leg_xy", "pad_patterns", "patch_max",
           "PatchCache", "majority_classes", "pnew_patterns", "pnew_summary", "resolve_engine", "saturated",
           "scan_front", "segment"]

try:
    import numba
    HAVE_NUMBA = True
    _jit = numba.njit(cache=True, nogil=True)  # compiled on first call, cached on disk
except ImportError:  # pragma: no cover - numba is a dependency; the numpy path remains
    numba = None
    HAVE_NUMBA = False

    def _jit(fn: Callable[..., Any]) -> Callable[..., Any]:
        return fn


if HAVE_NUMBA:
    from llvmlite import ir as _ir
    from numba import types as _nbtypes
    from numba.core import cgutils as _cgutils
    from numba.extending import intrinsic as _intrinsic

    @_intrinsic
    def _prefetch(typingctx, arr, idx):  # type: ignore[no-untyped-def]  # pragma: no cover
        """A hint to bring ``arr[idx]``'s cache line in (x86 ``prefetcht0``: no fault, no
        value; ``idx`` unsigned, inside the array)."""
        sig = _nbtypes.void(arr, idx)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, args[0])
            ptr = _cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]],
                                            wraparound=False, boundscheck=False)
            i8p = _ir.IntType(8).as_pointer()
            i32 = _ir.IntType(32)
            fnty = _ir.FunctionType(_ir.VoidType(), [i8p, i32, i32, i32])
            fn = _cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
            builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
            return context.get_dummy_value()
        return sig, codegen
else:  # pragma: no cover - numba is a dependency
    def _prefetch(arr: np.ndarray, idx: int) -> None:
        return None


@_jit
def _log_change(c, recent, log_c, log_state):  # pragma: no cover - compiled
    """Log that cell ``c`` changed in the current update: entry ``log_state[0]`` (a global
    index, stored at ``index & (C − 1)`` of the ring buffer ``log_c``); the cell joins the
    ``recent`` bitmap."""
    t = log_state[0]
    log_c[np.uint64(t & (log_c.shape[0] - 1))] = c
    log_state[0] = t + 1
    uc = np.uint64(c)  # c >= 0: unsigned indices, no wraparound checks
    recent[uc >> np.uint64(3)] |= np.uint8(1 << (c & 7))


@_jit
def _grid_update_py(flat, mark, token, origins, hits, weak, cell_size, free_margin, i0, j0, N,
                    K, n_ang, ca, sa, l_free64, l_occ64, l_occ_weak64, l_min64, l_max64, sat,
                    stamp, grid_id, recent, log_c, log_state, exp_lo,
                    exp_hi, S, blk):  # pragma: no cover - compiled
    """Add one scan to the flat (N·N) float32 log-odds grid ``flat`` in place.

    ``mark`` (N·N uint8) holds, per cell, the token (1..255) of the last scan that changed it; a cell is
    changed at most once per scan. The traversals are those of the (n_ang, K) table of
    :func:`detection.grid.traversal_table` (recomputed per sample, not read); ``ca``, ``sa``
    its direction cosines/sines.
    ``sat`` (a bit per cell, ``sat[c >> 3] >> (c & 7)``) is set
    where the cell is at ``l_min`` (free and saturated): a crossing beam cannot change it
    (``max(l_min + l_free, l_min) = l_min``), so the walk skips it reading only the bitmap (N²/8
    bytes, cache-resident) instead of the grid; kept up to date here. ``stamp[c]`` (int32) gets
    ``grid_id`` (the id of the grid being written) where a value changed, and every changed
    cell is logged (:func:`_log_change`: the change log of the last updates, which tells the
    P_new kernel where past grids differ and the next ring slot what to copy). First, the
    cells named by the log entries ``exp_lo..exp_hi − 1`` (those of the update ``S`` updates back) leave
    the ``recent`` bitmap when their stamp is that old. Returns the number of cells changed.
    """
    # scalars arrive as Python numbers (cheap to dispatch); the log-odds steps are float32
    l_free = np.float32(l_free64)
    l_occ = np.float32(l_occ64)
    l_occ_weak = np.float32(l_occ_weak64)
    l_min = np.float32(l_min64)
    l_max = np.float32(l_max64)
    nb = hits.shape[0]
    u3 = np.uint64(3)
    u7 = np.uint64(7)
    changed = 0
    nq = (N + 15) >> 4  # blocks per row of blk
    C = log_c.shape[0]
    for g in range(exp_lo, exp_hi):
        c = log_c[g & (C - 1)]
        if stamp[c] <= grid_id - S:
            recent[c >> 3] &= np.uint8(255 - (1 << (c & 7)))
    # hits first: strong ones (round 0) win over weak ones (round 1)
    for rnd in range(2):
        lo = l_occ if rnd == 0 else l_occ_weak
        for b in range(nb):
            if (weak[b] != 0) != (rnd == 1):
                continue
            hi = np.int64(np.floor(hits[b, 0] / cell_size)) - i0
            hj = np.int64(np.floor(hits[b, 1] / cell_size)) - j0
            if hi < 0 or hi >= N or hj < 0 or hj >= N:
                continue
            c = hi * N + hj
            if mark[c] != token:
                mark[c] = token
                old = flat[c]
                v = old + lo
                v = v if v < l_max else l_max
                if v != old:
                    flat[c] = v
                    stamp[c] = grid_id
                    _log_change(c, recent, log_c, log_state)
                    if (sat[c >> 3] >> (c & 7)) & 1:
                        sat[c >> 3] &= np.uint8(255 - (1 << (c & 7)))
                        blk[(hi >> 4) * nq + (hj >> 4)] += 1
                    changed += 1
    scale = n_ang / (2.0 * math.pi)
    cbs = np.empty(nb)
    sbs = np.empty(nb)
    counts = np.zeros(nb, np.int64)
    bases = np.zeros(nb, np.int64)
    ois = np.zeros(nb, np.int64)
    ojs = np.zeros(nb, np.int64)
    kmax = 0
    for b in range(nb):
        oci = np.floor(origins[b, 0] / cell_size)
        ocj = np.floor(origins[b, 1] / cell_size)
        oi = np.int64(oci) - i0
        oj = np.int64(ocj) - j0
        if oi < 0 or oi >= N or oj < 0 or oj >= N:
            continue
        dx = hits[b, 0] - (oci + 0.5) * cell_size
        dy = hits[b, 1] - (ocj + 0.5) * cell_size
        r = math.hypot(dx, dy)
        a = np.int64(np.rint(math.atan2(dy, dx) * scale)) % n_ang
        want = np.ceil(max(r - free_margin, 0.0) / cell_size)
        # beam_exit: samples that stay inside the window (conservatively one early)
        cb, sb = ca[a], sa[a]
        if cb > 0:
            ki = (N - oi - 0.5) / cb
        elif cb < 0:
            ki = (oi + 0.5) / -cb
        else:
            ki = math.inf
        if sb > 0:
            kj = (N - oj - 0.5) / sb
        elif sb < 0:
            kj = (oj + 0.5) / -sb
        else:
            kj = math.inf
        ex = max(np.ceil(min(ki, kj)) - 1.0, 0.0)
        cnt = min(min(want, ex), float(K))
        cbs[b] = cb
        sbs[b] = sb
        counts[b] = np.int64(cnt)
        bases[b] = oi * N + oj
        ois[b] = oi
        ojs[b] = oj
        kmax = max(kmax, counts[b])
    # the crossed cells, in bands of 16 samples across all beams (neighbouring beams share
    # cache lines); table[a, k] (detection.grid.traversal_table) recomputed with the same
    # float64 operations
    buf = np.empty(16, np.int64)
    for k0 in range(0, kmax, 16):
        for b in range(nb):
            kn = min(k0 + 16, counts[b]) - k0
            if kn <= 0:
                continue
            cb = cbs[b]
            sb = sbs[b]
            base = bases[b]
            oi = ois[b]
            oj = ojs[b]
            # the band lies in blocks without a clear sat bit: every sample would be skipped
            kfa = np.float64(k0)
            kfb = np.float64(k0 + kn - 1)
            ia = (np.int64(np.floor(0.5 + kfa * cb)) + oi) >> 4
            ib = (np.int64(np.floor(0.5 + kfb * cb)) + oi) >> 4
            ja = (np.int64(np.floor(0.5 + kfa * sb)) + oj) >> 4
            jb = (np.int64(np.floor(0.5 + kfb * sb)) + oj) >> 4
            # (a band moves at most 15 cells along each axis: adjacent blocks; checked)
            if ((blk[np.uint64(ia * nq + ja)] | blk[np.uint64(ia * nq + jb)]
                 | blk[np.uint64(ib * nq + ja)] | blk[np.uint64(ib * nq + jb)]) == 0
                    and abs(ib - ia) <= 1 and abs(jb - ja) <= 1):
                continue
            # the band's cells first, in a loop without branches (vectorized: 0.32 -> 0.24
            # CPU ms a hall frame), then walked in the same order as before
            for t in range(kn):
                kf = np.float64(k0 + t)
                buf[t] = (np.int64(np.floor(0.5 + kf * cb)) * N + np.int64(np.floor(0.5 + kf * sb))
                          + base)
            for t in range(kn):
                c = buf[t]
                # the sample lies inside the window: an unsigned index (numba then skips the
                # negative-index wraparound of every array access: 40 % of the walk's time)
                uc = np.uint64(c)
                if (sat[uc >> u3] >> (uc & u7)) & 1:
                    continue
                if mark[uc] != token:
                    mark[uc] = token
                    old = flat[uc]
                    v = old + l_free
                    v = v if v > l_min else l_min
                    if v != old:
                        flat[uc] = v
                        stamp[uc] = grid_id
                        _log_change(c, recent, log_c, log_state)
                        if v == l_min:
                            sat[uc >> u3] |= np.uint8(1 << (c & 7))
                            kf = np.float64(k0 + t)  # the sample's block
                            blk[np.uint64(((np.int64(np.floor(0.5 + kf * cb)) + oi) >> 4) * nq
                                          + ((np.int64(np.floor(0.5 + kf * sb)) + oj) >> 4))] -= 1
                        changed += 1
    return changed


@_jit
def _saturated_py(flat, l_min64, sat):  # pragma: no cover - compiled
    """The bitmap ``sat`` (bit c: ``sat[c >> 3] >> (c & 7)``) of the cells at ``l_min``
    (as float32), written a byte (eight cells) at a time without branches; the bits past the
    last cell 0 (as :func:`_saturated_reference`)."""
    l_min = np.float32(l_min64)
    n = flat.shape[0]
    full = n >> 3
    for B in range(full):
        base = B << 3
        b = 0
        for k in range(8):
            b |= np.int64(flat[base + k] == l_min) << k
        sat[B] = np.uint8(b)
    for B in range(full, sat.shape[0]):
        b = 0
        for c in range(B << 3, min(n, (B + 1) << 3)):
            b |= np.int64(flat[c] == l_min) << (c & 7)
        sat[B] = np.uint8(b)


def _saturated_reference(flat: np.ndarray, l_min: float, sat: np.ndarray) -> None:
    """:func:`_saturated_py` cell by cell (the tests' oracle): every bit cleared, then bit c
    set where ``flat[c]`` is ``l_min`` as float32."""
    lm = np.float32(l_min)
    sat[:] = 0
    for c in range(flat.shape[0]):
        if flat[c] == lm:
            sat[c >> 3] |= np.uint8(1 << (c & 7))


@_jit
def _block_counts_py(sat, N, blk):  # pragma: no cover - compiled
    """``blk[(i >> 4) · ((N + 15) >> 4) + (j >> 4)]`` = the cells (i, j) of the block whose
    bit of the bitmap ``sat`` (cell c = i·N + j at ``sat[c >> 3] >> (c & 7)``) is clear."""
    nq = (N + 15) >> 4
    blk[:] = 0
    for i in range(N):
        row = (i >> 4) * nq
        c0 = i * N
        if (c0 & 7) == 0 and (N & 7) == 0:  # the row in whole bytes: 8 cells at a time
            for B in range(N >> 3):
                byte = sat[(c0 >> 3) + B]
                blk[row + (B >> 1)] += 8 - _POPCOUNT8[byte]
        else:
            for j in range(N):
                c = c0 + j
                blk[row + (j >> 4)] += 1 - ((sat[c >> 3] >> (c & 7)) & 1)


def _block_counts_reference(sat: np.ndarray, N: int) -> np.ndarray:
    """:func:`_block_counts_py` with numpy (the tests' oracle)."""
    bits = np.unpackbits(sat, bitorder="little")[:N * N].reshape(N, N)
    nq = (N + 15) >> 4
    out = np.zeros((nq, nq), np.int64)
    np.add.at(out, ((np.arange(N) >> 4)[:, None], (np.arange(N) >> 4)[None, :]), 1 - bits.astype(np.int64))
    return out.reshape(-1).astype(np.int32)


_POPCOUNT8 = np.array([bin(b).count("1") for b in range(256)], np.int32)


@_jit
def _copy_logged_py(dst, src, log_c, lo, hi):  # pragma: no cover - compiled
    """Bring ring slot ``dst`` (flat float32) up to the newest grid ``src``: copy the cells of
    the change-log entries ``lo..hi − 1`` (global indices; ``log_c[g & (C − 1)]`` is the
    cell), i.e. every cell that the updates since the slot's grid changed."""
    mask = log_c.shape[0] - 1
    for g in range(lo, hi):
        c = np.uint64(log_c[np.uint64(g & mask)])  # unsigned: no wraparound checks
        dst[c] = src[c]


@_jit
def _square_maxima(ring_flat, p0, uN, W, row, maxima):  # pragma: no cover - compiled
    """``maxima[w]`` = max of the flat ring over the square of half-size ``w`` (w = 0..W) whose
    top row's centre cell is at ``p0`` (row stride ``uN``): the maxima of the 2W + 1 rows over
    the spans ``j − w..j + w`` grown outwards from the centre column (``row[r, w]``), then the
    maxima of the rows ``i − w..i + w`` of ``row[·, w]``. Branch-free ``max``; unsigned indices."""
    k = 2 * W + 1
    for r in range(k):
        p = p0 + np.uint64(r) * uN
        m = ring_flat[p]
        row[r, 0] = m
        for w in range(1, W + 1):
            uw = np.uint64(w)
            m = max(m, max(ring_flat[p - uw], ring_flat[p + uw]))
            row[r, w] = m
    for w in range(W + 1):
        m = row[W, w]
        for r in range(W - w, W + w + 1):
            m = max(m, row[r, w])
        maxima[w] = m


@_jit
def _patch_max_py(ring_flat, NN, N, slots, cells, W, out):  # pragma: no cover - compiled
    """``out[c, w, a] = max`` of grid ``slots[a]`` of the flat ring (slot s holds cells
    ``s·NN .. s·NN + NN − 1``, rows of N) over the square of half-size ``w`` around local cell
    ``cells[c]`` (log-odds; the cells lie at least W inside the window).

    Per grid and cell: the maxima of the 2W + 1 rows over the spans ``j − w..j + w`` grown
    outwards from the centre column (``row[r, w]``), then the maxima of the rows
    ``i − w..i + w`` of ``row[·, w]``. Branch-free ``max``; unsigned indices (no wraparound
    checks)."""
    n = cells.shape[0]
    A = slots.shape[0]
    row = np.empty((2 * W + 1, W + 1), ring_flat.dtype)
    maxima = np.empty(W + 1, ring_flat.dtype)
    uN = np.uint64(N)
    for a in range(A):
        base = np.uint64(slots[a]) * np.uint64(NN)
        for c in range(n):
            p0 = base + np.uint64(cells[c, 0] - W) * uN + np.uint64(cells[c, 1])
            _square_maxima(ring_flat, p0, uN, W, row, maxima)
            for w in range(W + 1):
                out[c, w, a] = maxima[w]


@_jit
def _past_maxima(ring_flat, NN, N, slots, i, j, W, cur_id, need, nq, stamp, recent, row, best0,
                 bestq, res, counts):  # pragma: no cover - compiled
    """``res[k, w]``: the max log-odds over the square of half-size w around local cell (i, j)
    in the grid ``need[k]`` frames back (k < nq), reading the newest grid and, only for the
    cells of the square that changed within the stored grids (``recent`` bitmap and stamp),
    the past grids (a grid with id g equals the newest one wherever a cell's stamp is <= g).
    Maxima of the cells that are the same in every needed grid (by Chebyshev distance d from
    the centre, ``best0[d]``) and of the others per grid (``bestq[k, d]``), then nested over
    d <= w: the same maxima as reading each grid's square (max is exact)."""
    gmin = cur_id - need[nq - 1]
    u3 = np.uint64(3)
    u7 = np.uint64(7)
    ninf = -np.inf
    for d in range(W + 1):
        best0[d] = ninf
        for k in range(nq):
            bestq[k, d] = ninf
    base0 = np.uint64(slots[0]) * np.uint64(NN)
    for r in range(2 * W + 1):
        dr = abs(r - W)
        rowc = (i - W + r) * N + j - W
        for kk in range(2 * W + 1):
            d = max(dr, abs(kk - W))
            cc = rowc + kk
            ucc = np.uint64(cc)  # unsigned indices: no wraparound checks
            v = ring_flat[base0 + ucc]
            if not ((recent[ucc >> u3] >> (ucc & u7)) & 1) or stamp[ucc] <= gmin:
                best0[d] = max(best0[d], v)
                continue
            st = stamp[ucc]
            for k in range(nq):
                q = need[k]
                vq = v
                if q > 0 and st > cur_id - q:  # changed since grid q: read that grid
                    vq = ring_flat[np.uint64(slots[q]) * np.uint64(NN) + ucc]
                    counts[2] += 1
                bestq[k, d] = max(bestq[k, d], vq)
    for k in range(nq):
        m = ninf
        for w in range(W + 1):
            m = max(m, max(best0[w], bestq[k, w]))
            res[k, w] = m


@_jit
def _pnew_maxima_py(ring_flat, NN, N, slots, cells, W, cur_id, stamp, cmap, e_cell, e_epoch,
                    e_used, call, e_lo, e_hi, e_vals, next_e, epoch, ent, pend_val,
                    pend_pos, counts, recent):  # pragma: no cover - compiled
    """First half of :func:`pnew_patterns`: the log-odds whose sigmoid is still needed.

    ``slots[q]`` is the grid q frames back (q = 0..A, the newest first). For distinct cell c,
    ``pend_val[c]`` is minus its log-odds in the newest grid (P_occ(t) after the sigmoid, whose
    ``exp(−l)`` the caller takes with numpy: ``exp(pend_val)``); then, for
    every grid q whose square maxima around the cell are not cached yet, the maxima of the
    squares of half-size w = 0..W (paper Eq. 2 by the max-filter identity), pending at
    ``pend_pos`` (flat index into ``e_vals`` (E, S, W + 1), where the caller stores their
    sigmoids). A stored grid never changes while in the ring, so cached maxima stay valid; a
    past grid's maxima come from the newest grid except where cells changed since
    (:func:`_past_maxima`).
    Cache entry ``e`` of cell ``f = i·N + j`` (``cmap[f] = e``, ``e_cell[e] = f``, valid in
    ``e_epoch[e] == epoch``) holds grid ids ``e_lo[e]..e_hi[e]`` at ``e_vals[e, id % S]``;
    entries are recycled round-robin, never one used in this call (``e_used[e] == call``).
    ``ent[c]`` gets the cell's entry. ``counts`` gets the cells not cached before, the past
    grids' square maxima made, and the changed cells' past values read from the ring.
    Returns the pending count."""
    n = cells.shape[0]
    A = slots.shape[0] - 1
    S = e_vals.shape[1]
    E = e_cell.shape[0]
    Wp = W + 1
    row = np.empty((2 * W + 1, Wp), ring_flat.dtype)
    best0 = np.empty(Wp, ring_flat.dtype)
    bestq = np.empty((A + 1, Wp), ring_flat.dtype)
    res = np.empty((A + 1, Wp), ring_flat.dtype)
    need = np.empty(A + 1, np.int64)
    uN = np.uint64(N)
    base0 = np.uint64(slots[0]) * np.uint64(NN)
    for c in range(n):
        pend_val[c] = -ring_flat[base0 + np.uint64(cells[c, 0]) * uN + np.uint64(cells[c, 1])]
    # the squares of the cells not cached (every grid's, and their stamps) asked for before
    # they are read: their reads below are scattered over the ring (memory-bound; the same
    # values, a hint only)
    uW2 = np.uint64(2 * W)
    for c in range(n):
        i = cells[c, 0]
        j = cells[c, 1]
        f = i * N + j
        e = cmap[f]
        if e < 0 or e_cell[e] != f or e_epoch[e] != epoch:
            for r in range(2 * W + 1):
                rowc = np.uint64((i - W + r) * N + j - W)
                _prefetch(stamp, rowc)
                _prefetch(stamp, rowc + uW2)
                for q in range(A + 1):
                    sq = np.uint64(slots[q]) * np.uint64(NN) + rowc
                    _prefetch(ring_flat, sq)
                    _prefetch(ring_flat, sq + uW2)
    k = n
    counts[:] = 0
    for c in range(n):
        i = cells[c, 0]
        j = cells[c, 1]
        f = i * N + j
        e = cmap[f]
        if e < 0 or e_cell[e] != f or e_epoch[e] != epoch:
            e = next_e[0]
            while e_used[e] == call:
                e = (e + 1) % E
            next_e[0] = (e + 1) % E
            if e_cell[e] >= 0 and cmap[e_cell[e]] == e:
                cmap[e_cell[e]] = -1
            cmap[f] = e
            e_cell[e] = f
            e_epoch[e] = epoch
            e_lo[e] = 1
            e_hi[e] = 0
            counts[0] += 1
        e_used[e] = call
        ent[c] = e
        nq = 0
        for q in range(A + 1):
            gid = cur_id - q
            if not (e_lo[e] <= gid and gid <= e_hi[e]):
                need[nq] = q
                nq += 1
        if nq == 1 and need[0] == 0:  # the newest grid only (a cell that stays a candidate)
            _square_maxima(ring_flat, base0 + np.uint64(i - W) * uN + np.uint64(j), uN, W, row,
                           best0)
            for w in range(Wp):
                res[0, w] = best0[w]
        elif nq:
            _past_maxima(ring_flat, NN, N, slots, i, j, W, cur_id, need, nq, stamp, recent, row,
                         best0, bestq, res, counts)
        for kq in range(nq):
            q = need[kq]
            gid = cur_id - q
            if q > 0:
                counts[1] += 1
            pos = (e * S + gid % S) * Wp
            for w in range(Wp):
                pend_val[k] = -res[kq, w]
                pend_pos[k] = pos + w
                k += 1
        e_lo[e] = cur_id - A
        e_hi[e] = cur_id
    return k


@_jit
def _pnew_front_py(xy, beams, offsets, width, gap, x, y, c, s, cell_size, i0, j0, N, margin,
                   max_width, min_points, max_points, idmap, ring_flat, NN, slots, W, cur_id,
                   stamp, cmap, e_cell, e_epoch, e_used, call, e_lo, e_hi, e_vals, next_e,
                   epoch, counts, recent, pend_val, pend_pos):  # pragma: no cover - compiled
    """:func:`_candidate_cells_py` then :func:`_pnew_maxima_py` on the candidates' cells, in
    one call: (candidate mask, candidate indices, their n_points, gap and width, the row of
    every candidate point in the distinct cells, the distinct cells' count, their cache
    entries and the number of pending log-odds written to the scratch ``pend_val``, their
    positions to ``pend_pos``, each with room for ``len(beams) · (1 + (A + 1)(W + 1))``, and
    the candidates' largest n_points (0 without a candidate))."""
    cand, ucells, inverse = _candidate_cells_py(xy, beams, offsets, width, x, y, c, s,
                                                cell_size, i0, j0, N, margin, max_width,
                                                min_points, max_points, idmap)
    M = cand.shape[0]
    nc = 0
    for m in range(M):
        if cand[m]:
            nc += 1
    cand_idx = np.empty(nc, np.int64)
    npts = np.empty(nc, np.int64)
    gap_c = np.empty(nc)
    width_c = np.empty(nc)
    q = 0
    for m in range(M):
        if cand[m]:
            cand_idx[q] = m
            npts[q] = offsets[m + 1] - offsets[m]
            gap_c[q] = gap[m]
            width_c[q] = width[m]
            q += 1
    u = ucells.shape[0]
    ent = np.empty(u, np.int64)
    k = _pnew_maxima_py(ring_flat, NN, N, slots, ucells, W, cur_id, stamp, cmap, e_cell,
                        e_epoch, e_used, call, e_lo, e_hi, e_vals, next_e, epoch, ent,
                        pend_val, pend_pos, counts, recent)
    H = 0
    for q in range(nc):
        H = max(H, npts[q])
    return cand, cand_idx, npts, gap_c, width_c, inverse, u, ent, k, H


@_jit
def _padded_block_sum(a, start, stride, m, H):  # pragma: no cover - compiled
    """:func:`_pairwise_block` of the H (<= 128) values ``a[start + h · stride]`` for h < m
    followed by H − m zeros, without adding the zeros: the same accumulators in the same
    order (a sum of 8 accumulators when H >= 8, the tail after the last whole 8 added one by
    one), each addition of +0.0 left out, which leaves a value unchanged unless it is −0.0:
    the values must be non-negative (P_new: a product of a probability and 1 − one), then no
    partial sum is −0.0 and the bits are those of the padded row's sum (tested)."""
    if H < 8:
        res = 0.0
        for h in range(m):
            res += a[start + h * stride]
        return res
    n8 = H - H % 8
    r0 = a[start] if m > 0 else 0.0
    r1 = a[start + stride] if m > 1 else 0.0
    r2 = a[start + 2 * stride] if m > 2 else 0.0
    r3 = a[start + 3 * stride] if m > 3 else 0.0
    r4 = a[start + 4 * stride] if m > 4 else 0.0
    r5 = a[start + 5 * stride] if m > 5 else 0.0
    r6 = a[start + 6 * stride] if m > 6 else 0.0
    r7 = a[start + 7 * stride] if m > 7 else 0.0
    i = 8
    while i < n8 and i < m:
        q = start + i * stride
        r0 += a[q]
        if i + 1 < m:
            r1 += a[q + stride]
        if i + 2 < m:
            r2 += a[q + 2 * stride]
        if i + 3 < m:
            r3 += a[q + 3 * stride]
        if i + 4 < m:
            r4 += a[q + 4 * stride]
        if i + 5 < m:
            r5 += a[q + 5 * stride]
        if i + 6 < m:
            r6 += a[q + 6 * stride]
        if i + 7 < m:
            r7 += a[q + 7 * stride]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for h in range(n8, m):
        res += a[start + h * stride]
    return res


@_jit
def _pnew_fill_py(sig, n, pend_pos, e_vals, ent, cur_id, A, inverse, n_points, window, H,
                  vals, avg, lag):  # pragma: no cover - compiled
    """Second half of :func:`pnew_patterns`: ``sig`` holds numpy's ``exp(−l)`` of the pending
    log-odds; their sigmoids ``1 / (1 + exp(−l))`` (:func:`detection.grid.sigmoid`'s
    operations after its exp: the same bits) are made in place, those of ``sig[n:]`` stored
    in the cache; then write the compact patterns ``vals`` (P, W + 1, Λ) of the candidates' points in
    order: for point p (distinct cell ``u = inverse[p]``) and lag a < A,
    ``P_new = P_occ(t)[u] · (1 − s)`` (Eq. 2; ``sig[u]`` = P_occ(t), ``s`` the sigmoid of the
    square's max log-odds in the grid a + 1 frames back); NaN for lags a >= A; and Eq. 16–17
    at ``window`` as :func:`_summary_py` on the patterns padded to ``H`` points (``avg``,
    ``lag``, every entry written: NaN where no lag has a value): the same values as the
    padded layout of :class:`detection.patterns.SegmentBatch`."""
    Wp = e_vals.shape[2]
    S = e_vals.shape[1]
    flat = e_vals.reshape(-1)
    for k in range(sig.shape[0]):
        sig[k] = 1.0 / (1.0 + sig[k])
    for k in range(n, sig.shape[0]):
        flat[pend_pos[k]] = sig[k]
    P, _, L = vals.shape
    nan = np.nan
    of = vals.reshape(-1)
    SW = S * Wp
    goff = np.empty(max(A, 1), np.uint64)  # per lag, the offset of its grid's maxima
    for a in range(A):
        goff[a] = np.uint64(((cur_id - a - 1) % S) * Wp)
    for p in range(P):
        u = inverse[p]
        pu = sig[u]
        eb = np.uint64(ent[u] * SW)
        base = np.uint64(p * Wp * L)  # unsigned indices: no wraparound checks
        for w in range(Wp):  # (the output row by row: 0.044 -> 0.034 CPU ms a hall frame)
            ow = base + np.uint64(w * L)
            ew = eb + np.uint64(w)
            for a in range(A):
                of[ow + np.uint64(a)] = pu * (1.0 - flat[ew + goff[a]])
            for a in range(A, L):
                of[ow + np.uint64(a)] = nan
    # Eq. 16-17 (numpy's nansum order over the row padded to H points; the first maximising
    # lag)
    rowbuf = np.zeros(max(H, 1))
    p = 0
    for i in range(n_points.shape[0]):
        m = n_points[i]
        best = -math.inf
        arg = -1
        for a in range(A):
            if H <= 128:  # the same sum without the padding's zeros (_padded_block_sum)
                t = _padded_block_sum(of, p * Wp * L + window * L + a, Wp * L, m, H)
            else:
                for h in range(m):
                    rowbuf[h] = of[(p + h) * Wp * L + window * L + a]
                t = _pairwise_sum(rowbuf, 0, H)
            if arg < 0 or t > best:
                best = t
                arg = a
        for h in range(m):
            rowbuf[h] = 0.0
        if arg >= 0 and H > 0:
            avg[i] = best / m
            lag[i] = arg + 1
        else:
            avg[i] = nan
            lag[i] = nan
        p += m


@_jit
def _pad_py(vals, n_points, out):  # pragma: no cover - compiled
    """The padded patterns ``out`` (n, W + 1, Λ, H) of the compact ``vals`` (P, W + 1, Λ)
    (segments' points concatenated in order), NaN past each segment's points, written once in
    memory order."""
    n, Wp, L, H = out.shape
    of = out.reshape(-1)
    vf = vals.reshape(-1)
    nan = np.nan
    p = 0
    pos = 0
    for i in range(n):
        m = n_points[i]
        for w in range(Wp):
            for a in range(L):
                for h in range(m):
                    of[pos + h] = vf[((p + h) * Wp + w) * L + a]
                for h in range(m, H):
                    of[pos + h] = nan
                pos += H
        p += m


@_jit
def _segment_py(r, v, wraps, thr):  # pragma: no cover - compiled
    """:func:`detection.segmentation.segment_scan` in one pass: (status, first, last,
    n_points, beams, offsets); status 1 when a valid beam has a non-finite range."""
    n = r.shape[0]
    z = np.zeros(0, np.int64)
    any_valid = False
    for i in range(n):
        if v[i]:
            any_valid = True
            if not math.isfinite(r[i]):
                return 1, z, z, z, z, np.zeros(1, np.int64)
    if n == 0 or not any_valid:
        return 0, z, z, z, z, np.zeros(1, np.int64)
    link = np.empty(max(n - 1, 0), np.bool_)
    all_linked = True
    for i in range(n - 1):
        link[i] = v[i] and v[i + 1] and abs(r[i + 1] - r[i]) <= thr
        all_linked = all_linked and link[i]
    wrap_link = wraps and n > 1 and v[n - 1] and v[0] and abs(r[0] - r[n - 1]) <= thr
    if wrap_link and all_linked:
        one = np.zeros(1, np.int64)
        return (0, one, np.full(1, n - 1, np.int64), np.full(1, n, np.int64),
                np.arange(n).astype(np.int64), np.array([0, n], np.int64))
    first = np.empty(n, np.int64)
    last = np.empty(n, np.int64)
    K = 0
    L = 0
    for i in range(n):
        if v[i] and (i == 0 or not link[i - 1]):
            first[K] = i
            K += 1
        if v[i] and (i == n - 1 or not link[i]):
            last[L] = i
            L += 1
    if wrap_link:  # the run ending at n-1 continues with the run starting at 0 (K >= 2)
        f2 = np.empty(K - 1, np.int64)
        l2 = np.empty(K - 1, np.int64)
        for k in range(K - 2):
            f2[k] = first[k + 1]
            l2[k] = last[k + 1]
        f2[K - 2] = first[K - 1]
        l2[K - 2] = last[0]
        first = f2
        last = l2
        K -= 1
    else:
        first = first[:K].copy()
        last = last[:K].copy()
    n_points = np.empty(K, np.int64)
    offsets = np.empty(K + 1, np.int64)
    offsets[0] = 0
    for k in range(K):
        n_points[k] = last[k] - first[k] + 1 if last[k] >= first[k] else last[k] + n - first[k] + 1
        offsets[k + 1] = offsets[k] + n_points[k]
    beams = np.empty(offsets[K], np.int64)
    for k in range(K):
        for q in range(n_points[k]):
            beams[offsets[k] + q] = (first[k] + q) % n
    return 0, first, last, n_points, beams, offsets


@_jit
def _feature_sums_py(xy, ranges, first, last, beams, offsets, wraps):  # pragma: no cover - compiled
    """gap (paper §3, as :func:`detection.features.segment_features`) and the coordinate sums
    of every segment's points in ``np.add.reduceat``'s order (first point + the pairwise sum
    of the rest)."""
    M = first.shape[0]
    gap = np.empty(M)
    sums = np.empty((M, 2))
    for m in range(M):
        rf = ranges[first[m]]
        rl = ranges[last[m]]
        if wraps:
            left = abs(rf - ranges[last[(m - 1) % M]])
            right = abs(rl - ranges[first[(m + 1) % M]])
        else:
            left = abs(rf - ranges[last[m - 1]]) if m > 0 else np.nan
            right = abs(rl - ranges[first[m + 1]]) if m < M - 1 else np.nan
        if math.isnan(left):
            g = right
        elif math.isnan(right):
            g = left
        else:
            g = max(left, right)
        gap[m] = 0.0 if math.isnan(g) else g
    col = np.empty(beams.shape[0])
    for d in range(2):
        for p in range(beams.shape[0]):
            col[p] = xy[beams[p], d]
        for m in range(M):
            lo = offsets[m]
            cnt = offsets[m + 1] - lo
            sums[m, d] = col[lo] if cnt == 1 else col[lo] + _pairwise_sum(col, lo + 1, cnt - 1)
    return gap, sums


@_jit
def _scan_front_py(r, v, wraps, thr, xy, leg_lo, leg_hi, source, mounts, x, y, c, s,
                   hits, origins, weak):  # pragma: no cover - compiled
    """Segmentation (:func:`_segment_py`), the features of :func:`detection.features.
    segment_features` (``math.hypot`` is libm's ``hypot`` like ``np.hypot``; the other
    operations in numpy's order) and the world beams of the grid update in one call.

    ``hits`` / ``origins`` (n, 2) get the world end points and laser origins of the valid
    beams in scan order (``recordings.model.transform_points``' operations with ``c, s`` the
    cosine and sine of the heading; mount ``mounts[source[b]]``), ``weak`` whether a valid
    beam is a single-beam segment. Returns (status, first, last, n_points, beams, offsets,
    width, gap, centroid, leg_centre, n_valid); status 1: a valid beam has a non-finite
    range, 2: a non-finite world point or origin."""
    status, first, last, n_points, beams, offsets = _segment_py(r, v, wraps, thr)
    M = first.shape[0]
    width = np.empty(M)
    centroid = np.empty((M, 2))
    leg = np.empty((M, 2))
    gap = np.empty(M)
    nv = 0
    if status != 0:
        return status, first, last, n_points, beams, offsets, width, gap, centroid, leg, nv
    if M:
        gap, sums = _feature_sums_py(xy, r, first, last, beams, offsets, wraps)
        k4 = math.pi / 4.0
        for m in range(M):
            width[m] = math.hypot(xy[first[m], 0] - xy[last[m], 0],
                                  xy[first[m], 1] - xy[last[m], 1])
            cx = sums[m, 0] / n_points[m]
            cy = sums[m, 1] / n_points[m]
            centroid[m, 0] = cx
            centroid[m, 1] = cy
            rho = min(max(width[m] / 2.0, leg_lo), leg_hi)
            norm = math.hypot(cx, cy)
            dn = norm if norm > 0 else 1.0
            f = k4 * rho
            leg[m, 0] = cx + f * (cx / dn)
            leg[m, 1] = cy + f * (cy / dn)
    n = r.shape[0]
    single = np.zeros(n, np.bool_)
    for m in range(M):
        if n_points[m] == 1:
            single[first[m]] = True
    ok = True
    for b in range(n):
        if not v[b]:
            continue
        px = xy[b, 0]
        py = xy[b, 1]
        hits[nv, 0] = x + c * px - s * py
        hits[nv, 1] = y + s * px + c * py
        mx = mounts[source[b], 0]
        my = mounts[source[b], 1]
        origins[nv, 0] = x + c * mx - s * my
        origins[nv, 1] = y + s * mx + c * my
        weak[nv] = single[b]
        ok = ok and (math.isfinite(hits[nv, 0]) and math.isfinite(hits[nv, 1])
                     and math.isfinite(origins[nv, 0]) and math.isfinite(origins[nv, 1]))
        nv += 1
    if not ok:
        status = 2
    return status, first, last, n_points, beams, offsets, width, gap, centroid, leg, nv


@_jit
def _candidate_cells_py(xy, beams, offsets, width, x, y, c, s, cell_size, i0, j0, N, margin,
                        max_width, min_points, max_points, idmap):  # pragma: no cover - compiled
    """The coarse size prefilter and the distinct grid cells of the candidates' points.

    Segment ``m`` (beams ``beams[offsets[m]:offsets[m+1]]`` of the robot-frame points ``xy``)
    is a candidate when every point's cell (world point ``(x + c·px − s·py, y + s·px + c·py)``,
    as :func:`recordings.model.transform_points`) lies ``margin`` cells inside the window and
    its width and point count are within bounds. Returns the candidate mask, the distinct
    cells of the candidates' points (in order of first appearance) and, per candidate point,
    its row in those cells. ``idmap`` (N·N int32, all −1) is left all −1.
    """
    M = offsets.shape[0] - 1
    P = beams.shape[0]
    cand = np.zeros(M, np.bool_)
    cells = np.empty((P, 2), np.int64)
    for m in range(M):
        ok = True
        for p in range(offsets[m], offsets[m + 1]):
            b = beams[p]
            px = xy[b, 0]
            py = xy[b, 1]
            wx = x + c * px - s * py
            wy = y + s * px + c * py
            ci = np.int64(np.floor(wx / cell_size)) - i0
            cj = np.int64(np.floor(wy / cell_size)) - j0
            cells[p, 0] = ci
            cells[p, 1] = cj
            if ci < margin or cj < margin or ci >= N - margin or cj >= N - margin:
                ok = False
        n = offsets[m + 1] - offsets[m]
        cand[m] = ok and width[m] <= max_width and n >= min_points and n <= max_points
    inverse = np.empty(P, np.int64)
    ucells = np.empty((P, 2), np.int64)
    q = 0
    u = 0
    for m in range(M):
        if not cand[m]:
            continue
        for p in range(offsets[m], offsets[m + 1]):
            f = cells[p, 0] * N + cells[p, 1]
            if idmap[f] < 0:
                idmap[f] = u
                ucells[u, 0] = cells[p, 0]
                ucells[u, 1] = cells[p, 1]
                u += 1
            inverse[q] = idmap[f]
            q += 1
    for k in range(u):
        idmap[ucells[k, 0] * N + ucells[k, 1]] = -1
    return cand, ucells[:u].copy(), inverse[:q].copy()


@_jit
def _pairwise_block(a, lo, n):  # pragma: no cover - compiled
    """numpy's pairwise summation of ``a[lo:lo + n]`` for n <= 128: a plain loop below 8
    elements, else 8 accumulators combined as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@_jit
def _pairwise_sum(a, lo, n):  # pragma: no cover - compiled
    """The sum of ``a[lo:lo + n]`` in the order ``np.sum`` adds a contiguous axis: blocks of
    at most 128 (:func:`_pairwise_block`), larger spans split at ``n2 = n//2 − (n//2) % 8`` and
    the halves added (numpy recurses; this walks the same tree with explicit stacks)."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    los = np.empty(64, np.int64)
    ns = np.empty(64, np.int64)
    st = np.zeros(64, np.int64)
    vals = np.empty(64)
    sp = 0
    vp = 0
    los[0] = lo
    ns[0] = n
    while sp >= 0:
        l0, m = los[sp], ns[sp]
        if m <= 128:
            vals[vp] = _pairwise_block(a, l0, m)
            vp += 1
            sp -= 1
            continue
        n2 = m // 2
        n2 -= n2 % 8
        if st[sp] == 0:
            st[sp] = 1
            sp += 1
            los[sp], ns[sp], st[sp] = l0, n2, 0
        elif st[sp] == 1:
            st[sp] = 2
            sp += 1
            los[sp], ns[sp], st[sp] = l0 + n2, m - n2, 0
        else:
            vals[vp - 2] = vals[vp - 2] + vals[vp - 1]
            vp -= 1
            sp -= 1
    return vals[0]


@_jit
def _summary_py(pnew, n_points, window, avg, lag):  # pragma: no cover - compiled
    """Eq. 16–17 as :func:`detection.pnew.pnew_summary` (NaN padding summed as 0, in numpy's
    order; lags without a reference grid skipped; the first maximising lag)."""
    n, L, H = pnew.shape[0], pnew.shape[2], pnew.shape[3]
    row = np.empty(H)
    for i in range(n):
        best = -math.inf
        arg = -1
        for j in range(L):
            if math.isnan(pnew[i, window, j, 0]):
                continue
            for h in range(H):
                v = pnew[i, window, j, h]
                row[h] = 0.0 if math.isnan(v) else v
            t = _pairwise_sum(row, 0, H)
            if arg < 0 or t > best:
                best = t
                arg = j
        if arg >= 0:
            avg[i] = best / n_points[i]
            lag[i] = arg + 1


ENGINES = ("auto", "numba", "numpy")


def resolve_engine(engine: str) -> str:
    """``"numba"`` or ``"numpy"`` for an engine name (``"auto"``: numba when it imports)."""
    from detection.errors import DetectionError
    if engine not in ENGINES:
        raise DetectionError(f"detection: field 'engine': {engine!r} is not one of {ENGINES}")
    if engine == "auto":
        return "numba" if HAVE_NUMBA else "numpy"
    if engine == "numba" and not HAVE_NUMBA:
        raise DetectionError("detection: field 'engine': numba is not installed")
    return engine


def grid_update(flat: np.ndarray, mark: np.ndarray, token: int, origins: np.ndarray,
                hits: np.ndarray, weak: np.ndarray, cell_size: float, free_margin: float,
                grid_origin: tuple[int, int], n_cells: int, K: int, ca: np.ndarray,
                sa: np.ndarray, l_free: float, l_occ: float, l_occ_weak: float, l_min: float,
                l_max: float, sat: np.ndarray, stamp: np.ndarray,
                grid_id: int, log: "ChangeLog", blk: np.ndarray) -> int:
    """The numba inverse sensor model (see the module docstring); ``flat`` changes in place.

    ``flat`` is the newest grid as a flat float32 view, ``mark`` a uint8 array of the same
    size, ``token`` (1..255) a value not in ``mark``, ``stamp`` an int32 array of the same size
    that gets ``grid_id`` where a cell changed; ``log`` (:class:`ChangeLog`, prepared by
    :meth:`ChangeLog.begin`) records the changes; ``blk`` the per-block counts of cells whose
    ``sat`` bit is clear (:func:`block_counts`). Returns the cells changed.
    """
    # Python scalars, not numpy ones: numba's dispatcher types those far faster
    return int(_grid_update_py(
        flat, mark, int(token), origins, hits, weak.view(np.uint8), float(cell_size),
        float(free_margin), int(grid_origin[0]), int(grid_origin[1]), int(n_cells), int(K),
        int(ca.shape[0]), ca, sa, float(l_free), float(l_occ), float(l_occ_weak), float(l_min),
        float(l_max), sat, stamp, int(grid_id), log.recent, log.log_c, log.state,
        int(log.exp_lo), int(log.exp_hi), int(log.span), blk))


def saturated(flat: np.ndarray, l_min: float, sat: np.ndarray) -> None:
    """Recompute the bitmap ``sat`` of the cells of a flat grid at ``l_min``."""
    _saturated_py(flat, float(l_min), sat)


def block_counts(sat: np.ndarray, n_cells: int, blk: np.ndarray) -> None:
    """Recompute ``blk`` (int32, ((N + 15) >> 4)²): per block of 16 × 16 cells of an N × N
    grid, the cells whose bit of ``sat`` is clear (see :func:`grid_update`)."""
    _block_counts_py(sat, int(n_cells), blk)


def copy_logged(dst: np.ndarray, src: np.ndarray, log: "ChangeLog", lo: int, hi: int) -> None:
    """Copy into ring slot ``dst`` the cells of ``src`` named by the change-log entries
    ``lo..hi − 1`` (see ``_copy_logged_py``)."""
    _copy_logged_py(dst, src, log.log_c, int(lo), int(hi))


def candidate_cells(xy: np.ndarray, beams: np.ndarray, offsets: np.ndarray, width: np.ndarray,
                    pose: tuple[float, float, float], cell_size: float,
                    grid_origin: tuple[int, int], n_cells: int, margin: int, max_width: float,
                    min_points: int, max_points: int,
                    idmap: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(candidate mask (M,), distinct cells (u, 2), row of every candidate point) — see
    ``_candidate_cells_py``."""
    x, y, th = pose
    return _candidate_cells_py(
        np.ascontiguousarray(xy, np.float64), np.ascontiguousarray(beams, np.int64),
        np.ascontiguousarray(offsets, np.int64),
        np.ascontiguousarray(width, np.float64), float(x), float(y), math.cos(th), math.sin(th),
        float(cell_size), int(grid_origin[0]), int(grid_origin[1]), int(n_cells), int(margin),
        float(max_width), int(min_points), int(max_points), idmap)


def pnew_summary(pnew: np.ndarray, n_points: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """average_pnew (Eq. 16) and t_pnew (Eq. 17), as :func:`detection.pnew.pnew_summary`."""
    n = pnew.shape[0]
    avg = np.full(n, np.nan)
    lag = np.full(n, np.nan)
    if n and pnew.shape[3]:
        _summary_py(pnew, np.asarray(n_points, np.int64), np.int64(window),
                                        avg, lag)
    return avg, lag


def patch_max(ring: np.ndarray, slots: np.ndarray, cells: np.ndarray, windows: int) -> np.ndarray:
    """(n, W + 1, len(slots)) float32: max log-odds of every square of half-size w = 0..W
    around each cell in the grids ``ring[slots]`` (``ring`` C-contiguous (S, N, N))."""
    S, N, _ = ring.shape
    out = np.empty((cells.shape[0], windows + 1, slots.shape[0]), np.float32)
    _patch_max_py(ring.reshape(-1), np.int64(N * N), np.int64(N), np.asarray(slots, np.int64),
                  np.asarray(cells, np.int64), np.int64(windows), out)
    return out


@_jit
def _majority_py(beam_class, beams, offsets, out):  # pragma: no cover - compiled
    for m in range(offsets.shape[0] - 1):
        n0 = n1 = n2 = 0
        for k in range(offsets[m], offsets[m + 1]):
            c = beam_class[beams[k]]
            if c == -1:  # NO_RETURN
                continue
            if c == 0:
                n0 += 1
            elif c == 1:
                n1 += 1
            elif c == 2:
                n2 += 1
            else:
                return 1
        if n0 + n1 + n2 == 0:
            out[m] = -1
        else:  # ties: mp, then sp, then so (the first maximum in that order)
            best, most = 1, n1
            if n2 > most:
                best, most = 2, n2
            if n0 > most:
                best = 0
            out[m] = best
    return 0


_MAJORITY_NAMES = {-1: None, 0: "so", 1: "mp", 2: "sp"}  # CLASS_CODES, NO_RETURN -> None


def majority_classes(beam_class: np.ndarray, beams: np.ndarray,
                     offsets: np.ndarray) -> list[str | None] | None:
    """The majority true class of every segment's beams (``detection.truth._majority``: the
    same names; None where no beam is labelled), or None when a code is outside
    ``CLASS_CODES`` / ``NO_RETURN`` or the codes are not integers (the caller then lets
    ``_majority`` name the error)."""
    bc = np.asarray(beam_class)
    if bc.dtype.kind not in "iu":
        return None
    out = np.empty(max(offsets.shape[0] - 1, 0), np.int64)
    if _majority_py(np.ascontiguousarray(bc), beams, offsets, out):
        return None
    return list(map(_MAJORITY_NAMES.__getitem__, out.tolist()))  # (no Python frame per name)


def segment(ranges: np.ndarray, valid: np.ndarray, wraps: bool, jump_threshold: float):
    """``(status, first, last, n_points, beams, offsets)`` of ``_segment_py``."""
    return _segment_py(np.ascontiguousarray(ranges, np.float64), np.ascontiguousarray(valid, np.bool_),
                       bool(wraps), float(jump_threshold))


def scan_front(ranges: np.ndarray, valid: np.ndarray, wraps: bool, jump_threshold: float,
               xy: np.ndarray, leg_radius: tuple[float, float], source: np.ndarray,
               mounts: np.ndarray, pose: tuple[float, float, float]):
    """``(status, first, last, n_points, beams, offsets, width, gap, centroid, leg_centre,
    hits, origins, weak)`` of ``_scan_front_py`` (world beams of the valid beams only)."""
    x, y, th = pose
    n = ranges.shape[0]
    hits = np.empty((n, 2))
    origins = np.empty((n, 2))
    weak = np.empty(n, np.bool_)
    out = _scan_front_py(ranges, valid, bool(wraps), float(jump_threshold), xy,
                         float(leg_radius[0]), float(leg_radius[1]), source, mounts, float(x),
                         float(y), math.cos(th), math.sin(th), hits, origins, weak)
    nv = out[-1]
    return (*out[:-1], hits[:nv], origins[:nv], weak[:nv])


def feature_sums(xy: np.ndarray, ranges: np.ndarray, first: np.ndarray, last: np.ndarray,
                 beams: np.ndarray, offsets: np.ndarray, wraps: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(gap, sums)`` of ``_feature_sums_py``."""
    return _feature_sums_py(np.ascontiguousarray(xy, np.float64),
                            np.ascontiguousarray(ranges, np.float64), first, last, beams, offsets,
                            bool(wraps))


@_jit
def _rebuild_recent_py(stamp, thr, recent):  # pragma: no cover - compiled
    """The bitmap ``recent`` of the cells whose stamp is above ``thr``."""
    n = stamp.shape[0]
    n8 = n // 8
    for b in range(n8):  # a byte from 8 stamps, branch-free
        byte = np.uint8(0)
        for k in range(8):
            byte |= np.uint8(stamp[b * 8 + k] > thr) << np.uint8(k)
        recent[b] = byte
    if n8 < recent.shape[0]:
        byte = np.uint8(0)
        for c in range(n8 * 8, n):
            byte |= np.uint8(stamp[c] > thr) << np.uint8(c - n8 * 8)
        recent[n8] = byte


class ChangeLog:
    """The cells that the numba engine's last grid updates changed.

    Every cell an update changes is logged (a ring buffer of ``capacity`` entries, ``log_c``;
    ``state[0]`` counts the entries written, ``state[1]`` the updates). ``recent`` is a bitmap
    (cache-resident) of the cells that may have changed within the last ``span`` updates: a
    cell outside it is the same in every stored grid, so the P_new kernel reads it from the
    newest grid only; an entry leaves ``recent`` ``span`` updates later unless its cell
    changed since. A new ring slot copies from the newest grid only the logged cells
    (:meth:`detection.grid.OccupancyGrids._copy_newest`).

    (The log held the old values too, chained per cell, so that P_new could read past grids'
    values from it; reading them from the stored grids proved as fast, so that was removed.)
    """

    def __init__(self, n_cells: int, span: int, capacity: int = 1 << 17) -> None:
        if capacity & (capacity - 1):
            raise ValueError("ChangeLog: capacity must be a power of two")
        self.span = int(span)
        self.recent = np.zeros(-(-n_cells * n_cells // 8), np.uint8)
        self.log_c = np.zeros(capacity, np.int64)  # the changed cells
        self.state = np.zeros(2, np.int64)  # entries written, serial of the current update
        self.starts: dict[int, int] = {}  # update serial -> entries written before it
        self.exp_lo = self.exp_hi = 0
        self.stale = False  # ``recent`` must be rebuilt from the stamps

    @property
    def capacity(self) -> int:
        return int(self.log_c.shape[0])

    def reset(self) -> None:
        """The grids were reset (every stamp 0)."""
        self.recent.fill(0)
        self.stale = False

    def invalidate(self, grid_id: int) -> None:
        """Grid ``grid_id`` was stored other than by an update (every stamp set to it)."""
        self.stale = True

    def begin(self, stamp: np.ndarray, grid_id: int) -> None:
        """Prepare the update that writes grid ``grid_id``: a new serial, the entries of the
        update ``span`` back (their cells leave ``recent`` if unchanged since), a rebuilt
        ``recent`` when stale or when those entries were overwritten."""
        total = int(self.state[0])
        serial = int(self.state[1]) + 1
        self.state[1] = serial
        self.starts[serial] = total
        lo = self.starts.pop(serial - self.span, None)
        hi = self.starts.get(serial - self.span + 1)
        self.exp_lo = self.exp_hi = 0
        if lo is not None and hi is not None:
            if lo >= total - self.capacity:
                self.exp_lo, self.exp_hi = lo, hi
            else:
                self.stale = True
        self.refresh(stamp, grid_id)

    def refresh(self, stamp: np.ndarray, grid_id: int) -> None:
        """Rebuild ``recent`` from the stamps if stale (newest grid id ``grid_id``)."""
        if self.stale:
            _rebuild_recent_py(stamp, int(grid_id - self.span), self.recent)
            self.stale = False


class PatchCache:
    """Storage of :func:`pnew_patterns` for one :class:`detection.grid.OccupancyGrids`: the
    sigmoids of square maxima of past grids around candidate cells, kept across frames."""

    def __init__(self, n_cells: int, windows: int, slots: int, capacity: int = 4096) -> None:
        self.windows = int(windows)
        self.cmap = np.full(n_cells * n_cells, -1, np.int32)
        self.e_cell = np.full(capacity, -1, np.int64)
        self.e_epoch = np.full(capacity, -1, np.int64)
        self.e_used = np.full(capacity, -1, np.int64)
        self.e_lo = np.ones(capacity, np.int64)
        self.e_hi = np.zeros(capacity, np.int64)
        self.e_vals = np.zeros((capacity, slots, windows + 1), np.float64)
        self.next_e = np.zeros(1, np.int64)
        self.calls = 0
        #: in the last call: cells not cached before, past grids' square maxima read, and
        #: those shared with the newest grid (no cell of the square changed since)
        self.counts = np.zeros(3, np.int64)
        self._pend = (np.empty(0), np.empty(0, np.int64))

    @property
    def capacity(self) -> int:
        return int(self.e_cell.shape[0])

    def scratch(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Buffers (float64, int64) of at least ``size`` elements for the pending log-odds of
        a call and their positions, reused across calls (no fresh pages per frame)."""
        if self._pend[0].shape[0] < size:
            self._pend = (np.zeros(size), np.zeros(size, np.int64))
        return self._pend


def pnew_patterns(ring: np.ndarray, slots: np.ndarray, cells: np.ndarray, inverse: np.ndarray,
                  n_points: np.ndarray, windows: int, lags: int, cur_id: int, epoch: int,
                  stamp: np.ndarray, cache: PatchCache, log: ChangeLog,
                  window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The padded patterns (m, W + 1, Λ, H) of :func:`detection.pnew.segment_patterns` and
    their Eq. 16–17 summaries at ``window`` (average_pnew, t_pnew), from the distinct cells
    ``cells`` (u, 2) of the segments' points (``inverse[p]``: the row of point p), with the
    square maxima kept in ``cache`` across frames (see ``_pnew_maxima_py``). ``slots[q]`` is
    the ring slot of the grid q frames back (q = 0..A), ``cur_id`` the newest grid's id,
    ``stamp`` the per-cell id of the last update that changed the cell, ``log`` the change
    log of the last updates (its ``recent`` bitmap). The sigmoids are
    numpy's (``detection.grid.sigmoid``), so the values equal the numpy engine's bit for bit.
    """
    S, N, _ = ring.shape
    n_points = np.asarray(n_points, np.int64)
    m, W = n_points.shape[0], int(windows)
    H = int(n_points.max()) if m else 0
    avg = np.full(m, np.nan)
    lag = np.full(m, np.nan)
    u = cells.shape[0]
    A = slots.shape[0] - 1
    cache.calls += 1
    pend_val = np.empty(u * (1 + (A + 1) * (W + 1)))
    pend_pos = np.empty(pend_val.shape[0], np.int64)
    ent = np.empty(u, np.int64)
    log.refresh(stamp, cur_id)
    k = _pnew_maxima_py(ring.reshape(-1), N * N, N, slots, cells, W, int(cur_id), stamp,
                        cache.cmap, cache.e_cell, cache.e_epoch, cache.e_used, cache.calls,
                        cache.e_lo, cache.e_hi, cache.e_vals, cache.next_e, int(epoch), ent,
                        pend_val,
                        pend_pos, cache.counts, log.recent)
    sig = np.exp(pend_val[:k])  # (minus the log-odds: the sigmoid's exp; the rest in the fill)
    vals = np.empty((inverse.shape[0], W + 1, lags))
    _pnew_fill_py(sig, u, pend_pos, cache.e_vals, ent, int(cur_id), A, inverse, n_points,
                  int(window), H, vals, avg, lag)
    return pad_patterns(vals, n_points), avg, lag


def candidate_patterns(grids: Any, xy: np.ndarray, beams: np.ndarray, offsets: np.ndarray,
                       width: np.ndarray, gap: np.ndarray, pose: tuple[float, float, float],
                       margin: int, max_width: float, min_points: int, max_points: int,
                       idmap: np.ndarray, windows: int, window: int):
    """The numba engine's steps 4–5 of the detector in two compiled calls (numpy's sigmoid in
    between): the coarse size prefilter (:func:`candidate_cells`) and the patterns and
    summaries of the candidates (:func:`pnew_patterns`) on the grids
    (:class:`detection.grid.OccupancyGrids`, numba engine, at least one scan added).
    Returns (candidate mask, candidate indices, n_points, gap, width, compact patterns
    (sum n_points, W + 1, Λ): the points' P_new, segments concatenated in order, average_pnew,
    t_pnew) of the candidates."""
    x, y, th = pose
    ring = grids.ring
    S, N, _ = ring.shape
    W = int(windows)
    cache = grids.patch_cache(W, beams.shape[0])
    cache.calls += 1
    log = grids.change_log
    stamp = grids.stamps
    cur_id = grids.grid_id
    slots = grids._slots_now()
    A = slots.shape[0] - 1
    log.refresh(stamp, cur_id)
    i0, j0 = grids.origin
    pend_val, pend_pos = cache.scratch(beams.shape[0] * (1 + (A + 1) * (W + 1)))
    cand, cand_idx, npts, gap_c, width_c, inverse, u, ent, k, H = _pnew_front_py(
        xy, beams, offsets, width, gap, float(x), float(y), math.cos(th), math.sin(th),
        float(grids.cell_size), int(i0), int(j0), N, int(margin), float(max_width),
        int(min_points), int(max_points), idmap, ring.reshape(-1), N * N, slots, W, cur_id,
        stamp, cache.cmap, cache.e_cell, cache.e_epoch, cache.e_used, cache.calls, cache.e_lo,
        cache.e_hi, cache.e_vals, cache.next_e, grids.epoch, cache.counts, log.recent,
        pend_val, pend_pos)
    m = cand_idx.shape[0]
    vals = np.empty((inverse.shape[0], W + 1, grids.lags))
    avg = np.empty(m)  # (NaN where no summary: written by _pnew_fill_py)
    lag = np.empty(m)
    if m:
        # detection.grid.sigmoid, 1 / (1 + exp(-l)): the front wrote -l, numpy's exp in place
        # here (numba's exp differs in the last bit), the add and the division in the fill
        # kernel (the same IEEE operations as numpy's: the same values)
        sig = pend_val[:k]
        np.exp(sig, out=sig)
        _pnew_fill_py(sig, u, pend_pos, cache.e_vals, ent, cur_id, A, inverse, npts,
                      int(window), H, vals, avg, lag)
    return cand, cand_idx, npts, gap_c, width_c, vals, avg, lag


@_jit
def _leg_xy_py(x, y, c, s, leg_robot, cand_idx, codes):  # pragma: no cover - compiled
    """Rows of ``leg_robot`` of the candidates whose code is 1 (mp) or 2 (sp), in order,
    into the world: ``x + c·u − s·v``, ``y + s·u + c·v`` (the operations, in the order,
    of :func:`recordings.model.transform_points`)."""
    k = 0
    for q in range(codes.shape[0]):
        if codes[q] == 1 or codes[q] == 2:
            k += 1
    out = np.empty((k, 2))
    k = 0
    for q in range(codes.shape[0]):
        if codes[q] == 1 or codes[q] == 2:
            m = cand_idx[q]
            u = leg_robot[m, 0]
            v = leg_robot[m, 1]
            out[k, 0] = x + c * u - s * v
            out[k, 1] = y + s * u + c * v
            k += 1
    return out


def leg_xy(pose: tuple[float, float, float], leg_robot: np.ndarray, cand_idx: np.ndarray,
           codes: np.ndarray) -> np.ndarray:
    """(k, 2) world centres of the candidates (rows ``cand_idx`` of ``leg_robot`` (M, 2), the
    robot frame) classified mp / sp (int64 ``codes`` 1 / 2), in order: what
    ``transform_points(pose, leg_robot[idx])`` gives, bit for bit."""
    x, y, th = pose
    return _leg_xy_py(float(x), float(y), math.cos(th), math.sin(th),
                      np.ascontiguousarray(leg_robot), cand_idx, codes)


def pad_patterns(vals: np.ndarray, n_points: np.ndarray) -> np.ndarray:
    """(n, W + 1, Λ, H) NaN-padded patterns (H = max n_points) of the compact ``vals``
    (sum n_points, W + 1, Λ), as :func:`detection.patterns.pad_patterns`."""
    n_points = np.asarray(n_points, np.int64)
    n = n_points.shape[0]
    H = int(n_points.max()) if n else 0
    out = np.empty((n, vals.shape[1], vals.shape[2], H))
    if n and H:
        _pad_py(np.ascontiguousarray(vals, np.float64), n_points, out)
    return out
