"""Every candidate configuration fitted on the bottom data and replayed on every scan of the logs.

The features of every ping are computed once per log (all seven: a feature set is a choice of
columns), the bottom model of each (feature set, quantizer, L, half-angle) once, and the
divergences of a group come from the same half-scan counts. Nothing here sees the labels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Final, TypeVar

import numpy as np
import numpy.typing as npt

from sonarlab.criterion import DEFAULT_ALPHA, BottomModel, CriterionOptions
from sonarlab.divergences import Provenance, ScanRef, half_counts
from sonarlab.errors import ConfigError, ModelError
from sonarlab.features import FEATURE_NAMES, FeatureSpec, profile_features
from sonarlab.quantize import make_quantizer
from sonarlab.scans import assemble_scans, scan_spans
from sonarlab.tune.space import AUTO_HALF_ANGLE_FRACTIONS, Configuration, Group, SearchSpace, sample
from sonarlab.types import ProfileBatch, Scan

if TYPE_CHECKING:
    from sonarlab.io.base import Log

__all__ = ["CandidateLog", "Candidates", "ScanTimes", "candidates"]

T = TypeVar("T")
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

_SECTOR_QUANTILE: Final = 0.995
"""The logs' sector half-width is this quantile of the pings' ``|angle_rad|``."""


@dataclass(frozen=True, slots=True, eq=False)
class ScanTimes:
    """The scans of a log under one half-angle: int64 arrays of their index and time bounds."""

    index: IntArray
    t_start_ns: IntArray
    t_end_ns: IntArray

    def holding(self, t_ns: npt.ArrayLike) -> IntArray:
        """Row of the scan whose closed interval holds each time, -1 where none does."""
        t = np.asarray(t_ns, dtype=np.int64)
        row = np.searchsorted(self.t_start_ns, t, side="right") - 1
        ok = (row >= 0) & (t <= self.t_end_ns[np.clip(row, 0, None)]) if self.t_start_ns.size else row < -1
        return np.where(ok, row, -1).astype(np.int64)


@dataclass(frozen=True, slots=True, eq=False)
class CandidateLog:
    """One log's scans and every candidate configuration's eps on them.

    Attributes:
        sha256: The log's SHA-256.
        path: Its path as opened.
        scans: The scans under each half-angle of the space (None: no crop).
        eps: Per configuration of :attr:`Candidates.configurations`, eps of each scan of
            ``scans[configuration.half_angle_deg]`` (NaN where a half has too few pings).
    """

    sha256: str
    path: str
    scans: Mapping[float | None, ScanTimes]
    eps: tuple[FloatArray, ...]


@dataclass(frozen=True, slots=True, eq=False)
class Candidates:
    """The configurations of a search, each fitted on the bottom data and replayed on every log.

    Made by :func:`candidates`; :func:`select` scores them against labels (as often as wanted,
    e.g. with more labels each time). ``models[i]`` is the bottom model of
    ``configurations[i]`` (its ``options.divergence`` set), exactly what
    :func:`sonarlab.fit_bottom` fits on the same bottom scans with the same settings.
    """

    configurations: tuple[Configuration, ...]
    models: tuple[BottomModel, ...]
    logs: tuple[CandidateLog, ...]
    space: SearchSpace
    space_size: int
    budget: int
    seed: int
    bottom: Mapping[str, Any]

    def eps(self, configuration: int, log: int, t_ns: npt.ArrayLike) -> FloatArray:
        """Eps of configuration ``configuration`` on log ``log`` at the scans holding ``t_ns`` (NaN: none)."""
        cl = self.logs[log]
        row = cl.scans[self.configurations[configuration].half_angle_deg].holding(t_ns)
        values = cl.eps[configuration]
        return np.where(row >= 0, values[np.clip(row, 0, None)] if values.size else np.nan, np.nan)


def _pick(scans: Sequence[Scan] | Any, lo: int | None, hi: int | None) -> list[Scan]:
    return [s for s in scans if (lo is None or s.index >= lo) and (hi is None or s.index < hi)]


def _sector_deg(angle_sets: Sequence[FloatArray]) -> float:
    values = np.concatenate([np.abs(a) for a in angle_sets if a.size]) if angle_sets else np.zeros(0)
    if values.size == 0:
        raise ConfigError("the logs hold no pings", hint="tune on logs with scans of the pipe")
    return float(np.degrees(np.quantile(values, _SECTOR_QUANTILE)))


def candidates(
    logs: Sequence[Log],
    bottom: Log,
    *,
    bottom_scans: tuple[int | None, int | None] | None = None,
    bottom_start_ns: int | None = None,
    bottom_stop_ns: int | None = None,
    space: SearchSpace | None = None,
    budget: int = 200,
    seed: int = 0,
    alpha: float = DEFAULT_ALPHA,
    progress: bool = False,
) -> Candidates:
    """Fit every sampled configuration on the bottom data and compute its eps on every scan of the logs.

    Args:
        logs: The logs to tune on (their labels are joined later, by :func:`select`).
        bottom: A log of seabed without the pipe; p1 and the quantizers are fitted on it only.
        bottom_scans: A half-open range of its scan indices (as ``sonarlab scans`` lists them with
            no half-angle; with a half-angle the scans are cropped and re-indexed as
            :func:`sonarlab.fit_bottom` does); None: every scan.
        bottom_start_ns: Only its pings at or after this time.
        bottom_stop_ns: Only its pings before this time.
        space: The search space; None: :class:`SearchSpace` (every feature set of 1-3 features,
            every quantizer, L in 4, 8, 16, 32, every divergence, automatic half-angles).
        budget: Most configurations scored (>= 1); a larger space is sampled at random.
        seed: Seed of the draw and of the k-means codebooks.
        alpha: Additive smoothing of p1.
        progress: Progress bars on stderr.

    Returns:
        The :class:`Candidates`.

    Raises:
        ConfigError: no logs, a log given twice (by content), a budget < 1, or an empty space.
        ModelError: the bottom stretch holds no pings.
    """
    from tqdm import tqdm  # noqa: PLC0415

    if not logs:
        raise ConfigError("tune needs at least one log")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ConfigError(f"the budget must be an integer >= 1 configurations, got {budget!r}")
    seen: dict[str, str] = {}
    for i, log in enumerate(logs):
        first = seen.setdefault(log.sha256(), str(log.path))
        if len(seen) <= i:  # this log's SHA-256 was seen before
            raise ConfigError(
                f"{log.path} is the same log as {first} (the same SHA-256): its labels would count twice",
                hint="give each log once",
            )
    space = SearchSpace() if space is None else space
    lo, hi = bottom_scans if bottom_scans is not None else (None, None)

    def bottom_for(half_angle_deg: float | None) -> list[Scan]:
        rad = None if half_angle_deg is None else math.radians(half_angle_deg)
        return _pick(assemble_scans(bottom.pings(bottom_start_ns, bottom_stop_ns), rad), lo, hi)

    base = [s for s in bottom_for(None) if s.n_pings]
    if not base:
        raise ModelError(
            f"{bottom.path}: the bottom stretch holds no pings",
            hint="choose seabed scans with --scans START:STOP (see `sonarlab scans`)",
        )
    spec = FeatureSpec(names=FEATURE_NAMES).resolve([s.pings for s in base])

    # Every log read once: all seven features of every ping, and the columns scans are cut from.
    loaded: list[tuple[Log, FloatArray, ProfileBatch]] = []
    for log in tqdm(logs, desc="features", unit=" logs", disable=not progress, leave=False):
        feats: list[FloatArray] = []
        cols: list[ProfileBatch] = []
        for batch in log.profile_batches():
            if not len(batch):
                continue
            feats.append(profile_features(batch, spec))
            cols.append(batch)
        loaded.append((log, _stack(feats, len(FEATURE_NAMES)), _columns(cols)))
    if space.half_angles_deg is None:
        sector = _sector_deg([c.angle_rad for _, _, c in loaded])
        auto = [round(sector * f, 1) for f in AUTO_HALF_ANGLE_FRACTIONS]
        space = replace(space, half_angles_deg=(None, *(a for a in auto if a > 0)))
    assert space.half_angles_deg is not None
    configs = sample(space, budget, seed)

    # Per half-angle: each log's scans (positions of their pings) and the bottom training pings.
    layouts: dict[float | None, list[_Layout]] = {}
    bottoms: dict[float | None, tuple[FloatArray, tuple[ScanRef, ...]]] = {}
    for h in dict.fromkeys((None, *space.half_angles_deg)):  # the whole sector: labels join there
        layouts[h] = [_layout(feats, cols, h) for _, feats, cols in loaded]
        scans = [s for s in (base if h is None else bottom_for(h)) if s.n_pings]
        if not scans:
            raise ModelError(f"{bottom.path}: the bottom stretch holds no pings within ±{h:g}°")
        x = np.concatenate([profile_features(s.pings, spec) for s in scans])
        bottoms[h] = (x, tuple(ScanRef(s.index, s.t_start_ns, s.t_end_ns, s.n_pings) for s in scans))

    column = {name: i for i, name in enumerate(FEATURE_NAMES)}
    models: list[BottomModel | None] = [None] * len(configs)
    eps: list[list[FloatArray | None]] = [[None] * len(configs) for _ in loaded]
    by_group: dict[Group, list[int]] = {}
    for i, c in enumerate(configs):
        by_group.setdefault((c.features, c.quantizer, c.n_symbols, c.half_angle_deg), []).append(i)
    sha, path = bottom.sha256(), str(bottom.path)
    for (fs, kind, n_symbols, h), members in tqdm(
        by_group.items(), desc="configurations", unit=" groups", disable=not progress, leave=False
    ):
        cols_of = [column[f] for f in fs]
        x, refs = bottoms[h]
        q = make_quantizer(kind, n_symbols, seed=seed)
        # In C order, as a fit's features are: numpy's sums depend on the memory layout.
        train = np.ascontiguousarray(x[:, cols_of])
        counts = np.bincount(q.fit_transform(train), minlength=n_symbols).astype(np.int64)
        p1 = np.asarray((counts + alpha) / (int(counts.sum()) + n_symbols * alpha), dtype=np.float64)
        prov = Provenance(sha, path, refs, int(counts.sum()))
        group_models = {
            i: BottomModel(
                replace(spec, names=fs),
                q,
                p1,
                counts,
                float(alpha),
                CriterionOptions(configs[i].divergence),
                prov,
            )
            for i in members
        }
        for i, m in group_models.items():
            models[i] = m
        for k, lay in enumerate(layouts[h]):
            symbols = (
                q.transform(np.ascontiguousarray(lay.features[:, cols_of]))
                if lay.features.shape[0]
                else np.zeros(0, np.int64)
            )
            c_pos, c_neg = half_counts(lay.angle_rad, symbols, lay.lengths, n_symbols)
            for i, m in group_models.items():
                eps[k][i] = m.evaluate_counts(c_pos, c_neg, scan_index=lay.index, complete=lay.complete).eps
    cand_logs = tuple(
        CandidateLog(
            sha256=log.sha256(),
            path=str(log.path),
            scans={h: lay[k].times for h, lay in layouts.items()},
            eps=tuple(_filled(eps[k])),
        )
        for k, (log, _, _) in enumerate(loaded)
    )
    bottom_info = {
        "sha256": sha,
        "path": path,
        "scans": None if bottom_scans is None else list(bottom_scans),
        "start_ns": bottom_start_ns,
        "stop_ns": bottom_stop_ns,
        "features": spec.to_dict(),
        "alpha": alpha,
    }
    return Candidates(
        configurations=tuple(configs),
        models=tuple(_filled(models)),
        logs=cand_logs,
        space=space,
        space_size=space.size(),
        budget=budget,
        seed=seed,
        bottom=bottom_info,
    )


def _filled(values: list[T | None]) -> list[T]:
    """The values, every one of which the loop over the groups has set."""
    out = [v for v in values if v is not None]
    assert len(out) == len(values), "a configuration was left out of its group"
    return out


def _stack(parts: list[FloatArray], width: int) -> FloatArray:
    return np.concatenate(parts) if parts else np.zeros((0, width))


def _columns(batches: list[ProfileBatch]) -> ProfileBatch:
    """The per-ping columns scan assembly reads, of all batches, with no samples."""

    def cat(name: str, dtype: type[Any]) -> npt.NDArray[Any]:
        arrays = [getattr(b, name) for b in batches]
        return np.concatenate(arrays).astype(dtype, copy=False) if arrays else np.zeros(0, dtype)

    n = sum(len(b) for b in batches)
    return ProfileBatch(
        t_ns=cat("t_ns", np.int64),
        angle_rad=cat("angle_rad", np.float64),
        range_start_m=cat("range_start_m", np.float32),
        range_step_m=cat("range_step_m", np.float32),
        n_samples=cat("n_samples", np.int32),
        intensities=np.zeros((n, 0), np.uint8),
        raw_angle_unit=batches[0].raw_angle_unit if batches else "rad",
    )


@dataclass(frozen=True, slots=True, eq=False)
class _Layout:
    """A log's scans under one half-angle, with the features and angles of their pings in order."""

    times: ScanTimes
    index: IntArray
    complete: BoolArray
    lengths: IntArray
    features: FloatArray
    angle_rad: FloatArray


def _layout(features: FloatArray, cols: ProfileBatch, half_angle_deg: float | None) -> _Layout:
    rad = None if half_angle_deg is None else math.radians(half_angle_deg)
    spans = list(scan_spans([cols], rad)) if len(cols) else []
    parts = [np.arange(s.first, s.last + 1, dtype=np.int64) if s.keep is None else s.keep for s in spans]
    pos = np.concatenate(parts) if parts else np.zeros(0, np.int64)
    index = np.array([s.index for s in spans], dtype=np.int64)
    times = ScanTimes(
        index,
        np.array([s.t_start_ns for s in spans], dtype=np.int64),
        np.array([s.t_end_ns for s in spans], dtype=np.int64),
    )
    return _Layout(
        times=times,
        index=index,
        complete=np.array([s.complete for s in spans], dtype=bool),
        lengths=np.array([s.n_pings for s in spans], dtype=np.int64),
        features=features[pos],
        angle_rad=cols.angle_rad[pos],
    )
