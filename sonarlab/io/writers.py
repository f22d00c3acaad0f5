"""Writing pings to files: every format sonarlab reads, plus Parquet tables.

:func:`write_pings` picks the format from the output's suffix (or ``format``); :func:`convert`
copies a log into another format with the provenance a reader needs. Every writer streams batch
by batch.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from sonarlab.errors import ConfigError
from sonarlab.io.base import DEFAULT_SPEED_OF_SOUND
from sonarlab.io.csv import write_csv
from sonarlab.io.extra import Extra, check_topics, read_all, write_sidecar
from sonarlab.types import Mounting, PingBatch, TimeSource

if TYPE_CHECKING:
    from sonarlab.io.base import Log

__all__ = ["MessageKind", "WriteFormat", "convert", "write_parquet", "write_pings"]

WriteFormat = Literal["csv", "parquet", "mcap", "rosbag1", "rosbag2"]
MessageKind = Literal["raw_sonar_image", "sonar_echo"]
Dialect = Literal["ros1", "ros2"]
Storage = Literal["sqlite3", "mcap"]
_SUFFIXES: dict[str, WriteFormat] = {
    ".csv": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
    ".mcap": "mcap",
    ".bag": "rosbag1",
    "": "rosbag2",  # a folder
}


def output_format(path: str | Path, format: WriteFormat | None = None) -> WriteFormat:  # noqa: A002
    """The format to write ``path`` in: ``format`` if given, else from the suffix.

    ``.csv``, ``.parquet``, ``.mcap``, ``.bag`` (ROS1); a name without a suffix is a ROS2 bag
    folder.

    Raises:
        ConfigError: the suffix names no format sonarlab writes.
    """
    p = Path(path)
    fmt = format or _SUFFIXES.get(p.suffix.lower())
    if fmt is None:
        msg = f"cannot tell the output format from the suffix {p.suffix!r}"
        raise ConfigError(
            msg,
            path=p,
            hint="name the file .csv, .parquet, .mcap or .bag, give a folder name for a ROS2 bag, "
            "or pass --format",
        )
    return fmt


def write_pings(
    path: str | Path,
    pings: Iterable[PingBatch],
    *,
    format: WriteFormat | None = None,  # noqa: A002 - the natural name, as in open()
    max_samples: int | None = None,
    time_source: TimeSource = "log",
    mounting: Mounting | None = None,
    metadata: dict[str, str] | None = None,
    message: MessageKind = "raw_sonar_image",
    dialect: Dialect = "ros2",
    storage: Storage = "sqlite3",
    topic: str = "/sonar",
    speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
    extra: Extra | None = None,
) -> int:
    """Write pings to ``path`` in any format sonarlab reads.

    Args:
        path: Output file (a folder for a ROS2 bag); its suffix chooses the format unless given.
        pings: The batches to write.
        format: Force a format: ``csv``, ``parquet``, ``mcap``, ``rosbag1``, ``rosbag2``.
        max_samples: Sample columns for CSV (see :func:`sonarlab.io.csv.write_csv`).
        time_source: Recorded with CSV and Parquet data.
        mounting: Recorded with the data; readers apply it when given no other.
        metadata: Provenance recorded with the data (source SHA-256, ...).
        message: ROS message type for MCAP and bags: ``raw_sonar_image``
            (``marine_acoustic_msgs/RawSonarImage``, lossless) or ``sonar_echo`` (Ping360 driver).
        dialect: ROS flavour of an MCAP file (``ros2``: CDR; ``ros1``).
        storage: Storage of a ROS2 bag: ``sqlite3`` or ``mcap``.
        topic: Topic of the pings in MCAP and bags.
        speed_of_sound: m/s, recorded with MCAP and bags.
        extra: Streams of JSON records beside the pings (ground truth, tracks, results),
            ``{topic: [(t_ns, record), ...]}``; where each format keeps them, and how to read them
            back, is in :mod:`sonarlab.io.extra`.

    Returns:
        The number of pings written.

    Raises:
        ConfigError: the suffix names no format sonarlab writes.
        ValueError: the pings do not fit the chosen message type, or an extra stream has the
            pings' topic.
    """
    p = Path(path)
    fmt = output_format(p, format)
    if fmt in ("csv", "parquet"):
        check_topics(extra, topic)
        if fmt == "csv":
            n = write_csv(
                p,
                pings,
                max_samples=max_samples,
                time_source=time_source,
                mounting=mounting,
                metadata=metadata,
            )
        else:
            n = write_parquet(p, pings, time_source=time_source, mounting=mounting, metadata=metadata)
        write_sidecar(p, extra)
        return n
    if fmt == "mcap":
        from sonarlab.io.mcap import write_mcap  # noqa: PLC0415 - each container loads its library

        return write_mcap(
            p,
            pings,
            topic=topic,
            message=message,
            dialect=dialect,
            speed_of_sound=speed_of_sound,
            mounting=mounting,
            metadata=metadata,
            extra=extra,
        )
    from sonarlab.io.rosbag import write_rosbag1, write_rosbag2  # noqa: PLC0415

    if fmt == "rosbag1":
        return write_rosbag1(
            p,
            pings,
            topic=topic,
            message=message,
            speed_of_sound=speed_of_sound,
            mounting=mounting,
            metadata=metadata,
            extra=extra,
        )
    return write_rosbag2(
        p,
        pings,
        storage=storage,
        topic=topic,
        message=message,
        speed_of_sound=speed_of_sound,
        mounting=mounting,
        metadata=metadata,
        extra=extra,
    )


def convert(
    log: Log,
    output: str | Path,
    *,
    format: WriteFormat | None = None,  # noqa: A002
    start_ns: int | None = None,
    stop_ns: int | None = None,
    message: MessageKind = "raw_sonar_image",
    dialect: Dialect = "ros2",
    storage: Storage = "sqlite3",
    topic: str = "/sonar",
) -> int:
    """Copy a log's pings (optionally those in ``[start_ns, stop_ns)``) into another format.

    The output records the log's mounting, speed of sound, time source and provenance (source
    SHA-256 and format), so reading it back gives the same pings and angles; the log's extra
    streams (:mod:`sonarlab.io.extra`: ground truth, tracks) are copied along whole.

    Returns:
        The number of pings written.

    Raises:
        ConfigError: the output format cannot be told from its name.
        ValueError: the pings do not fit the chosen message type.
    """
    info = log.info()
    return write_pings(
        output,
        log.pings(start_ns, stop_ns),
        format=format,
        max_samples=info.n_samples_max,
        time_source=info.time_source,
        mounting=log.mounting,
        metadata={"source_sha256": info.sha256, "source_format": info.format, "source_path": info.path},
        message=message,
        dialect=dialect,
        storage=storage,
        topic=topic,
        speed_of_sound=log.speed_of_sound,
        extra=read_all(log.path),
    )


def write_parquet(
    path: str | Path,
    pings: Iterable[PingBatch],
    *,
    time_source: TimeSource = "log",
    mounting: Mounting | None = None,
    metadata: dict[str, str] | None = None,
) -> int:
    """Write pings as a Parquet table, one row per ping, samples as a ``list<float32>`` column.

    Columns: ``t_ns``, ``raw_angle``, ``angle_rad``, ``range_start_m``, ``range_step_m``,
    ``n_samples``, ``gain``, ``frequency_hz``, ``intensities`` (each ping's first ``n_samples``
    values). The raw angle unit, time source and mounting are in the file's key-value metadata.

    Returns:
        The number of pings written.
    """
    import pyarrow as pa  # noqa: PLC0415 - pyarrow is only needed for Parquet
    import pyarrow.parquet as pq  # noqa: PLC0415

    from sonarlab._version import __version__  # noqa: PLC0415

    schema = pa.schema(
        [
            ("t_ns", pa.int64()),
            ("raw_angle", pa.float64()),
            ("angle_rad", pa.float64()),
            ("range_start_m", pa.float32()),
            ("range_step_m", pa.float32()),
            ("n_samples", pa.int32()),
            ("gain", pa.float32()),
            ("frequency_hz", pa.float32()),
            ("intensities", pa.list_(pa.float32())),
        ]
    )
    writer = None
    written = 0
    try:
        for batch in pings:
            if not len(batch):
                continue
            if writer is None:
                meta = {
                    "sonarlab_version": __version__,
                    "raw_angle_unit": batch.raw_angle_unit,
                    "time_source": time_source,
                    **({"mounting": mounting.describe()} if mounting else {}),
                    **(metadata or {}),
                }
                schema = schema.with_metadata({k: str(v) for k, v in meta.items()})
                writer = pq.ParquetWriter(str(path), schema)
            n = len(batch)
            nan = np.full(n, np.nan, np.float32)
            # Ragged rows from the padded block without a Python loop: keep the valid cells in
            # row order and cut them at the cumulative sample counts.
            valid = np.arange(batch.max_samples)[None, :] < batch.n_samples[:, None]
            offsets = np.concatenate(([0], np.cumsum(batch.n_samples, dtype=np.int64))).astype(np.int32)
            values = pa.array(batch.intensities[valid], type=pa.float32())
            table = pa.table(
                {
                    "t_ns": batch.t_ns,
                    "raw_angle": batch.raw_angle,
                    "angle_rad": batch.angle_rad,
                    "range_start_m": batch.range_start_m,
                    "range_step_m": batch.range_step_m,
                    "n_samples": batch.n_samples,
                    "gain": nan if batch.gain is None else batch.gain,
                    "frequency_hz": nan if batch.frequency_hz is None else batch.frequency_hz,
                    "intensities": pa.ListArray.from_arrays(pa.array(offsets), values),
                },
                schema=schema,
            )
            writer.write_table(table)
            written += n
        if writer is None:
            pq.write_table(schema.empty_table(), str(path))
    finally:
        if writer is not None:
            writer.close()
    return written
