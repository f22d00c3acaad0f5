"""Tests of the quantizers (sonarlab.quantize): determinism, range, round trips, errors."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarlab.errors import ConfigError, ModelError
from sonarlab.quantize import (
    QUANTIZER_KINDS,
    QuantileQuantizer,
    Quantizer,
    QuantizerKind,
    UniformQuantizer,
    VectorQuantizer,
    make_quantizer,
    product_bins,
)

FloatArray = npt.NDArray[np.float64]


def data(seed: int = 0, n: int = 500, f: int = 3) -> FloatArray:
    rng = np.random.default_rng(seed)
    return np.asarray(
        rng.normal(size=(n, f)) * np.array([1.0, 10.0, 0.1])[:f] + np.arange(f), dtype=np.float64
    )


FACTORIES: dict[str, Callable[[], Quantizer]] = {
    "uniform": lambda: UniformQuantizer(8),
    "quantile": lambda: QuantileQuantizer(8),
    "vq": lambda: VectorQuantizer(8, seed=3),
    "vq-plain": lambda: VectorQuantizer(8, seed=3, outlier_quantile=None),
}


def all_quantizers() -> list[Quantizer]:
    return [make() for make in FACTORIES.values()]


def round_trip(q: Quantizer) -> Quantizer:
    return Quantizer.from_dict(json.loads(json.dumps(q.to_dict(), allow_nan=False)))


@pytest.mark.parametrize(
    ("n_symbols", "n_features", "bins"),
    [
        (16, 1, (16,)),
        (16, 2, (4, 4)),
        (16, 3, (4, 2, 2)),
        (16, 4, (2, 2, 2, 2)),
        (16, 5, (2, 2, 2, 2, 1)),
        (8, 3, (2, 2, 2)),
        (12, 2, (6, 2)),
        (7, 2, (7, 1)),
        (64, 3, (4, 4, 4)),
    ],
)
def test_product_bins(n_symbols: int, n_features: int, bins: tuple[int, ...]) -> None:
    assert product_bins(n_symbols, n_features) == bins
    assert int(np.prod(bins)) == n_symbols


@pytest.mark.parametrize("name", FACTORIES)
def test_symbols_in_range_deterministic_and_round_trip(name: str) -> None:
    x = data()
    q = FACTORIES[name]()
    s = q.fit_transform(x)
    assert s.dtype == np.int64
    assert s.shape == (x.shape[0],)
    assert s.min() >= 0
    assert s.max() < q.n_symbols
    # The same settings fitted on the same data give the same state and symbols.
    other = FACTORIES[name]()
    assert np.array_equal(other.fit_transform(x), s)
    assert other.to_dict() == q.to_dict()
    # A JSON round trip gives identical symbols, on the training data and on new data.
    loaded = round_trip(q)
    assert loaded.to_dict() == q.to_dict()
    assert np.array_equal(loaded.transform(x), s)
    new = data(seed=9) * 3.0
    assert np.array_equal(loaded.transform(new), q.transform(new))


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 200),
    f=st.integers(1, 3),
    n_symbols=st.sampled_from([2, 3, 4, 8, 16]),
    kind=st.sampled_from(QUANTIZER_KINDS),
)
def test_any_data_quantizes_into_range_and_round_trips(
    seed: int, n: int, f: int, n_symbols: int, kind: QuantizerKind
) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, f))
    x[rng.random(n) < 0.3] = 0.0  # many identical rows, like pings without an echo
    q = make_quantizer(kind, n_symbols, seed=seed % 1000)
    s = q.fit_transform(x)
    assert ((s >= 0) & (s < n_symbols)).all()
    assert np.array_equal(round_trip(q).transform(x), s)
    assert np.array_equal(make_quantizer(kind, n_symbols, seed=seed % 1000).fit_transform(x), s)
    same = s[np.all(x == 0.0, axis=1)]
    assert same.size == 0 or (same == same[0]).all()  # identical vectors, one symbol


def test_uniform_edges_and_mixed_radix_symbols() -> None:
    x = np.stack([np.arange(101.0), np.arange(101.0)[::-1] / 100.0], axis=1)
    q = UniformQuantizer(16, clip_quantile=0.0).fit(x)
    assert q.bins == (4, 4)
    edges = q.edges
    assert edges is not None
    assert np.allclose(edges[0], [25.0, 50.0, 75.0])
    assert np.allclose(edges[1], [0.25, 0.5, 0.75])
    s = q.transform(np.array([[0.0, 0.0], [30.0, 0.6], [100.0, 1.0], [-5.0, 2.0], [75.0, 0.75]]))
    # symbol = 4 * digit0 + digit1; values at an edge go up; outside values go to the end bins.
    assert s.tolist() == [0, 4 * 1 + 2, 4 * 3 + 3, 0 * 4 + 3, 4 * 3 + 3]


def test_uniform_clips_outliers_into_end_bins() -> None:
    x = np.concatenate([np.linspace(0, 1, 1000), [1e6]])[:, None]
    q = UniformQuantizer(4, clip_quantile=0.005).fit(x)
    edges = q.edges
    assert edges is not None
    assert edges[0][-1] < 1.0  # the outlier does not stretch the bins
    assert q.transform(np.array([[1e9], [-1e9]])).tolist() == [3, 0]


def test_constant_feature() -> None:
    x = np.full((50, 1), 3.0)
    assert (UniformQuantizer(4).fit_transform(x) == 0).all()
    s = QuantileQuantizer(4).fit_transform(x)
    assert (s == s[0]).all()
    v = VectorQuantizer(4, seed=1, outlier_quantile=None).fit_transform(x)
    assert (v == v[0]).all()


def test_quantile_bins_hold_equal_shares() -> None:
    x = np.random.default_rng(1).exponential(size=(8000, 1))
    counts = np.bincount(QuantileQuantizer(8).fit_transform(x), minlength=8)
    assert (np.abs(counts - 1000) <= 1).all()


def test_explicit_bins_select_features() -> None:
    x = data()
    q = QuantileQuantizer(bins=(8, 1, 1)).fit(x)
    assert q.n_symbols == 8
    only_first = QuantileQuantizer(8).fit(x[:, :1])
    assert np.array_equal(q.transform(x), only_first.transform(x[:, :1]))
    with pytest.raises(ModelError, match=r"has bins for 3 features, but X has 2"):
        QuantileQuantizer(bins=(2, 2, 2)).fit(x[:, :2])


def test_vq_finds_separated_clusters_and_flags_outliers() -> None:
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    x = np.concatenate([c + rng.normal(0, 0.3, (300, 2)) for c in centres])
    plain = VectorQuantizer(3, seed=0, outlier_quantile=None).fit(x)
    s = plain.transform(x)
    groups = [set(s[i * 300 : (i + 1) * 300].tolist()) for i in range(3)]
    assert all(len(g) == 1 for g in groups)
    assert len(set.union(*groups)) == 3
    found = plain.centroids
    assert found is not None
    assert np.allclose(np.sort(found, axis=0), np.sort(centres, axis=0), atol=0.1)

    q = VectorQuantizer(4, seed=0, outlier_quantile=0.99).fit(x)
    assert q.n_centroids == 3
    s = q.transform(x)
    assert np.mean(s == 3) == pytest.approx(0.01, abs=0.005)  # about 1 - q of the training set
    far = np.array([[50.0, 50.0], [-20.0, 5.0]])
    assert q.transform(far).tolist() == [3, 3]
    assert set(q.transform(centres).tolist()) == {0, 1, 2}


def test_vq_seed_decides_and_default_rng_is_used() -> None:
    x = data(n=300)
    a = VectorQuantizer(8, seed=1).fit(x).to_dict()
    b = VectorQuantizer(8, seed=1).fit(x).to_dict()
    assert a == b
    c = VectorQuantizer(8, seed=2, n_init=1).fit(x).to_dict()
    d = VectorQuantizer(8, seed=1, n_init=1).fit(x).to_dict()
    assert c["centroids"] != d["centroids"]


def test_vq_with_fewer_distinct_vectors_than_centroids() -> None:
    x = np.array([[0.0, 1.0], [0.0, 1.0], [5.0, 5.0]])
    q = VectorQuantizer(8, seed=0, outlier_quantile=None).fit(x)
    s = q.transform(x)
    assert s[0] == s[1] != s[2]


def test_defaults() -> None:
    q = make_quantizer()
    assert isinstance(q, VectorQuantizer)
    assert q.n_symbols == 8
    assert q.outlier_quantile == 0.995
    assert not q.fitted
    assert q.n_features is None


# -- errors -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: UniformQuantizer(1), r"n_symbols must be an integer from 2 to 256, got 1"),
        (lambda: QuantileQuantizer(True), r"n_symbols must be an integer from 2 to 256, got True"),
        (lambda: UniformQuantizer(8, bins=(2, 2)), r"bins \(2, 2\) make 4 symbols, but n_symbols is 8"),
        (lambda: UniformQuantizer(bins=(2, 0)), r"bins must be positive integers"),
        (lambda: UniformQuantizer(clip_quantile=0.5), r"clip_quantile must lie in \[0, 0\.5\)"),
        (lambda: VectorQuantizer(seed=-1), r"seed must be an integer >= 0"),
        (lambda: VectorQuantizer(n_init=0), r"n_init must be an integer >= 1"),
        (lambda: VectorQuantizer(max_iter=0), r"max_iter must be an integer >= 1"),
        (lambda: VectorQuantizer(outlier_quantile=1.0), r"outlier_quantile must lie in \(0, 1\) or be None"),
        (lambda: make_quantizer("kmeans", 8), r"unknown quantizer kind 'kmeans'; choose from uniform"),  # type: ignore[arg-type]
    ],
)
def test_bad_settings(build: Any, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        build()


@pytest.mark.parametrize("q", all_quantizers(), ids=lambda q: q.kind)
def test_bad_inputs(q: Quantizer) -> None:
    with pytest.raises(ModelError, match=r"quantizer is not fitted; call fit\(X\) first"):
        q.transform(data())
    with pytest.raises(ModelError, match=r"got no feature vectors"):
        q.fit(np.zeros((0, 3)))
    with pytest.raises(
        ModelError, match=r"needs a 2-D array of feature vectors \(n_pings, n_features\), got shape \(5,\)"
    ):
        q.fit(np.zeros(5))
    q.fit(data())
    with pytest.raises(ModelError, match=r"got 2 features per ping, but the quantizer was fitted on 3"):
        q.transform(np.zeros((4, 2)))
    bad = data()
    bad[7, 1] = np.nan
    with pytest.raises(ModelError, match=r"1 non-finite feature value\(s\), the first at row 7, column 1"):
        q.transform(bad)


def fitted_dict(kind: QuantizerKind) -> dict[str, Any]:
    return make_quantizer(kind, 8, seed=0).fit(data()).to_dict()


@pytest.mark.parametrize(
    ("kind", "change", "match"),
    [
        ("uniform", {"kind": "fancy"}, r"unknown quantizer kind 'fancy'"),
        (
            "uniform",
            {"edges": [[0.0, 1.0], [0.0], [0.0]]},
            r"edges of feature 0 has shape \(2,\), expected 1",
        ),
        ("uniform", {"edges": [[0.0]]}, r"has edges for 1 features but bins"),
        ("quantile", {"bins": [4, 2, 1], "edges": [[2.0, 1.0, 3.0], [0.0], []]}, r"feature 0 are not sorted"),
        ("quantile", {"bins": "two"}, r"bins must be a list of integers"),
        ("quantile", {"n_symbols": 1}, r"settings are invalid"),
        ("vq", {"centroids": [[0.0, 0.0, 0.0]]}, r"centroids has shape \(1, 3\), expected 7x\*"),
        ("vq", {"scale": [1.0, 0.0, 1.0]}, r"scale holds a value <= 0"),
        ("vq", {"mean": [1.0, "x", 1.0]}, r"mean is not an array of numbers"),
        ("vq", {"radius": None}, r"radius must be a number >= 0 with an outlier symbol"),
        ("vq", {"outlier_quantile": 2.0}, r"settings are invalid"),
    ],
)
def test_damaged_state_is_a_model_error(kind: QuantizerKind, change: dict[str, Any], match: str) -> None:
    state = {**fitted_dict(kind), **change}
    with pytest.raises(ModelError, match=match):
        Quantizer.from_dict(state)


def test_missing_key_unsorted_edges_and_non_finite_centroids() -> None:
    state = fitted_dict("uniform")
    del state["clip_quantile"]
    with pytest.raises(ModelError, match=r"uniform quantizer lacks key 'clip_quantile'"):
        Quantizer.from_dict(state)
    state = UniformQuantizer(8).fit(data()[:, :1]).to_dict()
    state["edges"] = [state["edges"][0][::-1]]
    with pytest.raises(ModelError, match=r"edges of feature 0 are not sorted"):
        Quantizer.from_dict(state)
    state = fitted_dict("vq")
    state["centroids"][0][0] = float("inf")
    with pytest.raises(ModelError, match=r"centroids holds non-finite values"):
        Quantizer.from_dict(state)
    with pytest.raises(ModelError, match=r"unknown quantizer kind None"):
        Quantizer.from_dict({})


def test_unfitted_state_round_trips() -> None:
    for q in all_quantizers():
        again = Quantizer.from_dict(q.to_dict())
        assert not again.fitted
        assert again.to_dict() == q.to_dict()
