"""Records beside the pings: ground truth, vehicle tracks, per-scan results.

A log written by sonarlab can carry named streams of JSON records next to its pings, each record
stamped with a time in ns: the simulator's per-scan truth (``/sonarlab/truth``) and vehicle
track (``/sonarlab/track``), for example. Where they live depends on the container:

- MCAP: one ``json`` channel per stream (no schema), as Foxglove shows them;
- ROS1 and ROS2 bags: one ``std_msgs/msg/String`` topic per stream, each message one JSON object;
- CSV and Parquet: a JSON-lines sidecar file ``<log file name>.extra.jsonl`` next to the log,
  one ``{"topic": ..., "t_ns": ..., "data": {...}}`` object per line (a table of pings has no
  place for records of another shape).

:func:`read_extra` reads a stream back from any of them. A ``String`` topic of a bag whose text
is not JSON belongs to another program and is no extra stream. A damaged log gives the records
read before the damage, with a :class:`~sonarlab.DataWarning`, never an error: its pings' reader
salvages what it can, and :func:`sonarlab.convert` copies both.
"""

from __future__ import annotations

import json
import math
import struct
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from sonarlab.errors import ConfigError, DataWarning, LogFormatError

__all__ = ["Extra", "extra_topics", "read_all", "read_extra", "sidecar_path", "write_sidecar"]

Extra = Mapping[str, Iterable[tuple[int, Mapping[str, Any]]]]
"""Extra streams to write: ``{topic: [(t_ns, record), ...]}``, each record a JSON object."""

SIDECAR_SUFFIX = ".extra.jsonl"


def sidecar_path(path: str | Path) -> Path:
    """The JSON-lines file that holds the extra streams of the CSV or Parquet log at ``path``."""
    p = Path(path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def dumps(record: Mapping[str, Any]) -> str:
    """One record as compact JSON; numpy values become numbers and lists, NaN and infinities null."""
    return json.dumps(_clean(record), separators=(",", ":"), sort_keys=True, allow_nan=False)


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _clean(value.tolist())
    return value


def check_topics(extra: Extra | None, pings_topic: str) -> None:
    """Refuse an extra stream named like the pings' topic.

    Raises:
        ValueError: a stream has the pings' topic.
    """
    for topic in extra or {}:
        if topic == pings_topic:
            msg = f"extra stream {topic!r} has the pings' topic; give it another name"
            raise ValueError(msg)


def write_sidecar(path: str | Path, extra: Extra | None) -> Path | None:
    """Write the extra streams of the CSV or Parquet log ``path`` to its sidecar file.

    Returns:
        The sidecar's path, or None when there is nothing to write (an old sidecar is removed,
        so it never describes another log).
    """
    side = sidecar_path(path)
    if not extra:
        side.unlink(missing_ok=True)
        return None
    with side.open("w", encoding="utf-8") as f:
        for topic, records in extra.items():
            for t_ns, record in records:
                f.write(dumps({"topic": topic, "t_ns": int(t_ns), "data": record}) + "\n")
    return side


def _read_sidecar(path: Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    side = sidecar_path(path)
    out: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    if not side.is_file():
        return out
    with side.open(encoding="utf-8") as f:
        for line_no, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                item = json.loads(line)
                topic, t_ns, data = str(item["topic"]), int(item["t_ns"]), item["data"]
            except (ValueError, KeyError, TypeError) as err:
                msg = f"not a record of sonarlab's extra streams ({err})"
                raise LogFormatError(
                    msg, path=side, line=line_no, hint="each line is {topic, t_ns, data}; fix or delete it"
                ) from err
            if not isinstance(data, dict):
                msg = "the record's data is not a JSON object"
                raise LogFormatError(msg, path=side, line=line_no, hint="fix or delete the line")
            out.setdefault(topic, []).append((t_ns, data))
    for records in out.values():
        records.sort(key=lambda r: r[0])
    return out


def _read_bag(path: Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    from rosbags.highlevel import AnyReader, AnyReaderError  # noqa: PLC0415 - rosbags loads only for bags
    from rosbags.rosbag1 import ReaderError as Ros1ReaderError  # noqa: PLC0415
    from rosbags.rosbag2 import ReaderError as Ros2ReaderError  # noqa: PLC0415
    from rosbags.serde import SerdeError  # noqa: PLC0415

    from sonarlab.io.rosbag import METADATA_TOPIC  # noqa: PLC0415

    out: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    foreign: set[str] = set()
    try:
        with AnyReader([path]) as reader:
            conns = [
                c
                for c in reader.connections
                if c.msgtype == "std_msgs/msg/String" and c.topic != METADATA_TOPIC
            ]
            for conn, t_ns, raw in reader.messages(connections=conns):
                if conn.topic in foreign:
                    continue
                decoded: Any = reader.deserialize(raw, conn.msgtype)
                try:
                    data = json.loads(str(decoded.data))
                except ValueError:
                    # Text that is not JSON: a String topic of another program, not one of ours.
                    foreign.add(conn.topic)
                    out.pop(conn.topic, None)
                    continue
                if isinstance(data, dict):
                    out.setdefault(conn.topic, []).append((int(t_ns), data))
    except (AnyReaderError, Ros1ReaderError, Ros2ReaderError, SerdeError, struct.error) as err:
        # The pings' reader salvages what it can of a damaged bag; the streams beside them must
        # not make that fail (sonarlab.convert reads both).
        warnings.warn(
            f"{path}: the bag is damaged ({err}); of its extra streams only the "
            f"{sum(map(len, out.values()))} records read before the damage are kept",
            DataWarning,
            stacklevel=3,
        )
    return out


def read_all(path: str | Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """Every extra stream of a log: ``{topic: [(t_ns, record), ...]}`` (empty when none)."""
    from sonarlab.io import sniff_format  # noqa: PLC0415 - the registry imports the readers

    p = Path(path)
    fmt = sniff_format(p)
    if fmt in ("csv", "parquet", "pingviewer"):
        return _read_sidecar(p)
    if fmt == "mcap":
        from sonarlab.io.mcap import read_json_channels  # noqa: PLC0415

        return read_json_channels(p)
    return _read_bag(p)


def extra_topics(path: str | Path) -> list[str]:
    """The extra streams a log carries (see the module docstring), sorted."""
    return sorted(read_all(path))


def read_extra(path: str | Path, topic: str) -> list[tuple[int, dict[str, Any]]]:
    """The records of one extra stream of a log, in time order.

    Args:
        path: The log (MCAP, ROS1 bag, ROS2 bag folder, CSV or Parquet with its sidecar).
        topic: The stream, e.g. ``/sonarlab/truth``.

    Returns:
        ``(t_ns, record)`` pairs.

    Raises:
        ConfigError: the log has no such stream (the message lists those it has).
        LogFormatError: a record of an MCAP ``json`` channel or of a sidecar is not a JSON object.
    """
    streams = read_all(path)
    if topic not in streams:
        listing = ", ".join(sorted(streams)) or "none"
        msg = f"no extra stream {topic!r} in this log"
        raise ConfigError(msg, path=path, hint=f"its extra streams are: {listing}")
    return streams[topic]
