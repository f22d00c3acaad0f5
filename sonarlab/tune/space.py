"""The search space of :func:`sonarlab.tune`: configurations of the criterion and how they are drawn."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from sonarlab.divergences import DIVERGENCES, Divergence
from sonarlab.errors import ConfigError
from sonarlab.features import DEFAULT_FEATURES, FEATURE_NAMES, FeatureName, FeatureSpec
from sonarlab.quantize import DEFAULT_KIND, DEFAULT_SYMBOLS, QUANTIZER_KINDS, QuantizerKind, product_bins

__all__ = [
    "AUTO_HALF_ANGLE_FRACTIONS",
    "DEFAULT_CONFIGURATION",
    "DEFAULT_FEATURE_ORDER",
    "DEFAULT_SYMBOL_CHOICES",
    "Configuration",
    "Group",
    "SearchSpace",
    "sample",
]

DEFAULT_SYMBOL_CHOICES: Final[tuple[int, ...]] = (4, 8, 16, 32)
AUTO_HALF_ANGLE_FRACTIONS: Final[tuple[float, ...]] = (0.75, 0.5)
"""Besides the whole sector, the automatic half-angles: these fractions of the logs' sector."""


def _half_angle_text(deg: float | None) -> str:
    return "full" if deg is None else f"±{deg:g}°"


@dataclass(frozen=True, slots=True)
class Configuration:
    """One criterion configuration of the search.

    Attributes:
        features: The feature set (one to seven of :data:`sonarlab.features.FEATURE_NAMES`).
        quantizer: ``uniform``, ``quantile`` or ``vq``.
        n_symbols: ``L``.
        divergence: D in eps.
        half_angle_deg: Half-width of the sector the scans keep, degrees in (0, 180]; None: the
            whole sector as logged (no crop).
    """

    features: tuple[FeatureName, ...]
    quantizer: QuantizerKind = DEFAULT_KIND
    n_symbols: int = DEFAULT_SYMBOLS
    divergence: Divergence = "kl"
    half_angle_deg: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "features", tuple(self.features))
        FeatureSpec(names=self.features)  # raises ConfigError naming a bad feature
        if self.quantizer not in QUANTIZER_KINDS:
            raise ConfigError(
                f"unknown quantizer {self.quantizer!r}", hint=f"choose from {', '.join(QUANTIZER_KINDS)}"
            )
        if isinstance(self.n_symbols, bool) or not isinstance(self.n_symbols, int) or self.n_symbols < 2:
            raise ConfigError(f"L (n_symbols) must be an integer >= 2, got {self.n_symbols!r}")
        if self.divergence not in DIVERGENCES:
            raise ConfigError(
                f"unknown divergence {self.divergence!r}", hint=f"choose from {', '.join(DIVERGENCES)}"
            )
        if self.half_angle_deg is not None:
            h = float(self.half_angle_deg)
            if not (math.isfinite(h) and 0.0 < h <= 180.0):
                raise ConfigError(f"a half-angle must lie in (0, 180] degrees, got {self.half_angle_deg!r}")
            object.__setattr__(self, "half_angle_deg", h)

    @property
    def is_default(self) -> bool:
        """Whether this is sonarlab's default configuration (the features in any order)."""
        d = DEFAULT_CONFIGURATION
        return set(self.features) == set(d.features) and (
            self.quantizer,
            self.n_symbols,
            self.divergence,
            self.half_angle_deg,
        ) == (d.quantizer, d.n_symbols, d.divergence, d.half_angle_deg)

    @property
    def name(self) -> str:
        """One line, e.g. ``ewidth+decay+kurtosis vq L=8 kl full``."""
        return (
            f"{'+'.join(self.features)} {self.quantizer} L={self.n_symbols} {self.divergence} "
            f"{_half_angle_text(self.half_angle_deg)}"
        )

    @property
    def half_angle_rad(self) -> float | None:
        """The half-angle in radians (None: no crop)."""
        return None if self.half_angle_deg is None else math.radians(self.half_angle_deg)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict."""
        return {
            "features": list(self.features),
            "quantizer": self.quantizer,
            "n_symbols": self.n_symbols,
            "divergence": self.divergence,
            "half_angle_deg": self.half_angle_deg,
        }

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> Configuration:
        """From :meth:`to_dict`'s output.

        Raises:
            ConfigError: a key is missing or a value is invalid.
        """
        try:
            return Configuration(
                tuple(data["features"]),
                data["quantizer"],
                int(data["n_symbols"]),
                data["divergence"],
                None if data["half_angle_deg"] is None else float(data["half_angle_deg"]),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"bad configuration {dict(data)!r}: {err}") from err


DEFAULT_CONFIGURATION: Final = Configuration(DEFAULT_FEATURES)
"""sonarlab's defaults: ``ewidth``, ``decay``, ``kurtosis``; k-means codebook; L = 8; kl; no crop."""
DEFAULT_FEATURE_ORDER: Final[tuple[FeatureName, ...]] = (
    *DEFAULT_FEATURES,
    *(f for f in FEATURE_NAMES if f not in DEFAULT_FEATURES),
)
"""The seven features, sonarlab's default ones first: the order feature sets are named in."""

Group = tuple[tuple[FeatureName, ...], QuantizerKind, int, float | None]


@dataclass(frozen=True, slots=True)
class SearchSpace:
    """The configurations :func:`tune` may try.

    Attributes:
        features: Features the sets are drawn from, in the order sets name them (default: all
            seven, sonarlab's default features first).
        min_features: Fewest features in a set (>= 1).
        max_features: Most features in a set (>= min_features).
        quantizers: Quantizer kinds.
        symbols: Values of ``L``.
        divergences: Divergences.
        half_angles_deg: Half-angles in degrees, None meaning the whole sector; None (the
            default): automatic, the whole sector and 3/4 and 1/2 of the logs' sector (the
            99.5th percentile of the pings' ``|angle_rad|``), to 0.1 degree.

    Product-bin quantizers (``uniform``, ``quantile``) give a feature one bin when ``L`` has too
    few prime factors for the set (``L = 4`` over three features: bins 2, 2, 1), which ignores
    it: such configurations repeat a smaller set and are left out of the space.
    """

    features: tuple[FeatureName, ...] = DEFAULT_FEATURE_ORDER
    min_features: int = 1
    max_features: int = 3
    quantizers: tuple[QuantizerKind, ...] = QUANTIZER_KINDS
    symbols: tuple[int, ...] = DEFAULT_SYMBOL_CHOICES
    divergences: tuple[Divergence, ...] = DIVERGENCES
    half_angles_deg: tuple[float | None, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("features", "quantizers", "symbols", "divergences"):
            values = tuple(dict.fromkeys(getattr(self, name)))  # unique, in the order given
            if not values:
                raise ConfigError(f"the search space has no {name}", hint="give at least one")
            object.__setattr__(self, name, values)
        for f in self.features:
            if f not in FEATURE_NAMES:
                raise ConfigError(f"unknown feature {f!r}", hint=f"choose from {', '.join(FEATURE_NAMES)}")
        if not 1 <= self.min_features <= self.max_features:
            raise ConfigError(
                f"feature sets need 1 <= min_features <= max_features, got {self.min_features}, "
                f"{self.max_features}"
            )
        if self.min_features > len(self.features):
            raise ConfigError(
                f"min_features is {self.min_features} but only {len(self.features)} features are offered"
            )
        for q in self.quantizers:
            Configuration(DEFAULT_FEATURES, quantizer=q)
        for n in self.symbols:
            Configuration(DEFAULT_FEATURES, n_symbols=n)
        for d in self.divergences:
            Configuration(DEFAULT_FEATURES, divergence=d)
        if self.half_angles_deg is not None:
            angles = tuple(dict.fromkeys(None if h is None else float(h) for h in self.half_angles_deg))
            if not angles:
                raise ConfigError("the search space has no half-angles", hint="give at least one, or None")
            for h in angles:
                Configuration(DEFAULT_FEATURES, half_angle_deg=h)
            object.__setattr__(self, "half_angles_deg", angles)

    def feature_sets(self) -> list[tuple[FeatureName, ...]]:
        """Every feature set of the space, smaller sets first."""
        top = min(self.max_features, len(self.features))
        return [
            combo
            for k in range(self.min_features, top + 1)
            for combo in itertools.combinations(self.features, k)
        ]

    def groups(self) -> list[Group]:
        """Every (feature set, quantizer, L, half-angle) of the space (half-angles resolved)."""
        if self.half_angles_deg is None:
            raise ConfigError("the half-angles of the space are not resolved yet (automatic)")
        out: list[Group] = []
        for fs in self.feature_sets():
            for q in self.quantizers:
                for n in self.symbols:
                    if q != "vq" and min(product_bins(n, len(fs))) < 2:
                        continue  # a feature with one bin is ignored: a smaller set's duplicate
                    out.extend((fs, q, n, h) for h in self.half_angles_deg)
        return out

    def size(self) -> int:
        """Number of configurations in the space (half-angles resolved)."""
        return len(self.groups()) * len(self.divergences)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict."""
        return {
            "features": list(self.features),
            "min_features": self.min_features,
            "max_features": self.max_features,
            "quantizers": list(self.quantizers),
            "symbols": list(self.symbols),
            "divergences": list(self.divergences),
            "half_angles_deg": None if self.half_angles_deg is None else list(self.half_angles_deg),
        }

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> SearchSpace:
        """From :meth:`to_dict`'s output."""
        angles = data.get("half_angles_deg")
        return SearchSpace(
            features=tuple(data["features"]),
            min_features=int(data["min_features"]),
            max_features=int(data["max_features"]),
            quantizers=tuple(data["quantizers"]),
            symbols=tuple(int(n) for n in data["symbols"]),
            divergences=tuple(data["divergences"]),
            half_angles_deg=None if angles is None else tuple(angles),
        )


def sample(space: SearchSpace, budget: int, seed: int) -> list[Configuration]:
    """The configurations to score: all of the space if it fits the budget, else a seeded draw.

    Groups (feature set, quantizer, L, half-angle) are drawn uniformly without replacement, the
    default configuration's group always among them, and every divergence of a drawn group is
    scored (they cost almost nothing once its counts are known).
    """
    groups = space.groups()
    divs = space.divergences
    first = next(
        (i for i, g in enumerate(groups) if Configuration(*g[:3], half_angle_deg=g[3]).is_default), None
    )
    if len(groups) * len(divs) <= budget:
        chosen = list(range(len(groups)))
    else:
        n_groups = max(1, budget // len(divs))
        rng = np.random.default_rng(seed)
        forced = [] if first is None else [first]
        rest = np.array([i for i in range(len(groups)) if i != first], dtype=np.int64)
        drawn = rng.choice(rest, size=min(n_groups - len(forced), rest.size), replace=False)
        chosen = sorted([*forced, *(int(i) for i in drawn)])
    configs = [
        Configuration(*groups[i][:3], divergence=d, half_angle_deg=groups[i][3]) for i in chosen for d in divs
    ]
    return configs[:budget]
