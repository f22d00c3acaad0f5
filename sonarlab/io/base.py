"""The surface every log reader shares: :class:`Log`.

A reader subclasses :class:`Log` and implements :meth:`Log._read`, a generator of
:class:`~sonarlab.types.PingBatch` over the whole file that reports what it skips through
:meth:`Log._problem`. Time filtering, the one-pass summary of :meth:`Log.info` and the table of
:meth:`Log.ping_table` are built here once for all formats.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, ClassVar, Self, TypeVar

import numpy as np

from sonarlab.config import parse_mounting
from sonarlab.errors import ConfigError, DataWarning, LogFormatError, locate
from sonarlab.types import (
    AngleUnit,
    FieldMapping,
    LogFormat,
    LogInfo,
    Mounting,
    PingBatch,
    Problem,
    ProblemKind,
    ProfileBatch,
    TimeSource,
    TopicInfo,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["DEFAULT_SPEED_OF_SOUND", "Log", "file_sha256"]

DEFAULT_SPEED_OF_SOUND = 1500.0
"""m/s: the speed of sound when neither the caller nor the log gives one."""

_HASH_BLOCK = 1 << 20


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, hex; read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as f:
        while block := f.read(_HASH_BLOCK):
            digest.update(block)
    return digest.hexdigest()


class Log(ABC):
    """A sonar log opened for reading; use :func:`sonarlab.open_log` to get one.

    Iterating :meth:`pings` streams the file: memory does not grow with its length. A reader
    re-reads the file on every call, so a ``Log`` holds no ping data between calls.
    """

    format: ClassVar[LogFormat]

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None,
        mapping: FieldMapping | None,
        topic: str | None,
        speed_of_sound: float,
        progress: bool,
    ) -> None:
        self.path = Path(path)
        # Without a mounting from the caller, a reader may take one the log stores.
        self.mounting_given = mounting is not None
        self.mounting = Mounting() if mounting is None else mounting
        self.mapping = mapping
        self.topic = topic
        self.speed_of_sound = speed_of_sound
        self.progress = progress
        self._info: LogInfo | None = None
        self._sha256: str | None = None
        self._problems: list[Problem] = []

    # -- what a reader provides -------------------------------------------------------------

    @abstractmethod
    def _read(self) -> Iterator[PingBatch]:
        """Yield every ping of the file in order, calling :meth:`_problem` for what is skipped."""

    @property
    @abstractmethod
    def time_source(self) -> TimeSource:
        """Where this log's ping times come from."""

    @property
    @abstractmethod
    def raw_angle_unit(self) -> AngleUnit:
        """The unit of the device angles in this log."""

    def _topics(self) -> tuple[TopicInfo, ...]:
        return ()

    def _metadata(self) -> dict[str, str]:
        return {}

    def _identity(self) -> tuple[str, int]:
        """SHA-256 (hex) and size in bytes of the log's content; a log that is a folder overrides it."""
        return file_sha256(self.path), self.path.stat().st_size

    # -- shared behaviour -------------------------------------------------------------------

    def _problem(
        self,
        kind: ProblemKind,
        message: str,
        *,
        count: int = 1,
        offset: int | None = None,
        line: int | None = None,
        topic: str | None = None,
    ) -> None:
        """Record something skipped or salvaged and warn about it (:class:`DataWarning`)."""
        problem = Problem(kind=kind, message=message, count=count, offset=offset, line=line, topic=topic)
        self._problems.append(problem)
        where = locate(self.path, line=line, offset=offset)
        warnings.warn(f"{where}: {message}", DataWarning, stacklevel=3)

    def pings(self, start_ns: int | None = None, stop_ns: int | None = None) -> Iterator[PingBatch]:
        """Stream the log's pings as batches, optionally only those in ``[start_ns, stop_ns)``.

        Raises:
            LogFormatError: the file is malformed where nothing can be salvaged.
        """
        self._problems = []
        yield from in_window(self._read(), start_ns, stop_ns)

    def profile_batches(
        self, start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[ProfileBatch]:
        """Internal, replay's path: the batches of :meth:`pings` as :class:`~sonarlab.types.ProfileBatch`.

        Here views of each batch's columns; a reader that can hand over the samples in their
        logged integer type, sparing their float32 conversion, overrides it
        (:meth:`sonarlab.io.mcap.McapLog.profile_batches`).

        Raises:
            LogFormatError: as :meth:`pings`.
        """
        return (ProfileBatch.of(batch) for batch in self.pings(start_ns, stop_ns))

    def _apply_stored(self, stored: Mapping[str, str]) -> None:
        """Take the mounting and speed of sound that a log written by sonarlab records.

        The stored mounting applies unless the caller gave one; the stored speed of sound unless
        the caller changed the default (:data:`DEFAULT_SPEED_OF_SOUND`).

        Raises:
            LogFormatError: the stored mounting does not parse.
        """
        text = stored.get("mounting")
        if text and not self.mounting_given:
            try:
                self.mounting = parse_mounting(text)
            except ConfigError as err:
                raise LogFormatError(
                    f"the mounting the log stores, {text!r}, does not parse ({err.message})",
                    path=self.path,
                    hint="give the mounting yourself (--mounting zero=..,direction=..,unit=..)",
                ) from err
        speed = stored.get("speed_of_sound")
        if speed and self.speed_of_sound == DEFAULT_SPEED_OF_SOUND:
            try:
                value = float(speed)
            except ValueError:
                value = math.nan
            if math.isfinite(value) and value > 0:
                self.speed_of_sound = value

    def sha256(self) -> str:
        """SHA-256 of the log's content (hex), its identity; hashes the bytes, reads no pings."""
        if self._info is not None:
            return self._info.sha256
        if self._sha256 is None:
            self._sha256 = self._identity()[0]
        return self._sha256

    @property
    def problems(self) -> tuple[Problem, ...]:
        """What the last full or partial pass skipped or salvaged."""
        return tuple(self._problems)

    def info(self) -> LogInfo:
        """Summarize the log in one streaming pass (cached after the first call)."""
        if self._info is not None:
            return self._info
        n = 0
        t_min = t_max = None
        s_min, s_max = np.iinfo(np.int32).max, 0
        a_min, a_max = np.inf, -np.inf
        steps: list[float] = []
        for batch in self.pings():
            n += len(batch)
            lo, hi = int(batch.t_ns.min()), int(batch.t_ns.max())
            t_min = lo if t_min is None else min(t_min, lo)
            t_max = hi if t_max is None else max(t_max, hi)
            s_min = min(s_min, int(batch.n_samples.min()))
            s_max = max(s_max, int(batch.n_samples.max()))
            a_min = min(a_min, float(batch.angle_rad.min()))
            a_max = max(a_max, float(batch.angle_rad.max()))
            finite = batch.range_step_m[np.isfinite(batch.range_step_m)]
            if finite.size:
                steps.append(float(np.median(finite)))
        sha256, size_bytes = self._identity()
        self._info = LogInfo(
            path=str(self.path),
            format=self.format,
            sha256=sha256,
            size_bytes=size_bytes,
            n_pings=n,
            t_start_ns=t_min,
            t_end_ns=t_max,
            time_source=self.time_source,
            raw_angle_unit=self.raw_angle_unit,
            mounting=self.mounting,
            n_samples_min=s_min if n else 0,
            n_samples_max=s_max,
            angle_min_rad=a_min if n else float("nan"),
            angle_max_rad=a_max if n else float("nan"),
            range_step_m=float(np.median(steps)) if steps else float("nan"),
            topics=self._topics(),
            problems=self.problems,
            metadata=self._metadata(),
        )
        return self._info

    def ping_table(
        self, start_ns: int | None = None, stop_ns: int | None = None, *, samples: bool = True
    ) -> pd.DataFrame:
        """All pings (or those in ``[start_ns, stop_ns)``) as a DataFrame, one row per ping.

        Columns: ``t_ns``, ``raw_angle``, ``angle_rad``, ``angle_deg``, ``range_start_m``,
        ``range_step_m``, ``n_samples``, ``gain``, ``frequency_hz`` and, with ``samples``, one float32
        column per sample ``s0 .. s{max-1}`` (NaN past a ping's ``n_samples``). This loads the
        selection whole; use :meth:`pings` to stream.
        """
        batches = list(self.pings(start_ns, stop_ns))
        batch = PingBatch.concat(batches) if batches else PingBatch.empty(self.raw_angle_unit)
        return ping_frame(batch, samples=samples)

    def close(self) -> None:  # noqa: B027 - readers that hold nothing need not override it
        """Release the reader's resources (readers open files per call, so this is cheap)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.format} {str(self.path)!r}>"


_Batch = TypeVar("_Batch", PingBatch, ProfileBatch)


def in_window(batches: Iterable[_Batch], start_ns: int | None, stop_ns: int | None) -> Iterator[_Batch]:
    """The pings of ``batches`` in ``[start_ns, stop_ns)`` (None: unbounded on that side).

    A batch wholly inside is passed on as it is, one partly inside as the pings inside it, and
    one with no ping inside (or empty) is left out.
    """
    for batch in batches:
        if start_ns is None and stop_ns is None:
            if len(batch):
                yield batch
            continue
        keep = np.ones(len(batch), dtype=bool)
        if start_ns is not None:
            keep &= batch.t_ns >= start_ns
        if stop_ns is not None:
            keep &= batch.t_ns < stop_ns
        if keep.all():
            if len(batch):
                yield batch
        elif keep.any():
            yield batch.take(keep)


def ping_frame(batch: PingBatch, *, samples: bool) -> pd.DataFrame:
    """A :class:`PingBatch` as a DataFrame (see :meth:`Log.ping_table` for the columns)."""
    import pandas as pd_  # noqa: PLC0415 - pandas is only needed for tables

    n = len(batch)
    nan = np.full(n, np.nan, np.float32)
    cols: dict[str, object] = {
        "t_ns": batch.t_ns,
        "raw_angle": batch.raw_angle,
        "angle_rad": batch.angle_rad,
        "angle_deg": np.degrees(batch.angle_rad),
        "range_start_m": batch.range_start_m,
        "range_step_m": batch.range_step_m,
        "n_samples": batch.n_samples,
        "gain": nan if batch.gain is None else batch.gain,
        "frequency_hz": nan if batch.frequency_hz is None else batch.frequency_hz,
    }
    frame = pd_.DataFrame(cols)
    if samples and batch.max_samples:
        names = [f"s{i}" for i in range(batch.max_samples)]
        block = pd_.DataFrame(batch.intensities, columns=names, copy=False)
        frame = pd_.concat([frame, block], axis=1)
    frame.attrs["raw_angle_unit"] = batch.raw_angle_unit
    return frame
