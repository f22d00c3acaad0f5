"""The tracking criterion of Barat & Rendas: symbol histograms, divergences, eps per scan.

For scan ``k`` the pings at positive angles (starboard, ``angle_rad > 0``) and at negative angles
(port) give two empirical symbol distributions ``v+`` and ``v-`` (eq. 2), and the error signal is
(eq. 6)::

    eps_k = D(v+ || p1) - D(v- || p1),    D(v || p) = sum_j v_j ln(v_j / p_j),  0 ln 0 = 0,

with ``p1`` the symbol distribution of sea-bottom returns, learned beforehand (:class:`BottomModel`).
``eps > 0`` means the pipe is to the right of the sonar axis: the half-scan holding more pipe
returns is farther from the bottom distribution, because ``D(w p1 + (1 - w) p2 || p1)`` decreases
strictly with the bottom share ``w`` (Section III.C).

Half-scans. A ping belongs to the positive half when ``angle_rad > axis_margin_rad`` and to the
negative half when ``angle_rad < -axis_margin_rad`` (``CriterionOptions.axis_margin_rad``, default 0:
pings exactly on the axis belong to neither). A half with fewer than ``min_pings`` pings (default
3) gives no divergence: ``eps`` is NaN and :attr:`ScanResult.status` says why, never a made-up
number.

Status vocabulary (:data:`Status`):

=================  =========================================================================
``ok``             eps computed on a complete scan
``incomplete``     eps computed, but the scan is not a whole sweep (``Scan.complete`` False):
                   its halves may cover the sector unevenly
``few_pings_pos``  NaN: the positive half has fewer than ``min_pings`` pings
``few_pings_neg``  NaN: the negative half has fewer than ``min_pings`` pings
``few_pings_both`` NaN: both halves have fewer than ``min_pings`` pings
=================  =========================================================================

``eps`` is finite exactly when the status is ``ok`` or ``incomplete``.

Divergences (:data:`Divergence`), all over distributions ``v`` (a half-scan) and ``p`` (``p1``):

- ``kl``: ``sum v ln(v/p)`` (the paper's);
- ``symmetric_kl``: ``D(v||p) + D(p||v)`` (Jeffreys). It is infinite when ``v`` has an empty symbol,
  so with it the half-scan histograms get a pseudo-count (see ``CriterionOptions.pseudo_count``);
- ``js``: Jensen-Shannon, ``D(v||m)/2 + D(p||m)/2`` with ``m = (v + p)/2``, in ``[0, ln 2]``;
- ``hellinger``: ``sqrt(sum (sqrt v - sqrt p)^2 / 2)``, in ``[0, 1]``;
- ``chi2``: Pearson's ``sum (v - p)^2 / p``.

All are >= 0, zero exactly when ``v = p``, and convex in ``v``, hence (like KL) decrease along the
mixture line towards ``p1``; ``js`` and ``hellinger`` are symmetric.

Bootstrap. With ``bootstrap = B > 0`` each half's symbol counts are resampled ``B`` times
(multinomial with the observed frequencies: the pings of the half drawn with replacement), and
``eps_low``/``eps_high`` are the ``(1 - level)/2`` and ``(1 + level)/2`` quantiles of the
replicated eps (a percentile interval, default level 0.9). When it holds 0, the sign of eps is
not to be trusted. Scan ``k`` draws from ``numpy.random.default_rng([seed, k])``, so its interval
does not depend on which other scans are evaluated.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from sonarlab._version import __version__
from sonarlab.angles import wrap
from sonarlab.divergences import (
    DIVERGENCES,
    STATUSES,
    CountEvaluation,
    CriterionOptions,
    Divergence,
    Provenance,
    ScanRef,
    ScanResult,
    Status,
    divergence,
    empirical_distribution,
    half_counts,
    kl_divergence,
)
from sonarlab.errors import ConfigError, ModelError
from sonarlab.features import FeatureSpec, compute_features
from sonarlab.io.base import Log
from sonarlab.quantize import DEFAULT_KIND, DEFAULT_SYMBOLS, Quantizer, QuantizerKind, make_quantizer
from sonarlab.scans import assemble_scans
from sonarlab.types import PingBatch, Scan

__all__ = [
    "DIVERGENCES",
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "STATUSES",
    "BottomModel",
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

MODEL_FORMAT: Final = "sonarlab.bottom-model"
MODEL_FORMAT_VERSION: Final = 1
"""Version of the model file layout this sonarlab writes; it reads versions 1 .. this."""
DEFAULT_ALPHA: Final = 0.5
DEFAULT_LABEL_MARGIN_RAD: Final = math.radians(10.0)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
ExcludeRule = Callable[[Scan], npt.ArrayLike]
"""``exclude(scan)`` gives a boolean mask over the scan's pings: True leaves the ping out."""

_REFIT_HINT: Final = "re-create it with BottomModel.fit(...).save(path)"
_SUM_TOLERANCE: Final = 1e-9
_STATUS_CODE: Final[dict[Status, int]] = {status: code for code, status in enumerate(STATUSES)}
_STATUS_ARRAY: Final = np.array(STATUSES, dtype=object)


# -- the model --------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class BottomModel:
    """The learned sea-bottom symbol distribution ``p1`` with the features and quantizer behind it.

    Fit with :meth:`fit` (seabed-only scans) or :meth:`fit_from_labelled` (scans with a marked pipe
    angle), evaluate with :meth:`evaluate_scan` / :meth:`evaluate_scans`, keep with :meth:`save`
    and :meth:`load`.

    Attributes:
        features: Feature settings, with the blanking fixed at fitting.
        quantizer: The fitted quantizer (do not refit it: the model would no longer match p1).
        p1: float64[L], the smoothed bottom distribution, > 0 everywhere, summing to 1.
        counts: int64[L], symbol counts of the training pings.
        alpha: Additive (Dirichlet) smoothing: ``p1 = (counts + alpha) / (N + L alpha)``.
        options: Default evaluation options.
        provenance: Where the model comes from.
    """

    features: FeatureSpec
    quantizer: Quantizer
    p1: FloatArray
    counts: IntArray
    alpha: float
    options: CriterionOptions = field(default_factory=CriterionOptions)
    provenance: Provenance = field(default_factory=lambda: Provenance(None, None, (), 0))

    def __post_init__(self) -> None:
        p1 = np.array(self.p1, dtype=np.float64)
        counts = np.array(self.counts, dtype=np.int64)
        p1.setflags(write=False)
        counts.setflags(write=False)
        object.__setattr__(self, "p1", p1)
        object.__setattr__(self, "counts", counts)
        problem = _distribution_problem(p1, self.quantizer.n_symbols, "p1")
        if problem is None and counts.shape != p1.shape:
            problem = f"counts has {counts.size} values for {p1.size} symbols"
        if problem is None and not self.quantizer.fitted:
            problem = "the quantizer is not fitted"
        if problem is None and self.quantizer.n_features != len(self.features.names):
            problem = (
                f"the quantizer was fitted on {self.quantizer.n_features} features, "
                f"the feature spec names {len(self.features.names)}"
            )
        if problem is None and not self.features.resolved:
            problem = "the feature spec's blanking is not fixed"
        if problem is not None:
            raise ModelError(f"inconsistent bottom model: {problem}")

    @property
    def n_symbols(self) -> int:
        """``L``, the size of the symbol alphabet."""
        return self.quantizer.n_symbols

    # -- fitting ------------------------------------------------------------------------------

    @classmethod
    def fit(
        cls,
        scans: Iterable[Scan] | Log,
        *,
        features: FeatureSpec | None = None,
        quantizer: Quantizer | QuantizerKind = DEFAULT_KIND,
        n_symbols: int = DEFAULT_SYMBOLS,
        seed: int = 0,
        alpha: float = DEFAULT_ALPHA,
        exclude: ExcludeRule | None = None,
        options: CriterionOptions | None = None,
        half_angle_rad: float | None = None,
    ) -> BottomModel:
        """Learn ``p1`` from scans that show only seabed (the paper's "learned beforehand").

        The features of the training pings are computed (the blanking, if open, is estimated
        from them and fixed in the model), the quantizer is fitted on them, and
        ``p1 = (counts + alpha) / (N + L alpha)`` from the symbol counts: additive (Dirichlet)
        smoothing, so that every symbol has ``p1 > 0`` and D stays finite. The default
        ``alpha = 0.5`` is the Krichevsky-Trofimov (Jeffreys prior) estimator.

        Args:
            scans: Scans holding only seabed, or a :class:`~sonarlab.io.base.Log` (its scans are
                assembled with ``assemble_scans(log.pings(), half_angle_rad)`` and its SHA-256
                recorded). Consumed once.
            features: Feature settings; None: ``FeatureSpec()``, the measured defaults.
            quantizer: A quantizer to fit (a copy is fitted; the argument is left as it is) or
                a kind for :func:`~sonarlab.quantize.make_quantizer` with ``n_symbols`` and ``seed``.
            n_symbols: ``L`` when ``quantizer`` is a kind.
            seed: Seed of the quantizer when ``quantizer`` is a kind.
            alpha: Additive smoothing of p1 (> 0).
            exclude: ``exclude(scan)``: boolean mask of pings to leave out (True = leave out),
                e.g. pings near a pipe; None keeps every ping.
            options: Evaluation options saved with the model; None: ``CriterionOptions()``.
            half_angle_rad: Sector half-width for assembling a Log's scans (see
                :func:`~sonarlab.scans.assemble_scans`).

        Returns:
            The fitted model.

        Raises:
            ConfigError: an option is out of range, or ``exclude`` returns a mask of the wrong shape.
            ModelError: no training pings are left.
        """
        return cls._fit(
            scans,
            features=features,
            quantizer=quantizer,
            n_symbols=n_symbols,
            seed=seed,
            alpha=alpha,
            exclude=exclude,
            exclusion="none" if exclude is None else "callable",
            options=options,
            half_angle_rad=half_angle_rad,
        )

    @classmethod
    def fit_from_labelled(
        cls,
        scans: Iterable[Scan] | Log,
        pipe_angle_rad: Mapping[int, float | None],
        *,
        margin_rad: float = DEFAULT_LABEL_MARGIN_RAD,
        features: FeatureSpec | None = None,
        quantizer: Quantizer | QuantizerKind = DEFAULT_KIND,
        n_symbols: int = DEFAULT_SYMBOLS,
        seed: int = 0,
        alpha: float = DEFAULT_ALPHA,
        options: CriterionOptions | None = None,
        half_angle_rad: float | None = None,
    ) -> BottomModel:
        """Learn ``p1`` from scans with a marked pipe, using only pings far from the pipe.

        A scan whose index maps to an angle keeps the pings with
        ``|wrap(angle_rad - pipe_angle)| > margin_rad``; one that maps to None (marked as holding
        no pipe) keeps all its pings; unlabelled scans are left out.

        Args:
            scans: As for :meth:`fit`.
            pipe_angle_rad: Scan index -> angle of the pipe's centre in radians (scan convention),
                or None for "no pipe in this scan".
            margin_rad: Half-width of the angular band left out around the pipe (> 0, radians;
                default 10 degrees: a 0.2 m pipe at 2 m subtends about 6 degrees).
            features: As for :meth:`fit`.
            quantizer: As for :meth:`fit`.
            n_symbols: As for :meth:`fit`.
            seed: As for :meth:`fit`.
            alpha: As for :meth:`fit`.
            options: As for :meth:`fit`.
            half_angle_rad: As for :meth:`fit`.

        Raises:
            ConfigError: ``margin_rad`` is not > 0, or a label is not a finite angle.
            ModelError: no training pings are left.
        """
        if not (math.isfinite(margin_rad) and margin_rad > 0):
            raise ConfigError(f"margin_rad must be a positive angle in radians, got {margin_rad!r}")
        labels = dict(pipe_angle_rad)
        for index, angle in labels.items():
            if angle is not None and not math.isfinite(angle):
                raise ConfigError(f"pipe angle of scan {index} is {angle!r}, not a finite angle in radians")

        def exclude(scan: Scan) -> BoolArray:
            if scan.index not in labels:
                return np.ones(scan.n_pings, bool)
            angle = labels[scan.index]
            if angle is None:
                return np.zeros(scan.n_pings, bool)
            return np.asarray(np.abs(wrap(scan.pings.angle_rad - angle)) <= margin_rad)

        return cls._fit(
            scans,
            features=features,
            quantizer=quantizer,
            n_symbols=n_symbols,
            seed=seed,
            alpha=alpha,
            exclude=exclude,
            exclusion=f"labels: {len(labels)} labelled scans, margin_rad={margin_rad!r}",
            options=options,
            half_angle_rad=half_angle_rad,
        )

    @classmethod
    def _fit(
        cls,
        scans: Iterable[Scan] | Log,
        *,
        features: FeatureSpec | None,
        quantizer: Quantizer | QuantizerKind,
        n_symbols: int,
        seed: int,
        alpha: float,
        exclude: ExcludeRule | None,
        exclusion: str,
        options: CriterionOptions | None,
        half_angle_rad: float | None,
    ) -> BottomModel:
        if not (math.isfinite(alpha) and alpha > 0):
            raise ConfigError(
                f"alpha must be > 0, got {alpha!r}",
                hint="alpha keeps p1 > 0 for unseen symbols; 0.5 is usual",
            )
        q = make_quantizer(quantizer, n_symbols, seed=seed) if isinstance(quantizer, str) else quantizer
        q = Quantizer.from_dict(q.to_dict())  # a private copy: the caller's object stays as it was
        spec = FeatureSpec() if features is None else features
        options = CriterionOptions() if options is None else options
        sha256 = path = None
        if isinstance(scans, Log):
            sha256, path = scans.sha256(), str(scans.path)
            scans = assemble_scans(scans.pings(), half_angle_rad)
        kept: list[PingBatch] = []
        refs: list[ScanRef] = []
        for scan in scans:
            pings = scan.pings
            if exclude is not None:
                mask = np.asarray(exclude(scan), dtype=bool)
                if mask.shape != (scan.n_pings,):
                    raise ConfigError(
                        f"exclude(scan) returned a mask of shape {mask.shape} for scan {scan.index} "
                        f"of {scan.n_pings} pings",
                        hint="return one boolean per ping, True to leave the ping out",
                    )
                if mask.any():
                    pings = pings.take(~mask)
            if len(pings):
                kept.append(pings)
                refs.append(ScanRef(scan.index, scan.t_start_ns, scan.t_end_ns, len(pings)))
        if not kept:
            raise ModelError(
                "no training pings: the scans are empty or every ping was excluded",
                hint="fit on scans of seabed near the pipe, or widen what exclude keeps",
            )
        spec = spec.resolve(kept)
        x = np.concatenate([compute_features(b, spec) for b in kept])
        symbols = q.fit_transform(x)
        counts = np.bincount(symbols, minlength=q.n_symbols).astype(np.int64)
        n = int(counts.sum())
        p1 = np.asarray((counts + alpha) / (n + q.n_symbols * alpha), dtype=np.float64)
        provenance = Provenance(sha256, path, tuple(refs), n, exclusion)
        return cls(spec, q, p1, counts, float(alpha), options, provenance)

    # -- evaluation ---------------------------------------------------------------------------

    def symbols(self, pings: PingBatch) -> IntArray:
        """Symbols of pings: the quantized features, int64 in ``[0, L)``."""
        if not len(pings):
            return np.zeros(0, np.int64)
        return self.quantizer.transform(compute_features(pings, self.features))

    def counts_of(self, scan: Scan, options: CriterionOptions | None = None) -> tuple[IntArray, IntArray]:
        """Symbol counts of the scan's positive and negative halves, int64[L] each."""
        opts = self.options if options is None else options
        return self._counts(scan.pings, self.symbols(scan.pings), opts)

    def histograms(
        self, scan: Scan, options: CriterionOptions | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Empirical symbol distributions ``(v+, v-)`` of the scan's halves (eq. 2), for plots.

        The raw histograms, without pseudo-count; a half without pings gives all NaN.
        """
        c_pos, c_neg = self.counts_of(scan, options)
        return _normalize(c_pos), _normalize(c_neg)

    def _counts(
        self, pings: PingBatch, symbols: IntArray, opts: CriterionOptions
    ) -> tuple[IntArray, IntArray]:
        lengths = np.array([symbols.shape[0]], dtype=np.int64)
        c_pos, c_neg = half_counts(pings.angle_rad, symbols, lengths, self.n_symbols, opts.axis_margin_rad)
        return c_pos[0], c_neg[0]

    def evaluate_scan(self, scan: Scan, options: CriterionOptions | None = None) -> ScanResult:
        """The criterion eps (eq. 6) for one scan, vectorized over its pings.

        Args:
            scan: The scan; any completeness (an incomplete one is evaluated and flagged).
            options: Evaluation options; None: the model's ``options``.

        Returns:
            A :class:`ScanResult`; NaN eps with a ``few_pings_*`` status when a half is too small.
        """
        opts = self.options if options is None else options
        return self._evaluate(scan, opts)[0]

    def evaluate_scans(
        self,
        scans: Iterable[Scan],
        options: CriterionOptions | None = None,
        *,
        symbols_of: Callable[[Scan], IntArray] | None = None,
    ) -> Iterator[ScanResult]:
        """Evaluate scans in order, adapting p1 between them when ``options.adapt_rate > 0``.

        The adaptation rule (exponential forgetting): after each scan with both divergences, the
        half-scan with the smaller divergence (the one judged to hold more seabed; on a tie, both
        halves pooled) gives its histogram ``v``, and ``p1 <- (1 - lambda) p1 + lambda v``, which
        keeps ``p1 > 0``. The half with less pipe still holds some pipe returns, so p1 slowly takes
        them in: use a small ``lambda`` (e.g. 0.01-0.05) to follow slow seabed changes only.
        With ``adapt_rate = 0`` (default) this equals ``map(evaluate_scan, scans)``.

        Args:
            scans: Scans in time order; consumed lazily.
            options: Evaluation options; None: the model's ``options``.
            symbols_of: The symbols of a scan's pings when they were computed beforehand (for
                example per reader batch, which is cheaper than scan by scan); None:
                :meth:`symbols` of the scan's pings. Adaptation changes p1 only, never symbols.
        """
        opts = self.options if options is None else options
        model = self
        for scan in scans:
            symbols = None if symbols_of is None else symbols_of(scan)
            result, c_pos, c_neg = model._evaluate(scan, opts, symbols)
            yield result
            if opts.adapt_rate > 0:
                model = model._adapted_after(c_pos, c_neg, result.d_pos, result.d_neg, opts.adapt_rate)

    def _adapted_after(
        self, c_pos: IntArray, c_neg: IntArray, d_pos: float, d_neg: float, rate: float
    ) -> BottomModel:
        """The model after one scan under the adaptation rule of :meth:`evaluate_scans`.

        Unchanged when either divergence is missing (NaN); else adapted towards the histogram of
        the half with the smaller divergence (both halves pooled on a tie).
        """
        if not (math.isfinite(d_pos) and math.isfinite(d_neg)):
            return self
        if d_pos < d_neg:
            chosen = c_pos
        elif d_neg < d_pos:
            chosen = c_neg
        else:
            chosen = c_pos + c_neg
        return self.adapted(chosen / chosen.sum(), rate)

    def adapted(self, distribution: npt.ArrayLike, rate: float) -> BottomModel:
        """A copy with ``p1 <- (1 - rate) p1 + rate * distribution`` (exponential forgetting).

        Args:
            distribution: A distribution over the ``L`` symbols (>= 0, summing to 1).
            rate: ``lambda`` in (0, 1).

        Raises:
            ConfigError: ``rate`` is out of range or ``distribution`` is not a distribution.
        """
        if not 0.0 < rate < 1.0:
            raise ConfigError(f"adaptation rate must lie in (0, 1), got {rate!r}")
        v = np.asarray(distribution, dtype=np.float64)
        if (
            v.shape != (self.n_symbols,)
            or not np.isfinite(v).all()
            or (v < 0).any()
            or abs(v.sum() - 1) > 1e-9
        ):
            raise ConfigError(f"adapted() needs a distribution over {self.n_symbols} symbols, got {v!r}")
        p1 = (1.0 - rate) * self.p1 + rate * v
        provenance = replace(self.provenance, n_adaptations=self.provenance.n_adaptations + 1)
        return replace(self, p1=p1 / p1.sum(), provenance=provenance)

    def evaluate_counts(
        self,
        c_pos: npt.ArrayLike,
        c_neg: npt.ArrayLike,
        *,
        scan_index: npt.ArrayLike,
        complete: npt.ArrayLike,
        options: CriterionOptions | None = None,
    ) -> CountEvaluation:
        """The criterion (eq. 6) for many scans at once, from their half-scan symbol counts.

        The same numbers as :meth:`evaluate_scan` gives scan by scan, vectorized over the scans
        (only a bootstrap, drawn per scan, loops over them). p1 is this model's: adaptation
        (``options.adapt_rate``) needs the scans in sequence, so it is not applied here; use
        :meth:`evaluate_scans` for it.

        Args:
            c_pos: int[K, L], symbol counts of each scan's positive half (as from
                :meth:`counts_of`).
            c_neg: int[K, L], those of its negative half.
            scan_index: int[K], ``Scan.index`` of each scan (seeds its bootstrap).
            complete: bool[K], ``Scan.complete`` of each scan.
            options: Evaluation options; None: the model's ``options``.

        Returns:
            The columns of the K results.

        Raises:
            ConfigError: the arrays' shapes do not match or the counts are not over ``L`` symbols.
        """
        opts = self.options if options is None else options
        return self._score(*self._count_columns(c_pos, c_neg, scan_index, complete), opts)

    def evaluate_counts_adapting(
        self,
        c_pos: npt.ArrayLike,
        c_neg: npt.ArrayLike,
        *,
        scan_index: npt.ArrayLike,
        complete: npt.ArrayLike,
        options: CriterionOptions | None = None,
    ) -> tuple[CountEvaluation, BottomModel]:
        """:meth:`evaluate_counts`, then p1 adapted as :meth:`evaluate_scans` adapts it.

        With ``options.adapt_rate = 0`` this is ``(evaluate_counts(...), self)``. Otherwise the
        rows are evaluated in order, p1 adapted after each (exponential forgetting, see
        :meth:`evaluate_scans`): row ``k`` is scored with the p1 left by rows ``0 .. k-1``.

        Args and raises: as for :meth:`evaluate_counts`.

        Returns:
            The columns of the K results, and the model after the last row (pass it the next
            chunk of the same log's scans to go on adapting).
        """
        opts = self.options if options is None else options
        pos, neg, index, done = self._count_columns(c_pos, c_neg, scan_index, complete)
        if opts.adapt_rate == 0 or index.shape[0] == 0:
            return self._score(pos, neg, index, done, opts), self
        model = self
        rows: list[CountEvaluation] = []
        for r in range(index.shape[0]):
            row = model._score(pos[r : r + 1], neg[r : r + 1], index[r : r + 1], done[r : r + 1], opts)
            rows.append(row)
            d_pos, d_neg = float(row.d_pos[0]), float(row.d_neg[0])
            model = model._adapted_after(pos[r], neg[r], d_pos, d_neg, opts.adapt_rate)
        columns = {f.name: np.concatenate([getattr(r, f.name) for r in rows]) for f in fields(rows[0])}
        return CountEvaluation(**columns), model

    def _count_columns(
        self, c_pos: npt.ArrayLike, c_neg: npt.ArrayLike, scan_index: npt.ArrayLike, complete: npt.ArrayLike
    ) -> tuple[IntArray, IntArray, IntArray, BoolArray]:
        """The arguments of :meth:`evaluate_counts` as arrays, their shapes checked (ConfigError)."""
        pos = np.asarray(c_pos, dtype=np.int64)
        neg = np.asarray(c_neg, dtype=np.int64)
        index = np.asarray(scan_index, dtype=np.int64)
        done = np.asarray(complete, dtype=bool)
        k = index.shape[0]
        if pos.shape != (k, self.n_symbols) or neg.shape != pos.shape or done.shape != (k,):
            raise ConfigError(
                f"evaluate_counts needs counts of shape ({k}, {self.n_symbols}) for {k} scans, got "
                f"{pos.shape} and {neg.shape} with {done.shape[0]} completeness flags",
                hint="pass one row of L counts per half and one scan index and completeness flag per scan",
            )
        return pos, neg, index, done

    def _score(
        self, c_pos: IntArray, c_neg: IntArray, index: IntArray, complete: BoolArray, opts: CriterionOptions
    ) -> CountEvaluation:
        """Eq. 6 over the rows of the counts: the one computation of both evaluation paths."""
        n_pos, n_neg = c_pos.sum(axis=-1), c_neg.sum(axis=-1)
        few_pos, few_neg = n_pos < opts.min_pings, n_neg < opts.min_pings
        beta = opts.effective_pseudo_count
        with np.errstate(divide="ignore", invalid="ignore"):  # an empty half: no distribution
            d_pos = np.where(few_pos, np.nan, self._divergence(c_pos, opts.divergence, beta))
            d_neg = np.where(few_neg, np.nan, self._divergence(c_neg, opts.divergence, beta))
        code = np.select(
            [few_pos & few_neg, few_pos, few_neg, complete],
            [_STATUS_CODE["few_pings_both"], _STATUS_CODE["few_pings_pos"], _STATUS_CODE["few_pings_neg"], 0],
            default=_STATUS_CODE["incomplete"],
        )
        low = np.full(index.shape[0], np.nan)
        high = np.full(index.shape[0], np.nan)
        if opts.bootstrap > 0:
            for row in np.flatnonzero(~(few_pos | few_neg)).tolist():
                low[row], high[row] = self._bootstrap(int(index[row]), c_pos[row], c_neg[row], opts)
        return CountEvaluation(
            n_pos=n_pos,
            n_neg=n_neg,
            d_pos=d_pos,
            d_neg=d_neg,
            eps=d_pos - d_neg,
            status=_STATUS_ARRAY[code],
            eps_low=low,
            eps_high=high,
        )

    def _bootstrap(
        self, index: int, c_pos: IntArray, c_neg: IntArray, opts: CriterionOptions
    ) -> tuple[float, float]:
        """Percentile interval of eps from multinomial resamples of each half (module docstring)."""
        n_pos, n_neg = int(c_pos.sum()), int(c_neg.sum())
        beta = opts.effective_pseudo_count
        rng = np.random.default_rng([opts.seed, index])
        star_pos = rng.multinomial(n_pos, c_pos / n_pos, size=opts.bootstrap)
        star_neg = rng.multinomial(n_neg, c_neg / n_neg, size=opts.bootstrap)
        reps = self._divergence(star_pos, opts.divergence, beta) - self._divergence(
            star_neg, opts.divergence, beta
        )
        low, high = np.quantile(reps, [(1 - opts.level) / 2, (1 + opts.level) / 2])
        return float(low), float(high)

    def _evaluate(
        self, scan: Scan, opts: CriterionOptions, symbols: IntArray | None = None
    ) -> tuple[ScanResult, IntArray, IntArray]:
        if symbols is None:
            symbols = self.symbols(scan.pings)
        c_pos, c_neg = self._counts(scan.pings, symbols, opts)
        scores = self._score(
            c_pos[None, :], c_neg[None, :], np.array([scan.index]), np.array([scan.complete]), opts
        )
        result = ScanResult(
            scan_index=scan.index,
            t_start_ns=scan.t_start_ns,
            t_end_ns=scan.t_end_ns,
            n_pings=scan.n_pings,
            n_pos=int(scores.n_pos[0]),
            n_neg=int(scores.n_neg[0]),
            d_pos=_scalar(scores.d_pos[0]),
            d_neg=_scalar(scores.d_neg[0]),
            eps=_scalar(scores.eps[0]),
            status=scores.status[0],
            complete=scan.complete,
            eps_low=_scalar(scores.eps_low[0]),
            eps_high=_scalar(scores.eps_high[0]),
        )
        return result, c_pos, c_neg

    def _divergence(self, counts: npt.NDArray[np.int64], kind: Divergence, beta: float) -> FloatArray:
        """Divergence from p1 of the histogram(s) of ``counts`` (last axis), with pseudo-count."""
        c = counts.astype(np.float64) + beta
        v = c / c.sum(axis=-1, keepdims=True)
        return divergence(v, self.p1, kind)

    # -- persistence --------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The model as a JSON-safe dict (the content of a model file)."""
        return {
            "format": MODEL_FORMAT,
            "format_version": MODEL_FORMAT_VERSION,
            "sonarlab_version": __version__,
            "n_symbols": self.n_symbols,
            "alpha": self.alpha,
            "p1": self.p1.tolist(),
            "counts": self.counts.tolist(),
            "features": self.features.to_dict(),
            "quantizer": self.quantizer.to_dict(),
            "options": self.options.to_dict(),
            "provenance": self.provenance.to_dict(),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as JSON (atomically: a temporary file renamed over ``path``).

        Raises:
            OSError: the file cannot be written there (``FileNotFoundError`` when its folder does
                not exist); ``filename`` is ``path``, not the temporary file's.
        """
        target = Path(path)
        text = json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
        except OSError as err:  # name the file the caller asked for, not a hidden temporary one
            raise type(err)(err.errno, err.strerror, str(target)) from err
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            Path(tmp).replace(target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> BottomModel:
        """Read a model written by :meth:`save`.

        Raises:
            FileNotFoundError: there is no such file.
            ModelError: the file is not JSON, is not a bottom model, comes from a newer format
                version, lacks a key, or holds wrong shapes or a p1 that is not a distribution;
                the message names the file and the fix.
        """
        target = Path(path)
        raw = target.read_bytes()
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ModelError(f"not a JSON bottom model ({err})", path=target, hint=_REFIT_HINT) from err
        return cls.from_dict(data, path=target)

    @classmethod
    def from_dict(cls, data: object, *, path: str | os.PathLike[str] | None = None) -> BottomModel:
        """Rebuild a model from :meth:`to_dict`'s output (``path`` only names it in errors).

        Raises:
            ModelError: as for :meth:`load`.
        """

        def fail(message: str, hint: str = _REFIT_HINT) -> ModelError:
            return ModelError(message, path=path, hint=hint)

        if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
            raise fail(f'not a sonarlab bottom model (no "format": {MODEL_FORMAT!r} at the top)')
        version = data.get("format_version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            raise fail(f"bad format_version {version!r} (expected an integer >= 1)")
        if version > MODEL_FORMAT_VERSION:
            raise fail(
                f"model format version {version} is newer than this sonarlab {__version__} reads "
                f"(up to {MODEL_FORMAT_VERSION}); it was written by sonarlab "
                f"{data.get('sonarlab_version')!r}",
                hint="upgrade sonarlab (pip install -U sonarlab) to read it",
            )
        required = ("n_symbols", "alpha", "p1", "counts", "features", "quantizer", "options", "provenance")
        for key in required:
            if key not in data:
                raise fail(f"the model lacks key {key!r}; the file is damaged")
        try:
            features = FeatureSpec.from_dict(_mapping(data["features"], "features"))
            quantizer = Quantizer.from_dict(_mapping(data["quantizer"], "quantizer"))
            options = CriterionOptions.from_dict(_mapping(data["options"], "options"))
            provenance = _provenance(_mapping(data["provenance"], "provenance"))
        except (ConfigError, ModelError) as err:
            raise fail(f"damaged model: {err.message}") from err
        except (TypeError, ValueError, KeyError) as err:
            raise fail(f"damaged model: {err}") from err
        if not quantizer.fitted:
            raise fail("the model's quantizer has no fitted state")
        if not features.resolved:
            raise fail("the model's feature settings have no fixed blanking")
        n = quantizer.n_symbols
        if data["n_symbols"] != n:
            raise fail(f"n_symbols is {data['n_symbols']!r} but the quantizer has {n} symbols")
        try:
            p1 = np.asarray(data["p1"], dtype=np.float64)
            counts_raw = np.asarray(data["counts"], dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise fail(f"p1 or counts is not a list of numbers ({err})") from err
        problem = _distribution_problem(p1, n, "p1")
        if problem is not None:
            raise fail(problem)
        if counts_raw.shape != (n,) or not np.isfinite(counts_raw).all():
            raise fail(f"counts has shape {counts_raw.shape}, expected {n} finite values")
        if (counts_raw < 0).any() or (counts_raw != np.round(counts_raw)).any():
            raise fail("counts holds a value that is not a count (a negative or fractional number)")
        alpha = data["alpha"]
        if (
            isinstance(alpha, bool)
            or not isinstance(alpha, (int, float))
            or not (math.isfinite(alpha) and alpha > 0)
        ):
            raise fail(f"alpha is {alpha!r}, not a number > 0")
        if quantizer.n_features != len(features.names):
            raise fail(
                f"the quantizer was fitted on {quantizer.n_features} features but the features name "
                f"{len(features.names)}"
            )
        return cls(features, quantizer, p1, counts_raw.astype(np.int64), float(alpha), options, provenance)


def _scalar(value: np.float64) -> float:
    """A float, NaN as the one ``math.nan`` object, so that equal results compare equal."""
    v = float(value)
    return math.nan if math.isnan(v) else v


def _normalize(counts: IntArray) -> FloatArray:
    total = counts.sum()
    if total == 0:
        return np.full(counts.shape, np.nan)
    return np.asarray(counts / total, dtype=np.float64)


def _distribution_problem(p: FloatArray, n: int, name: str) -> str | None:
    """Why ``p`` is not a strictly positive distribution over ``n`` symbols, or None."""
    if p.shape != (n,):
        return f"{name} has shape {p.shape}, expected {n} values (one per symbol)"
    if not np.isfinite(p).all():
        return f"{name} holds non-finite values"
    if (p <= 0).any():
        j = int(np.argmax(p <= 0))
        return f"{name} is not a strictly positive distribution: {name}[{j}] = {float(p[j])!r}"
    total = float(p.sum())
    if abs(total - 1.0) > _SUM_TOLERANCE:
        return f"{name} is not a distribution: it sums to {total!r}, not 1"
    return None


def _mapping(value: object, name: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ModelError(f"{name} must be a JSON object, got {type(value).__name__}")
    return value


def _provenance(data: Mapping[str, Any]) -> Provenance:
    scans = tuple(ScanRef(int(a), int(b), int(c), int(d)) for a, b, c, d in data["scans"])
    return Provenance(
        source_sha256=data["source_sha256"],
        source_path=data["source_path"],
        scans=scans,
        n_pings=int(data["n_pings"]),
        exclusion=str(data["exclusion"]),
        n_adaptations=int(data["n_adaptations"]),
        fitted_with=str(data["fitted_with"]),
        tuning=_tuning(data.get("tuning")),  # written since the tuning search (absent before)
    )


def _tuning(value: object) -> Mapping[str, Any] | None:
    if value is None:
        return None
    return _mapping(value, "provenance.tuning")
