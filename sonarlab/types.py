"""Value types shared by every part of sonarlab.

Frozen dataclasses with no logic beyond checking and normalizing their fields. Units are in the
field names: ``t_ns`` (int nanoseconds since the Unix epoch), ``angle_rad``, ``range_step_m``.
This module imports nothing of sonarlab.

The scan angle convention (Barat & Rendas, Fig. 2): ``angle_rad = 0`` is the sonar axis, normally
the vertical below the vehicle; positive angles are to starboard; values wrap into [-pi, pi).
"""

from __future__ import annotations

from collections.abc import Mapping as MappingABC
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal, TypeVar, get_args

import numpy as np
import numpy.typing as npt

__all__ = [
    "AngleUnit",
    "BoundaryReason",
    "FieldMapping",
    "LogFormat",
    "LogInfo",
    "Mounting",
    "PingBatch",
    "Problem",
    "ProblemKind",
    "Scan",
    "TimeSource",
    "TimeUnit",
    "TopicInfo",
]

AngleUnit = Literal["rad", "deg", "grad", "tritech"]
"""Device angle units: radians, degrees, gradians (400 per turn, Ping360), Tritech steps (6400)."""
TimeUnit = Literal["ns", "us", "ms", "s", "iso"]
"""Units of a time column: integer or decimal counts since the Unix epoch, or ISO 8601 text."""
TimeSource = Literal["header", "log", "synthesized"]
"""Where ``t_ns`` came from: the message header stamp, the log's receive time, or a ping rate."""
ProblemKind = Literal["truncated", "corrupt", "skipped"]
LogFormat = Literal["csv", "mcap", "rosbag1", "rosbag2", "pingviewer", "parquet"]
BoundaryReason = Literal["log", "reversal", "wrap", "gap", "jump", "settings"]
"""Why a scan starts or ends: log start/end, sweep reversal, turn wrap, time gap, a jump of the head
(the sector re-commanded), settings change."""
BadRowPolicy = Literal["raise", "skip"]

ANGLE_UNITS: tuple[AngleUnit, ...] = get_args(AngleUnit)
TIME_UNITS: tuple[TimeUnit, ...] = get_args(TimeUnit)
TIME_SOURCES: tuple[TimeSource, ...] = get_args(TimeSource)

FloatArray = npt.NDArray[np.float64]
NumT = TypeVar("NumT", bound=np.generic)


def _column(name: str, value: object, dtype: type[np.generic], n: int | None) -> npt.NDArray[np.generic]:
    arr = np.ascontiguousarray(value, dtype=dtype)
    if arr.ndim != 1:
        msg = f"PingBatch.{name} must be one-dimensional, got shape {arr.shape}"
        raise ValueError(msg)
    if n is not None and arr.shape[0] != n:
        msg = f"PingBatch.{name} has {arr.shape[0]} values for {n} pings"
        raise ValueError(msg)
    return arr


@dataclass(frozen=True, slots=True, eq=False)
class PingBatch:
    """A columnar batch of pings, one row per ping.

    Attributes:
        t_ns: int64[n], ping times in ns since the Unix epoch.
        raw_angle: float64[n], head angle in the device's own unit (``raw_angle_unit``).
        angle_rad: float64[n], angle in the scan convention after the mounting, in [-pi, pi).
        range_start_m: float32[n], range of sample 0 in metres (NaN when the log does not say).
        range_step_m: float32[n], spacing of samples in metres (NaN when the log does not say).
        n_samples: int32[n], number of samples of each ping.
        intensities: float32[n, max_samples], raw values exactly as logged; NaN past each ping's
            ``n_samples`` (never invented).
        raw_angle_unit: Unit of ``raw_angle``.
        gain: Optional float32[n] gain setting as logged.
        frequency_hz: Optional float32[n] transmit frequency in Hz.
        log_time_ns: Optional int64[n] log (receive) times, kept beside ``t_ns`` when that is the
            message header stamp.
        ping_index: Optional int64[n] position of each ping in the stream it came from, set by
            whoever needs to find a ping again after scan assembly (replay does).
    """

    t_ns: npt.NDArray[np.int64]
    raw_angle: FloatArray
    angle_rad: FloatArray
    range_start_m: npt.NDArray[np.float32]
    range_step_m: npt.NDArray[np.float32]
    n_samples: npt.NDArray[np.int32]
    intensities: npt.NDArray[np.float32]
    raw_angle_unit: AngleUnit = "rad"
    gain: npt.NDArray[np.float32] | None = None
    frequency_hz: npt.NDArray[np.float32] | None = None
    log_time_ns: npt.NDArray[np.int64] | None = None
    ping_index: npt.NDArray[np.int64] | None = None

    def __post_init__(self) -> None:
        t = _column("t_ns", self.t_ns, np.int64, None)
        n = t.shape[0]
        setattr_ = object.__setattr__
        setattr_(self, "t_ns", t)
        for name, dtype in (
            ("raw_angle", np.float64),
            ("angle_rad", np.float64),
            ("range_start_m", np.float32),
            ("range_step_m", np.float32),
            ("n_samples", np.int32),
        ):
            setattr_(self, name, _column(name, getattr(self, name), dtype, n))
        for name in ("gain", "frequency_hz"):
            value = getattr(self, name)
            if value is not None:
                setattr_(self, name, _column(name, value, np.float32, n))
        for name in ("log_time_ns", "ping_index"):
            value = getattr(self, name)
            if value is not None:
                setattr_(self, name, _column(name, value, np.int64, n))
        inten = np.ascontiguousarray(self.intensities, dtype=np.float32)
        if inten.ndim != 2 or inten.shape[0] != n:
            msg = f"PingBatch.intensities must have shape ({n}, max_samples), got {inten.shape}"
            raise ValueError(msg)
        setattr_(self, "intensities", inten)
        if n and (self.n_samples.min() < 0 or self.n_samples.max() > inten.shape[1]):
            msg = (
                f"PingBatch.n_samples must lie in [0, {inten.shape[1]}] (the intensities' width), "
                f"got [{self.n_samples.min()}, {self.n_samples.max()}]"
            )
            raise ValueError(msg)
        if self.raw_angle_unit not in ANGLE_UNITS:
            msg = f"PingBatch.raw_angle_unit must be one of {ANGLE_UNITS}, got {self.raw_angle_unit!r}"
            raise ValueError(msg)

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def max_samples(self) -> int:
        """Width of ``intensities``: the largest sample count the batch can hold."""
        return int(self.intensities.shape[1])

    def take(self, index: npt.ArrayLike | slice) -> PingBatch:
        """Return the pings at ``index`` (an integer array, a boolean mask or a slice)."""
        idx = index if isinstance(index, slice) else np.asarray(index)

        def pick(a: npt.NDArray[NumT] | None) -> npt.NDArray[NumT] | None:
            return None if a is None else a[idx]

        return PingBatch(
            t_ns=self.t_ns[idx],
            raw_angle=self.raw_angle[idx],
            angle_rad=self.angle_rad[idx],
            range_start_m=self.range_start_m[idx],
            range_step_m=self.range_step_m[idx],
            n_samples=self.n_samples[idx],
            intensities=self.intensities[idx],
            raw_angle_unit=self.raw_angle_unit,
            gain=pick(self.gain),
            frequency_hz=pick(self.frequency_hz),
            log_time_ns=pick(self.log_time_ns),
            ping_index=pick(self.ping_index),
        )

    @staticmethod
    def empty(raw_angle_unit: AngleUnit = "rad", max_samples: int = 0) -> PingBatch:
        """A batch of no pings."""
        return PingBatch(
            t_ns=np.empty(0, np.int64),
            raw_angle=np.empty(0),
            angle_rad=np.empty(0),
            range_start_m=np.empty(0, np.float32),
            range_step_m=np.empty(0, np.float32),
            n_samples=np.empty(0, np.int32),
            intensities=np.empty((0, max_samples), np.float32),
            raw_angle_unit=raw_angle_unit,
        )

    @staticmethod
    def concat(batches: Sequence[PingBatch]) -> PingBatch:
        """Join batches in order; narrower intensity blocks are padded with NaN.

        Raises:
            ValueError: if ``batches`` is empty or their raw angle units differ.
        """
        if not batches:
            msg = "PingBatch.concat needs at least one batch"
            raise ValueError(msg)
        if len(batches) == 1:
            return batches[0]
        units = {b.raw_angle_unit for b in batches}
        if len(units) > 1:
            msg = f"cannot join batches with raw angle units {sorted(units)}"
            raise ValueError(msg)
        width = max(b.max_samples for b in batches)
        total = sum(len(b) for b in batches)
        inten = np.full((total, width), np.nan, dtype=np.float32)
        row = 0
        for b in batches:
            inten[row : row + len(b), : b.max_samples] = b.intensities
            row += len(b)

        def optional(name: str) -> npt.NDArray[np.float32] | None:
            parts = [getattr(b, name) for b in batches]
            if all(p is None for p in parts):
                return None
            return np.concatenate(
                [
                    np.full(len(b), np.nan, np.float32) if p is None else p
                    for b, p in zip(batches, parts, strict=True)
                ]
            )

        def integers(name: str) -> npt.NDArray[np.int64] | None:
            parts = [getattr(b, name) for b in batches]
            return None if any(p is None for p in parts) else np.concatenate(parts)

        return PingBatch(
            t_ns=np.concatenate([b.t_ns for b in batches]),
            raw_angle=np.concatenate([b.raw_angle for b in batches]),
            angle_rad=np.concatenate([b.angle_rad for b in batches]),
            range_start_m=np.concatenate([b.range_start_m for b in batches]),
            range_step_m=np.concatenate([b.range_step_m for b in batches]),
            n_samples=np.concatenate([b.n_samples for b in batches]),
            intensities=inten,
            raw_angle_unit=batches[0].raw_angle_unit,
            gain=optional("gain"),
            frequency_hz=optional("frequency_hz"),
            log_time_ns=integers("log_time_ns"),
            ping_index=integers("ping_index"),
        )


@dataclass(frozen=True, slots=True, eq=False)
class ProfileBatch:
    """Internal: the ping columns that scan assembly and the profile features read.

    Not part of the public API (it is not exported): a fast path inside sonarlab. Replay reads a
    log through it so that the samples need not be converted to float32 first: ``intensities``
    is either a :class:`PingBatch`'s float32 block (:meth:`of`, no copy), or the samples in the
    unsigned integer type the log stores them in (uint8 or uint16, exact in float32), holding
    0 past each ping's ``n_samples``. The other columns are those of :class:`PingBatch`. The
    fields are not checked: whoever builds one has the arrays from a checked source.
    """

    t_ns: npt.NDArray[np.int64]
    angle_rad: FloatArray
    range_start_m: npt.NDArray[np.float32]
    range_step_m: npt.NDArray[np.float32]
    n_samples: npt.NDArray[np.int32]
    intensities: npt.NDArray[Any]
    raw_angle_unit: AngleUnit = "rad"

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @staticmethod
    def of(pings: PingBatch) -> ProfileBatch:
        """The columns of ``pings`` (views, no copy)."""
        return ProfileBatch(
            t_ns=pings.t_ns,
            angle_rad=pings.angle_rad,
            range_start_m=pings.range_start_m,
            range_step_m=pings.range_step_m,
            n_samples=pings.n_samples,
            intensities=pings.intensities,
            raw_angle_unit=pings.raw_angle_unit,
        )

    def take(self, index: npt.ArrayLike) -> ProfileBatch:
        """The pings at ``index`` (an integer array or a boolean mask)."""
        idx = np.asarray(index)
        return ProfileBatch(
            t_ns=self.t_ns[idx],
            angle_rad=self.angle_rad[idx],
            range_start_m=self.range_start_m[idx],
            range_step_m=self.range_step_m[idx],
            n_samples=self.n_samples[idx],
            intensities=self.intensities[idx],
            raw_angle_unit=self.raw_angle_unit,
        )


@dataclass(frozen=True, slots=True, eq=False)
class Scan:
    """One sweep of the sector ``[-Theta, Theta]``.

    Attributes:
        index: 0-based position of the scan in the log, under the assembly settings used.
        t_start_ns: Time of the first ping.
        t_end_ns: Time of the last ping (the scan covers the closed interval).
        pings: The scan's pings, in time order.
        direction: +1 when the angle grows to starboard during the sweep, -1 otherwise.
        complete: True when the scan is a whole sweep (see :func:`sonarlab.assemble_scans`).
        start_reason: Why the scan starts.
        end_reason: Why the scan ends.
    """

    index: int
    t_start_ns: int
    t_end_ns: int
    pings: PingBatch
    direction: Literal[1, -1]
    complete: bool
    start_reason: BoundaryReason = "log"
    end_reason: BoundaryReason = "log"

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            msg = f"Scan.direction must be +1 or -1, got {self.direction!r}"
            raise ValueError(msg)
        if self.t_end_ns < self.t_start_ns:
            msg = f"Scan {self.index} ends ({self.t_end_ns}) before it starts ({self.t_start_ns})"
            raise ValueError(msg)

    @property
    def n_pings(self) -> int:
        """Number of pings in the scan."""
        return len(self.pings)

    def contains(self, t_ns: int) -> bool:
        """Whether ``t_ns`` lies in ``[t_start_ns, t_end_ns]``."""
        return self.t_start_ns <= t_ns <= self.t_end_ns


@dataclass(frozen=True, slots=True)
class Mounting:
    """How device angles map to the scan convention.

    ``angle_rad = wrap(direction * (to_rad(raw, raw_unit) - to_rad(zero, unit)))``.

    Attributes:
        zero: The device angle of the sonar axis, in ``unit``.
        direction: +1 if device angles grow to starboard, -1 if they grow to port.
        unit: Unit of ``zero`` (and of the raw angles when the log does not say); ``None`` means
            the log's own unit.
    """

    zero: float = 0.0
    direction: Literal[1, -1] = 1
    unit: AngleUnit | None = None

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            msg = f"Mounting.direction must be 1 or -1, got {self.direction!r}"
            raise ValueError(msg)
        if self.unit is not None and self.unit not in ANGLE_UNITS:
            msg = f"Mounting.unit must be one of {', '.join(ANGLE_UNITS)}, got {self.unit!r}"
            raise ValueError(msg)
        if not np.isfinite(self.zero):
            msg = f"Mounting.zero must be a finite number, got {self.zero!r}"
            raise ValueError(msg)

    def describe(self) -> str:
        """The mounting in the CLI's ``zero=..,direction=..,unit=..`` syntax."""
        text = f"zero={self.zero:g},direction={self.direction}"
        return text if self.unit is None else f"{text},unit={self.unit}"


@dataclass(frozen=True, slots=True)
class FieldMapping:
    """Where a ping's parts are in a CSV row or a decoded message.

    Columns (CSV) or field paths (messages: dots, and ``[]`` for arrays of structs) are given by
    name; ``range_step_m`` and ``range_start_m`` may also be numbers. See ``docs/formats.md``.

    Attributes:
        type: Message type the mapping applies to (messages only).
        time: Time column or field; absent means times come from ``ping_rate_hz``.
        time_unit: Unit of ``time``.
        ping_rate_hz: Ping rate for logs without times; times are synthesized from ``start_ns``.
        start_ns: Time of the first ping when times are synthesized.
        angle: Angle column or field.
        angle_unit: Unit of ``angle``; inferred from a column name such as ``Angle (gradian)``.
        intensities: Column glob (``"Intensity Value *"``, natural numeric order) or field path.
        range_step_m: Sample spacing: a column or field name, or a number in metres.
        range_start_m: Range of the first sample: a column or field name, or a number in metres.
        n_samples: Column holding each ping's sample count (else: up to its last value).
        gain: Column holding the gain setting.
        frequency_hz: Column holding the transmit frequency in Hz.
        utc_offset_h: Hours to subtract from local wall-clock times to get UTC.
        on_bad_rows: ``raise`` (default) stops at the first malformed row; ``skip`` skips it, counts
            it in ``LogInfo.problems`` and warns.
    """

    type: str | None = None
    time: str | None = None
    time_unit: TimeUnit | None = None
    ping_rate_hz: float | None = None
    start_ns: int = 0
    angle: str | None = None
    angle_unit: AngleUnit | None = None
    intensities: str | None = None
    range_step_m: str | float | None = None
    range_start_m: str | float | None = None
    n_samples: str | None = None
    gain: str | None = None
    frequency_hz: str | None = None
    utc_offset_h: float | None = None
    on_bad_rows: BadRowPolicy = "raise"

    @staticmethod
    def keys() -> tuple[str, ...]:
        """Names of the mapping's keys, as accepted in dicts, TOML tables and ``--map``."""
        return tuple(f.name for f in fields(FieldMapping))

    def as_dict(self) -> dict[str, Any]:
        """The keys that are set (not None), for provenance and display."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}


@dataclass(frozen=True, slots=True)
class Problem:
    """Something a reader skipped or salvaged.

    Attributes:
        kind: ``truncated`` (the file ends early), ``corrupt`` (a record could not be decoded) or
            ``skipped`` (a record was left out on purpose, e.g. an unmapped message).
        message: What happened, in a sentence.
        count: How many records it concerns.
        offset: Byte offset where it starts, if known.
        line: 1-based line number (text files), if known.
        topic: The topic concerned, if any.
    """

    kind: ProblemKind
    message: str
    count: int = 1
    offset: int | None = None
    line: int | None = None
    topic: str | None = None


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One stream of messages in a log container.

    Attributes:
        name: The topic (or channel) name.
        message_type: Its message type as the log names it.
        message_count: How many messages it holds.
        t_start_ns: Log time of its first message.
        t_end_ns: Log time of its last message.
        adapter: What sonarlab reads it with, or None when it holds no sonar pings it knows.
    """

    name: str
    message_type: str
    message_count: int
    t_start_ns: int | None = None
    t_end_ns: int | None = None
    adapter: str | None = None


@dataclass(frozen=True, slots=True)
class LogInfo:
    """What a log holds, from one streaming pass over it.

    Attributes:
        path: The file as opened.
        format: The container format.
        sha256: SHA-256 of the file's bytes, hex: the log's identity (never its name).
        size_bytes: File size.
        n_pings: Pings read.
        t_start_ns: Time of the first ping (None when there are none).
        t_end_ns: Time of the last ping.
        time_source: Where ping times come from.
        raw_angle_unit: Unit of the device angles.
        mounting: The mounting applied to get ``angle_rad``.
        n_samples_min: Fewest samples in a ping.
        n_samples_max: Most samples in a ping.
        angle_min_rad: Smallest ``angle_rad``.
        angle_max_rad: Largest ``angle_rad``.
        range_step_m: Median sample spacing in metres (NaN when unknown).
        topics: Streams in the log.
        problems: What was skipped or salvaged.
        metadata: Free-form facts the log states about itself.
    """

    path: str
    format: LogFormat
    sha256: str
    size_bytes: int
    n_pings: int
    t_start_ns: int | None
    t_end_ns: int | None
    time_source: TimeSource
    raw_angle_unit: AngleUnit
    mounting: Mounting
    n_samples_min: int = 0
    n_samples_max: int = 0
    angle_min_rad: float = float("nan")
    angle_max_rad: float = float("nan")
    range_step_m: float = float("nan")
    topics: tuple[TopicInfo, ...] = ()
    problems: tuple[Problem, ...] = ()
    metadata: MappingABC[str, str] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Seconds from the first to the last ping (0 for fewer than two pings)."""
        if self.t_start_ns is None or self.t_end_ns is None:
            return 0.0
        return (self.t_end_ns - self.t_start_ns) / 1e9
