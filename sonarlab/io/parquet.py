"""Reading the Parquet tables of pings that sonarlab writes (``sonarlab pings -o FILE.parquet``).

The table (see :func:`sonarlab.io.writers.write_parquet`) has one row per ping: ``t_ns``,
``raw_angle``, ``angle_rad``, ``range_start_m``, ``range_step_m``, ``n_samples``, ``gain``,
``frequency_hz`` and ``intensities`` (a ``list<float32>`` of the ping's samples); the raw angle
unit, the time source, the mounting and the provenance are in the file's key-value metadata.
The reader streams row group by row group with pyarrow; a row group that cannot be decoded is
skipped and reported, and the next ones are read; so is a row whose ``t_ns``, ``raw_angle`` or
``n_samples`` is empty (null), or whose ``intensities`` do not hold ``n_samples`` values. Parquet
keeps its index at the end of the file, so a file cut short has no index left and cannot be read
at all: that is a clear error.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from tqdm import tqdm

from sonarlab.angles import apply_mounting
from sonarlab.errors import LogFormatError
from sonarlab.io.base import DEFAULT_SPEED_OF_SOUND, Log
from sonarlab.types import ANGLE_UNITS, TIME_SOURCES, AngleUnit, FieldMapping, Mounting, PingBatch, TimeSource

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = ["ParquetLog", "sniff"]

MAGIC: Final = b"PAR1"
COLUMNS: Final = ("t_ns", "raw_angle", "range_start_m", "range_step_m", "n_samples", "intensities")
"""Columns a table must have; ``angle_rad``, ``gain`` and ``frequency_hz`` are optional."""

REQUIRED: Final = ("t_ns", "raw_angle", "n_samples")
"""Columns without which a row is no ping: a row with one of them empty is skipped and reported."""

BATCH_ROWS: Final = 8192


def sniff(head: bytes) -> bool:
    """Whether the file starts like a Parquet file."""
    return head.startswith(MAGIC)


class ParquetLog(Log):
    """A Parquet table of pings as sonarlab writes it; see the module docstring."""

    format = "parquet"

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None = None,
        mapping: FieldMapping | None = None,
        topic: str | None = None,
        speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
        progress: bool = False,
    ) -> None:
        super().__init__(
            path,
            mounting=mounting,
            mapping=mapping,
            topic=topic,
            speed_of_sound=speed_of_sound,
            progress=progress,
        )
        import pyarrow.parquet as pq  # noqa: PLC0415 - pyarrow loads only for Parquet

        try:
            self._file = pq.ParquetFile(str(self.path))
        except Exception as err:  # pyarrow raises ArrowInvalid, OSError, ... for a damaged footer
            raise LogFormatError(
                f"not a readable Parquet file ({err})",
                path=self.path,
                hint="Parquet keeps its index at the end of the file, so a file cut short cannot be "
                "read; write it again (sonarlab pings LOG -o FILE.parquet)",
            ) from err
        schema = self._file.schema_arrow
        missing = [c for c in COLUMNS if c not in schema.names]
        if missing:
            raise LogFormatError(
                f"this Parquet table has no column {', '.join(repr(c) for c in missing)} "
                f"(it has {', '.join(schema.names) or 'none'})",
                path=self.path,
                hint="sonarlab reads the Parquet tables it writes (sonarlab pings LOG -o FILE.parquet); "
                "convert other tables to CSV and describe them with a mapping",
            )
        raw_meta = schema.metadata or {}
        self._meta = {k.decode(errors="replace"): v.decode(errors="replace") for k, v in raw_meta.items()}
        stated = self._meta.get("raw_angle_unit", "rad")
        unit = next((known for known in ANGLE_UNITS if known == stated), None)
        if unit is None:
            raise LogFormatError(
                f"the table's raw_angle_unit {stated!r} is not one of {', '.join(ANGLE_UNITS)}",
                path=self.path,
                hint="fix the file's metadata, or write the table again with sonarlab",
            )
        self._unit: AngleUnit = unit
        source = self._meta.get("time_source")
        self._time_source: TimeSource = next((known for known in TIME_SOURCES if known == source), "log")
        self._apply_stored(self._meta)

    @property
    def time_source(self) -> TimeSource:
        """As recorded when the table was written."""
        return self._time_source

    @property
    def raw_angle_unit(self) -> AngleUnit:
        """As recorded in the table's metadata (radians when it says nothing)."""
        return self._unit

    def _metadata(self) -> dict[str, str]:
        return dict(self._meta)

    def _read(self) -> Iterator[PingBatch]:
        import pyarrow as pa  # noqa: PLC0415

        names = self._file.schema_arrow.names
        columns = [c for c in (*COLUMNS, "gain", "frequency_hz") if c in names]
        offset = 0
        with tqdm(
            total=self._file.metadata.num_rows,
            unit="ping",
            desc=self.path.name,
            disable=not self.progress,
            leave=False,
            delay=1.0,  # only reads that take a while show a bar
        ) as bar:
            for group in range(self._file.num_row_groups):
                rows = self._file.metadata.row_group(group).num_rows
                try:
                    table = self._file.read_row_group(group, columns=columns)
                except (OSError, ValueError, pa.ArrowException) as err:  # damaged: skip it, keep the others
                    self._problem(
                        "corrupt",
                        f"row group {group} ({rows} pings, from ping {offset}) cannot be decoded ({err})",
                        count=rows,
                    )
                    offset += rows
                    bar.update(rows)
                    continue
                for record in table.to_batches(max_chunksize=BATCH_ROWS):
                    kept = self._complete(record, group, offset)
                    if kept.num_rows:
                        yield self._batch(kept)
                    offset += record.num_rows
                    bar.update(record.num_rows)

    def _complete(self, record: pa.RecordBatch, group: int, offset: int) -> pa.RecordBatch:
        """The rows that are whole pings; the others are reported and left out.

        A ping needs a time, an angle and a sample count, and its ``intensities`` must hold as
        many values as ``n_samples`` says: fewer would have to be invented, more would be values
        past the ping's samples.
        """
        import pyarrow as pa  # noqa: PLC0415

        empty = {name: record.column(name).is_null().to_numpy(zero_copy_only=False) for name in REQUIRED}
        bad = np.logical_or.reduce(list(empty.values()))
        stated = np.asarray(record.column("n_samples").to_numpy(zero_copy_only=False), dtype=np.float64)
        held = np.diff(np.asarray(record.column("intensities").offsets.to_numpy(), dtype=np.int64))
        wrong = ~bad & (stated != held)
        if not (bad.any() or wrong.any()):
            return record
        if bad.any():
            lacking = ", ".join(name for name, mask in empty.items() if mask.any())
            self._problem(
                "corrupt",
                f"{int(bad.sum())} ping(s) of row group {group} have an empty {lacking} (the first is "
                f"ping {offset + int(np.argmax(bad))}); they are skipped",
                count=int(bad.sum()),
            )
        if wrong.any():
            first = int(np.argmax(wrong))
            self._problem(
                "corrupt",
                f"{int(wrong.sum())} ping(s) of row group {group} hold another number of intensities "
                f"than their n_samples (the first, ping {offset + first}, says {stated[first]:g} and "
                f"holds {held[first]}); they are skipped",
                count=int(wrong.sum()),
            )
        return record.filter(pa.array(~(bad | wrong)))

    def _batch(self, record: pa.RecordBatch) -> PingBatch:
        def column(name: str, dtype: Any) -> np.ndarray[Any, Any]:
            return np.asarray(record.column(name).to_numpy(zero_copy_only=False), dtype=dtype)

        n = record.num_rows
        lists = record.column("intensities")
        offsets = np.asarray(lists.offsets.to_numpy(), dtype=np.int64)
        values = np.asarray(lists.values.to_numpy(zero_copy_only=False), dtype=np.float32)
        lengths = np.diff(offsets)
        width = int(lengths.max()) if n else 0
        inten = np.full((n, width), np.nan, dtype=np.float32)
        # Scatter the ragged rows into the padded block: row of each value, and its place in the row.
        row = np.repeat(np.arange(n), lengths)
        col = np.arange(len(row)) - np.repeat(offsets[:-1] - offsets[0], lengths)
        inten[row, col] = values[offsets[0] : offsets[-1]]
        raw = column("raw_angle", np.float64)
        names = record.schema.names
        return PingBatch(
            t_ns=column("t_ns", np.int64),
            raw_angle=raw,
            angle_rad=apply_mounting(raw, self._unit, self.mounting),
            range_start_m=column("range_start_m", np.float32),
            range_step_m=column("range_step_m", np.float32),
            n_samples=lengths.astype(np.int32),  # as n_samples says: _complete checked it
            intensities=inten,
            raw_angle_unit=self._unit,
            gain=column("gain", np.float32) if "gain" in names else None,
            frequency_hz=column("frequency_hz", np.float32) if "frequency_hz" in names else None,
        )
