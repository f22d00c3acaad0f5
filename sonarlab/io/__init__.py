"""Reading sonar logs: :func:`open_log` picks the reader by the file's content.

Each container format is one module with a ``sniff(head) -> bool`` function and a :class:`Log`
subclass, and one line in :data:`READERS`. Sniffing looks at the first bytes (magic numbers, a
header row), never at the file name alone.
"""

from __future__ import annotations

import errno
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sonarlab.config import AutoMapping, parse_mapping, parse_mounting
from sonarlab.errors import UnsupportedFormatError
from sonarlab.io import csv as csv_reader
from sonarlab.io import mcap as mcap_reader
from sonarlab.io import parquet as parquet_reader
from sonarlab.io import pingviewer as pingviewer_reader
from sonarlab.io import rosbag as rosbag_reader
from sonarlab.io.base import DEFAULT_SPEED_OF_SOUND, Log, file_sha256
from sonarlab.io.extra import extra_topics, read_extra
from sonarlab.types import FieldMapping, LogFormat, Mounting

__all__ = [
    "READERS",
    "Log",
    "ReaderEntry",
    "extra_topics",
    "file_sha256",
    "open_log",
    "read_extra",
    "sniff_format",
]

_SNIFF_BYTES = 1 << 16
_MESSAGE_FORMATS = frozenset({"mcap", "rosbag1", "rosbag2"})


@dataclass(frozen=True, slots=True)
class ReaderEntry:
    """A registered reader: its format name, how to recognise it, and its class."""

    format: LogFormat
    sniff: Callable[[bytes], bool]
    reader: type[Log]
    description: str


READERS: tuple[ReaderEntry, ...] = (
    ReaderEntry("mcap", mcap_reader.sniff, mcap_reader.McapLog, "MCAP with ROS1 or ROS2 messages"),
    ReaderEntry("pingviewer", pingviewer_reader.sniff, pingviewer_reader.PingViewerLog, "Ping Viewer .bin"),
    ReaderEntry("rosbag1", rosbag_reader.sniff_rosbag1, rosbag_reader.Rosbag1Log, "ROS1 bag, format 2.0"),
    ReaderEntry(
        "rosbag2",
        rosbag_reader.sniff_rosbag2,
        rosbag_reader.Rosbag2Log,
        "ROS2 bag: its folder (sqlite3 or mcap storage) or its .db3 file",
    ),
    ReaderEntry(
        "parquet",
        parquet_reader.sniff,
        parquet_reader.ParquetLog,
        "Parquet table of pings written by sonarlab",
    ),
    ReaderEntry("csv", csv_reader.sniff, csv_reader.CsvLog, "CSV text (sonarlab's own, or mapped)"),
)
"""Readers in the order they are tried; binary formats with magic numbers go first."""

# Formats recognised by their magic bytes before a reader exists for them, so the error can say
# what the file is rather than that it is unknown.
_KNOWN_MAGIC: tuple[tuple[bytes, str], ...] = (
    (b"\x89MCAP", "an MCAP file"),
    (b"#ROSBAG V2.0", "a ROS1 bag"),
    (b"SQLite format 3\x00", "an SQLite database (a ROS2 bag's .db3?)"),
    (b"BR", "a Blue Robotics ping protocol stream (Ping Viewer .bin?)"),
)


def sniff_format(path: str | Path) -> LogFormat:
    """The format of the log at ``path``, from its content (a folder: a ROS2 bag or nothing).

    Raises:
        FileNotFoundError: no such file.
        UnsupportedFormatError: no registered reader recognises the file.
    """
    p = Path(path)
    if p.is_dir():
        if rosbag_reader.is_rosbag2_folder(p):
            return "rosbag2"
        msg = "this folder is no ROS2 bag (it holds no metadata.yaml, .db3 or .mcap file)"
        raise UnsupportedFormatError(msg, path=p, hint="point sonarlab at a log file or a ROS2 bag folder")
    with p.open("rb") as f:
        head = f.read(_SNIFF_BYTES)
    if not head:
        msg = "the file is empty (0 bytes)"
        raise UnsupportedFormatError(msg, path=p, hint="check that the recording or export finished")
    for entry in READERS:
        if entry.sniff(head):
            return entry.format
    what = next((name for magic, name in _KNOWN_MAGIC if head.startswith(magic)), None)
    formats = ", ".join(f"{e.format} ({e.description})" for e in READERS)
    if what:
        msg = f"this looks like {what}, which this version of sonarlab cannot read yet"
    else:
        msg = f"not a sonar log sonarlab recognises (it starts with {head[:16]!r})"
    raise UnsupportedFormatError(msg, path=p, offset=0, hint=f"supported formats: {formats}")


def open_log(
    path: str | Path,
    topic: str | None = None,
    mounting: Mounting | Mapping[str, Any] | str | None = None,
    mapping: FieldMapping | Mapping[str, Any] | str | None = None,
    speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
    *,
    progress: bool = False,
) -> Log:
    """Open a sonar log, choosing the reader by the file's content.

    Args:
        path: The log file, or a ROS2 bag folder (its ``.db3`` file works too).
        topic: The topic to read, for containers that hold several (MCAP, bags; ignored by CSV,
            Parquet and Ping Viewer logs, which hold one stream).
        mounting: How device angles map to the scan convention (0 = sonar axis, + = starboard):
            a :class:`Mounting`, a dict, or ``"zero=200,direction=1,unit=grad"``. When None, the
            mounting a log written by sonarlab stores is used, else zero 0, direction +1.
        mapping: Where a ping's parts are, for CSVs and message types without a built-in
            adapter: a :class:`FieldMapping` or a dict with its keys; or ``"auto"``: read the one
            topic that looks like a sonar with the mapping ``sonarlab map`` suggests (see
            :mod:`sonarlab.io.suggest`), never applied unless asked for.
        speed_of_sound: m/s, used where ranges derive from sample times; left at the default
            (:data:`~sonarlab.io.base.DEFAULT_SPEED_OF_SOUND`), the value a sonarlab-written log
            stores wins.
        progress: Show a progress bar on stderr while reading.

    Returns:
        A :class:`Log`; nothing is read beyond the header until you ask for pings or info.

    Raises:
        FileNotFoundError: no such file.
        UnsupportedFormatError: the file is no log sonarlab can read.
        MappingError: the mapping does not fit the file (the message lists what the file has).
        ConfigError: the mounting is malformed.

    Example:
        >>> log = open_log("ping360.csv", mapping={"angle": "Angle (gradian)",  # doctest: +SKIP
        ...     "angle_unit": "grad", "intensities": "Intensity Value *", "ping_rate_hz": 25.0})
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(errno.ENOENT, "no such log file", str(p))
    fmt = sniff_format(p)
    entry = next(e for e in READERS if e.format == fmt)
    parsed = parse_mapping(mapping)
    if isinstance(parsed, AutoMapping) and fmt not in _MESSAGE_FORMATS:
        parsed = parsed.plain()  # no topics to suggest a mapping for
    return entry.reader(
        p,
        mounting=None if mounting is None else parse_mounting(mounting),
        mapping=parsed,
        topic=topic,
        speed_of_sound=speed_of_sound,
        progress=progress,
    )
