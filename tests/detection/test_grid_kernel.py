"""The compiled occupancy-grid update gives the same bits as the kernel before it: every array
it changes (the grid, the marks, the saturation and recent-change bitmaps, the stamps, the change
log entry for entry and its counters) and the count it returns, on the live states of a
simulated hall run (moving robot: recentring, saturation, the log's expiry) and of scans with
random beams."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection import _kernels

numba = pytest.importorskip("numba")

_log_change = _kernels._log_change  # the compiled helper the previous kernel calls


def _previous_grid_update_py(flat, mark, token, origins, hits, weak, cell_size, free_margin, i0, j0, N,
                    K, n_ang, ca, sa, l_free64, l_occ64, l_occ_weak64, l_min64, l_max64, sat,
                    stamp, grid_id, recent, log_c, log_state, exp_lo,
                    exp_hi, S):  # pragma: no cover - compiled
    """The compiled grid update before 2026-12-14's band skip (commit a292a31: every sample
    of every band walked), kept verbatim as the oracle: the same cells, values, stamps,
    bitmaps and change log, entry for entry."""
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
                    sat[c >> 3] &= np.uint8(255 - (1 << (c & 7)))
                    changed += 1
    scale = n_ang / (2.0 * math.pi)
    cbs = np.empty(nb)
    sbs = np.empty(nb)
    counts = np.zeros(nb, np.int64)
    bases = np.zeros(nb, np.int64)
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
                        changed += 1
    return changed


_PREVIOUS: list = []


def _previous():
    if not _PREVIOUS:
        _PREVIOUS.append(numba.njit(nogil=True)(_previous_grid_update_py))
    return _PREVIOUS[0]


class _Compare:
    """Wraps the current kernel: each call also runs the previous one (without the block
    counts, its last argument) on copies of every argument, and the results and arrays must
    be equal; the block counts must be those of the saturation bitmap before and after."""

    def __init__(self, current):
        self.current, self.calls, self.changed, self.skipped = current, 0, 0, 0

    def __call__(self, *args):
        *args_prev, blk = args
        N, sat = args[10], args[20]
        assert np.array_equal(blk, _kernels._block_counts_reference(sat, N)), f"call {self.calls}"
        copies = [a.copy() if isinstance(a, np.ndarray) else a for a in args_prev]
        want = _previous()(*copies)
        got = self.current(*args)
        assert got == want, f"call {self.calls}: changed cells {got} != {want}"
        for k, (a, b) in enumerate(zip(args_prev, copies)):
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and np.array_equal(a, b), f"call {self.calls}: argument {k}"
        assert np.array_equal(blk, _kernels._block_counts_reference(sat, N)), f"call {self.calls}"
        self.skipped += int((blk == 0).sum())
        self.calls += 1
        self.changed += got
        return got


def test_the_grid_update_gives_the_previous_kernels_bits_on_a_run(monkeypatch):
    from detection import DetectionConfig, PeopleDetector
    from recordings.simulate import simulate

    cmp = _Compare(_kernels._grid_update_py)
    monkeypatch.setattr(_kernels, "_grid_update_py", cmp)
    detector = PeopleDetector(DetectionConfig(recenter_distance=1.0))
    frames = 0
    for frame in simulate("hall", seed=41, duration=3):
        detector.detect(frame, frame.truth.robot_pose)
        frames += 1
    assert cmp.calls == frames > 20 and cmp.changed > 10_000
    assert cmp.skipped > 0  # blocks without a clear bit: bands were skipped


@pytest.mark.parametrize("seed, grid_size", [(0, 6.0), (1, 6.0), (2, 6.15), (3, 5.6)])
def test_the_grid_update_gives_the_previous_kernels_bits_on_random_beams(seed, grid_size,
                                                                         monkeypatch):
    """(Grids of 120, 123 and 112 cells: whole blocks of 16, partial blocks and rows that
    do not start on a byte.)"""
    from detection import DetectionConfig
    from detection.grid import OccupancyGrids

    rng = np.random.default_rng(seed)
    cmp = _Compare(_kernels._grid_update_py)
    monkeypatch.setattr(_kernels, "_grid_update_py", cmp)
    grids = OccupancyGrids(DetectionConfig(grid_size=grid_size, recenter_distance=1.0, lags=3))
    x = y = th = 0.0
    for _ in range(12):
        x, y, th = x + rng.normal(0, 0.3), y + rng.normal(0, 0.3), th + rng.normal(0, 0.2)
        n = int(rng.integers(1, 400))
        a = rng.uniform(-math.pi, math.pi, n)
        r = rng.choice([rng.uniform(0.0, 5.0), 0.0, 0.04], n, p=[0.9, 0.05, 0.05]) if n else a
        hits = np.column_stack((x + r * np.cos(a), y + r * np.sin(a)))
        origins = np.tile((x, y), (n, 1)) + rng.normal(0, 0.05, (n, 2))
        grids.update((x, y, th), origins, hits, rng.random(n) < 0.2)
    assert cmp.calls == 12 and cmp.changed > 100


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 64, 1001])
def test_saturated_bitmap_byte_by_byte_is_the_cell_loop(n):
    """The bitmap of cells at l_min (a byte of eight cells at a time) is the cell-by-cell
    loop's, tail bits and a longer bitmap included."""
    from detection import _kernels

    rng = np.random.default_rng(n)
    l_min = -2.0
    flat = rng.choice(np.array([l_min, 0.0, -1.5, np.float32(l_min) + 1e-6, np.nan], np.float32),
                      size=n)
    for extra in (0, 2):
        want = np.full((n + 7) // 8 + extra, 0xA5, np.uint8)
        got = want.copy()
        _kernels._saturated_reference(flat, l_min, want)
        _kernels.saturated(flat, l_min, got)
        assert got.tobytes() == want.tobytes()
    assert n < 8 or int(np.unpackbits(got, bitorder="little").sum()) > 0


@pytest.mark.parametrize("N", [1, 7, 8, 16, 17, 40, 123])
def test_block_counts_are_the_clear_bits_of_each_block(N):
    """Per block of 16 x 16 cells, the cells whose saturation bit is clear: a byte at a
    time when the rows start on bytes, cell by cell otherwise (numpy's count the oracle);
    the bits past the last cell do not count."""
    rng = np.random.default_rng(N)
    for p in (0.0, 0.5, 0.97, 1.0):
        sat = np.packbits(rng.random(N * N) < p, bitorder="little")
        sat[-1] |= np.uint8(0xFF << ((N * N) & 7) & 0xFF) if (N * N) & 7 else 0  # junk tail bits
        got = np.full(((N + 15) >> 4) ** 2, 7, np.int32)
        _kernels.block_counts(sat, N, got)
        want = _kernels._block_counts_reference(sat, N)
        assert got.dtype == want.dtype and np.array_equal(got, want)
        assert got.sum() == N * N - int(np.unpackbits(sat, bitorder="little")[:N * N].sum())


def test_grid_update_wrapper_is_the_grids_update():
    """``_kernels.grid_update`` (the kernel's Python wrapper, block counts included) writes
    what :meth:`OccupancyGrids.update` writes on a first scan."""
    from detection import DetectionConfig
    from detection.grid import OccupancyGrids, traversal_directions

    rng = np.random.default_rng(3)
    cfg = DetectionConfig(grid_size=6.15, recenter_distance=1.0, lags=3)
    grids = OccupancyGrids(cfg)
    n = 300
    a = rng.uniform(-math.pi, math.pi, n)
    r = rng.uniform(0.2, 2.9, n)
    hits = np.column_stack((0.1 + r * np.cos(a), -0.2 + r * np.sin(a)))
    origins = np.tile((0.1, -0.2), (n, 1))
    weak = rng.random(n) < 0.2
    grids.update((0.1, -0.2, 0.3), origins, hits, weak)
    other = OccupancyGrids(cfg)
    other._recenter(0.1, -0.2)
    N = other.n_cells
    flat = np.zeros(N * N, np.float32)
    mark = np.zeros(N * N, np.uint8)
    sat = np.zeros(-(-N * N // 8), np.uint8)
    stamp = np.zeros(N * N, np.int32)
    blk = np.zeros(((N + 15) >> 4) ** 2, np.int32)
    _kernels.block_counts(sat, N, blk)
    log = _kernels.ChangeLog(N, cfg.lags + 1)
    log.begin(stamp, 1)
    K, ca, sa = traversal_directions(N)
    changed = _kernels.grid_update(flat, mark, 1, origins, hits, weak, other.cell_size,
                                   cfg.free_margin, other.origin, N, K, ca, sa, other.l_free,
                                   other.l_occ, other.l_occ_weak, other.l_min, other.l_max, sat,
                                   stamp, 1, log, blk)
    assert changed > 100
    assert np.array_equal(flat, grids.logodds(0).reshape(-1))
    assert np.array_equal(stamp, grids.stamps) and np.array_equal(sat, grids._sat)
    assert np.array_equal(blk, grids._blk)
    assert np.array_equal(blk, _kernels._block_counts_reference(sat, N))
