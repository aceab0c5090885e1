"""The P_new summary's sums without the padding's zeros (``_kernels._padded_block_sum``) give
the bits of numpy's pairwise order over the padded row (``_kernels._pairwise_sum``, itself
tested against ``np.sum`` in test_kernels.py)."""

from __future__ import annotations

import numpy as np
import pytest

from detection import _kernels

pytest.importorskip("numba")


@pytest.mark.parametrize("seed", range(6))
def test_padded_block_sum_is_the_pairwise_sum_of_the_padded_row(seed):
    rng = np.random.default_rng(seed)
    checked = 0
    for H in list(range(0, 20)) + [23, 24, 31, 32, 33, 64, 100, 127, 128]:
        for m in sorted({0, 1, min(H, 3), min(H, 7), min(H, 8), min(H, 9), H // 2, H}):
            if m > H:
                continue
            stride = int(rng.integers(1, 6))
            start = int(rng.integers(0, 4))
            # non-negative values as P_new: probabilities times (1 - a probability), zeros too
            vals = rng.random(m) * (1.0 - rng.random(m))
            vals[rng.random(m) < 0.2] = 0.0
            a = np.full(start + max(H, 1) * stride + 3, np.nan)
            a[start + np.arange(m) * stride] = vals
            row = np.zeros(max(H, 1))
            row[:m] = vals
            want = _kernels._pairwise_sum(row, 0, H)
            got = _kernels._padded_block_sum(a, start, stride, m, H)
            assert np.float64(got).tobytes() == np.float64(want).tobytes(), (H, m)
            if H:
                assert want == np.sum(row[:H])
            checked += 1
    assert checked > 150
