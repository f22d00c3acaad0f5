"""Writing pings to files: sonarlab's own CSV, and Parquet tables.

:func:`write_pings` picks the format from the file suffix. Both stream batch by batch.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Literal

import numpy as np

from sonarlab.errors import ConfigError
from sonarlab.io.csv import write_csv
from sonarlab.types import Mounting, PingBatch, TimeSource

__all__ = ["WriteFormat", "write_parquet", "write_pings"]

WriteFormat = Literal["csv", "parquet"]
_SUFFIXES: dict[str, WriteFormat] = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


def write_pings(
    path: str | Path,
    pings: Iterable[PingBatch],
    *,
    format: WriteFormat | None = None,  # noqa: A002 - the natural name, as in open()
    max_samples: int | None = None,
    time_source: TimeSource = "log",
    mounting: Mounting | None = None,
    metadata: dict[str, str] | None = None,
) -> int:
    """Write pings to ``path`` as CSV (sonarlab's own format) or Parquet.

    Args:
        path: Output file; its suffix (``.csv``, ``.parquet``) chooses the format unless given.
        pings: The batches to write.
        format: Force a format.
        max_samples: Sample columns for CSV (see :func:`sonarlab.io.csv.write_csv`).
        time_source: Recorded with the data.
        mounting: Recorded with the data.
        metadata: Provenance recorded with the data.

    Returns:
        The number of pings written.

    Raises:
        ConfigError: the suffix names no format sonarlab writes.
    """
    p = Path(path)
    fmt = format or _SUFFIXES.get(p.suffix.lower())
    if fmt is None:
        msg = f"cannot tell the output format from the suffix {p.suffix!r}"
        raise ConfigError(msg, path=p, hint="name the file .csv or .parquet")
    if fmt == "csv":
        return write_csv(
            p,
            pings,
            max_samples=max_samples,
            time_source=time_source,
            mounting=mounting,
            metadata=metadata,
        )
    return write_parquet(p, pings, time_source=time_source, mounting=mounting, metadata=metadata)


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
