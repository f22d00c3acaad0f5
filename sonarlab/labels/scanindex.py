"""The scans of a log for the annotator: spans and summaries at once, pings on demand.

A person marks a thousand scans one at a time, in an order of their choosing, and goes back
and forth. Holding every scan's pings for that would take the memory of the whole decoded log
(80 MB for a thousand scans of 40 pings of 500 samples, gigabytes for long Ping360 dives), and a
log reader only streams. So :meth:`ScanIndex.build` reads the log once, streaming: each scan, as
:func:`sonarlab.assemble_scans` makes it, is summarised (its time span, sector, echo band and
colour scale) and its pings are appended to a spill file in a temporary folder (intensities in
their logged integer type when that holds them exactly, else float32); only the summaries stay
in memory. ``index[i]`` reads scan ``i`` back from the file, and keeps the last few read. The
file is removed by :meth:`ScanIndex.close` (or when the index is garbage-collected).
:meth:`ScanIndex.of` indexes scans already in memory, without a file.

Memory for a session is the summaries (a few hundred bytes a scan), the scan assembler's
look-ahead while building, and the scans cached: see ``benchmarks/bench_annotate.py``.
"""

from __future__ import annotations

import math
import os
import tempfile
import weakref
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal, overload

import numpy as np
import numpy.typing as npt

from sonarlab.labels.echo import EchoBand, colour_limits, echo_band
from sonarlab.types import PingBatch, Scan

if TYPE_CHECKING:
    from types import TracebackType

    from sonarlab.io.base import Log
    from sonarlab.types import AngleUnit, BoundaryReason

__all__ = ["ScanIndex", "ScanSummary"]

_CACHED: Final = 4
"""Scans kept after reading them back (the one shown, its neighbours, one spare)."""
_COLUMNS: Final = ("t_ns", "raw_angle", "angle_rad", "range_start_m", "range_step_m", "n_samples")
_OPTIONAL: Final = ("gain", "frequency_hz", "log_time_ns", "ping_index")


@dataclass(frozen=True, slots=True)
class ScanSummary:
    """One scan without its pings: what the annotator needs to list, order and frame it.

    Attributes:
        index: ``Scan.index``.
        t_start_ns: ``Scan.t_start_ns``.
        t_end_ns: ``Scan.t_end_ns``.
        n_pings: Pings in the scan.
        direction: ``Scan.direction``.
        complete: ``Scan.complete``.
        start_reason: ``Scan.start_reason``.
        end_reason: ``Scan.end_reason``.
        angle_min_rad: Smallest ping angle.
        angle_max_rad: Largest ping angle.
        angle_step_rad: Median angular step between neighbouring pings (NaN for one ping).
        band: Where the returns are (:func:`sonarlab.labels.echo.echo_band`).
        vmin: Low end of the scan's colour scale (:func:`sonarlab.labels.echo.colour_limits`).
        vmax: High end.
    """

    index: int
    t_start_ns: int
    t_end_ns: int
    n_pings: int
    direction: int
    complete: bool
    start_reason: BoundaryReason
    end_reason: BoundaryReason
    angle_min_rad: float
    angle_max_rad: float
    angle_step_rad: float
    band: EchoBand
    vmin: float
    vmax: float

    @property
    def middle_ns(self) -> int:
        """The middle of the scan's time span, where the annotator stores its label."""
        return self.t_start_ns + (self.t_end_ns - self.t_start_ns) // 2

    @staticmethod
    def of(scan: Scan) -> ScanSummary:
        """Summarise a scan (it must hold at least one ping)."""
        angles = np.sort(scan.pings.angle_rad)
        steps = np.diff(angles)
        steps = steps[steps > 0]
        band = echo_band(scan)
        vmin, vmax = colour_limits(scan, band)
        return ScanSummary(
            index=scan.index,
            t_start_ns=scan.t_start_ns,
            t_end_ns=scan.t_end_ns,
            n_pings=scan.n_pings,
            direction=scan.direction,
            complete=scan.complete,
            start_reason=scan.start_reason,
            end_reason=scan.end_reason,
            angle_min_rad=float(angles[0]),
            angle_max_rad=float(angles[-1]),
            angle_step_rad=float(np.median(steps)) if steps.size else math.nan,
            band=band,
            vmin=vmin,
            vmax=vmax,
        )


@dataclass(frozen=True, slots=True)
class _Stored:
    """Where one scan's columns are in the spill file: ``(name, dtype, shape, offset)`` each."""

    columns: tuple[tuple[str, str, tuple[int, ...], int], ...]
    integral: bool


def _compact(values: npt.NDArray[np.float32], n_samples: npt.NDArray[np.int32]) -> npt.NDArray[Any]:
    """The intensities in the smallest type that holds them exactly (NaN past ``n_samples``)."""
    width = int(n_samples.max(initial=0))
    values = values[:, :width]
    inside = np.arange(width)[None, :] < n_samples[:, None]
    held = values[inside]
    exact = (
        held.size > 0
        and bool(np.isfinite(held).all())
        and not np.isfinite(values[~inside]).any()
        and bool((held == np.round(held)).all())
        and float(held.min()) >= 0
    )
    if exact:
        top = float(held.max())
        for dtype in (np.uint8, np.uint16):
            if top <= np.iinfo(dtype).max:
                return np.where(inside, values, 0).astype(dtype)
    return np.ascontiguousarray(values, dtype=np.float32)


class ScanIndex(Sequence[Scan]):
    """A log's scans, summarised in memory, their pings read on demand (see the module docs).

    Build with :meth:`build` (from a log, streaming) or :meth:`of` (from scans in memory).
    ``index[i]`` is the ``i``-th scan in time order; ``index.summaries[i]`` its summary.
    """

    def __init__(
        self,
        summaries: Sequence[ScanSummary],
        *,
        scans: Sequence[Scan] | None = None,
        spill: Path | None = None,
        stored: Sequence[_Stored] = (),
        raw_angle_unit: AngleUnit = "rad",
    ) -> None:
        self.summaries: tuple[ScanSummary, ...] = tuple(summaries)
        self._scans = None if scans is None else list(scans)
        self._spill = spill
        self._stored = list(stored)
        self._unit: AngleUnit = raw_angle_unit
        self._cache: OrderedDict[int, Scan] = OrderedDict()
        self.t_start_ns = np.array([s.t_start_ns for s in self.summaries], dtype=np.int64)
        self.t_end_ns = np.array([s.t_end_ns for s in self.summaries], dtype=np.int64)
        self._finalizer = None if spill is None else weakref.finalize(self, _remove, spill)

    # -- building ----------------------------------------------------------------------------------

    @classmethod
    def of(cls, scans: Iterable[Scan]) -> ScanIndex:
        """Index scans already in memory (they are kept as they are; nothing is written).

        Raises:
            ValueError: if a scan holds no pings.
        """
        held = list(scans)
        for scan in held:
            if scan.n_pings == 0:
                raise ValueError(f"scan {scan.index} has no pings")
        unit = held[0].pings.raw_angle_unit if held else "rad"
        return cls([ScanSummary.of(s) for s in held], scans=held, raw_angle_unit=unit)

    @classmethod
    def build(
        cls,
        log: Log,
        half_angle_rad: float | None = None,
        *,
        directory: str | os.PathLike[str] | None = None,
    ) -> ScanIndex:
        """Read a log once, streaming, into an index with its pings spilled to a temporary file.

        Args:
            log: The log (its reader's progress bar shows the pass).
            half_angle_rad: As for :func:`sonarlab.assemble_scans`.
            directory: Where the spill file goes (default: the system's temporary folder).

        Returns:
            The index; close it (or use it as a context manager) to remove the file.

        Raises:
            LogFormatError: as :func:`sonarlab.assemble_scans` while reading the log.
        """
        from sonarlab.scans import assemble_scans  # noqa: PLC0415

        fd, name = tempfile.mkstemp(prefix="sonarlab-scans-", suffix=".bin", dir=directory)
        spill = Path(name)
        summaries: list[ScanSummary] = []
        stored: list[_Stored] = []
        unit: AngleUnit = log.raw_angle_unit
        try:
            with os.fdopen(fd, "wb") as f:
                for scan in assemble_scans(log.pings(), half_angle_rad):
                    summaries.append(ScanSummary.of(scan))
                    stored.append(_write(f, scan.pings))
                    unit = scan.pings.raw_angle_unit
        except BaseException:
            _remove(spill)
            raise
        return cls(summaries, spill=spill, stored=stored, raw_angle_unit=unit)

    # -- reading -----------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.summaries)

    @overload
    def __getitem__(self, i: int) -> Scan: ...
    @overload
    def __getitem__(self, i: slice) -> Sequence[Scan]: ...
    def __getitem__(self, i: int | slice) -> Scan | Sequence[Scan]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        k = i + n if i < 0 else i
        if not 0 <= k < n:
            raise IndexError(f"scan position {i} out of range (the index holds {n} scans)")
        if self._scans is not None:
            return self._scans[k]
        cached = self._cache.get(k)
        if cached is not None:
            self._cache.move_to_end(k)
            return cached
        scan = self._read(k)
        self._cache[k] = scan
        while len(self._cache) > _CACHED:
            self._cache.popitem(last=False)
        return scan

    def __iter__(self) -> Iterator[Scan]:
        for k in range(len(self)):
            yield self[k]

    def position_of(self, t_ns: int) -> int | None:
        """The position of the scan whose span ``[t_start_ns, t_end_ns]`` holds ``t_ns``, or None."""
        k = int(np.searchsorted(self.t_start_ns, t_ns, side="right")) - 1
        if k >= 0 and t_ns <= int(self.t_end_ns[k]):
            return k
        return None

    @property
    def spill_path(self) -> Path | None:
        """The spill file (None for an index of scans in memory, or once closed)."""
        return self._spill

    def _read(self, k: int) -> Scan:
        spill = self._spill
        if spill is None:
            raise ValueError("the scan index is closed")
        entry = self._stored[k]
        arrays: dict[str, npt.NDArray[Any]] = {}
        with spill.open("rb") as f:
            for name, dtype, shape, offset in entry.columns:
                count = int(np.prod(shape)) if shape else 1
                f.seek(offset)
                arrays[name] = np.fromfile(f, dtype=np.dtype(dtype), count=count).reshape(shape)
        values = arrays.pop("intensities")
        n_samples = arrays["n_samples"].astype(np.int32)
        if entry.integral:
            inside = np.arange(values.shape[1])[None, :] < n_samples[:, None]
            values = np.where(inside, values.astype(np.float32), np.float32(np.nan))
        s = self.summaries[k]
        pings = PingBatch(
            t_ns=arrays["t_ns"],
            raw_angle=arrays["raw_angle"],
            angle_rad=arrays["angle_rad"],
            range_start_m=arrays["range_start_m"],
            range_step_m=arrays["range_step_m"],
            n_samples=n_samples,
            intensities=values.astype(np.float32, copy=False),
            raw_angle_unit=self._unit,
            **{name: arrays.get(name) for name in _OPTIONAL},
        )
        direction: Literal[1, -1] = 1 if s.direction >= 0 else -1
        return Scan(
            index=s.index,
            t_start_ns=s.t_start_ns,
            t_end_ns=s.t_end_ns,
            pings=pings,
            direction=direction,
            complete=s.complete,
            start_reason=s.start_reason,
            end_reason=s.end_reason,
        )

    # -- closing -----------------------------------------------------------------------------------

    def close(self) -> None:
        """Remove the spill file (an index of scans in memory has none); reading then fails."""
        self._cache.clear()
        if self._finalizer is not None:
            self._finalizer()
        self._spill = None

    def __enter__(self) -> ScanIndex:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _write(f: Any, pings: PingBatch) -> _Stored:
    """Append a scan's ping columns to the spill file; where they went."""
    columns: list[tuple[str, str, tuple[int, ...], int]] = []

    def put(name: str, array: npt.NDArray[Any]) -> None:
        array = np.ascontiguousarray(array)
        columns.append((name, array.dtype.str, tuple(array.shape), f.tell()))
        f.write(array.tobytes())

    for name in _COLUMNS:
        put(name, getattr(pings, name))
    for name in _OPTIONAL:
        value = getattr(pings, name)
        if value is not None:
            put(name, value)
    values = _compact(pings.intensities, pings.n_samples)
    put("intensities", values)
    return _Stored(tuple(columns), integral=values.dtype != np.float32)


def _remove(path: Path) -> None:
    path.unlink(missing_ok=True)
