"""The pieces of the criterion that need no model: divergences, half-scan counts, options, results.

:mod:`sonarlab.criterion` builds the bottom model and eps per scan on them and re-exports every
name here; the definitions (divergences, half-scans, statuses, the bootstrap) are in its docstring.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, Final, Literal, get_args

import numpy as np
import numpy.typing as npt

from sonarlab._version import __version__
from sonarlab.errors import ConfigError

__all__ = [
    "DIVERGENCES",
    "MAX_BOOTSTRAP",
    "STATUSES",
    "CountEvaluation",
    "CriterionOptions",
    "Divergence",
    "Provenance",
    "ScanRef",
    "ScanResult",
    "Status",
    "divergence",
    "empirical_distribution",
    "half_counts",
    "kl_divergence",
]

Divergence = Literal["kl", "symmetric_kl", "js", "hellinger", "chi2"]
"""Divergences of a half-scan distribution from ``p1`` (see :mod:`sonarlab.criterion`)."""
Status = Literal["ok", "incomplete", "few_pings_pos", "few_pings_neg", "few_pings_both"]
"""Outcome of one scan's evaluation (see :mod:`sonarlab.criterion`)."""
DIVERGENCES: Final[tuple[Divergence, ...]] = get_args(Divergence)
STATUSES: Final[tuple[Status, ...]] = get_args(Status)

MAX_BOOTSTRAP: Final = 10_000
"""The most bootstrap replicates per scan: each draws two (replicates x L) count arrays, so the
bound keeps a scan's draw under 41 MB at the largest L (``--bootstrap 1000000000000`` asked for
58 TiB)."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


# -- divergences ------------------------------------------------------------------------------


def _xlogy_ratio(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a ln(a/b)`` elementwise with ``0 ln(0/b) = 0`` (and ``+inf`` where a > 0 = b)."""
    # a / b overflows to inf for a tiny b: the divergence is then inf, as it should be.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        term = a * np.log(a / b)
    return np.where(a > 0, term, 0.0)


def kl_divergence(v: npt.ArrayLike, p: npt.ArrayLike) -> FloatArray:
    """Kullback-Leibler divergence ``D(v||p) = sum_j v_j ln(v_j / p_j)`` over the last axis.

    Barat & Rendas eq. 5-6; ``0 ln 0 = 0``. ``v`` and ``p`` broadcast against each other.

    Args:
        v: Distribution(s) over ``L`` symbols (last axis), e.g. a half-scan histogram.
        p: Distribution(s) over the same symbols, > 0 wherever ``v`` is (else the result is inf).

    Returns:
        The divergence(s) in nats, shape of the broadcast without the last axis.
    """
    return divergence(v, p, "kl")


def divergence(v: npt.ArrayLike, p: npt.ArrayLike, kind: Divergence = "kl") -> FloatArray:
    """A divergence of ``v`` from ``p`` over the last axis (definitions in the module docstring).

    Args:
        v: Distribution(s) over ``L`` symbols (last axis).
        p: Distribution(s) over the same symbols; ``kl`` and ``chi2`` need ``p > 0`` where ``v > 0``,
            ``symmetric_kl`` needs both positive everywhere (else inf).
        kind: Which divergence.

    Returns:
        The divergence(s), shape of the broadcast without the last axis.

    Raises:
        ConfigError: ``kind`` is unknown.
    """
    vv = np.asarray(v, dtype=np.float64)
    pp = np.asarray(p, dtype=np.float64)
    shape = np.broadcast_shapes(vv.shape, pp.shape)
    vv, pp = np.broadcast_to(vv, shape), np.broadcast_to(pp, shape)
    if kind == "kl":
        out = _xlogy_ratio(vv, pp).sum(axis=-1)
    elif kind == "symmetric_kl":
        out = _xlogy_ratio(vv, pp).sum(axis=-1) + _xlogy_ratio(pp, vv).sum(axis=-1)
    elif kind == "js":
        m = 0.5 * (vv + pp)
        out = 0.5 * _xlogy_ratio(vv, m).sum(axis=-1) + 0.5 * _xlogy_ratio(pp, m).sum(axis=-1)
    elif kind == "hellinger":
        out = np.sqrt(np.maximum(0.5 * ((np.sqrt(vv) - np.sqrt(pp)) ** 2).sum(axis=-1), 0.0))
    elif kind == "chi2":
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = (vv - pp) ** 2 / pp
        out = np.where(vv == pp, 0.0, terms).sum(axis=-1)
    else:
        raise ConfigError(f"unknown divergence {kind!r}", hint=f"choose from {', '.join(DIVERGENCES)}")
    return np.asarray(out, dtype=np.float64)


def empirical_distribution(symbols: npt.ArrayLike, n_symbols: int) -> FloatArray:
    """The empirical distribution of a sequence of symbols (Barat & Rendas eq. 2).

    ``v(a_j) = (1/n) sum_i 1[x_i = a_j]``; all NaN for an empty sequence (no distribution).

    Args:
        symbols: Integer symbols in ``[0, n_symbols)``.
        n_symbols: ``L``.
    """
    s = np.asarray(symbols, dtype=np.int64).ravel()
    if s.size == 0:
        return np.full(n_symbols, np.nan)
    return np.bincount(s, minlength=n_symbols).astype(np.float64) / s.size


def half_counts(
    angle_rad: npt.ArrayLike,
    symbols: npt.ArrayLike,
    lengths: npt.ArrayLike,
    n_symbols: int,
    axis_margin_rad: float = 0.0,
) -> tuple[IntArray, IntArray]:
    """Symbol counts of the positive and negative half of each of K scans laid end to end.

    A ping is in the positive (starboard) half when ``angle_rad > axis_margin_rad``, in the
    negative (port) half when ``angle_rad < -axis_margin_rad``, else in neither (module docstring);
    its half's counts are the histogram of eq. 2 before normalizing. The one split of both
    evaluation paths (scan by scan and a chunk of scans at once).

    Args:
        angle_rad: float[n], the pings' angles in radians (scan convention), scan after scan.
        symbols: int[n], their symbols in ``[0, n_symbols)``.
        lengths: int[K], pings per scan (summing to n).
        n_symbols: ``L``.
        axis_margin_rad: ``CriterionOptions.axis_margin_rad`` (>= 0, radians).

    Returns:
        ``(c_pos, c_neg)``, int64[K, L] each.
    """
    a = np.asarray(angle_rad, dtype=np.float64)
    x = np.asarray(symbols, dtype=np.int64)
    n = np.asarray(lengths, dtype=np.int64)
    k = n.shape[0]
    m = axis_margin_rad
    half = np.where(a > m, 0, np.where(a < -m, 1, 2))  # positive, negative, on the axis
    row = np.repeat(np.arange(k, dtype=np.int64), n)
    counts = np.bincount((row * 3 + half) * n_symbols + x, minlength=k * 3 * n_symbols)
    counts = counts.reshape(k, 3, n_symbols).astype(np.int64, copy=False)
    return counts[:, 0], counts[:, 1]


# -- options and results ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CriterionOptions:
    """How scans are evaluated; saved with the model (the defaults are the paper's criterion).

    Attributes:
        divergence: Which divergence ``D`` to use in eq. 6 (the paper's is ``kl``).
        min_pings: Fewest pings a half-scan needs for a divergence (>= 1); fewer gives NaN.
        axis_margin_rad: Pings with ``|angle_rad| <= axis_margin_rad`` belong to neither half
            (>= 0, radians); at 0 only pings exactly on the axis are left out.
        pseudo_count: Added to every symbol count of a half-scan before normalizing,
            ``v = (c + b) / (n + L b)`` (>= 0). None: 0 (the paper's raw histogram), except 0.5
            for ``symmetric_kl``, which is infinite for a histogram with an empty symbol.
        bootstrap: Number of bootstrap replicates for the eps interval (0: none).
        seed: Seed of the bootstrap (per scan: ``default_rng([seed, scan.index])``).
        level: Coverage of the bootstrap interval, in (0, 1).
        adapt_rate: Exponential forgetting rate ``lambda`` of p1 in
            :meth:`BottomModel.evaluate_scans`, in [0, 1); 0 (default) means no adaptation.
    """

    divergence: Divergence = "kl"
    min_pings: int = 3
    axis_margin_rad: float = 0.0
    pseudo_count: float | None = None
    bootstrap: int = 0
    seed: int = 0
    level: float = 0.9
    adapt_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.divergence not in DIVERGENCES:
            choices = ", ".join(DIVERGENCES)
            raise ConfigError(
                f"CriterionOptions.divergence must be one of {choices}, got {self.divergence!r}"
            )
        _int_at_least(self.min_pings, 1, "min_pings")
        if not (math.isfinite(self.axis_margin_rad) and self.axis_margin_rad >= 0):
            raise ConfigError(
                f"CriterionOptions.axis_margin_rad must be >= 0 rad, got {self.axis_margin_rad!r}"
            )
        if self.pseudo_count is not None and not (
            math.isfinite(self.pseudo_count) and self.pseudo_count >= 0
        ):
            raise ConfigError(
                f"CriterionOptions.pseudo_count must be >= 0 or None, got {self.pseudo_count!r}"
            )
        _int_at_least(self.bootstrap, 0, "bootstrap")
        if self.bootstrap > MAX_BOOTSTRAP:
            raise ConfigError(
                f"CriterionOptions.bootstrap must be at most {MAX_BOOTSTRAP} replicates, "
                f"got {self.bootstrap!r}",
                hint="a few hundred to a few thousand replicates give a stable 90% interval",
            )
        _int_at_least(self.seed, 0, "seed")
        if not 0.0 < self.level < 1.0:
            raise ConfigError(f"CriterionOptions.level must lie in (0, 1), got {self.level!r}")
        if not 0.0 <= self.adapt_rate < 1.0:
            raise ConfigError(
                f"CriterionOptions.adapt_rate must lie in [0, 1), got {self.adapt_rate!r}",
                hint="0 turns adaptation off; small values such as 0.02 follow slow changes",
            )

    @property
    def effective_pseudo_count(self) -> float:
        """The pseudo-count actually added to the half-scan counts."""
        if self.pseudo_count is not None:
            return self.pseudo_count
        return 0.5 if self.divergence == "symmetric_kl" else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The options as a JSON-safe dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> CriterionOptions:
        """Options from :meth:`to_dict`'s output.

        Raises:
            ConfigError: a key is unknown or a value is out of range.
        """
        known = {f.name for f in fields(CriterionOptions)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown criterion option(s) {', '.join(map(repr, unknown))}")
        return CriterionOptions(**dict(data))


def _int_at_least(value: object, least: int, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigError(f"CriterionOptions.{name} must be an integer >= {least}, got {value!r}")


_REASONS: Final[dict[Status, str]] = {
    "ok": "eps computed on a complete scan",
    "incomplete": "eps computed, but the scan is not a whole sweep",
    "few_pings_pos": "the positive (starboard) half has too few pings for a histogram",
    "few_pings_neg": "the negative (port) half has too few pings for a histogram",
    "few_pings_both": "both halves have too few pings for a histogram",
}


@dataclass(frozen=True, slots=True)
class ScanResult:
    """The criterion for one scan.

    Attributes:
        scan_index: ``Scan.index``.
        t_start_ns: Time of the scan's first ping (ns since the Unix epoch).
        t_end_ns: Time of its last ping.
        n_pings: Pings in the scan (including those on the axis).
        n_pos: Pings in the positive (starboard) half.
        n_neg: Pings in the negative (port) half.
        d_pos: ``D(v+ || p1)`` (NaN when the half has too few pings).
        d_neg: ``D(v- || p1)`` (likewise).
        eps: ``d_pos - d_neg`` (eq. 6); > 0 means the pipe is to starboard. NaN unless ``status``
            is ``ok`` or ``incomplete``.
        status: See :data:`Status`.
        complete: ``Scan.complete``.
        eps_low: Lower bootstrap bound of eps (NaN without bootstrap or without eps).
        eps_high: Upper bootstrap bound.
    """

    scan_index: int
    t_start_ns: int
    t_end_ns: int
    n_pings: int
    n_pos: int
    n_neg: int
    d_pos: float
    d_neg: float
    eps: float
    status: Status
    complete: bool
    eps_low: float = math.nan
    eps_high: float = math.nan

    @property
    def reason(self) -> str:
        """The status in words."""
        return _REASONS[self.status]

    @property
    def side(self) -> Literal[-1, 0, 1] | None:
        """The pipe side eps indicates: +1 starboard, -1 port, 0 on the axis; None without eps."""
        if math.isnan(self.eps):
            return None
        return 1 if self.eps > 0 else (-1 if self.eps < 0 else 0)

    @property
    def sign_trusted(self) -> bool | None:
        """Whether the bootstrap interval excludes 0; None without a bootstrap interval."""
        if math.isnan(self.eps_low) or math.isnan(self.eps_high):
            return None
        return bool(self.eps_low > 0 or self.eps_high < 0)


@dataclass(frozen=True, slots=True, eq=False)
class CountEvaluation:
    """The criterion for K scans as columns (:meth:`BottomModel.evaluate_counts`).

    Each attribute is an array of K values, meaning what the :class:`ScanResult` field of the
    same name means: ``n_pos``, ``n_neg`` (int64), ``d_pos``, ``d_neg``, ``eps``, ``eps_low``,
    ``eps_high`` (float64), ``status`` (object array of :data:`Status` strings).
    """

    n_pos: IntArray
    n_neg: IntArray
    d_pos: FloatArray
    d_neg: FloatArray
    eps: FloatArray
    status: npt.NDArray[np.object_]
    eps_low: FloatArray
    eps_high: FloatArray


@dataclass(frozen=True, slots=True)
class ScanRef:
    """A scan used to fit a model.

    Attributes:
        index: ``Scan.index``.
        t_start_ns: ``Scan.t_start_ns`` (the scan's own span, also when pings were excluded).
        t_end_ns: ``Scan.t_end_ns``.
        n_pings: Training pings it gave (fewer than its pings when some were excluded).
    """

    index: int
    t_start_ns: int
    t_end_ns: int
    n_pings: int


@dataclass(frozen=True, slots=True)
class Provenance:
    """Where a bottom model comes from.

    Attributes:
        source_sha256: SHA-256 of the log it was fitted from (None when fitted from scans).
        source_path: That log's path as opened (information only: logs are known by hash).
        scans: The scans that contributed pings.
        n_pings: Training pings.
        exclusion: How pings were left out: ``none``, ``callable``, or the labels used.
        n_adaptations: Adaptive updates of p1 applied since fitting.
        fitted_with: sonarlab version that fitted the model.
        tuning: For a model chosen by :func:`sonarlab.tune`, the search behind it (JSON-safe:
            the space, the folds, every configuration's scores, the committee); None otherwise.
    """

    source_sha256: str | None
    source_path: str | None
    scans: tuple[ScanRef, ...]
    n_pings: int
    exclusion: str = "none"
    n_adaptations: int = 0
    fitted_with: str = __version__
    tuning: Mapping[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict."""
        return {
            "source_sha256": self.source_sha256,
            "source_path": self.source_path,
            "scans": [[s.index, s.t_start_ns, s.t_end_ns, s.n_pings] for s in self.scans],
            "scan_columns": ["index", "t_start_ns", "t_end_ns", "n_pings"],
            "n_pings": self.n_pings,
            "exclusion": self.exclusion,
            "n_adaptations": self.n_adaptations,
            "fitted_with": self.fitted_with,
            "tuning": None if self.tuning is None else dict(self.tuning),
        }
