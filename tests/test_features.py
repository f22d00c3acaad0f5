"""Tests of the profile features (sonarlab.features): known shapes, edge cases, properties."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarlab import features
from sonarlab.errors import ConfigError
from sonarlab.features import (
    DEFAULT_FEATURES,
    FEATURE_NAMES,
    FeatureName,
    FeatureSpec,
    Smoothing,
    compute_features,
    estimate_blanking_m,
    estimate_blanking_samples,
    has_echo,
    peak_position,
    profile_features,
)
from sonarlab.types import PingBatch, ProfileBatch

FloatArray = npt.NDArray[np.float64]
ALL = FeatureSpec(names=FEATURE_NAMES, blanking_m=0.0, blanking_samples=0)
COL: dict[str, int] = {name: i for i, name in enumerate(FEATURE_NAMES)}


def pings(
    profiles: npt.ArrayLike,
    *,
    step: float | npt.ArrayLike = 0.01,
    start: float = 0.0,
    n_samples: npt.ArrayLike | None = None,
) -> PingBatch:
    """One ping per row of ``profiles``; NaN past ``n_samples`` as the data model says."""
    inten = np.array(profiles, dtype=np.float32, ndmin=2)
    n, width = inten.shape
    ns = np.full(n, width, np.int32) if n_samples is None else np.asarray(n_samples, np.int32)
    inten[np.arange(width)[None, :] >= ns[:, None]] = np.nan
    return PingBatch(
        t_ns=np.arange(n, dtype=np.int64),
        raw_angle=np.zeros(n),
        angle_rad=np.zeros(n),
        range_start_m=np.full(n, start, np.float32),
        range_step_m=np.broadcast_to(np.asarray(step, np.float32), (n,)).copy(),
        n_samples=ns,
        intensities=inten,
    )


def feature(batch: PingBatch, name: str, spec: FeatureSpec = ALL) -> FloatArray:
    return compute_features(batch, spec)[:, COL[name]]


def gaussian(width: int, centre: float, sigma: float, amp: float = 200.0) -> FloatArray:
    i = np.arange(width)
    return np.asarray(amp * np.exp(-0.5 * ((i - centre) / sigma) ** 2), dtype=np.float64)


# -- known shapes -----------------------------------------------------------------------------


@pytest.mark.parametrize("sigma", [1.0, 1.5, 3.0, 5.0, 8.0])
@pytest.mark.parametrize("offset", [0.0, 0.25, 0.5])
def test_gaussian_echo_has_fwhm_of_2355_sigma(sigma: float, offset: float) -> None:
    step = 0.01
    b = pings(gaussian(400, 200 + offset, sigma), step=step)
    width_samples = feature(b, "width")[0] / step
    fwhm = 2.0 * math.sqrt(2.0 * math.log(2.0)) * sigma
    assert abs(width_samples - fwhm) < 0.25  # well within a sample


@settings(max_examples=60, deadline=None)
@given(
    sigma=st.floats(1.0, 8.0),
    centre=st.floats(150.0, 250.0),
    amp=st.floats(20.0, 250.0),
    step=st.sampled_from([0.005, 0.01, 0.02]),
)
def test_gaussian_width_centroid_kurtosis(sigma: float, centre: float, amp: float, step: float) -> None:
    spec = FeatureSpec(names=FEATURE_NAMES, window_m=12 * sigma * step, blanking_m=0.0, blanking_samples=0)
    prof = gaussian(400, centre, sigma, amp)
    b = pings(prof, step=step)
    f = compute_features(b, spec)[0]
    assert abs(f[COL["width"]] / step - 2.3548200450309493 * sigma) < 0.5
    # The centroid is measured from the peak sample, the nearest to the true centre.
    expected_centroid = (centre - peak_position(b, spec)[0]) * step
    assert f[COL["centroid"]] == pytest.approx(expected_centroid, abs=0.02 * sigma * step + 1e-9)
    # The cell term: a Gaussian of sigma sampled in unit cells has kurtosis near 3.
    assert f[COL["kurtosis"]] == pytest.approx(3.0, abs=0.15)
    assert f[COL["peak"]] == float(np.float32(prof.max()))  # the largest sample, unsmoothed


def test_rectangle_echo_known_width_ewidth_kurtosis() -> None:
    prof = np.zeros(300)
    prof[100:110] = 150.0
    b = pings(prof, step=0.02)
    f = compute_features(b, ALL)[0]
    assert f[COL["width"]] == pytest.approx(10 * 0.02)
    assert f[COL["ewidth"]] == pytest.approx(10 * 0.02)
    assert f[COL["energy"]] == pytest.approx(150.0 * 10 * 0.02)
    assert f[COL["kurtosis"]] == pytest.approx(1.8)  # a uniform density
    assert f[COL["centroid"]] == pytest.approx(0.0, abs=1e-12)
    assert f[COL["decay"]] == pytest.approx(0.5)


def test_decaying_echo_has_late_centroid_and_mirror_reverses_it() -> None:
    i = np.arange(300, dtype=np.float64)
    tail = np.where(i >= 100, 200.0 * np.exp(-(i - 100) / 8.0), 200.0 * np.exp(-0.5 * ((i - 100) / 1.5) ** 2))
    b = pings(np.stack([tail, tail[::-1]]), step=0.01)
    f = compute_features(b, ALL)
    assert f[0, COL["decay"]] > 0.75
    assert f[0, COL["centroid"]] > 0.03
    assert f[1, COL["decay"]] == pytest.approx(1.0 - f[0, COL["decay"]], abs=1e-12)
    assert f[1, COL["centroid"]] == pytest.approx(-f[0, COL["centroid"]], abs=1e-12)
    for name in ("peak", "width", "energy", "kurtosis", "ewidth"):
        assert f[1, COL[name]] == pytest.approx(f[0, COL[name]], rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 255), min_size=3, max_size=60))
def test_mirrored_profile_mirrors_the_features(values: list[int]) -> None:
    """Reversing a profile about its peak flips decay and centroid, keeps the rest."""
    prof = np.zeros(200)
    prof[70 : 70 + len(values)] = values
    if prof.max() == 0:
        return
    b = pings(np.stack([prof, prof[::-1]]), step=0.01)
    f = compute_features(b, ALL)
    # The mirror image's argmax may be another sample of equal value; only compare unique maxima.
    if np.count_nonzero(prof == prof.max()) > 1 and not _one_flat_run(prof):
        return
    assert f[1, COL["decay"]] == pytest.approx(1.0 - f[0, COL["decay"]], abs=1e-9)
    assert f[1, COL["centroid"]] == pytest.approx(-f[0, COL["centroid"]], abs=1e-9)
    for name in ("peak", "width", "energy", "kurtosis", "ewidth"):
        assert f[1, COL[name]] == pytest.approx(f[0, COL[name]], rel=1e-9, abs=1e-12)


def _one_flat_run(prof: FloatArray) -> bool:
    at = np.flatnonzero(prof == prof.max())
    return bool(np.all(np.diff(at) == 1))


def test_saturated_flat_top_is_centred_and_symmetric() -> None:
    base = gaussian(300, 150.5, 6.0, 600.0)
    clipped = np.minimum(base, 255.0)  # a flat top of 255 over the samples where base > 255
    flat = np.flatnonzero(clipped == 255.0)
    assert flat.size >= 6
    b = pings(clipped, step=0.01)
    f = compute_features(b, ALL)[0]
    assert peak_position(b, ALL)[0] == pytest.approx((flat[0] + flat[-1]) / 2.0)
    assert f[COL["peak"]] == 255.0
    assert f[COL["centroid"]] == pytest.approx(0.0, abs=1e-12)
    assert f[COL["decay"]] == pytest.approx(0.5, abs=1e-12)
    # The width at half of 255 is that of the Gaussian of amplitude 600 at 127.5.
    half = 6.0 * math.sqrt(2.0 * math.log(600.0 / 127.5))
    assert f[COL["width"]] / 0.01 == pytest.approx(2 * half, abs=0.25)


def test_odd_and_even_flat_tops() -> None:
    odd = np.zeros(100)
    odd[40:45] = 255.0
    even = np.zeros(100)
    even[40:46] = 255.0
    b = pings(np.stack([odd, even]), step=0.01)
    assert peak_position(b, ALL).tolist() == [42.0, 42.5]
    f = compute_features(b, ALL)
    assert f[:, COL["width"]] == pytest.approx([0.05, 0.06])
    assert f[:, COL["decay"]] == pytest.approx([0.5, 0.5])


# -- pings without an echo, few samples, invalid values ---------------------------------------

NO_ECHO = {
    "peak": 0.0,
    "width": 0.0,
    "energy": 0.0,
    "decay": 0.5,
    "centroid": 0.0,
    "kurtosis": 0.0,
    "ewidth": 0.0,
}


def test_all_zero_all_nan_and_empty_pings_get_the_no_echo_vector() -> None:
    prof = np.zeros((4, 50))
    prof[3, 10] = 80.0  # a real echo, for contrast
    b = pings(prof, n_samples=[50, 0, 50, 50])
    b.intensities[2, :] = np.nan  # all NaN within n_samples
    f = compute_features(b, ALL)
    expected = [NO_ECHO[name] for name in FEATURE_NAMES]
    for row in range(3):
        assert f[row].tolist() == expected
    assert np.isfinite(f).all()
    assert has_echo(b, ALL).tolist() == [False, False, False, True]
    assert np.isnan(peak_position(b, ALL)[:3]).all()
    assert f[3, COL["width"]] > 0
    assert f[3, COL["kurtosis"]] >= 1.0


def test_empty_batch_and_zero_width_batch() -> None:
    assert compute_features(pings(np.zeros((0, 5))), ALL).shape == (0, len(FEATURE_NAMES))
    f = compute_features(pings(np.zeros((2, 0))), ALL)
    assert f.shape == (2, len(FEATURE_NAMES))
    assert f[0].tolist() == [NO_ECHO[name] for name in FEATURE_NAMES]


def test_few_sample_pings() -> None:
    prof = np.zeros((3, 40))
    prof[0, 0] = 50.0
    prof[1, :2] = [50.0, 20.0]
    prof[2, :3] = [10.0, 50.0, 20.0]
    b = pings(prof, n_samples=[1, 2, 3], step=0.1)
    f = compute_features(b, ALL)
    assert np.isfinite(f).all()
    # One sample: a single cell of one step, kurtosis of a uniform cell.
    assert f[0, COL["width"]] == pytest.approx(0.1)
    assert f[0, COL["ewidth"]] == pytest.approx(0.1)
    assert f[0, COL["kurtosis"]] == pytest.approx(1.8)
    # [10, 50, 20] at half of 50: crossings at 0.375 and 1 + 25/30.
    assert f[2, COL["width"]] == pytest.approx((1 + 25 / 30 - 15 / 40) * 0.1)
    assert f[2, COL["decay"]] == pytest.approx(20 / 30)
    assert (f[:, COL["peak"]] == 50.0).all()


def test_values_past_n_samples_are_ignored_even_if_not_nan() -> None:
    prof = np.zeros((1, 60))
    prof[0, 10] = 40.0
    prof[0, 50] = 250.0  # beyond n_samples: must not count
    b = PingBatch(
        t_ns=np.zeros(1, np.int64),
        raw_angle=np.zeros(1),
        angle_rad=np.zeros(1),
        range_start_m=np.zeros(1, np.float32),
        range_step_m=np.full(1, 0.01, np.float32),
        n_samples=np.full(1, 30, np.int32),
        intensities=prof.astype(np.float32),
    )
    assert feature(b, "peak")[0] == 40.0


def test_negative_values_count_as_zero() -> None:
    prof = np.full(80, -5.0)
    prof[40] = 100.0
    b = pings(prof)
    f = compute_features(b, ALL)[0]
    assert f[COL["energy"]] == pytest.approx(100.0 * 0.01)
    assert f[COL["width"]] == pytest.approx(0.01)


# -- blanking ---------------------------------------------------------------------------------


def ringdown_batch(n: int = 200, seed: int = 0, start: float = 0.0) -> PingBatch:
    """Pings with a strong near-field ringdown (decaying over ~0.1 m) and a seabed echo at 2 m."""
    rng = np.random.default_rng(seed)
    step = 0.01
    r = start + (np.arange(400) + 0.5) * step
    ring = 300.0 * np.exp(-(r - start) / 0.03)  # saturates the first sample
    echo = np.where(r < 2.0, np.exp(-0.5 * ((r - 2.0) / 0.02) ** 2), np.exp(-(r - 2.0) / 0.15))
    prof = ring[None, :] + 60.0 * echo[None, :] * rng.rayleigh(0.8, (n, 400)) + rng.normal(4, 1, (n, 400))
    return pings(np.clip(np.round(prof), 0, 255), step=step, start=start)


def test_blanking_removes_the_ringdown() -> None:
    b = ringdown_batch(50)
    raw = feature(b, "peak", FeatureSpec(names=FEATURE_NAMES, blanking_m=0.0, blanking_samples=0))
    assert (raw >= 250).all()  # the ringdown dominates without blanking
    blanked = FeatureSpec(names=FEATURE_NAMES, blanking_m=0.5, blanking_samples=0)
    pos = peak_position(b, blanked)
    assert (np.abs(pos * 0.01 - 2.0) < 0.2).all()
    assert (feature(b, "peak", blanked) < 250).all()


@pytest.mark.parametrize("start", [0.0, 0.3])
def test_estimated_blanking_lies_between_ringdown_and_echo(start: float) -> None:
    b = ringdown_batch(300, start=start)
    k = estimate_blanking_samples(b)
    metres = estimate_blanking_m(b)
    # The ringdown 300 exp(-r/0.03) falls below the noise floor's spread after 0.2 m; the echo is at 2 m.
    assert 0.1 <= metres - start <= 0.4
    assert metres == pytest.approx(start + k * 0.01, abs=1e-6)
    spec = FeatureSpec().resolve(b)
    assert spec.blanking_m == pytest.approx(metres)
    assert spec.blanking_samples == k
    assert (np.abs(peak_position(b, spec) * 0.01 + start - 2.0) < 0.2).all()


def test_blanking_estimate_without_ringdown_is_small() -> None:
    rng = np.random.default_rng(3)
    prof = rng.normal(4, 1, (200, 300))
    prof[:, 150:160] += 100
    b = pings(np.clip(prof, 0, 255), step=0.01)
    assert estimate_blanking_samples(b) <= 3
    assert estimate_blanking_samples(pings(np.zeros((0, 10)))) == 0
    assert math.isnan(estimate_blanking_m(pings(np.ones((5, 30)), step=np.nan)))


def test_estimate_accepts_an_iterable_of_batches() -> None:
    b = ringdown_batch(200)
    parts = [b.take(np.arange(0, 80)), b.take(np.arange(80, 200))]
    assert estimate_blanking_samples(parts) == estimate_blanking_samples(b)


def test_ragged_blanking_across_pings() -> None:
    """Pings with different range starts blank different sample counts."""
    prof = np.zeros((2, 100))
    prof[:, 5] = 200.0  # inside the blanking of ping 0 only
    prof[:, 60] = 50.0
    b = PingBatch(
        t_ns=np.arange(2),
        raw_angle=np.zeros(2),
        angle_rad=np.zeros(2),
        range_start_m=np.array([0.0, 0.1], np.float32),
        range_step_m=np.full(2, 0.01, np.float32),
        n_samples=np.full(2, 100, np.int32),
        intensities=prof.astype(np.float32),
    )
    spec = FeatureSpec(names=FEATURE_NAMES, blanking_m=0.1, blanking_samples=0)
    assert feature(b, "peak", spec).tolist() == [50.0, 200.0]


# -- unknown range step -----------------------------------------------------------------------


def test_nan_step_falls_back_to_sample_units() -> None:
    prof = gaussian(300, 140.3, 3.0)
    metric = FeatureSpec(names=FEATURE_NAMES, window_m=0.30, blanking_m=0.0, blanking_samples=0)
    samples = FeatureSpec(names=FEATURE_NAMES, window_samples=31, blanking_m=0.0, blanking_samples=0)
    f_m = compute_features(pings(prof, step=0.01), metric)[0]
    f_s = compute_features(pings(prof, step=np.nan), samples)[0]
    for name in ("width", "centroid", "ewidth", "energy"):
        assert f_s[COL[name]] == pytest.approx(f_m[COL[name]] / 0.01, rel=1e-6)
    for name in ("peak", "decay", "kurtosis"):
        assert f_s[COL[name]] == pytest.approx(f_m[COL[name]], rel=1e-6)


def test_mixed_steps_in_one_batch_equal_rowwise_results() -> None:
    rng = np.random.default_rng(5)
    prof = rng.integers(0, 256, (6, 120)).astype(np.float64)
    steps = np.array([0.01, np.nan, 0.02, 0.005, np.nan, 0.01])
    spec = FeatureSpec(
        names=FEATURE_NAMES,
        smoothing="gaussian",
        smoothing_m=0.01,
        smoothing_samples=1.0,
        blanking_m=0.05,
        blanking_samples=2,
    )
    b = pings(prof, step=steps)
    together = compute_features(b, spec)
    for i in range(6):
        assert np.allclose(together[i], compute_features(b.take([i]), spec)[0], rtol=1e-6, atol=1e-9)


# -- smoothing --------------------------------------------------------------------------------


@pytest.mark.parametrize("width", [1, 2])
@pytest.mark.parametrize("step", [0.005, 0.01, 0.035])
def test_default_smoothing_keeps_narrow_echoes(width: int, step: float) -> None:
    """A 1-2 sample echo keeps its position and stays distinguishable from a broad echo."""
    narrow = np.full(400, 4.0)
    narrow[200 : 200 + width] = 200.0
    broad = 4.0 + gaussian(400, 200, 5.0, 200.0)  # a broad echo of the same peak, sigma 5 samples
    b = pings(np.stack([narrow, broad]), step=step)
    spec = FeatureSpec(blanking_m=0.0, blanking_samples=0)  # the default smoothing and features
    assert peak_position(b, spec)[0] == pytest.approx(200 + (width - 1) / 2)
    f = compute_features(b, spec)
    col = {name: i for i, name in enumerate(spec.names)}
    # The equivalent width holds the window's noise floor too, yet stays far from the broad echo's.
    assert f[0, col["ewidth"]] < f[1, col["ewidth"]] / 2.5
    every = compute_features(b, FeatureSpec(names=FEATURE_NAMES, blanking_m=0.0, blanking_samples=0))
    assert every[0, COL["peak"]] == 200.0
    # Each half-maximum crossing lies 100/196 of a sample out from the end sample (floor 4, echo 200).
    assert every[0, COL["width"]] == pytest.approx((width - 1 + 2 * 100 / 196) * step)
    assert every[1, COL["width"]] > 4 * every[0, COL["width"]]


@pytest.mark.parametrize("kind", ["boxcar", "gaussian"])
def test_smoothing_keeps_peak_position_and_mass(kind: Smoothing) -> None:
    narrow = np.zeros(200)
    narrow[100] = 200.0
    b = pings(narrow, step=0.01)
    spec = FeatureSpec(
        names=FEATURE_NAMES, smoothing=kind, smoothing_m=0.02, blanking_m=0.0, blanking_samples=0
    )
    assert peak_position(b, spec)[0] == 100.0
    f = compute_features(b, spec)[0]
    assert f[COL["energy"]] == pytest.approx(200.0 * 0.01, rel=1e-5)  # normalized kernel
    assert f[COL["centroid"]] == pytest.approx(0.0, abs=1e-9)
    assert f[COL["peak"]] < 200.0


def test_smoothing_of_zero_width_is_identity() -> None:
    rng = np.random.default_rng(2)
    b = pings(rng.integers(0, 256, (5, 80)))
    off = FeatureSpec(names=FEATURE_NAMES, blanking_m=0.0, blanking_samples=0)
    zero = FeatureSpec(
        names=FEATURE_NAMES, smoothing="gaussian", smoothing_m=0.0, blanking_m=0.0, blanking_samples=0
    )
    assert np.array_equal(compute_features(b, off), compute_features(b, zero))


# -- properties over random profiles ----------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 30),
    width=st.integers(1, 90),
    step=st.sampled_from([0.005, 0.01, 0.035, float("nan")]),
)
def test_random_profiles_give_bounded_finite_features(seed: int, n: int, width: int, step: float) -> None:
    rng = np.random.default_rng(seed)
    prof = rng.integers(0, 256, (n, width)).astype(np.float64)
    prof[rng.random((n, width)) < 0.3] = 0.0
    ns = rng.integers(0, width + 1, n)
    spec = FeatureSpec(names=FEATURE_NAMES, blanking_m=0.02, blanking_samples=1)
    b = pings(prof, step=step, n_samples=ns)
    f = compute_features(b, spec)
    assert f.shape == (n, len(FEATURE_NAMES))
    assert np.isfinite(f).all()
    echo = has_echo(b, spec)
    assert (f[:, COL["decay"]] >= 0).all()
    assert (f[:, COL["decay"]] <= 1).all()
    assert (f[echo, COL["kurtosis"]] >= 1 - 1e-9).all()
    assert (f[echo, COL["width"]] > 0).all()
    assert (f[~echo, COL["width"]] == 0).all()
    unit = 1.0 if math.isnan(step) else step
    window = (spec.window_samples // 2 if math.isnan(step) else round(spec.window_m / 2 / step)) * 2 + 2
    assert (f[:, COL["width"]] <= window * unit + 1e-6).all()
    # Row by row gives the same as the whole batch.
    for i in range(min(n, 3)):
        assert np.allclose(compute_features(b.take([i]), spec)[0], f[i], rtol=1e-9, atol=1e-12)


def test_more_pings_than_one_chunk() -> None:
    rng = np.random.default_rng(4)
    prof = rng.integers(0, 256, (5000, 40))
    b = pings(prof)
    f = compute_features(b, ALL)
    idx = np.array([0, 2047, 2048, 4095, 4096, 4999])
    assert np.array_equal(f[idx], compute_features(b.take(idx), ALL))


def test_default_columns_follow_names_and_dtype() -> None:
    b = pings(gaussian(100, 50, 2))
    spec = FeatureSpec(blanking_m=0.0, blanking_samples=0)
    assert spec.names == DEFAULT_FEATURES
    f = compute_features(b, spec)
    assert f.dtype == np.float64
    assert f.shape == (1, len(DEFAULT_FEATURES))
    full = compute_features(b, ALL)[0]
    assert f[0].tolist() == [full[COL[name]] for name in DEFAULT_FEATURES]


def test_open_blanking_is_estimated_from_the_batch() -> None:
    b = ringdown_batch(100)
    assert np.array_equal(compute_features(b), compute_features(b, FeatureSpec().resolve(b)))


# -- the spec ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"names": ()}, r"FeatureSpec\.names is empty"),
        ({"names": ("peak", "bogus")}, r"unknown feature\(s\) 'bogus'; choose from peak, width"),
        ({"names": ("peak", "peak")}, r"repeats a feature"),
        ({"window_m": 0.0}, r"window_m must be a length > 0 m, got 0\.0"),
        ({"window_m": float("nan")}, r"window_m must be a length > 0 m"),
        ({"width_fraction": 1.0}, r"width_fraction must be a fraction in \(0, 1\), got 1\.0"),
        ({"smoothing": "median"}, r"smoothing must be one of none, boxcar, gaussian, got 'median'"),
        ({"smoothing_m": -0.01}, r"smoothing_m must be a length >= 0 m"),
        ({"blanking_m": -1.0}, r"blanking_m must be a range >= 0 m, or None"),
        ({"window_samples": 2}, r"window_samples must be an integer >= 3, got 2"),
        ({"smoothing_samples": -1.0}, r"smoothing_samples must be a number of samples >= 0"),
        ({"blanking_samples": -1}, r"blanking_samples must be an integer >= 0"),
    ],
)
def test_bad_specs_are_refused(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        FeatureSpec(**kwargs)  # type: ignore[arg-type]


def test_spec_dict_round_trip() -> None:
    spec = FeatureSpec(
        names=("width", "peak"), smoothing="boxcar", smoothing_m=0.03, blanking_m=0.2, blanking_samples=7
    )
    assert FeatureSpec.from_dict(spec.to_dict()) == spec
    with pytest.raises(ConfigError, match=r"unknown feature setting\(s\) 'colour'"):
        FeatureSpec.from_dict({**spec.to_dict(), "colour": "red"})
    with pytest.raises(ConfigError, match=r"window_m must be"):
        FeatureSpec.from_dict({**spec.to_dict(), "window_m": -1})


def test_resolve_keeps_fixed_values() -> None:
    b = ringdown_batch(50)
    spec = FeatureSpec(blanking_m=0.7, blanking_samples=None).resolve(b)
    assert spec.blanking_m == 0.7
    assert spec.blanking_samples == estimate_blanking_samples(b)
    assert FeatureSpec(blanking_m=0.0, blanking_samples=0).resolve(b).blanking_m == 0.0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([DEFAULT_FEATURES, FEATURE_NAMES]))
def test_nan_negative_and_ignored_samples_are_exactly_zeros(
    seed: int, names: tuple[FeatureName, ...]
) -> None:
    # The profile of the module docstring sets them to 0; the features of a batch holding them
    # must be those of the same batch with zeros written in, to the last bit (both code paths
    # of the feature computation, raw and cleaned, meet here).
    rng = np.random.default_rng(seed)
    n, width = int(rng.integers(1, 40)), int(rng.integers(3, 80))
    prof = rng.integers(-40, 256, (n, width)).astype(np.float32)
    prof[rng.random((n, width)) < 0.05] = np.nan
    prof[rng.random(n) < 0.2] = -3.0  # no echo at all
    ns = np.where(rng.random(n) < 0.3, rng.integers(0, width + 1, n), width).astype(np.int32)
    garbage = rng.random(n) < 0.5  # past n_samples: NaN as the data model says, or not
    past = np.arange(width)[None, :] >= ns[:, None]
    prof[past & ~garbage[:, None]] = np.nan
    clean = np.where(past | np.isnan(prof), np.float32(0.0), np.maximum(prof, np.float32(0.0)))
    spec = FeatureSpec(names=names, blanking_m=0.0, blanking_samples=0)

    def batch(values: npt.NDArray[np.float32]) -> PingBatch:
        return PingBatch(
            t_ns=np.arange(n, dtype=np.int64),
            raw_angle=np.zeros(n),
            angle_rad=np.zeros(n),
            range_start_m=np.zeros(n, np.float32),
            range_step_m=np.full(n, 0.01, np.float32),
            n_samples=ns,
            intensities=values,
        )

    got = compute_features(batch(prof), spec)
    want = compute_features(batch(clean.astype(np.float32)), spec)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(peak_position(batch(prof), spec), peak_position(batch(clean), spec))


# -- the integer-sample path of replay (ProfileBatch) -------------------------------------------


def profile_twins(
    samples: npt.NDArray[np.integer], n_samples: npt.NDArray[np.int32], step: npt.NDArray[np.float32]
) -> tuple[ProfileBatch, PingBatch]:
    """The same pings as a ProfileBatch of integer samples (0 past n_samples) and as a PingBatch."""
    past = np.arange(samples.shape[1])[None, :] >= n_samples[:, None]
    samples = np.where(past, 0, samples).astype(samples.dtype)
    n = samples.shape[0]
    batch = pings(samples.astype(np.float32), step=step, start=0.05, n_samples=n_samples)
    profile = ProfileBatch(
        t_ns=batch.t_ns,
        angle_rad=batch.angle_rad,
        range_start_m=batch.range_start_m,
        range_step_m=batch.range_step_m,
        n_samples=np.asarray(n_samples, np.int32).reshape(n),
        intensities=samples,
    )
    return profile, batch


SPECS = [
    ALL,
    FeatureSpec(names=FEATURE_NAMES, blanking_m=0.2, blanking_samples=3),
    FeatureSpec(
        names=FEATURE_NAMES, blanking_m=0.0, blanking_samples=0, smoothing="boxcar", smoothing_m=0.05
    ),
    FeatureSpec(
        names=FEATURE_NAMES, blanking_m=0.1, blanking_samples=2, smoothing="gaussian", smoothing_m=0.02
    ),
    FeatureSpec(blanking_m=0.0, blanking_samples=0, window_m=0.2, width_fraction=0.3),
]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 40),
    width=st.integers(1, 90),
    dtype=st.sampled_from([np.uint8, np.uint16]),
    spec=st.sampled_from(SPECS),
)
def test_integer_samples_give_exactly_the_float32_features(
    seed: int, n: int, width: int, dtype: type[np.unsignedinteger], spec: FeatureSpec
) -> None:
    rng = np.random.default_rng(seed)
    top = int(np.iinfo(dtype).max)
    # Speckle, saturated flat tops, all-zero pings, short pings, unknown steps.
    samples = rng.integers(0, top + 1, (n, width)).astype(dtype)
    samples[rng.random((n, width)) < 0.5] = 0
    samples[rng.random((n, width)) < 0.1] = top
    samples[rng.random(n) < 0.2] = 0
    n_samples = rng.integers(0, width + 1, n).astype(np.int32)
    n_samples[rng.random(n) < 0.5] = width
    step = rng.choice(np.array([0.01, 0.02, 0.05, np.nan], np.float32), n)
    profile, batch = profile_twins(samples, n_samples, step)
    got = profile_features(profile, spec)
    want = compute_features(batch, spec)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(profile_features(ProfileBatch.of(batch), spec), want)
    # Samples in any memory layout (a strided view of message bytes, column-major) alike.
    wide = np.zeros((n, width + 5), dtype)
    wide[:, 2 : 2 + width] = profile.intensities
    for layout in (wide[:, 2 : 2 + width], np.asfortranarray(profile.intensities)):
        np.testing.assert_array_equal(profile_features(replace(profile, intensities=layout), spec), want)


def test_integer_samples_over_several_chunks_and_a_wide_block(monkeypatch: pytest.MonkeyPatch) -> None:
    # Chunks of about 1500 pings, so that 5000 make several (at the default 4096 they are one).
    monkeypatch.setattr(features, "_CHUNK_PINGS", 1500)
    rng = np.random.default_rng(5)
    n, width = 5000, 1200
    assert len(features._chunks(n)) == 3
    r = np.arange(width)
    bottom = rng.uniform(200, 900, n)[:, None]
    profile = 200 * np.exp(-(((r[None, :] - bottom) / 30) ** 2)) + rng.exponential(6, (n, width))
    samples = np.clip(np.round(profile), 0, 255).astype(np.uint8)
    n_samples = np.full(n, width, np.int32)
    n_samples[::7] = 900
    got, batch = profile_twins(samples, n_samples, np.full(n, 0.04, np.float32))
    np.testing.assert_array_equal(profile_features(got, ALL), compute_features(batch, ALL))


def test_profile_features_needs_a_fixed_blanking() -> None:
    with pytest.raises(ValueError, match="blanking is fixed"):
        profile_features(ProfileBatch.of(pings(np.ones((2, 5)))), FeatureSpec())
