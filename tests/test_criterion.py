"""Tests of the criterion (sonarlab.criterion): divergences, eps, the bottom model and its files.

The end-to-end test builds a sector-scanning log with its own small echo model (a pipe lying at a
known lateral offset on a flat seabed), assembles it into scans, and checks the sign of eps.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sonarlab import _version
from sonarlab.criterion import (
    DIVERGENCES,
    MODEL_FORMAT_VERSION,
    STATUSES,
    BottomModel,
    CriterionOptions,
    Divergence,
    ScanResult,
    divergence,
    empirical_distribution,
    half_counts,
    kl_divergence,
)
from sonarlab.errors import ConfigError, ModelError
from sonarlab.features import FeatureSpec
from sonarlab.io import open_log
from sonarlab.io.csv import write_csv
from sonarlab.quantize import UniformQuantizer, VectorQuantizer
from sonarlab.scans import assemble_scans
from sonarlab.types import PingBatch, Scan

FloatArray = npt.NDArray[np.float64]
T0 = 1_780_308_000_000_000_000
DT = 50_000_000
HALF = math.radians(30.0)
ALTITUDE, PIPE_R, STEP, N_SAMPLES = 2.0, 0.15, 0.02, 200


# -- a small independent echo model -----------------------------------------------------------


def echo_profiles(angle: FloatArray, pipe_y: FloatArray, rng: np.random.Generator) -> npt.NDArray[np.float32]:
    """8-bit profiles: a broad, slowly decaying seabed echo; a narrow pipe echo where rays hit it."""
    r = (np.arange(N_SAMPLES) + 0.5)[None, :] * STEP
    pipe_angle = np.arctan2(pipe_y, ALTITUDE)
    on_pipe = np.abs(angle - pipe_angle) < np.arctan2(PIPE_R, np.hypot(ALTITUDE, pipe_y))
    r_bed = ALTITUDE / np.cos(angle)
    r_pipe = np.hypot(ALTITUDE, pipe_y) - PIPE_R
    r0 = np.where(on_pipe, r_pipe, r_bed)[:, None]
    amp = np.where(on_pipe, rng.uniform(90, 250, angle.size), rng.uniform(70, 200, angle.size))[:, None]
    rise = np.where(on_pipe, 0.01, 0.05)[:, None]
    decay = np.where(on_pipe, 0.02, 0.3)[:, None]
    shape = np.where(r < r0, np.exp(-0.5 * ((r - r0) / rise) ** 2), np.exp(-(r - r0) / decay))
    speckle = rng.rayleigh(1 / np.sqrt(np.pi / 2), size=shape.shape)
    prof = amp * shape * speckle + rng.normal(5.0, 2.0, shape.shape)
    return np.clip(np.round(prof), 0, 255).astype(np.float32)


def sector_log(pipe_y: npt.ArrayLike, n_half: int = 30, seed: int = 0) -> PingBatch:
    """Back-and-forth sweeps of +-30 degrees, one sweep per entry of ``pipe_y`` (metres, + = starboard)."""
    rng = np.random.default_rng(seed)
    ys = np.atleast_1d(np.asarray(pipe_y, dtype=np.float64))
    up = np.linspace(-HALF, HALF, 2 * n_half + 1)
    sweeps = [up if k % 2 == 0 else up[::-1] for k in range(ys.size)]
    # Consecutive sweeps share their end angle; drop the repeat so each ping appears once.
    angle = np.concatenate([sweeps[0], *(s[1:] for s in sweeps[1:])])
    y = np.concatenate(
        [
            np.full(sweeps[0].size, ys[0]),
            *(np.full(s.size - 1, yy) for s, yy in zip(sweeps[1:], ys[1:], strict=True)),
        ]
    )
    n = angle.size
    return PingBatch(
        t_ns=T0 + DT * np.arange(n, dtype=np.int64),
        raw_angle=np.degrees(angle),
        angle_rad=angle,
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, STEP, np.float32),
        n_samples=np.full(n, N_SAMPLES, np.int32),
        intensities=echo_profiles(angle, y, rng),
        raw_angle_unit="deg",
    )


def scans_of(batch: PingBatch) -> list[Scan]:
    return list(assemble_scans([batch], HALF))


def seabed_scans(n: int = 12, seed: int = 1) -> list[Scan]:
    return scans_of(sector_log(np.full(n, 100.0), seed=seed))


@pytest.fixture(scope="module")
def model() -> BottomModel:
    return BottomModel.fit(seabed_scans())


def make_scan(
    angle: npt.ArrayLike, profiles: npt.ArrayLike, *, index: int = 0, complete: bool = True
) -> Scan:
    a = np.asarray(angle, dtype=np.float64)
    prof = np.asarray(profiles, dtype=np.float32)
    n = a.size
    pings = PingBatch(
        t_ns=T0 + DT * np.arange(n, dtype=np.int64),
        raw_angle=a,
        angle_rad=a,
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, STEP, np.float32),
        n_samples=np.full(n, prof.shape[1], np.int32),
        intensities=prof,
    )
    return Scan(index, int(pings.t_ns[0]), int(pings.t_ns[-1]), pings, 1, complete)


def mirrored(scan: Scan) -> Scan:
    p = scan.pings
    flipped = replace(p, angle_rad=-p.angle_rad, raw_angle=-p.raw_angle)
    return replace(scan, pings=flipped)


# -- divergences ------------------------------------------------------------------------------


def test_kl_against_the_formula_on_hand_made_histograms() -> None:
    v = np.array([0.5, 0.5, 0.0])
    p = np.array([0.25, 0.25, 0.5])
    assert kl_divergence(v, p) == pytest.approx(math.log(2.0))
    v2 = np.array([0.7, 0.2, 0.1])
    p2 = np.array([0.5, 0.3, 0.2])
    expected = 0.7 * math.log(0.7 / 0.5) + 0.2 * math.log(0.2 / 0.3) + 0.1 * math.log(0.1 / 0.2)
    assert kl_divergence(v2, p2) == pytest.approx(expected, rel=1e-12)
    assert divergence(v2, p2, "kl") == pytest.approx(expected, rel=1e-12)
    assert math.isinf(float(kl_divergence(np.array([0.5, 0.5]), np.array([1.0, 0.0]))))
    # Broadcasting over a stack of histograms.
    assert kl_divergence(np.stack([v, v2]), np.stack([p, p2])).tolist() == pytest.approx(
        [math.log(2.0), expected]
    )


def test_other_divergences_against_their_formulas() -> None:
    v = np.array([0.7, 0.2, 0.1])
    p = np.array([0.5, 0.3, 0.2])
    kl_vp = float(np.sum(v * np.log(v / p)))
    kl_pv = float(np.sum(p * np.log(p / v)))
    m = (v + p) / 2
    js = 0.5 * float(np.sum(v * np.log(v / m))) + 0.5 * float(np.sum(p * np.log(p / m)))
    assert divergence(v, p, "symmetric_kl") == pytest.approx(kl_vp + kl_pv)
    assert divergence(v, p, "js") == pytest.approx(js)
    assert divergence(v, p, "hellinger") == pytest.approx(
        math.sqrt(0.5 * float(np.sum((np.sqrt(v) - np.sqrt(p)) ** 2)))
    )
    assert divergence(v, p, "chi2") == pytest.approx(float(np.sum((v - p) ** 2 / p)))
    # With an empty symbol: JS and Hellinger stay finite and bounded.
    e = np.array([1.0, 0.0])
    q = np.array([0.0, 1.0])
    assert divergence(e, q, "js") == pytest.approx(math.log(2.0))
    assert divergence(e, q, "hellinger") == pytest.approx(1.0)
    with pytest.raises(ConfigError, match=r"unknown divergence 'tv'; choose from kl, symmetric_kl"):
        divergence(v, p, "tv")  # type: ignore[arg-type]


def distributions(n: int, *, positive: bool) -> st.SearchStrategy[FloatArray]:
    low = 1e-3 if positive else 0.0
    return (
        st.lists(st.floats(low, 1.0), min_size=n, max_size=n)
        .filter(lambda x: sum(x) > 0.01)
        .map(lambda x: np.asarray(x) / np.sum(x))
    )


@st.composite
def pairs(draw: st.DrawFn, *, positive_v: bool = False) -> tuple[FloatArray, FloatArray]:
    n = draw(st.integers(2, 12))
    return draw(distributions(n, positive=positive_v)), draw(distributions(n, positive=True))


@settings(max_examples=150, deadline=None)
@given(pair=pairs(), kind=st.sampled_from(DIVERGENCES))
def test_divergences_are_non_negative_and_zero_iff_equal(
    pair: tuple[FloatArray, FloatArray], kind: Divergence
) -> None:
    v, p = pair
    d = float(divergence(v, p, kind))
    assert d >= -1e-12
    assert float(divergence(p, p, kind)) == pytest.approx(0.0, abs=1e-12)
    if np.abs(v - p).sum() > 1e-3:
        assert d > 0


@settings(max_examples=100, deadline=None)
@given(pair=pairs(positive_v=True), kind=st.sampled_from(["js", "hellinger", "symmetric_kl"]))
def test_symmetric_divergences_are_symmetric(pair: tuple[FloatArray, FloatArray], kind: Divergence) -> None:
    v, p = pair
    assert float(divergence(v, p, kind)) == pytest.approx(float(divergence(p, v, kind)), rel=1e-9, abs=1e-15)


def test_kl_and_chi2_are_not_symmetric() -> None:
    v = np.array([0.9, 0.1])
    p = np.array([0.5, 0.5])
    kinds: tuple[Divergence, ...] = ("kl", "chi2")
    for kind in kinds:
        assert float(divergence(v, p, kind)) != pytest.approx(float(divergence(p, v, kind)))


@settings(max_examples=150, deadline=None)
@given(pair=pairs(), kind=st.sampled_from(DIVERGENCES))
def test_divergence_decreases_strictly_along_the_mixture_line(
    pair: tuple[FloatArray, FloatArray], kind: Divergence
) -> None:
    """Section III.C: D(v(w) || p1), v(w) = w p1 + (1 - w) p2, strictly decreases on [0, 1]."""
    p2, p1 = pair
    assume(np.abs(p1 - p2).sum() > 0.05)
    w = np.linspace(0.0, 1.0, 21)
    v = w[:, None] * p1[None, :] + (1 - w[:, None]) * p2[None, :]
    if kind == "symmetric_kl":
        assume(bool((p2 > 0).all()))
    d = divergence(v, p1, kind)
    assert np.all(np.diff(d) < 0)
    assert d[-1] == pytest.approx(0.0, abs=1e-15)


def test_eq_8_derivative_is_negative_and_convexity_holds() -> None:
    """Eq. 8 is the derivative of D(v(w) || p1); it is < 0 on [0, 1) because D is convex in w.

    (The paper's intermediate upper bound -(1 - w) [D(p1||p2) + D(p2||p1)] does not hold in
    general -- it fails for about half of random pairs -- but the monotonicity it is used for
    does: d2D/dw2 = sum (p1 - p2)^2 / v > 0 and dD/dw = 0 at w = 1. See docs/criterion.md.)
    """
    rng = np.random.default_rng(8)
    for _ in range(200):
        p1 = rng.dirichlet(np.ones(6))
        p2 = rng.dirichlet(np.ones(6))
        for w in (0.0, 0.1, 0.5, 0.9, 0.99):
            v = w * p1 + (1 - w) * p2
            deriv = float(np.sum((p1 - p2) * np.log(v / p1) + (p1 - p2)))  # eq. 8
            h = 1e-7
            numeric = float(
                kl_divergence((w + h) * p1 + (1 - w - h) * p2, p1)
                - kl_divergence((w - h) * p1 + (1 - w + h) * p2, p1)
            ) / (2 * h)
            assert numeric == pytest.approx(deriv, rel=1e-5, abs=1e-7)
            assert deriv < 0
            assert float(np.sum((p1 - p2) ** 2 / v)) > 0  # the second derivative


@settings(max_examples=150, deadline=None)
@given(
    pair=pairs(),
    w_pos=st.floats(0.0, 1.0),
    w_neg=st.floats(0.0, 1.0),
    kind=st.sampled_from(DIVERGENCES),
)
def test_eps_is_zero_iff_the_mixture_weights_are_equal(
    pair: tuple[FloatArray, FloatArray], w_pos: float, w_neg: float, kind: Divergence
) -> None:
    """Eq. 4-6: eps = 0 when w+ = w-, else its sign is that of w- - w+ (the side with less seabed)."""
    p2, p1 = pair
    assume(np.abs(p1 - p2).sum() > 0.05)
    if kind == "symmetric_kl":
        assume(bool((p2 > 0).all()))
    v_pos = w_pos * p1 + (1 - w_pos) * p2
    v_neg = w_neg * p1 + (1 - w_neg) * p2
    eps = float(divergence(v_pos, p1, kind)) - float(divergence(v_neg, p1, kind))
    if w_pos == w_neg:
        assert eps == 0.0
    elif abs(w_pos - w_neg) > 0.01:
        assert np.sign(eps) == np.sign(w_neg - w_pos)


def test_empirical_distribution_is_eq_2() -> None:
    assert empirical_distribution([0, 1, 1, 3], 4).tolist() == [0.25, 0.5, 0.0, 0.25]
    assert np.isnan(empirical_distribution([], 3)).all()


# -- eps on scans -----------------------------------------------------------------------------


def test_mirroring_a_scan_negates_eps_exactly(model: BottomModel) -> None:
    for k, y in enumerate((0.4, -0.25, 0.05)):
        scan = scans_of(sector_log([y], seed=10 + k))[0]
        r = model.evaluate_scan(scan)
        m = model.evaluate_scan(mirrored(scan))
        assert math.isfinite(r.eps)
        assert m.eps == -r.eps
        assert (m.d_pos, m.d_neg, m.n_pos, m.n_neg) == (r.d_neg, r.d_pos, r.n_neg, r.n_pos)
        for kind in DIVERGENCES:
            opts = CriterionOptions(divergence=kind)
            assert model.evaluate_scan(mirrored(scan), opts).eps == -model.evaluate_scan(scan, opts).eps


def test_a_left_right_symmetric_scan_gives_zero(model: BottomModel) -> None:
    half = scans_of(sector_log([0.3], seed=4))[0].pings
    keep = half.angle_rad > 0
    a = half.angle_rad[keep]
    prof = half.intensities[keep]
    scan = make_scan(np.concatenate([a, -a, [0.0]]), np.concatenate([prof, prof, prof[:1]]))
    for kind in DIVERGENCES:
        r = model.evaluate_scan(scan, CriterionOptions(divergence=kind))
        assert r.eps == 0.0
        assert r.n_pos == r.n_neg == a.size
        assert r.n_pings == 2 * a.size + 1  # the ping on the axis belongs to neither half


def test_eps_is_positive_when_the_pipe_is_to_starboard(model: BottomModel) -> None:
    right = model.evaluate_scan(scans_of(sector_log([0.5], seed=5))[0])
    left = model.evaluate_scan(scans_of(sector_log([-0.5], seed=6))[0])
    assert right.eps > 0
    assert right.side == 1
    assert left.eps < 0
    assert left.side == -1


def test_synthetic_sector_log_gives_the_known_pipe_side() -> None:
    """The pipe at known lateral offsets (4-22 degrees either side): eps has its sign in >= 90%."""
    rng = np.random.default_rng(42)
    offsets = rng.uniform(0.15, 0.8, 60) * rng.choice([-1.0, 1.0], 60)
    model = BottomModel.fit(seabed_scans(16, seed=2))
    scans = scans_of(sector_log(offsets, seed=3))
    assert len(scans) == offsets.size
    results = [model.evaluate_scan(s) for s in scans]
    agree = np.mean([np.sign(r.eps) == np.sign(y) for r, y in zip(results, offsets, strict=True)])
    assert agree >= 0.9
    assert all(r.status in ("ok", "incomplete") for r in results)


def test_few_pings_give_nan_with_a_reason(model: BottomModel) -> None:
    base = scans_of(sector_log([0.3], seed=7))[0].pings
    pos = np.flatnonzero(base.angle_rad > 0)
    neg = np.flatnonzero(base.angle_rad < 0)

    def scan_of(idx: npt.NDArray[np.intp]) -> Scan:
        p = base.take(np.sort(idx))
        return Scan(0, int(p.t_ns[0]), int(p.t_ns[-1]), p, 1, True)

    cases: list[tuple[npt.NDArray[np.intp], str]] = [
        (np.concatenate([pos[:2], neg]), "few_pings_pos"),
        (np.concatenate([pos, neg[:2]]), "few_pings_neg"),
        (np.concatenate([pos[:1], neg[:2]]), "few_pings_both"),
    ]
    for idx, status in cases:
        r = model.evaluate_scan(scan_of(idx))
        assert r.status == status
        assert math.isnan(r.eps)
        assert r.side is None
        assert "too few pings" in r.reason
    r = model.evaluate_scan(scan_of(np.concatenate([pos[:3], neg[:3]])))
    assert r.status == "ok"
    assert math.isfinite(r.eps)
    r = model.evaluate_scan(scan_of(np.concatenate([pos[:3], neg[:3]])), CriterionOptions(min_pings=4))
    assert r.status == "few_pings_both"
    assert math.isnan(r.d_pos)
    assert math.isnan(r.d_neg)


def test_pings_on_and_near_the_axis(model: BottomModel) -> None:
    scan = scans_of(sector_log([0.3], seed=8))[0]
    n_zero = int(np.sum(scan.pings.angle_rad == 0.0))
    assert n_zero == 1
    r = model.evaluate_scan(scan)
    assert r.n_pos + r.n_neg == scan.n_pings - 1
    wide = model.evaluate_scan(scan, CriterionOptions(axis_margin_rad=math.radians(5.5)))
    assert wide.n_pos == r.n_pos - 5
    assert wide.n_neg == r.n_neg - 5


def test_incomplete_scans_are_evaluated_and_flagged(model: BottomModel) -> None:
    scan = scans_of(sector_log([0.3], seed=9))[0]
    part = replace(scan, complete=False)
    r = model.evaluate_scan(part)
    assert r.status == "incomplete"
    assert not r.complete
    assert r.eps == model.evaluate_scan(scan).eps
    assert r.reason == "eps computed, but the scan is not a whole sweep"


def test_result_fields(model: BottomModel) -> None:
    scan = replace(scans_of(sector_log([0.3], seed=11))[0], index=17)
    r = model.evaluate_scan(scan)
    assert isinstance(r, ScanResult)
    assert (r.scan_index, r.t_start_ns, r.t_end_ns, r.n_pings) == (
        17,
        scan.t_start_ns,
        scan.t_end_ns,
        scan.n_pings,
    )
    assert r.eps == r.d_pos - r.d_neg
    assert r.status in STATUSES
    assert math.isnan(r.eps_low)
    assert r.sign_trusted is None


def test_histograms_and_counts(model: BottomModel) -> None:
    scan = scans_of(sector_log([0.3], seed=12))[0]
    v_pos, v_neg = model.histograms(scan)
    c_pos, c_neg = model.counts_of(scan)
    assert v_pos.shape == v_neg.shape == (model.n_symbols,)
    assert v_pos.sum() == pytest.approx(1.0)
    assert np.allclose(v_pos * c_pos.sum(), c_pos)
    assert np.allclose(v_neg * c_neg.sum(), c_neg)
    r = model.evaluate_scan(scan)
    assert r.d_pos == pytest.approx(float(kl_divergence(v_pos, model.p1)))
    assert r.d_neg == pytest.approx(float(kl_divergence(v_neg, model.p1)))
    only_pos = make_scan([0.1, 0.2], scan.pings.intensities[:2])
    assert np.isnan(model.histograms(only_pos)[1]).all()


def test_pseudo_count_for_symmetric_kl(model: BottomModel) -> None:
    scan = scans_of(sector_log([0.3], seed=13))[0]
    r = model.evaluate_scan(scan, CriterionOptions(divergence="symmetric_kl"))
    assert math.isfinite(r.eps)
    raw = model.evaluate_scan(scan, CriterionOptions(divergence="symmetric_kl", pseudo_count=0.0))
    c_pos, _ = model.counts_of(scan)
    if (c_pos == 0).any():
        assert math.isinf(raw.d_pos)
    assert CriterionOptions(divergence="symmetric_kl").effective_pseudo_count == 0.5
    assert CriterionOptions().effective_pseudo_count == 0.0


def test_bootstrap_interval(model: BottomModel) -> None:
    scan = scans_of(sector_log([0.5], seed=14))[0]
    opts = CriterionOptions(bootstrap=400, seed=3)
    r = model.evaluate_scan(scan, opts)
    assert r.eps_low <= r.eps_high
    assert r.eps_low - 0.2 < r.eps < r.eps_high + 0.2
    assert r.sign_trusted is True  # a pipe well to starboard
    again = model.evaluate_scan(scan, opts)
    assert (again.eps_low, again.eps_high) == (r.eps_low, r.eps_high)
    other = model.evaluate_scan(scan, replace(opts, seed=4))
    assert (other.eps_low, other.eps_high) != (r.eps_low, r.eps_high)
    wider = model.evaluate_scan(scan, replace(opts, level=0.99))
    assert wider.eps_low <= r.eps_low
    assert wider.eps_high >= r.eps_high
    # A symmetric scan: the interval holds 0, so the sign is not to be trusted.
    half = scan.pings
    keep = half.angle_rad > 0
    sym = make_scan(
        np.concatenate([half.angle_rad[keep], -half.angle_rad[keep]]),
        np.concatenate([half.intensities[keep]] * 2),
    )
    s = model.evaluate_scan(sym, opts)
    assert s.eps_low < 0 < s.eps_high
    assert s.sign_trusted is False
    # No interval where there is no eps.
    few = make_scan([0.1, -0.1], half.intensities[:2])
    assert math.isnan(model.evaluate_scan(few, opts).eps_low)


def test_bootstrap_depends_on_the_scan_index_not_the_order(model: BottomModel) -> None:
    scans = scans_of(sector_log([0.3, -0.2, 0.1], seed=15))
    opts = CriterionOptions(bootstrap=100, seed=1)
    forward = {r.scan_index: (r.eps_low, r.eps_high) for r in model.evaluate_scans(scans, opts)}
    backward = {r.scan_index: (r.eps_low, r.eps_high) for r in model.evaluate_scans(scans[::-1], opts)}
    assert forward == backward


# -- adaptation -------------------------------------------------------------------------------


def test_adaptation_is_off_by_default(model: BottomModel) -> None:
    scans = scans_of(sector_log([0.3, -0.4, 0.2], seed=16))
    assert list(model.evaluate_scans(scans)) == [model.evaluate_scan(s) for s in scans]


def test_adaptation_rule(model: BottomModel) -> None:
    scans = scans_of(sector_log([0.4, 0.4], seed=17))
    rate = 0.1
    first, second = model.evaluate_scans(scans, CriterionOptions(adapt_rate=rate))
    c_pos, c_neg = model.counts_of(scans[0])
    chosen = c_pos if first.d_pos < first.d_neg else c_neg  # the half judged more seabed-like
    expected = model.adapted(chosen / chosen.sum(), rate)
    assert np.allclose(expected.p1, (1 - rate) * model.p1 + rate * chosen / chosen.sum())
    assert expected.provenance.n_adaptations == 1
    assert (expected.p1 > 0).all()
    assert second == expected.evaluate_scan(scans[1])
    assert first == model.evaluate_scan(scans[0])


def count_rows(model: BottomModel, scans: list[Scan], options: CriterionOptions) -> dict[str, Any]:
    counts = [model.counts_of(s, options) for s in scans]
    return {
        "c_pos": np.array([c[0] for c in counts]),
        "c_neg": np.array([c[1] for c in counts]),
        "scan_index": [s.index for s in scans],
        "complete": [s.complete for s in scans],
        "options": options,
    }


def test_half_counts_split_at_the_axis_margin() -> None:
    angle = [0.3, -0.3, 0.0, 0.05, -0.05, 0.2, -0.2]
    symbols = [1, 2, 0, 3, 3, 0, 1]
    c_pos, c_neg = half_counts(angle, symbols, [5, 2], 4, axis_margin_rad=0.1)
    assert c_pos.tolist() == [[0, 1, 0, 0], [1, 0, 0, 0]]  # 0.05 and -0.05 lie within the margin
    assert c_neg.tolist() == [[0, 0, 1, 0], [0, 1, 0, 0]]
    c_pos, c_neg = half_counts(angle, symbols, [7], 4)
    assert c_pos.tolist() == [[1, 1, 0, 1]]  # only the ping exactly on the axis is in neither half
    assert c_neg.tolist() == [[0, 1, 1, 1]]
    assert c_pos.dtype == np.int64


@pytest.mark.parametrize("rate", [0.0, 0.1])
def test_evaluating_counts_equals_evaluating_scans(model: BottomModel, rate: float) -> None:
    scans = scans_of(sector_log([0.4, -0.3, 0.4, 0.1], seed=18))
    options = CriterionOptions(adapt_rate=rate, bootstrap=20)
    expected = list(model.evaluate_scans(scans, options))
    scores, after = model.evaluate_counts_adapting(**count_rows(model, scans, options))
    for k, result in enumerate(expected):
        for name in ("n_pos", "n_neg", "d_pos", "d_neg", "eps", "status", "eps_low", "eps_high"):
            assert getattr(scores, name)[k] == getattr(result, name), (k, name)
    # Two chunks, the second evaluated with the model the first left, give the same numbers.
    head, model_after_head = model.evaluate_counts_adapting(**count_rows(model, scans[:2], options))
    tail, end = model_after_head.evaluate_counts_adapting(**count_rows(model, scans[2:], options))
    assert np.array_equal(np.concatenate([head.eps, tail.eps]), scores.eps)
    assert np.array_equal(end.p1, after.p1)
    assert after.provenance.n_adaptations == (len(scans) if rate else 0)
    if not rate:
        plain = model.evaluate_counts(**count_rows(model, scans, options))
        assert np.array_equal(plain.eps, scores.eps)


def test_evaluate_counts_refuses_mismatched_shapes(model: BottomModel) -> None:
    counts = np.zeros((2, model.n_symbols), np.int64)
    with pytest.raises(ConfigError, match=r"counts of shape \(3, 8\) for 3 scans, got \(2, 8\)"):
        model.evaluate_counts(counts, counts, scan_index=[0, 1, 2], complete=[True, True, True])
    with pytest.raises(ConfigError, match=r"with 1 completeness flags.*one scan index and completeness"):
        model.evaluate_counts_adapting(counts, counts, scan_index=[0, 1], complete=[True])


def test_adaptation_follows_a_changed_seabed() -> None:
    """Fitted on one seabed, tracking over a brighter, sharper one: adaptation brings D down."""
    model = BottomModel.fit(seabed_scans(12, seed=20), quantizer=UniformQuantizer(8))
    other = sector_log(np.full(30, 100.0), seed=21)
    other = replace(other, intensities=np.clip(other.intensities * 1.6, 0, 255))
    scans = scans_of(other)
    fixed = [r.d_pos + r.d_neg for r in model.evaluate_scans(scans)]
    adapted = [r.d_pos + r.d_neg for r in model.evaluate_scans(scans, CriterionOptions(adapt_rate=0.2))]
    assert np.mean(adapted[-10:]) < 0.5 * np.mean(fixed[-10:])


def test_adapted_refuses_bad_input(model: BottomModel) -> None:
    with pytest.raises(ConfigError, match=r"adaptation rate must lie in \(0, 1\), got 1\.0"):
        model.adapted(model.p1, 1.0)
    with pytest.raises(ConfigError, match=r"needs a distribution over 8 symbols"):
        model.adapted(np.ones(3) / 3, 0.1)


# -- fitting ----------------------------------------------------------------------------------


def test_fit_defaults_and_smoothing_keep_p1_positive(model: BottomModel) -> None:
    assert model.n_symbols == 8
    assert isinstance(model.quantizer, VectorQuantizer)
    assert model.features.names == FeatureSpec().names
    assert model.features.resolved
    n = int(model.counts.sum())
    assert model.provenance.n_pings == n
    assert np.allclose(model.p1, (model.counts + 0.5) / (n + 8 * 0.5))
    assert (model.p1 > 0).all()
    assert model.p1.sum() == pytest.approx(1.0)
    assert model.provenance.source_sha256 is None
    assert [s.index for s in model.provenance.scans] == list(range(len(model.provenance.scans)))
    with pytest.raises(ValueError, match="read-only"):
        model.p1[0] = 1.0


def test_unseen_symbols_get_alpha() -> None:
    q = UniformQuantizer(16)
    m = BottomModel.fit(seabed_scans(4), quantizer=q, alpha=2.0)
    assert not q.fitted  # the caller's quantizer is left as it was
    n = int(m.counts.sum())
    unseen = m.counts == 0
    assert unseen.any()
    assert np.allclose(m.p1[unseen], 2.0 / (n + 16 * 2.0))


def test_fit_from_a_log_records_its_hash(tmp_path: Path) -> None:
    path = tmp_path / "seabed.csv"
    write_csv(path, [sector_log(np.full(6, 100.0), seed=22)])
    log = open_log(path)
    m = BottomModel.fit(log, half_angle_rad=HALF)
    assert m.provenance.source_sha256 == log.info().sha256
    assert m.provenance.source_path == str(path)
    refs = m.provenance.scans
    scans = list(assemble_scans(log.pings(), HALF))
    assert [(s.index, s.t_start_ns, s.t_end_ns, s.n_pings) for s in refs] == [
        (s.index, s.t_start_ns, s.t_end_ns, s.n_pings) for s in scans
    ]


def test_fit_with_exclude_and_from_labels() -> None:
    scans = scans_of(sector_log([0.5, -0.5, 0.0, 100.0], seed=23))
    labels: dict[int, float | None] = {0: math.atan2(0.5, 2.0), 1: math.atan2(-0.5, 2.0), 3: None}
    margin = math.radians(8.0)
    m = BottomModel.fit_from_labelled(scans, labels, margin_rad=margin)
    used = {ref.index: ref.n_pings for ref in m.provenance.scans}
    assert 2 not in used  # unlabelled: left out
    assert used[3] == scans[3].n_pings  # marked as holding no pipe: all pings
    for k in (0, 1):
        angle = labels[k]
        assert angle is not None
        near = np.abs(scans[k].pings.angle_rad - angle) <= margin
        assert used[k] == scans[k].n_pings - int(near.sum())
    assert "labels: 3 labelled scans" in m.provenance.exclusion
    spans = {ref.index: (ref.t_start_ns, ref.t_end_ns) for ref in m.provenance.scans}
    assert spans[0] == (scans[0].t_start_ns, scans[0].t_end_ns)  # the scan's own span

    def far_only(scan: Scan) -> npt.NDArray[np.bool_]:
        return np.asarray(np.abs(scan.pings.angle_rad) < math.radians(10))

    e = BottomModel.fit(scans, exclude=far_only)
    assert e.provenance.n_pings == sum(
        int((np.abs(s.pings.angle_rad) >= math.radians(10)).sum()) for s in scans
    )
    assert e.provenance.exclusion == "callable"


def test_fit_errors() -> None:
    scans = seabed_scans(2)
    with pytest.raises(ConfigError, match=r"exclude\(scan\) returned a mask of shape \(3,\) for scan 0"):
        BottomModel.fit(scans, exclude=lambda s: np.zeros(3, bool))
    with pytest.raises(
        ModelError, match=r"no training pings: the scans are empty or every ping was excluded"
    ):
        BottomModel.fit(scans, exclude=lambda s: np.ones(s.n_pings, bool))
    with pytest.raises(ModelError, match=r"no training pings"):
        BottomModel.fit([])
    with pytest.raises(ConfigError, match=r"alpha must be > 0, got 0\.0"):
        BottomModel.fit(scans, alpha=0.0)
    with pytest.raises(ConfigError, match=r"margin_rad must be a positive angle"):
        BottomModel.fit_from_labelled(scans, {0: 0.1}, margin_rad=0.0)
    with pytest.raises(ConfigError, match=r"pipe angle of scan 0 is nan"):
        BottomModel.fit_from_labelled(scans, {0: float("nan")})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"divergence": "tv"}, r"divergence must be one of kl, symmetric_kl, js, hellinger, chi2, got 'tv'"),
        ({"min_pings": 0}, r"min_pings must be an integer >= 1, got 0"),
        ({"axis_margin_rad": -0.1}, r"axis_margin_rad must be >= 0 rad"),
        ({"pseudo_count": -1.0}, r"pseudo_count must be >= 0 or None"),
        ({"bootstrap": -5}, r"bootstrap must be an integer >= 0"),
        ({"seed": 1.5}, r"seed must be an integer >= 0"),
        ({"level": 1.0}, r"level must lie in \(0, 1\)"),
        ({"adapt_rate": 1.0}, r"adapt_rate must lie in \[0, 1\), got 1\.0; 0 turns adaptation off"),
    ],
)
def test_bad_options(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        CriterionOptions(**kwargs)


def test_options_dict_round_trip() -> None:
    opts = CriterionOptions(divergence="js", bootstrap=50, level=0.8, adapt_rate=0.05)
    assert CriterionOptions.from_dict(opts.to_dict()) == opts
    with pytest.raises(ConfigError, match=r"unknown criterion option\(s\) 'speed'"):
        CriterionOptions.from_dict({"speed": 1})


# -- model files ------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path: Path, model: BottomModel) -> None:
    path = tmp_path / "bottom.json"
    custom = replace(model, options=CriterionOptions(divergence="hellinger", min_pings=5))
    custom.save(path)
    loaded = BottomModel.load(path)
    assert np.array_equal(loaded.p1, custom.p1)
    assert np.array_equal(loaded.counts, custom.counts)
    assert loaded.features == custom.features
    assert loaded.options == custom.options
    assert loaded.provenance == custom.provenance
    assert loaded.quantizer.to_dict() == custom.quantizer.to_dict()
    scans = scans_of(sector_log([0.3, -0.3], seed=24))
    for s in scans:
        assert np.array_equal(loaded.symbols(s.pings), custom.symbols(s.pings))
        assert loaded.evaluate_scan(s) == custom.evaluate_scan(s)
    data = json.loads(path.read_text(encoding="utf-8"))
    assert data["format"] == "sonarlab.bottom-model"
    assert data["format_version"] == MODEL_FORMAT_VERSION
    assert data["sonarlab_version"] == _version.__version__
    assert set(data["provenance"]) >= {"source_sha256", "scans", "n_pings", "exclusion", "fitted_with"}
    assert data["features"]["blanking_m"] is not None
    assert not list(tmp_path.glob(".*tmp"))  # the temporary file is gone


def test_saved_adapted_model_keeps_its_count(tmp_path: Path, model: BottomModel) -> None:
    adapted = model.adapted(np.full(8, 1 / 8), 0.5)
    adapted.save(tmp_path / "a.json")
    assert BottomModel.load(tmp_path / "a.json").provenance.n_adaptations == 1


def test_saving_into_a_missing_folder_names_the_model_file(tmp_path: Path, model: BottomModel) -> None:
    target = tmp_path / "no-such-folder" / "bottom.json"
    with pytest.raises(FileNotFoundError, match=r"No such file or directory") as caught:
        model.save(target)
    assert caught.value.filename == str(target)
    assert not target.parent.exists()


def test_load_missing_file_stays_builtin(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        BottomModel.load(tmp_path / "none.json")


def saved(tmp_path: Path, model: BottomModel) -> dict[str, Any]:
    return model.to_dict()


def write(tmp_path: Path, data: object) -> Path:
    path = tmp_path / "damaged.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def test_not_json_and_not_utf8(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(
        ModelError, match=r"bad\.json: not a JSON bottom model .*; re-create it with BottomModel\.fit"
    ):
        BottomModel.load(bad)
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ModelError, match=r"bin\.json: not a JSON bottom model"):
        BottomModel.load(binary)


def _drop(key: str) -> Any:
    def change(d: dict[str, Any]) -> None:
        del d[key]

    return change


def _set(key: str, value: object) -> Any:
    def change(d: dict[str, Any]) -> None:
        d[key] = value

    return change


def _set_in(section: str, key: str, value: object) -> Any:
    def change(d: dict[str, Any]) -> None:
        d[section][key] = value

    return change


DAMAGE: list[tuple[str, Any, str]] = [
    ("array", lambda d: d.clear() or d.update({"x": [1, 2]}), r"not a sonarlab bottom model \(no \"format\""),
    ("format", _set("format", "something-else"), r"not a sonarlab bottom model"),
    (
        "newer",
        _set("format_version", MODEL_FORMAT_VERSION + 1),
        r"model format version 2 is newer than this sonarlab .* reads \(up to 1\).*; upgrade sonarlab",
    ),
    ("version-type", _set("format_version", "1"), r"bad format_version '1' \(expected an integer >= 1\)"),
    ("version-zero", _set("format_version", 0), r"bad format_version 0"),
    *[
        (f"missing-{k}", _drop(k), rf"the model lacks key '{k}'; the file is damaged; re-create it")
        for k in ("n_symbols", "alpha", "p1", "counts", "features", "quantizer", "options", "provenance")
    ],
    ("p1-short", _set("p1", [0.5, 0.5]), r"p1 has shape \(2,\), expected 8 values \(one per symbol\)"),
    ("p1-2d", _set("p1", [[0.125] * 8]), r"p1 has shape \(1, 8\)"),
    ("p1-text", _set("p1", ["a"] * 8), r"p1 or counts is not a list of numbers"),
    ("p1-nan", _set("p1", [float("nan")] * 8), r"p1 holds non-finite values"),
    ("p1-sum", _set("p1", [0.1] * 8), r"p1 is not a distribution: it sums to 0\.8\d*, not 1"),
    (
        "p1-zero",
        _set("p1", [0.25, 0.25, 0.25, 0.25, 0, 0, 0, 0]),
        r"p1 is not a strictly positive distribution: p1\[4\] = 0\.0",
    ),
    (
        "p1-negative",
        _set("p1", [0.5, -0.125, 0.125, 0.125, 0.125, 0.125, 0.0625, 0.0625]),
        r"p1\[1\] = -0\.125",
    ),
    ("counts-shape", _set("counts", [1, 2]), r"counts has shape \(2,\), expected 8 finite values"),
    ("counts-fraction", _set("counts", [0.5] * 8), r"counts holds a value that is not a count"),
    ("alpha", _set("alpha", -1), r"alpha is -1, not a number > 0"),
    ("n-symbols", _set("n_symbols", 9), r"n_symbols is 9 but the quantizer has 8 symbols"),
    (
        "quantizer-kind",
        _set_in("quantizer", "kind", "magic"),
        r"damaged model: unknown quantizer kind 'magic'",
    ),
    (
        "quantizer-unfitted",
        _set_in("quantizer", "centroids", None),
        r"the model's quantizer has no fitted state",
    ),
    (
        "features-bad",
        _set_in("features", "window_m", -2),
        r"damaged model: FeatureSpec\.window_m must be a length > 0 m",
    ),
    ("features-open", _set_in("features", "blanking_m", None), r"feature settings have no fixed blanking"),
    (
        "features-count",
        _set_in("features", "names", ["ewidth", "decay"]),
        r"fitted on 3 features but the features name 2",
    ),
    ("options-bad", _set_in("options", "min_pings", 0), r"damaged model: CriterionOptions\.min_pings"),
    ("provenance", _set_in("provenance", "scans", [[1, 2]]), r"damaged model: "),
    ("section-type", _set("options", [1, 2]), r"damaged model: options must be a JSON object, got list"),
]


@pytest.mark.parametrize(("name", "change", "match"), DAMAGE, ids=[d[0] for d in DAMAGE])
def test_damaged_model_files(tmp_path: Path, model: BottomModel, name: str, change: Any, match: str) -> None:
    data = model.to_dict()
    change(data)
    path = write(tmp_path, data)
    with pytest.raises(ModelError, match=match) as info:
        BottomModel.load(path)
    assert str(path) in str(info.value)
    assert info.value.path == str(path)


def test_not_an_object(tmp_path: Path) -> None:
    path = write(tmp_path, [1, 2, 3])
    with pytest.raises(ModelError, match=r"damaged\.json: not a sonarlab bottom model"):
        BottomModel.load(path)


def test_inconsistent_model_in_memory(model: BottomModel) -> None:
    with pytest.raises(ModelError, match=r"inconsistent bottom model: p1 has shape \(3,\)"):
        replace(model, p1=np.ones(3) / 3)
    with pytest.raises(ModelError, match=r"inconsistent bottom model: counts has 2 values for 8 symbols"):
        replace(model, counts=np.array([1, 2]))
