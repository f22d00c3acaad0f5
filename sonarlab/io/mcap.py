"""MCAP logs: sonar pings from ROS1 or ROS2 messages in an MCAP file, and writing them.

Reading
-------
The message definitions embedded in the file are used (schema encodings ``ros2msg`` and
``ros2idl`` with message encoding ``cdr``, ``ros1msg`` with ``ros1``), so custom types need no ROS
install; one sonar topic is chosen by :func:`~sonarlab.io.messages.choose_topic` (give ``topic``
when the log has several, and a mapping for a type without a built-in adapter).

The file is read chunk by chunk, never whole. With a summary section (the usual case), its chunk
indexes say where the chunks are and which channels each holds; chunks without the sonar channel
are not read. Each chunk record is read and decompressed whole, its records are split with a few
``struct`` reads (and one strided numpy view over the headers of each run of equal-length
messages, the usual case for a sonar), and the sonar payloads are handed in place (a
:class:`~sonarlab.io.rosmsg.Packed` block, no per-message objects) to the vectorized
:class:`~sonarlab.io.messages.MessageDecoder`, one chunk or ``batch_messages`` at a time. This is
several times faster than iterating over ``mcap``'s message objects (see
``benchmarks/bench_mcap.py``), and memory holds a few chunks and a batch at a time. By default a
worker thread reads and decompresses the next chunks (up to 4 MiB of them, at least two) while
the calling thread decodes (``prefetch``). Typestores are built once per set of schemas, so
opening many logs of one recorder parses its definitions once.

Chunk CRCs are always checked: a flipped byte in a stored (incompressible) zstd block decompresses
without error, and only the CRC shows it. Time intervals (``pings(start_ns, stop_ns)``) are
applied after decoding, not used to skip chunks, because ``t_ns`` is the header stamp, which the
chunks' log-time bounds do not bound (simulated time, clock offsets).

Messages come out in log-time order: chunks are taken by their start time, and messages of
chunks that overlap in time are merged (a message is released once no chunk still to be read can
start before it; ties keep file order).

Without a summary (a recording that was cut, or a writer that wrote none) the file is walked
record by record from its start, once when it is opened to find its schemas, channels and
metadata, and again for every pass over the pings.

Damage
------
- A file cut anywhere yields every complete message before the cut, including those at the
  start of a cut compressed chunk that zstd's or lz4's streaming decoder can recover, and reports
  a ``truncated`` problem at the byte where reading stopped (the start of the first record not
  recovered; for a compressed chunk, the chunk's start). A file cut before its first complete
  message is a :class:`~sonarlab.errors.LogFormatError`.
- A chunk that cannot be decompressed, whose CRC does not match, or whose header is malformed is
  skipped and reported as ``corrupt`` at its offset; the other chunks are read. A chunk whose
  records stop making sense part way keeps the messages before the damage.
- A record whose length field is larger than ``record_size_limit`` (1 GiB by default) or than
  the file is never allocated. A top-level chunk whose own fields say where it ends is read on
  from there when its length field is corrupt.
- A ping message that does not decode is skipped and reported as ``corrupt`` (at its file offset
  when its chunk is uncompressed, else at its chunk's offset and index).
- A damaged summary section is reported as ``corrupt`` and the file is walked from its start.

Stored metadata
---------------
:func:`write_mcap` records an MCAP Metadata record named ``sonarlab`` with the speed of sound,
the mounting (``Mounting.describe()`` text, always with its unit), the raw angle unit of the
source, the message type and the sonarlab version, plus the caller's ``metadata`` (for example
``source_sha256``). The reader applies that mounting when the caller gives none, and that speed
of sound when the caller kept the default 1500 m/s.
"""

from __future__ import annotations

import functools
import itertools
import json
import struct
import warnings
import zlib
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any, Final, Literal, TypeVar

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from sonarlab._version import __version__
from sonarlab.errors import ConfigError, DataWarning, LogFormatError, SonarlabError, UnsupportedMessageError
from sonarlab.io.base import DEFAULT_SPEED_OF_SOUND, Log, in_window
from sonarlab.io.extra import Extra, check_topics, dumps
from sonarlab.io.messages import (
    Adapter,
    Dialect,
    MessageDecoder,
    adapter_for,
    choose_topic,
    encode_pings,
    make_typestore,
    message_definition,
    normalize_type,
)
from sonarlab.io.rosmsg import Packed
from sonarlab.io.suggest import SAMPLE_BYTES, SAMPLE_MESSAGES, MessageSample
from sonarlab.types import (
    AngleUnit,
    FieldMapping,
    Mounting,
    PingBatch,
    ProblemKind,
    ProfileBatch,
    TimeSource,
    TopicInfo,
)

__all__ = [
    "DEFAULT_BATCH_MESSAGES",
    "DEFAULT_RECORD_SIZE_LIMIT",
    "MAGIC",
    "METADATA_NAME",
    "McapLog",
    "sniff",
    "write_mcap",
]

MAGIC: Final = b"\x89MCAP0\r\n"
METADATA_NAME: Final = "sonarlab"
DEFAULT_RECORD_SIZE_LIMIT: Final = 1 << 30
DEFAULT_BATCH_MESSAGES: Final = 4096
"""Messages decoded at once: a chunk of fewer than a quarter of this is joined with the next ones.
4096 (about 5 MB of 1200-sample pings, 20 MB as float32) amortizes the decoder's per-batch cost
(``benchmarks/bench_mcap.py``: 2048 decoded typical 1 MB chunks one by one and read ~10% slower);
beyond it the float32 block outgrows the CPU cache and nothing is gained."""

McapMessage = Literal["raw_sonar_image", "sonar_echo"]
Compression = Literal["zstd", "lz4", "none"]

_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _METADATA, _DATA_END = 0x07, 0x0C, 0x0F
_RECORD_HEAD = struct.Struct("<BQ")
# Chunk record: opcode, length, start, end, uncompressed size, crc, compression name length.
_CHUNK_HEAD = struct.Struct("<BQQQQII")
_MESSAGE_HEAD = 22  # channel id u16, sequence u32, log time u64, publish time u64
_HEAD_DTYPE: Final = np.dtype(
    [
        ("op", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)  # a message record's 31 header bytes, packed
_LOOSE_RUN_BYTES = 4 << 20
_SALVAGE_PIECE = 1 << 16
_REPORTED_PER_BATCH = 5
_PREFETCH_UNITS = 2  # chunks read ahead at least, whatever their size
_PREFETCH_BYTES = 4 << 20
"""Stored bytes of the chunks read ahead (beyond the first two): a batch of 4096 messages joins
several chunks, and a consumer that works on each batch (replay) would otherwise leave the worker
idle while it does (replay of the benchmark log: 2 chunks ahead 358 ms, about 6 chunks 286 ms)."""
_PREFETCH_MOST = 16
_B = TypeVar("_B", PingBatch, ProfileBatch)
_FIX_CUT = (
    "the recording was cut (the recorder stopped or the copy is incomplete): copy the file again "
    "from the vehicle, or recover it with `mcap recover`"
)

IntArray = npt.NDArray[np.int64]


def sniff(head: bytes) -> bool:
    """Whether a file's first bytes are the MCAP magic (or the start of it, for a cut file)."""
    if head.startswith(MAGIC):
        return True
    return 5 <= len(head) < len(MAGIC) and MAGIC.startswith(head)


# -- records -------------------------------------------------------------------------------


class _Damaged(Exception):  # noqa: N818 - internal signal, always turned into a Problem
    """A chunk or record cannot be used; the message says why."""


@dataclass(frozen=True, slots=True)
class _Issue:
    kind: ProblemKind
    message: str
    offset: int | None


@dataclass(frozen=True, slots=True)
class _Channel:
    """A channel with its schema, as the log declares it."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_text: str

    @property
    def dialect(self) -> Dialect | None:
        """``ros2`` or ``ros1`` when sonarlab can decode the channel's messages, else None."""
        if self.message_encoding == "cdr" and self.schema_encoding in ("ros2msg", "ros2idl"):
            return "ros2"
        if self.message_encoding == "ros1" and self.schema_encoding == "ros1msg":
            return "ros1"
        return None

    @property
    def type_name(self) -> str:
        """The message type as the log names it (or the encoding, for schema-less channels)."""
        return self.schema_name or self.message_encoding


def _string(buf: bytes | memoryview, pos: int, end: int) -> tuple[str, int]:
    if pos + 4 > end:
        raise _Damaged("a string runs past its record")
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > end:
        raise _Damaged("a string runs past its record")
    try:
        return bytes(buf[pos + 4 : pos + 4 + n]).decode(), pos + 4 + n
    except UnicodeDecodeError as err:
        raise _Damaged(f"a string is not UTF-8 ({err})") from err


def _parse_schema(buf: bytes | memoryview, pos: int, end: int) -> tuple[int, str, str, bytes]:
    if pos + 2 > end:
        raise _Damaged("a schema record is too short")
    (sid,) = struct.unpack_from("<H", buf, pos)
    name, pos = _string(buf, pos + 2, end)
    encoding, pos = _string(buf, pos, end)
    if pos + 4 > end:
        raise _Damaged("a schema record is too short")
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > end:
        raise _Damaged("a schema's data runs past its record")
    return sid, name, encoding, bytes(buf[pos + 4 : pos + 4 + n])


def _parse_channel(buf: bytes | memoryview, pos: int, end: int) -> tuple[int, int, str, str]:
    if pos + 4 > end:
        raise _Damaged("a channel record is too short")
    cid, sid = struct.unpack_from("<HH", buf, pos)
    topic, pos = _string(buf, pos + 4, end)
    encoding, _ = _string(buf, pos, end)
    return cid, sid, topic, encoding


def _parse_metadata(buf: bytes | memoryview, pos: int, end: int) -> tuple[str, dict[str, str]]:
    name, pos = _string(buf, pos, end)
    if pos + 4 > end:
        raise _Damaged("a metadata record is too short")
    (n,) = struct.unpack_from("<I", buf, pos)
    stop = pos + 4 + n
    if stop > end:
        raise _Damaged("a metadata map runs past its record")
    pos += 4
    values: dict[str, str] = {}
    while pos < stop:
        key, pos = _string(buf, pos, stop)
        values[key], pos = _string(buf, pos, stop)
    return name, values


@dataclass(frozen=True, slots=True)
class _Fetched:
    """A unit's records, read and decompressed but not yet split."""

    data: bytes | memoryview
    base: int | None  # file offset of data[0] when the data lies uncompressed in the file
    complete: bool  # False when the file ends inside the unit


@dataclass(slots=True)
class _Records:
    """The records of a chunk (or of a run of records outside chunks), split.

    Message arrays have one entry per message record, in file order; offsets are into ``data``.
    """

    data: bytes | memoryview
    base: int | None  # file offset of data[0] when the data lies uncompressed in the file
    channel: IntArray
    log_time: IntArray
    start: IntArray
    end: IntArray
    record: IntArray
    schemas: list[tuple[int, str, str, bytes]]
    channels: list[tuple[int, int, str, str]]
    metadata: list[tuple[str, dict[str, str]]]
    stop: int | None  # where splitting stopped early (None: every record was split)
    stop_reason: str
    bad: list[tuple[int, str]]  # records skipped inside: (offset in data, why)


def _split(data: bytes | memoryview, base: int | None) -> _Records:
    """Split a buffer of whole MCAP records (a chunk's content) into messages and the rest.

    A run of message records of one length (the usual content of a sonar chunk) is read as a
    strided array of their 31-byte headers, checked and decoded in one go; other records are
    parsed one by one. A record whose length runs past the buffer stops the split (``stop``):
    for a cut file that is where the cut is; for a whole chunk, the records after it cannot be
    framed.
    """
    a = np.frombuffer(data, dtype=np.uint8)
    n = len(a)
    unpack = _RECORD_HEAD.unpack_from
    runs: list[tuple[int, int, npt.NDArray[np.void]]] = []  # (first offset, record size, headers)
    schemas: list[tuple[int, str, str, bytes]] = []
    channels: list[tuple[int, int, str, str]] = []
    metadata: list[tuple[str, dict[str, str]]] = []
    bad: list[tuple[int, str]] = []
    stop: int | None = None
    reason = ""
    pos = 0
    while pos < n:
        if n - pos < 9:
            stop, reason = pos, f"{n - pos} bytes are left, too few for a record header"
            break
        op, length = unpack(data, pos)
        end = pos + 9 + length
        if end > n:
            stop, reason = pos, f"a record (opcode 0x{op:02x}) claims {length} bytes, past the end"
            break
        if op == _MESSAGE and length >= _MESSAGE_HEAD:
            size = 9 + length
            k = 1
            if end + 9 <= n and unpack(data, end) == (op, length):
                k = (n - pos) // size  # as many records of this size as could follow
            heads = np.lib.stride_tricks.as_strided(
                a[pos:], shape=(k, _HEAD_DTYPE.itemsize), strides=(size, 1), writeable=False
            )
            head = np.ascontiguousarray(heads).view(_HEAD_DTYPE).reshape(k)
            ok = (head["op"] == _MESSAGE) & (head["length"] == length)
            count = k if ok.all() else int(np.argmin(ok))
            runs.append((pos, size, head[:count]))
            pos += count * size
            continue
        try:
            if op == _MESSAGE:
                bad.append((pos, f"a message record of {length} bytes is shorter than its header"))
            elif op == _SCHEMA:
                schemas.append(_parse_schema(data, pos + 9, end))
            elif op == _CHANNEL:
                channels.append(_parse_channel(data, pos + 9, end))
            elif op == _METADATA:
                metadata.append(_parse_metadata(data, pos + 9, end))
        except _Damaged as err:
            bad.append((pos, str(err)))
        pos = end  # other records (and unknown opcodes) are skipped, as the format allows
    if runs:
        record = np.concatenate([first + np.arange(len(h), dtype=np.int64) * size for first, size, h in runs])
        ends = np.concatenate([np.full(len(h), size, np.int64) for _, size, h in runs]) + record
        channel = np.concatenate([h["channel"] for _, _, h in runs]).astype(np.int64)
        log_time = np.concatenate([h["log_time"] for _, _, h in runs]).astype(np.int64)
    else:
        record = ends = channel = log_time = np.zeros(0, np.int64)
    return _Records(
        data=data,
        base=base,
        channel=channel,
        log_time=log_time,
        start=record + 9 + _MESSAGE_HEAD,
        end=ends,
        record=record,
        schemas=schemas,
        channels=channels,
        metadata=metadata,
        stop=stop,
        stop_reason=reason,
        bad=bad,
    )


def _decompress(compression: str, payload: memoryview, size: int) -> bytes:
    """A whole chunk's records, decompressed (never more than ``size`` bytes)."""
    try:
        if compression == "zstd":
            import zstandard  # noqa: PLC0415 - only needed for zstd chunks

            stated = zstandard.frame_content_size(payload)
            if stated not in (-1, size):
                msg = f"its zstd frame holds {stated} bytes but the chunk says {size}"
                raise _Damaged(msg)
            return bytes(zstandard.ZstdDecompressor().decompress(payload, max_output_size=size))
        import lz4.frame  # type: ignore[import-untyped]  # noqa: PLC0415 - only for lz4 chunks

        return bytes(lz4.frame.LZ4FrameDecompressor().decompress(payload, max_length=size))
    except _Damaged:
        raise
    except Exception as err:  # zstd and lz4 raise their own error types
        raise _Damaged(f"it cannot be decompressed ({compression}: {err})") from err


def _salvage(compression: str, payload: memoryview, size: int) -> bytes:
    """What a streaming decoder recovers from the start of a cut compressed chunk."""
    out: list[bytes] = []
    total = 0
    feed: Any
    if compression == "zstd":
        import zstandard  # noqa: PLC0415

        feed = zstandard.ZstdDecompressor().decompressobj().decompress
    else:
        import lz4.frame  # noqa: PLC0415

        lz4_feed = lz4.frame.LZ4FrameDecompressor().decompress

        def feed(piece: memoryview) -> bytes:
            return bytes(lz4_feed(piece, max_length=max(size - total, 0)))

    for at in range(0, len(payload), _SALVAGE_PIECE):
        try:
            got = feed(payload[at : at + _SALVAGE_PIECE])
        except Exception:  # noqa: BLE001 - the damaged tail ends the salvage, whatever the codec says
            break
        out.append(got)
        total += len(got)
        if total >= size:
            break
    return b"".join(out)[:size]


# -- what the log holds --------------------------------------------------------------------


@dataclass(slots=True)
class _Unit:
    """A chunk, or a run of records outside chunks, to read as one piece."""

    offset: int
    length: int  # bytes from offset; past the file's end when the file was cut inside
    start_ns: int
    end_ns: int
    chunk: bool
    channels: frozenset[int] | None = None  # the channels it holds, where known


@dataclass(slots=True)
class _Layout:
    """Everything learnt from the summary (or one walk over the file) before reading pings."""

    units: list[_Unit]
    channels: dict[int, _Channel]
    metadata: dict[str, dict[str, str]]
    profile: str
    library: str
    counts: dict[int, int]
    times: dict[int, tuple[int, int]] | None  # per channel first/last log time, when known
    indexed: bool
    issues: list[_Issue]  # reported at the start of every pass
    end: _Issue | None  # where a cut file stops outside any unit, reported at the end of a pass
    cut: bool
    message_index_offsets: dict[int, list[int]]


@dataclass(slots=True)
class _Group:
    """Messages of the chosen channel: where their bytes are, and where each came from."""

    buffers: list[npt.NDArray[np.uint8]]  # decompressed chunk contents
    seg: IntArray  # which buffer holds each message
    start: IntArray  # payload offsets in that buffer
    end: IntArray
    log_time: IntArray
    file_offset: IntArray  # the message record's offset in the file, or -1 when compressed
    unit_offset: IntArray
    index: IntArray  # position among the messages of its unit

    def __len__(self) -> int:
        return len(self.start)

    def take(self, idx: IntArray | slice) -> _Group:
        seg = self.seg[idx]
        buffers = self.buffers
        if len(buffers) > 1:
            used = np.unique(seg)
            if len(used) < len(buffers):  # let go of chunks whose messages are all gone
                buffers = [buffers[k] for k in used.tolist()]
                seg = np.searchsorted(used, seg).astype(np.int64)
        return _Group(
            buffers,
            seg,
            self.start[idx],
            self.end[idx],
            self.log_time[idx],
            self.file_offset[idx],
            self.unit_offset[idx],
            self.index[idx],
        )

    def ordered(self) -> _Group:
        if len(self.log_time) < 2 or bool((np.diff(self.log_time) >= 0).all()):
            return self
        return self.take(np.argsort(self.log_time, kind="stable"))

    @staticmethod
    def join(groups: list[_Group]) -> _Group:
        if len(groups) == 1:
            return groups[0]
        buffers: list[npt.NDArray[np.uint8]] = []
        segs = []
        for g in groups:
            segs.append(g.seg + len(buffers))
            buffers.extend(g.buffers)

        def cat(name: str) -> IntArray:
            return np.concatenate([getattr(g, name) for g in groups])

        return _Group(
            buffers,
            np.concatenate(segs),
            cat("start"),
            cat("end"),
            cat("log_time"),
            cat("file_offset"),
            cat("unit_offset"),
            cat("index"),
        )

    def packed(self) -> Packed:
        """The messages as one block for the decoder.

        In place when they lie in one chunk; else copied end to end in their order (one strided
        numpy copy per run of equal-length messages of a chunk), so the block has no gaps.
        """
        if len(self.buffers) == 1:
            return Packed(self.buffers[0], self.start, self.end)
        lengths = self.end - self.start
        ends = np.cumsum(lengths)
        out = np.empty(int(ends[-1]) if len(ends) else 0, np.uint8)
        cuts = [0, *(np.flatnonzero(np.diff(self.seg)) + 1).tolist(), len(self.seg)]
        for a, b in itertools.pairwise(cuts):
            buf = self.buffers[int(self.seg[a])]
            starts, size = self.start[a:b], lengths[a:b]
            dest = int(ends[a] - size[0])
            step = int(starts[1] - starts[0]) if b - a > 1 else 0
            if (size == size[0]).all() and step >= 0 and bool((np.diff(starts) == step).all()):
                width = int(size[0])
                rows = np.lib.stride_tricks.as_strided(
                    buf[int(starts[0]) :], shape=(b - a, width), strides=(step, 1), writeable=False
                )
                out[dest : dest + (b - a) * width].reshape(b - a, width)[...] = rows
            else:
                first = np.cumsum(size) - size
                flat = np.repeat(starts - first, size) + np.arange(int(size.sum()))
                out[dest : dest + int(size.sum())] = buf[flat]
        return Packed(out, ends - lengths, ends)


class McapLog(Log):
    """An MCAP log of ROS1 or ROS2 sonar messages; see the module docstring.

    Args:
        path: The ``.mcap`` file.
        mounting: How device angles map to the scan convention; None takes the mounting stored
            by :func:`write_mcap`, else zero 0, direction +1.
        mapping: Field paths for a message type without a built-in adapter (``type`` names it).
        topic: The topic to read; needed when the log holds several sonar topics.
        speed_of_sound: m/s; when left at 1500, the value stored by :func:`write_mcap` is used.
        progress: Show a progress bar while reading.
        batch_messages: Messages decoded at once (memory grows with it; speed barely beyond the
            default, :data:`DEFAULT_BATCH_MESSAGES`).
        record_size_limit: Largest record or decompressed chunk, in bytes, that the reader will
            hold; larger lengths are treated as damage.
        prefetch: Read and decompress the next chunks in a worker thread while decoding (up to
            4 MiB of stored chunks ahead, at least two); False does everything in the calling
            thread.

    Raises:
        LogFormatError: the file was cut before its first complete message, or is not MCAP.
        ConfigError: ``topic`` is not in the log, or several sonar topics are and none was given.
        UnsupportedMessageError: no topic holds a type sonarlab can read (the message lists the
            topics and types, and shows a mapping).
    """

    format = "mcap"

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None = None,
        mapping: FieldMapping | None = None,
        topic: str | None = None,
        speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
        progress: bool = False,
        batch_messages: int = DEFAULT_BATCH_MESSAGES,
        record_size_limit: int = DEFAULT_RECORD_SIZE_LIMIT,
        prefetch: bool = True,
    ) -> None:
        super().__init__(
            path,
            mounting=mounting,
            mapping=mapping,
            topic=topic,
            speed_of_sound=speed_of_sound,
            progress=progress,
        )
        self.batch_messages = max(int(batch_messages), 1)
        self.prefetch = bool(prefetch)
        self.record_size_limit = int(record_size_limit)
        self._size = self.path.stat().st_size
        self._decoder: MessageDecoder | None = None
        self._stores: dict[Dialect, Any] = {}
        with self.path.open("rb") as f:
            head = f.read(len(MAGIC))
            if head != MAGIC:
                if MAGIC.startswith(head):
                    raise LogFormatError(
                        f"the file ends at byte {len(head)}, inside the MCAP magic, before its first "
                        "complete message",
                        path=self.path,
                        offset=len(head),
                        hint=_FIX_CUT,
                    )
                raise LogFormatError(
                    f"the file does not start with the MCAP magic (it starts with {head!r})",
                    path=self.path,
                    offset=0,
                    hint="this is not an MCAP file",
                )
            layout = self._read_index(f)
            if layout is None:
                layout = self._walk(f)
        self._layout = layout
        if layout.cut and not sum(layout.counts.values()):
            where = layout.end.offset if layout.end is not None else self._size
            raise LogFormatError(
                f"the file ends at byte {self._size}, before its first complete message "
                f"(reading stopped at byte {where}), so there are no pings to read",
                path=self.path,
                offset=where,
                hint=_FIX_CUT,
            )
        self._choose()
        stored = layout.metadata.get(METADATA_NAME, {})
        self._apply_stored(stored)

    # -- learning the layout ----------------------------------------------------------------

    def _read_index(self, f: IO[bytes]) -> _Layout | None:
        """The layout from the summary section, or None when there is none to use."""
        from mcap.exceptions import McapError  # noqa: PLC0415 - mcap is imported where used
        from mcap.reader import SeekingReader  # noqa: PLC0415

        if self._size < 2 * len(MAGIC) + 29 + 9:
            return None
        f.seek(self._size - len(MAGIC))
        if f.read(len(MAGIC)) != MAGIC:
            return None  # no footer: a cut file
        issues: list[_Issue] = []
        try:
            f.seek(0)
            reader = SeekingReader(f, record_size_limit=self.record_size_limit)
            summary = reader.get_summary()
            if summary is None:
                return None  # a valid file without a summary: walk it
            header = reader.get_header()
            metadata: dict[str, dict[str, str]] = {}
            for meta in reader.iter_metadata():
                metadata.setdefault(meta.name, {}).update(meta.metadata)
        except (McapError, struct.error, ValueError, UnicodeDecodeError, KeyError, OverflowError) as err:
            issues.append(
                _Issue(
                    "corrupt",
                    f"the summary section is damaged ({type(err).__name__}: {err}); "
                    "the file was read from its start instead",
                    None,
                )
            )
            layout = self._walk(f)
            layout.issues[:0] = issues
            return layout
        channels: dict[int, _Channel] = {}
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            channels[ch.id] = _Channel(
                id=ch.id,
                topic=ch.topic,
                message_encoding=ch.message_encoding,
                schema_name=schema.name if schema else "",
                schema_encoding=schema.encoding if schema else "",
                schema_text=schema.data.decode("utf-8", "replace") if schema else "",
            )
        if not summary.chunk_indexes:
            # Messages outside chunks (or none at all): walk the file, but keep the channels the
            # summary declares (a writer may declare channels that never got a message).
            layout = self._walk(f)
            for cid, channel in channels.items():
                layout.channels.setdefault(cid, channel)
            return layout
        units: list[_Unit] = []
        offsets: dict[int, list[int]] = {}
        for ci in summary.chunk_indexes:
            units.append(
                _Unit(
                    offset=ci.chunk_start_offset,
                    length=ci.chunk_length,
                    start_ns=ci.message_start_time,
                    end_ns=ci.message_end_time,
                    chunk=True,
                    channels=frozenset(ci.message_index_offsets) or None,
                )
            )
            for cid, off in ci.message_index_offsets.items():
                offsets.setdefault(cid, []).append(off)
        units.sort(key=lambda u: (u.start_ns, u.offset))
        stats = summary.statistics
        counts = dict(stats.channel_message_counts) if stats is not None else {}
        times = None
        if stats is not None and len(channels) == 1 and stats.message_count:
            times = {next(iter(channels)): (stats.message_start_time, stats.message_end_time)}
        return _Layout(
            units=units,
            channels=channels,
            metadata=metadata,
            profile=header.profile,
            library=header.library,
            counts=counts,
            times=times,
            indexed=True,
            issues=issues,
            end=None,
            cut=False,
            message_index_offsets=offsets,
        )

    def _walk(self, f: IO[bytes]) -> _Layout:
        """The layout from one walk over the records, for files without a usable summary."""
        size = self._size
        limit = self.record_size_limit
        issues: list[_Issue] = []
        units: list[_Unit] = []
        metadata: dict[str, dict[str, str]] = {}
        profile = library = ""
        end_issue: _Issue | None = None
        finished = False  # saw the data end or the footer
        loose: _Unit | None = None
        pos = len(MAGIC)
        while True:
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                if not finished:
                    end_issue = _Issue(
                        "truncated",
                        f"the file ends at byte {size} without its data end and footer records: "
                        "the recording was cut; every complete record before was read",
                        pos,
                    )
                break
            op, length = _RECORD_HEAD.unpack(head)
            end = pos + 9 + length
            if op == _CHUNK:
                loose = None
                chunk_end = self._chunk_end(f, pos, end)
                if chunk_end is not None and chunk_end != end:
                    issues.append(
                        _Issue(
                            "corrupt",
                            f"the chunk at byte {pos} has a damaged length field ({length} bytes); "
                            f"its own fields put its end at byte {chunk_end}, where reading went on",
                            pos,
                        )
                    )
                    end = chunk_end
                units.append(_Unit(pos, end - pos, 0, 0, chunk=True))
                if end > size:
                    break  # the chunk is cut: it reports the truncation when read
            elif op in (_MESSAGE, _SCHEMA, _CHANNEL):
                if end > size:
                    units.append(_Unit(pos, end - pos, 0, 0, chunk=False))
                    break  # the record is cut: its unit reports the truncation when read
                if length > limit:
                    loose = None
                    issues.append(
                        _Issue(
                            "corrupt", f"the record at byte {pos} claims {length} bytes; it was skipped", pos
                        )
                    )
                elif (
                    loose is not None
                    and loose.offset + loose.length == pos
                    and loose.length < _LOOSE_RUN_BYTES
                ):
                    loose.length += 9 + length
                else:
                    loose = _Unit(pos, 9 + length, 0, 0, chunk=False)
                    units.append(loose)
            else:
                loose = None
                if end > size:
                    end_issue = _Issue(
                        "truncated",
                        f"the record at byte {pos} (opcode 0x{op:02x}) runs past the end of the file "
                        f"with {length} bytes; reading stopped there: the recording was cut or is damaged",
                        pos,
                    )
                    break
                if length > limit:
                    issues.append(
                        _Issue(
                            "corrupt", f"the record at byte {pos} claims {length} bytes; it was skipped", pos
                        )
                    )
                elif op in (_HEADER, _METADATA):
                    body = f.read(length)
                    try:
                        if op == _HEADER:
                            profile, p = _string(body, 0, len(body))
                            library, _ = _string(body, p, len(body))
                        else:
                            name, values = _parse_metadata(body, 0, len(body))
                            metadata.setdefault(name, {}).update(values)
                    except _Damaged as err:
                        issues.append(_Issue("corrupt", f"the record at byte {pos} is damaged: {err}", pos))
                elif op in (_DATA_END, _FOOTER):
                    finished = True
                    break
            pos = end
        if finished and size >= len(MAGIC):
            f.seek(size - len(MAGIC))
            if f.read(len(MAGIC)) != MAGIC:
                end_issue = _Issue(
                    "truncated",
                    f"the file ends at byte {size} inside its summary section, after every message: "
                    "the copy is incomplete, but no message was lost",
                    size,
                )
        # Read each unit once to learn its schemas, channels and message times.
        channels: dict[int, _Channel] = {}
        schemas: dict[int, tuple[str, str, str]] = {}
        counts: dict[int, int] = {}
        times: dict[int, tuple[int, int]] = {}
        kept: list[_Unit] = []
        previous = 0
        for unit in units:
            records, unit_issues = self._load(f, unit)
            if records is None or (unit_issues and not len(records.log_time)):
                # Kept so that every pass reports what is wrong with it.
                unit.start_ns = unit.end_ns = previous
                kept.append(unit)
                continue
            for sid, name, encoding, data in records.schemas:
                schemas[sid] = (name, encoding, data.decode("utf-8", "replace"))
            for cid, sid, topic, encoding in records.channels:
                name, sencoding, text = schemas.get(sid, ("", "", ""))
                channels[cid] = _Channel(cid, topic, encoding, name, sencoding, text)
            for name, values in records.metadata:
                metadata.setdefault(name, {}).update(values)
            if not len(records.log_time):
                continue
            ids = np.unique(records.channel)
            for cid in ids.tolist():
                sel = records.log_time[records.channel == cid]
                counts[cid] = counts.get(cid, 0) + len(sel)
                t0, t1 = int(sel.min()), int(sel.max())
                old = times.get(cid)
                times[cid] = (t0, t1) if old is None else (min(old[0], t0), max(old[1], t1))
            unit.start_ns = int(records.log_time.min())
            unit.end_ns = int(records.log_time.max())
            unit.channels = frozenset(ids.tolist())
            previous = unit.start_ns
            kept.append(unit)
        kept.sort(key=lambda u: (u.start_ns, u.offset))
        cut = end_issue is not None and end_issue.kind == "truncated"
        cut = cut or any(u.offset + u.length > size for u in units)
        return _Layout(
            units=kept,
            channels=channels,
            metadata=metadata,
            profile=profile,
            library=library,
            counts=counts,
            times=times,
            indexed=False,
            issues=issues,
            end=end_issue,
            cut=cut,
            message_index_offsets={},
        )

    def _chunk_end(self, f: IO[bytes], pos: int, stated_end: int) -> int | None:
        """Where the chunk at ``pos`` ends by its own fields, when they are readable."""
        f.seek(pos)
        head = f.read(_CHUNK_HEAD.size)
        if len(head) < _CHUNK_HEAD.size:
            return None
        clen = _CHUNK_HEAD.unpack(head)[6]
        if clen > 64:
            return None  # not a compression name: the header itself is damaged
        f.seek(pos + _CHUNK_HEAD.size + clen)
        tail = f.read(8)
        if len(tail) < 8:
            return None
        (records_len,) = struct.unpack("<Q", tail)
        end = pos + _CHUNK_HEAD.size + int(clen) + 8 + int(records_len)
        # Only a stated length that cannot be right is overruled (padding after fields is allowed).
        if stated_end > self._size and end <= self._size:
            return end
        return stated_end

    # -- loading a unit ---------------------------------------------------------------------

    def _load(self, f: IO[bytes], unit: _Unit) -> tuple[_Records | None, list[_Issue]]:
        """Read, decompress and split one unit; damage comes back as issues, never raised."""
        return self._finish(unit, self._fetch(f, unit))

    def _fetch(self, f: IO[bytes], unit: _Unit) -> _Fetched | _Issue:
        """Read and decompress one unit's records (no splitting: this may run in a thread)."""
        size = self._size
        at = unit.offset
        cut = unit.offset + unit.length > size
        want = min(unit.length, max(size - at, 0))
        what = "chunk" if unit.chunk else "record"
        if want > self.record_size_limit:
            message = (
                f"the {what} at byte {at} claims {unit.length} bytes, more than the reader's "
                f"record_size_limit ({self.record_size_limit}); it was skipped"
            )
            return _Issue("corrupt", message, at)
        f.seek(at)
        raw = f.read(want)
        if not unit.chunk:
            return _Fetched(memoryview(raw), at, complete=not cut)
        try:
            return self._open_chunk(raw, unit, cut=cut)
        except _Damaged as err:
            if cut:
                return _Issue(
                    "truncated",
                    f"the file ends at byte {size} inside the chunk at byte {at} ({err}); "
                    "nothing of it could be recovered",
                    at,
                )
            return _Issue("corrupt", f"the chunk at byte {at} was skipped: {err}", at)

    def _finish(self, unit: _Unit, fetched: _Fetched | _Issue) -> tuple[_Records | None, list[_Issue]]:
        if isinstance(fetched, _Issue):
            return None, [fetched]
        records = _split(fetched.data, fetched.base)
        return records, self._split_issues(records, unit, cut=not fetched.complete)

    def _open_chunk(self, raw: bytes, unit: _Unit, *, cut: bool) -> _Fetched:
        at = unit.offset
        if len(raw) < _CHUNK_HEAD.size:
            raise _Damaged("its header is incomplete")
        op, _length, _t0, _t1, usize, crc, clen = _CHUNK_HEAD.unpack_from(raw, 0)
        if op != _CHUNK:
            raise _Damaged(f"no chunk starts there (opcode 0x{op:02x}) although the index says one does")
        p = _CHUNK_HEAD.size
        if p + clen + 8 > len(raw):
            raise _Damaged("its header is incomplete" if cut else "its header runs past its end")
        try:
            compression = raw[p : p + clen].decode()
        except UnicodeDecodeError as err:
            raise _Damaged("its compression name is not text") from err
        p += clen
        (records_len,) = struct.unpack_from("<Q", raw, p)
        p += 8
        if compression not in ("", "zstd", "lz4"):
            raise _Damaged(f"its compression {compression!r} is not one sonarlab reads (zstd, lz4, none)")
        if usize > self.record_size_limit:
            raise _Damaged(f"it claims {usize} uncompressed bytes, more than record_size_limit")
        complete = p + records_len <= len(raw)
        if not complete and not cut:
            raise _Damaged(f"its records ({records_len} bytes) run past the record")
        payload = memoryview(raw)[p : p + records_len]
        base: int | None = None
        if compression == "":
            data: bytes | memoryview = payload
            base = at + p
        elif complete:
            data = _decompress(compression, payload, usize)
        else:
            data = _salvage(compression, payload, usize)
        if complete:
            if len(data) != usize:
                raise _Damaged(f"it holds {len(data)} bytes of records but says {usize}")
            if crc and zlib.crc32(data) != crc:
                raise _Damaged("its CRC does not match its content")
        return _Fetched(data, base, complete=complete)

    def _split_issues(self, records: _Records, unit: _Unit, *, cut: bool) -> list[_Issue]:
        issues: list[_Issue] = []
        what = f"the chunk at byte {unit.offset}" if unit.chunk else f"the records from byte {unit.offset}"
        for off, why in records.bad:
            where = None if records.base is None else records.base + off
            issues.append(_Issue("corrupt", f"a record in {what} was skipped: {why}", where or unit.offset))
        n = len(records.record)
        if cut:
            stop = records.stop if records.stop is not None else len(records.data)
            where = unit.offset if records.base is None else records.base + stop
            issues.append(
                _Issue(
                    "truncated",
                    f"the file ends at byte {self._size} inside {what}: the recording was cut; "
                    f"{n} complete messages were recovered from it",
                    where,
                )
            )
        elif records.stop is not None:
            where = unit.offset if records.base is None else records.base + records.stop
            issues.append(
                _Issue(
                    "corrupt",
                    f"{what} is damaged from byte {records.stop} of its records on "
                    f"({records.stop_reason}); the {n} messages before it were read",
                    where,
                )
            )
        return issues

    # -- the topic --------------------------------------------------------------------------

    def _store(self, dialect: Dialect) -> Any:
        if dialect not in self._stores:
            self._stores[dialect] = self._build_store(dialect)
        return self._stores[dialect]

    def _build_store(self, dialect: Dialect) -> Any:
        chans = [c for c in self._layout.channels.values() if c.dialect == dialect]
        schemas = tuple(sorted({(c.schema_name, c.schema_encoding, c.schema_text) for c in chans}))
        return _typestore(dialect, schemas)

    def _choose(self) -> None:
        """Pick the sonar topic and its adapter (errors list the topics and types)."""
        chans = self._layout.channels
        readable = [c for c in chans.values() if c.dialect is not None]
        if not readable:
            listing = ", ".join(f"{c.topic} ({c.type_name}, {c.message_encoding})" for c in chans.values())
            raise UnsupportedMessageError(
                f"no topic holds ROS1 or ROS2 messages with an embedded schema (topics: {listing or 'none'})",
                path=self.path,
                hint="sonarlab reads ros1msg, ros2msg and ros2idl schemas (cdr or ros1 encoded); "
                "convert other encodings to ROS messages first",
            )
        dialects: list[Dialect] = sorted({c.dialect for c in readable if c.dialect is not None})
        dialect = dialects[0]
        if self.topic is not None:
            dialect = next((c.dialect for c in readable if c.topic == self.topic and c.dialect), dialect)
        elif len(dialects) > 1:
            # ROS1 and ROS2 channels in one file (rare): the dialect of the sonar topics decides.
            sonar = [
                c
                for c in readable
                if c.dialect and adapter_for(c.schema_name, self._store(c.dialect), self.mapping) is not None
            ]
            found = sorted({c.dialect for c in sonar if c.dialect is not None})
            if len(found) > 1:
                names = ", ".join(f"{c.topic} ({c.schema_name})" for c in sonar)
                raise ConfigError(
                    f"the log has {len(sonar)} sonar topics: {names}",
                    path=self.path,
                    hint="choose one with --topic (Python: open_log(..., topic=...))",
                )
            dialect = found[0] if found else dialect
        store = self._store(dialect)
        topics = list(dict.fromkeys((c.topic, c.schema_name) for c in readable if c.dialect == dialect))
        if self.topic is not None and not any(t == self.topic for t, _ in topics):
            topics = list(dict.fromkeys((c.topic, c.type_name) for c in chans.values()))
        topic, msgtype, adapter = choose_topic(
            str(self.path), topics, store, requested=self.topic, mapping=self.mapping, sample=self._sample
        )
        self._topic = topic
        self._msgtype = normalize_type(msgtype)
        self._adapter: Adapter = adapter
        self._dialect: Dialect = dialect
        self._chosen = frozenset(
            c.id for c in readable if c.topic == topic and c.dialect == dialect and c.schema_name == msgtype
        )

    def _sample(self, topics: Sequence[str]) -> dict[str, MessageSample]:
        """The first messages of ``topics``, read with the ``mcap`` library (for choose_topic).

        Through its index when the file has a summary, else streamed from the start (a cut
        file), keeping what was read before any damage.
        """
        from mcap.reader import NonSeekingReader, SeekingReader  # noqa: PLC0415

        found: dict[str, tuple[list[bytes], list[int], str]] = {}
        with self.path.open("rb") as f:
            for reader in (SeekingReader, NonSeekingReader):
                f.seek(0)
                seen = 0
                try:  # in file order: sorting by log time would read the whole file first
                    limit = min(self.record_size_limit, self._size)  # no record is larger than the file
                    messages = reader(f, record_size_limit=limit).iter_messages(
                        topics=list(topics), log_time_order=False
                    )
                    for _schema, channel, message in messages:
                        raw, times, _ = found.setdefault(channel.topic, ([], [], channel.message_encoding))
                        if len(raw) < SAMPLE_MESSAGES:
                            raw.append(message.data)
                            times.append(message.log_time)
                        seen += len(message.data)
                        full = all(t in found and len(found[t][0]) >= SAMPLE_MESSAGES for t in topics)
                        if full or seen >= SAMPLE_BYTES * len(topics):
                            break
                except Exception:  # noqa: BLE001, S110 - damage: what was read before it is the sample
                    pass
                if found:
                    break
        return {
            t: MessageSample(r, np.asarray(ts, np.int64), "ros1" if enc == "ros1" else "cdr")
            for t, (r, ts, enc) in found.items()
        }

    # -- Log surface ------------------------------------------------------------------------

    @property
    def topic_read(self) -> str:
        """The topic whose pings this log yields."""
        return self._topic

    @property
    def message_type(self) -> str:
        """Its message type (``pkg/msg/Type``)."""
        return self._msgtype

    @property
    def time_source(self) -> TimeSource:
        """``header`` when the last pass took every ping time from its header stamp, else ``log``."""
        return "log" if self._decoder is None else self._decoder.time_source

    @property
    def raw_angle_unit(self) -> AngleUnit:
        """The unit of the angle field of the topic's message type."""
        return self._adapter.raw_angle_unit

    def _metadata(self) -> dict[str, str]:
        out: dict[str, str] = {"mcap_profile": self._layout.profile, "mcap_library": self._layout.library}
        out["topic"] = self._topic
        out["message_type"] = self._msgtype
        for name, values in self._layout.metadata.items():
            for key, value in values.items():
                out[key if name == METADATA_NAME else f"{name}.{key}"] = value
        return out

    def _topics(self) -> tuple[TopicInfo, ...]:
        lay = self._layout
        times = lay.times if lay.times is not None else self._index_times()
        out = []
        for c in sorted(lay.channels.values(), key=lambda c: c.id):
            adapter = None
            if c.id in self._chosen:
                adapter = self._adapter.name  # perhaps a suggested mapping (mapping="auto")
            elif c.dialect is not None:
                found = adapter_for(c.schema_name, self._store(c.dialect), self.mapping)
                adapter = None if found is None else found.name
            first, last = times.get(c.id, (None, None))
            out.append(
                TopicInfo(
                    name=c.topic,
                    message_type=c.type_name,
                    message_count=lay.counts.get(c.id, 0),
                    t_start_ns=first,
                    t_end_ns=last,
                    adapter=adapter,
                )
            )
        return tuple(out)

    def _index_times(self) -> dict[int, tuple[int, int]]:
        """First and last log time of each channel, from the message index records."""
        times: dict[int, tuple[int, int]] = {}
        with self.path.open("rb") as f:
            for cid, offsets in self._layout.message_index_offsets.items():
                lo, hi = None, None
                for off in offsets:
                    f.seek(off)
                    head = f.read(15)
                    if len(head) < 15:
                        continue
                    op, length, _chan, n = struct.unpack("<BQHI", head)
                    if op != _MESSAGE_INDEX or n > min(length, self.record_size_limit):
                        continue
                    entries = np.frombuffer(f.read(n // 16 * 16), dtype="<u8").reshape(-1, 2)
                    if len(entries):
                        t0, t1 = int(entries[:, 0].min()), int(entries[:, 0].max())
                        lo = t0 if lo is None else min(lo, t0)
                        hi = t1 if hi is None else max(hi, t1)
                if lo is not None and hi is not None:
                    times[cid] = (lo, hi)
        return times

    def _read(self) -> Iterator[PingBatch]:
        return self._batches(MessageDecoder.decode)

    def profile_batches(
        self, start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[ProfileBatch]:
        """Internal fast path for replay: the pings of :meth:`pings` as :class:`ProfileBatch`.

        The same pings in the same batches (and the same problems recorded), but with uint8 and
        uint16 samples left in their logged type (see
        :meth:`~sonarlab.io.messages.MessageDecoder.decode_profiles`), which spares the float32
        conversion that a :class:`PingBatch` needs.
        """
        self._problems = []
        yield from in_window(self._batches(MessageDecoder.decode_profiles), start_ns, stop_ns)

    def _batches(
        self, decode: Callable[[MessageDecoder, Packed, npt.NDArray[np.int64]], tuple[_B, dict[int, str]]]
    ) -> Iterator[_B]:
        decoder = MessageDecoder(
            self._msgtype,
            self._store(self._dialect),
            encoding="cdr" if self._dialect == "ros2" else "ros1",
            adapter=self._adapter,
            mounting=self.mounting,
            speed_of_sound=self.speed_of_sound,
        )
        self._decoder = decoder
        for issue in self._layout.issues:
            self._problem(issue.kind, issue.message, offset=issue.offset)
        pending: list[_Group] = []
        n_pending = 0
        most = self.batch_messages
        with self.path.open("rb") as f:
            for group in self._groups(f):
                if not pending and len(group) >= most // 4:
                    # Big enough alone: decode it in place, in slices of at most a batch.
                    if len(group) <= most:
                        yield self._decode(decoder, [group], decode)
                        continue
                    for at in range(0, len(group), most):
                        yield self._decode(decoder, [group.take(slice(at, at + most))], decode)
                    continue
                pending.append(group)
                n_pending += len(group)
                if n_pending >= most:
                    yield self._decode(decoder, pending, decode)
                    pending, n_pending = [], 0
            if pending:
                yield self._decode(decoder, pending, decode)
        end = self._layout.end
        if end is not None:
            self._problem(end.kind, end.message, offset=end.offset)

    def _groups(self, f: IO[bytes]) -> Iterator[_Group]:
        """The chosen channel's messages, in log-time order, unit by unit."""
        chosen = self._chosen
        units = [u for u in self._layout.units if u.channels is None or u.channels & chosen]
        total = sum(min(u.length, max(self._size - u.offset, 0)) for u in units)
        held: _Group | None = None
        with tqdm(
            total=total,
            unit="B",
            unit_scale=True,
            desc=self.path.name,
            disable=not self.progress,
            leave=False,
            delay=1.0,
        ) as bar:
            for i, (unit, fetched) in enumerate(zip(units, self._fetch_all(f, units), strict=True)):
                records, issues = self._finish(unit, fetched)
                bar.update(min(unit.length, max(self._size - unit.offset, 0)))
                for issue in issues:
                    self._problem(issue.kind, issue.message, offset=issue.offset, topic=self._topic)
                if records is not None:
                    group = _select(records, chosen, unit.offset)
                    if len(group):
                        held = group if held is None else _Group.join([held, group])
                if held is None:
                    continue
                held = held.ordered()
                if i + 1 == len(units):
                    yield held
                    held = None
                    continue
                # Release what no later unit can precede: they all start at or after this time.
                k = int(np.searchsorted(held.log_time, units[i + 1].start_ns, side="right"))
                if k == len(held):
                    yield held
                    held = None
                elif k:
                    yield held.take(slice(0, k))
                    held = held.take(slice(k, None))
        if held is not None and len(held):
            yield held

    def _fetch_all(self, f: IO[bytes], units: list[_Unit]) -> Iterator[_Fetched | _Issue]:
        """Each unit read and decompressed, in order; with ``prefetch``, ahead in a thread.

        The worker thread only reads the file and runs zstd, lz4 and CRC-32, which release the
        GIL, while this thread decodes; it alone uses ``f`` while the pass runs.
        """
        if not self.prefetch or len(units) < 2:
            for unit in units:
                yield self._fetch(f, unit)
            return
        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sonarlab-mcap")
        ahead: deque[tuple[Future[_Fetched | _Issue], int]] = deque()
        held = 0  # stored bytes of the units in ``ahead``
        at = 0  # the next unit to submit
        try:
            while ahead or at < len(units):
                # Keep at least _PREFETCH_UNITS and up to _PREFETCH_BYTES (or _PREFETCH_MOST) ahead.
                while at < len(units) and (
                    len(ahead) < _PREFETCH_UNITS
                    or (held + units[at].length <= _PREFETCH_BYTES and len(ahead) < _PREFETCH_MOST)
                ):
                    ahead.append((pool.submit(self._fetch, f, units[at]), units[at].length))
                    held += units[at].length
                    at += 1
                future, size = ahead.popleft()
                held -= size
                yield future.result()
        finally:
            for future, _size in ahead:
                future.cancel()
            pool.shutdown(wait=True)

    def _decode(
        self,
        decoder: MessageDecoder,
        groups: list[_Group],
        decode: Callable[[MessageDecoder, Packed, npt.NDArray[np.int64]], tuple[_B, dict[int, str]]],
    ) -> _B:
        group = _Group.join(groups)
        try:
            batch, reasons = decode(decoder, group.packed(), group.log_time)
        except SonarlabError as err:
            if err.path is None:
                raise type(err)(err.message, path=self.path, hint=err.hint) from err
            raise
        items = sorted(reasons.items())
        for i, reason in items[:_REPORTED_PER_BATCH]:
            off = int(group.file_offset[i])
            where = (
                f"at byte {off}"
                if off >= 0
                else f"number {int(group.index[i])} of the chunk at byte {int(group.unit_offset[i])}"
            )
            self._problem(
                "corrupt",
                f"a {self._msgtype} message on {self._topic} ({where}) was skipped: {reason}",
                offset=off if off >= 0 else int(group.unit_offset[i]),
                topic=self._topic,
            )
        if len(items) > _REPORTED_PER_BATCH:
            rest = items[_REPORTED_PER_BATCH:]
            first = int(group.file_offset[rest[0][0]])
            self._problem(
                "corrupt",
                f"{len(rest)} more {self._msgtype} messages on {self._topic} were skipped "
                f"(the first: {rest[0][1]})",
                count=len(rest),
                offset=first if first >= 0 else int(group.unit_offset[rest[0][0]]),
                topic=self._topic,
            )
        return batch


def _select(records: _Records, chosen: frozenset[int], unit_offset: int) -> _Group:
    if len(chosen) == 1:
        idx = np.flatnonzero(records.channel == next(iter(chosen)))
    else:
        idx = np.flatnonzero(np.isin(records.channel, np.fromiter(chosen, np.int64)))
    if records.base is None:
        file_offset = np.full(len(idx), -1, np.int64)
    else:
        file_offset = records.base + records.record[idx]
    return _Group(
        [np.frombuffer(records.data, dtype=np.uint8)],
        np.zeros(len(idx), np.int64),
        records.start[idx],
        records.end[idx],
        records.log_time[idx],
        file_offset,
        np.full(len(idx), unit_offset, np.int64),
        idx.astype(np.int64),
    )


@functools.lru_cache(maxsize=16)
def _typestore(dialect: Dialect, schemas: tuple[tuple[str, str, str], ...]) -> Any:
    """A typestore for a log's schemas ``(name, encoding, text)``; built once per set of schemas.

    Logs from one recorder share their schemas, so opening many of them parses the definitions
    once. The store is not changed after it is built.
    """
    from rosbags.typesys import get_types_from_idl  # noqa: PLC0415

    msgs = {name: text for name, encoding, text in schemas if encoding != "ros2idl"}
    try:
        store = make_typestore(dialect, msgs)
    except UnsupportedMessageError:
        # Leave out the definitions that do not parse; their topics cannot be chosen.
        good = {}
        for name, text in msgs.items():
            try:
                make_typestore(dialect, {name: text})
            except UnsupportedMessageError:
                continue
            good[name] = text
        store = make_typestore(dialect, good)
    for _name, encoding, text in schemas:
        if encoding == "ros2idl":
            for part in _idl_parts(text):
                try:
                    types = get_types_from_idl(part)
                except Exception:  # noqa: BLE001, S112 - an IDL rosbags cannot parse leaves the type unknown
                    continue
                store.register({k: v for k, v in types.items() if k not in store.fielddefs})
    return store


def _idl_parts(text: str) -> list[str]:
    """The IDL files of a ``ros2idl`` schema (dependencies follow ``IDL: name`` separators).

    Preprocessor lines are dropped: the types they include are found by name in the typestore.
    """
    parts: list[list[str]] = [[]]
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if set(line.strip()) == {"="} and i + 1 < len(lines) and lines[i + 1].startswith("IDL: "):
            parts.append([])
            i += 2
            continue
        if not line.lstrip().startswith("#"):  # rosbags parses no preprocessor lines (#include)
            parts[-1].append(line)
        i += 1
    return ["\n".join(p) for p in parts if any(s.strip() and not s.lstrip().startswith("//") for s in p)]


# -- writing ---------------------------------------------------------------------------------


def write_mcap(
    path: str | Path,
    pings: Iterable[PingBatch],
    *,
    topic: str = "/sonar",
    message: McapMessage = "raw_sonar_image",
    dialect: Dialect = "ros2",
    speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
    mounting: Mounting | None = None,
    metadata: dict[str, str] | None = None,
    chunk_size: int = 1 << 20,
    compression: Compression = "zstd",
    extra: Extra | None = None,
) -> int:
    """Write pings to an MCAP file, one message per ping, with the schema embedded.

    The file opens in MCAP viewers (Foxglove) and ROS tools, and sonarlab reads it back. Each
    ping's header stamp is its ``t_ns``; its log time is ``log_time_ns`` when the batch has it,
    else ``t_ns``.

    Args:
        path: Output file.
        pings: Batches to write (any raw angle unit; angles are converted per the message type).
        topic: The channel's topic.
        message: ``raw_sonar_image`` writes ``marine_acoustic_msgs/RawSonarImage``, one beam per
            message, keeping every sample exactly in the narrowest image dtype (uint8, uint16,
            int16, int32 or float32), the device angle in radians in ``rx_angles``;
            ``sonar_echo`` writes the Ping360 driver's ``SonarEcho`` (8-bit samples; ROS1: angle
            in gradians, ROS2: radians in [-pi, pi); range in whole metres).
        dialect: ``ros2`` (CDR, ``ros2msg`` schema) or ``ros1`` (ROS1 serialization, ``ros1msg``).
        speed_of_sound: m/s, stored in the messages where the type has it and in the metadata.
        mounting: Stored in the ``sonarlab`` metadata record (with its unit made explicit, as the
            raw angles are converted); the reader applies it unless given another.
        metadata: More key-value provenance for the ``sonarlab`` metadata record, for example
            ``{"source_sha256": ...}``.
        chunk_size: Bytes of messages per chunk before compression.
        compression: ``zstd``, ``lz4`` or ``none``.
        extra: More channels beside the pings, ``{topic: [(t_ns, record), ...]}``: each record a
            JSON-serializable dict (ground truth, per-scan results), written as a schemaless
            ``json`` channel; read back with :func:`read_json_channel`. Readers of pings skip them.

    Returns:
        The number of pings written.

    Raises:
        ValueError: an option has a value not listed here, or the pings do not fit the message
            type (e.g. samples above 255 as ``sonar_echo``).
    """
    from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer  # noqa: PLC0415

    if message not in ("raw_sonar_image", "sonar_echo"):
        msg = f"message must be 'raw_sonar_image' or 'sonar_echo', got {message!r}"
        raise ValueError(msg)
    if dialect not in ("ros1", "ros2"):
        msg = f"dialect must be 'ros1' or 'ros2', got {dialect!r}"
        raise ValueError(msg)
    codecs = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    if compression not in codecs:
        msg = f"compression must be one of {', '.join(codecs)}, got {compression!r}"
        raise ValueError(msg)
    check_topics(extra, topic)
    store = make_typestore(dialect)
    if message == "sonar_echo":
        typename = "ping360_sonar/msg/SonarEcho" if dialect == "ros1" else "ping360_sonar_msgs/msg/SonarEcho"
    else:
        typename = "marine_acoustic_msgs/msg/RawSonarImage"
    # ROS1 tools name types pkg/Type; ROS2 tools pkg/msg/Type.
    logged_name = typename.replace("/msg/", "/") if dialect == "ros1" else typename
    written = 0
    with Path(path).open("wb") as f:
        writer: Any = Writer(f, chunk_size=chunk_size, compression=codecs[compression])
        writer.start(profile=dialect, library=f"sonarlab/{__version__} {LIBRARY_IDENTIFIER}")
        schema_id = writer.register_schema(
            logged_name,
            "ros1msg" if dialect == "ros1" else "ros2msg",
            message_definition(typename, dialect).encode(),
        )
        channel_id = writer.register_channel(topic, "ros1" if dialect == "ros1" else "cdr", schema_id)
        stored: dict[str, str] | None = None
        for batch in pings:
            if not len(batch):
                continue
            if stored is None:
                stored = _stored_metadata(batch.raw_angle_unit, typename, speed_of_sound, mounting, metadata)
                writer.add_metadata(METADATA_NAME, stored)
            _name, payloads = encode_pings(
                batch, store, dialect=dialect, message=message, speed_of_sound=speed_of_sound
            )
            log_times = (batch.t_ns if batch.log_time_ns is None else batch.log_time_ns).tolist()
            for i, (data, t) in enumerate(zip(payloads, log_times, strict=True)):
                writer.add_message(channel_id, log_time=t, data=data, publish_time=t, sequence=written + i)
            written += len(batch)
        if stored is None:
            writer.add_metadata(
                METADATA_NAME, _stored_metadata(None, typename, speed_of_sound, mounting, metadata)
            )
        for extra_topic, records in (extra or {}).items():
            extra_id = writer.register_channel(extra_topic, "json", 0)
            for seq, (t_ns, record) in enumerate(records):
                data = dumps(record).encode()
                writer.add_message(
                    extra_id, log_time=int(t_ns), data=data, publish_time=int(t_ns), sequence=seq
                )
        writer.finish()
    return written


def read_json_channels(path: str | Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """Every ``json`` channel of an MCAP file (as :func:`write_mcap`'s ``extra`` writes them).

    A damaged file (cut short, a corrupt record) gives the records before the damage, and a
    :class:`~sonarlab.DataWarning` says so: what a reader of the pings salvages is not lost to
    the streams beside them (:func:`sonarlab.convert` copies both).

    Returns:
        ``{topic: [(log time in ns, record), ...]}``, each list in log-time order.

    Raises:
        LogFormatError: a record is not a JSON object.
    """
    from mcap.exceptions import McapError  # noqa: PLC0415
    from mcap.reader import make_reader  # noqa: PLC0415
    from mcap.records import Channel, Message  # noqa: PLC0415
    from mcap.stream_reader import StreamReader  # noqa: PLC0415

    # What the mcap library raises on damaged bytes: its own errors, a short struct, a codec's.
    damaged = (McapError, EOFError, struct.error, ValueError, RuntimeError)
    out: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    with Path(path).open("rb") as f:
        try:
            for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                if channel.message_encoding == "json":
                    _add_json_record(out, path, channel.topic, message.log_time, message.data)
        except damaged:
            pass
        else:
            return out
        # The index or a chunk is damaged: read the records in file order up to the damage.
        out = {}
        f.seek(0)
        json_topics: dict[int, str] = {}
        try:
            for record in StreamReader(f, record_size_limit=DEFAULT_RECORD_SIZE_LIMIT).records:
                if isinstance(record, Channel) and record.message_encoding == "json":
                    json_topics[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in json_topics:
                    topic = json_topics[record.channel_id]
                    _add_json_record(out, path, topic, record.log_time, record.data)
        except damaged as err:
            warnings.warn(
                f"{path}: the file is damaged ({err}); its extra streams are read up to the damage "
                f"({sum(map(len, out.values()))} records), those after it are lost",
                DataWarning,
                stacklevel=2,
            )
    for records in out.values():
        records.sort(key=lambda r: r[0])
    return out


def _add_json_record(
    out: dict[str, list[tuple[int, dict[str, Any]]]], path: str | Path, topic: str, log_time: int, data: bytes
) -> None:
    try:
        record = json.loads(data)
    except ValueError as err:
        msg = f"a record on {topic!r} at log time {log_time} is not JSON ({err})"
        raise LogFormatError(msg, path=path, hint="the channel is damaged") from err
    if not isinstance(record, dict):
        msg = f"a record on {topic!r} at log time {log_time} is no JSON object"
        raise LogFormatError(msg, path=path, hint="the channel is not one of sonarlab's streams")
    out.setdefault(topic, []).append((int(log_time), record))


def read_json_channel(path: str | Path, topic: str) -> list[tuple[int, dict[str, Any]]]:
    """The records of one ``json`` channel of an MCAP file, in log-time order.

    Raises:
        ConfigError: the file has no such JSON channel (the message lists its JSON channels).
        LogFormatError: a record is not a JSON object.
    """
    channels = read_json_channels(path)
    if topic not in channels:
        listing = ", ".join(sorted(channels)) or "none"
        msg = f"no JSON channel {topic!r} in the file"
        raise ConfigError(msg, path=path, hint=f"its JSON channels are: {listing}")
    return channels[topic]


def _stored_metadata(
    unit: AngleUnit | None,
    typename: str,
    speed_of_sound: float,
    mounting: Mounting | None,
    extra: dict[str, str] | None,
) -> dict[str, str]:
    out = {
        "sonarlab_version": __version__,
        "message_type": typename,
        "speed_of_sound": repr(float(speed_of_sound)),
    }
    if unit is not None:
        out["raw_angle_unit"] = unit
    if mounting is not None:
        # The messages hold converted angles, so a mounting in "the log's own unit" would change
        # meaning: store it in the source's unit, explicitly.
        explicit = mounting if mounting.unit is not None or unit is None else replace(mounting, unit=unit)
        out["mounting"] = explicit.describe()
    out.update({str(k): str(v) for k, v in (extra or {}).items()})
    return out
