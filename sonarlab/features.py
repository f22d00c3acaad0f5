"""Per-ping profile features: the shape of the echo around the range of maximal intensity.

Barat & Rendas tell pipe from seabed by the *shape* of the returned profile around its peak
(their Figs. 3-4), not by the range of the peak, so that partially buried pipes are tracked too.
:func:`compute_features` turns every ping of a :class:`~sonarlab.types.PingBatch` into a vector of
shape features, vectorized over the whole batch (numpy over ``n_pings x n_samples`` arrays; the
only Python loop runs over chunks of pings).

Profile and conventions
-----------------------
Sample ``i`` of a ping lies at range ``r_i = range_start_m + i * range_step_m`` (a NaN start counts
as 0). The *profile* of a ping is its intensities with:

- samples closer than the **blanking range** (the near-field ringdown of the transducer), samples
  past ``n_samples`` and NaN samples set to 0 (they count as "no echo", they are never invented);
- negative values set to 0 (intensities are amplitudes);
- optionally **smoothed** along range (``boxcar`` of full width ``smoothing_m``, or ``gaussian`` of
  standard deviation ``smoothing_m``; zero padding at the ends). Every feature is computed on the
  smoothed profile.

The **peak** is the profile's maximum. A saturated flat top (a run of equal maximal samples, e.g.
255) has its peak position ``p`` at the middle of the run (a run longer than the window's half
counts up to that length). The **window** is the samples within ``h`` samples of ``p``,
``h = max(1, round(window_m / 2 / step))`` (``2h + 1`` samples; ``2h + 2`` about the middle of an
even-length flat top, so that it stays symmetric), that hold the ping's data. With ``x_j`` the
window's values and ``d_j`` their range offsets from ``p`` in metres:

============  ==================================================================================
name          definition (units)
============  ==================================================================================
``peak``      maximal profile value (intensity units; after smoothing)
``width``     width of the contiguous run of samples ``>= width_fraction * peak`` that holds the
              peak, with the crossings located by linear interpolation between the samples on
              either side; a run that reaches the end of the window or of the profile's data
              ends half a sample beyond its last sample. At most the window's length (m)
``energy``    integrated intensity of the window, ``sum(x_j) * step`` (intensity x m)
``decay``     ``E_post / (E_pre + E_post)`` with ``E_pre``/``E_post`` the sums of ``x_j`` before /
              after the peak position: the post/pre energy ratio ``r`` mapped to ``r / (1 + r)``
              in [0, 1] so that it is bounded; 0.5 when both are 0. A slowly decaying seabed
              echo gives values near 1, a sharp symmetric pipe echo values near 0.5
``centroid``  offset of the window's intensity centroid from the peak, ``sum(x d) / sum(x)`` (m)
``kurtosis``  Pearson kurtosis ``m4 / m2**2`` of the window seen as a piecewise-constant density
              over range: each sample a uniform cell one ``step`` wide, whose own moments
              (``step**2 / 12`` and ``step**4 / 80``) are added, so a single non-zero sample gives
              1.8, the kurtosis of a uniform cell; dimensionless, >= 1
``ewidth``    equivalent width, ``energy / peak``: the width of a rectangle of the peak's height
              holding the window's energy (m)
============  ==================================================================================

Pings without an echo
---------------------
A ping whose profile holds no positive value (all-zero, all blanked, no samples, all NaN) has no
peak; it gets the fixed, NaN-free vector ``peak = width = energy = centroid = ewidth = 0``,
``decay = 0.5``, ``kurtosis = 0``. No ping with an echo can take it (its width is > 0 and its
kurtosis >= 1), so :func:`has_echo` (``False`` exactly for those pings) is a flag that can always
be recovered, and every quantizer maps the vector to one symbol deterministically.

Unknown range step
------------------
Where ``range_step_m`` is NaN (or not positive) the ping is processed in **sample units**: its step
is taken as 1 sample, so ``width``, ``centroid``, ``ewidth`` are in samples and ``energy`` in
intensity x samples, and the spec's metre lengths are replaced by their sample twins
(``window_samples``, ``smoothing_samples``, ``blanking_samples``). Features of pings in metres
and in samples are not comparable: a model should be fitted and applied on logs of one kind.

Blanking
--------
``blanking_m = None`` means "estimate from data" with :func:`estimate_blanking_m` (the rule is in
its docstring). :func:`compute_features` estimates it from the batch it is given when the spec
leaves it open; for reproducible results fix it once with :meth:`FeatureSpec.resolve` (the bottom
model does so when it is fitted and stores the value).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any, Final, Literal, NamedTuple, get_args

import numpy as np
import numpy.typing as npt

from sonarlab.errors import ConfigError
from sonarlab.types import PingBatch, ProfileBatch

__all__ = [
    "DEFAULT_FEATURES",
    "FEATURE_NAMES",
    "FeatureName",
    "FeatureSpec",
    "Smoothing",
    "compute_features",
    "estimate_blanking_m",
    "estimate_blanking_samples",
    "has_echo",
    "peak_position",
]

FeatureName = Literal["peak", "width", "energy", "decay", "centroid", "kurtosis", "ewidth"]
"""Names of the profile features (see the table in the module docstring)."""
Smoothing = Literal["none", "boxcar", "gaussian"]
"""Range smoothing of the profile: none, a boxcar of full width ``smoothing_m``, or a Gaussian
of standard deviation ``smoothing_m``."""

FEATURE_NAMES: Final[tuple[FeatureName, ...]] = get_args(FeatureName)
SMOOTHINGS: Final[tuple[Smoothing, ...]] = get_args(Smoothing)
DEFAULT_FEATURES: Final[tuple[FeatureName, ...]] = ("ewidth", "decay", "kurtosis")
"""The default features, chosen by measurement (``docs/criterion.md``): echo shape only, no
quantity that scales with the echo's strength (peak, energy)."""

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

_NO_ECHO: Final[dict[FeatureName, float]] = {
    "peak": 0.0,
    "width": 0.0,
    "energy": 0.0,
    "decay": 0.5,
    "centroid": 0.0,
    "kurtosis": 0.0,
    "ewidth": 0.0,
}
_CHUNK_PINGS: Final = 4096
_BLANKING_MAD_FACTOR: Final = 3.0
_MAD_TO_SIGMA: Final = 1.4826


@dataclass(frozen=True, slots=True)
class FeatureSpec:
    """Which features to compute and how (see the module docstring for the definitions).

    Attributes:
        names: Features to compute, in the order of the output columns; at least one, no repeats.
        window_m: Full length of the window around the peak, in metres (> 0).
        width_fraction: ``width`` is measured at this fraction of the peak, in (0, 1); 0.5 gives
            the full width at half maximum.
        smoothing: ``none``, ``boxcar`` or ``gaussian`` smoothing of the profile along range.
        smoothing_m: Boxcar full width or Gaussian standard deviation, in metres (>= 0; 0 means
            no smoothing whatever ``smoothing`` says).
        blanking_m: Samples at ranges below this, in metres, are ignored (near-field ringdown);
            None: estimate from the data (:func:`estimate_blanking_m`).
        window_samples: Window length in samples for pings without a range step (>= 3).
        smoothing_samples: Smoothing width in samples for pings without a range step (>= 0).
        blanking_samples: Samples ignored at the start of pings without a range step; None:
            estimate from the data (:func:`estimate_blanking_samples`).
    """

    names: tuple[FeatureName, ...] = DEFAULT_FEATURES
    window_m: float = 0.5
    width_fraction: float = 0.5
    smoothing: Smoothing = "none"
    smoothing_m: float = 0.0
    blanking_m: float | None = None
    window_samples: int = 15
    smoothing_samples: float = 0.0
    blanking_samples: int | None = None

    def __post_init__(self) -> None:
        names = tuple(self.names)
        object.__setattr__(self, "names", names)
        if not names:
            raise ConfigError("FeatureSpec.names is empty", hint=f"choose from {', '.join(FEATURE_NAMES)}")
        unknown = [n for n in names if n not in FEATURE_NAMES]
        if unknown:
            raise ConfigError(
                f"FeatureSpec.names holds unknown feature(s) {', '.join(map(repr, unknown))}",
                hint=f"choose from {', '.join(FEATURE_NAMES)}",
            )
        if len(set(names)) != len(names):
            raise ConfigError(
                f"FeatureSpec.names repeats a feature: {names!r}", hint="name each feature once"
            )
        _check(
            math.isfinite(self.window_m) and self.window_m > 0, "window_m", self.window_m, "a length > 0 m"
        )
        _check(0.0 < self.width_fraction < 1.0, "width_fraction", self.width_fraction, "a fraction in (0, 1)")
        _check(self.smoothing in SMOOTHINGS, "smoothing", self.smoothing, f"one of {', '.join(SMOOTHINGS)}")
        _check(
            math.isfinite(self.smoothing_m) and self.smoothing_m >= 0,
            "smoothing_m",
            self.smoothing_m,
            "a length >= 0 m",
        )
        if self.blanking_m is not None:
            _check(
                math.isfinite(self.blanking_m) and self.blanking_m >= 0,
                "blanking_m",
                self.blanking_m,
                "a range >= 0 m, or None to estimate it",
            )
        _check(
            isinstance(self.window_samples, int) and self.window_samples >= 3,
            "window_samples",
            self.window_samples,
            "an integer >= 3",
        )
        _check(
            math.isfinite(self.smoothing_samples) and self.smoothing_samples >= 0,
            "smoothing_samples",
            self.smoothing_samples,
            "a number of samples >= 0",
        )
        if self.blanking_samples is not None:
            _check(
                isinstance(self.blanking_samples, int) and self.blanking_samples >= 0,
                "blanking_samples",
                self.blanking_samples,
                "an integer >= 0, or None to estimate it",
            )

    @property
    def resolved(self) -> bool:
        """Whether the blanking is fixed (both ``blanking_m`` and ``blanking_samples`` set)."""
        return self.blanking_m is not None and self.blanking_samples is not None

    def resolve(self, pings: PingBatch | Iterable[PingBatch]) -> FeatureSpec:
        """This spec with the blanking left open estimated from ``pings``.

        ``blanking_samples`` comes from :func:`estimate_blanking_samples`; ``blanking_m`` from
        :func:`estimate_blanking_m`, or 0 when no ping has a range step (it is then never used).

        Args:
            pings: A batch or an iterable of batches (consumed once).
        """
        if self.resolved:
            return self
        samples, metres = _estimate_blanking(pings)
        return replace(
            self,
            blanking_m=(0.0 if math.isnan(metres) else metres)
            if self.blanking_m is None
            else self.blanking_m,
            blanking_samples=samples if self.blanking_samples is None else self.blanking_samples,
        )

    def to_dict(self) -> dict[str, Any]:
        """The spec as a JSON-safe dict (for model files)."""
        return {
            "names": list(self.names),
            "window_m": self.window_m,
            "width_fraction": self.width_fraction,
            "smoothing": self.smoothing,
            "smoothing_m": self.smoothing_m,
            "blanking_m": self.blanking_m,
            "window_samples": self.window_samples,
            "smoothing_samples": self.smoothing_samples,
            "blanking_samples": self.blanking_samples,
        }

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> FeatureSpec:
        """The spec from :meth:`to_dict`'s output.

        Raises:
            ConfigError: a key is unknown or a value is out of range.
        """
        known = set(FeatureSpec.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(
                f"unknown feature setting(s) {', '.join(map(repr, unknown))}",
                hint=f"known settings are {', '.join(sorted(known))}",
            )
        kwargs = dict(data)
        if "names" in kwargs:
            kwargs["names"] = tuple(kwargs["names"])
        try:
            return FeatureSpec(**kwargs)
        except TypeError as err:
            raise ConfigError(f"bad feature settings: {err}") from err


def _check(ok: bool, name: str, value: object, want: str) -> None:
    if not ok:
        raise ConfigError(f"FeatureSpec.{name} must be {want}, got {value!r}")


# -- blanking ---------------------------------------------------------------------------------


def estimate_blanking_samples(pings: PingBatch | Iterable[PingBatch]) -> int:
    """Number of leading samples holding the near-field ringdown, estimated from the mean profile.

    The rule: ``m`` is the mean profile (per sample index, over the pings that have that sample;
    only indices held by at least half of the pings count); its noise floor is ``f = median(m)``
    and its spread ``s = 1.4826 * median(|m - f|)``. The ringdown has decayed into the floor at
    the first index ``k`` where ``m[k] <= f + 3 s``; ``k`` is the blanking. When ``m`` does not
    come down to that level within its first half (ringdown running into the seabed echo), ``k``
    is the index of the minimum of ``m`` over that half. A profile that starts in the floor gives
    0. Pings are aligned by sample index, so the pings should share one range setting.

    Args:
        pings: A batch or an iterable of batches (consumed once).

    Returns:
        The number of samples to ignore at the start of each ping (0 when there are no pings).
    """
    return _estimate_blanking(pings)[0]


def estimate_blanking_m(pings: PingBatch | Iterable[PingBatch]) -> float:
    """Blanking range in metres: the range of sample :func:`estimate_blanking_samples`.

    It is ``median(range_start_m) + k * median(range_step_m)`` over the pings with a finite step
    (a NaN start counts as 0), so the samples at ranges below it are the ringdown.

    Args:
        pings: A batch or an iterable of batches (consumed once).

    Returns:
        The blanking range in metres; NaN when no ping has a range step (use the sample count).
    """
    return _estimate_blanking(pings)[1]


def _estimate_blanking(pings: PingBatch | Iterable[PingBatch]) -> tuple[int, float]:
    batches = [pings] if isinstance(pings, PingBatch) else pings
    total = np.zeros(0)
    count = np.zeros(0, np.int64)
    n_pings = 0
    starts: list[npt.NDArray[np.float32]] = []
    steps: list[npt.NDArray[np.float32]] = []
    for batch in batches:
        if not len(batch):
            continue
        x = batch.intensities.astype(np.float64)
        ok = ~np.isnan(x)
        width = x.shape[1]
        if width > total.shape[0]:
            total = np.concatenate([total, np.zeros(width - total.shape[0])])
            count = np.concatenate([count, np.zeros(width - count.shape[0], np.int64)])
        total[:width] += np.where(ok, x, 0.0).sum(axis=0)
        count[:width] += ok.sum(axis=0)
        n_pings += len(batch)
        metric = np.isfinite(batch.range_step_m) & (batch.range_step_m > 0)
        steps.append(batch.range_step_m[metric])
        starts.append(np.nan_to_num(batch.range_start_m[metric], nan=0.0))
    if n_pings == 0:
        return 0, math.nan
    held = count >= max(1, (n_pings + 1) // 2)
    n_held = int(np.argmin(held)) if not held.all() else held.shape[0]
    if n_held < 4:
        return 0, _blanking_range(0, starts, steps)
    m = total[:n_held] / count[:n_held]
    floor = float(np.median(m))
    spread = _MAD_TO_SIGMA * float(np.median(np.abs(m - floor)))
    below = np.flatnonzero(m[: n_held // 2 + 1] <= floor + _BLANKING_MAD_FACTOR * spread)
    k = int(below[0]) if below.size else int(np.argmin(m[: n_held // 2 + 1]))
    return k, _blanking_range(k, starts, steps)


def _blanking_range(
    k: int, starts: list[npt.NDArray[np.float32]], steps: list[npt.NDArray[np.float32]]
) -> float:
    step = np.concatenate(steps) if steps else np.zeros(0, np.float32)
    if step.size == 0:
        return math.nan
    start = np.concatenate(starts)
    return float(np.median(start.astype(np.float64))) + k * float(np.median(step.astype(np.float64)))


# -- features ---------------------------------------------------------------------------------


def compute_features(pings: PingBatch, spec: FeatureSpec | None = None) -> FloatArray:
    """Shape features of every ping of a batch (definitions in the module docstring).

    Args:
        pings: The pings; any widths, ``n_samples`` and range settings.
        spec: What to compute; None: ``FeatureSpec()`` (the defaults). A spec whose blanking is
            open (None) has it estimated from ``pings`` (see :meth:`FeatureSpec.resolve`).

    Returns:
        float64 array of shape ``(len(pings), len(spec.names))``, columns in ``spec.names`` order;
        never NaN. Pings without an echo get the fixed vector of the module docstring.
    """
    spec = FeatureSpec() if spec is None else spec
    if not spec.resolved:
        spec = spec.resolve(pings)
    return profile_features(pings, spec)


def profile_features(pings: PingBatch | ProfileBatch, spec: FeatureSpec) -> FloatArray:
    """:func:`compute_features` with a resolved spec, also over a :class:`~sonarlab.types.ProfileBatch`.

    Internal (replay's path): the features of a ``ProfileBatch`` whose samples are uint8 or
    uint16 equal, bit for bit, those of the same pings as float32 with NaN past ``n_samples``.

    Raises:
        ValueError: the spec's blanking is not fixed (see :meth:`FeatureSpec.resolve`).
    """
    if not spec.resolved:
        raise ValueError("profile_features needs a spec whose blanking is fixed (FeatureSpec.resolve)")
    n = len(pings)
    out = np.empty((n, len(spec.names)), np.float64)
    for lo, hi in _chunks(n):
        out[lo:hi] = _features(pings, lo, hi, spec)
    return out


def has_echo(pings: PingBatch, spec: FeatureSpec | None = None) -> BoolArray:
    """Whether each ping's profile (after blanking) holds a positive value, i.e. has a peak.

    Pings for which this is False get the fixed "no echo" feature vector.

    Args:
        pings: The pings.
        spec: As for :func:`compute_features` (only the blanking matters).
    """
    spec = FeatureSpec() if spec is None else spec
    if not spec.resolved:
        spec = spec.resolve(pings)
    n = len(pings)
    out = np.zeros(n, bool)
    for lo, hi in _chunks(n):
        work = _profile(pings, lo, hi, spec).work
        out[lo:hi] = work.max(axis=1, initial=0.0) > 0 if work.shape[1] else False
    return out


def _chunks(n: int) -> list[tuple[int, int]]:
    """Ping ranges of about ``_CHUNK_PINGS`` (at most 1.5 times that), as equal as they can be.

    Bounds the memory of the per-chunk temporaries without leaving a tiny last chunk whose
    numpy calls would cost as much as a full one (a batch of 4110 pings is one chunk).
    """
    count = max(1, round(n / _CHUNK_PINGS))
    edges = [n * i // count for i in range(count + 1)]
    return list(itertools.pairwise(edges))


def _geometry(
    pings: PingBatch | ProfileBatch, lo: int, hi: int, spec: FeatureSpec
) -> tuple[FloatArray, BoolArray, IntArray]:
    """Per-ping step (1 where unknown), whether it is metric, and the first unblanked sample."""
    step_raw = pings.range_step_m[lo:hi].astype(np.float64)
    metric = np.isfinite(step_raw) & (step_raw > 0)
    step = step_raw if metric.all() else np.where(metric, step_raw, 1.0)
    start = pings.range_start_m[lo:hi].astype(np.float64)
    if not np.isfinite(start).all():  # nan_to_num is slow: only where it changes something
        start = np.nan_to_num(start, nan=0.0)
    assert spec.blanking_m is not None
    assert spec.blanking_samples is not None
    # A sample at exactly the blanking range is kept; the 1e-6 absorbs float32 rounding of steps.
    blank_m = np.ceil((spec.blanking_m - start) / step - 1e-6)
    first = np.where(metric, np.maximum(blank_m, 0.0), float(spec.blanking_samples)).astype(np.int64)
    return step, metric, first


class _Profile(NamedTuple):
    """The profile of a chunk of pings (see :func:`_profile`)."""

    work: npt.NDArray[np.float32]  # (n, m): blanked and invalid samples 0, smoothed (unless raw)
    step: FloatArray  # per ping, metres (1 where unknown)
    metric: BoolArray  # per ping, whether the step is known
    base: int  # column of ``intensities`` where ``work`` starts
    lo: IntArray  # per ping, first column of ``work`` holding data (after blanking)
    hi: IntArray  # per ping, one past the last column holding data (``n_samples``)
    raw: bool  # ``work`` is a view of ``intensities``: NaN and negative values not yet set to 0


def _profile(
    pings: PingBatch | ProfileBatch, lo: int, hi: int, spec: FeatureSpec, *, allow_raw: bool = False
) -> _Profile:
    """The (smoothed) profile of pings ``lo..hi``.

    Blanked samples, samples past ``n_samples`` and NaN are 0; columns start at the smallest
    first unblanked sample. Smoothing sees zeros outside each ping's data (zero padding).

    With ``allow_raw``, when nothing is to be blanked or smoothed within those columns (every
    ping's data starts at the first column: the usual case of one range setting), ``work`` is
    a view of the intensities, not cleaned (``raw`` is True): the caller deals with NaN and
    negative values (see :func:`_peaks`). This saves a pass that writes the whole chunk.
    """
    step, metric, first = _geometry(pings, lo, hi, spec)
    raw = pings.intensities[lo:hi]
    n, width = raw.shape
    ns = pings.n_samples[lo:hi].astype(np.int64)
    used = min(width, int(ns.max(initial=0)))
    base = min(int(first.min(initial=0)), used)
    m = used - base
    data_lo = np.minimum(np.maximum(first - base, 0), m)
    data_hi = np.minimum(np.maximum(ns - base, 0), m)
    width_smp = np.zeros(0)
    smooth = False
    if spec.smoothing != "none" and m:
        width_smp = np.where(metric, spec.smoothing_m / step, spec.smoothing_samples)
        smooth = float(width_smp.max(initial=0.0)) > 0
    if allow_raw and not smooth and int(data_lo.max(initial=0)) == 0:
        return _Profile(raw[:, base:used], step, metric, base, data_lo, data_hi, raw=True)
    # fmax maps NaN (past n_samples) to 0 and clips negative values in the same pass.
    work = np.fmax(raw[:, base:used], np.float32(0.0))
    if n and int(data_lo.max(initial=0)) > 0:
        work[np.arange(m)[None, :] < data_lo[:, None]] = 0.0
    if n and int(data_hi.min(initial=m)) < m:
        work[np.arange(m)[None, :] >= data_hi[:, None]] = 0.0
    if smooth:
        work = _smooth(work, width_smp, spec.smoothing)
    return _Profile(work, step, metric, base, data_lo, np.maximum(data_hi, data_lo), raw=False)


def _smooth(work: npt.NDArray[np.float32], width: FloatArray, kind: Smoothing) -> npt.NDArray[np.float32]:
    """Convolve each row with its own normalized kernel (zero padding at both ends)."""
    if kind == "gaussian":
        radius = math.ceil(3.0 * float(width.max()))
    else:
        radius = math.floor(float(width.max()) / 2.0 + 0.5)
    if radius == 0:
        return work
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    if kind == "gaussian":
        sigma = np.maximum(width, 1e-12)[:, None]
        # Each ping's kernel stops at its own 3 sigma, whatever the other pings of the chunk.
        weights = np.where(
            np.abs(k)[None, :] <= np.ceil(3.0 * sigma), np.exp(-0.5 * (k[None, :] / sigma) ** 2), 0.0
        )
    else:
        weights = np.clip(width[:, None] / 2.0 + 0.5 - np.abs(k)[None, :], 0.0, 1.0)
    weights /= weights.sum(axis=1, keepdims=True)
    n, m = work.shape
    padded = np.zeros((n, m + 2 * radius), np.float32)
    padded[:, radius : radius + m] = work
    out = np.zeros((n, m), np.float32)
    term = np.empty((n, m), np.float32)
    uniform = bool(np.all(weights == weights[0]))
    w32 = weights.astype(np.float32)
    for j in range(2 * radius + 1):  # loop over kernel taps, never over pings or samples
        if uniform and w32[0, j] == 0:
            continue
        np.multiply(padded[:, j : j + m], w32[0, j] if uniform else w32[:, j : j + 1], out=term)
        out += term
    return out


def _half_windows(step: FloatArray, metric: BoolArray, spec: FeatureSpec) -> IntArray:
    """Half-width ``h`` of each ping's window, in samples (>= 1)."""
    half = np.where(metric, np.rint(spec.window_m / 2.0 / step), spec.window_samples // 2)
    return np.maximum(half, 1).astype(np.int64)


def _peaks(
    work: npt.NDArray[np.float32], h: int, raw_hi: IntArray | None = None
) -> tuple[IntArray, npt.NDArray[np.float32], IntArray]:
    """Argmax, maximum and flat-top run length (capped at ``h + 1``) of each row.

    ``raw_hi``: ``work`` is a raw profile (:func:`_profile`), each row's data ending at this
    column. Where the row's maximum is positive, the raw argmax is that of the clean profile
    (negative values, set to 0 there, cannot hold the maximum); rows where it meets a NaN or
    whose data ends before the last column are done again cleaned; rows without a positive
    maximum have no echo, and what is found for them is never used.
    """
    n, m = work.shape
    rows = np.arange(n)
    i0 = work.argmax(axis=1).astype(np.int64, copy=False)
    top = work[rows, i0]
    if raw_hi is not None:
        # Past n_samples a row holds NaN (or, against the data model, values to be ignored).
        bad = np.flatnonzero(np.isnan(top) | (raw_hi < m))
        if bad.size:
            clean = np.fmax(work[bad], np.float32(0.0))
            clean[np.arange(m)[None, :] >= raw_hi[bad, None]] = 0.0
            i0[bad] = clean.argmax(axis=1)
            top[bad] = clean[np.arange(bad.size), i0[bad]]
    # Saturated flat top: the run of samples equal to the maximum that starts at the argmax.
    # Only rows whose next sample equals the maximum have one: the others' run is 1.
    limit = m if raw_hi is None else raw_hi
    run = np.ones(n, np.int64)
    flat_rows = np.flatnonzero((i0 + 1 < limit) & (work[rows, np.minimum(i0 + 1, m - 1)] == top))
    if flat_rows.size:
        ahead = i0[flat_rows, None] + np.arange(1, h + 1)[None, :]
        inside = ahead < (m if raw_hi is None else raw_hi[flat_rows, None])
        same = work[flat_rows[:, None], np.minimum(ahead, m - 1)] == top[flat_rows, None]
        flat = inside & same
        run[flat_rows] = 1 + np.where(flat.all(axis=1), h, np.argmin(flat, axis=1))
    return i0, top, run


def peak_position(pings: PingBatch, spec: FeatureSpec | None = None) -> FloatArray:
    """Where each ping's peak lies, as a (fractional) sample index into ``intensities``.

    The peak of the module docstring: the maximum of the (smoothed, blanked) profile, or the
    middle of a flat top of equal maximal samples (a flat top longer than the window counts up
    to the window's half-length). NaN for pings without an echo. Multiply by the step and add
    ``range_start_m`` for a range.

    Args:
        pings: The pings.
        spec: As for :func:`compute_features`.
    """
    spec = FeatureSpec() if spec is None else spec
    if not spec.resolved:
        spec = spec.resolve(pings)
    n = len(pings)
    out = np.full(n, np.nan)
    for lo, hi in _chunks(n):
        prof = _profile(pings, lo, hi, spec)
        if prof.work.shape[1] == 0:
            continue
        i0, top, run = _peaks(prof.work, int(_half_windows(prof.step, prof.metric, spec).max()))
        out[lo:hi] = np.where(top > 0, prof.base + i0 + (run - 1) / 2.0, np.nan)
    return out


def _features(pings: PingBatch | ProfileBatch, lo: int, hi: int, spec: FeatureSpec) -> FloatArray:
    prof = _profile(pings, lo, hi, spec, allow_raw=True)
    work, step = prof.work, prof.step
    n, m = work.shape
    result = np.empty((n, len(spec.names)), np.float64)
    if m == 0:
        result[:] = [_NO_ECHO[name] for name in spec.names]
        return result
    half_i = _half_windows(step, prof.metric, spec)
    h = int(half_i.max())
    i0, top, run = _peaks(work, h, prof.hi if prof.raw else None)
    peak = top.astype(np.float64)
    centre = i0 + (run - 1) // 2  # the window's centre sample
    frac = ((run - 1) % 2) / 2.0  # the peak position lies this many samples past the centre

    # The window: the samples within h of the peak position. With a flat top of even length the
    # position lies half a sample past the centre sample, so the window reaches one sample
    # further to the right (column h + 1), keeping it symmetric about the peak.
    offs = np.arange(-h, h + 2)
    idx = centre[:, None] + offs[None, :]
    inside = (idx >= prof.lo[:, None]) & (idx < prof.hi[:, None])
    if int(half_i.min()) == h:  # one window length (one range step): only column h + 1 varies
        inside[:, -1] &= frac > 0
    else:
        reach = half_i + (frac > 0)
        inside &= (offs[None, :] >= -half_i[:, None]) & (offs[None, :] <= reach[:, None])
    x = _take_rows(work, np.minimum(np.maximum(idx, 0), m - 1))
    if prof.raw and work.dtype.kind == "f":
        np.fmax(x, np.float32(0.0), out=x)  # the window's NaN and negative values count as 0
    x = np.where(inside, x, np.float32(0.0)).astype(np.float64)

    # Every sum but the width's in one product: raw moments of the offsets from the centre
    # sample and the energies before and after it.
    s0, s1, s2, s3, s4, before, at, after = (x @ _basis(h)).T

    echo = peak > 0
    safe = np.where(s0 > 0, s0, 1.0)
    values: dict[FeatureName, FloatArray] = {"peak": peak}
    energy = s0 * step
    values["energy"] = energy
    values["ewidth"] = energy / np.where(echo, peak, 1.0)
    if "width" in spec.names:
        values["width"] = _width(x, inside, peak * spec.width_fraction, h) * step
    # With a flat top of even length the peak lies half a sample past the centre sample.
    pre = before + np.where(frac > 0, at, 0.0)
    both = pre + after
    values["decay"] = np.where(both > 0, after / np.where(both > 0, both, 1.0), 0.5)
    mu = s1 / safe  # centroid, in samples from the centre sample
    values["centroid"] = (mu - frac) * step
    # Central moments (in samples) of the piecewise-constant density: each cell adds its own.
    m2 = s2 / safe - mu * mu
    m4 = s4 / safe - 4 * mu * s3 / safe + 6 * mu * mu * s2 / safe - 3 * mu**4
    m2 = np.maximum(m2, 0.0)
    m2c = m2 + 1.0 / 12.0
    m4c = np.maximum(m4, 0.0) + m2 / 2.0 + 1.0 / 80.0
    values["kurtosis"] = m4c / (m2c * m2c)
    for col, name in enumerate(spec.names):
        result[:, col] = np.where(echo, values[name], _NO_ECHO[name])
    return result


@functools.lru_cache(maxsize=64)
def _basis(h: int) -> FloatArray:
    """Columns 1, o, o^2, o^3, o^4, o < 0, o == 0, o > 0 of the window offsets ``o = -h .. h + 1``."""
    o = np.arange(-h, h + 2).astype(np.float64)
    basis = np.stack([np.ones_like(o), o, o**2, o**3, o**4, o < 0, o == 0, o > 0], axis=1)
    basis.setflags(write=False)
    return basis


def _take_rows(work: npt.NDArray[Any], idx: IntArray) -> npt.NDArray[Any]:
    """``work[i, idx[i, j]]`` for every row ``i`` (a copy), with ``0 <= idx < work.shape[1]``.

    One flat gather over the rows' memory, which numpy does faster than a 2-D fancy index.
    """
    n, m = work.shape
    size = work.itemsize
    row, col = work.strides
    if n == 0 or col != size or row % size or row < 0:
        return np.take_along_axis(work, idx, axis=1)
    flat = np.lib.stride_tricks.as_strided(
        work, shape=((n - 1) * (row // size) + m,), strides=(size,), writeable=False
    )
    return np.take(flat, idx + (np.arange(n) * (row // size))[:, None])


def _width(x: FloatArray, inside: BoolArray, thr: FloatArray, h: int) -> FloatArray:
    """Width in samples of the run of ``x >= thr`` holding the centre column ``h``."""
    n, w = x.shape
    rows = np.arange(n)
    cols = np.arange(w)
    below = (x < thr[:, None]) & inside
    # Left: the last column left of the centre that is below the threshold, or the window's edge.
    left_below = np.where(below & (cols < h)[None, :], cols[None, :], -1).max(axis=1)
    first_in = np.argmax(inside, axis=1)
    a = left_below + 1  # first column of the run
    xa = x[rows, np.minimum(a, w - 1)]
    xb = x[rows, np.maximum(left_below, 0)]
    left = np.where(
        left_below >= 0,
        left_below + (thr - xb) / np.where(xa > xb, xa - xb, 1.0),
        first_in - 0.5,
    )
    # Right: the first column right of the centre that is below, or the window's edge.
    right_below = np.where(below & (cols > h)[None, :], cols[None, :], w).min(axis=1)
    last_in = w - 1 - np.argmax(inside[:, ::-1], axis=1)
    z = right_below - 1  # last column of the run
    xz = x[rows, np.maximum(z, 0)]
    xr = x[rows, np.minimum(right_below, w - 1)]
    right = np.where(
        right_below < w,
        z + (xz - thr) / np.where(xz > xr, xz - xr, 1.0),
        last_in + 0.5,
    )
    return np.asarray(right - left, dtype=np.float64)
