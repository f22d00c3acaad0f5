"""Quantizers: feature vectors to one of ``L`` symbols, the alphabet of Barat & Rendas' eq. 2.

The criterion compares *histograms of symbols* (the empirical distribution of eq. 2), so each
ping's feature vector must become one symbol ``a_j``, ``j = 0 .. L-1``. Three quantizers share one
surface (``fit(X) -> self``, ``transform(X) -> symbols``, ``to_dict()`` / ``Quantizer.from_dict``):

- :class:`UniformQuantizer`: equal-width bins between robust bounds fitted on the training data
  (the ``clip_quantile`` and ``1 - clip_quantile`` quantiles); values outside fall in the end bins.
- :class:`QuantileQuantizer`: bins holding equal shares of the training data.
- :class:`VectorQuantizer` (the default): a k-means codebook on standardized features (zero
  mean, unit standard deviation as fitted), k-means++ initialization, Lloyd iterations, the best
  of ``n_init`` runs; random only through ``numpy.random.default_rng(seed)``. By default its last
  symbol is an *outlier* symbol for vectors far from every centroid (see the class).

Scalar bins on several features (uniform and quantile) are **product bins**: feature ``f`` gets
``bins[f]`` bins of its own, and the symbol is the mixed-radix number of the bin digits (the last
feature varies fastest), so ``L = prod(bins)``. Without explicit ``bins`` the prime factors of
``L`` are dealt to the features in turn, largest first: 16 symbols over 1, 2, 3 or 4 features
give ``(16,)``, ``(4, 4)``, ``(4, 2, 2)``, ``(2, 2, 2, 2)``, and the default 8 over 3 features
``(2, 2, 2)``; a feature dealt no factor gets one bin (it is ignored). Give ``bins`` to quantize
on chosen features only, e.g. ``bins=(16, 1, 1)``.

Every quantizer is deterministic: the same fitted state and input give the same symbols (ties
go to the lower bin or the lower centroid index), and the same data and seed give the same
fitted state. The fitted state is saved with the bottom model as JSON (floats round-trip
exactly), so a loaded model gives identical symbols.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar, Final, Literal, Self, get_args

import numpy as np
import numpy.typing as npt

from sonarlab.errors import ConfigError, ModelError

__all__ = [
    "MAX_SYMBOLS",
    "QUANTIZER_KINDS",
    "QuantileQuantizer",
    "Quantizer",
    "QuantizerKind",
    "UniformQuantizer",
    "VectorQuantizer",
    "make_quantizer",
    "product_bins",
]

QuantizerKind = Literal["uniform", "quantile", "vq"]
"""Quantizer families: uniform product bins, quantile product bins, k-means vector quantizer."""
QUANTIZER_KINDS: Final[tuple[QuantizerKind, ...]] = get_args(QuantizerKind)
DEFAULT_KIND: Final[QuantizerKind] = "vq"
DEFAULT_SYMBOLS: Final = 8
"""Default ``L``, chosen by measurement (``docs/criterion.md``)."""
DEFAULT_OUTLIER_QUANTILE: Final = 0.995
"""Default outlier quantile of :class:`VectorQuantizer`, chosen by measurement."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def product_bins(n_symbols: int, n_features: int) -> tuple[int, ...]:
    """Bins per feature for ``n_symbols`` product bins over ``n_features`` features.

    The prime factors of ``n_symbols``, largest first, are dealt to the features in turn; the
    product of the result is ``n_symbols``.

    Example:
        >>> product_bins(16, 3)
        (4, 2, 2)
    """
    factors: list[int] = []
    rest, p = n_symbols, 2
    while p * p <= rest:
        while rest % p == 0:
            factors.append(p)
            rest //= p
        p += 1
    if rest > 1:
        factors.append(rest)
    bins = [1] * n_features
    for i, factor in enumerate(sorted(factors, reverse=True)):
        bins[i % n_features] *= factor
    return tuple(bins)


MAX_SYMBOLS: Final = 256
"""The most symbols L a quantizer makes: a half-scan of some tens of pings cannot fill more, and
a codebook's fit and every histogram grow with L (``--symbols 1000000`` asked for 4.5 GiB)."""


def _check_symbols(n_symbols: object) -> int:
    if isinstance(n_symbols, bool) or not isinstance(n_symbols, int) or not 2 <= n_symbols <= MAX_SYMBOLS:
        raise ConfigError(
            f"n_symbols must be an integer from 2 to {MAX_SYMBOLS}, got {n_symbols!r}",
            hint="the default is 8",
        )
    return n_symbols


def _as_matrix(x: npt.ArrayLike, n_features: int | None, what: str) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2:
        raise ModelError(
            f"{what} needs a 2-D array of feature vectors (n_pings, n_features), got shape {arr.shape}",
            hint="pass the output of sonarlab.features.compute_features",
        )
    if n_features is not None and arr.shape[1] != n_features:
        raise ModelError(
            f"{what} got {arr.shape[1]} features per ping, but the quantizer was fitted on {n_features}",
            hint="compute the features with the same FeatureSpec as the model",
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        row, col = (int(v) for v in np.argwhere(bad)[0])
        raise ModelError(
            f"{what} got {int(bad.sum())} non-finite feature value(s), the first at row {row}, column {col}",
            hint="features from compute_features are never NaN: check where this matrix came from",
        )
    return arr


class Quantizer(ABC):
    """Maps feature vectors (rows of an ``(n, F)`` array) to symbols in ``[0, n_symbols)``."""

    kind: ClassVar[QuantizerKind]
    n_symbols: int

    @property
    @abstractmethod
    def n_features(self) -> int | None:
        """Number of features it was fitted on (None before fitting)."""

    @property
    def fitted(self) -> bool:
        """Whether :meth:`fit` has been called (or the state loaded)."""
        return self.n_features is not None

    @abstractmethod
    def fit(self, x: npt.ArrayLike) -> Self:
        """Fit on training feature vectors ``x`` (``(n, F)``, n >= 1, finite); returns self.

        Raises:
            ModelError: ``x`` is not a finite 2-D array with at least one row.
        """

    @abstractmethod
    def _symbols(self, x: FloatArray) -> IntArray: ...

    def transform(self, x: npt.ArrayLike) -> IntArray:
        """Symbols of the rows of ``x``: int64 array of shape ``(n,)`` with values in ``[0, L)``.

        Raises:
            ModelError: not fitted, or ``x`` is not a finite ``(n, F)`` array with the fitted F.
        """
        if not self.fitted:
            raise ModelError(f"the {self.kind} quantizer is not fitted", hint="call fit(X) first")
        arr = _as_matrix(x, self.n_features, f"{type(self).__name__}.transform")
        return self._symbols(arr)

    def fit_transform(self, x: npt.ArrayLike) -> IntArray:
        """``fit(x)`` then ``transform(x)``."""
        return self.fit(x).transform(x)

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Settings and fitted state as a JSON-safe dict (``kind`` tells the class)."""

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> Quantizer:
        """Rebuild a quantizer from :meth:`to_dict`'s output.

        Raises:
            ModelError: the dict is not a valid quantizer state (unknown kind, missing key, wrong
                shapes or types); the message names what is wrong.
        """
        kind = data.get("kind") if isinstance(data, Mapping) else None
        if kind == "uniform":
            return UniformQuantizer._load(data)
        if kind == "quantile":
            return QuantileQuantizer._load(data)
        if kind == "vq":
            return VectorQuantizer._load(data)
        raise ModelError(f"unknown quantizer kind {kind!r}; known kinds are {', '.join(QUANTIZER_KINDS)}")


def _get(data: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise ModelError(f"{where} lacks key {key!r}")
    return data[key]


def _float_matrix(value: object, shape: tuple[int | None, ...], what: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ModelError(f"{what} is not an array of numbers") from err
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        want = "x".join("*" if s is None else str(s) for s in shape)
        raise ModelError(f"{what} has shape {arr.shape}, expected {want}")
    if not np.isfinite(arr).all():
        raise ModelError(f"{what} holds non-finite values")
    return arr


class _BinQuantizer(Quantizer):
    """Product bins: per-feature inner edges, symbol = mixed-radix number of the bin digits."""

    __slots__ = ("_bins_given", "_edges", "bins", "n_symbols")

    def __init__(self, n_symbols: int | None = None, bins: tuple[int, ...] | None = None) -> None:
        if bins is not None:
            bins = tuple(bins)
            if not bins or any(isinstance(b, bool) or not isinstance(b, int) or b < 1 for b in bins):
                raise ConfigError(f"bins must be positive integers, one per feature, got {bins!r}")
            total = math.prod(bins)
            if n_symbols is not None and total != n_symbols:
                raise ConfigError(
                    f"bins {bins!r} make {total} symbols, but n_symbols is {n_symbols}",
                    hint="give bins whose product is n_symbols, or leave n_symbols out",
                )
            n_symbols = total
        self.n_symbols = _check_symbols(DEFAULT_SYMBOLS if n_symbols is None else n_symbols)
        self._bins_given = bins is not None
        self.bins: tuple[int, ...] | None = bins
        self._edges: list[FloatArray] | None = None

    @property
    def n_features(self) -> int | None:
        """Number of features it was fitted on (None before fitting)."""
        return None if self._edges is None else len(self._edges)

    @property
    def edges(self) -> list[FloatArray] | None:
        """Fitted inner bin edges per feature (``bins[f] - 1`` values each), or None."""
        return None if self._edges is None else [e.copy() for e in self._edges]

    @abstractmethod
    def _fit_edges(self, column: FloatArray, n_bins: int) -> FloatArray: ...

    def fit(self, x: npt.ArrayLike) -> Self:
        """Fit the bin edges of every feature on ``x`` (see :meth:`Quantizer.fit`)."""
        arr = _as_matrix(x, None, f"{type(self).__name__}.fit")
        if arr.shape[0] == 0:
            raise ModelError(
                f"{type(self).__name__}.fit got no feature vectors", hint="fit on at least one ping"
            )
        n_features = arr.shape[1]
        if self.bins is None or not self._bins_given:
            self.bins = product_bins(self.n_symbols, n_features)
        elif len(self.bins) != n_features:
            raise ModelError(
                f"{type(self).__name__} has bins for {len(self.bins)} features, but X has {n_features}",
                hint="give one bin count per feature",
            )
        self._edges = [self._fit_edges(arr[:, f], b) for f, b in enumerate(self.bins)]
        return self

    def _symbols(self, x: FloatArray) -> IntArray:
        assert self._edges is not None
        assert self.bins is not None
        symbols = np.zeros(x.shape[0], np.int64)
        for f, (edges, n_bins) in enumerate(zip(self._edges, self.bins, strict=True)):
            digit = np.searchsorted(edges, x[:, f], side="right").astype(np.int64)
            symbols = symbols * n_bins + digit
        return symbols

    def _state(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "n_symbols": self.n_symbols,
            "bins": None if self.bins is None else list(self.bins),
            "bins_given": self._bins_given,
            "edges": None if self._edges is None else [e.tolist() for e in self._edges],
        }

    def _restore(self, data: Mapping[str, Any], where: str) -> None:
        edges = _get(data, "edges", where)
        if edges is None:
            return
        bins = self.bins
        if bins is None or not isinstance(edges, list) or len(edges) != len(bins):
            raise ModelError(
                f"{where} has edges for {len(edges) if isinstance(edges, list) else '?'} "
                f"features but bins {bins!r}"
            )
        loaded = []
        for f, (e, b) in enumerate(zip(edges, bins, strict=True)):
            arr = _float_matrix(e, (b - 1,), f"{where} edges of feature {f}")
            if np.any(np.diff(arr) < 0):
                raise ModelError(f"{where} edges of feature {f} are not sorted")
            loaded.append(arr)
        self._edges = loaded


class UniformQuantizer(_BinQuantizer):
    """Equal-width product bins between fitted robust bounds.

    Feature ``f``'s ``bins[f]`` bins split ``[lo, hi]`` evenly, with ``lo``/``hi`` the
    ``clip_quantile`` / ``1 - clip_quantile`` quantiles of its training values (``hi = lo + 1``
    when they coincide); values below ``lo`` or above ``hi`` fall in the end bins.

    Args:
        n_symbols: ``L``; default 8 (or the product of ``bins``).
        bins: Bins per feature; default :func:`product_bins` of ``L`` over the fitted features.
        clip_quantile: Share of the training data left out at each end when fixing the bounds,
            in [0, 0.5).
    """

    kind: ClassVar[QuantizerKind] = "uniform"
    __slots__ = ("clip_quantile",)

    def __init__(
        self,
        n_symbols: int | None = None,
        bins: tuple[int, ...] | None = None,
        *,
        clip_quantile: float = 0.005,
    ) -> None:
        super().__init__(n_symbols, bins)
        if not 0.0 <= clip_quantile < 0.5:
            raise ConfigError(f"clip_quantile must lie in [0, 0.5), got {clip_quantile!r}")
        self.clip_quantile = float(clip_quantile)

    def _fit_edges(self, column: FloatArray, n_bins: int) -> FloatArray:
        lo, hi = (float(v) for v in np.quantile(column, [self.clip_quantile, 1.0 - self.clip_quantile]))
        if not hi > lo:
            hi = lo + 1.0
        return lo + (hi - lo) * np.arange(1, n_bins, dtype=np.float64) / n_bins

    def to_dict(self) -> dict[str, Any]:
        """Settings and fitted edges, JSON-safe."""
        return {**self._state(), "clip_quantile": self.clip_quantile}

    @classmethod
    def _load(cls, data: Mapping[str, Any]) -> UniformQuantizer:
        where = "uniform quantizer"
        try:
            q = cls(
                int(_get(data, "n_symbols", where)),
                _bins_of(data, where),
                clip_quantile=float(_get(data, "clip_quantile", where)),
            )
        except (ConfigError, TypeError, ValueError) as err:
            raise ModelError(f"{where} settings are invalid: {err}") from err
        q._bins_given = bool(data.get("bins_given", True))
        q._restore(data, where)
        return q


class QuantileQuantizer(_BinQuantizer):
    """Product bins holding equal shares of the training data (marginal quantiles).

    Feature ``f``'s inner edges are its training quantiles ``j / bins[f]``, ``j = 1 .. bins[f]-1``.
    A value equal to an edge goes to the upper bin; tied training values (such as the fixed
    vector of pings without an echo) share one bin.

    Args:
        n_symbols: ``L``; default 8 (or the product of ``bins``).
        bins: Bins per feature; default :func:`product_bins` of ``L`` over the fitted features.
    """

    kind: ClassVar[QuantizerKind] = "quantile"
    __slots__ = ()

    def _fit_edges(self, column: FloatArray, n_bins: int) -> FloatArray:
        return np.quantile(column, np.arange(1, n_bins, dtype=np.float64) / n_bins)

    def to_dict(self) -> dict[str, Any]:
        """Settings and fitted edges, JSON-safe."""
        return self._state()

    @classmethod
    def _load(cls, data: Mapping[str, Any]) -> QuantileQuantizer:
        where = "quantile quantizer"
        try:
            q = cls(int(_get(data, "n_symbols", where)), _bins_of(data, where))
        except (ConfigError, TypeError, ValueError) as err:
            raise ModelError(f"{where} settings are invalid: {err}") from err
        q._bins_given = bool(data.get("bins_given", True))
        q._restore(data, where)
        return q


def _bins_of(data: Mapping[str, Any], where: str) -> tuple[int, ...] | None:
    bins = _get(data, "bins", where)
    if bins is None:
        return None
    if not isinstance(bins, list) or not all(isinstance(b, int) for b in bins):
        raise ModelError(f"{where} bins must be a list of integers, got {bins!r}")
    return tuple(bins)


class VectorQuantizer(Quantizer):
    """A k-means codebook of ``n_symbols`` centroids on standardized features.

    Fitting standardizes each feature (``(x - mean) / std``, a zero std counting as 1), then runs
    ``n_init`` k-means fits and keeps the one of least inertia. Each fit starts from k-means++
    (the first centroid a uniformly drawn vector, each next one drawn with probability
    proportional to the squared distance to the nearest chosen centroid) and runs Lloyd
    iterations until no assignment changes or ``max_iter``; a centroid left without vectors is
    moved to the vector farthest from its centroid. The symbol of a vector is the index of its
    nearest centroid (the lowest index on ties). Randomness comes only from
    ``numpy.random.default_rng(seed)``.

    With ``outlier_quantile = q`` the codebook has ``L - 1`` centroids and the last symbol,
    ``L - 1``, is the *outlier* symbol: a vector farther from its nearest centroid (standardized
    Euclidean distance) than the ``q`` quantile of the training vectors' distances gets it. The
    bottom distribution then gives that symbol a small probability (about ``1 - q``), so returns
    unlike the seabed, such as a pipe's, weigh heavily in D (see ``docs/criterion.md``).

    Args:
        n_symbols: ``L``, the number of symbols (default 8).
        seed: Seed of the generator used for the k-means++ draws.
        n_init: Number of k-means fits (>= 1).
        max_iter: Most Lloyd iterations per fit (>= 1).
        outlier_quantile: ``q`` in (0, 1) (default 0.995), or None for a plain k-means codebook
            of ``L`` centroids.
    """

    kind: ClassVar[QuantizerKind] = "vq"
    __slots__ = (
        "_centroids",
        "_mean",
        "_radius",
        "_scale",
        "max_iter",
        "n_init",
        "n_symbols",
        "outlier_quantile",
        "seed",
    )

    def __init__(
        self,
        n_symbols: int = DEFAULT_SYMBOLS,
        *,
        seed: int = 0,
        n_init: int = 3,
        max_iter: int = 100,
        outlier_quantile: float | None = DEFAULT_OUTLIER_QUANTILE,
    ) -> None:
        self.n_symbols = _check_symbols(n_symbols)
        if outlier_quantile is not None and not 0.0 < outlier_quantile < 1.0:
            raise ConfigError(
                f"outlier_quantile must lie in (0, 1) or be None, got {outlier_quantile!r}",
                hint="e.g. 0.99 gives the outlier symbol to vectors farther than 99% of the training set",
            )
        self.outlier_quantile = outlier_quantile
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
        if isinstance(n_init, bool) or not isinstance(n_init, int) or n_init < 1:
            raise ConfigError(f"n_init must be an integer >= 1, got {n_init!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
            raise ConfigError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        self.seed = seed
        self.n_init = n_init
        self.max_iter = max_iter
        self._mean: FloatArray | None = None
        self._scale: FloatArray | None = None
        self._centroids: FloatArray | None = None
        self._radius: float | None = None

    @property
    def n_features(self) -> int | None:
        """Number of features it was fitted on (None before fitting)."""
        return None if self._centroids is None else int(self._centroids.shape[1])

    @property
    def n_centroids(self) -> int:
        """Centroids of the codebook: ``L``, or ``L - 1`` with an outlier symbol."""
        return self.n_symbols - (self.outlier_quantile is not None)

    @property
    def centroids(self) -> FloatArray | None:
        """Fitted centroids in feature units (not standardized), shape ``(L, F)``, or None."""
        if self._centroids is None or self._mean is None or self._scale is None:
            return None
        return self._centroids * self._scale + self._mean

    def fit(self, x: npt.ArrayLike) -> Self:
        """Fit the codebook on ``x`` (see the class docstring and :meth:`Quantizer.fit`)."""
        arr = _as_matrix(x, None, "VectorQuantizer.fit")
        if arr.shape[0] == 0:
            raise ModelError("VectorQuantizer.fit got no feature vectors", hint="fit on at least one ping")
        mean = arr.mean(axis=0)
        std = arr.std(axis=0)
        scale = np.where(std > 0, std, 1.0)
        z = (arr - mean) / scale
        rng = np.random.default_rng(self.seed)
        best: tuple[float, FloatArray] | None = None
        for _ in range(self.n_init):
            centroids, inertia = _kmeans(z, self.n_centroids, rng, self.max_iter)
            if best is None or inertia < best[0]:
                best = (inertia, centroids)
        assert best is not None
        self._mean, self._scale, self._centroids = mean, scale, best[1]
        self._radius = None
        if self.outlier_quantile is not None:
            dist = np.sqrt(_nearest(z, best[1])[1])
            self._radius = float(np.quantile(dist, self.outlier_quantile))
        return self

    def _symbols(self, x: FloatArray) -> IntArray:
        assert self._mean is not None
        assert self._scale is not None
        assert self._centroids is not None
        idx, d2 = _nearest((x - self._mean) / self._scale, self._centroids)
        if self._radius is not None:
            idx = np.where(d2 > self._radius * self._radius, self.n_symbols - 1, idx)
        return idx

    def to_dict(self) -> dict[str, Any]:
        """Settings and codebook (standardization and standardized centroids), JSON-safe."""
        fitted = self._centroids is not None and self._mean is not None and self._scale is not None
        return {
            "kind": self.kind,
            "n_symbols": self.n_symbols,
            "seed": self.seed,
            "n_init": self.n_init,
            "max_iter": self.max_iter,
            "outlier_quantile": self.outlier_quantile,
            "radius": self._radius if fitted else None,
            "mean": self._mean.tolist() if fitted and self._mean is not None else None,
            "scale": self._scale.tolist() if fitted and self._scale is not None else None,
            "centroids": self._centroids.tolist() if fitted and self._centroids is not None else None,
        }

    @classmethod
    def _load(cls, data: Mapping[str, Any]) -> VectorQuantizer:
        where = "vq quantizer"
        try:
            q = cls(
                int(_get(data, "n_symbols", where)),
                seed=int(_get(data, "seed", where)),
                n_init=int(_get(data, "n_init", where)),
                max_iter=int(_get(data, "max_iter", where)),
                outlier_quantile=_optional_float(_get(data, "outlier_quantile", where)),
            )
        except (ConfigError, TypeError, ValueError) as err:
            raise ModelError(f"{where} settings are invalid: {err}") from err
        centroids = _get(data, "centroids", where)
        if centroids is None:
            return q
        c = _float_matrix(centroids, (q.n_centroids, None), f"{where} centroids")
        radius = _get(data, "radius", where)
        if q.outlier_quantile is not None:
            if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius >= 0:
                raise ModelError(
                    f"{where} radius must be a number >= 0 with an outlier symbol, got {radius!r}"
                )
            q._radius = float(radius)
        f = c.shape[1]
        mean = _float_matrix(_get(data, "mean", where), (f,), f"{where} mean")
        scale = _float_matrix(_get(data, "scale", where), (f,), f"{where} scale")
        if np.any(scale <= 0):
            raise ModelError(f"{where} scale holds a value <= 0")
        q._mean, q._scale, q._centroids = mean, scale, c
        return q


def _optional_float(value: object) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"expected a number or null, got {value!r}")
    return float(value)


def _nearest(z: FloatArray, centroids: FloatArray) -> tuple[IntArray, FloatArray]:
    """Index of the nearest centroid of each row, and the squared distance to it."""
    d2 = (
        np.einsum("ij,ij->i", z, z)[:, None]
        - 2.0 * (z @ centroids.T)
        + np.einsum("ij,ij->i", centroids, centroids)[None, :]
    )
    idx = np.argmin(d2, axis=1).astype(np.int64)
    return idx, np.maximum(d2[np.arange(z.shape[0]), idx], 0.0)


def _kmeans(z: FloatArray, k: int, rng: np.random.Generator, max_iter: int) -> tuple[FloatArray, float]:
    """One k-means++ initialization and Lloyd run; returns (centroids, inertia)."""
    n = z.shape[0]
    centroids = np.empty((k, z.shape[1]))
    centroids[0] = z[int(rng.integers(n))]
    closest = np.sum((z - centroids[0]) ** 2, axis=1)
    for j in range(1, k):  # loop over centroids, vectorized over the vectors
        total = float(closest.sum())
        pick = int(rng.choice(n, p=closest / total)) if total > 0 else int(rng.integers(n))
        centroids[j] = z[pick]
        closest = np.minimum(closest, np.sum((z - centroids[j]) ** 2, axis=1))
    labels = np.full(n, -1, np.int64)
    for _ in range(max_iter):
        new, dist = _nearest(z, centroids)
        counts = np.bincount(new, minlength=k)
        for empty in np.flatnonzero(counts == 0).tolist():  # loop over empty clusters only (rare)
            far = int(np.argmax(dist))
            new[far] = empty
            dist[far] = -1.0
        if np.array_equal(new, labels):
            break
        labels = new
        counts = np.bincount(labels, minlength=k)
        sums = np.stack(
            [np.bincount(labels, weights=z[:, f], minlength=k) for f in range(z.shape[1])], axis=1
        )
        filled = counts > 0
        centroids[filled] = sums[filled] / counts[filled, None]
    _, dist = _nearest(z, centroids)
    return centroids, float(dist.sum())


def make_quantizer(
    kind: QuantizerKind = DEFAULT_KIND, n_symbols: int = DEFAULT_SYMBOLS, *, seed: int = 0
) -> Quantizer:
    """A new, unfitted quantizer of ``kind`` with ``n_symbols`` symbols.

    Raises:
        ConfigError: ``kind`` is unknown or ``n_symbols`` < 2.
    """
    if kind == "uniform":
        return UniformQuantizer(n_symbols)
    if kind == "quantile":
        return QuantileQuantizer(n_symbols)
    if kind == "vq":
        return VectorQuantizer(n_symbols, seed=seed)
    raise ConfigError(f"unknown quantizer kind {kind!r}", hint=f"choose from {', '.join(QUANTIZER_KINDS)}")
