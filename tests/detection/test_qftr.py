"""The QFTR model: memberships, quantifiers, Eq. 11–14 and 25–26, the compiled DOF and
inference against the plain loops of ``oracles.py`` (tolerance 1e-9: the same operations)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from detection.patterns import SegmentBatch
from detection.qftr import (MP, SO, SP, QFTRClassifier, Rule, RuleArrays, dof_matrix, infer,
                            proportional, trapezoid)

from .oracles import dof_reference, filtered_signal, infer_reference, rule_dof, temporal_dof

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------ random rules and patterns

def _trap(rng: np.random.Generator, lo: float, hi: float, quantum: float | None) -> list[float]:
    v = np.sort(rng.uniform(lo, hi, 4))
    if quantum is not None:  # exact ties between pattern values and trapezoid vertices
        v = np.sort(np.round(v / quantum) * quantum)
    if rng.random() < 0.25:
        v[1] = v[0]  # vertical left edge
    if rng.random() < 0.25:
        v[2] = v[3]  # vertical right edge
    if rng.random() < 0.1:
        v[2] = v[1]  # triangle
    return [float(x) for x in v]


def random_rules(rng: np.random.Generator, R: int, windows: int, lags: int,
                 quantum: float | None = None) -> RuleArrays:
    rules = []
    for _ in range(R):
        qt = rng.choice([0.0, 1.0, float(rng.random())])
        rules.append(Rule(gap=tuple(_trap(rng, -0.1, 1.0, quantum)),
                          n_points=tuple(_trap(rng, -2, 12, 1.0)),
                          width=tuple(_trap(rng, -0.1, 0.6, quantum)),
                          window=int(rng.integers(0, windows)),
                          f_s=tuple(_trap(rng, -0.3, 1.3, quantum)),
                          q_s=float(rng.random()), q_tau=float(qt),
                          f_tau=tuple(_trap(rng, -1, lags + 2, 1.0 if rng.random() < .5 else None)),
                          cls=int(rng.integers(1, 3)), confidence=float(rng.random())))
    return RuleArrays.from_rules(rules)


def random_batch(rng: np.random.Generator, n: int, windows: int, lags: int, H: int,
                 quantum: float | None = None, missing: bool = True) -> SegmentBatch:
    npts = rng.integers(1, H + 1, n)
    P = rng.random((n, windows, lags, H))
    if quantum is not None:
        P = np.round(P / quantum) * quantum
    P = np.where(np.arange(H) >= npts[:, None, None, None], np.nan, P)
    if missing:
        for i in range(n):
            if rng.random() < 0.3:  # the first frames of a run: oldest lags missing
                P[i, :, int(rng.integers(0, lags)):, :] = np.nan
    gap = rng.uniform(0, 1, n)
    width = rng.uniform(0, 0.5, n)
    if quantum is not None:
        gap, width = np.round(gap / quantum) * quantum, np.round(width / quantum) * quantum
    return SegmentBatch.from_padded(gap, npts, width, P)


def _case(seed: int, quantized: bool):
    rng = np.random.default_rng(seed)
    windows, lags, H = int(rng.integers(1, 5)), int(rng.integers(1, 7)), int(rng.integers(1, 9))
    q = 0.1 if quantized else None
    rules = random_rules(rng, int(rng.integers(0, 7)), windows, lags, q)
    # wide cheap trapezoids half of the time so that the temporal part is exercised
    if len(rules) and rng.random() < 0.5:
        rules.gap[:] = (-1, 0, 2, 3)
        rules.n_points[:] = (-1, 0, 50, 60)
        rules.width[:] = (-1, 0, 2, 3)
    return rules, random_batch(rng, int(rng.integers(0, 9)), windows, lags, H, q)


# ------------------------------------------------------------------ memberships, quantifiers

def test_trapezoid_edges_and_shared_points() -> None:
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.5, 0.6, 0.7])
    np.testing.assert_allclose(trapezoid(x, 0.1, 0.3, 0.5, 0.7),
                               [0, 0, 0.5, 1, 1, 0.5, 0], atol=1e-12)
    # a == b: vertical left edge, μ = 1 from b on (the shared point belongs to the plateau)
    assert trapezoid(0.3, 0.3, 0.3, 0.5, 0.7) == 1.0
    assert trapezoid(0.3 - 1e-12, 0.3, 0.3, 0.5, 0.7) == 0.0
    # c == d: vertical right edge
    assert trapezoid(0.5, 0.1, 0.3, 0.5, 0.5) == 1.0
    assert trapezoid(0.5 + 1e-12, 0.1, 0.3, 0.5, 0.5) == 0.0
    # a point trapezoid is a crisp singleton; NaN is outside every support
    assert trapezoid(2.0, 2, 2, 2, 2) == 1.0
    assert trapezoid(np.nan, -1, 0, 1, 2) == 0.0


def test_proportional_quantifier() -> None:
    p = np.array([0.0, 0.5, 0.6, 0.7, 0.8, 1.0])
    np.testing.assert_allclose(proportional(p, 0.8), [0, 0, 0, 0.5, 1, 1], atol=1e-12)
    np.testing.assert_allclose(proportional(p, 0.0), np.ones(6))  # q = 0: anything goes


# ------------------------------------------------------------------ the worked example of §4.1

# Labels consistent with the description of Fig. 4 (the figure is not in the text):
HIGH = (0.4, 0.8, 1.0, 1.0)            # (a) F_s "high": increasing shoulder
LAST_INSTANTS = (0.0, 1.0, 3.0, 5.0)   # (b) F_τ "last instants": μ(1..5) = 1, 1, 1, 0.5, 0
MOST_OF = 0.8                          # (c) Q_s "most of": 0 below 0.6, 1 from 0.8
PART_OF = 0.7                          # (c) Q_τ "part of": 0 below 0.5, 1 from 0.7
# P_new of the five points (rows: lags λ = 1..5; columns: points h = 1..5), Fig. 5(a)
EXAMPLE = np.array([[0.90, 0.85, 0.80, 0.60, 0.30],
                    [0.95, 0.90, 0.90, 0.85, 0.70],
                    [0.50, 0.60, 0.40, 0.20, 0.10],
                    [1.00, 1.00, 0.90, 0.80, 0.70],
                    [0.90, 0.90, 0.90, 0.90, 0.90]])


def test_worked_example_section_4_1() -> None:
    # Fig. 5(b): μ_high(P) = (P − 0.4)/0.4 on (0.4, 0.8), 1 from 0.8
    #   λ=1: 1, 1, 1, 0.5, 0        mean 3.5/5  = 0.70 → FS = (0.70 − 0.6)/0.2 = 0.5
    #   λ=2: 1, 1, 1, 1, 0.75       mean 4.75/5 = 0.95 → FS = 1
    #   λ=3: 0.25, 0.5, 0, 0, 0     mean 0.75/5 = 0.15 → FS = 0
    #   λ=4: 1, 1, 1, 1, 0.75       mean 0.95          → FS = 1
    #   λ=5: 1, 1, 1, 1, 1          mean 1             → FS = 1 (outside the support of F_τ)
    fs_by_hand = [0.5, 1.0, 0.0, 1.0, 1.0]
    fs = [filtered_signal(EXAMPLE[j], HIGH, MOST_OF) for j in range(5)]
    np.testing.assert_allclose(fs, fs_by_hand, atol=1e-12)
    # Eq. 12: Σ min(FS, μτ) = 0.5 + 1 + 0 + 0.5 = 2; Σ μτ = 1 + 1 + 1 + 0.5 = 3.5;
    #   proportion 2/3.5 = 4/7; μ_part_of(4/7) = (4/7 − 0.5)/0.2 = 5/14
    assert temporal_dof(fs, LAST_INSTANTS, PART_OF) == pytest.approx(5 / 14, abs=1e-12)
    # Eq. 13: max(0.5, 1, 0, 0.5) = 1;  Eq. 14: min(max(.5, 0), max(1, 0), max(0, 0), max(1, .5)) = 0
    assert temporal_dof(fs, LAST_INSTANTS, 0.0) == pytest.approx(1.0)
    assert temporal_dof(fs, LAST_INSTANTS, 1.0) == pytest.approx(0.0)
    # The whole rule: gap 0.3 and 5 points fully in their labels, width 0.30 on the falling
    # edge of (0.05, 0.1, 0.25, 0.35): μ = (0.35 − 0.30)/0.1 = 0.5; DOF = min(1, 1, 0.5, 5/14)
    rule = Rule(gap=(0.1, 0.2, 0.5, 0.8), n_points=(2, 4, 15, 25), width=(0.05, 0.1, 0.25, 0.35),
                window=0, f_s=HIGH, q_s=MOST_OF, q_tau=PART_OF, f_tau=LAST_INSTANTS)
    pattern = EXAMPLE[None, :, :]  # (w, λ, h)
    assert rule_dof(rule, 0.3, 5, 0.30, pattern) == pytest.approx(5 / 14, abs=1e-12)
    batch = SegmentBatch.from_padded(np.array([0.3]), np.array([5]), np.array([0.30]), pattern[None])
    rules = RuleArrays.from_rules([rule])
    assert dof_matrix(rules, batch)[0, 0] == pytest.approx(5 / 14, abs=1e-12)
    # width 0.2 (fully "about 0.1–0.25"): the temporal proposition decides
    batch2 = SegmentBatch.from_padded(np.array([0.3]), np.array([5]), np.array([0.2]), pattern[None])
    assert dof_matrix(rules, batch2)[0, 0] == pytest.approx(5 / 14, abs=1e-12)


def test_missing_lags_are_outside_the_support() -> None:
    rule = Rule(gap=(0, 0, 1, 1), n_points=(0, 0, 10, 10), width=(0, 0, 1, 1), window=0,
                f_s=HIGH, q_s=MOST_OF, q_tau=0.0, f_tau=LAST_INSTANTS)
    P = EXAMPLE.copy()
    P[1:, :] = np.nan  # only lag 1 exists (second frame of a run)
    # existential over the one available lag: min(FS(1) = 0.5, μτ(1) = 1) = 0.5
    assert rule_dof(rule, 0.3, 5, 0.1, P[None]) == pytest.approx(0.5)
    rules = RuleArrays.from_rules([rule, Rule(**{**rule.__dict__, "q_tau": 1.0}),
                                   Rule(**{**rule.__dict__, "q_tau": 0.5})])
    allnan = np.full((1, 1, 5, 5), np.nan)
    batch = SegmentBatch.from_padded(np.array([0.3, 0.3]), np.array([5, 5]), np.array([0.1, 0.1]),
                                     np.concatenate([P[None, None], allnan]))
    dof = dof_matrix(rules, batch)
    # one lag: ∃ = 0.5, ∀ = max(0.5, 0) = 0.5, proportional 0.5/1 with q 0.5 → 1, capped at
    # nothing (cheap = 1); no lag at all (first frame): 0 for every quantifier
    np.testing.assert_allclose(dof[:, 0], [0.5, 0.5, 1.0])
    np.testing.assert_allclose(dof[:, 1], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(dof, dof_reference(rules, batch))


# ------------------------------------------------------------------ compiled == reference

@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), quantized=st.booleans())
def test_dof_matrix_agrees_with_reference(seed: int, quantized: bool) -> None:
    rules, batch = _case(seed, quantized)
    fast = dof_matrix(rules, batch)
    ref = dof_reference(rules, batch)
    assert fast.shape == (len(rules), len(batch))
    np.testing.assert_allclose(fast, ref, atol=1e-9, rtol=0)
    assert np.all((fast >= 0) & (fast <= 1))


def test_a_large_population_and_the_classifier_agree_with_reference() -> None:
    rng = np.random.default_rng(11)
    rules = random_rules(rng, 60, 5, 10)
    rules.gap[::2] = (-1, 0, 2, 3)
    batch = random_batch(rng, 150, 5, 10, 16)
    fast = dof_matrix(rules, batch)
    ref = dof_reference(rules, batch)
    assert np.mean(ref > 0) > 0.05  # the temporal part is exercised
    np.testing.assert_allclose(fast, ref, atol=1e-9, rtol=0)
    for weights, aggregation in (("W", "A"), ("N", "M")):
        got = QFTRClassifier(rules, weights=weights, aggregation=aggregation).classify(batch)
        cls, best, psi = infer_reference(ref, rules, weights, aggregation)
        assert got.cls.tolist() == cls.tolist()
        np.testing.assert_allclose(got.dof, best, atol=1e-9)
        np.testing.assert_allclose(got.psi, psi, atol=1e-9)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), weights=st.sampled_from("NW"),
       aggregation=st.sampled_from("MA"), quantized=st.booleans())
def test_infer_agrees_with_reference(seed: int, weights: str, aggregation: str,
                                     quantized: bool) -> None:
    rng = np.random.default_rng(seed)
    R, n = int(rng.integers(0, 8)), int(rng.integers(0, 12))
    rules = random_rules(rng, R, 2, 3)
    if quantized:  # ties in ψ and φ
        rules.confidence[:] = np.round(rules.confidence * 2) / 2
        dof = np.round(rng.random((R, n)) * 2) / 2 * (rng.random((R, n)) < 0.6)
    else:
        dof = rng.random((R, n)) * (rng.random((R, n)) < 0.6)
    fast = infer(dof, rules, weights, aggregation)
    ref = infer_reference(dof, rules, weights, aggregation)
    for a, b in zip(fast, ref):
        np.testing.assert_allclose(a, b, atol=1e-12)
    # with an inference threshold (ψ values themselves are thresholds: ties at the edge)
    t = float(rng.choice([0.0, 0.25, 0.5, rng.random()]))
    fast_t = infer(dof, rules, weights, aggregation, min_psi=t)
    ref_t = infer_reference(dof, rules, weights, aggregation, min_psi=t)
    for a, b in zip(fast_t, ref_t):
        np.testing.assert_allclose(a, b, atol=1e-12)
    # a threshold only turns persons into static objects, never the other way round
    below = fast[2].max(axis=1) < t
    assert np.all(fast_t[0][below] == SO)
    assert np.array_equal(fast_t[0][~below], fast[0][~below])


# ------------------------------------------------------------------ properties

@SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_raising_pnew_never_lowers_dof_of_increasing_shoulder(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rules, batch = _case(seed, bool(rng.random() < 0.5))
    rules.f_s[:, 2:] = np.maximum(rules.f_s[:, 2:], 1.0)  # μ_Fs non-decreasing on [0, 1]
    rules.f_s[:, 1] = np.minimum(rules.f_s[:, 1], rules.f_s[:, 2])
    rules.f_s[:, 0] = np.minimum(rules.f_s[:, 0], rules.f_s[:, 1])
    raised = np.minimum(batch.values + rng.random(batch.values.shape) * rng.choice([0.05, 0.5]), 1.0)
    higher = SegmentBatch(batch.gap, batch.n_points, batch.width, raised)
    assert np.all(dof_matrix(rules, higher) >= dof_matrix(rules, batch) - 1e-12)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_existential_at_least_universal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rules, batch = _case(seed, bool(rng.random() < 0.5))
    lags = batch.lags
    # F_τ normal on the lag axis: some lag k in 1..Λ has μ = 1 (else ∀ can exceed ∃)
    k = rng.integers(1, lags + 1, len(rules)).astype(float)
    rules.f_tau[:, 1] = np.minimum(rules.f_tau[:, 1], k)
    rules.f_tau[:, 0] = np.minimum(rules.f_tau[:, 0], rules.f_tau[:, 1])
    rules.f_tau[:, 2] = np.maximum(rules.f_tau[:, 2], k)
    rules.f_tau[:, 3] = np.maximum(rules.f_tau[:, 3], rules.f_tau[:, 2])
    full = random_batch(rng, len(batch), batch.windows, lags, batch.pnew.shape[3], missing=False)
    exist, univ = rules.copy(), rules.copy()
    exist.q_tau[:] = 0.0
    univ.q_tau[:] = 1.0
    assert np.all(dof_matrix(exist, full) >= dof_matrix(univ, full) - 1e-12)


# ------------------------------------------------------------------ rows, caches, classifier

def test_rows() -> None:
    rng = np.random.default_rng(5)
    rules = random_rules(rng, 30, 5, 10)
    rules.gap[:] = (-1, 0, 2, 3)
    batch = random_batch(rng, 40, 5, 10, 12)
    full = dof_matrix(rules, batch)
    rows = np.array([3, 7, 29])
    np.testing.assert_allclose(dof_matrix(rules, batch, rows=rows), full[rows])
    mask = np.zeros(30, bool)
    mask[[1, 2, 20]] = True
    np.testing.assert_allclose(dof_matrix(rules, batch, rows=mask), full[mask])


def test_window_out_of_range_is_an_error() -> None:
    rng = np.random.default_rng(1)
    rules = random_rules(rng, 3, 5, 4)
    rules.window[1] = 7
    with pytest.raises(ValueError, match="rule 1: window 7 out of range 0..4"):
        dof_matrix(rules, random_batch(rng, 4, 5, 4, 6))


def test_infer_defaults_and_ties() -> None:
    rules = RuleArrays.from_rules([
        Rule(gap=(0, 0, 1, 1), n_points=(0, 0, 9, 9), width=(0, 0, 1, 1), window=0,
             f_s=HIGH, q_s=0.5, q_tau=0.0, f_tau=LAST_INSTANTS, cls=c, confidence=conf)
        for c, conf in ((MP, 1.0), (SP, 1.0), (SP, 0.5))])
    dof = np.array([[0.0, 0.6, 0.6, 0.3, 0.4],
                    [0.0, 0.6, 0.3, 0.3, 0.4],
                    [0.0, 0.0, 0.3, 0.0, 0.8]])
    cls, best, psi = infer(dof, rules, "N", "M")
    # nothing fires → so; equal ψ and equal best φ → mp; sp's ψ = 0.8 wins the last column
    assert cls.tolist() == [SO, MP, MP, MP, SP]
    np.testing.assert_allclose(best, [0, 0.6, 0.6, 0.3, 0.8])
    cls, best, psi = infer(dof, rules, "N", "A")
    # column 2: ψ_mp = 0.6, ψ_sp = 0.6 → tie, best φ mp 0.6 > sp 0.3 → mp
    assert cls.tolist() == [SO, MP, MP, MP, SP]
    np.testing.assert_allclose(psi[:, SP], [0, 0.6, 0.6, 0.3, 1.2])
    cls, best, psi = infer(dof, rules, "W", "M")
    # weights: the third rule's φ = 0.4 ties ψ_mp = 0.4, best φ equal → mp
    assert cls.tolist() == [SO, MP, MP, MP, MP]
    with pytest.raises(ValueError, match="weights must be 'N' or 'W'"):
        infer(dof, rules, "X", "M")


def test_inference_threshold_min_psi() -> None:
    rules = RuleArrays.from_rules([
        Rule(gap=(0, 0, 1, 1), n_points=(0, 0, 9, 9), width=(0, 0, 1, 1), window=0,
             f_s=HIGH, q_s=0.5, q_tau=0.0, f_tau=LAST_INSTANTS, cls=c, confidence=conf)
        for c, conf in ((MP, 1.0), (SP, 0.5))])
    dof = np.array([[0.0, 0.0005, 0.002, 0.3, 0.0],
                    [0.0, 0.0, 0.0, 0.0, 0.004]])
    assert infer(dof, rules, "W", "A")[0].tolist() == [SO, MP, MP, MP, SP]
    cls, best, psi = infer(dof, rules, "W", "A", min_psi=1e-3)
    # ψ_mp = 0.0005 < 1e-3 → so; 0.002 ≥ 1e-3 → mp; ψ_sp = 0.5·0.004 = 0.002 → sp
    assert cls.tolist() == [SO, SO, MP, MP, SP]
    np.testing.assert_allclose(best, [0, 0, 0.002, 0.3, 0.004])
    np.testing.assert_allclose(psi[:, MP], dof[0])  # ψ is reported unthresholded
    # exactly at the threshold fires (max ψ ≥ min_psi)
    assert infer(dof, rules, "N", "M", min_psi=0.3)[0].tolist() == [SO, SO, SO, MP, SO]
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="min_psi must be a finite number >= 0"):
            infer(dof, rules, "N", "M", min_psi=bad)
    # the classifier takes the threshold as an option, or from a rule base
    rng = np.random.default_rng(3)
    rules8 = random_rules(rng, 8, 5, 10)
    rules8.gap[:] = (-1, 0, 2, 3)
    rules8.n_points[:] = (-1, 0, 50, 60)
    rules8.width[:] = (-1, 0, 2, 3)
    batch = random_batch(rng, 40, 5, 10, 9)
    plain = QFTRClassifier(rules8, weights="W", aggregation="M").classify(batch)
    levels = np.unique(plain.psi.max(axis=1)[plain.cls != SO])
    assert levels.size >= 2
    t = float(levels[1])  # the weakest persons fall below
    thr = QFTRClassifier(rules8, weights="W", aggregation="M", min_psi=t).classify(batch)
    ref = infer_reference(dof_reference(rules8, batch), rules8, "W", "M", min_psi=t)[0]
    assert thr.cls.tolist() == ref.tolist()
    assert 0 < np.count_nonzero(thr.cls != SO) < np.count_nonzero(plain.cls != SO)

    class Base:  # duck-typed RuleBase
        def __init__(self) -> None:
            self.rules, self.weights, self.aggregation, self.slope = rules8, "W", "M", 0.2
            self.min_psi = t

    assert QFTRClassifier(Base()).classify(batch).cls.tolist() == ref.tolist()
    assert QFTRClassifier(Base(), min_psi=0.0).classify(batch).cls.tolist() == plain.cls.tolist()
    with pytest.raises(ValueError, match="min_psi"):
        QFTRClassifier(rules8, min_psi=-1.0)


def test_classifier_end_to_end_and_empty_inputs() -> None:
    rng = np.random.default_rng(2)
    rules = random_rules(rng, 8, 5, 10)
    rules.gap[:] = (-1, 0, 2, 3)
    rules.n_points[:] = (-1, 0, 50, 60)
    rules.width[:] = (-1, 0, 2, 3)
    batch = random_batch(rng, 25, 5, 10, 9)
    clf = QFTRClassifier(rules, weights="W", aggregation="A")
    out = clf.classify(batch)
    cls, best, psi = infer_reference(dof_reference(rules, batch), rules, "W", "A")
    assert out.cls.tolist() == cls.tolist()
    np.testing.assert_allclose(out.dof, best, atol=1e-9)
    np.testing.assert_allclose(out.psi, psi, atol=1e-9)
    assert set(out.cls.tolist()) <= {SO, MP, SP}
    # no rules: every segment is a static object; no segments: empty arrays
    none = QFTRClassifier(RuleArrays.empty()).classify(batch)
    assert none.cls.tolist() == [SO] * 25 and np.all(none.psi == 0)
    empty = clf.classify(batch.take(np.zeros(0, dtype=int)))
    assert empty.cls.shape == (0,) and empty.psi.shape == (0, 3)


def test_rule_arrays_problems() -> None:
    rng = np.random.default_rng(3)
    rules = random_rules(rng, 3, 5, 10)
    assert rules.problems(windows=5) == []
    rules.f_s[0] = (0.5, 0.2, 0.8, 1.0)
    rules.cls[2] = 0
    rules.window[1] = 5
    found = {(i, f) for i, f, _ in rules.problems(windows=5)}
    assert found == {(0, "f_s"), (1, "window"), (2, "cls")}


def test_narrow_f_s_edges_stay_exact() -> None:
    # edges of width 1e-7 with pattern values inside them
    rng = np.random.default_rng(8)
    rules = random_rules(rng, 20, 3, 6)
    rules.gap[:] = (-1, 0, 2, 3)
    rules.n_points[:] = (-1, 0, 50, 60)
    rules.width[:] = (-1, 0, 2, 3)
    b = rng.uniform(0.2, 0.8, 20)
    rules.f_s[:] = np.stack([b - 1e-7, b, b + 0.1, b + 0.1 + 1e-7], axis=1)
    batch = random_batch(rng, 30, 3, 6, 10)
    P = batch.values.copy()
    hit = rng.random(P.shape) < 0.3  # values inside the narrow edges
    P = np.where(hit & np.isfinite(P), b[rng.integers(0, 20, P.shape)] - 5e-8, P)
    batch = SegmentBatch(batch.gap, batch.n_points, batch.width, P)
    np.testing.assert_allclose(dof_matrix(rules, batch), dof_reference(rules, batch),
                               atol=1e-9, rtol=0)
