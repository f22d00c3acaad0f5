"""CSV sonar logs: sonarlab's own format, and third-party exports through a mapping.

sonarlab's own CSV holds one row per ping, metadata in ``#`` header comments::

    # sonarlab-csv 1
    # angle_unit: grad
    # time_source: header
    # mounting: zero=200,direction=1,unit=grad
    t_ns,angle_grad,range_start_m,range_step_m,n_samples,gain,frequency_hz,s0,s1,...
    1700000000000000000,199,0.75,0.0125,1200,1,750000,12,14,...

Samples past a ping's ``n_samples`` are empty fields. Any other CSV (comma, semicolon or tab
separated, sniffed from its header; a decimal comma with semicolons) is read through a
:class:`~sonarlab.types.FieldMapping`, for example the Ping360 export whose header is
``Angle (gradian),Intensity Value 1,...,Intensity Value 1200`` and which has no time column::

    {"angle": "Angle (gradian)", "angle_unit": "grad",
     "intensities": "Intensity Value *", "ping_rate_hz": 25.0}

The file is read in blocks of whole lines (``chunk_bytes``), each parsed by pandas' C parser;
field counts are checked per line with numpy before parsing, so a ragged row is reported at its
line. Memory does not grow with the file's length.
"""

from __future__ import annotations

import fnmatch
import io
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, TYPE_CHECKING, Final

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from sonarlab._version import __version__
from sonarlab.angles import apply_mounting
from sonarlab.errors import LogFormatError, MappingError
from sonarlab.io.base import DEFAULT_SPEED_OF_SOUND, Log
from sonarlab.types import (
    ANGLE_UNITS,
    TIME_SOURCES,
    AngleUnit,
    FieldMapping,
    Mounting,
    PingBatch,
    TimeSource,
    TimeUnit,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["OWN_MAGIC", "CsvLog", "sniff", "write_csv"]

OWN_MAGIC: Final = "# sonarlab-csv"
OWN_VERSION: Final = 1
DEFAULT_CHUNK_BYTES: Final = 4 << 20
_HEAD_BYTES: Final = 1 << 16
_DELIMITERS: Final = (",", ";", "\t")
_NS_PER: Final[dict[str, int]] = {"ns": 1, "us": 1_000, "ms": 1_000_000, "s": 1_000_000_000}
_FIX_ROW = (
    "fix or delete that line, or read with on_bad_rows='skip' (CLI: --map on_bad_rows=skip) "
    "to skip such rows and have them reported"
)


def sniff(head: bytes) -> bool:
    """Whether the first bytes of a file look like delimited text with a header row."""
    if not head or b"\x00" in head:
        return False
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = head.decode("latin-1")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    return bool(lines) and any(d in lines[0] for d in _DELIMITERS)


def _natural_key(name: str) -> list[object]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def _unit_from_name(name: str) -> AngleUnit | None:
    low = name.lower()
    for token, unit in (
        ("grad", "grad"),
        ("gon", "grad"),
        ("tritech", "tritech"),
        ("step", "tritech"),
    ):
        if token in low:
            return unit  # type: ignore[return-value]
    if "deg" in low or "°" in low:
        return "deg"
    if re.search(r"(^|[^a-z])rad", low):
        return "rad"
    return None


def _time_unit_from_name(name: str) -> TimeUnit | None:
    low = name.lower()
    units: tuple[TimeUnit, ...] = ("ns", "us", "ms", "s")
    for unit in units:
        if re.search(rf"(^|[^a-z]){unit}([^a-z]|$)", low):
            return unit
    return None


@dataclass(frozen=True, slots=True)
class _Source:
    """A per-ping value taken from a column, or one number for every ping, or unknown."""

    col: int | None = None
    number: float | None = None


@dataclass(frozen=True, slots=True)
class _Layout:
    """Where each part of a ping is, as column indices into the header."""

    delimiter: str
    decimal: str
    n_fields: int
    header: tuple[str, ...]
    data_offset: int
    first_data_line: int
    time_col: int | None
    time_unit: TimeUnit | None
    angle_col: int
    angle_unit: AngleUnit
    sample_cols: tuple[int, ...]
    n_samples_col: int | None
    step: _Source
    start: _Source
    gain_col: int | None
    freq_col: int | None


class CsvLog(Log):
    """A CSV sonar log (sonarlab's own format or a mapped export); see the module docstring."""

    format = "csv"

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None = None,
        mapping: FieldMapping | None = None,
        topic: str | None = None,
        speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
        progress: bool = False,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    ) -> None:
        super().__init__(
            path,
            mounting=mounting,
            mapping=mapping,
            topic=topic,
            speed_of_sound=speed_of_sound,
            progress=progress,
        )
        self.chunk_bytes = max(int(chunk_bytes), 1)
        self._meta: dict[str, str] = {}
        self._layout = self._read_layout()

    # -- layout -----------------------------------------------------------------------------

    def _read_layout(self) -> _Layout:
        with self.path.open("rb") as f:
            head = f.read(_HEAD_BYTES)
            while b"\n" not in head[-_HEAD_BYTES:] and (more := f.read(_HEAD_BYTES)):
                head += more  # a header longer than one block: read on to its end
        if not head.strip():
            raise LogFormatError(
                "the file is empty",
                path=self.path,
                line=1,
                hint="check that the export finished, or point sonarlab at another file",
            )
        offset = 0
        line_no = 1
        comments: list[str] = []
        header_text: str | None = None
        for raw in head.splitlines(keepends=True):
            if not raw.endswith(b"\n") and len(head) >= _HEAD_BYTES:
                break
            text = _decode(raw).rstrip("\r\n")
            if text.startswith("#"):
                comments.append(text)
            elif text.strip():
                header_text = text.lstrip("\ufeff")
                offset += len(raw)
                break
            offset += len(raw)
            line_no += 1
        if header_text is None:
            raise LogFormatError(
                "the file holds no header row, only comments or blank lines",
                path=self.path,
                line=line_no,
                hint="a CSV log needs a header row naming its columns",
            )
        own = bool(comments) and comments[0].startswith(OWN_MAGIC)
        if own:
            self._meta = _parse_own_comments(comments)
            version = self._meta.get("sonarlab-csv", "")
            if version.isdigit() and int(version) > OWN_VERSION:
                raise LogFormatError(
                    f"sonarlab CSV format version {version} is newer than this sonarlab "
                    f"({__version__}) reads (version {OWN_VERSION})",
                    path=self.path,
                    line=1,
                    hint="upgrade sonarlab",
                )
            self._apply_stored(self._meta)
        delimiter = max(_DELIMITERS, key=header_text.count)
        header = tuple(_strip_quotes(c) for c in header_text.split(delimiter))
        rest = head[offset:].split(b"\n", 1)[0]
        decimal = "," if delimiter == ";" and b"," in rest else "."
        mapping = _own_mapping(header, self._meta) if own else None
        if self.mapping is not None:
            base = mapping if mapping is not None else FieldMapping()
            mapping = replace(base, **self.mapping.as_dict())
        if mapping is None:
            shown = ", ".join(repr(c) for c in header[:6]) + (", ..." if len(header) > 6 else "")
            raise MappingError(
                f"this CSV is not in sonarlab's own format and no mapping describes it "
                f"(its columns are {shown})",
                path=self.path,
                line=line_no,
                hint="give a mapping, e.g. --map angle='Angle (gradian)' --map angle_unit=grad "
                "--map intensities='Intensity Value *' --map ping_rate_hz=25 (see README, 'Your own CSV')",
            )
        self.mapping = mapping
        return self._resolve(mapping, header, delimiter, decimal, offset, line_no + 1)

    def _resolve(
        self,
        m: FieldMapping,
        header: tuple[str, ...],
        delimiter: str,
        decimal: str,
        offset: int,
        first_data_line: int,
    ) -> _Layout:
        header_line = first_data_line - 1

        def column(key: str, name: str) -> int:
            try:
                return header.index(name)
            except ValueError:
                close = [c for c in header if c.lower().strip() == name.lower().strip()]
                shown = ", ".join(repr(c) for c in (close or list(header[:8])))
                more = "" if close or len(header) <= 8 else ", ..."
                raise MappingError(
                    f"mapped column {key}={name!r} is not in the header",
                    path=self.path,
                    line=header_line,
                    hint=f"the columns are {shown}{more}; fix the mapping's {key}",
                ) from None

        if m.angle is None:
            raise MappingError(
                "the mapping gives no angle column",
                path=self.path,
                line=header_line,
                hint="add angle=<column> and angle_unit (rad, deg, grad or tritech)",
            )
        angle_col = column("angle", m.angle)
        angle_unit = m.angle_unit or self.mounting.unit or _unit_from_name(m.angle)
        if angle_unit is None:
            raise MappingError(
                f"the unit of angle column {m.angle!r} is not given",
                path=self.path,
                line=header_line,
                hint=f"add angle_unit, one of {', '.join(ANGLE_UNITS)}",
            )
        if m.intensities is None:
            raise MappingError(
                "the mapping gives no intensities",
                path=self.path,
                line=header_line,
                hint="add intensities=<glob over sample columns>, e.g. 'Intensity Value *' or 's*'",
            )
        matched = [i for i, c in enumerate(header) if fnmatch.fnmatchcase(c, m.intensities)]
        matched = [i for i in matched if i != angle_col]
        if not matched:
            shown = ", ".join(repr(c) for c in header[:8]) + (", ..." if len(header) > 8 else "")
            raise MappingError(
                f"intensities={m.intensities!r} matches no column",
                path=self.path,
                line=header_line,
                hint=f"the columns are {shown}; the glob uses * and ? and is case-sensitive",
            )
        matched.sort(key=lambda i: _natural_key(header[i]))
        time_col = None if m.time is None else column("time", m.time)
        time_unit = m.time_unit
        if time_col is not None and time_unit is None:
            time_unit = _time_unit_from_name(header[time_col])
            if time_unit is None:
                raise MappingError(
                    f"the unit of time column {m.time!r} is not given",
                    path=self.path,
                    line=header_line,
                    hint="add time_unit, one of ns, us, ms, s (since the Unix epoch) or iso",
                )
        if time_col is None and m.ping_rate_hz is None:
            guess = [c for c in header if "time" in c.lower() or "stamp" in c.lower()]
            hint = "add time=<column> and time_unit, or ping_rate_hz=<pings per second>"
            if guess:
                hint += f" (column {guess[0]!r} may hold times)"
            raise MappingError(
                "the mapping gives neither a time column nor a ping rate",
                path=self.path,
                line=header_line,
                hint=hint,
            )

        def number_or_column(key: str, value: str | float | None) -> _Source:
            if value is None:
                return _Source()
            if isinstance(value, str):
                return _Source(col=column(key, value))
            return _Source(number=float(value))

        step = number_or_column("range_step_m", m.range_step_m)
        start = number_or_column("range_start_m", m.range_start_m)
        return _Layout(
            delimiter=delimiter,
            decimal=decimal,
            n_fields=len(header),
            header=header,
            data_offset=offset,
            first_data_line=first_data_line,
            time_col=time_col,
            time_unit=time_unit,
            angle_col=angle_col,
            angle_unit=angle_unit,
            sample_cols=tuple(matched),
            n_samples_col=None if m.n_samples is None else column("n_samples", m.n_samples),
            step=step,
            start=start,
            gain_col=None if m.gain is None else column("gain", m.gain),
            freq_col=None if m.frequency_hz is None else column("frequency_hz", m.frequency_hz),
        )

    # -- Log surface ------------------------------------------------------------------------

    @property
    def time_source(self) -> TimeSource:
        """``synthesized`` from a ping rate, else as the own format says, else ``log``."""
        if self._layout.time_col is None:
            return "synthesized"
        stated = self._meta.get("time_source")
        return next((source for source in TIME_SOURCES if source == stated), "log")

    @property
    def raw_angle_unit(self) -> AngleUnit:
        """The angle column's unit."""
        return self._layout.angle_unit

    def _metadata(self) -> dict[str, str]:
        return dict(self._meta)

    def _read(self) -> Iterator[PingBatch]:
        lay = self._layout
        size = self.path.stat().st_size
        line_no = lay.first_data_line
        ping_index = 0
        carry = b""
        with (
            self.path.open("rb") as f,
            tqdm(
                total=size,
                initial=lay.data_offset,
                unit="B",
                unit_scale=True,
                desc=self.path.name,
                disable=not self.progress,
                leave=False,
                delay=1.0,  # only reads that take a while show a bar
            ) as bar,
        ):
            f.seek(lay.data_offset)
            while True:
                block = f.read(self.chunk_bytes)
                bar.update(len(block))
                buf = carry + block
                if not block:
                    if buf:
                        batch = self._parse(buf, line_no, ping_index, final=True)
                        if batch is not None:
                            yield batch
                    return
                cut = buf.rfind(b"\n")
                if cut < 0:
                    carry = buf
                    continue
                carry = buf[cut + 1 :]
                whole = buf[: cut + 1]
                batch = self._parse(whole, line_no, ping_index, final=False)
                line_no += whole.count(b"\n")
                if batch is not None:
                    ping_index += len(batch)
                    yield batch

    # -- parsing ----------------------------------------------------------------------------

    def _bad_row(self, line: int, message: str) -> None:
        if self.mapping is not None and self.mapping.on_bad_rows == "skip":
            self._problem("corrupt", f"skipped row: {message}", line=line)
            return
        raise LogFormatError(message, path=self.path, line=line, hint=_FIX_ROW)

    def _parse(self, data: bytes, first_line: int, ping_index: int, *, final: bool) -> PingBatch | None:
        """Parse whole lines (the last may lack its newline when ``final``) into a batch."""
        lay = self._layout
        arr = np.frombuffer(data, dtype=np.uint8)
        newlines = np.flatnonzero(arr == ord("\n"))
        ends = newlines
        unterminated = not data.endswith(b"\n")
        if unterminated:
            ends = np.append(ends, len(arr))
        starts = np.concatenate(([0], ends[:-1] + 1))
        content_end = ends - ((ends > starts) & (arr[np.maximum(ends - 1, 0)] == ord("\r")))
        lengths = content_end - starts
        lines = first_line + np.arange(len(starts))
        delims = np.flatnonzero(arr == ord(lay.delimiter))
        quotes = np.flatnonzero(arr == ord('"'))
        counts = np.searchsorted(delims, content_end) - np.searchsorted(delims, starts) + 1
        quoted = (np.searchsorted(quotes, content_end) - np.searchsorted(quotes, starts)) > 0
        blank = lengths == 0
        ragged = ~blank & ~quoted & (counts != lay.n_fields)
        keep = ~blank
        if unterminated and final and ragged[-1] and counts[-1] < lay.n_fields:
            # The last line was cut off mid-write: salvage what precedes it.
            self._problem(
                "truncated",
                f"the last line is incomplete ({counts[-1]} of {lay.n_fields} fields); it was left out",
                line=int(lines[-1]),
                offset=None,
            )
            keep[-1] = False
            ragged[-1] = False
        for i in np.flatnonzero(ragged):
            self._bad_row(
                int(lines[i]),
                f"the row has {counts[i]} fields but the header has {lay.n_fields}",
            )
            keep[i] = False
        if not keep.any():
            return None
        line_numbers = lines[keep]
        if keep.all() and not unterminated:
            clean = data
        else:
            span = np.diff(np.append(starts, len(arr)))
            clean = arr[np.repeat(keep, span)].tobytes()
            if not clean.endswith(b"\n"):
                clean += b"\n"
        frame = self._frame(clean, line_numbers)
        return self._batch(frame, line_numbers, ping_index)

    def _usecols(self) -> list[int]:
        lay = self._layout
        cols = [lay.angle_col, *lay.sample_cols]
        for extra in (lay.time_col, lay.n_samples_col, lay.gain_col, lay.freq_col):
            if extra is not None:
                cols.append(extra)
        for source in (lay.step, lay.start):
            if source.col is not None:
                cols.append(source.col)
        return sorted(set(cols))

    def _frame(self, clean: bytes, line_numbers: npt.NDArray[np.int64]) -> pd.DataFrame:
        import pandas as pd  # noqa: PLC0415 - pandas is loaded when a CSV is parsed

        lay = self._layout
        usecols = self._usecols()
        dtypes: dict[int, object] = dict.fromkeys(usecols, np.float64)
        if lay.time_col is not None:
            dtypes[lay.time_col] = (
                np.int64 if lay.time_unit == "ns" else (object if lay.time_unit == "iso" else np.float64)
            )
        try:
            return pd.read_csv(  # type: ignore[no-any-return, call-overload]
                io.BytesIO(clean),
                sep=lay.delimiter,
                decimal=lay.decimal,
                header=None,
                usecols=usecols,
                dtype=dtypes,
                skip_blank_lines=False,
                engine="c",
            )
        except (ValueError, OverflowError, UnicodeDecodeError, pd.errors.ParserError):
            # A malformed number, a time beyond int64, a byte that is not UTF-8: found below.
            pass
        # Slow path, only for a block that holds a bad value: find it and name its line.
        frame = pd.read_csv(
            io.BytesIO(clean),
            sep=lay.delimiter,
            decimal=lay.decimal,
            header=None,
            usecols=usecols,
            dtype=str,
            keep_default_na=False,
            skip_blank_lines=False,
            engine="c",
            encoding_errors="replace",  # a byte that is not UTF-8 becomes U+FFFD, named below
        )
        wrong = np.zeros((len(frame), len(usecols)), dtype=bool)
        for j, col in enumerate(usecols):
            text = frame[col].str.strip()
            if col == lay.time_col and lay.time_unit == "iso":
                parsed = pd.to_datetime(text, errors="coerce", utc=True, format="ISO8601")
                wrong[:, j] = (parsed.isna() & (text != "")).to_numpy(dtype=bool)
            elif col == lay.time_col and lay.time_unit == "ns":
                wrong[:, j] = ~(text.str.fullmatch(r"[+-]?\d*") & _fits_int64(text)).to_numpy(dtype=bool)
            else:
                if lay.decimal != ".":
                    text = text.str.replace(lay.decimal, ".", regex=False)
                num = pd.to_numeric(text, errors="coerce")
                nan_text = text.str.lower().isin(["nan", "na", "n/a", ""])
                wrong[:, j] = (num.isna() & ~nan_text).to_numpy(dtype=bool)
        bad = wrong.any(axis=1)
        for row in np.flatnonzero(bad):
            col = usecols[int(np.argmax(wrong[row]))]
            value = str(frame[col].iloc[row])
            if "\ufffd" in value:
                what = "which holds bytes that are not UTF-8 text"
            elif col == lay.time_col and lay.time_unit == "ns" and re.fullmatch(r"\s*[+-]?\d+\s*", value):
                what = "a time beyond the 64-bit nanosecond range (years 1677 to 2262)"
            else:
                what = "which is not a number"
            self._bad_row(int(line_numbers[row]), f"column {lay.header[col]!r} holds {value!r}, {what}")
        good = frame.iloc[np.flatnonzero(~bad)].reset_index(drop=True)
        out = pd.DataFrame(index=good.index)
        for col in usecols:
            text = good[col].str.strip()
            if col == lay.time_col and lay.time_unit == "iso":
                out[col] = text
            elif col == lay.time_col and lay.time_unit == "ns":
                out[col] = pd.to_numeric(text, errors="coerce").astype("Int64")
            else:
                if lay.decimal != ".":
                    text = text.str.replace(lay.decimal, ".", regex=False)
                out[col] = pd.to_numeric(text, errors="coerce").astype(np.float64)
        out.attrs["bad_rows"] = bad
        return out

    def _batch(
        self, frame: pd.DataFrame, line_numbers: npt.NDArray[np.int64], ping_index: int
    ) -> PingBatch | None:
        import pandas as pd  # noqa: PLC0415

        lay = self._layout
        bad_rows = frame.attrs.get("bad_rows")
        if bad_rows is not None:
            line_numbers = line_numbers[~bad_rows]
        n = len(frame)
        if n == 0:
            return None
        ok = np.ones(n, dtype=bool)
        angle = frame[lay.angle_col].to_numpy(dtype=np.float64)
        for i in np.flatnonzero(~np.isfinite(angle)):
            self._bad_row(int(line_numbers[i]), f"column {lay.header[lay.angle_col]!r} is empty")
            ok[i] = False
        if lay.time_col is None:
            assert self.mapping is not None
            assert self.mapping.ping_rate_hz is not None
            idx = ping_index + np.arange(n, dtype=np.int64)
            t_ns = self.mapping.start_ns + np.round(idx * (1e9 / self.mapping.ping_rate_hz)).astype(np.int64)
        else:
            raw_t = frame[lay.time_col]
            if lay.time_unit == "iso":
                parsed = pd.to_datetime(raw_t, errors="coerce", utc=True, format="ISO8601")
                missing = parsed.isna().to_numpy()
                t_ns = np.zeros(n, np.int64)
                t_ns[~missing] = parsed[~missing].to_numpy(dtype="datetime64[ns]").astype(np.int64)
            elif lay.time_unit == "ns":
                missing = raw_t.isna().to_numpy()
                t_ns = raw_t.fillna(0).to_numpy(dtype=np.int64)
            else:
                values = raw_t.to_numpy(dtype=np.float64)
                missing = ~np.isfinite(values)
                assert lay.time_unit is not None
                beyond = np.abs(np.nan_to_num(values)) >= _INT64_LIMIT / _NS_PER[lay.time_unit]
                for i in np.flatnonzero(beyond & ok):
                    self._bad_row(
                        int(line_numbers[i]),
                        f"column {lay.header[lay.time_col]!r} holds {float(values[i])!r} {lay.time_unit}, "
                        "a time beyond the 64-bit nanosecond range (years 1677 to 2262)",
                    )
                    ok[i] = False
                values = np.where(beyond, 0.0, values)
                # Whole units and the fraction apart: epoch times in ms or us are exact in float64,
                # but their product with the unit is not.
                whole = np.floor(np.nan_to_num(values))
                per = _NS_PER[lay.time_unit]
                frac = np.round((np.nan_to_num(values) - whole) * per).astype(np.int64)
                t_ns = whole.astype(np.int64) * per + frac
            if self.mapping is not None and self.mapping.utc_offset_h:
                t_ns = t_ns - round(self.mapping.utc_offset_h * 3600e9)
            for i in np.flatnonzero(missing & ok):
                self._bad_row(int(line_numbers[i]), f"column {lay.header[lay.time_col]!r} is empty")
                ok[i] = False
        samples = frame[list(lay.sample_cols)].to_numpy(dtype=np.float32)
        finite = np.isfinite(samples)
        width = samples.shape[1]
        # Samples run up to the last value present; a hole before it is a damaged row.
        last = width - np.argmax(finite[:, ::-1], axis=1)
        last[~finite.any(axis=1)] = 0
        if lay.n_samples_col is not None:
            stated = frame[lay.n_samples_col].to_numpy(dtype=np.float64)
            wrong = ~np.isfinite(stated) | (stated != last) | (stated < 0)
            # A stated count beyond the present values can only be an error; fewer values than
            # the count would be invented data.
            for i in np.flatnonzero(wrong & ok):
                self._bad_row(
                    int(line_numbers[i]),
                    f"n_samples says {stated[i]:g} but the row holds {last[i]} samples",
                )
                ok[i] = False
        holes = np.flatnonzero((finite.sum(axis=1) != last) & ok)
        for i in holes:
            gap = int(np.flatnonzero(~finite[i, : last[i]])[0])
            self._bad_row(
                int(line_numbers[i]),
                f"sample column {lay.header[lay.sample_cols[gap]]!r} is empty before later samples",
            )
            ok[i] = False
        if not ok.all():
            frame = frame.iloc[np.flatnonzero(ok)]
            if not len(frame):
                return None
            angle, t_ns, samples, last = angle[ok], t_ns[ok], samples[ok], last[ok]
        n = len(frame)

        def per_ping(source: _Source) -> npt.NDArray[np.float32]:
            if source.col is not None:
                return frame[source.col].to_numpy(dtype=np.float32)
            return np.full(n, np.nan if source.number is None else source.number, np.float32)

        return PingBatch(
            t_ns=t_ns,
            raw_angle=angle,
            angle_rad=apply_mounting(angle, lay.angle_unit, self.mounting),
            range_start_m=per_ping(lay.start),
            range_step_m=per_ping(lay.step),
            n_samples=last.astype(np.int32),
            intensities=samples,
            raw_angle_unit=lay.angle_unit,
            gain=None if lay.gain_col is None else per_ping(_Source(col=lay.gain_col)),
            frequency_hz=None if lay.freq_col is None else per_ping(_Source(col=lay.freq_col)),
        )


_INT64_LIMIT: Final = 2.0**63


def _fits_int64(text: pd.Series[str]) -> pd.Series[bool]:
    """Whether each decimal integer text fits in int64 (exactly, by its digits)."""
    digits = text.str.lstrip("+-").str.lstrip("0")
    negative = text.str.startswith("-")
    bound = negative.map({True: "9223372036854775808", False: "9223372036854775807"})
    n = digits.str.len()
    return (n < 19) | ((n == 19) & (digits <= bound))


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _strip_quotes(text: str) -> str:
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] == '"':
        return text[1:-1].replace('""', '"')
    return text


def _parse_own_comments(comments: list[str]) -> dict[str, str]:
    meta: dict[str, str] = {}
    first = comments[0][len(OWN_MAGIC) :].strip()
    meta["sonarlab-csv"] = first or str(OWN_VERSION)
    for text in comments[1:]:
        key, sep, value = text.lstrip("#").partition(":")
        if sep:
            meta[key.strip()] = value.strip()
    return meta


def _own_mapping(header: tuple[str, ...], meta: dict[str, str]) -> FieldMapping:
    angle = next((c for c in header if c.startswith("angle_")), "angle")
    unit = angle.removeprefix("angle_")
    return FieldMapping(
        time="t_ns",
        time_unit="ns",
        angle=angle,
        angle_unit=unit if unit in ANGLE_UNITS else meta.get("angle_unit"),  # type: ignore[arg-type]
        intensities="s[0-9]*",
        range_start_m="range_start_m",
        range_step_m="range_step_m",
        n_samples="n_samples",
        gain="gain" if "gain" in header else None,
        frequency_hz="frequency_hz" if "frequency_hz" in header else None,
    )


def write_csv(
    path: str | Path | IO[str],
    pings: Iterable[PingBatch],
    *,
    max_samples: int | None = None,
    time_source: TimeSource = "log",
    mounting: Mounting | None = None,
    metadata: dict[str, str] | None = None,
) -> int:
    """Write pings as sonarlab's own CSV, streaming batch by batch.

    Values are written so that reading the file back gives the same numbers: times as integers,
    raw angles in their shortest exact form, samples with 9 significant digits (exact for float32).

    Args:
        path: Output file (or an open text stream).
        pings: Batches to write, all in one raw angle unit.
        max_samples: Number of sample columns. When None, the batches are gathered first to find
            it (pass ``log.info().n_samples_max`` to stream).
        time_source: Recorded in the header, and reported by the reader.
        mounting: Recorded in the header; the reader applies it unless given another.
        metadata: More ``key: value`` header lines (provenance).

    Returns:
        The number of pings written.

    Raises:
        ValueError: a batch is wider than ``max_samples`` or has another angle unit.
    """
    import pandas as pd  # noqa: PLC0415

    if max_samples is None:
        pings = list(pings)
        max_samples = max((b.max_samples for b in pings), default=0)
    stream: IO[str]
    close = False
    if isinstance(path, str | Path):
        stream = Path(path).open("w", encoding="utf-8", newline="")  # noqa: SIM115 - closed below
        close = True
    else:
        stream = path
    written = 0
    unit: AngleUnit | None = None
    try:
        for batch in pings:
            if not len(batch):
                continue
            if unit is None:
                unit = batch.raw_angle_unit
                lines = [
                    f"{OWN_MAGIC} {OWN_VERSION}",
                    f"# angle_unit: {unit}",
                    f"# time_source: {time_source}",
                ]
                if mounting is not None:
                    lines.append(f"# mounting: {mounting.describe()}")
                lines.append(f"# sonarlab_version: {__version__}")
                lines += [f"# {k}: {v}" for k, v in (metadata or {}).items()]
                cols = [
                    "t_ns",
                    f"angle_{unit}",
                    "range_start_m",
                    "range_step_m",
                    "n_samples",
                    "gain",
                    "frequency_hz",
                    *(f"s{i}" for i in range(max_samples)),
                ]
                stream.write("\n".join(lines) + "\n" + ",".join(cols) + "\n")
            elif batch.raw_angle_unit != unit:
                msg = f"cannot write angles in {batch.raw_angle_unit} to a CSV in {unit}"
                raise ValueError(msg)
            if batch.max_samples > max_samples:
                msg = f"a batch has {batch.max_samples} samples per ping, more than max_samples={max_samples}"
                raise ValueError(msg)
            n = len(batch)
            nan = np.full(n, np.nan, np.float32)
            angles = batch.raw_angle.astype(str)
            head = pd.DataFrame(
                {
                    "t": batch.t_ns,
                    "a": angles,
                    "r0": batch.range_start_m,
                    "dr": batch.range_step_m,
                    "n": batch.n_samples,
                    "g": nan if batch.gain is None else batch.gain,
                    "f": nan if batch.frequency_hz is None else batch.frequency_hz,
                }
            )
            samples = np.full((n, max_samples), np.nan, np.float32)
            samples[:, : batch.max_samples] = batch.intensities
            frame = pd.concat([head, pd.DataFrame(samples, copy=False)], axis=1)
            frame.to_csv(
                stream,
                header=False,
                index=False,
                float_format="%.9g",
                na_rep="",
                lineterminator="\n",
            )
            written += n
        if unit is None:
            stream.write(f"{OWN_MAGIC} {OWN_VERSION}\n# angle_unit: rad\n# time_source: {time_source}\n")
            stream.write("t_ns,angle_rad,range_start_m,range_step_m,n_samples,gain,frequency_hz\n")
    finally:
        if close:
            stream.close()
    return written
