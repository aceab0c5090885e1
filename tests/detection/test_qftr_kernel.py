"""The compiled DOF kernel gives the same bits as the kernel before it (the speed work must
not change a single DOF): random rule bases and patterns (missing lags, exact ties with the
trapezoid vertices, rows outside F_s), padded or held compactly as the detector's
``CandidateBatch``, and the default rule base on a simulated run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from detection import qftr
from detection.detector import CandidateBatch
from detection.qftr import SLOPE, dof_matrix

from .test_qftr import random_batch, random_rules

numba = pytest.importorskip("numba")

_mu_k = _mu_bf = _q_k = None  # the compiled helpers of detection.qftr, set by _previous() / _dof_gap_branch()


def _previous_kernel_py(gap, npts, width, pnew, t_gap, t_np, t_width, window, f_s, q_s, q_tau,
                   f_tau, slope, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The compiled DOF kernel as it was before 2026-12-13 (commit 40706f8), kept verbatim
    as the oracle that the faster one gives the same bits."""
    n = gap.shape[0]
    R = window.shape[0]
    L = pnew.shape[2]
    # cheap propositions (5)-(7) of every pair first, branch-free over the segments: the
    # same min(μ_gap, μ_nPoints, μ_width) as evaluating them one after the other
    cheap = np.empty((R, n))
    kf = npts.astype(np.float64)
    for r in range(R):
        g0, g1, g2, g3 = t_gap[r, 0], t_gap[r, 1], t_gap[r, 2], t_gap[r, 3]
        n0, n1, n2, n3 = t_np[r, 0], t_np[r, 1], t_np[r, 2], t_np[r, 3]
        w0, w1, w2, w3 = t_width[r, 0], t_width[r, 1], t_width[r, 2], t_width[r, 3]
        row = cheap[r]
        for i in range(n):
            row[i] = min(min(_mu_bf(gap[i], g0, g1, g2, g3), _mu_bf(kf[i], n0, n1, n2, n3)),
                         _mu_bf(width[i], w0, w1, w2, w3))
    for i in range(n):
        k = float(npts[i])
        for r in range(R):
            c = cheap[r, i]
            if c <= 0.0 or npts[i] == 0:
                continue
            w = window[r]
            a, b, cc, d = f_s[r, 0], f_s[r, 1], f_s[r, 2], f_s[r, 3]
            if q_tau[r] <= 0.0:
                # Eq. 13 (∃): DOF = min(c, max_λ min(FS_λ, μ_Fτ(λ))), evaluated with exact
                # shortcuts: a lag whose μ_Fτ cannot raise the maximum is skipped, the lags
                # stop once the maximum reaches c, and a lag's sum of μ_Fs stops once FS is
                # surely 1 (Σμ / k ≥ q_s with a margin; the rest of the row is still checked
                # for missing values)
                q = q_s[r]
                thr = q * k * (1.0 + 1e-12) if q > 0.0 else q
                best = 0.0
                seen = False
                for j in range(L):
                    m = _mu_k(j + 1.0, f_tau[r, 0], f_tau[r, 1], f_tau[r, 2], f_tau[r, 3])
                    if m <= 0.0 or (seen and m <= best):
                        continue
                    tot = 0.0
                    ok = True
                    full = False
                    for h in range(npts[i]):
                        v = pnew[i, w, j, h]
                        if not math.isfinite(v):
                            ok = False
                            break
                        if not full:
                            tot += _mu_k(v, a, b, cc, d)
                            full = tot >= thr
                    if not ok:
                        continue
                    fs = 1.0 if full else _q_k(tot / k, q, slope)  # Eq. 11
                    seen = True
                    best = max(best, min(fs, m))
                    if best >= c:
                        break
                if seen:
                    out[r, i] = min(c, best)
                continue
            num = 0.0
            den = 0.0
            best = 0.0
            worst = 1.0
            seen = False
            for j in range(L):
                m = _mu_k(j + 1.0, f_tau[r, 0], f_tau[r, 1], f_tau[r, 2], f_tau[r, 3])
                if m <= 0.0:
                    continue
                tot = 0.0
                ok = True
                for h in range(npts[i]):
                    v = pnew[i, w, j, h]
                    if not math.isfinite(v):
                        ok = False
                        break
                    tot += _mu_k(v, a, b, cc, d)
                if not ok:
                    continue  # lag outside the support (no reference grid yet)
                fs = _q_k(tot / k, q_s[r], slope)  # Eq. 11
                seen = True
                x = min(fs, m)
                num += x
                den += m
                best = max(best, x)
                worst = min(worst, max(fs, 1.0 - m))
            if not seen:
                continue
            qt = q_tau[r]
            if qt <= 0.0:
                dt = best  # Eq. 13
            elif qt >= 1.0:
                dt = worst  # Eq. 14
            else:
                dt = _q_k(num / den, qt, slope)  # Eq. 12
            out[r, i] = min(c, dt)


_PREVIOUS: list = []


def _previous():
    global _mu_k, _mu_bf, _q_k
    if not _PREVIOUS:
        qftr._numba_kernel()  # compiles qftr's helpers
        _mu_k, _mu_bf, _q_k = qftr._mu_k, qftr._mu_bf, qftr._q_k
        _PREVIOUS.append(numba.njit(error_model="numpy")(_previous_kernel_py))
    return _PREVIOUS[0]


def _dof_previous(rules, b, slope=SLOPE):
    out = np.zeros((len(rules), len(b)))
    if len(rules) and len(b):
        f64 = np.float64
        _previous()(np.ascontiguousarray(b.gap, f64), np.ascontiguousarray(b.n_points, np.int64),
                    np.ascontiguousarray(b.width, f64), np.ascontiguousarray(b.pnew, f64),
                    rules.gap, rules.n_points, rules.width, rules.window.astype(np.int64),
                    rules.f_s, rules.q_s, rules.q_tau, rules.f_tau, float(slope), out)
    return out


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), quantized=st.booleans())
def test_the_kernel_gives_the_previous_kernels_bits(seed, quantized):
    rng = np.random.default_rng(seed)
    windows, lags, H = int(rng.integers(1, 5)), int(rng.integers(1, 8)), int(rng.integers(1, 12))
    q = 0.1 if quantized else None
    rules = random_rules(rng, int(rng.integers(1, 40)), windows, lags, q)
    if rng.random() < 0.7:  # wide cheap trapezoids: the temporal part is exercised
        rules.gap[:] = (-1.0, -1.0, 2.0, 2.0)
        rules.n_points[:] = (0.0, 1.0, 50.0, 60.0)
        rules.width[:] = (-1.0, -1.0, 2.0, 2.0)
    if rng.random() < 0.3:  # existential rules with a low threshold (FS = 1 early) or none
        rules.q_tau[:] = 0.0
        rules.q_s[::2] = 0.0
    batch = random_batch(rng, int(rng.integers(1, 30)), windows, lags, H, q)
    if rng.random() < 0.3:  # NaN gap / width (μ = 0)
        batch.gap[0] = math.nan
    got = dof_matrix(rules, batch, backend="numba")
    want = _dof_previous(rules, batch)
    assert np.array_equal(got, want)
    # the same candidates held compactly, as the detector holds them (no padded copy read)
    compact = CandidateBatch(batch.gap, batch.n_points, batch.width, np.concatenate(
        [batch.pnew[i, :, :, :batch.n_points[i]].transpose(2, 0, 1) for i in range(len(batch))]))
    assert np.array_equal(dof_matrix(rules, compact, backend="numba"), want)
    assert "pnew" not in vars(compact)


def test_the_default_rule_base_gives_the_previous_kernels_bits_on_a_run():
    from detection import DetectionConfig, PeopleDetector
    from detection import load_classifier
    from recordings.simulate import simulate

    clf, _ = load_classifier(None, DetectionConfig())
    detector = PeopleDetector(DetectionConfig(), clf)
    pairs = 0
    for frame in simulate("hall", seed=37, duration=3):
        b = detector.detect(frame, frame.truth.robot_pose).batch
        got = clf.dof_matrix(b)  # the compact patterns (the padded ones not built yet)
        assert "pnew" not in vars(b)
        assert np.array_equal(got, _dof_previous(clf.rule_arrays, b))
        pairs += int((got > 0).sum())
    assert pairs > 100


def _gap_branch_kernel_py(gap, npts, width, pnew, vals, first, compact, t_gap, t_np, t_width, window,
                   f_s, q_s, q_tau, f_tau, slope, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The compiled DOF kernel before 2026-12-14 (commit 69ad396: a gap test branch per
    pair, then the cheap propositions), kept verbatim as the oracle of the pair prefilter
    on odd trapezoids (where it and :func:`_previous_kernel_py` differ)."""
    n = gap.shape[0]
    R = window.shape[0]
    W1 = vals.shape[1] if compact else pnew.shape[1]
    L = vals.shape[2] if compact else pnew.shape[2]
    mu_tau = np.empty((R, L))
    for r in range(R):
        for j in range(L):
            mu_tau[r, j] = _mu_k(j + 1.0, f_tau[r, 0], f_tau[r, 1], f_tau[r, 2], f_tau[r, 3])
    # of the segment: per window and lag, -1 not looked at yet, 0 a value is NaN, 1 all finite
    finite = np.empty((W1, L), np.int8)
    lo = np.empty((W1, L))
    hi = np.empty((W1, L))
    for i in range(n):
        x = gap[i]
        H = npts[i]
        if H == 0:
            continue
        k = float(H)
        xw = width[i]
        finite[:, :] = -1
        for r in range(R):
            g0, g3 = t_gap[r, 0], t_gap[r, 3]
            if not (g0 <= x <= g3):
                continue
            # cheap propositions (5)-(7): min(μ_gap, μ_nPoints, μ_width)
            c = min(min(_mu_bf(x, g0, t_gap[r, 1], t_gap[r, 2], g3),
                        _mu_bf(k, t_np[r, 0], t_np[r, 1], t_np[r, 2], t_np[r, 3])),
                    _mu_bf(xw, t_width[r, 0], t_width[r, 1], t_width[r, 2], t_width[r, 3]))
            if c <= 0.0:
                continue
            w = window[r]
            a, b, cc, d = f_s[r, 0], f_s[r, 1], f_s[r, 2], f_s[r, 3]
            q = q_s[r]
            qt = q_tau[r]
            if qt <= 0.0:
                # Eq. 13 (∃): DOF = min(c, max_λ min(FS_λ, μ_Fτ(λ))), evaluated with exact
                # shortcuts: a lag whose μ_Fτ cannot raise the maximum is skipped, the lags
                # stop once the maximum reaches c, and a lag's sum of μ_Fs stops once FS is
                # surely 1 (Σμ / k ≥ q_s with a margin)
                thr = q * k * (1.0 + 1e-12) if q > 0.0 else q
                best = 0.0
                seen = False
                for j in range(L):
                    m = mu_tau[r, j]
                    if m <= 0.0 or (seen and m <= best):
                        continue
                    if finite[w, j] < 0:
                        _row_range(pnew, vals, first, compact, i, w, j, H, finite, lo, hi)
                    if finite[w, j] == 0:
                        continue  # lag outside the support (no reference grid yet)
                    tot = 0.0
                    if hi[w, j] < a or lo[w, j] > d:  # every μ_Fs is 0
                        full = tot >= thr  # (the test after the first term)
                    else:
                        full = False
                        for h in range(H):
                            v = vals[first[i] + h, w, j] if compact else pnew[i, w, j, h]
                            tot += _mu_k(v, a, b, cc, d)
                            if tot >= thr:
                                full = True
                                break
                    fs = 1.0 if full else _q_k(tot / k, q, slope)  # Eq. 11
                    seen = True
                    best = max(best, min(fs, m))
                    if best >= c:
                        break
                if seen:
                    out[r, i] = min(c, best)
                continue
            num = 0.0
            den = 0.0
            best = 0.0
            worst = 1.0
            seen = False
            for j in range(L):
                m = mu_tau[r, j]
                if m <= 0.0:
                    continue
                if finite[w, j] < 0:
                    _row_range(pnew, vals, first, compact, i, w, j, H, finite, lo, hi)
                if finite[w, j] == 0:
                    continue  # lag outside the support (no reference grid yet)
                tot = 0.0
                if not (hi[w, j] < a or lo[w, j] > d):  # else every μ_Fs is 0
                    for h in range(H):
                        v = vals[first[i] + h, w, j] if compact else pnew[i, w, j, h]
                        tot += _mu_k(v, a, b, cc, d)
                fs = _q_k(tot / k, q, slope)  # Eq. 11
                seen = True
                xm = min(fs, m)
                num += xm
                den += m
                best = max(best, xm)
                worst = min(worst, max(fs, 1.0 - m))
            if not seen:
                continue
            if qt >= 1.0:
                dt = worst  # Eq. 14
            else:
                dt = _q_k(num / den, qt, slope)  # Eq. 12
            out[r, i] = min(c, dt)


_GAP_BRANCH: list = []
_row_range = None


def _dof_gap_branch(rules, b, slope=SLOPE):
    global _mu_k, _mu_bf, _q_k, _row_range
    if not _GAP_BRANCH:
        qftr._numba_kernel()  # compiles qftr's helpers
        _mu_k, _mu_bf, _q_k, _row_range = qftr._mu_k, qftr._mu_bf, qftr._q_k, qftr._row_range
        _GAP_BRANCH.append(numba.njit(error_model="numpy")(_gap_branch_kernel_py))
    out = np.zeros((len(rules), len(b)))
    if len(rules) and len(b):
        f64 = np.float64
        _GAP_BRANCH[0](np.ascontiguousarray(b.gap, f64), np.ascontiguousarray(b.n_points, np.int64),
                       np.ascontiguousarray(b.width, f64), np.ascontiguousarray(b.pnew, f64),
                       np.zeros((0, 1, 1)), np.zeros(0, np.int64), False, rules.gap,
                       rules.n_points, rules.width, rules.window.astype(np.int64), rules.f_s,
                       rules.q_s, rules.q_tau, rules.f_tau, float(slope), out)
    return out


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_odd_cheap_trapezoids_give_the_previous_kernels_bits(seed):
    """The comparisons-only prefilter of the pairs (gap, nPoints, width supports) against
    trapezoids that are unordered, degenerate (a = b, c = d), infinite or NaN, and feature
    values on their vertices."""
    rng = np.random.default_rng(seed)
    windows, lags, H = int(rng.integers(1, 4)), int(rng.integers(1, 6)), int(rng.integers(1, 9))
    rules = random_rules(rng, int(rng.integers(1, 30)), windows, lags, 0.1)
    batch = random_batch(rng, int(rng.integers(1, 25)), windows, lags, H, 0.1)
    for t, values in ((rules.gap, batch.gap), (rules.n_points, batch.n_points.astype(float)),
                      (rules.width, batch.width)):
        for r in range(len(rules)):
            u = rng.random()
            if u < 0.15:  # unordered corners
                t[r] = rng.permutation(t[r])
            elif u < 0.3:  # degenerate slopes
                t[r, 1], t[r, 2] = t[r, 0], t[r, 3]
            elif u < 0.4:  # vertices on a feature value
                t[r, int(rng.integers(0, 4))] = values[int(rng.integers(0, len(values)))]
            elif u < 0.45:
                t[r, int(rng.integers(0, 4))] = rng.choice([-np.inf, np.inf])
            elif u < 0.5:
                t[r, int(rng.integers(0, 4))] = np.nan
        if rng.random() < 0.5:  # wide cheap trapezoids elsewhere: the temporal part runs
            keep = rng.random(len(rules)) < 0.5
            t[keep] = (-1.0, -1.0, 60.0, 60.0)
    want = _dof_gap_branch(rules, batch)
    assert np.array_equal(dof_matrix(rules, batch, backend="numba"), want, equal_nan=True)
    # and on ordinary rules, the oracle of the other tests agrees with it
    plain = random_rules(rng, 10, windows, lags, 0.1)
    assert np.array_equal(_dof_gap_branch(plain, batch), _dof_previous(plain, batch))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), weights=st.sampled_from("NW"), aggregation=st.sampled_from("MA"),
       min_psi=st.sampled_from([0.0, 0.3]), compact=st.booleans())
def test_classify_in_one_call_is_the_dof_matrix_then_infer(seed, weights, aggregation, min_psi, compact):
    """QFTRClassifier.classify with numba (the DOF and inference kernels in one compiled call)
    gives the bits of dof_matrix then infer, ψ included."""
    rng = np.random.default_rng(seed)
    windows, lags, H = int(rng.integers(1, 4)), int(rng.integers(1, 6)), int(rng.integers(1, 9))
    rules = random_rules(rng, int(rng.integers(1, 30)), windows, lags, 0.1)
    rules.gap[:] = (-1.0, -1.0, 2.0, 2.0)  # the cheap propositions pass: DOFs above 0
    rules.n_points[:] = (0.0, 1.0, 50.0, 60.0)
    rules.width[:] = (-1.0, -1.0, 2.0, 2.0)
    batch = random_batch(rng, int(rng.integers(1, 25)), windows, lags, H, 0.1)
    if compact:
        batch = CandidateBatch(batch.gap, batch.n_points, batch.width, np.concatenate(
            [batch.pnew[i, :, :, :batch.n_points[i]].transpose(2, 0, 1) for i in range(len(batch))]))
    clf = qftr.QFTRClassifier(rules, weights=weights, aggregation=aggregation, min_psi=min_psi)
    got = clf.classify(batch)
    dof = dof_matrix(rules, batch, backend="numba")
    cls, best, psi = qftr.infer(dof, rules, weights, aggregation, min_psi, backend="numba")
    for a, b in ((got.cls, cls), (got.dof, best), (got.psi, psi)):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    assert qftr._classify_fused(clf, batch) is not None  # (the one-call path ran)


def _compact(batch):
    return CandidateBatch(batch.gap, batch.n_points, batch.width, np.concatenate(
        [batch.pnew[i, :, :, :batch.n_points[i]].transpose(2, 0, 1) for i in range(len(batch))]))


def test_classify_keeps_rule_arguments_only_while_they_are_the_same():
    """The rule-side arguments kept across classify calls: values changed in place are seen,
    a replaced array or a changed method makes them again (the bits of dof_matrix then infer
    every time)."""
    rng = np.random.default_rng(11)
    rules = random_rules(rng, 20, 3, 5, 0.1)
    rules.gap[:] = (-1.0, -1.0, 2.0, 2.0)
    rules.n_points[:] = (0.0, 1.0, 50.0, 60.0)
    rules.width[:] = (-1.0, -1.0, 2.0, 2.0)
    batch = _compact(random_batch(rng, 12, 3, 5, 6, 0.1))
    clf = qftr.QFTRClassifier(rules, weights="W", aggregation="A")

    def same() -> None:
        got = clf.classify(batch)
        dof = dof_matrix(clf.rule_arrays, batch, backend="numba")
        cls, best, psi = qftr.infer(dof, clf.rule_arrays, str(clf.weights), str(clf.aggregation),
                                    float(clf.min_psi), backend="numba")
        for a, b in ((got.cls, cls), (got.dof, best), (got.psi, psi)):
            assert a.tobytes() == b.tobytes()

    same()
    held = clf._rule_args
    assert held is not None
    same()
    assert clf._rule_args is held  # (kept)
    rules.f_s[:] = rules.f_s[::-1].copy()  # in place
    rules.confidence[:] = rng.random(len(rules))
    same()
    rules.q_s = rng.random(len(rules))  # replaced
    same()
    assert clf._rule_args is not held
    clf.weights, clf.aggregation = "N", "M"
    same()
    rules.window = rules.window.astype(np.int32)  # a converted copy: not kept
    same()
    assert clf._rule_args is None


def test_classify_fast_checks_name_the_same_errors():
    rng = np.random.default_rng(12)
    rules = random_rules(rng, 6, 3, 5, 0.1)
    batch = _compact(random_batch(rng, 5, 3, 5, 4, 0.1))
    clf = qftr.QFTRClassifier(rules)
    for shift in ([1, -1, 0, 0, 0], [0, 0, 0, 0, 1]):  # a point moved, one point too many
        bad = CandidateBatch(batch.gap, batch.n_points, batch.width, batch.values)
        npts = batch.n_points + np.array(shift)
        if shift[1]:
            npts[0], npts[1] = npts[0] + npts[1] + 1, -1  # the same sum, one count below 0
        object.__setattr__(bad, "n_points", npts)
        assert bad.n_points.dtype == np.int64
        with pytest.raises(ValueError, match="n_points must be >= 0 and add up to the"):
            clf.classify(bad)
    rules.window[1] = 7
    with pytest.raises(ValueError, match="rule 1: window 7 out of range 0..2"):
        clf.classify(batch)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), weights=st.sampled_from("NW"), aggregation=st.sampled_from("MA"),
       min_psi=st.sampled_from([0.0, 0.3]), odd=st.booleans())
def test_sparse_classify_kernel_is_the_dof_matrix_kernel_then_infer(seed, weights, aggregation,
                                                                    min_psi, odd):
    """The compact-pattern kernel without the DOF matrix (:func:`qftr._classify_sparse_py`,
    DOFs folded into the inference as they are made) gives the bits of the one-call kernel
    (the DOF matrix, then the inference over every rule), ψ included, or says it cannot
    (status 1): rules with a non-finite trapezoid or quantifier that a pair reaches, a
    negative or non-finite weight, a non-finite slope. Rules of other class codes, unordered
    and degenerate trapezoids, DOFs of 0 ahead of a class's first non-zero one."""
    rng = np.random.default_rng(seed)
    windows, lags, H = int(rng.integers(1, 4)), int(rng.integers(1, 6)), int(rng.integers(1, 9))
    rules = random_rules(rng, int(rng.integers(1, 30)), windows, lags, 0.1)
    wide = rng.random(len(rules)) < 0.7  # the cheap propositions pass: DOFs above 0
    rules.gap[wide] = (-1.0, -1.0, 2.0, 2.0)
    rules.n_points[wide] = (0.0, 1.0, 50.0, 60.0)
    rules.width[wide] = (-1.0, -1.0, 2.0, 2.0)
    if odd:
        for r in range(len(rules)):
            u = rng.random()
            arr = (rules.gap, rules.n_points, rules.width, rules.f_s, rules.f_tau)[int(rng.integers(0, 5))]
            if u < 0.1:
                arr[r] = rng.permutation(arr[r])
            elif u < 0.15:
                arr[r, int(rng.integers(0, 4))] = rng.choice([np.nan, np.inf, -np.inf])
            elif u < 0.2:
                rules.confidence[r] = rng.choice([-0.5, 0.0, np.nan])
            elif u < 0.25:
                rules.cls[r] = rng.choice([0, 3])
            elif u < 0.3:
                (rules.q_s if rng.random() < 0.5 else rules.q_tau)[r] = np.nan
    batch = _compact(random_batch(rng, int(rng.integers(1, 25)), windows, lags, H, 0.1))
    clf = qftr.QFTRClassifier(rules, weights=weights, aggregation=aggregation, min_psi=min_psi)
    qftr._classify_numba()
    kernel, prep, sparse = qftr._CLASSIFY[0][:3]
    (t_gap, t_np, t_width, window, f_s, q_s, q_tau, f_tau, slope, delta, cls, agg,
     mp) = qftr._rule_args(clf, clf.rule_arrays)
    n, R = len(batch), len(rules)
    npts = np.ascontiguousarray(batch.n_points, np.int64)
    first = np.zeros(n, np.int64)
    np.cumsum(npts[:-1], out=first[1:])
    vals = np.ascontiguousarray(batch.values)
    tabs = qftr._prefilter_tabs(clf, t_gap, t_np, t_width, qftr._CLASSIFY[0])
    assert tabs[0] is False  # (first sight of these corners: no bitsets yet)
    tabs = qftr._prefilter_tabs(clf, t_gap, t_np, t_width, qftr._CLASSIFY[0])
    assert tabs[0] is True
    for sl, tb in ((slope, qftr._NO_TABS), (slope, tabs), (math.nan, tabs)):
        got = (np.full(n, -7, np.int64), np.full(n, -7.0), np.zeros((3, n)))
        want = (np.zeros(n, np.int64), np.zeros(n), np.zeros((3, n)))
        status = sparse(batch.gap, npts, batch.width, vals, first, t_gap, t_np, t_width, window,
                        f_s, q_s, q_tau, f_tau, sl, delta, cls, agg, mp, *got, *tb)
        kernel(batch.gap, npts, batch.width, qftr._NO_PNEW, vals, first, True, t_gap, t_np,
               t_width, window, f_s, q_s, q_tau, f_tau, sl, np.empty((R, n)), delta, cls, agg,
               mp, *want)
        if math.isnan(sl):
            assert status == 1
            continue
        if not odd:
            assert status == 0
        if status == 0:
            for a, b in zip(got, want):
                assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    # the classifier's answer is dof_matrix then infer whichever kernel ran
    res = clf.classify(batch)
    dof = dof_matrix(rules, batch, backend="numba")
    c2, best, psi = qftr.infer(dof, rules, weights, aggregation, min_psi, backend="numba")
    for a, b in ((res.cls, c2), (res.dof, best), (res.psi, psi)):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()



def _positions(b, x):
    """The positions of values ``x`` among the breakpoints ``b`` (qftr._prefilter_position in
    numpy: 2k + 1 on b[k], 2k strictly below b[k] and above b[k - 1], 2B + 1 for NaN)."""
    k = np.searchsorted(b, x, side="left")
    on = (k < len(b)) & (b[np.minimum(k, max(len(b) - 1, 0))] == x) if len(b) else np.zeros(len(x), bool)
    pos = np.where(on, 2 * k + 1, 2 * k)
    return np.where(np.isnan(x), 2 * len(b) + 1, pos)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_prefilter_bitsets_give_the_pairs_of_the_per_pair_tests(seed):
    """The rule base's prefilter as bitsets per position of a value among the sorted corners
    (qftr._prefilter_tables_py) passes exactly the (rule, segment) pairs of the prefilter's
    comparisons: unordered, degenerate, infinite and NaN corners, non-finite (loose) gap and
    width trapezoids, feature values on corners, next to them, NaN and infinite."""
    rng = np.random.default_rng(seed)
    rules = random_rules(rng, int(rng.integers(1, 70)), 2, 3, 0.1 if rng.random() < 0.5 else None)
    feats = {"gap": rng.uniform(-0.2, 1.2, 40), "n": rng.integers(0, 14, 40).astype(float),
             "width": rng.uniform(-0.2, 0.8, 40)}
    for name, t in (("gap", rules.gap), ("n", rules.n_points), ("width", rules.width)):
        for r in range(len(rules)):
            u = rng.random()
            if u < 0.15:
                t[r] = rng.permutation(t[r])
            elif u < 0.3:
                t[r, 1], t[r, 2] = t[r, 0], t[r, 3]
            elif u < 0.37:
                t[r, int(rng.integers(0, 4))] = rng.choice([-np.inf, np.inf, np.nan])
        v = feats[name]
        c = t[rng.integers(0, len(rules), 12), rng.integers(0, 4, 12)]
        v[:12] = c  # on corners
        v[12:18] = np.nextafter(c[:6], np.where(rng.random(6) < 0.5, -np.inf, np.inf))
        v[18:21] = (np.nan, np.inf, -np.inf)
    qftr._classify_numba()
    tables = qftr._CLASSIFY[0][3]
    loose = ~(np.isfinite(rules.gap).all(axis=1) & np.isfinite(rules.width).all(axis=1))
    for name, t, outer in (("gap", rules.gap, True), ("n", rules.n_points, False),
                           ("width", rules.width, False)):
        corners = t[:, [0, 3]] if outer else t
        b = np.unique(corners[~np.isnan(corners)])
        bits = np.zeros((2 * len(b) + 2, (len(rules) + 63) >> 6), np.uint64)
        tables(np.ascontiguousarray(t), outer, loose, b, bits)
        x = feats[name]
        rows = bits[_positions(b, x)]  # (40, words)
        got = np.unpackbits(rows.view(np.uint8), axis=1, bitorder="little")[:, :len(rules)].T.astype(bool)
        a, b1, c1, d = (t[:, q][:, None] for q in range(4))
        if outer:
            want = (a <= x) & (x <= d)
        else:
            want = ((b1 <= x) & (x <= c1)) | ((a < x) & (x < b1)) | ((c1 < x) & (x < d))
            want |= loose[:, None]
        assert np.array_equal(got, want), name
